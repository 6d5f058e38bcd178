//! `fusion-nav paper`.

/// Arguments of `fusion-nav paper`.
#[derive(Debug, clap::Args)]
pub struct PaperArgs {}

/// Runs `fusion-nav paper`.
pub fn run(_args: PaperArgs) -> anyhow::Result<()> {
    anyhow::bail!("`fusion-nav paper` is not built yet")
}

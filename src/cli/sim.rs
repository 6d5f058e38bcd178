//! `fusion-nav sim`.

/// Arguments of `fusion-nav sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {}

/// Runs `fusion-nav sim`.
pub fn run(_args: SimArgs) -> anyhow::Result<()> {
    anyhow::bail!("`fusion-nav sim` is not built yet")
}

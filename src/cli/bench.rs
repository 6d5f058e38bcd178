//! `fusion-nav bench`.

/// Arguments of `fusion-nav bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {}

/// Runs `fusion-nav bench`.
pub fn run(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`fusion-nav bench` is not built yet")
}

//! `fusion-nav plan`.

/// Arguments of `fusion-nav plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {}

/// Runs `fusion-nav plan`.
pub fn run(_args: PlanArgs) -> anyhow::Result<()> {
    anyhow::bail!("`fusion-nav plan` is not built yet")
}

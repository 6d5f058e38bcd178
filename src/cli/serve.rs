//! `fusion-nav serve` (and a bare `fusion-nav`): run the service until SIGTERM or Ctrl-C.

use crate::service::{self, Config};

/// Arguments of `fusion-nav serve`: the service's [`Config`].
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ServeArgs {
    /// The configuration.
    #[command(flatten)]
    pub config: Config,
}

/// Starts the service and blocks until it has shut down.
pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    service::init_tracing(args.config.log_format);
    service::run(args.config)?;
    Ok(())
}

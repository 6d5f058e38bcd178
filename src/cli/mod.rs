//! The command line: one module per subcommand. Each parses its own arguments
//! (`clap::Args`) and runs with `run`.

pub mod bench;
pub mod compare;
pub mod healthcheck;
pub mod loadtest;
pub mod paper;
pub mod plan;
pub mod serve;
pub mod sim;
mod sim_fleet;
mod sim_pictures;

use clap::{Parser, Subcommand};

/// fusion-nav: improved A* + optimised DWA path planning for mobile robots.
#[derive(Debug, Parser)]
#[command(name = "fusion-nav", version, about, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// What to do; without one, the service starts (with the `serve` flags).
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The service's flags, for a bare `fusion-nav`.
    #[command(flatten)]
    pub serve: serve::ServeArgs,
}

/// The subcommands.
// The serve variant carries the whole configuration; the enum is built once per process.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plan one global path on a map file.
    Plan(plan::PlanArgs),
    /// Run every scenario of a MovingAI `.scen` file.
    Bench(bench::BenchArgs),
    /// Reproduce the paper's Table 2 on the bundled paper-like maps.
    Paper(paper::PaperArgs),
    /// Run the closed-loop local-planner simulator.
    Sim(sim::SimArgs),
    /// Run the service: REST maps and plans, WebSocket robot sessions (the default).
    Serve(serve::ServeArgs),
    /// Probe a running service's health endpoint (exit 0 on 200): the Docker healthcheck.
    Healthcheck(healthcheck::HealthcheckArgs),
    /// Drive N WebSocket robot sessions against a running service; report command latency.
    Loadtest(loadtest::LoadtestArgs),
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Some(Command::Plan(args)) => plan::run(args),
        Some(Command::Bench(args)) => bench::run(args),
        Some(Command::Paper(args)) => paper::run(args),
        Some(Command::Sim(args)) => sim::run(args),
        Some(Command::Serve(args)) => serve::run(args),
        Some(Command::Healthcheck(args)) => healthcheck::run(args),
        Some(Command::Loadtest(args)) => loadtest::run(args),
        None => serve::run(cli.serve),
    }
}

//! The command line: one module per subcommand. Each parses its own arguments
//! (`clap::Args`) and runs with `run`.

pub mod bench;
pub mod healthcheck;
pub mod loadtest;
pub mod paper;
pub mod plan;
pub mod sim;

use clap::{Parser, Subcommand};

/// fusion-nav: improved A* + optimised DWA path planning for mobile robots.
#[derive(Debug, Parser)]
#[command(name = "fusion-nav", version, about)]
pub struct Cli {
    /// What to do; without one, the service starts.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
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
        Some(Command::Healthcheck(args)) => healthcheck::run(args),
        Some(Command::Loadtest(args)) => loadtest::run(args),
        None => anyhow::bail!("the service is not built yet; see `fusion-nav --help`"),
    }
}

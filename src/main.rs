//! The `fusion-nav` binary: parse the command line and hand over to the library.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = fusion_nav::cli::Cli::parse();
    match fusion_nav::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("fusion-nav: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

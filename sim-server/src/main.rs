//! Thin binary: start the world server of a run by hand (the launcher normally does this).

use clap::Parser;

/// The world server of a DME-DRL exploration run.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    args: sim_server::ServerArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match sim_server::run(&cli.args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-server: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

//! Thin binary: start one robot process by hand (the launcher normally does this).

use clap::Parser;

/// One robot of a DME-DRL exploration run.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    args: robot_agent::AgentArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match robot_agent::run(&cli.args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("robot-agent {}: error: {e:#}", cli.args.robot);
            std::process::ExitCode::FAILURE
        }
    }
}

//! Thin binary: start the trainer of a training run by hand (the launcher normally does
//! this; the run loop lives in the library).

use clap::Parser;

/// The trainer process of a DME-DRL training run.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    args: trainer::TrainerArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match trainer::run(&cli.args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trainer: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

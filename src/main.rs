//! Thin binary: parse the command line, run it, map an error to a non-zero exit code.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = dme::Cli::parse();
    match dme::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

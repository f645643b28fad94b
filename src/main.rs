//! Thin binary: parse the command line, run it, map an error to a non-zero exit code.

fn main() -> std::process::ExitCode {
    let cli = dme::parse();
    match dme::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

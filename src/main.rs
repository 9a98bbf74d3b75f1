//! The `graphslam` command line: parse flags, call the library, print.

mod cli;

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            // A reader that went away (`graphslam demo --json | head`) is not an error: stop quietly, as
            // Unix tools do.
            if e.downcast_ref::<cli::StdoutError>()
                .is_some_and(|s| s.0.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return ExitCode::SUCCESS;
            }
            let usage = e.downcast_ref::<cli::UsageError>().is_some();
            let code = if usage || e.downcast_ref::<graphslam::output::Overwrite>().is_some() {
                2
            } else {
                1
            };
            // Nowhere left to report a failing stderr.
            let _ = writeln!(std::io::stderr(), "error: {e}");
            ExitCode::from(code)
        }
    }
}

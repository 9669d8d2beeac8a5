//! The `linemap` binary: parse arguments, run, print errors, pick the exit code.

use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match linemap::cli::parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help and version to stdout (exit 0) and usage errors to stderr.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match linemap::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // A reader that stopped early (`linemap config | head`) is not an error.
        Err(linemap::Error::Io { source, .. })
            if source.kind() == std::io::ErrorKind::BrokenPipe =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("linemap: error: {e}");
            ExitCode::from(1)
        }
    }
}

//! The `scpcal` binary: parse the command line, set up logging, run the command, map the
//! outcome to an exit status. Everything else lives in the library (`scpcal::cli`).

use clap::Parser;
use scpcal::cli::{self, Cli, EXIT_OK, EXIT_USAGE};
use std::io::IsTerminal;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version are not errors.
            let code = if e.use_stderr() { EXIT_USAGE } else { EXIT_OK };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    // The daemon logs its start line, readiness and shutdown at info; the other commands
    // only warnings, so their output stays their report. RUST_LOG overrides both.
    let default_level = match cli.command {
        cli::Command::Serve(_) => "info",
        _ => "warn",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(filter)
        .init();
    match cli::run(&cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::from(EXIT_OK),
        Err(e) => {
            eprintln!("scpcal: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

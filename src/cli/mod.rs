//! Command implementations behind `src/main.rs`.
//!
//! The argument types live here (not in `main.rs`) so tests can build them, and every command
//! writes its output to a `Write` it is given. Errors carry their exit status: the codes are
//! the BSD `sysexits` ones, so a service manager can tell "don't restart, the input is bad"
//! (64, 65, 78; systemd's `RestartPreventExitStatus`) from a runtime failure (1).

pub mod config;
pub mod ctl;
pub mod daemon;
pub mod demo;
pub mod docs;
pub mod export;
pub mod gocator_peer;
pub mod mock_cell;
pub mod mock_cell_control;
pub mod plan;
pub mod simulate;
pub mod solve;
pub mod solve_svg;
pub mod visibility;

use clap::{Parser, Subcommand};
use std::io::Write;

/// Success.
pub const EXIT_OK: u8 = 0;
/// A runtime failure (an I/O error writing the output, say): retrying may help.
pub const EXIT_FAILURE: u8 = 1;
/// The command line is wrong (`EX_USAGE`).
pub const EXIT_USAGE: u8 = 64;
/// The input data are wrong: a malformed or unreadable dataset, too few usable samples
/// (`EX_DATAERR`).
pub const EXIT_DATA: u8 = 65;
/// The configuration is wrong (`EX_CONFIG`).
pub const EXIT_CONFIG: u8 = 78;
/// `scpcal solve --strict`: the result was computed and printed, and its verdict against the
/// `[acceptance]` criteria is `fail`.
pub const EXIT_VERDICT_FAIL: u8 = 3;

/// On-site sensor-center-position calibration.
#[derive(Debug, Parser)]
#[command(name = "scpcal", version = docs::VERSION, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Identify the sensor pose (and optionally kinematic errors) from a dataset file.
    Solve(solve::SolveArgs),
    /// Write a dataset (and its ground truth) from the built-in simulated cell.
    Simulate(simulate::SimulateArgs),
    /// Run the calibration daemon (systemd: `Type=notify`).
    Serve(daemon::ServeArgs),
    /// Validate a configuration file and exit (78 when it is wrong).
    CheckConfig(daemon::CheckConfigArgs),
    /// The operator's client: talk to a running daemon.
    Ctl(ctl::CtlArgs),
    /// Serve a simulated cell's robot and sensor endpoints (for tests and trials).
    MockCell(mock_cell::MockCellArgs),
    /// The whole system on the built-in simulated cell: mock devices, daemon, a full campaign.
    Demo(demo::DemoArgs),
    /// Plan a configured campaign's poses and predict their accuracy, before anything moves.
    Plan(plan::PlanArgs),
    /// Print a calibration as a controller tool frame, URDF/ROS transform or JSON.
    Export(export::ExportArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(docs::CompletionsArgs),
    /// Print the man page scpcal(1) (roff).
    Man(docs::ManArgs),
    /// Print the reference configuration (`--defaults`): every key with its default.
    Config(config::ConfigArgs),
    /// Whether each pose of a placement will see the jig, and which are at risk of refusal.
    Visibility(visibility::VisibilityArgs),
}

/// A failed command, with the exit status it maps to.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Solve(#[from] solve::SolveError),
    #[error(transparent)]
    Simulate(#[from] simulate::SimulateError),
    #[error(transparent)]
    Daemon(#[from] daemon::DaemonCliError),
    #[error(transparent)]
    Ctl(#[from] ctl::CtlError),
    #[error(transparent)]
    MockCell(#[from] mock_cell::MockCellCliError),
    #[error(transparent)]
    Demo(#[from] demo::DemoError),
    #[error(transparent)]
    Plan(#[from] plan::PlanCliError),
    #[error(transparent)]
    Export(#[from] export::ExportCliError),
    #[error(transparent)]
    Docs(#[from] docs::DocsError),
    #[error(transparent)]
    Config(#[from] config::ConfigCliError),
    #[error(transparent)]
    Visibility(#[from] visibility::VisibilityError),
}

impl CliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Solve(e) => e.exit_code(),
            CliError::Simulate(e) => e.exit_code(),
            CliError::Daemon(e) => e.exit_code(),
            CliError::Ctl(e) => e.exit_code(),
            CliError::MockCell(e) => e.exit_code(),
            CliError::Demo(e) => e.exit_code(),
            CliError::Plan(e) => e.exit_code(),
            CliError::Export(e) => e.exit_code(),
            CliError::Docs(e) => e.exit_code(),
            CliError::Config(e) => e.exit_code(),
            CliError::Visibility(e) => e.exit_code(),
        }
    }
}

/// Runs one parsed command, writing its report to `out`.
pub fn run(cli: &Cli, out: &mut dyn Write) -> Result<(), CliError> {
    match &cli.command {
        Command::Solve(args) => solve::run(args, out).map_err(CliError::from),
        Command::Simulate(args) => simulate::run(args, out).map_err(CliError::from),
        Command::Serve(args) => daemon::serve(args).map_err(CliError::from),
        Command::CheckConfig(args) => daemon::check_config(args, out).map_err(CliError::from),
        Command::Ctl(args) => {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .map_err(|e| CliError::Daemon(daemon::DaemonCliError::Runtime(e)))?;
            runtime
                .block_on(ctl::run(args.clone()))
                .map_err(CliError::from)
        }
        Command::MockCell(args) => mock_cell::run(args, out).map_err(CliError::from),
        Command::Demo(args) => demo::run(args, out).map_err(CliError::from),
        Command::Plan(args) => plan::run(args, out).map_err(CliError::from),
        Command::Export(args) => export::run(args, out).map_err(CliError::from),
        Command::Completions(args) => docs::completions(args, out).map_err(CliError::from),
        Command::Man(args) => docs::man(args, out).map_err(CliError::from),
        Command::Config(args) => config::run(args, out).map_err(CliError::from),
        Command::Visibility(args) => visibility::run(args, out).map_err(CliError::from),
    }
}

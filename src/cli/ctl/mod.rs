//! `scpcal ctl`: the operator's client for a running daemon.
//!
//! Each command opens a connection, sends one request (`protocol/operator.md`) and prints the
//! reply: a few aligned lines for people ([`print`]), or the raw reply with `--json` for
//! scripts. `watch` and `--follow` subscribe to the daemon's events and keep one progress line
//! up to date ([`follow`]; plain lines when stdout is not a terminal, so logs stay readable);
//! [`output`] is where all of it is written.
//!
//! Exit codes (`protocol/operator.md`, "scpcal ctl"): 0 done; 1 the daemon refused the command
//! (its error is printed); 2 bad arguments or token file; 3 the daemon could not be reached,
//! is not the scpcal daemon, or broke the protocol; 4 the followed or watched campaign paused
//! (or was found interrupted); 5 it failed or was aborted; 6 `verify` failed its threshold or
//! `check` found a problem.

mod follow;
mod output;
pub mod print;
pub mod print_verify;
#[cfg(test)]
mod tests;

pub use follow::Progress;
pub use output::Output;
pub use print::{format_reply, phase_name};

use crate::daemon::api::{Command, Reply};
use crate::daemon::operator::protocol::RequestBody;
use crate::daemon::operator::{ClientError, OperatorClient, Token, TokenError};
use crate::report::verdict::Outcome;
use clap::{Args, Subcommand};
use follow::{follow, Until};
use std::future::Future;
use std::io::{self, IsTerminal, Write};
use std::path::PathBuf;
use std::time::Duration;

/// Where `ctl` looks for the daemon unless told otherwise (the daemon's default listener).
pub const DEFAULT_CONNECT: &str = "127.0.0.1:7411";

#[derive(Debug, Clone, Args)]
pub struct CtlArgs {
    /// The daemon's operator address (host:port).
    #[arg(long, global = true, value_name = "ADDR", default_value = DEFAULT_CONNECT)]
    pub connect: String,
    /// File holding the operator token, sent with commands that move the robot or change the
    /// active calibration.
    #[arg(long, global = true, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Print the daemon's replies and events as JSON lines, for scripts.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub command: CtlCommand,
}

#[derive(Debug, Clone, PartialEq, Subcommand)]
pub enum CtlCommand {
    /// Devices, campaign phase and progress, and the active calibration.
    Status,
    /// Start a campaign: the named `[campaigns.NAME]` section, or the default one.
    Start {
        name: Option<String>,
        /// Show progress until the campaign needs the operator.
        #[arg(long)]
        follow: bool,
    },
    /// The jig has been moved to the next placement: go on measuring.
    Continue {
        /// Show progress until the campaign needs the operator.
        #[arg(long)]
        follow: bool,
    },
    /// Stop the robot and end the campaign, keeping its samples (never needs the token).
    Abort,
    /// Send STOP now without ending the campaign; a running step is dropped and the campaign
    /// paused (never needs the token).
    Stop,
    /// Continue a paused or interrupted campaign.
    Resume {
        /// Show progress until the campaign needs the operator.
        #[arg(long)]
        follow: bool,
    },
    /// The identification result of the current (or named) campaign: the daemon's human
    /// report (`report.txt`) with its verdict; `--json` for the whole result.
    Result { campaign: Option<String> },
    /// Make the current result the active calibration. A result whose verdict is `fail` is
    /// refused unless `--force`.
    Accept {
        /// Accept a result that fails its verdict; the history records that it was forced.
        #[arg(long)]
        force: bool,
    },
    /// Discard the current result.
    Reject,
    /// Accepted calibrations, newest first.
    History {
        /// List the active calibration's stored verifications (and their trend) instead.
        #[arg(long)]
        verifications: bool,
        /// With `--verifications`: also draw their trend (the estimated SCP change against
        /// time, its ±2σ band, the limits and the trend test's lines) to this SVG file.
        #[arg(long, value_name = "FILE.svg", requires = "verifications")]
        svg: Option<PathBuf>,
    },
    /// Make an earlier accepted calibration active again.
    Rollback { calibration: String },
    /// Record the robot's current joints as the taught pose of a placement.
    Teach { placement: String },
    /// A short check of the active calibration against the jig: pass or fail against
    /// `[acceptance] max_verify_deviation_mm` (exit 6 on fail). Moves the robot.
    Verify,
    /// Before the first `start`: identify the controller, read its state and joints, trigger
    /// the sensor once where the robot stands and say whether the jig is seen (exit 6 when
    /// something is missing). Never moves the robot.
    Check,
    /// Allow or revoke unattended verification motion: whether a scheduled check (`[verify]
    /// every` / `at`) may move the robot with nobody at the cell. Held until the daemon
    /// restarts (then `[verify] unattended` again); `allow` needs the token, `revoke` never.
    Unattended {
        #[arg(value_enum)]
        permission: Permission,
    },
    /// Live progress of the daemon until interrupted (Ctrl-C), or until the campaign pauses
    /// (exit 4) or fails (exit 5).
    Watch,
}

/// `ctl unattended`'s argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Permission {
    Allow,
    Revoke,
}

impl CtlCommand {
    /// The engine command, or `None` for `watch`.
    pub fn to_command(&self) -> Option<Command> {
        Some(match self {
            CtlCommand::Status => Command::Status,
            CtlCommand::Start { name, .. } => Command::Start {
                campaign: name.clone(),
            },
            CtlCommand::Continue { .. } => Command::Continue,
            CtlCommand::Abort => Command::Abort,
            CtlCommand::Stop => Command::Stop,
            CtlCommand::Resume { .. } => Command::Resume,
            CtlCommand::Result { campaign } => Command::Result {
                campaign: campaign.clone(),
            },
            CtlCommand::Accept { force } => Command::Accept { force: *force },
            CtlCommand::Reject => Command::Reject,
            CtlCommand::History { .. } => Command::History,
            CtlCommand::Rollback { calibration } => Command::Rollback {
                calibration: calibration.clone(),
            },
            CtlCommand::Teach { placement } => Command::Teach {
                placement: placement.clone(),
            },
            CtlCommand::Verify => Command::Verify,
            CtlCommand::Check => Command::Check,
            CtlCommand::Unattended { permission } => Command::Unattended {
                allow: *permission == Permission::Allow,
            },
            CtlCommand::Watch => return None,
        })
    }

    fn follows(&self) -> bool {
        matches!(
            self,
            CtlCommand::Start { follow: true, .. }
                | CtlCommand::Continue { follow: true }
                | CtlCommand::Resume { follow: true }
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CtlError {
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error(transparent)]
    Token(#[from] TokenError),
    #[error("writing output: {0}")]
    Output(#[source] io::Error),
    #[error("the daemon closed the event stream")]
    StreamEnded,
    /// The reply is not the shape this `ctl` knows for the command (another version?).
    #[error("the daemon's reply to `{command}` is not understood: {message}")]
    BadReply {
        command: &'static str,
        message: String,
    },
    /// Something answers at the address, but not as the scpcal daemon does.
    #[error("{addr} is not the scpcal daemon's operator port: {why}")]
    NotTheDaemon { addr: String, why: String },
    #[error("campaign {campaign} is {phase}: {reason}")]
    CampaignPaused {
        campaign: String,
        phase: String,
        reason: String,
    },
    #[error("campaign {campaign} is {phase}: {reason}")]
    CampaignFailed {
        campaign: String,
        phase: String,
        reason: String,
    },
    #[error("{0}")]
    CheckFailed(String),
}

impl CtlError {
    pub fn exit_code(&self) -> u8 {
        match self {
            CtlError::Client(ClientError::Refused(_)) => 1,
            CtlError::Token(_) => 2,
            CtlError::CampaignPaused { .. } => 4,
            CtlError::CampaignFailed { .. } => 5,
            CtlError::CheckFailed(_) => 6,
            _ => 3,
        }
    }
}

/// Runs `scpcal ctl` against stdout; Ctrl-C ends `watch`/`--follow` cleanly.
pub async fn run(args: CtlArgs) -> Result<(), CtlError> {
    let stdout = io::stdout();
    let live = stdout.is_terminal() && !args.json;
    let mut out = Output::new(stdout, live);
    let interrupted = async {
        // Without a signal handler there is nothing to wait for but the stream's own end.
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    run_with(args, &mut out, interrupted).await
}

/// [`run`] with its output and its interruption supplied (what tests use).
pub async fn run_with<W: Write>(
    args: CtlArgs,
    out: &mut Output<W>,
    interrupted: impl Future,
) -> Result<(), CtlError> {
    let token = args
        .token_file
        .as_deref()
        .map(Token::load_file)
        .transpose()?;
    let addr = args.connect.as_str();
    let Some(command) = args.command.to_command() else {
        let mut subscription = connect(addr, &token).await?.subscribe().await?;
        // The stream opens with the status: shown as the first line, and the state that
        // `watch` reports a pause or failure after.
        let mut progress = Progress::default();
        if let Some(first) = subscription.next().await? {
            progress.apply(&first);
        }
        progress.mark_baseline();
        return follow(
            subscription,
            progress,
            Until::Interrupted,
            args.json,
            out,
            interrupted,
        )
        .await;
    };
    if !args.command.follows() {
        let mut client = connect(addr, &token).await?;
        let view = match &args.command {
            CtlCommand::History {
                verifications: true,
                svg,
            } => HistoryView::Verifications { svg: svg.clone() },
            _ => HistoryView::Calibrations,
        };
        return send(&mut client, &command, args.json, &view, out).await;
    }
    // Subscribe first, so that nothing the command sets off is missed.
    let mut subscription = connect(addr, &token).await?.subscribe().await?;
    let mut progress = Progress::default();
    if let Some(first) = subscription.next().await? {
        progress.apply(&first);
    }
    progress.mark_baseline();
    let mut client = connect(addr, &token).await?;
    send(
        &mut client,
        &command,
        args.json,
        &HistoryView::Calibrations,
        out,
    )
    .await?;
    follow(
        subscription,
        progress,
        Until::NeedsOperator,
        args.json,
        out,
        interrupted,
    )
    .await
}

/// How long the daemon has to answer the first `status` of a connection: it answers that
/// from memory at once, so silence means something else listens at the address.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// A connection to the daemon, checked: the first request (`status`) must come back within
/// [`HANDSHAKE_TIMEOUT`] as the daemon's reply, else whatever listens there is named as not
/// the daemon, within seconds rather than after the long reply timeout of a command.
async fn connect(addr: &str, token: &Option<Token>) -> Result<OperatorClient, CtlError> {
    let mut client = OperatorClient::connect(addr)
        .await?
        .with_reply_timeout(HANDSHAKE_TIMEOUT);
    let not_the_daemon = |why: String| CtlError::NotTheDaemon {
        addr: addr.to_owned(),
        why,
    };
    match client.call(Command::Status).await {
        Ok(status) => {
            serde_json::from_value::<crate::daemon::api::Status>(status).map_err(|e| {
                not_the_daemon(format!("its answer to `status` is not a status ({e})"))
            })?;
        }
        Err(ClientError::Timeout(t)) => {
            return Err(not_the_daemon(format!("no answer within {t:?}")))
        }
        Err(ClientError::Closed) => {
            return Err(not_the_daemon(
                "it closed the connection without an answer".into(),
            ))
        }
        Err(ClientError::BadLine(e)) => {
            return Err(not_the_daemon(format!(
                "its answer is not the operator protocol ({e})"
            )))
        }
        Err(ClientError::TooLong) => {
            return Err(not_the_daemon(
                "it sent a line longer than any reply".into(),
            ))
        }
        Err(ClientError::WrongId { expected, got }) => {
            return Err(not_the_daemon(format!(
                "its answer to request {expected} carries id {got}"
            )))
        }
        Err(e) => return Err(e.into()),
    }
    Ok(client
        .with_reply_timeout(crate::daemon::operator::client::DEFAULT_REPLY_TIMEOUT)
        .with_token(token.clone()))
}

/// What `history` shows: the calibrations, or the verifications (and maybe their plot).
enum HistoryView {
    Calibrations,
    Verifications { svg: Option<PathBuf> },
}

/// Sends one command and prints the reply; a refusal is printed (with `--json`) and returned.
async fn send<W: Write>(
    client: &mut OperatorClient,
    command: &Command,
    json: bool,
    view: &HistoryView,
    out: &mut Output<W>,
) -> Result<(), CtlError> {
    let reply = client
        .request(RequestBody::Command(command.clone()))
        .await?;
    if json {
        out.json(&reply)?;
    }
    let result = reply.into_result().map_err(ClientError::Refused)?;
    let typed = Reply::from_wire(command, result).map_err(|e| CtlError::BadReply {
        command: command.name(),
        message: e.to_string(),
    })?;
    if let (Reply::History(h), HistoryView::Verifications { svg: Some(path) }) = (&typed, view) {
        let picture = crate::report::trend_svg::render(&print_verify::trend_figure(h));
        std::fs::write(path, picture).map_err(|e| {
            CtlError::Output(io::Error::new(e.kind(), format!("{}: {e}", path.display())))
        })?;
    }
    if !json {
        match (&typed, view) {
            (Reply::History(h), HistoryView::Verifications { .. }) => {
                out.print(&print_verify::format_verifications(h))?
            }
            _ => out.print(&format_reply(command, &typed))?,
        }
    }
    match &typed {
        Reply::Verified(v) if v.verdict == Outcome::Fail => Err(CtlError::CheckFailed(format!(
            "verify failed: the largest jig-origin deviation {:.3} mm exceeds {} mm",
            v.max_deviation_mm, v.threshold_mm
        ))),
        Reply::Verified(v) if print_verify::needs_recalibration(v) => Err(CtlError::CheckFailed(
            format!("verify: {}", print_verify::recalibrate_reason(v)),
        )),
        Reply::Checked(c) if !c.ok => Err(CtlError::CheckFailed(format!(
            "check: not ready: {}",
            c.problems.join("; ")
        ))),
        _ => Ok(()),
    }
}

//! `scpcal ctl`: the operator's client for a running daemon.
//!
//! Each command opens a connection, sends one request (`protocol/operator.md`) and prints the
//! reply: a few aligned lines for people, or the raw reply with `--json` for scripts. `watch`
//! and `--follow` subscribe to the daemon's events and keep one progress line up to date (plain
//! lines when stdout is not a terminal, so logs stay readable).
//!
//! Exit codes: 0 done; 1 the daemon refused the command (its error is printed); 2 bad
//! arguments or token file; 3 the daemon could not be reached or broke the protocol.

use crate::daemon::api::{CampaignResult, CampaignStatus, Command, Event, Phase, Reply, Status};
use crate::daemon::operator::protocol::{RequestBody, StreamLine};
use crate::daemon::operator::{ClientError, OperatorClient, Subscription, Token, TokenError};
use clap::{Args, Subcommand};
use serde_json::Value;
use std::future::Future;
use std::io::{self, IsTerminal, Write};
use std::path::PathBuf;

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
    /// Continue a paused or interrupted campaign.
    Resume {
        /// Show progress until the campaign needs the operator.
        #[arg(long)]
        follow: bool,
    },
    /// The identification result of the current (or named) campaign.
    Result { campaign: Option<String> },
    /// Make the current result the active calibration.
    Accept,
    /// Discard the current result.
    Reject,
    /// Accepted calibrations, newest first.
    History,
    /// Make an earlier accepted calibration active again.
    Rollback { calibration: String },
    /// Record the robot's current joints as the taught pose of a placement.
    Teach { placement: String },
    /// A short check of the active calibration against the jig.
    Verify,
    /// Live progress of the daemon until interrupted (Ctrl-C).
    Watch,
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
            CtlCommand::Resume { .. } => Command::Resume,
            CtlCommand::Result { campaign } => Command::Result {
                campaign: campaign.clone(),
            },
            CtlCommand::Accept => Command::Accept,
            CtlCommand::Reject => Command::Reject,
            CtlCommand::History => Command::History,
            CtlCommand::Rollback { calibration } => Command::Rollback {
                calibration: calibration.clone(),
            },
            CtlCommand::Teach { placement } => Command::Teach {
                placement: placement.clone(),
            },
            CtlCommand::Verify => Command::Verify,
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
}

impl CtlError {
    pub fn exit_code(&self) -> u8 {
        match self {
            CtlError::Client(ClientError::Refused(_)) => 1,
            CtlError::Token(_) => 2,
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
        let subscription = connect(addr, &token).await?.subscribe().await?;
        let progress = Progress::default();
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
        return send(&mut client, &command, args.json, out).await;
    }
    // Subscribe first, so that nothing the command sets off is missed.
    let mut subscription = connect(addr, &token).await?.subscribe().await?;
    let mut progress = Progress::default();
    if let Some(first) = subscription.next().await? {
        progress.apply(&first);
    }
    progress.mark_baseline();
    let mut client = connect(addr, &token).await?;
    send(&mut client, &command, args.json, out).await?;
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

async fn connect(addr: &str, token: &Option<Token>) -> Result<OperatorClient, CtlError> {
    Ok(OperatorClient::connect(addr)
        .await?
        .with_token(token.clone()))
}

/// Sends one command and prints the reply; a refusal is printed (with `--json`) and returned.
async fn send<W: Write>(
    client: &mut OperatorClient,
    command: &Command,
    json: bool,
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
    if !json {
        out.print(&format_reply(command, &typed))?;
    }
    Ok(())
}

/// When `follow` returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Until {
    Interrupted,
    NeedsOperator,
}

async fn follow<W: Write>(
    mut subscription: Subscription,
    mut progress: Progress,
    until: Until,
    json: bool,
    out: &mut Output<W>,
    interrupted: impl Future,
) -> Result<(), CtlError> {
    tokio::pin!(interrupted);
    if !json {
        out.progress(&progress.line())?;
    }
    loop {
        let line = tokio::select! {
            _ = &mut interrupted => break,
            line = subscription.next() => line?,
        };
        let Some(line) = line else {
            out.finish()?;
            return Err(CtlError::StreamEnded);
        };
        let notices = progress.apply(&line);
        if json {
            out.raw(&line.to_line())?;
        } else {
            for notice in notices {
                out.notice(&notice)?;
            }
            out.progress(&progress.line())?;
        }
        if line == StreamLine::Shutdown {
            out.finish()?;
            return Err(CtlError::StreamEnded);
        }
        if until == Until::NeedsOperator && progress.needs_operator() {
            break;
        }
    }
    out.finish()
}

/// Where `ctl` writes: on a terminal the progress line is redrawn in place, elsewhere each new
/// progress line is printed once.
#[derive(Debug)]
pub struct Output<W> {
    writer: W,
    live: bool,
    /// The progress line is on screen without its newline.
    open_line: bool,
    last_progress: String,
}

impl<W: Write> Output<W> {
    pub fn new(writer: W, live: bool) -> Self {
        Output {
            writer,
            live,
            open_line: false,
            last_progress: String::new(),
        }
    }

    pub fn into_inner(self) -> W {
        self.writer
    }

    fn io(result: io::Result<()>) -> Result<(), CtlError> {
        result.map_err(CtlError::Output)
    }

    /// A block of text (ending with a newline added if missing).
    pub fn print(&mut self, text: &str) -> Result<(), CtlError> {
        self.clear_line()?;
        let newline = if text.ends_with('\n') { "" } else { "\n" };
        Self::io(write!(self.writer, "{text}{newline}"))?;
        Self::io(self.writer.flush())
    }

    fn json<T: serde::Serialize>(&mut self, value: &T) -> Result<(), CtlError> {
        let text = serde_json::to_string(value).map_err(|e| CtlError::Output(e.into()))?;
        self.print(&text)
    }

    fn raw(&mut self, line: &[u8]) -> Result<(), CtlError> {
        Self::io(self.writer.write_all(line))?;
        Self::io(self.writer.flush())
    }

    fn notice(&mut self, text: &str) -> Result<(), CtlError> {
        self.print(text)?;
        // The notice pushed the progress line away: draw it again next time even if unchanged.
        self.last_progress.clear();
        Ok(())
    }

    fn progress(&mut self, line: &str) -> Result<(), CtlError> {
        if line == self.last_progress {
            return Ok(());
        }
        self.last_progress = line.to_owned();
        if self.live {
            Self::io(write!(self.writer, "\r\x1b[K{line}"))?;
            self.open_line = true;
        } else {
            Self::io(writeln!(self.writer, "{line}"))?;
        }
        Self::io(self.writer.flush())
    }

    fn clear_line(&mut self) -> Result<(), CtlError> {
        if self.open_line {
            Self::io(write!(self.writer, "\r\x1b[K"))?;
            self.open_line = false;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), CtlError> {
        if self.open_line {
            Self::io(writeln!(self.writer))?;
            self.open_line = false;
        }
        Self::io(self.writer.flush())
    }
}

/// What a campaign is doing, as far as the stream has told.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Mark {
    campaign: String,
    phase: Phase,
    placement: usize,
}

/// The state behind the live display, fed by stream lines.
#[derive(Debug, Default, Clone)]
pub struct Progress {
    status: Status,
    /// The last (campaign, phase, placement) reported, to tell each change once.
    last: Option<Mark>,
    /// The state before the followed command; `None` when not following.
    baseline: Option<Option<Mark>>,
    moved_on: bool,
}

impl Progress {
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// Applies one stream line; returns the notices worth a line of their own.
    pub fn apply(&mut self, line: &StreamLine) -> Vec<String> {
        let mut notices = Vec::new();
        match line {
            StreamLine::Status(status) => self.status = (**status).clone(),
            StreamLine::Lagged { missed } => notices.push(format!(
                "({missed} events missed; the display catches up with the next status)"
            )),
            StreamLine::Shutdown => notices.push("the daemon is shutting down".to_owned()),
            StreamLine::Engine(event) => self.apply_event(event, &mut notices),
        }
        self.note_change(&mut notices);
        notices
    }

    fn current(&mut self, campaign: &str) -> Option<&mut CampaignStatus> {
        self.status
            .campaign
            .as_mut()
            .filter(|current| current.id == campaign)
    }

    fn apply_event(&mut self, event: &Event, notices: &mut Vec<String>) {
        match event {
            Event::Phase {
                campaign,
                phase,
                reason,
            } => {
                if let Some(current) = self.current(campaign) {
                    current.phase = *phase;
                    current.reason = reason.clone();
                }
            }
            Event::Sample {
                campaign,
                samples,
                planned,
                ..
            } => {
                if let Some(current) = self.current(campaign) {
                    current.samples = *samples;
                    current.planned = *planned;
                }
            }
            Event::Skipped { pose, reason, .. } => {
                notices.push(format!("skipped pose {pose}: {reason}"))
            }
            Event::Device { robot, sensor } => {
                self.status.robot = robot.clone();
                self.status.sensor = sensor.clone();
            }
            Event::Result { summary, .. } => notices.push(format!("result: {summary}")),
            Event::Retake {
                pose,
                retake,
                retakes,
                message,
                ..
            } => notices.push(format!(
                "retake {retake}/{retakes} at pose {pose}: {message}"
            )),
            Event::Prediction { prediction, .. } => notices.push(format!(
                "predicted SCP origin std {} ({}, {})",
                prediction
                    .sensor_origin_std_mm
                    .map(|v| format!("{v:.3} mm"))
                    .unwrap_or_else(|| "undetermined".into()),
                prediction.stage,
                prediction.basis
            )),
        }
    }

    fn mark(&self) -> Option<Mark> {
        self.status.campaign.as_ref().map(|c| Mark {
            campaign: c.id.clone(),
            phase: c.phase,
            placement: c.placement,
        })
    }

    fn note_change(&mut self, notices: &mut Vec<String>) {
        let mark = self.mark();
        if mark == self.last {
            return;
        }
        if let Some(campaign) = &self.status.campaign {
            notices.extend(phase_notice(campaign));
        }
        // Moving on means a new phase or campaign. A placement change alone does not count:
        // status updates may show the next placement a moment before its phase.
        if let Some(baseline) = &self.baseline {
            let key = |m: &Option<Mark>| m.as_ref().map(|m| (m.campaign.clone(), m.phase));
            if key(baseline) != key(&mark) {
                self.moved_on = true;
            }
        }
        self.last = mark;
    }

    /// From now on, `needs_operator` waits for the campaign to move past the current state.
    pub fn mark_baseline(&mut self) {
        self.baseline = Some(self.mark());
        self.moved_on = false;
    }

    /// The campaign moved on since the baseline and now waits for the operator (or ended).
    pub fn needs_operator(&self) -> bool {
        self.moved_on
            && self.status.campaign.as_ref().is_some_and(|c| {
                c.phase.is_terminal()
                    || matches!(
                        c.phase,
                        Phase::WaitingForJig
                            | Phase::Paused
                            | Phase::Interrupted
                            | Phase::AwaitingDecision
                    )
            })
    }

    /// The one-line progress display.
    pub fn line(&self) -> String {
        let Some(c) = &self.status.campaign else {
            return format!(
                "no campaign | robot {} | sensor {}",
                or_dash(&self.status.robot),
                or_dash(&self.status.sensor)
            );
        };
        let mut line = format!(
            "{} {} | {} | placement {}/{} {} | samples {}/{}",
            c.name,
            c.id,
            phase_name(c.phase),
            c.placement.saturating_add(1).min(c.placements.max(1)),
            c.placements,
            c.placement_name,
            c.samples,
            c.planned
        );
        if c.planned > 0 {
            let done = c.samples.min(c.planned);
            let percent = done * 100 / c.planned;
            let filled = done * 20 / c.planned;
            line.push_str(&format!(
                " [{}{}] {percent:>3}%",
                "#".repeat(filled),
                "-".repeat(20 - filled)
            ));
        }
        if let Some(reason) = &c.reason {
            line.push_str(&format!(" | {reason}"));
        }
        line
    }
}

fn phase_notice(c: &CampaignStatus) -> Option<String> {
    let reason = c.reason.as_deref().unwrap_or("no reason given");
    Some(match c.phase {
        Phase::Preflight | Phase::Measuring | Phase::Identifying => return None,
        Phase::WaitingForJig => format!(
            "move the jig to placement {}, then `scpcal ctl continue`",
            c.placement_name
        ),
        Phase::Paused => format!("paused: {reason}; `scpcal ctl resume` once it is cleared"),
        Phase::Interrupted => format!("interrupted: {reason}; `scpcal ctl resume` to go on"),
        Phase::AwaitingDecision => {
            "result ready: `scpcal ctl result`, then `accept` or `reject`".to_owned()
        }
        Phase::Failed => format!("campaign {} failed: {reason}", c.id),
        Phase::Accepted | Phase::Rejected | Phase::Aborted => {
            format!("campaign {} {}", c.id, phase_name(c.phase))
        }
    })
}

/// The phase as people read it: `waiting for jig`.
pub fn phase_name(phase: Phase) -> String {
    serde_json::to_value(phase)
        .ok()
        .and_then(|v| v.as_str().map(|s| s.replace('_', " ")))
        .unwrap_or_else(|| format!("{phase:?}"))
}

fn or_dash(text: &str) -> &str {
    if text.is_empty() {
        "-"
    } else {
        text
    }
}

/// Human output for a command's (typed) answer.
pub fn format_reply(command: &Command, reply: &Reply) -> String {
    match reply {
        Reply::Status(status) => format_status(status),
        Reply::Result(result) => format_result(result),
        Reply::History(history) => {
            format_history(&serde_json::to_value(history).unwrap_or(Value::Null))
        }
        other => {
            let details = format_value(&serde_json::to_value(other).unwrap_or(Value::Null));
            if details.is_empty() {
                format!("{}: ok", command.name())
            } else {
                format!("{}: ok\n{details}", command.name())
            }
        }
    }
}

/// Rows of `key  value` with the values aligned.
fn aligned(rows: &[(String, String)]) -> String {
    let width = rows
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0);
    rows.iter()
        .map(|(k, v)| format!("{k:<width$}  {v}\n"))
        .collect()
}

pub fn format_status(status: &Status) -> String {
    let mut rows = vec![
        ("robot".to_owned(), or_dash(&status.robot).to_owned()),
        ("sensor".to_owned(), or_dash(&status.sensor).to_owned()),
        (
            "calibration".to_owned(),
            status
                .active_calibration
                .clone()
                .unwrap_or_else(|| "none active".to_owned()),
        ),
    ];
    match &status.campaign {
        None => rows.push(("campaign".to_owned(), "none".to_owned())),
        Some(c) => {
            rows.push(("campaign".to_owned(), format!("{} ({})", c.name, c.id)));
            rows.push(("phase".to_owned(), phase_name(c.phase)));
            rows.push((
                "placement".to_owned(),
                format!(
                    "{}/{} {}",
                    c.placement.saturating_add(1),
                    c.placements,
                    c.placement_name
                ),
            ));
            rows.push(("samples".to_owned(), format!("{}/{}", c.samples, c.planned)));
            if let Some(reason) = &c.reason {
                rows.push(("reason".to_owned(), reason.clone()));
            }
        }
    }
    aligned(&rows)
}

/// The six pose numbers of a JSON object in `x y z rx ry rz` order, when all are there.
fn pose_numbers(value: Option<&Value>) -> Option<[f64; 6]> {
    let object = value?.as_object()?;
    let mut numbers = [0.0; 6];
    for (slot, name) in numbers.iter_mut().zip(crate::core::pose::Pose6::NAMES) {
        *slot = object.get(name)?.as_f64()?;
    }
    Some(numbers)
}

/// A pose on one line: `x y z` mm, then `rx ry rz` degrees.
fn pose_text(pose: [f64; 6]) -> String {
    format!(
        "{:.3} {:.3} {:.3} mm, {:.4} {:.4} {:.4} deg",
        pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]
    )
}

/// Member names under which records carry the sensor pose.
const POSE_KEYS: [&str; 2] = ["t_flange_sensor", "sensor"];

/// The identification result: the sensor pose as a table (value and, for ML, standard
/// deviation), the identified kinematic parameters, then the headline figures.
pub fn format_result(result: &CampaignResult) -> String {
    let report = &result.result.report;
    let pose = |p: &crate::core::pose::Pose6| [p.x, p.y, p.z, p.rx, p.ry, p.rz];
    let mut text = format!("{:<8}", "");
    for h in ["x mm", "y mm", "z mm", "rx deg", "ry deg", "rz deg"] {
        text.push_str(&format!("{h:>11}"));
    }
    text.push('\n');
    let mut row = |label: &str, values: [f64; 6]| {
        text.push_str(&format!("{label:<8}"));
        for v in values {
            text.push_str(&format!("{v:>11.4}"));
        }
        text.push('\n');
    };
    row("sensor", pose(&report.sensor));
    if let Some(std) = report.sensor_std() {
        row("± std", pose(&std));
    }
    let mut rows = vec![
        ("campaign".to_owned(), result.campaign.clone()),
        ("method".to_owned(), report.method.name().to_owned()),
        ("dataset".to_owned(), report.dataset.clone()),
        (
            "samples".to_owned(),
            format!("{} used of {}", report.samples_used, report.samples_total),
        ),
    ];
    for p in &report.robot {
        let std = p.std.map(|s| format!(" ± {s:.4}")).unwrap_or_default();
        rows.push((p.name.clone(), format!("{:.4}{std} {}", p.value, p.unit)));
    }
    let summary = &report.summary;
    rows.push((
        "fig5 max mm".to_owned(),
        format!(
            "{:.4} before, {:.4} after",
            summary.max_distance_deviation_before_mm, summary.max_distance_deviation_after_mm
        ),
    ));
    if let Some(rms) = summary.rms_mm {
        rows.push(("rms_mm".to_owned(), format!("{rms:.4}")));
    }
    text.push_str(&aligned(&rows));
    text
}

/// History: one row per calibration, `*` marking the active one. Reads the engine's
/// `{"active": id, "calibrations": [..]}`, or any array of objects (an `"active": true` member
/// marks the active row).
pub fn format_history(result: &Value) -> String {
    let (rows, active_id) = match result {
        Value::Array(rows) => (rows, None),
        Value::Object(object) => match object.values().find_map(Value::as_array) {
            Some(rows) => (rows, object.get("active").and_then(Value::as_str)),
            None => return format_value(result),
        },
        _ => return format_value(result),
    };
    if rows.is_empty() {
        return "no calibrations\n".to_owned();
    }
    let Some(first) = rows.first().and_then(Value::as_object) else {
        return format_value(result);
    };
    // Scalar members as columns (the file format tag and the convention repeat on every row:
    // left out), then the sensor pose.
    let columns: Vec<String> = first
        .iter()
        .filter(|(k, v)| {
            !matches!(k.as_str(), "active" | "format" | "pose_convention")
                && !v.is_object()
                && !v.is_array()
        })
        .map(|(k, _)| k.clone())
        .collect();
    let pose_key = POSE_KEYS
        .into_iter()
        .find(|key| pose_numbers(first.get(*key)).is_some());
    let mut header = vec![String::new()];
    header.extend(columns.iter().cloned());
    header.extend(pose_key.map(str::to_owned));
    let mut table = vec![header];
    for row in rows {
        let id = row.get("id").and_then(Value::as_str);
        let active = row.get("active").and_then(Value::as_bool) == Some(true)
            || (active_id.is_some() && id == active_id);
        let mut cells = vec![if active { "*" } else { "" }.to_owned()];
        for column in &columns {
            cells.push(row.get(column).map(scalar_text).unwrap_or_default());
        }
        if let Some(key) = pose_key {
            cells.push(
                pose_numbers(row.get(key))
                    .map(pose_text)
                    .unwrap_or_default(),
            );
        }
        table.push(cells);
    }
    let widths: Vec<usize> = (0..table[0].len())
        .map(|i| {
            table
                .iter()
                .map(|r| r.get(i).map_or(0, |c| c.chars().count()))
                .max()
                .unwrap_or(0)
        })
        .collect();
    table
        .iter()
        .map(|row| {
            let line: Vec<String> = row
                .iter()
                .zip(&widths)
                .map(|(cell, &w)| format!("{cell:<w$}"))
                .collect();
            format!("{}\n", line.join("  ").trim_end())
        })
        .collect()
}

/// One value on one line: strings bare, poses as numbers with units, the rest as JSON.
fn scalar_text(value: &Value) -> String {
    match value {
        Value::String(s) => clip(s, 200),
        Value::Null => "-".to_owned(),
        other => match pose_numbers(Some(other)) {
            Some(pose) => pose_text(pose),
            None => clip(&other.to_string(), 200),
        },
    }
}

fn clip(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        Some((end, _)) => format!("{}...", &text[..end]),
        None => text.to_owned(),
    }
}

/// Any result: nothing for `null` or `{}`, aligned `key  value` rows for an object (members
/// of nested objects as `key.member`, one level deep), the value itself otherwise.
pub fn format_value(value: &Value) -> String {
    match value {
        Value::Null => String::new(),
        Value::Object(object) => {
            let mut rows: Vec<(String, String)> = Vec::new();
            for (key, value) in object {
                match value {
                    Value::Object(inner) if pose_numbers(Some(value)).is_none() => {
                        for (member, v) in inner {
                            rows.push((format!("{key}.{member}"), scalar_text(v)));
                        }
                    }
                    other => rows.push((key.clone(), scalar_text(other))),
                }
            }
            aligned(&rows)
        }
        other => format!("{}\n", scalar_text(other)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use serde_json::json;

    fn campaign(phase: Phase, samples: usize) -> CampaignStatus {
        CampaignStatus {
            id: "c-0003".into(),
            name: "default".into(),
            phase,
            placement: 1,
            placement_name: "P2".into(),
            placements: 3,
            samples,
            planned: 21,
            reason: None,
            prediction: None,
        }
    }

    fn status(campaign: Option<CampaignStatus>) -> Status {
        Status {
            robot: "ready".into(),
            sensor: "ready".into(),
            campaign,
            active_calibration: Some("cal-0002".into()),
        }
    }

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        ctl: CtlArgs,
    }

    #[test]
    fn arguments_parse_into_commands() {
        let cli =
            Cli::try_parse_from(["ctl", "--json", "start", "night", "--follow"]).expect("parses");
        assert!(cli.ctl.json);
        assert_eq!(cli.ctl.connect, DEFAULT_CONNECT);
        assert_eq!(
            cli.ctl.command.to_command(),
            Some(Command::Start {
                campaign: Some("night".into())
            })
        );
        assert!(cli.ctl.command.follows());
        let cli = Cli::try_parse_from(["ctl", "teach", "P2", "--connect", "10.0.0.2:7411"])
            .expect("parses");
        assert_eq!(cli.ctl.connect, "10.0.0.2:7411");
        assert_eq!(
            cli.ctl.command.to_command(),
            Some(Command::Teach {
                placement: "P2".into()
            })
        );
        assert!(Cli::try_parse_from(["ctl", "rollback"]).is_err());
        let cli = Cli::try_parse_from(["ctl", "watch"]).expect("parses");
        assert_eq!(cli.ctl.command.to_command(), None);
    }

    #[test]
    fn status_is_a_few_aligned_lines() {
        let text = format_status(&status(Some(campaign(Phase::WaitingForJig, 14))));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "robot        ready");
        assert!(lines.contains(&"phase        waiting for jig"), "{text}");
        assert!(lines.contains(&"placement    2/3 P2"), "{text}");
        assert!(lines.contains(&"samples      14/21"), "{text}");
        assert!(lines.contains(&"calibration  cal-0002"), "{text}");
        let idle = format_status(&status(None));
        assert!(idle.contains("campaign     none"), "{idle}");
    }

    /// A real solve report of the simulated cell, as the engine stores and answers it.
    fn campaign_result(params: &[&str]) -> CampaignResult {
        let cell = crate::core::sim::SimCell::new(&Default::default()).unwrap();
        let dataset = crate::format::dataset::Dataset::new(cell.seeded_dataset().unwrap());
        let robot = &dataset.data.robot_nominal;
        let opts = crate::solve::SolveOptions {
            params: params
                .iter()
                .map(|p| crate::core::identify::ParamId::parse(p, robot).unwrap())
                .collect(),
            ..Default::default()
        };
        let report = crate::solve::solve(&dataset, &opts).unwrap().report;
        CampaignResult {
            campaign: "c-0003".into(),
            result: crate::daemon::records::ResultFile::new("c-0003".into(), report),
        }
    }

    #[test]
    fn result_shows_the_sensor_pose_table_with_std_and_the_robot() {
        let result = campaign_result(&["x", "y", "z", "rx", "ry", "rz", "alpha4"]);
        // Read back from the wire as the daemon sends it.
        let wire = serde_json::to_value(Reply::Result(Box::new(result.clone()))).unwrap();
        let command = Command::Result { campaign: None };
        let typed = Reply::from_wire(&command, wire).expect("the engine's shape");
        let text = format_reply(&command, &typed);
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines[0].contains("x mm") && lines[0].contains("rz deg"),
            "{text}"
        );
        let s = result.result.report.sensor;
        let sensor: Vec<&str> = lines[1].split_whitespace().collect();
        assert_eq!(sensor[0], "sensor");
        assert_eq!(sensor[3], format!("{:.4}", s.z), "{text}");
        assert!(lines[2].starts_with("± std"), "{text}");
        let rows: Vec<Vec<&str>> = lines
            .iter()
            .map(|l| l.split_whitespace().collect())
            .collect();
        for expected in [vec!["campaign", "c-0003"], vec!["method", "ml"]] {
            assert!(rows.contains(&expected), "{expected:?} in\n{text}");
        }
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("alpha4") && l.contains("± ") && l.ends_with("deg")),
            "{text}"
        );
        // Another shape is refused by name, not guessed at.
        let e = Reply::from_wire(&command, json!({"campaign": "c-1", "sensor": {}})).unwrap_err();
        assert!(e.to_string().contains("result"), "{e}");
    }

    #[test]
    fn history_marks_the_active_calibration() {
        let pose = json!({"x": 1.5, "y": -2.25, "z": 150.0, "rx": 0.1, "ry": -0.2, "rz": 90.0});
        let history = json!({
            "active": "cal-0002",
            "calibrations": [
                {"format": "scpcal.calibration/1", "id": "cal-0002", "campaign": "c-0003",
                 "accepted_unix_s": 1714644000, "pose_convention": "trans-rz-ry-rx",
                 "t_flange_sensor": pose, "method": "ml"},
                {"format": "scpcal.calibration/1", "id": "cal-0001", "campaign": "c-0001",
                 "accepted_unix_s": 1711962000, "pose_convention": "trans-rz-ry-rx",
                 "t_flange_sensor": pose, "method": "seed"}
            ]
        });
        let text = format_history(&history);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert!(
            lines[0].contains("campaign") && lines[0].contains("t_flange_sensor"),
            "{text}"
        );
        assert!(!lines[0].contains("format"), "{text}");
        assert!(lines[1].starts_with("*  "), "{text}");
        assert!(lines[1].contains("cal-0002"), "{text}");
        assert!(
            lines[1].contains("1.500 -2.250 150.000 mm, 0.1000 -0.2000 90.0000 deg"),
            "{text}"
        );
        assert!(
            lines[2].starts_with("   ") && lines[2].contains("cal-0001"),
            "{text}"
        );
        // A plain array with per-row flags works too.
        let text = format_history(&json!([
            {"id": "cal-0002", "active": false},
            {"id": "cal-0001", "active": true}
        ]));
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[2].starts_with("*  cal-0001"), "{text}");
        assert_eq!(
            format_history(&json!({"active": null, "calibrations": []})),
            "no calibrations\n"
        );
    }

    #[test]
    fn progress_line_follows_samples_and_phases() {
        let mut progress = Progress::default();
        progress.apply(&StreamLine::Status(Box::new(status(Some(campaign(
            Phase::Measuring,
            7,
        ))))));
        let line = progress.line();
        assert!(line.contains("measuring"), "{line}");
        assert!(line.contains("samples 7/21"), "{line}");
        assert!(line.contains(" 33%"), "{line}");
        progress.apply(&StreamLine::Engine(Event::Sample {
            campaign: "c-0003".into(),
            id: "s8".into(),
            samples: 8,
            planned: 21,
        }));
        assert!(progress.line().contains("samples 8/21"));
        // A sample of another campaign changes nothing.
        progress.apply(&StreamLine::Engine(Event::Sample {
            campaign: "c-9999".into(),
            id: "s1".into(),
            samples: 1,
            planned: 5,
        }));
        assert!(progress.line().contains("samples 8/21"));
        let notices = progress.apply(&StreamLine::Engine(Event::Phase {
            campaign: "c-0003".into(),
            phase: Phase::WaitingForJig,
            reason: None,
        }));
        assert_eq!(notices.len(), 1, "{notices:?}");
        assert!(notices[0].contains("continue"), "{notices:?}");
        assert!(progress.line().contains("waiting for jig"));
        let notices = progress.apply(&StreamLine::Lagged { missed: 5 });
        assert!(notices[0].contains("5 events missed"));
    }

    #[test]
    fn following_stops_only_after_the_campaign_moved_on() {
        let mut progress = Progress::default();
        progress.apply(&StreamLine::Status(Box::new(status(Some(campaign(
            Phase::WaitingForJig,
            7,
        ))))));
        progress.mark_baseline();
        assert!(
            !progress.needs_operator(),
            "still the state before `continue`"
        );
        let mut next_placement = campaign(Phase::WaitingForJig, 7);
        next_placement.placement = 2;
        progress.apply(&StreamLine::Status(Box::new(status(Some(next_placement)))));
        assert!(!progress.needs_operator(), "the phase has not changed yet");
        let mut measuring = campaign(Phase::Measuring, 7);
        measuring.placement = 2;
        measuring.placement_name = "P3".into();
        progress.apply(&StreamLine::Status(Box::new(status(Some(
            measuring.clone(),
        )))));
        assert!(!progress.needs_operator());
        measuring.phase = Phase::AwaitingDecision;
        progress.apply(&StreamLine::Status(Box::new(status(Some(measuring)))));
        assert!(progress.needs_operator());
    }

    #[test]
    fn plain_output_prints_each_progress_line_once_and_live_output_redraws() {
        let mut plain = Output::new(Vec::new(), false);
        plain.progress("a").expect("write");
        plain.progress("a").expect("write");
        plain.progress("b").expect("write");
        plain.finish().expect("write");
        assert_eq!(
            String::from_utf8(plain.into_inner()).expect("utf-8"),
            "a\nb\n"
        );
        let mut live = Output::new(Vec::new(), true);
        live.progress("a").expect("write");
        live.notice("note").expect("write");
        live.progress("a").expect("write");
        live.finish().expect("write");
        assert_eq!(
            String::from_utf8(live.into_inner()).expect("utf-8"),
            "\r\x1b[Ka\r\x1b[Knote\n\r\x1b[Ka\n"
        );
    }

    #[test]
    fn other_replies_say_ok_and_list_their_fields() {
        let pose = json!({"x": 1.5, "y": -2.25, "z": 150.0, "rx": 0.1, "ry": -0.2, "rz": 90.0});
        let read = |command: &Command, wire: Value| {
            let typed = Reply::from_wire(command, wire).expect("the engine's shape");
            format_reply(command, &typed)
        };
        let teach = Command::Teach {
            placement: "P1".into(),
        };
        assert_eq!(
            read(&teach, json!({"placement": "P1", "joints_deg": [0.0, 1.0]})),
            "teach: ok\njoints_deg  [0.0,1.0]\nplacement   P1\n"
        );
        let accepted = json!({"calibration": "cal-0003", "t_flange_sensor": pose});
        assert_eq!(
            read(&Command::Accept, accepted),
            "accept: ok\ncalibration      cal-0003\n\
             t_flange_sensor  1.500 -2.250 150.000 mm, 0.1000 -0.2000 90.0000 deg\n"
        );
        assert_eq!(
            read(&Command::Abort, json!({"aborted": true, "stop_sent": true})),
            "abort: ok\naborted    true\nstop_sent  true\n"
        );
        assert!(Reply::from_wire(&Command::Accept, Value::Null).is_err());
    }

    #[test]
    fn exit_codes_tell_refusal_from_unreachable() {
        let refused = CtlError::Client(ClientError::Refused(
            crate::daemon::operator::protocol::WireError::new(
                crate::daemon::operator::protocol::ErrorCode::WrongPhase,
                "measuring",
            ),
        ));
        assert_eq!(refused.exit_code(), 1);
        assert_eq!(CtlError::Client(ClientError::Closed).exit_code(), 3);
    }
}

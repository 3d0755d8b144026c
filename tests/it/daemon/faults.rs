//! The fault-injection suite: every fault at every phase of a campaign, against the mock cell
//! over real sockets (and, for the robot faults a serial line can show, over a pseudo-terminal).
//!
//! Each cell of the matrix runs a short campaign on its own mock cell and in-process daemon,
//! switches the fault on at an exact point of the conversation (a hook in the mock robot or
//! sensor, or the test reacting to a phase event), and asserts:
//! - the campaign pauses with a reason naming the fault, or rides a transient fault out
//!   (retried, never paused), or is not affected (no device in use in that phase);
//! - nothing moves while it is paused: no MOVE while the controller's state is unknown, and
//!   no MOVE is ever sent twice on the daemon's own initiative (after a reconnect or not);
//! - every sample reported saved is on disk, at the pause and at the end;
//! - after the fault clears, `resume` re-checks the controller (an `ID` and a `STATE` before
//!   the next MOVE) and the campaign finishes.
//!
//! The table of outcomes is printed to stderr and written to `target/fault-table.md`.

use crate::harness::*;
use scpcal::core::jig::StringId;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::mock::cell::MockCell;
use scpcal::mock::robot::{MockRobot, MockRobotState};
use scpcal::mock::sensor::MockSensorFaults;
use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    RobotLinkDropped,
    RobotSilent,
    RobotGarbage,
    EStop,
    ErrorCode,
    NeverSettles,
    SensorLinkDropped,
    SensorSilent,
    MissedTrigger,
    CorruptFrame,
    MissingString,
    DiskWriteFailure,
}

const FAULTS: [Fault; 12] = [
    Fault::RobotLinkDropped,
    Fault::RobotSilent,
    Fault::RobotGarbage,
    Fault::EStop,
    Fault::ErrorCode,
    Fault::NeverSettles,
    Fault::SensorLinkDropped,
    Fault::SensorSilent,
    Fault::MissedTrigger,
    Fault::CorruptFrame,
    Fault::MissingString,
    Fault::DiskWriteFailure,
];

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Fault::RobotLinkDropped => "robot link dropped",
            Fault::RobotSilent => "robot stops answering",
            Fault::RobotGarbage => "garbage on the robot line",
            Fault::EStop => "e-stop",
            Fault::ErrorCode => "controller fault code",
            Fault::NeverSettles => "motion never settles",
            Fault::SensorLinkDropped => "sensor link dropped",
            Fault::SensorSilent => "sensor stops answering",
            Fault::MissedTrigger => "missed trigger",
            Fault::CorruptFrame => "corrupt profile frame",
            Fault::MissingString => "string missing from the profile",
            Fault::DiskWriteFailure => "disk write failure",
        })
    }
}

/// Where in the campaign the fault is switched on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum At {
    /// Before `start` (devices), or at the first robot request of the preflight (disk).
    Preflight,
    /// As the MOVE to the second pose arrives.
    Moving,
    /// At the first STATE poll after that move has arrived (the host is counting settled
    /// reads).
    Settling,
    /// As the trigger for the second pose arrives.
    Triggering,
    /// When the identification starts (the disk fault: the write of its result).
    Identifying,
    /// While the campaign waits for the jig to be moved, before `continue`.
    WaitingForOperator,
}

const PHASES: [At; 6] = [
    At::Preflight,
    At::Moving,
    At::Settling,
    At::Triggering,
    At::Identifying,
    At::WaitingForOperator,
];

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            At::Preflight => "preflight",
            At::Moving => "moving",
            At::Settling => "settling",
            At::Triggering => "triggering",
            At::Identifying => "identifying",
            At::WaitingForOperator => "waiting for the operator",
        })
    }
}

/// What the specification asks of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    /// Paused, with a reason containing one of these words.
    Pause(&'static [&'static str]),
    /// Retried by the links: finished without a pause.
    Recover,
    /// No device is used in this phase: finished without a pause, nothing moved meanwhile.
    Unaffected,
}

fn persistent_words(fault: Fault) -> Option<&'static [&'static str]> {
    Some(match fault {
        Fault::RobotLinkDropped => &["robot: link", "robot: could not connect", "robot: MOVE may"],
        // While settling the guard names the lost link and why: "robot: link to ... lost: no
        // reply to STATE ...".
        Fault::RobotSilent => &["robot: no reply", "lost: no reply", "robot: MOVE may"],
        Fault::EStop => &["e-stop", "emergency stop"],
        Fault::ErrorCode => &["fault 7"],
        Fault::NeverSettles => &["not settled"],
        Fault::SensorLinkDropped => &["link losses", "sensor at 127.0.0.1", "sensor: cannot"],
        Fault::SensorSilent => &["unanswered", "did not answer"],
        Fault::MissingString => &["does not see the jig", "quality gate"],
        Fault::DiskWriteFailure => &["cannot save", "cannot persist"],
        Fault::RobotGarbage | Fault::MissedTrigger | Fault::CorruptFrame => return None,
    })
}

fn expect(fault: Fault, at: At) -> Expect {
    match (fault, at) {
        (Fault::DiskWriteFailure, At::Identifying) => Expect::Pause(&["cannot save the result"]),
        (_, At::Identifying) => Expect::Unaffected,
        // Garbage in front of the MOVE's reply: the reply is lost, and a MOVE is never resent.
        (Fault::RobotGarbage, At::Moving) => Expect::Pause(&["MOVE may or may not"]),
        _ => match persistent_words(fault) {
            Some(words) => Expect::Pause(words),
            None => Expect::Recover,
        },
    }
}

/// What happened in one cell.
#[derive(Debug, Clone)]
struct Outcome {
    fault: Fault,
    at: At,
    link: RobotLink,
    /// The pause reason (None: no pause).
    paused: Option<String>,
    samples: usize,
    planned: usize,
}

impl Outcome {
    /// The cell of the table: what happened, in a few words taken from the actual reason.
    fn short(&self) -> String {
        match (&self.paused, expect(self.fault, self.at)) {
            (Some(reason), _) => format!("paused: {} → resumed → done", label(reason)),
            (None, Expect::Unaffected) => "unaffected → done".into(),
            (None, _) => "retried → done".into(),
        }
    }
}

/// A few words for a pause reason: what was detected, and what happened to the motion.
fn label(reason: &str) -> String {
    let has = |w: &str| reason.contains(w);
    let what = if has("MOVE may or may not") {
        "MOVE unconfirmed"
    } else if has("robot: no reply") || has("lost: no reply") {
        "no reply"
    } else if has("robot: link") || has("robot: could not connect") {
        "link lost"
    } else if has("emergency stop") || has("e-stopped") {
        "e-stop"
    } else if has("fault 7") {
        "fault 7"
    } else if has("not settled") {
        "not settled"
    } else if has("did not answer") || (has("unanswered") && !has(" 0 unanswered")) {
        "sensor silent"
    } else if has("link losses") || has("sensor: the link") || has("sensor: cannot") {
        "sensor link lost"
    } else if has("does not see the jig") {
        "jig not seen"
    } else if has("quality gate in a row") {
        "2 poses fail the gate"
    } else if has("cannot save sample") {
        "sample not saved"
    } else if has("cannot save the result") {
        "result not saved"
    } else if has("cannot persist") {
        "record not saved"
    } else {
        "other"
    };
    let stop = if has("STOP could not be delivered") {
        ", STOP failed"
    } else if has("STOP was") {
        ", STOP sent"
    } else {
        ""
    };
    format!("{what}{stop}")
}

/// The state directory's blocked temporary files. `write_atomic` writes `.<name>.tmp<pid>` next
/// to the file and renames it over; a directory of that name makes the create fail with
/// EISDIR, for root too (chmod would not stop root), and leaves the real files untouched.
fn temp_blockers(state: &Path, campaign: &str, names: &[&str]) -> Vec<PathBuf> {
    names
        .iter()
        .map(|n| {
            state
                .join("campaigns")
                .join(campaign)
                .join(format!(".{n}.tmp{}", std::process::id()))
        })
        .collect()
}

/// Everything needed to switch the fault on and off from a hook or from the test.
#[derive(Clone)]
struct Switch {
    fault: Fault,
    robot: MockRobot,
    sensor: MockSensorFaults,
    state: PathBuf,
    /// Files whose replacement the disk fault blocks (`campaign.json` etc.).
    disk_files: &'static [&'static str],
    fired: Arc<AtomicBool>,
}

impl Switch {
    /// The newest campaign directory (read without writing anything).
    fn campaign_dir_id(&self) -> Option<String> {
        std::fs::read_dir(self.state.join("campaigns"))
            .ok()?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .max()
    }

    /// Switches the fault on. `robot` is the controller's state when called from the robot's
    /// own hook (its lock is held then).
    fn on(&self, robot: Option<&mut MockRobotState>, at: At) {
        self.fired.store(true, Ordering::SeqCst);
        let with = |f: &mut dyn FnMut(&mut MockRobotState)| match robot {
            Some(s) => f(s),
            None => self.robot.with_state(|s| f(s)),
        };
        match self.fault {
            Fault::RobotLinkDropped => {
                with(&mut |s| s.script.refuse_links = true);
            }
            Fault::RobotSilent => with(&mut |s| s.script.silent = true),
            Fault::RobotGarbage => with(&mut |s| {
                // No line end: the garbage runs into the reply and damages it.
                s.script.garbage_before_next_reply = Some(b"\x00\x13~~noise~~".to_vec())
            }),
            Fault::EStop => with(&mut |s| {
                if at == At::Moving {
                    s.script.estop_during_next_move = Some(Duration::from_millis(5));
                } else {
                    s.estop = true;
                    s.servo_on = false;
                    s.halt(tokio::time::Instant::now());
                }
            }),
            Fault::ErrorCode => with(&mut |s| {
                s.fault_code = 7;
                s.halt(tokio::time::Instant::now());
            }),
            Fault::NeverSettles => with(&mut |s| {
                if at == At::Settling {
                    s.start_hunting(tokio::time::Instant::now());
                } else {
                    s.script.never_settle = true;
                }
            }),
            Fault::SensorLinkDropped => {
                self.sensor.refuse_connections(true);
                if at == At::Triggering {
                    // This trigger is never answered: the link goes down under it.
                    self.sensor.miss_triggers(1);
                }
                self.sensor.drop_link();
            }
            Fault::SensorSilent => self.sensor.set_silent(true),
            Fault::MissedTrigger => self.sensor.miss_triggers(1),
            Fault::CorruptFrame => self.sensor.corrupt_replies(1),
            Fault::MissingString => self.sensor.missing_string(Some(StringId::B)),
            Fault::DiskWriteFailure => {
                if let Some(id) = self.campaign_dir_id() {
                    for p in temp_blockers(&self.state, &id, self.disk_files) {
                        let _ = std::fs::create_dir_all(p);
                    }
                }
            }
        }
    }

    /// Switches the fault off (the operator fixed the cell) and removes the hooks.
    fn off(&self) {
        self.robot.on_request(None);
        self.sensor.on_trigger(None);
        self.robot.with_state(|s| {
            s.script = Default::default();
            s.estop = false;
            s.servo_on = true;
            s.fault_code = 0;
            s.halt(tokio::time::Instant::now());
        });
        self.sensor.refuse_connections(false);
        self.sensor.set_silent(false);
        self.sensor.miss_triggers(0);
        self.sensor.corrupt_replies(0);
        self.sensor.missing_string(None);
        if let Some(id) = self.campaign_dir_id() {
            for p in temp_blockers(
                &self.state,
                &id,
                &["campaign.json", "dataset.json", "result.json"],
            ) {
                let _ = std::fs::remove_dir(p);
            }
        }
    }
}

/// One request as the mock robot saw it.
type Log = Arc<Mutex<Vec<&'static str>>>;

/// Arms the hooks that switch the fault on at `at`, and a log of every robot request.
fn arm(switch: &Switch, at: At, log: &Log) {
    let (s, log_r) = (switch.clone(), log.clone());
    let mut moves = 0u32;
    let mut first_request = true;
    let mut done = false;
    switch.robot.on_request(Some(Box::new(move |req, state| {
        let v = req.verb();
        log_r.lock().unwrap().push(v);
        if v == "MOVE" {
            moves += 1;
        }
        if done {
            return;
        }
        let fire = match at {
            At::Preflight => first_request && s.fault == Fault::DiskWriteFailure,
            At::Identifying => first_request && s.fault == Fault::DiskWriteFailure,
            // A fault code appears while the robot moves; everything else as the MOVE arrives.
            At::Moving if s.fault == Fault::ErrorCode => {
                v == "STATE" && moves == 2 && state.in_motion()
            }
            At::Moving => v == "MOVE" && moves == 2,
            At::Settling => v == "STATE" && moves == 2 && !state.in_motion(),
            At::Triggering | At::WaitingForOperator => false,
        };
        first_request = false;
        if fire {
            done = true;
            if s.fault == Fault::RobotLinkDropped {
                // The link carrying this request goes down after it is executed.
                state.script.drop_link_on = Some(v);
            }
            s.on(Some(state), at);
        }
    })));
    if at == At::Triggering {
        let (s, robot) = (switch.clone(), switch.robot.clone());
        let mut done = false;
        switch.sensor.on_trigger(Some(Box::new(move |_| {
            if !done && robot.counters().moves_received >= 2 {
                done = true;
                if s.fault == Fault::RobotLinkDropped {
                    s.robot.drop_links();
                }
                s.on(None, at);
            }
        })));
    }
}

/// Runs one cell: a quick campaign with `fault` switched on at `at`.
async fn run_cell(fault: Fault, at: At, link: RobotLink) -> Result<Outcome, String> {
    let cell = start_cell(3000.0, link == RobotLink::Pty).await;
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let mut raw = config(&cell, dir.path(), link);
    raw.links.robot.settle.deadline_ms = 600;
    let daemon = Daemon::start(raw).await;
    let switch = Switch {
        fault,
        robot: cell.robot.clone(),
        sensor: cell.sensor.faults(),
        state: dir.path().to_path_buf(),
        disk_files: if at == At::Identifying {
            &["result.json"]
        } else {
            &["campaign.json", "dataset.json", "result.json"]
        },
        fired: Arc::new(AtomicBool::new(false)),
    };
    let log: Log = Arc::new(Mutex::new(Vec::new()));
    arm(&switch, at, &log);
    if at == At::Preflight && fault != Fault::DiskWriteFailure {
        switch.on(None, at);
        if fault == Fault::RobotLinkDropped {
            cell.robot.drop_links();
        }
    }
    let result = drive_cell(&cell, &daemon, &switch, at, &log).await;
    daemon.stop().await;
    result.map_err(|e| format!("{fault} at {at} ({link:?}): {e}"))
}

async fn drive_cell(
    cell: &MockCell,
    daemon: &Daemon,
    switch: &Switch,
    at: At,
    log: &Log,
) -> Result<Outcome, String> {
    let fault = switch.fault;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = control
        .call(Command::Start {
            campaign: Some(QUICK.into()),
        })
        .await
        .map_err(|e| format!("start: {e}"))?["campaign"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    let mut paused = None;
    let mut resumed_at = None;
    let mut waited = false;
    let mut moves_at_injection = None;
    loop {
        let event = events.next().await.ok_or("the event stream ended")?;
        let Event::Phase { phase, reason, .. } = event else {
            continue;
        };
        match phase {
            Phase::Identifying
                if at == At::Identifying
                    && fault != Fault::DiskWriteFailure
                    && !switch.fired.load(Ordering::SeqCst) =>
            {
                switch.on(None, at);
                if fault == Fault::RobotLinkDropped {
                    cell.robot.drop_links();
                }
                moves_at_injection = Some(cell.robot.counters().moves_received);
            }
            Phase::WaitingForJig => {
                if at == At::WaitingForOperator && !waited {
                    waited = true;
                    switch.on(None, at);
                    if fault == Fault::RobotLinkDropped {
                        cell.robot.drop_links();
                    }
                    // Watched on the wire from here to the operator's `continue`: the
                    // daemon's own status round trip and the jig's move happen in between.
                    let moves = cell.robot.counters().moves_received;
                    let _ = status(&mut control).await;
                    cell.next_placement().ok_or("no next placement")?;
                    if cell.robot.counters().moves_received != moves {
                        return Err("the robot moved while waiting for the operator".into());
                    }
                } else {
                    cell.next_placement().ok_or("no next placement")?;
                }
                control
                    .call(Command::Continue)
                    .await
                    .map_err(|e| format!("continue: {e}"))?;
            }
            Phase::Paused if paused.is_none() => {
                let reason = reason.unwrap_or_default();
                check_pause(
                    cell,
                    daemon,
                    &mut control,
                    &events,
                    &id,
                    fault,
                    &reason,
                    log,
                )
                .await?;
                paused = Some(reason);
                switch.off();
                let robot_log = log.clone();
                cell.robot.on_request(Some(Box::new(move |req, _| {
                    robot_log.lock().unwrap().push(req.verb());
                })));
                resumed_at = Some(log.lock().unwrap().len());
                control
                    .call(Command::Resume)
                    .await
                    .map_err(|e| format!("resume: {e}"))?;
            }
            Phase::Paused => {
                return Err(format!(
                    "paused again after the fault cleared: {reason:?} (first: {paused:?})"
                ))
            }
            Phase::AwaitingDecision => break,
            Phase::Failed | Phase::Aborted | Phase::Interrupted => {
                return Err(format!("the campaign ended {phase:?}: {reason:?}"))
            }
            _ => {}
        }
    }
    if !switch.fired.load(Ordering::SeqCst) {
        return Err("the fault was never switched on".into());
    }
    if let Some(before) = moves_at_injection {
        if cell.robot.counters().moves_received != before {
            return Err("the robot moved during the identification".into());
        }
    }
    switch.off();
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    let on_disk = sample_ids(&dataset);
    let reported: BTreeSet<String> = events.saved.iter().cloned().collect();
    if !reported.is_subset(&on_disk) {
        return Err(format!(
            "samples lost: reported {reported:?}, on disk {on_disk:?}"
        ));
    }
    if on_disk.len() + record.skipped.len() != record.planned() {
        return Err(format!(
            "not every pose measured or skipped: {} + {:?} of {}",
            on_disk.len(),
            record.skipped,
            record.planned()
        ));
    }
    if let Some(from) = resumed_at {
        check_recheck_after_resume(log, from)?;
    }
    Ok(Outcome {
        fault,
        at,
        link: RobotLink::Tcp,
        paused,
        samples: on_disk.len(),
        planned: record.planned(),
    })
}

/// At a pause: nothing moves, no MOVE was sent twice, the samples are on disk, the device in
/// trouble is shown as such.
#[allow(clippy::too_many_arguments)]
async fn check_pause(
    cell: &MockCell,
    daemon: &Daemon,
    control: &mut scpcal::daemon::operator::OperatorClient,
    events: &Events,
    id: &str,
    fault: Fault,
    reason: &str,
    log: &Log,
) -> Result<(), String> {
    // Watched on the wire from the pause to the end of these checks, just before the operator's
    // `resume` (the status round trip below included).
    let moves = cell.robot.counters().moves_received;
    let targets = move_targets(cell);
    for (i, t) in targets.iter().enumerate() {
        if targets[..i].iter().any(|u| max_diff(t, u) < 1e-9) {
            return Err(format!(
                "MOVE {i} was sent twice before any resume: {targets:?}"
            ));
        }
    }
    // Every MOVE came right after a STATE that allowed it.
    let log = log.lock().unwrap().clone();
    for (i, v) in log.iter().enumerate() {
        if *v == "MOVE" && (i == 0 || log[i - 1] != "STATE") {
            return Err(format!("a MOVE without a STATE right before it: {log:?}"));
        }
    }
    let (_, dataset) = on_disk(&daemon.state_dir, id);
    let reported: BTreeSet<String> = events.saved.iter().cloned().collect();
    if !reported.is_subset(&sample_ids(&dataset)) {
        return Err(format!("at the pause, samples lost: {reported:?}"));
    }
    let status = status(control).await;
    let device = match fault {
        Fault::RobotLinkDropped | Fault::RobotSilent => Some(&status.robot),
        Fault::SensorLinkDropped | Fault::SensorSilent => Some(&status.sensor),
        _ => None,
    };
    if let Some(d) = device {
        if !d.starts_with("error: ") {
            return Err(format!("the device status says {d:?} after {reason}"));
        }
    }
    // A controller that cannot move says why in the robot's status too, not just `connected`.
    let says = |words: &[&str]| words.iter().any(|w| status.robot.contains(w));
    let robot_status_ok = match fault {
        Fault::EStop => says(&["e-stopped", "emergency stop"]),
        Fault::ErrorCode => says(&["fault 7"]),
        _ => true,
    };
    if !robot_status_ok {
        return Err(format!(
            "the robot status says {:?} after {reason}",
            status.robot
        ));
    }
    let campaign = status.campaign.ok_or("no campaign in the status")?;
    if campaign.phase != Phase::Paused || campaign.reason.as_deref() != Some(reason) {
        return Err(format!("status does not show the pause: {campaign:?}"));
    }
    if cell.robot.counters().moves_received != moves {
        return Err(format!("the robot was sent a MOVE while paused ({reason})"));
    }
    Ok(())
}

/// After the resume, the controller was identified and its state read before the next MOVE.
fn check_recheck_after_resume(log: &Log, from: usize) -> Result<(), String> {
    let log = log.lock().unwrap().clone();
    let tail = log.get(from..).unwrap_or_default();
    let Some(first_move) = tail.iter().position(|v| *v == "MOVE") else {
        return Ok(()); // nothing moved after the resume (only the identification was left)
    };
    let before = &tail[..first_move];
    match before.iter().position(|v| *v == "ID") {
        Some(id) if before[id..].contains(&"STATE") => Ok(()),
        _ => Err(format!(
            "the first MOVE after resume was not preceded by ID and STATE: {before:?}"
        )),
    }
}

fn cell_ok(outcome: &Outcome) -> Result<(), String> {
    match (expect(outcome.fault, outcome.at), &outcome.paused) {
        (Expect::Pause(words), Some(reason)) => {
            if words.iter().any(|w| reason.contains(w)) {
                Ok(())
            } else {
                Err(format!("pause reason {reason:?} names none of {words:?}"))
            }
        }
        (Expect::Pause(_), None) => Err("expected a pause, the campaign went on".into()),
        (Expect::Recover | Expect::Unaffected, Some(reason)) => {
            Err(format!("expected no pause, paused: {reason}"))
        }
        (Expect::Recover | Expect::Unaffected, None) => Ok(()),
    }
}

fn table(title: &str, rows: &[Fault], cols: &[At], outcomes: &[Outcome]) -> String {
    let mut out = format!("{title}\n\n| fault \\ phase |");
    for c in cols {
        out.push_str(&format!(" {c} |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(cols.len()));
    out.push('\n');
    for f in rows {
        out.push_str(&format!("| {f} |"));
        for c in cols {
            let cell = outcomes
                .iter()
                .find(|o| o.fault == *f && o.at == *c)
                .map_or("—".to_string(), Outcome::short);
            out.push_str(&format!(" {cell} |"));
        }
        out.push('\n');
    }
    out
}

fn reasons(outcomes: &[Outcome]) -> String {
    let mut out = String::from("\nPause reasons, as the operator sees them:\n\n");
    for o in outcomes {
        if let Some(r) = &o.paused {
            let mut r = r.clone();
            if r.len() > 220 {
                r.truncate(r.char_indices().nth(217).map_or(r.len(), |(i, _)| i));
                r.push_str("...");
            }
            out.push_str(&format!("- {} at {} ({:?}): {r}\n", o.fault, o.at, o.link));
        }
    }
    out
}

/// Runs `cells` four at a time.
async fn run_all(cells: Vec<(Fault, At, RobotLink)>) -> (Vec<Outcome>, Vec<String>) {
    let limit = Arc::new(tokio::sync::Semaphore::new(4));
    let mut set = tokio::task::JoinSet::new();
    for (i, (fault, at, link)) in cells.into_iter().enumerate() {
        let limit = limit.clone();
        set.spawn(async move {
            let _permit = limit.acquire_owned().await;
            let outcome = run_cell(fault, at, link).await;
            (i, fault, at, link, outcome)
        });
    }
    let mut outcomes = Vec::new();
    let mut failures = Vec::new();
    let mut done = Vec::new();
    while let Some(joined) = set.join_next().await {
        done.push(joined.expect("a cell task panicked"));
    }
    done.sort_by_key(|d| d.0);
    for (_, fault, at, link, outcome) in done {
        match outcome {
            Ok(mut o) => {
                o.link = link;
                if let Err(e) = cell_ok(&o) {
                    failures.push(format!("{fault} at {at} ({link:?}): {e}"));
                }
                outcomes.push(o);
            }
            Err(e) => failures.push(e),
        }
    }
    (outcomes, failures)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_fault_at_every_phase_pauses_or_recovers_and_resumes_to_the_end() {
    let mut cells = Vec::new();
    for f in FAULTS {
        for at in PHASES {
            cells.push((f, at, RobotLink::Tcp));
        }
    }
    // The robot faults a serial line can show, over the pseudo-terminal.
    let pty_faults = [
        Fault::RobotSilent,
        Fault::RobotGarbage,
        Fault::EStop,
        Fault::ErrorCode,
        Fault::NeverSettles,
    ];
    let pty_phases = [At::Moving, At::Settling];
    for f in pty_faults {
        for at in pty_phases {
            cells.push((f, at, RobotLink::Pty));
        }
    }
    let started = std::time::Instant::now();
    let total = cells.len();
    let (outcomes, failures) = run_all(cells).await;
    let tcp: Vec<Outcome> = outcomes
        .iter()
        .filter(|o| o.link == RobotLink::Tcp)
        .cloned()
        .collect();
    let pty: Vec<Outcome> = outcomes
        .iter()
        .filter(|o| o.link == RobotLink::Pty)
        .cloned()
        .collect();
    let mut report = table(
        "Fault injection, robot over TCP (each cell: a campaign of 9 poses on the mock cell)",
        &FAULTS,
        &PHASES,
        &tcp,
    );
    report.push('\n');
    report.push_str(&table(
        "Robot faults over the pseudo-terminal serial link",
        &pty_faults,
        &pty_phases,
        &pty,
    ));
    report.push_str(&reasons(&outcomes));
    report.push_str(&format!(
        "\n{} cells, {} failed, in {:.1} s; samples kept in every cell: {}\n",
        total,
        failures.len(),
        started.elapsed().as_secs_f64(),
        outcomes
            .iter()
            .map(|o| format!("{}/{}", o.samples, o.planned))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
            .join(", ")
    ));
    eprintln!("{report}");
    write_figure("fault-table.md", &report);
    assert!(
        failures.is_empty(),
        "{} cells failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

//! The fault rows through both KUKA paths: the daemon runs the quick campaign over
//! EthernetKRL (`kuka-eki`) and over KUKAVARPROXY (`kuka-kvp`) against the mock KUKA
//! controller (`src/mock/kuka/`, the shipped KRL programs' semantics on the mock cell's arm),
//! and each fault is switched on once the second move has reached the controller, as the UR
//! rows (`ur_daemon`) and the line matrix's "moving"/"settling" columns (`faults`) do.
//!
//! Each row asserts what the other protocols' rows assert:
//! - the campaign pauses with a reason naming the fault (the same words as `faults`'s
//!   `persistent_words`: "emergency stop", "servo is off", "not settled", "no reply", ...),
//!   or rides a transient fault out;
//! - nothing moves while it is paused, and no target was sent twice before the resume;
//! - every sample reported saved is on disk, and every planned pose is measured or skipped;
//! - after the fault clears, `resume` runs the campaign to its end.
//!
//! The table is printed and written to `target/kuka-fault-table.md`.

use crate::harness::*;
use scpcal::daemon::api::{Command, Phase};
use scpcal::daemon::config::RawConfig;
use scpcal::devices::robot::kuka::state::KukaMode;
use scpcal::devices::robot::kuka::{KukaEkiLink, KukaKvpLink};
use scpcal::devices::robot::LinkConfig;
use scpcal::mock::cell::MockCell;
use scpcal::mock::kuka::{MockKuka, MockKukaConfig};
use std::collections::BTreeSet;

/// The mock cell's arm at 100 %, deg/s (the daemon moves at 10 %).
const CELL_SPEED_DEG_S: f64 = 3000.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    Eki,
    Kvp,
}

impl Path {
    fn name(self) -> &'static str {
        match self {
            Path::Eki => "kuka-eki",
            Path::Kvp => "kuka-kvp",
        }
    }
}

/// The KUKA faults, switched on while the arm moves to (or settles at) the second pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum KukaFault {
    /// `$ALARM_STOP` falls: the e-stop circuit opens.
    EStop,
    /// `$PERI_RDY` falls: the drives are switched off.
    DrivesOff,
    /// `$STOPMESS`: a KSS stop message waits on the smartPAD.
    StopMessage,
    /// The controller sends nothing (EKI: no state documents; KVP: no answers).
    Silent,
    /// The link drops and the controller refuses new ones until the fault clears.
    LinkDropped,
    /// Bytes that are no message in front of the next state document / answer.
    Garbage,
    /// The arm hunts around the target and never settles.
    NeverSettles,
    /// The operator turns the mode selector to T1: the controller caps the speed; the settle
    /// deadline (20 s) covers the slower moves.
    T1,
    /// The same with the test's 2 s settle deadline, which a move at T1's speed outlasts.
    T1ShortDeadline,
}

const FAULTS: [KukaFault; 9] = [
    KukaFault::EStop,
    KukaFault::DrivesOff,
    KukaFault::StopMessage,
    KukaFault::Silent,
    KukaFault::LinkDropped,
    KukaFault::Garbage,
    KukaFault::NeverSettles,
    KukaFault::T1,
    KukaFault::T1ShortDeadline,
];

/// What a row must show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    /// Paused, the reason holding one of these words.
    Pause(&'static [&'static str]),
    /// Ridden out: the campaign ends without a pause.
    RiddenOut,
    /// Either, depending on where in the conversation the fault lands.
    PauseOrRiddenOut(&'static [&'static str]),
}

impl KukaFault {
    fn name(self) -> &'static str {
        match self {
            KukaFault::EStop => "e-stop ($ALARM_STOP)",
            KukaFault::DrivesOff => "drives off ($PERI_RDY)",
            KukaFault::StopMessage => "KSS stop message ($STOPMESS)",
            KukaFault::Silent => "controller silent",
            KukaFault::LinkDropped => "link dropped, reconnects refused",
            KukaFault::Garbage => "garbage before a message",
            KukaFault::NeverSettles => "motion never settles",
            KukaFault::T1 => "mode selector to T1 (settle deadline 20 s)",
            KukaFault::T1ShortDeadline => "mode selector to T1 (settle deadline 2 s)",
        }
    }

    /// The same outcomes as the line matrix's (`faults::persistent_words`), with KUKA's names
    /// for the controller's faults.
    fn expect(self, path: Path) -> Expect {
        match self {
            KukaFault::EStop => Expect::Pause(&["emergency stop", "e-stop"]),
            KukaFault::DrivesOff => Expect::Pause(&["servo is off"]),
            // KRL gives a stop message no number: the wires report it as fault 1, named.
            KukaFault::StopMessage => Expect::Pause(&["$STOPMESS"]),
            KukaFault::Silent => Expect::Pause(&["robot: no reply", "lost: no reply", "MOVE may"]),
            KukaFault::LinkDropped => {
                Expect::Pause(&["robot: link", "robot: could not connect", "robot: MOVE may"])
            }
            KukaFault::NeverSettles => Expect::Pause(&["not settled"]),
            // EthernetKRL has no framing to resynchronise on: a document that cannot be read
            // ends the link, and the program brakes when its channel drops (`scp_on_lost`), so
            // the move in progress is gone and is not sent again on the daemon's initiative.
            KukaFault::Garbage if path == Path::Eki => {
                Expect::Pause(&["robot: link", "EKI stream unusable", "MOVE may"])
            }
            // KUKAVARPROXY: a damaged answer costs the link (closed to resynchronise) and one
            // read. Where it lands decides the outcome, as in the line matrix: in front of the
            // answer to the MOVE (the `SCP_STATE` read for its ack), the move is unconfirmed
            // and not resent (the matrix's "moving" cell); in front of a later poll, the read
            // is retried on a fresh link and the target runs on (its "settling" cell; the
            // program's watchdog brakes only after 1 s without SCP_ALIVE).
            KukaFault::Garbage => Expect::PauseOrRiddenOut(&["MOVE may or may not"]),
            KukaFault::T1 => Expect::RiddenOut,
            // A move at T1's cap outlasts the deadline: not settled, STOP, paused; the
            // operator sets the mode back (or raises the deadline, docs/kuka.md) and resumes.
            KukaFault::T1ShortDeadline => Expect::Pause(&["not settled"]),
        }
    }

    fn on(self, cell: &MockCell, kuka: &MockKuka) {
        match self {
            KukaFault::EStop => cell.robot.with_state(|s| s.estop = true),
            KukaFault::DrivesOff => cell.robot.with_state(|s| s.servo_on = false),
            // Any non-zero fault code is a stop message to the KRL programs' report.
            KukaFault::StopMessage => cell.robot.with_state(|s| s.fault_code = 7),
            KukaFault::Silent => cell.robot.faults(|f| f.silent = true),
            KukaFault::LinkDropped => {
                cell.robot.faults(|f| f.refuse_links = true);
                cell.robot.drop_links();
            }
            KukaFault::Garbage => cell
                .robot
                .faults(|f| f.garbage_before_next_reply = Some(b"\x00\x13~~noise~~".to_vec())),
            KukaFault::NeverSettles => cell.robot.with_state(|s| {
                s.start_hunting(tokio::time::Instant::now());
                s.script.never_settle = true;
            }),
            KukaFault::T1 | KukaFault::T1ShortDeadline => kuka.set_mode(KukaMode::T1),
        }
    }

    /// The operator clears the fault (acknowledges the message, resets the e-stop, ...).
    fn off(self, cell: &MockCell, kuka: &MockKuka) {
        cell.robot.with_state(|s| {
            s.script = Default::default();
            s.estop = false;
            s.servo_on = true;
            s.fault_code = 0;
            s.halt(tokio::time::Instant::now());
        });
        kuka.set_mode(KukaMode::Aut);
    }
}

struct Row {
    fault: KukaFault,
    path: Path,
    outcome: String,
    reason: Option<String>,
}

fn kuka_config(
    cell: &MockCell,
    dir: &std::path::Path,
    path: Path,
    port: u16,
    fault: KukaFault,
) -> RawConfig {
    let mut raw = config(cell, dir, RobotLink::Tcp);
    raw.links.robot.link = match path {
        Path::Eki => LinkConfig::KukaEki(KukaEkiLink {
            port,
            ..KukaEkiLink::new("127.0.0.1")
        }),
        Path::Kvp => LinkConfig::KukaKvp(KukaKvpLink {
            port,
            ..KukaKvpLink::new("127.0.0.1")
        }),
    };
    raw.links.robot.settle.deadline_ms = if fault == KukaFault::T1 {
        20_000
    } else {
        2_000
    };
    raw
}

/// A few words for what the reason says, and what happened to the motion.
fn label(reason: &str) -> String {
    let has = |w: &str| reason.contains(w);
    let what = if has("MOVE may or may not") {
        "MOVE unconfirmed"
    } else if has("emergency stop") {
        "e-stop"
    } else if has("servo is off") {
        "drives off"
    } else if has("$STOPMESS") {
        "stop message"
    } else if has("no reply") {
        "no reply"
    } else if has("EKI stream unusable") {
        "EKI stream unusable"
    } else if has("robot: link") || has("could not connect") {
        "link lost"
    } else if has("not settled") {
        "not settled"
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

/// Runs the quick campaign over `path` with `fault` switched on once the second move has
/// reached the controller.
async fn run_row(path: Path, fault: KukaFault) -> Row {
    let cell = start_cell(CELL_SPEED_DEG_S, false).await;
    let kuka = MockKuka::new(cell.robot.clone(), MockKukaConfig::default());
    let (port, _server): (u16, Box<dyn Send>) = match path {
        Path::Eki => {
            let s = kuka.serve_eki().await.expect("EKI channel");
            (s.addr().port(), Box::new(s))
        }
        Path::Kvp => {
            let s = kuka.serve_kvp().await.expect("KUKAVARPROXY");
            (s.addr().port(), Box::new(s))
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(kuka_config(&cell, dir.path(), path, port, fault)).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    let what = format!("{} over {}", fault.name(), path.name());
    let robot = cell.robot.clone();
    until("the second move", || robot.counters().moves_received >= 2).await;
    let moves_at_fault = cell.robot.counters().moves_received;
    fault.on(&cell, &kuka);
    let end = drive(&mut events, &mut control, &cell).await;
    let (outcome, reason) = match (end, fault.expect(path)) {
        (End::Decision, Expect::RiddenOut | Expect::PauseOrRiddenOut(_)) => {
            ("ridden out → done".to_string(), None)
        }
        (End::Decision, Expect::Pause(words)) => {
            panic!("{what}: expected a pause naming one of {words:?}, the campaign went on")
        }
        (
            End::Stopped(Phase::Paused, Some(reason)),
            Expect::Pause(words) | Expect::PauseOrRiddenOut(words),
        ) => {
            assert!(
                words.iter().any(|w| reason.contains(w)),
                "{what}: the reason {reason:?} names none of {words:?}"
            );
            // Nothing moves while paused, observed at the wire from the pause to the
            // operator's resume; and no target went out twice.
            let window = NoMotionWindow::open(&cell, format!("{what}: paused"));
            let moves = cell.robot.counters().moves_received;
            assert!(!cell.robot.with_state(|s| s.in_motion()), "{what}");
            let targets = move_targets(&cell);
            for (i, t) in targets.iter().enumerate() {
                assert!(
                    !targets[..i].iter().any(|u| max_diff(t, u) < 1e-9),
                    "{what}: target {i} was sent twice before the resume: {targets:?}"
                );
            }
            assert!(moves >= moves_at_fault, "{what}");
            fault.off(&cell, &kuka);
            window.close(&cell);
            control.call(Command::Resume).await.expect("resume");
            let resumed = drive(&mut events, &mut control, &cell).await;
            assert_eq!(resumed, End::Decision, "{what}: after the resume");
            (
                format!("paused: {} → resumed → done", label(&reason)),
                Some(reason),
            )
        }
        (other, expect) => panic!("{what}: expected {expect:?}, ended {other:?}"),
    };
    if fault == KukaFault::T1 {
        // The KRL program ran the moves after the switch at T1's cap (14 deg/s of 3000).
        let capped = 100.0 * 14.0 / CELL_SPEED_DEG_S + 1e-9;
        let after: Vec<f64> = cell
            .robot
            .received_moves()
            .iter()
            .skip(moves_at_fault as usize)
            .map(|m| m.speed_pct)
            .collect();
        assert!(
            !after.is_empty() && after.iter().all(|s| *s <= capped),
            "{what}: speeds after T1 {after:?}"
        );
    }
    // Every sample reported saved is on disk; every planned pose measured or skipped.
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    let saved = sample_ids(&dataset);
    let reported: BTreeSet<String> = events.saved.iter().cloned().collect();
    assert!(
        reported.is_subset(&saved),
        "{what}: reported {reported:?}, on disk {saved:?}"
    );
    assert_eq!(
        saved.len() + record.skipped.len(),
        record.planned(),
        "{what}: not every pose measured or skipped"
    );
    daemon.stop().await;
    Row {
        fault,
        path,
        outcome,
        reason,
    }
}

async fn rows_of(path: Path) -> Vec<Row> {
    let mut rows = Vec::new();
    for fault in FAULTS {
        rows.push(run_row(path, fault).await);
    }
    rows
}

fn table(rows: &[Row]) -> String {
    let mut out = String::from(
        "| fault (KUKA), while moving to the second pose | kuka-eki | kuka-kvp |\n|---|---|---|\n",
    );
    for fault in FAULTS {
        let cell = |path| {
            rows.iter()
                .find(|r| r.fault == fault && r.path == path)
                .map_or("—".to_string(), |r| r.outcome.clone())
        };
        out.push_str(&format!(
            "| {} | {} | {} |\n",
            fault.name(),
            cell(Path::Eki),
            cell(Path::Kvp)
        ));
    }
    out.push_str("\nPause reasons, as the operator sees them:\n\n");
    for r in rows {
        if let Some(reason) = &r.reason {
            out.push_str(&format!(
                "- {} ({}): {reason}\n",
                r.fault.name(),
                r.path.name()
            ));
        }
    }
    out.push_str(&format!("\n{} rows\n", rows.len()));
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_kuka_fault_over_both_paths_pauses_or_is_ridden_out_and_resumes() {
    let (eki, kvp) = tokio::join!(rows_of(Path::Eki), rows_of(Path::Kvp));
    let rows: Vec<Row> = eki.into_iter().chain(kvp).collect();
    assert_eq!(rows.len(), 2 * FAULTS.len());
    let table = table(&rows);
    eprintln!("{table}");
    write_figure("kuka-fault-table.md", &table);
}

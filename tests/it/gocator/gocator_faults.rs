//! The campaign-level fault rows over the Gocator link: the daemon runs the quick campaign
//! with its sensor link speaking the Gocator Protocol to the mock Gocator (`src/mock/gocator/`,
//! the fault hooks `scpcal mock-cell --sensor-protocol gocator` drives: `sensor-silent`,
//! `drop-links`, `sensor-refuse`, `sensor-garbage`, `stale-frames`, `miss-triggers`,
//! `missing-string`, `aligned`), each fault switched on as the trigger for the second pose
//! arrives (the line matrix's "triggering" column, `tests/it/daemon/faults.rs`).
//!
//! Each row asserts what the other links' rows assert:
//! - the campaign pauses with a reason naming the fault (what the operator sees, quoted in the
//!   table), or the link rides a transient fault out (a trigger is safe to repeat);
//! - nothing moves from the pause until the operator's `resume` (a [`NoMotionWindow`] over the
//!   whole window), and no target was sent twice on the daemon's own initiative;
//! - every sample reported saved is on disk, every planned pose measured or skipped;
//! - after the fault clears, `resume` runs the campaign to its decision.
//!
//! The table is printed and written to `target/gocator-fault-table.md`; the README's fault
//! section carries its rows, and the test fails when a row there differs from what ran.

use crate::harness::*;
use scpcal::core::jig::StringId;
use scpcal::daemon::api::{Command, Phase};
use scpcal::mock::gocator::MockGocatorFaults;
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GocatorFault {
    /// No replies, no frames, no health, connections kept open (`sensor-silent on`).
    Silent,
    /// All three channels dropped and new connections refused until cleared (`sensor-refuse
    /// on`, `drop-links`): an unplugged sensor.
    Unplugged,
    /// All three channels dropped once; the sensor accepts the reconnect (`drop-links`).
    DroppedOnce,
    /// 4 KiB of garbage whose header claims a 4 GiB profile (`sensor-garbage 4096`).
    Garbage,
    /// The previous group again for one trigger (`stale-frames 1`).
    StaleOnce,
    /// Only the previous group, for every trigger, until cleared (`stale-frames 1000000`).
    StaleLasting,
    /// A trigger acknowledged but nothing acquired (`miss-triggers 1`).
    MissedTrigger,
    /// String B no longer in the profile (`missing-string B`).
    MissingString,
    /// The sensor was aligned (its profiles in the aligned frame, no longer `{P}`) and
    /// restarted (`aligned on`, `drop-links`).
    Aligned,
}

const FAULTS: [GocatorFault; 9] = [
    GocatorFault::Silent,
    GocatorFault::Unplugged,
    GocatorFault::DroppedOnce,
    GocatorFault::Garbage,
    GocatorFault::StaleOnce,
    GocatorFault::StaleLasting,
    GocatorFault::MissedTrigger,
    GocatorFault::MissingString,
    GocatorFault::Aligned,
];

/// What a row must show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    /// Paused, the reason holding one of these words.
    Pause(&'static [&'static str]),
    /// Ridden out by the link: the campaign reaches its decision without a pause.
    RiddenOut,
}

impl GocatorFault {
    fn name(self) -> &'static str {
        match self {
            GocatorFault::Silent => "sensor silent (`sensor-silent on`)",
            GocatorFault::Unplugged => {
                "links dropped, reconnects refused (`sensor-refuse on`, `drop-links`)"
            }
            GocatorFault::DroppedOnce => "links dropped once (`drop-links`)",
            GocatorFault::Garbage => "garbage claiming 4 GiB (`sensor-garbage 4096`)",
            GocatorFault::StaleOnce => "one stale frame (`stale-frames 1`)",
            GocatorFault::StaleLasting => "only stale frames (`stale-frames 1000000`)",
            GocatorFault::MissedTrigger => "missed trigger (`miss-triggers 1`)",
            GocatorFault::MissingString => "string B missing (`missing-string B`)",
            GocatorFault::Aligned => "sensor aligned and restarted (`aligned on`, `drop-links`)",
        }
    }

    fn expect(self) -> Expect {
        match self {
            // The trigger goes unanswered, the link reconnects, and the sensor does not
            // answer the new connection's handshake either.
            GocatorFault::Silent => {
                Expect::Pause(&["no connection within", "unanswered", "did not answer"])
            }
            GocatorFault::Unplugged => {
                Expect::Pause(&["link losses", "sensor: cannot", "could not connect"])
            }
            GocatorFault::StaleLasting => Expect::Pause(&["stale frames"]),
            GocatorFault::MissingString => Expect::Pause(&["does not see the jig", "quality gate"]),
            GocatorFault::Aligned => Expect::Pause(&["aligned"]),
            GocatorFault::DroppedOnce
            | GocatorFault::Garbage
            | GocatorFault::StaleOnce
            | GocatorFault::MissedTrigger => Expect::RiddenOut,
        }
    }

    fn on(self, g: &MockGocatorFaults) {
        match self {
            GocatorFault::Silent => g.set_silent(true),
            GocatorFault::Unplugged => {
                g.refuse_connections(true);
                // This trigger is never answered: the link goes down under it.
                g.miss_triggers(1);
                g.drop_link();
            }
            GocatorFault::DroppedOnce => {
                g.miss_triggers(1);
                g.drop_link();
            }
            GocatorFault::Garbage => g.send_garbage(4096),
            GocatorFault::StaleOnce => g.repeat_frames(1),
            GocatorFault::StaleLasting => g.repeat_frames(1_000_000),
            GocatorFault::MissedTrigger => g.miss_triggers(1),
            GocatorFault::MissingString => g.missing_string(Some(StringId::B)),
            GocatorFault::Aligned => {
                g.set_aligned(true);
                g.miss_triggers(1);
                g.drop_link();
            }
        }
    }
}

/// The operator fixed the sensor: every fault off.
fn all_off(g: &MockGocatorFaults) {
    g.on_trigger(None);
    g.set_silent(false);
    g.refuse_connections(false);
    g.miss_triggers(0);
    g.repeat_frames(0);
    g.send_garbage(0);
    g.missing_string(None);
    g.set_aligned(false);
}

/// A few words for a pause reason.
fn label(reason: &str) -> &'static str {
    let has = |w: &str| reason.contains(w);
    if has("aligned") {
        "sensor aligned"
    } else if has("does not see the jig") {
        "jig not seen"
    } else if has("quality gate in a row") {
        "2 poses fail the gate"
    } else if has("stale frames") && !has(" 0 stale frames") {
        "only stale frames"
    } else if has("no connection within") {
        "sensor silent, its reconnect unanswered"
    } else if has("did not answer") || (has("unanswered") && !has(" 0 unanswered")) {
        "sensor silent"
    } else if has("link losses") || has("sensor: cannot") || has("could not connect") {
        "sensor link lost"
    } else {
        "other"
    }
}

struct Row {
    fault: GocatorFault,
    outcome: String,
    reason: Option<String>,
}

async fn run_row(fault: GocatorFault) -> Row {
    let (cell, gocator, _dir, daemon) = gocator_cell_and_daemon(|_| {}).await;
    let faults = gocator.faults();
    let what = fault.name();
    let fired = Arc::new(AtomicBool::new(false));
    {
        let (g, robot, fired) = (faults.clone(), cell.robot.clone(), fired.clone());
        faults.on_trigger(Some(Box::new(move |_| {
            if !fired.load(Ordering::SeqCst) && robot.counters().moves_received >= 2 {
                fired.store(true, Ordering::SeqCst);
                fault.on(&g);
            }
        })));
    }
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    let end = drive(&mut events, &mut control, &cell).await;
    assert!(
        fired.load(Ordering::SeqCst),
        "{what}: the fault was never switched on"
    );
    let (outcome, reason) = match (end, fault.expect()) {
        (End::Decision, Expect::RiddenOut) => {
            let targets = move_targets(&cell);
            for (i, t) in targets.iter().enumerate() {
                assert!(
                    !targets[..i].iter().any(|u| max_diff(t, u) < 1e-9),
                    "{what}: target {i} was sent twice: {targets:?}"
                );
            }
            ("ridden out → done".to_string(), None)
        }
        (End::Stopped(Phase::Paused, Some(reason)), Expect::Pause(words)) => {
            assert!(
                words.iter().any(|w| reason.contains(w)),
                "{what}: the reason {reason:?} names none of {words:?}"
            );
            if fault == GocatorFault::StaleLasting {
                assert!(
                    !reason.contains(" 0 stale frames"),
                    "{what}: the reason {reason:?} does not count the stale frames"
                );
            }
            // Nothing moves from the pause to the operator's resume, observed at the wire.
            let window = NoMotionWindow::open(&cell, format!("{what}: paused"));
            assert!(!cell.robot.with_state(|s| s.in_motion()), "{what}");
            let targets = move_targets(&cell);
            for (i, t) in targets.iter().enumerate() {
                assert!(
                    !targets[..i].iter().any(|u| max_diff(t, u) < 1e-9),
                    "{what}: target {i} was sent twice before the resume: {targets:?}"
                );
            }
            all_off(&faults);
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
    let (record, on_disk) = on_disk(&daemon.state_dir, &id);
    let saved = sample_ids(&on_disk);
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
        outcome,
        reason,
    }
}

fn table(rows: &[Row]) -> String {
    let mut out = String::from(
        "| fault (Gocator link), as the trigger for the second pose arrives | campaign |\n|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!("| {} | {} |\n", r.fault.name(), r.outcome));
    }
    out.push_str("\nPause reasons, as the operator sees them:\n\n");
    for r in rows {
        if let Some(reason) = &r.reason {
            out.push_str(&format!("- {}: {reason}\n", r.fault.name()));
        }
    }
    out.push_str(&format!("\n{} rows\n", rows.len()));
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_gocator_fault_in_a_campaign_pauses_or_is_ridden_out_and_resumes() {
    let limit = Arc::new(tokio::sync::Semaphore::new(3));
    let mut set = tokio::task::JoinSet::new();
    for (i, fault) in FAULTS.into_iter().enumerate() {
        let limit = limit.clone();
        set.spawn(async move {
            let _permit = limit.acquire_owned().await;
            (i, run_row(fault).await)
        });
    }
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    while let Some(joined) = set.join_next().await {
        match joined {
            Ok(row) => rows.push(row),
            Err(e) => failures.push(e.to_string()),
        }
    }
    rows.sort_by_key(|(i, _)| *i);
    let rows: Vec<Row> = rows.into_iter().map(|(_, r)| r).collect();
    let table = table(&rows);
    eprintln!("{table}");
    write_figure("gocator-fault-table.md", &table);
    assert!(
        failures.is_empty(),
        "{} rows failed: {failures:#?}",
        failures.len()
    );
    assert_eq!(rows.len(), FAULTS.len());
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    for r in &rows {
        let line = format!("| {} | {} |", r.fault.name(), r.outcome);
        assert!(
            readme.lines().any(|l| l == line),
            "README.md's Gocator fault rows lack `{line}` (target/gocator-fault-table.md)"
        );
    }
}

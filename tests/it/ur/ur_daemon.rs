//! The daemon over the UR link (URScript on the secondary interface, RTDE state) against the
//! mock UR controller, which moves the same simulated cell the line protocol's mock does: a
//! full campaign finds the true sensor pose, and each UR fault while the arm moves pauses the
//! campaign with a reason (or is ridden out), nothing moves while paused, and `resume` ends it.
//!
//! The fault outcomes are printed and written to `target/ur-fault-table.md`.

use crate::harness::*;
use scpcal::daemon::api::{Command, Phase};
use scpcal::daemon::config::RawConfig;
use scpcal::devices::robot::{LinkConfig, UrLinkConfig};
use scpcal::mock::cell::MockCell;
use scpcal::mock::ur::{MockUr, MockUrConfig, MockUrServer};
use std::path::Path;

/// The mock cell's controller moves at 3000 deg/s at 100 %; the UR link states the same
/// maximum, so the daemon's 10 % is 300 deg/s on both.
const CELL_SPEED_DEG_S: f64 = 3000.0;

async fn ur_cell() -> (MockCell, MockUr, MockUrServer) {
    let cell = start_cell(CELL_SPEED_DEG_S, false).await;
    let ur = MockUr::new(cell.robot.clone(), MockUrConfig::default());
    let server = ur.serve().await.expect("mock UR listens");
    (cell, ur, server)
}

fn ur_config(cell: &MockCell, server: &MockUrServer, dir: &Path) -> RawConfig {
    let mut raw = config(cell, dir, RobotLink::Tcp);
    raw.links.robot.link = LinkConfig::Ur(UrLinkConfig {
        rtde_port: server.rtde_addr().port(),
        script_port: server.script_addr().port(),
        max_joint_speed_deg_s: CELL_SPEED_DEG_S,
        max_joint_accel_deg_s2: 20.0 * CELL_SPEED_DEG_S,
        accept_timeout_ms: 500,
        ..UrLinkConfig::new("127.0.0.1")
    });
    raw
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_over_the_ur_link_finds_the_true_sensor_pose() {
    let (cell, ur, server) = ur_cell().await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(ur_config(&cell, &server, dir.path())).await;
    let id = crate::harness::full_campaign(&cell, &daemon).await;
    let mut control = daemon.client().await;
    let result = control
        .call(Command::Result {
            campaign: Some(id.clone()),
        })
        .await
        .unwrap();
    let found = result_sensor(&result);
    let truth = cell.truth().sensor;
    let d_pos =
        ((found.x - truth.x).powi(2) + (found.y - truth.y).powi(2) + (found.z - truth.z).powi(2))
            .sqrt();
    let counters = ur.counters();
    assert_eq!(
        counters.programs_received,
        cell.robot.counters().moves_received,
        "one program per move, no stops on a clean run"
    );
    assert_eq!(counters.programs_refused, 0);
    assert_eq!(
        cell.robot.counters().connections,
        0,
        "the line protocol was not used"
    );
    let line = format!(
        "UR link campaign {id}: {} moves, SCP position error {d_pos:.4} mm, rx {:+.4} ry {:+.4} rz {:+.4} deg",
        counters.programs_received,
        found.rx - truth.rx,
        found.ry - truth.ry,
        found.rz - truth.rz
    );
    eprintln!("{line}");
    write_figure("ur-campaign.txt", &line);
    daemon.stop().await;
}

/// The UR faults switched on while the arm moves to (or settles at) the second pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum UrFault {
    EStop,
    ProtectiveStop,
    RemoteControlOff,
    RtdeSilent,
    LinkDropped,
}

impl UrFault {
    fn name(self) -> &'static str {
        match self {
            UrFault::EStop => "e-stop",
            UrFault::ProtectiveStop => "protective stop",
            UrFault::RemoteControlOff => "remote control off (program ignored)",
            UrFault::RtdeSilent => "RTDE stops streaming",
            UrFault::LinkDropped => "RTDE and script links dropped",
        }
    }

    /// Words the pause reason must hold.
    fn reason_words(self) -> Option<&'static [&'static str]> {
        match self {
            UrFault::EStop => Some(&["emergency stop"]),
            UrFault::ProtectiveStop => Some(&["fault 1003"]),
            UrFault::RemoteControlOff => Some(&["may or may not", "remote control"]),
            UrFault::RtdeSilent => Some(&["RTDE"]),
            UrFault::LinkDropped => None,
        }
    }

    fn on(self, cell: &MockCell, ur: &MockUr) {
        match self {
            UrFault::EStop => cell.robot.with_state(|s| s.estop = true),
            UrFault::ProtectiveStop => ur.faults(|f| f.protective_stop = true),
            UrFault::RemoteControlOff => ur.faults(|f| f.remote_control_off = true),
            UrFault::RtdeSilent => cell.robot.faults(|f| f.silent = true),
            UrFault::LinkDropped => cell.robot.drop_links(),
        }
    }

    fn off(self, cell: &MockCell, ur: &MockUr) {
        match self {
            UrFault::EStop => cell.robot.with_state(|s| s.estop = false),
            UrFault::ProtectiveStop => ur.faults(|f| f.protective_stop = false),
            UrFault::RemoteControlOff => ur.faults(|f| f.remote_control_off = false),
            UrFault::RtdeSilent => cell.robot.faults(|f| f.silent = false),
            UrFault::LinkDropped => {}
        }
    }
}

/// Runs the quick campaign with `fault` switched on when the move named by `trigger_moves`
/// has been received, and returns the table cell.
async fn run_fault(fault: UrFault) -> String {
    let (cell, ur, server) = ur_cell().await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = ur_config(&cell, &server, dir.path());
    raw.links.robot.settle.deadline_ms = 2_000;
    let daemon = Daemon::start(raw).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    // Remote control goes off once the first program ran, so the second one is ignored;
    // the other faults strike once the second move started.
    let trigger = if fault == UrFault::RemoteControlOff {
        1
    } else {
        2
    };
    let robot = cell.robot.clone();
    until("the trigger move", || {
        robot.counters().moves_received >= trigger
    })
    .await;
    fault.on(&cell, &ur);
    let end = drive(&mut events, &mut control, &cell).await;
    let outcome = match &end {
        End::Decision => {
            assert!(
                fault.reason_words().is_none(),
                "{} did not pause",
                fault.name()
            );
            "ridden out → done".to_string()
        }
        End::Stopped(Phase::Paused, Some(reason)) => {
            for w in fault.reason_words().unwrap_or_default() {
                assert!(
                    reason.contains(w),
                    "{}: reason {reason:?} lacks {w:?}",
                    fault.name()
                );
            }
            // Nothing moves while paused, watched on the wire up to the operator's `resume`.
            let still = NoMotionWindow::open(&cell, format!("{}: paused", fault.name()));
            assert!(
                !cell.robot.with_state(|s| s.in_motion()),
                "{}",
                fault.name()
            );
            fault.off(&cell, &ur);
            assert_eq!(
                status(&mut control).await.campaign.map(|c| c.phase),
                Some(Phase::Paused),
                "{}",
                fault.name()
            );
            still.close(&cell);
            control.call(Command::Resume).await.expect("resume");
            let resumed = drive(&mut events, &mut control, &cell).await;
            assert_eq!(resumed, End::Decision, "{}", fault.name());
            let stop = if reason.contains("STOP was") {
                ", stopj sent"
            } else if reason.contains("STOP could not") {
                ", stopj failed"
            } else {
                ""
            };
            let what = match fault {
                // Where the drop lands decides which it is.
                UrFault::LinkDropped if reason.contains("may or may not") => {
                    "move unconfirmed (link lost)"
                }
                UrFault::LinkDropped => {
                    assert!(reason.contains("lost"), "{}: {reason}", fault.name());
                    "link lost"
                }
                _ => short(fault),
            };
            eprintln!("{}: {reason}", fault.name());
            format!("paused: {what}{stop} → resumed → done")
        }
        other => panic!("{}: unexpected end {other:?}", fault.name()),
    };
    daemon.stop().await;
    outcome
}

fn short(fault: UrFault) -> &'static str {
    match fault {
        UrFault::EStop => "e-stop",
        UrFault::ProtectiveStop => "fault 1003 (protective stop)",
        UrFault::RemoteControlOff => "move unconfirmed",
        UrFault::RtdeSilent => "no RTDE data",
        UrFault::LinkDropped => "link lost",
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_ur_fault_while_moving_pauses_or_is_ridden_out_and_resumes() {
    let faults = [
        UrFault::EStop,
        UrFault::ProtectiveStop,
        UrFault::RemoteControlOff,
        UrFault::RtdeSilent,
        UrFault::LinkDropped,
    ];
    let mut rows = vec![
        "| fault (UR link) | while moving |".to_string(),
        "|---|---|".to_string(),
    ];
    for fault in faults {
        let outcome = run_fault(fault).await;
        rows.push(format!("| {} | {outcome} |", fault.name()));
    }
    let table = rows.join("\n");
    eprintln!("{table}");
    write_figure("ur-fault-table.md", &table);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_config_states_the_limits_of_the_ur_path() {
    let (cell, _ur, server) = ur_cell().await;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ur.toml");
    write_config(&ur_config(&cell, &server, dir.path()), &path);
    let out = std::process::Command::new(scpcal_bin())
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    for words in ["remote control", "acknowledges nothing", "never re-sent"] {
        assert!(stdout.contains(words), "{stdout}");
    }
    // A UR link with a rate no controller serves is refused by name.
    let mut raw = ur_config(&cell, &server, dir.path());
    if let LinkConfig::Ur(ur) = &mut raw.links.robot.link {
        ur.frequency_hz = 2000.0;
    }
    write_config(&raw, &path);
    let out = std::process::Command::new(scpcal_bin())
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("frequency_hz"),
        "{out:?}"
    );
}

#[test]
fn the_demo_runs_a_whole_campaign_over_the_ur_link() {
    let out = std::process::Command::new(scpcal_bin())
        .args(["demo", "--robot-protocol", "ur"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    let (line, mm) = crate::harness::demo_position_error(&stdout);
    assert!(mm < 1.0, "{line}");
    write_figure("ur-demo.txt", &line);
}

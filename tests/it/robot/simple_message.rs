//! The simple_message robot link end to end: a full campaign through the daemon against
//! each vendor's mock server over real sockets, with the SCP checked against the ground
//! truth exactly as over the line protocol (`harness::full_campaign`).

use crate::harness::full_campaign;
use crate::harness::*;
use scpcal::mock::cell::RobotProtocol;

async fn campaign_over(protocol: RobotProtocol) {
    let cell = start_cell_speaking(3000.0, protocol).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::SimpleMessage)).await;
    full_campaign(&cell, &daemon).await;
    daemon.stop().await;
    let counters = cell.robot.counters();
    assert!(counters.moves_started >= 18, "{counters:?}");
    assert_eq!(
        counters.moves_received, counters.moves_started,
        "every point that reached the mechanism started a move: {counters:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_against_the_staubli_server() {
    campaign_over(RobotProtocol::Staubli).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_against_the_fanuc_server() {
    campaign_over(RobotProtocol::Fanuc).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_against_the_abb_server() {
    campaign_over(RobotProtocol::Abb).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_against_the_motoman_server() {
    campaign_over(RobotProtocol::Motoman).await;
}

/// Robot faults switched on as the move to the second pose arrives, for every profile; the
/// README's simple_message fault table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    LinkDropped,
    Silent,
    OutOfStep,
    EStop,
    ErrorCode,
    NeverSettles,
}

const FAULTS: [Fault; 6] = [
    Fault::LinkDropped,
    Fault::Silent,
    Fault::OutOfStep,
    Fault::EStop,
    Fault::ErrorCode,
    Fault::NeverSettles,
];

fn fault_name(f: Fault) -> &'static str {
    match f {
        Fault::LinkDropped => "link dropped (both sockets, reconnects refused)",
        Fault::Silent => "controller silent (no replies, no state stream)",
        Fault::OutOfStep => "reply with an impossible length prefix",
        Fault::EStop => "e-stop",
        Fault::ErrorCode => "controller fault code",
        Fault::NeverSettles => "motion never settles",
    }
}

/// The operator-facing gist of a pause reason.
fn gist(reason: &str) -> String {
    let what = [
        ("emergency stop", "e-stop"),
        ("fault 7", "fault 7"),
        ("not settled", "not settled"),
        ("cannot resynchronise", "out of step"),
        ("no state message", "state stream silent"),
        ("may or may not", "MOVE unconfirmed"),
        ("could not connect", "link lost"),
        ("lost", "link lost"),
        ("no reply", "no reply"),
        ("not ready", "not ready"),
        ("refused", "refused"),
    ]
    .iter()
    .find(|(k, _)| reason.contains(k))
    .map_or("?", |(_, v)| v);
    let stop = if reason.contains("STOP was acknowledged") {
        ", STOP sent"
    } else if reason.contains("STOP could not be delivered") {
        ", STOP failed"
    } else {
        ""
    };
    format!("{what}{stop}")
}

async fn fault_cell(protocol: RobotProtocol, fault: Fault) -> String {
    use scpcal::daemon::api::Command;
    use scpcal::devices::robot::message::Request;
    use scpcal::devices::robot::LinkConfig;
    use std::time::Duration;
    let cell = start_cell_speaking(3000.0, protocol).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::SimpleMessage);
    raw.links.robot.settle.deadline_ms = 600;
    if let LinkConfig::SimpleMessage(link) = &mut raw.links.robot.link {
        link.state_timeout_ms = 300;
    }
    let daemon = Daemon::start(raw).await;
    // Fires on the second move (a point that is neither where the robot is, as ABB's
    // START and MotoROS' point 0 are, nor a BUSY re-send of the point before).
    let mut moves = 0;
    let mut last: Option<Vec<f64>> = None;
    cell.robot.on_request(Some(Box::new(move |req, s| {
        let Request::MoveTo { joints_deg, .. } = req else {
            return;
        };
        let here = s.actual_joints_deg_at(tokio::time::Instant::now());
        let at_rest = joints_deg
            .iter()
            .zip(&here)
            .all(|(a, b)| (a - b).abs() < 0.05);
        if at_rest || last.as_ref() == Some(joints_deg) {
            return;
        }
        last = Some(joints_deg.clone());
        moves += 1;
        if moves != 2 {
            return;
        }
        match fault {
            Fault::LinkDropped => {
                s.script.drop_link_on = Some("MOVE");
                s.script.refuse_links = true;
            }
            Fault::Silent => s.script.silent = true,
            Fault::OutOfStep => s.script.corrupt_next_reply = true,
            Fault::EStop => s.script.estop_during_next_move = Some(Duration::from_millis(5)),
            Fault::ErrorCode => s.fault_code = 7,
            Fault::NeverSettles => s.script.never_settle = true,
        }
    })));
    if fault == Fault::LinkDropped {
        // The state socket goes down with the motion socket.
        let robot = cell.robot.clone();
        tokio::spawn(async move {
            for _ in 0..3000 {
                if robot.with_state(|s| s.script.refuse_links) {
                    robot.drop_links();
                    return;
                }
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
        });
    }
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    let End::Stopped(phase, reason) = drive(&mut events, &mut control, &cell).await else {
        panic!("{protocol:?} {fault:?}: the campaign did not stop")
    };
    assert_eq!(
        phase,
        scpcal::daemon::api::Phase::Paused,
        "{protocol:?} {fault:?}: {reason:?}"
    );
    let reason = reason.unwrap_or_default();
    // Nothing moves while paused: the wire is watched from the pause to the operator's resume.
    let still = NoMotionWindow::open(&cell, format!("{protocol:?} {fault:?}: paused"));
    cell.robot.on_request(None);
    cell.robot.with_state(|s| {
        s.script = Default::default();
        s.estop = false;
        s.servo_on = true;
        s.fault_code = 0;
        s.halt(tokio::time::Instant::now());
    });
    // The daemon answers while paused (its engine has done all it does on its own), and
    // still no MOVE.
    assert_eq!(
        status(&mut control).await.campaign.map(|c| c.phase),
        Some(scpcal::daemon::api::Phase::Paused)
    );
    still.close(&cell);
    control.call(Command::Resume).await.expect("resume");
    assert_eq!(
        drive(&mut events, &mut control, &cell).await,
        End::Decision,
        "{protocol:?} {fault:?} after resume"
    );
    daemon.stop().await;
    let outcome = format!("paused: {} → resumed → done", gist(&reason));
    assert!(!outcome.contains('?'), "{protocol:?} {fault:?}: {reason}");
    outcome
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robot_faults_while_moving_pause_stop_and_resume_on_every_profile_kind() {
    let protocols = [
        (RobotProtocol::Abb, "abb (download)"),
        (
            RobotProtocol::Fanuc,
            "fanuc (streaming, replies before moving)",
        ),
        (RobotProtocol::Motoman, "motoman (MotoROS)"),
        (RobotProtocol::Staubli, "staubli (streaming)"),
    ];
    let mut table = String::from("| fault while moving | ");
    table += &protocols.map(|(_, n)| n).join(" | ");
    table += " |\n|---|---|---|---|---|\n";
    for fault in FAULTS {
        let mut row = vec![fault_name(fault).to_string()];
        for (protocol, _) in protocols {
            row.push(fault_cell(protocol, fault).await);
        }
        table += &format!("| {} |\n", row.join(" | "));
    }
    eprintln!("{table}");
    let _ = std::fs::write(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/target/simple-message-fault-table.md"
        ),
        &table,
    );
}

#[test]
fn the_demo_runs_a_whole_campaign_over_simple_message() {
    let out = std::process::Command::new(scpcal_bin())
        .args(["demo", "--robot-protocol", "staubli"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    let (line, mm) = crate::harness::demo_position_error(&stdout);
    assert!(mm < 1.0, "{line}");
}

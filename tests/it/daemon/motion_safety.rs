//! Motion safety, asserted where it matters: at the mock controller, on what actually arrived
//! over the wire.
//!
//! - A configuration whose campaign leaves the limits does not load. (That no MOVE outside
//!   the limits, above the cap, without a permitting state or twice reaches the wire, for
//!   every protocol, is the property test of `motion_safety_protocols`.)
//! - `abort` reaches the controller as a STOP within 50 ms of the request while moving.
//! - The daemon never moves the robot at start-up, after a restart or after a reconnect
//!   without an operator command, and never sends a MOVE twice on its own.

use crate::harness::*;
use proptest::prelude::*;
use scpcal::daemon::api::{Command, Phase};
use scpcal::daemon::config::Settings;
use scpcal::devices::robot::message::Request;
use std::time::Duration;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// A configured campaign is checked pose by pose when the configuration loads: one pose
    /// outside the limits (or a speed above the cap) and the daemon does not start.
    #[test]
    fn a_campaign_outside_the_limits_does_not_load(
        joint in 0usize..6, excess in 0.0001f64..50.0, above in proptest::bool::ANY,
        placement in 0usize..3, pose in 0usize..7, speed_over in proptest::bool::ANY
    ) {
        let mut raw: scpcal::daemon::config::RawConfig = toml::from_str(EXAMPLE).unwrap();
        if speed_over {
            raw.robot.speed_percent = raw.robot.max_speed_percent + excess;
        } else {
            let q = &mut raw.campaigns.get_mut("default").unwrap().placements[placement]
                .poses
                .as_mut()
                .unwrap()[pose][joint];
            *q = if above {
                raw.robot.joint_max_deg[joint] + excess
            } else {
                raw.robot.joint_min_deg[joint] - excess
            };
        }
        let refused = Settings::from_raw(raw);
        prop_assert!(refused.is_err());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_reaches_the_controller_as_stop_within_50_ms_while_moving() {
    // Slow motion: every move lasts long enough to be caught in the middle.
    let cell = start_cell(100.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let mut latencies = Vec::new();
    for round in 0..10 {
        let mut events = daemon.events().await;
        assert!(cell.move_jig_to(0));
        start_named(&mut control, QUICK).await;
        // Round 0 aborts the very first move; the others a later one.
        events.samples(round.min(1)).await;
        let moves = cell.robot.counters().moves_received;
        let robot = cell.robot.clone();
        until("a move", || {
            robot.counters().moves_received > moves && robot.with_state(|s| s.in_motion())
        })
        .await;
        let asked = tokio::time::Instant::now();
        let reply = control.call(Command::Abort).await.unwrap();
        assert_eq!(reply["stop_sent"], true, "{reply}");
        let stopped = cell.robot.counters().last_stop_at.expect("a STOP arrived");
        assert!(stopped >= asked);
        latencies.push(stopped - asked);
        assert!(
            !cell.robot.with_state(|s| s.in_motion()),
            "the robot stands still"
        );
    }
    latencies.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let report = format!(
        "abort to STOP at the controller while moving, {} aborts: median {:.2} ms, max {:.2} ms\n",
        latencies.len(),
        ms(latencies[latencies.len() / 2]),
        ms(latencies[latencies.len() - 1])
    );
    eprint!("{report}");
    write_figure("stop-latency.txt", &report);
    for l in &latencies {
        assert!(*l < Duration::from_millis(50), "{report}");
    }
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nothing_moves_at_start_up_or_after_a_restart_until_the_operator_says_so() {
    let cell = start_cell(1000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let raw = config(&cell, dir.path(), RobotLink::Tcp);

    // From start-up to the operator's `start`, watched on the wire: not even a request.
    let daemon = Daemon::start(raw.clone()).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    assert_eq!(status(&mut control).await.campaign, None);
    assert_eq!(
        cell.robot.counters().requests,
        0,
        "not even a request at start-up"
    );
    start_named(&mut control, QUICK).await;
    events.samples(2).await;
    daemon.stop().await;

    // From the restart to the operator's `resume`, watched on the wire: no move.
    let moves = cell.robot.counters().moves_received;
    let still = NoMotionWindow::open(&cell, "no move after a restart");
    let daemon = Daemon::start(raw).await;
    let mut control = daemon.client().await;
    let found = status(&mut control).await.campaign.unwrap();
    assert_eq!(found.phase, Phase::Interrupted);
    let mut events = daemon.events().await;
    still.close(&cell);
    control.call(Command::Resume).await.unwrap();
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    assert!(cell.robot.counters().moves_received > moves);
    daemon.stop().await;
}

/// Counts the MOVEs to each target: a pose sent twice without a new operator command would
/// show up as a count of two.
fn moves_to(cell: &scpcal::mock::cell::MockCell, target: &[f64]) -> usize {
    cell.robot
        .received_moves()
        .iter()
        .filter(|m| max_diff(&m.joints_deg, target) < 1e-6)
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_move_whose_reply_is_lost_is_never_sent_again_without_the_operator() {
    let cell = start_cell(1000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    // The second MOVE is executed, then the link drops before the reply: MoveUnconfirmed.
    let mut seen = 0;
    cell.robot.on_request(Some(Box::new(move |req, state| {
        if matches!(req, Request::MoveTo { .. }) {
            seen += 1;
            if seen == 2 {
                state.script.drop_link_on = Some("MOVE");
            }
        }
    })));
    let id = start_named(&mut control, QUICK).await;
    let End::Stopped(Phase::Paused, Some(reason)) = drive(&mut events, &mut control, &cell).await
    else {
        panic!("expected a pause");
    };
    assert!(
        reason.contains("MOVE may or may not have reached"),
        "{reason}"
    );
    assert!(
        reason.contains("STOP was sent"),
        "the robot is stopped: {reason}"
    );
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    let (pose, target) = next_pose(&record, &dataset).unwrap();
    assert_eq!(pose, "A-02");
    assert_eq!(moves_to(&cell, &target), 1);
    // The link is back (the client reconnected for the STOP); nothing moves on its own, watched
    // on the wire up to the operator's `resume`.
    let still = NoMotionWindow::open(&cell, "paused after a lost MOVE reply");
    assert_eq!(
        status(&mut control).await.robot.split(':').next(),
        Some("error")
    );
    still.close(&cell);
    control.call(Command::Resume).await.unwrap();
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    assert_eq!(moves_to(&cell, &target), 2, "sent again once, after resume");
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reconnect_while_settling_does_not_resend_the_move() {
    let cell = start_cell(300.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    // The link drops on the second STATE poll after the second MOVE (the robot is moving).
    let (mut moves, mut polls) = (0, 0);
    cell.robot
        .on_request(Some(Box::new(move |req, state| match req {
            Request::MoveTo { .. } => moves += 1,
            Request::State if moves == 2 => {
                polls += 1;
                if polls == 2 {
                    state.script.drop_link_on = Some("STATE");
                }
            }
            _ => {}
        })));
    start_named(&mut control, QUICK).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    assert!(
        cell.robot.counters().connections >= 2,
        "the link was reopened"
    );
    let campaign = status(&mut control).await.campaign.unwrap();
    let (record, dataset) = on_disk(&daemon.state_dir, &campaign.id);
    assert_eq!(
        sample_ids(&dataset).len() + record.skipped.len(),
        campaign.planned,
        "every pose measured or skipped, none left behind: {record:?}"
    );
    let targets = move_targets(&cell);
    for (i, t) in targets.iter().enumerate() {
        assert_eq!(moves_to(&cell, t), 1, "MOVE {i} sent once: {targets:?}");
    }
    daemon.stop().await;
}

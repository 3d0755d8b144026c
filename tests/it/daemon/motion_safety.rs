//! Motion safety, asserted where it matters: at the mock controller, on what actually arrived
//! over the wire.
//!
//! - No MOVE outside the configured joint limits or above the speed cap reaches the wire, for
//!   random limits and random plans sent through the real `RobotClient` (property test), and
//!   a configuration whose campaign leaves the limits does not load.
//! - `abort` reaches the controller as a STOP within 50 ms of the request while moving.
//! - The daemon never moves the robot at start-up, after a restart or after a reconnect
//!   without an operator command, and never sends a MOVE twice on its own.

use crate::harness::*;
use proptest::prelude::*;
use scpcal::daemon::api::{Command, Phase};
use scpcal::daemon::config::Settings;
use scpcal::devices::robot::config::{Backoff, ClientSettings, Settle};
use scpcal::devices::robot::message::Request;
use scpcal::devices::robot::transport::TcpConnector;
use scpcal::devices::robot::RobotClient;
use scpcal::devices::robot::{MotionLimits, MoveTarget};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use std::time::Duration;

fn client_settings() -> ClientSettings {
    ClientSettings {
        request_timeout: Duration::from_millis(500),
        connect_timeout: Duration::from_millis(500),
        read_retries: 1,
        backoff: Backoff::new(Duration::from_millis(5), Duration::from_millis(20), 2.0, 3).unwrap(),
        settle: Settle {
            tolerance_deg: 0.01,
            consecutive_reads: 1,
            poll_interval: Duration::from_millis(1),
            deadline: Duration::from_millis(500),
        },
    }
}

/// Random limits (1 to 6 axes, bounds with arbitrary decimals, a speed cap) and a plan of
/// targets around and beyond them (edges, just outside, NaN, infinities, wild speeds).
fn limits_and_plan() -> impl Strategy<Value = (MotionLimits, Vec<MoveTarget>)> {
    (1usize..=6)
        .prop_flat_map(|n| {
            (
                proptest::collection::vec((-400.0f64..100.0, 0.001f64..400.0), n),
                0.01f64..=100.0,
                proptest::collection::vec(
                    (
                        proptest::collection::vec((0.0f64..1.0, 0u8..10), n),
                        prop_oneof![
                            0.0f64..=120.0,
                            Just(f64::NAN),
                            Just(-1.0),
                            Just(0.0),
                            Just(100.0)
                        ],
                    ),
                    1..12,
                ),
            )
        })
        .prop_map(|(bounds, cap, raw_plan)| {
            let limits = MotionLimits {
                joint_min_deg: bounds.iter().map(|(lo, _)| *lo).collect(),
                joint_max_deg: bounds.iter().map(|(lo, w)| lo + w).collect(),
                max_speed_pct: cap,
            };
            let plan = raw_plan
                .into_iter()
                .map(|(joints, speed)| MoveTarget {
                    joints_deg: joints
                        .iter()
                        .zip(&bounds)
                        .map(|((f, kind), (lo, w))| match kind {
                            0 => *lo,
                            1 => lo + w,
                            2 => lo - 1e-9,
                            3 => lo + w + 1e-5,
                            4 => f64::NAN,
                            5 => f64::INFINITY,
                            6 => lo - 50.0 * f,
                            _ => lo + w * f,
                        })
                        .collect(),
                    speed_pct: if speed.is_nan() {
                        speed
                    } else {
                        speed * cap / 100.0 + (speed - 100.0).max(0.0)
                    },
                })
                .collect();
            (limits, plan)
        })
}

/// A mock robot that takes anything at once: whatever the host lets through arrives.
fn accept_anything_robot(axes: usize) -> MockRobot {
    MockRobot::new(MockRobotConfig {
        initial_joints_deg: vec![0.0; axes],
        joint_min_deg: vec![-1e6; axes],
        joint_max_deg: vec![1e6; axes],
        max_joint_speed_deg_s: 1e9,
        ..MockRobotConfig::default()
    })
}

/// Every MOVE the mock received lies within the limits and below the speed cap, and exactly
/// the `allowed` ones the host accepted arrived.
fn moves_on_the_wire_within(
    robot: &MockRobot,
    limits: &MotionLimits,
    allowed: u64,
) -> Result<(), TestCaseError> {
    for m in robot.received_moves() {
        prop_assert!(
            m.speed_pct > 0.0 && m.speed_pct <= limits.max_speed_pct,
            "speed {} on the wire, cap {}",
            m.speed_pct,
            limits.max_speed_pct
        );
        for (j, v) in m.joints_deg.iter().enumerate() {
            prop_assert!(
                *v >= limits.joint_min_deg[j] && *v <= limits.joint_max_deg[j],
                "joint {} = {} on the wire, limits [{}, {}]",
                j + 1,
                v,
                limits.joint_min_deg[j],
                limits.joint_max_deg[j]
            );
        }
    }
    prop_assert_eq!(robot.counters().moves_received, allowed);
    Ok(())
}

/// Sends every target of the plan through a real client to a mock over TCP and checks each
/// MOVE the mock received against the limits.
fn run_plan(limits: MotionLimits, plan: Vec<MoveTarget>) -> Result<(), TestCaseError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async move {
        let robot = accept_anything_robot(limits.axis_count());
        let server = robot.serve_tcp().await.unwrap();
        let mut client = RobotClient::new(
            TcpConnector {
                address: server.addr().to_string(),
            },
            client_settings(),
            limits.clone(),
        )
        .unwrap();
        let mut allowed = 0u64;
        for target in &plan {
            let inside = limits.check(target).is_ok();
            let before = robot.counters().moves_received;
            let sent = client.move_to(target).await;
            // A move refused by the host never reaches the wire.
            if sent.is_err() {
                prop_assert_eq!(robot.counters().moves_received, before, "{:?}", sent);
            }
            prop_assert!(
                inside || sent.is_err(),
                "outside the limits but sent: {:?}",
                target
            );
            allowed += u64::from(sent.is_ok());
            // Let the (instant) move finish so the next one is not refused as busy.
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        moves_on_the_wire_within(&robot, &limits, allowed)
    })
}

/// The same property through a simple_message profile: the Stäubli client (speed as a
/// velocity fraction, joints as f32 radians) or the Fanuc one (its own sequence number per
/// point, moving at register R[1] = the cap) against its mock over real sockets, through the
/// guard.
fn run_plan_simple_message(
    profile: scpcal::devices::robot::simple_message::Profile,
    limits: MotionLimits,
    plan: Vec<MoveTarget>,
) -> Result<(), TestCaseError> {
    use scpcal::devices::robot::simple_message::{Profile, SimpleMessageClient, SimpleMessageLink};
    use scpcal::mock::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
    assert!(matches!(profile, Profile::Staubli | Profile::Fanuc));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async move {
        let robot = accept_anything_robot(limits.axis_count());
        let server = MockSimpleMessageServer::start(
            robot.clone(),
            MockSimpleMessageConfig {
                state_period: Duration::from_millis(1),
                // A fresh server per case: the 1 s stream start is not what is tested here.
                staubli_stream_start_delay: Duration::ZERO,
                fanuc_register_speed_pct: limits.max_speed_pct,
                ..MockSimpleMessageConfig::new(profile)
            },
        )
        .await
        .unwrap();
        let mut link = SimpleMessageLink::new(profile, "127.0.0.1");
        if profile == Profile::Fanuc {
            link.speed_register_pct = Some(limits.max_speed_pct);
        }
        link.motion_port = Some(server.motion_addr().port());
        link.state_port = Some(server.state_addr().port());
        let mut client =
            SimpleMessageClient::new(&link, client_settings(), limits.clone()).unwrap();
        let mut allowed = 0u64;
        for target in &plan {
            let inside = limits.check(target).is_ok();
            let before = robot.counters().moves_received;
            let sent = client.move_to(target).await;
            if sent.is_err() {
                prop_assert_eq!(robot.counters().moves_received, before, "{:?}", sent);
            } else {
                // Let the (instant) move reach the mechanism and be reported finished: a
                // target equal to where the robot is settles before the point has run.
                for _ in 0..2000 {
                    if robot.counters().moves_received > before {
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(1)).await;
                }
                let settled = client.wait_settled(&target.joints_deg).await;
                prop_assert!(settled.is_ok(), "{:?}", settled);
            }
            prop_assert!(
                inside || sent.is_err(),
                "outside the limits but sent: {:?}",
                target
            );
            allowed += u64::from(sent.is_ok());
        }
        moves_on_the_wire_within(&robot, &limits, allowed)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    #[test]
    fn no_move_outside_the_limits_or_above_the_cap_reaches_a_simple_message_wire(
        (limits, plan) in limits_and_plan()
    ) {
        run_plan_simple_message(scpcal::devices::robot::simple_message::Profile::Staubli, limits, plan)?;
    }

    #[test]
    fn no_move_outside_the_limits_or_above_the_cap_reaches_the_fanuc_wire(
        (limits, plan) in limits_and_plan()
    ) {
        run_plan_simple_message(scpcal::devices::robot::simple_message::Profile::Fanuc, limits, plan)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn no_move_outside_the_limits_or_above_the_cap_reaches_the_wire(
        (limits, plan) in limits_and_plan()
    ) {
        run_plan(limits, plan)?;
    }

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

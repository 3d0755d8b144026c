//! Issue 21's defects, each against the vendor mock that now models the server program's
//! behaviour, through the guard (`devices/robot/guard`):
//! 1. Stäubli starts streaming 1 s after the feedback socket connects (`recvHeartbeat.pgx`):
//!    the documented default `state_timeout_ms = 1000` still connects.
//! 2. Fanuc answers SUCCESS, then FAILURE (same sequence number) for a point out of its range
//!    and closes the connection (`ros_relay.kl`): the refusal is noticed at once, not at the
//!    settle deadline, and the next move's reply is its own.
//! 3. A link lost while settling on a controller that stops the arm when it drops (Motoman,
//!    Stäubli) is named at once, not reported as "not settled" at the deadline.
//!
//! (Defect 5, fault codes in words, is `ur_link::a_protective_stop_during_the_move...`.)

use scpcal::devices::robot::config::{Backoff, ClientSettings, Settle};
use scpcal::devices::robot::simple_message::{Profile, SimpleMessageClient, SimpleMessageLink};
use scpcal::devices::robot::{MotionLimits, MoveTarget, RobotController, RobotError};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
use std::time::Duration;
use tokio::time::Instant;

const HOME: [f64; 6] = [0.0, -30.0, 60.0, 0.0, 45.0, 0.0];
const DEADLINE_MS: u64 = 10_000;

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-170.0, -120.0, -150.0, -270.0, -120.0, -360.0],
        joint_max_deg: vec![170.0, 120.0, 150.0, 270.0, 120.0, 360.0],
        max_speed_pct: 25.0,
    }
}

fn settings() -> ClientSettings {
    ClientSettings {
        request_timeout: Duration::from_millis(400),
        connect_timeout: Duration::from_millis(400),
        read_retries: 1,
        backoff: Backoff::new(Duration::from_millis(10), Duration::from_millis(20), 2.0, 2)
            .unwrap(),
        settle: Settle {
            tolerance_deg: 0.01,
            consecutive_reads: 2,
            poll_interval: Duration::from_millis(5),
            deadline: Duration::from_millis(DEADLINE_MS),
        },
    }
}

fn target(offset_deg: f64) -> MoveTarget {
    let mut joints_deg = HOME.to_vec();
    joints_deg[0] += offset_deg;
    MoveTarget {
        joints_deg,
        speed_pct: 20.0,
    }
}

/// A mock `profile` server (its defaults, e.g. Stäubli's 1 s stream start) on a robot whose own
/// joint 1 stops at `joint1_max_deg`, and a client with the documented link defaults.
async fn rig(
    profile: Profile,
    joint1_max_deg: f64,
) -> (MockRobot, MockSimpleMessageServer, SimpleMessageClient) {
    let mut config = MockRobotConfig {
        initial_joints_deg: HOME.to_vec(),
        max_joint_speed_deg_s: 50.0,
        ..MockRobotConfig::default()
    };
    config.joint_max_deg[0] = joint1_max_deg;
    let robot = MockRobot::new(config);
    let server = MockSimpleMessageServer::start(
        robot.clone(),
        MockSimpleMessageConfig {
            state_period: Duration::from_millis(5),
            ..MockSimpleMessageConfig::new(profile)
        },
    )
    .await
    .unwrap();
    let mut link = SimpleMessageLink::new(profile, "127.0.0.1");
    link.motion_port = Some(server.motion_addr().port());
    link.state_port = Some(server.state_addr().port());
    if profile.needs_joint_speed() {
        link.max_joint_speed_deg_s = Some(50.0);
    }
    if profile == Profile::Fanuc {
        link.speed_register_pct = Some(20.0);
    }
    let client = SimpleMessageClient::new(&link, settings(), limits()).unwrap();
    (robot, server, client)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staubli_connects_with_the_documented_default_state_timeout() {
    assert_eq!(
        SimpleMessageLink::new(Profile::Staubli, "h").state_timeout_ms,
        1000,
        "the documented default"
    );
    let (_robot, _server, mut client) = rig(Profile::Staubli, 170.0).await;
    let identity = client
        .identify()
        .await
        .expect("the 1 s stream start is waited for");
    assert_eq!(identity.axis_count, 6);
    client.move_and_settle(&target(2.0)).await.expect("moves");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fanuc_a_point_the_controller_refuses_is_noticed_at_once_and_replies_stay_matched() {
    // Inside the host's limits (170 deg), outside the controller's own (10 deg).
    let (robot, _server, mut client) = rig(Profile::Fanuc, 10.0).await;
    client.identify().await.unwrap();
    client
        .move_to(&target(20.0))
        .await
        .expect("SUCCESS comes first");
    let started = Instant::now();
    let err = client
        .wait_settled(&target(20.0).joints_deg)
        .await
        .expect_err("refused");
    assert!(
        started.elapsed() < Duration::from_millis(DEADLINE_MS / 4),
        "noticed at once, not at the deadline: {:?}",
        started.elapsed()
    );
    let text = err.to_string();
    assert!(
        matches!(&err, RobotError::SettleInterrupted { cause, .. }
            if matches!(**cause, RobotError::Refused { .. })),
        "{text}"
    );
    assert!(
        text.contains("refused the point after accepting it"),
        "{text}"
    );
    assert!(text.contains("STOP was acknowledged"), "{text}");
    // The next move gets its own reply (not the leftover FAILURE) and settles.
    let report = client
        .move_and_settle(&target(5.0))
        .await
        .expect("in range");
    assert!(report.max_error_deg <= 0.01);
    // The refused point never reached the mechanism; nothing was re-sent.
    assert_eq!(robot.counters().moves_received, 1, "nothing re-sent");
}

async fn link_lost_while_settling_is_named_at_once(profile: Profile) {
    let (robot, _server, mut client) = rig(profile, 170.0).await;
    client.identify().await.unwrap();
    // 40 deg at 20 % of 50 deg/s: 4 s of motion.
    client.move_to(&target(40.0)).await.unwrap();
    let dropper = robot.clone();
    tokio::spawn(async move {
        // Once the arm is on its way.
        while !dropper.with_state(|s| s.in_motion()) {
            tokio::task::yield_now().await;
        }
        dropper.drop_links();
    });
    let started = Instant::now();
    let err = client
        .wait_settled(&target(40.0).joints_deg)
        .await
        .expect_err("the controller stopped the arm");
    assert!(
        started.elapsed() < Duration::from_millis(DEADLINE_MS / 4),
        "{profile:?}: named at once, not at the deadline: {:?}",
        started.elapsed()
    );
    let text = err.to_string();
    assert!(
        matches!(err, RobotError::SettleInterrupted { .. }),
        "{profile:?}: {text}"
    );
    assert!(
        text.contains("lost") || text.contains("closed"),
        "{profile:?}: {text}"
    );
    assert!(!text.contains("not settled"), "{profile:?}: {text}");
    assert_eq!(
        robot.counters().moves_received,
        1,
        "{profile:?}: nothing re-sent"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staubli_a_link_lost_while_settling_is_named_at_once() {
    link_lost_while_settling_is_named_at_once(Profile::Staubli).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motoman_a_link_lost_while_settling_is_named_at_once() {
    link_lost_while_settling_is_named_at_once(Profile::Motoman).await;
}

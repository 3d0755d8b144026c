//! Two of the guard's settle and link rules, each tested directly against a vendor mock:
//! - a UR arm that comes to a standstill short of its target in the middle of a move is named
//!   as such ([`RobotError::StoppedShort`]) at once and stopped, not reported at the deadline
//!   as "not settled ... largest joint error";
//! - a reply that cannot be matched to its request (a simple_message reply carrying another
//!   request's sequence number) closes the link, which the next request reopens; it is never
//!   taken as the answer (the MOVE it arrived for is unconfirmed, not accepted, and never
//!   sent again).

use crate::ur::ur_link::{link_config, rig};
use bytes::BytesMut;
use scpcal::devices::robot::config::{Backoff, ClientSettings, Settle};
use scpcal::devices::robot::simple_message::frame::{CommType, ReplyCode, MAX_JOINTS};
use scpcal::devices::robot::simple_message::message::{msg_type, Body, JointTrajPt, Message};
use scpcal::devices::robot::simple_message::{Profile, SimpleMessageClient, SimpleMessageLink};
use scpcal::devices::robot::ur::UrClient;
use scpcal::devices::robot::{MotionLimits, MoveTarget, RobotController, RobotError, StopOutcome};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
use scpcal::mock::ur::MockUrConfig;
use std::time::Duration;
use tokio::time::Instant;

const DEADLINE_MS: u64 = 20_000;

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-360.0; 6],
        joint_max_deg: vec![360.0; 6],
        max_speed_pct: 50.0,
    }
}

fn away_from(robot: &MockRobot, delta_deg: f64) -> MoveTarget {
    let mut joints_deg = robot.actual_joints_deg();
    joints_deg[0] += delta_deg;
    MoveTarget {
        joints_deg,
        speed_pct: 10.0,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ur_arm_that_stops_short_mid_move_is_named_at_once_and_stopped() {
    let rig = rig(MockUrConfig::default()).await;
    let mut config = link_config(&rig.server);
    config.settle.deadline_ms = DEADLINE_MS;
    let mut ur = UrClient::from_config(&config, limits()).expect("client");
    ur.identify().await.unwrap();
    // 60 deg at 10 % of 500 deg/s: 1.2 s of motion.
    let start = rig.robot.actual_joints_deg();
    let target = away_from(&rig.robot, 60.0);
    ur.move_to(&target).await.unwrap();
    let arm = rig.robot.clone();
    tokio::spawn(async move {
        // A third of the way, the arm halts where it is (the program ends: a pendant stop, a
        // controller that gave up on the trajectory); RTDE shows it standing still, short.
        while (arm.actual_joints_deg()[0] - start[0]).abs() < 20.0 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        arm.with_state(|s| s.halt(Instant::now()));
    });
    let started = Instant::now();
    let err = ur
        .wait_settled(&target.joints_deg)
        .await
        .expect_err("it stopped short");
    let text = err.to_string();
    assert!(
        started.elapsed() < Duration::from_millis(DEADLINE_MS / 4),
        "named at once, not at the deadline: {:?} ({text})",
        started.elapsed()
    );
    match &err {
        RobotError::StoppedShort {
            max_error_deg,
            stop,
            ..
        } => {
            assert!(*max_error_deg > 20.0 && *max_error_deg < 45.0, "{text}");
            assert!(
                matches!(stop, StopOutcome::Written),
                "UR's STOP is written: {text}"
            );
        }
        other => panic!("expected StoppedShort, got {other:?}"),
    }
    assert!(
        text.contains("stopped") && text.contains("short of the target"),
        "{text}"
    );
    assert!(!text.contains("not settled"), "{text}");
    assert_eq!(rig.robot.counters().moves_received, 1, "nothing re-sent");
    // The STOP program is written, not acknowledged: the controller runs it when it has read it.
    let give_up = Instant::now() + Duration::from_secs(10);
    while rig.robot.counters().stops == 0 {
        assert!(Instant::now() < give_up, "the STOP never arrived");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    assert_eq!(
        rig.ur.counters().programs_received,
        2,
        "the move and the stop"
    );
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
            deadline: Duration::from_millis(5_000),
        },
    }
}

/// A JOINT_TRAJ_PT reply for sequence 7, as the Stäubli server would answer a point numbered 7:
/// the client numbers its points 0, so this answers no request it made.
fn reply_to_another_request(profile: Profile) -> Vec<u8> {
    let reply = Message::new(
        msg_type::JOINT_TRAJ_PT,
        CommType::ServiceReply,
        ReplyCode::Success,
        Body::JointTrajPt(JointTrajPt {
            sequence: 7,
            joints_rad: [0.0; MAX_JOINTS],
            velocity: 0.0,
            duration_s: 0.0,
        }),
    );
    let format = profile.default_format();
    let mut out = BytesMut::new();
    reply.encode(format).encode(format, &mut out).unwrap();
    out.to_vec()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reply_matching_no_request_closes_and_reopens_the_link_and_is_never_the_answer() {
    let profile = Profile::Staubli;
    let robot = MockRobot::new(MockRobotConfig {
        max_joint_speed_deg_s: 500.0,
        ..MockRobotConfig::default()
    });
    let server = MockSimpleMessageServer::start(
        robot.clone(),
        MockSimpleMessageConfig {
            state_period: Duration::from_millis(5),
            staubli_stream_start_delay: Duration::ZERO,
            ..MockSimpleMessageConfig::new(profile)
        },
    )
    .await
    .unwrap();
    let mut link = SimpleMessageLink::new(profile, "127.0.0.1");
    link.motion_port = Some(server.motion_addr().port());
    link.state_port = Some(server.state_addr().port());
    let mut client = SimpleMessageClient::new(&link, settings(), limits()).unwrap();
    client.identify().await.unwrap();
    let connects = client.stats().connects;

    // The MOVE's reply comes after a reply numbered for another request.
    robot.faults(|f| f.garbage_before_next_reply = Some(reply_to_another_request(profile)));
    let first = away_from(&robot, 5.0);
    let err = client
        .move_to(&first)
        .await
        .expect_err("not taken as the answer");
    match &err {
        RobotError::MoveUnconfirmed { cause } => assert!(
            matches!(**cause, RobotError::Desynchronised { .. }),
            "the cause is the desynchronised link: {err}"
        ),
        other => panic!("expected MoveUnconfirmed, got {other:?}"),
    }
    let stats = client.stats();
    assert_eq!(stats.desyncs, 1, "{stats:?}");
    assert_eq!(stats.disconnects, 1, "the link was closed: {stats:?}");
    assert!(!client.is_connected(), "closed, not read on");

    // The next request reopens the link; the MOVE was not sent again.
    client.read_joints().await.unwrap();
    assert_eq!(client.stats().connects, connects + 1, "reopened");
    assert_eq!(
        robot.counters().moves_received,
        1,
        "the MOVE was not re-sent"
    );
    // The next move gets its own reply and settles (once the first has run).
    let give_up = Instant::now() + Duration::from_secs(10);
    while robot.with_state(|s| s.in_motion()) {
        assert!(Instant::now() < give_up, "the first move never ended");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let joints = client.read_joints().await.unwrap();
    let mut second = first.clone();
    second.joints_deg = joints;
    second.joints_deg[0] += 5.0;
    client.move_and_settle(&second).await.expect("a fresh link");
    assert_eq!(robot.counters().moves_received, 2);
    assert_eq!(client.stats().desyncs, 1);
}

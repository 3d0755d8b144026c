//! simple_message faults, one profile of each kind (streaming: Stäubli and Fanuc, download:
//! ABB, MotoROS: Motoman), and Fanuc through all of them, over real sockets against the
//! vendor mocks: what the client reports, that STOP is sent, and that no move is ever sent
//! twice on the client's own initiative.

use crate::harness::{eventually, until};
use scpcal::devices::robot::config::{Backoff, ClientSettings, RobotLinkConfig, Settle};
use scpcal::devices::robot::message::ControllerMode;
use scpcal::devices::robot::simple_message::{Profile, SimpleMessageClient, SimpleMessageLink};
use scpcal::devices::robot::{
    MotionLimits, MoveTarget, NotReady, RobotController, RobotError, StopOutcome,
};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
use std::time::Duration;

const HOME: [f64; 6] = [0.0, -30.0, 60.0, 0.0, 45.0, 0.0];

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-170.0, -120.0, -150.0, -270.0, -120.0, -360.0],
        joint_max_deg: vec![170.0, 120.0, 150.0, 270.0, 120.0, 360.0],
        max_speed_pct: 25.0,
    }
}

fn settings(deadline_ms: u64) -> ClientSettings {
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
            deadline: Duration::from_millis(deadline_ms),
        },
    }
}

struct Rig {
    robot: MockRobot,
    _server: MockSimpleMessageServer,
    client: SimpleMessageClient,
}

/// A mock controller moving at `joint_speed_deg_s` at 100 %, its `profile` server streaming
/// state every 5 ms, and a client for it.
async fn rig(profile: Profile, joint_speed_deg_s: f64, deadline_ms: u64) -> Rig {
    let robot = MockRobot::new(MockRobotConfig {
        initial_joints_deg: HOME.to_vec(),
        max_joint_speed_deg_s: joint_speed_deg_s,
        ..MockRobotConfig::default()
    });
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
    link.state_timeout_ms = 200;
    if profile.needs_joint_speed() {
        link.max_joint_speed_deg_s = Some(joint_speed_deg_s);
    }
    if profile == Profile::Fanuc {
        link.speed_register_pct = Some(20.0);
    }
    let client = SimpleMessageClient::new(&link, settings(deadline_ms), limits()).unwrap();
    Rig {
        robot,
        _server: server,
        client,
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

/// An e-stop 60 ms into a move: STOP is sent and acknowledged, the fault reported, and the
/// next move refused before the wire while the e-stop holds.
async fn estop_during_a_move_is_stopped_reported_and_refuses_the_next(profile: Profile) {
    let mut r = rig(profile, 50.0, 10_000).await;
    r.robot
        .faults(|f| f.estop_during_next_move = Some(Duration::from_millis(60)));
    let err = r.client.move_and_settle(&target(20.0)).await.unwrap_err();
    assert!(
        matches!(
            err,
            RobotError::FaultDuringMove {
                reason: NotReady::EStop,
                stop: StopOutcome::Acknowledged,
                ..
            }
        ),
        "{profile:?}: {err}"
    );
    assert!(r.robot.counters().stops >= 1, "{profile:?}");
    assert_eq!(r.robot.counters().moves_received, 1, "{profile:?}");
    let again = r.client.move_to(&target(5.0)).await.unwrap_err();
    assert!(
        matches!(again, RobotError::NotReady(NotReady::EStop)),
        "{profile:?}: {again}"
    );
    assert_eq!(r.robot.counters().moves_received, 1, "{profile:?}");
}

/// Silence on the state socket while settling: a lost link (STOP tried), and once the
/// server talks again the client reads the state; the caller checks what was sent.
async fn silence_while_settling_is_a_lost_link(profile: Profile) -> Rig {
    let mut r = rig(profile, 50.0, 10_000).await;
    r.client.move_to(&target(20.0)).await.unwrap();
    r.robot.faults(|f| f.silent = true);
    let err = r
        .client
        .wait_settled(&target(20.0).joints_deg)
        .await
        .unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(&err, RobotError::SettleInterrupted { cause, .. }
            if matches!(**cause, RobotError::Disconnected { .. })),
        "{profile:?}: {text}"
    );
    assert!(
        text.contains("no state message within 200 ms"),
        "{profile:?}: {text}"
    );
    assert!(text.contains("STOP"), "{profile:?}: {text}");
    r.robot.faults(|f| f.silent = false);
    r.client.state().await.unwrap();
    r
}

/// A motion that never settles: the deadline, then an acknowledged STOP, and the arm at rest.
async fn never_settling_hits_the_deadline_and_is_stopped(profile: Profile) {
    let mut r = rig(profile, 500.0, 600).await;
    r.robot.faults(|f| f.never_settle = true);
    let err = r.client.move_and_settle(&target(5.0)).await.unwrap_err();
    assert!(
        matches!(
            err,
            RobotError::SettleDeadline {
                stop: StopOutcome::Acknowledged,
                ..
            }
        ),
        "{profile:?}: {err}"
    );
    assert!(r.robot.counters().stops >= 1, "{profile:?}");
    assert!(!r.robot.with_state(|s| s.in_motion()), "{profile:?}");
}

/// Garbage before the reply to STOP: the link resynchronises by reconnecting and STOP,
/// repeatable, gets through on the fresh link.
async fn garbage_before_the_stop_reply_is_resynchronised(profile: Profile) {
    let mut r = rig(profile, 500.0, 5000).await;
    r.client.state().await.unwrap();
    r.robot
        .faults(|f| f.garbage_before_next_reply = Some(vec![0xff, 0xff, 0xff, 0x7f, 1, 2]));
    let stop = r.client.stop().await;
    assert!(stop.is_ok(), "{profile:?}: {stop:?}");
    assert!(r.robot.counters().stops >= 1, "{profile:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_profile_moves_and_settles_within_tolerance() {
    for profile in Profile::ALL {
        let mut r = rig(profile, 500.0, 5000).await;
        let t = target(10.0);
        let report = r
            .client
            .move_and_settle(&t)
            .await
            .unwrap_or_else(|e| panic!("{profile:?}: {e}"));
        assert!(report.max_error_deg <= 0.01, "{profile:?}: {report:?}");
        let joints = r.client.read_joints().await.unwrap();
        assert!(
            (joints[0] - t.joints_deg[0]).abs() <= 0.01,
            "{profile:?}: {joints:?}"
        );
        assert_eq!(r.robot.counters().moves_received, 1, "{profile:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staubli_estop_during_a_move_sends_stop_and_reports_the_fault() {
    estop_during_a_move_is_stopped_reported_and_refuses_the_next(Profile::Staubli).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abb_silence_on_the_state_socket_is_a_lost_link_and_nothing_is_resent() {
    let r = silence_while_settling_is_a_lost_link(Profile::Abb).await;
    // The move was not sent a second time.
    let moves = r.robot.received_moves();
    assert_eq!(
        moves.len(),
        1,
        "only the target point ran (the start was skipped): {moves:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abb_downloads_start_and_end_and_moves_by_duration() {
    // 10 deg at 20 % of 50 deg/s = 1 s: the mock's speed follows from the duration.
    let mut r = rig(Profile::Abb, 50.0, 10_000).await;
    r.client.move_and_settle(&target(10.0)).await.unwrap();
    let moves = r.robot.received_moves();
    assert_eq!(moves.len(), 1, "{moves:?}");
    assert!((moves[0].speed_pct - 20.0).abs() < 0.01, "{moves:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motoman_busy_is_the_only_resend_and_trajectory_mode_ends_after_the_move() {
    let mut r = rig(Profile::Motoman, 500.0, 5000).await;
    r.client.move_and_settle(&target(10.0)).await.unwrap();
    assert_eq!(
        r.client.stats().busy_resends,
        1,
        "one BUSY for point 1, sent again once"
    );
    assert_eq!(r.robot.counters().moves_received, 1);
    // Not in AUTO: refused from STATUS before anything is sent.
    r.robot.with_state(|s| s.mode = ControllerMode::Manual);
    // Refused from the STATUS the client has: wait until it has the one that says MANUAL.
    eventually("the client to see MANUAL", async || {
        let state = r.client.state().await.ok()?;
        (state.mode != ControllerMode::Auto).then_some(())
    })
    .await;
    let err = r.client.move_to(&target(0.0)).await.unwrap_err();
    assert!(
        matches!(err, RobotError::NotReady(NotReady::NotAuto)),
        "{err}"
    );
    assert_eq!(r.robot.counters().moves_received, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fanuc_a_length_prefix_out_of_step_drops_the_link_and_the_move_is_not_resent() {
    let mut r = rig(Profile::Fanuc, 500.0, 5000).await;
    r.robot.faults(|f| f.corrupt_next_reply = true);
    let err = r.client.move_to(&target(10.0)).await.unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, RobotError::MoveUnconfirmed { .. }), "{text}");
    assert!(text.contains("cannot resynchronise"), "{text}");
    assert!(!r.client.is_connected());
    // Fanuc replies before it moves: the point arrived and runs; reading the state
    // reconnects, and the client never sends it again.
    r.client.state().await.unwrap();
    assert_eq!(r.robot.counters().moves_received, 1);
    // The point runs to its end: wait on the joints, not on a clock.
    let joints = eventually("the point to run to its end", async || {
        let joints = r.client.read_joints().await.ok()?;
        ((joints[0] - 10.0).abs() < 0.05).then_some(joints)
    })
    .await;
    assert_eq!(r.robot.counters().moves_received, 1, "{joints:?}");
}

/// Fanuc runs the faults the other profiles run above (e-stop during a move, a silent state
/// socket, a motion that never settles, garbage before a reply): the same outcomes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fanuc_runs_the_same_faults_with_the_same_outcomes() {
    // E-stop while moving: STOP is sent and acknowledged (`ros_relay.kl` answers -4), the
    // fault is reported, and the next move is refused before the wire.
    estop_during_a_move_is_stopped_reported_and_refuses_the_next(Profile::Fanuc).await;

    // Silence on the state socket while settling: a lost link, and the point is not resent.
    let r = silence_while_settling_is_a_lost_link(Profile::Fanuc).await;
    assert_eq!(r.robot.counters().moves_received, 1, "not sent again");

    // Never settling: the deadline, then an acknowledged STOP, and the arm at rest.
    never_settling_hits_the_deadline_and_is_stopped(Profile::Fanuc).await;

    // Garbage before the reply to STOP: the link resynchronises by reconnecting and STOP,
    // repeatable, gets through.
    garbage_before_the_stop_reply_is_resynchronised(Profile::Fanuc).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staubli_a_link_dropped_after_the_point_is_an_unconfirmed_move() {
    let mut r = rig(Profile::Staubli, 500.0, 5000).await;
    r.robot.faults(|f| f.drop_link_on = Some("MOVE"));
    let err = r.client.move_to(&target(10.0)).await.unwrap_err();
    assert!(matches!(err, RobotError::MoveUnconfirmed { .. }), "{err}");
    // The point was queued before the link went down: it runs (the mock's queue feeds the
    // mechanism every 2 ms; a loaded machine may take longer).
    until("the queued point to arrive", || {
        r.robot.counters().moves_received > 0
    })
    .await;
    r.client.state().await.unwrap();
    r.client.read_joints().await.unwrap();
    assert_eq!(r.robot.counters().moves_received, 1, "not sent again");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motoman_never_settling_hits_the_deadline_and_stops() {
    never_settling_hits_the_deadline_and_is_stopped(Profile::Motoman).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_before_a_reply_is_loss_of_sync_not_a_misread_number() {
    garbage_before_the_stop_reply_is_resynchronised(Profile::Staubli).await;
}

#[test]
fn link_config_defaults_and_named_refusals() {
    let parse = |t: &str| toml::from_str::<RobotLinkConfig>(t);
    let ok = parse(
        "link = { kind = \"simple-message\", profile = \"motoman\", host = \"10.0.0.2\", max_joint_speed_deg_s = 200.0 }",
    )
    .unwrap();
    ok.validate().unwrap();
    let scpcal::devices::robot::LinkConfig::SimpleMessage(link) = &ok.link else {
        panic!("simple-message")
    };
    let s = link.validate().unwrap();
    assert_eq!(
        (s.motion_address.as_str(), s.state_address.as_str()),
        ("10.0.0.2:50240", "10.0.0.2:50241")
    );
    let field = |t: &str| match parse(t).unwrap().validate() {
        Err(scpcal::devices::robot::config::ConfigError::Invalid { field, .. }) => field,
        other => panic!("{t}: {other:?}"),
    };
    assert_eq!(
        field("link = { kind = \"simple-message\", profile = \"abb\", host = \"h\" }"),
        "link.max_joint_speed_deg_s"
    );
    assert_eq!(field("link = { kind = \"simple-message\", profile = \"abb\", host = \"h\", max_joint_speed_deg_s = 100.0, byte_order = \"big\" }"), "link.byte_order");
    assert_eq!(field("link = { kind = \"simple-message\", profile = \"fanuc\", host = \"h\", speed_register_pct = 20.0, byte_order = \"little\" }"), "link.byte_order");
    assert_eq!(field("link = { kind = \"simple-message\", profile = \"staubli\", host = \"h\", real_bytes = 8 }"), "link.real_bytes");
    assert_eq!(
        field("link = { kind = \"simple-message\", profile = \"fanuc\", host = \"h\" }"),
        "link.speed_register_pct"
    );
    assert_eq!(field("link = { kind = \"simple-message\", profile = \"staubli\", host = \"h\", motion_port = 7, state_port = 7 }"), "link.state_port");
    assert_eq!(
        field("link = { kind = \"simple-message\", profile = \"staubli\", host = \"h:11000\" }"),
        "link.host"
    );
    assert_eq!(field("link = { kind = \"simple-message\", profile = \"staubli\", host = \"h\", speed_register_pct = 20.0 }"), "link.speed_register_pct");
    let unknown = parse(
        "link = { kind = \"simple-message\", profile = \"staubli\", host = \"h\", sped = 1 }",
    )
    .unwrap_err();
    assert!(unknown.to_string().contains("sped"), "{unknown}");
    let bad_profile =
        parse("link = { kind = \"simple-message\", profile = \"kuka\", host = \"h\" }")
            .unwrap_err();
    assert!(bad_profile.to_string().contains("kuka"), "{bad_profile}");
    // The line-protocol client refuses the kind by name instead of guessing.
    let line = scpcal::devices::robot::RobotClient::from_config(&ok, limits());
    let Err(e) = line else { panic!("refused") };
    assert!(e.to_string().contains("link.kind"), "{e}");
}

#[test]
fn fanuc_refuses_a_speed_cap_it_cannot_enforce_naming_the_register() {
    let mut link = SimpleMessageLink::new(Profile::Fanuc, "127.0.0.1");
    link.speed_register_pct = Some(30.0);
    let Err(e) = SimpleMessageClient::new(&link, settings(1000), limits()) else {
        panic!("a 30 % register above a 25 % cap must be refused")
    };
    let text = e.to_string();
    assert!(
        text.contains("R[1]") && text.contains("link.speed_register_pct"),
        "{text}"
    );
    link.speed_register_pct = Some(25.0);
    assert!(SimpleMessageClient::new(&link, settings(1000), limits()).is_ok());
}

#[test]
fn check_config_explains_what_the_controller_must_run_and_refuses_an_unenforceable_register() {
    use scpcal::cli::daemon::{check_config, CheckConfigArgs};
    let example = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("scpcal.toml");
    let with_link = |link: &str| {
        let text = example.replace(
            "link = { kind = \"tcp\", address = \"192.168.10.20:7400\" }",
            link,
        );
        assert_ne!(text, example, "the example's link line moved");
        std::fs::write(&file, text).unwrap();
        let mut out = Vec::new();
        let result = check_config(&CheckConfigArgs { file: file.clone() }, &mut out);
        (result, String::from_utf8(out).unwrap())
    };
    let (ok, out) = with_link(
        "link = { kind = \"simple-message\", profile = \"fanuc\", host = \"192.168.1.20\", speed_register_pct = 20.0 }",
    );
    assert!(ok.is_ok(), "{ok:?}");
    assert!(out.contains("simple-message profile fanuc (motion 192.168.1.20:11000, state 192.168.1.20:11002, Big-endian"), "{out}");
    assert!(out.contains("ros_relay") && out.contains("R[1]"), "{out}");
    // The example caps speed at 25 %: a 30 % register cannot be enforced.
    let (refused, _) = with_link(
        "link = { kind = \"simple-message\", profile = \"fanuc\", host = \"192.168.1.20\", speed_register_pct = 30.0 }",
    );
    let text = refused.unwrap_err().to_string();
    assert!(
        text.contains("links.robot") && text.contains("R[1]"),
        "{text}"
    );
    let (bad, _) = with_link(
        "link = { kind = \"simple-message\", profile = \"abb\", host = \"192.168.125.1\" }",
    );
    assert!(bad
        .unwrap_err()
        .to_string()
        .contains("max_joint_speed_deg_s"));
}

/// The four fault rows above (e-stop during a move, a silent state socket while settling, a
/// motion that never settles, garbage before the STOP's reply) on every profile: the named
/// tests above run some of them per profile and Fanuc all four; these are the rest, so each
/// of the four servers meets all four.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_profile_meets_every_fault_row() {
    for profile in [Profile::Abb, Profile::Motoman, Profile::Staubli] {
        if profile != Profile::Staubli {
            estop_during_a_move_is_stopped_reported_and_refuses_the_next(profile).await;
            garbage_before_the_stop_reply_is_resynchronised(profile).await;
        }
        if profile != Profile::Abb {
            let r = silence_while_settling_is_a_lost_link(profile).await;
            assert_eq!(
                r.robot.counters().moves_received,
                1,
                "{profile:?}: not sent again"
            );
        }
        if profile != Profile::Motoman {
            never_settling_hits_the_deadline_and_is_stopped(profile).await;
        }
    }
}

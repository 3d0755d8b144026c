//! The UR link (`protocol/ur.md`) against the mock UR controller over real sockets: moves,
//! limits, safety stops, remote control off, silence, dropped links, a CB3 at too high a rate.

use scpcal::devices::robot::config::SettleConfig;
use scpcal::devices::robot::ur::rtde::UrcontrolVersion;
use scpcal::devices::robot::ur::UrClient;
use scpcal::devices::robot::{
    Backoff, LinkConfig, MotionLimits, MoveTarget, NotReady, RobotController, RobotError,
    RobotLinkConfig, UrLinkConfig,
};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::ur::{MockUr, MockUrConfig, MockUrServer};
use std::time::Duration;

/// A bound for what should happen soon; only a failing test waits this long.
const PATIENCE: Duration = Duration::from_secs(30);

pub struct UrRig {
    pub robot: MockRobot,
    pub ur: MockUr,
    pub server: MockUrServer,
}

pub async fn rig(config: MockUrConfig) -> UrRig {
    let robot = MockRobot::new(MockRobotConfig {
        max_joint_speed_deg_s: 500.0,
        ..MockRobotConfig::default()
    });
    let ur = MockUr::new(robot.clone(), config);
    let server = ur.serve().await.expect("mock UR listens");
    UrRig { robot, ur, server }
}

/// Short timeouts; 500 deg/s at 100 %, like the mock.
pub fn link_config(server: &MockUrServer) -> RobotLinkConfig {
    RobotLinkConfig {
        link: LinkConfig::Ur(UrLinkConfig {
            rtde_port: server.rtde_addr().port(),
            script_port: server.script_addr().port(),
            max_joint_speed_deg_s: 500.0,
            max_joint_accel_deg_s2: 2000.0,
            accept_timeout_ms: 500,
            ..UrLinkConfig::new("127.0.0.1")
        }),
        request_timeout_ms: 300,
        connect_timeout_ms: 300,
        read_retries: 1,
        backoff: Backoff::new(Duration::from_millis(10), Duration::from_millis(40), 2.0, 3)
            .expect("backoff"),
        settle: SettleConfig {
            tolerance_deg: 0.01,
            consecutive_reads: 3,
            poll_interval_ms: 5,
            deadline_ms: 5_000,
        },
    }
}

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-360.0; 6],
        joint_max_deg: vec![360.0; 6],
        max_speed_pct: 50.0,
    }
}

fn client(rig: &UrRig) -> UrClient {
    UrClient::from_config(&link_config(&rig.server), limits()).expect("client")
}

fn away_from(robot: &MockRobot, delta_deg: f64) -> MoveTarget {
    let mut joints_deg = robot.actual_joints_deg();
    joints_deg[0] += delta_deg;
    joints_deg[2] -= delta_deg / 2.0;
    MoveTarget {
        joints_deg,
        speed_pct: 10.0,
    }
}

async fn bounded<T>(what: &str, f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(PATIENCE, f)
        .await
        .unwrap_or_else(|_| panic!("{what} took longer than {PATIENCE:?}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_move_is_one_movej_program_and_settles_at_the_target() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    let id = bounded("identify", ur.identify()).await.unwrap();
    assert_eq!(
        (id.axis_count, id.controller_name.as_str()),
        (6, "UR-5.15.0.0")
    );
    assert!(ur.state().await.unwrap().ready_for_motion());
    let target = away_from(&rig.robot, 20.0);
    let report = bounded("move", ur.move_and_settle(&target)).await.unwrap();
    assert!(report.max_error_deg <= 0.01, "{report:?}");
    let moves = rig.robot.received_moves();
    assert_eq!(moves.len(), 1);
    for (got, want) in moves[0].joints_deg.iter().zip(&target.joints_deg) {
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }
    // 10 % of 500 deg/s, as the mock's percentage of its own 500 deg/s.
    assert!(
        (moves[0].speed_pct - 10.0).abs() < 1e-3,
        "{}",
        moves[0].speed_pct
    );
    let counters = rig.ur.counters();
    assert_eq!(
        (counters.programs_received, counters.programs_refused),
        (1, 0)
    );
    let state = ur.state().await.unwrap();
    assert!(!state.in_motion && state.ready_for_motion());
    let joints = ur.read_joints().await.unwrap();
    assert!((joints[0] - target.joints_deg[0]).abs() <= 0.01);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_are_checked_before_anything_is_sent() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    let mut target = away_from(&rig.robot, 10.0);
    target.joints_deg[3] = 400.0;
    assert!(matches!(
        ur.move_to(&target).await,
        Err(RobotError::Limit(_))
    ));
    target.joints_deg[3] = 0.0;
    target.speed_pct = 60.0;
    assert!(matches!(
        ur.move_to(&target).await,
        Err(RobotError::Limit(_))
    ));
    assert_eq!(rig.ur.counters().script_connections, 0);
    assert_eq!(
        rig.ur.counters().rtde_connections,
        0,
        "not even a state read"
    );
    // And a UR link needs six joint limits.
    let mut five = limits();
    five.joint_min_deg.pop();
    five.joint_max_deg.pop();
    assert!(UrClient::from_config(&link_config(&rig.server), five).is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_protective_stop_during_the_move_is_a_fault_and_stopj_is_sent() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    let target = away_from(&rig.robot, 60.0);
    ur.move_to(&target).await.unwrap();
    rig.ur.faults(|f| f.protective_stop = true);
    let err = bounded("settle", ur.wait_settled(&target.joints_deg))
        .await
        .unwrap_err();
    match err {
        RobotError::FaultDuringMove { reason, stop, .. } => {
            // Named in words, as the README's fault table says (issue 21, defect 5).
            assert_eq!(
                reason,
                NotReady::Fault(scpcal::devices::robot::Fault::named(
                    1003,
                    "protective stop"
                ))
            );
            assert!(
                reason.to_string().contains("fault 1003 (protective stop)"),
                "{reason}"
            );
            assert_eq!(stop, scpcal::devices::robot::StopOutcome::Written);
        }
        other => panic!("{other}"),
    }
    // The secondary interface has no acknowledgement: `Written` means stopj was written, and
    // the mock runs it a moment later (this raced under load in CI).
    let (ur_mock, robot) = (rig.ur.clone(), rig.robot.clone());
    bounded("stopj received and run", async move {
        while ur_mock.counters().programs_received < 2 || robot.with_state(|s| s.in_motion()) {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    assert_eq!(rig.ur.counters().programs_received, 2, "movej, then stopj");
    // Ready again once the operator clears it; before that, no move is sent.
    assert!(matches!(
        ur.move_to(&target).await,
        Err(RobotError::NotReady(NotReady::Fault(
            scpcal::devices::robot::error::Fault { code: 1003, .. }
        )))
    ));
    assert_eq!(rig.ur.counters().programs_received, 2);
    rig.ur.faults(|f| f.protective_stop = false);
    bounded("move again", ur.move_and_settle(&target))
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_emergency_stop_during_the_move_is_reported_as_e_stop() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    let target = away_from(&rig.robot, 60.0);
    ur.move_to(&target).await.unwrap();
    rig.robot.with_state(|s| s.estop = true);
    let err = bounded("settle", ur.wait_settled(&target.joints_deg))
        .await
        .unwrap_err();
    assert!(
        matches!(
            err,
            RobotError::FaultDuringMove {
                reason: NotReady::EStop,
                ..
            }
        ),
        "{err}"
    );
    let state = ur.state().await.unwrap();
    assert!(state.estop && !state.servo_on);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_remote_control_off_the_move_is_unconfirmed_and_not_sent_again() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    rig.ur.faults(|f| f.remote_control_off = true);
    let before = rig.robot.actual_joints_deg();
    let err = bounded("move", ur.move_to(&away_from(&rig.robot, 10.0)))
        .await
        .unwrap_err();
    assert!(matches!(err, RobotError::MoveUnconfirmed { .. }), "{err}");
    assert!(err.to_string().contains("remote control"), "{err}");
    let counters = rig.ur.counters();
    assert_eq!(
        (counters.programs_received, counters.programs_refused),
        (1, 1)
    );
    assert_eq!(rig.robot.actual_joints_deg(), before, "nothing moved");
    // The link itself is fine: the state reads, and nothing was re-sent meanwhile.
    assert!(!ur.state().await.unwrap().in_motion);
    assert_eq!(rig.ur.counters().programs_received, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_controller_is_a_timeout_and_the_link_recovers() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    ur.state().await.unwrap();
    rig.robot.faults(|f| f.silent = true);
    let err = bounded("state", ur.state()).await.unwrap_err();
    assert!(matches!(err, RobotError::Timeout { .. }), "{err}");
    rig.robot.faults(|f| f.silent = false);
    assert!(bounded("state", ur.state())
        .await
        .unwrap()
        .ready_for_motion());
    assert!(ur.stats().disconnects >= 1 && ur.stats().timeouts >= 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dropped_link_during_the_move_is_ridden_out_without_resending() {
    let rig = rig(MockUrConfig::default()).await;
    let mut ur = client(&rig);
    let target = away_from(&rig.robot, 40.0);
    ur.move_to(&target).await.unwrap();
    rig.robot.drop_links();
    let report = bounded("settle", ur.wait_settled(&target.joints_deg))
        .await
        .unwrap();
    assert!(report.reconnects >= 1, "{report:?}");
    assert_eq!(
        rig.ur.counters().programs_received,
        1,
        "the move was not re-sent"
    );
    assert!(rig.ur.counters().rtde_connections >= 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_move_that_never_settles_hits_the_deadline_and_is_stopped() {
    let rig = rig(MockUrConfig::default()).await;
    let mut config = link_config(&rig.server);
    config.settle.deadline_ms = 600;
    let mut ur = UrClient::from_config(&config, limits()).unwrap();
    rig.robot.faults(|f| f.never_settle = true);
    let target = away_from(&rig.robot, 5.0);
    let err = bounded("move", ur.move_and_settle(&target))
        .await
        .unwrap_err();
    assert!(matches!(err, RobotError::SettleDeadline { .. }), "{err}");
    // The stop program is only written (`StopOutcome::Written`); the controller runs it a
    // moment later.
    let robot = rig.robot.clone();
    bounded("stopj halts it", async move {
        while robot.with_state(|s| s.in_motion()) {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    assert_eq!(rig.ur.counters().programs_received, 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cb3_controller_refuses_a_rate_above_125_hz_by_name() {
    let rig = rig(MockUrConfig {
        version: UrcontrolVersion {
            major: 3,
            minor: 15,
            bugfix: 8,
            build: 0,
        },
        max_frequency_hz: 125.0,
        ..MockUrConfig::default()
    })
    .await;
    let mut config = link_config(&rig.server);
    if let LinkConfig::Ur(ur) = &mut config.link {
        ur.frequency_hz = 500.0;
    }
    let mut ur = UrClient::from_config(&config, limits()).unwrap();
    let err = bounded("state", ur.state()).await.unwrap_err();
    assert!(
        matches!(err, RobotError::Handshake { .. }) && err.to_string().contains("125"),
        "{err}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nothing_listening_is_a_connect_error_and_no_program_is_sent() {
    let rig = rig(MockUrConfig::default()).await;
    let mut config = link_config(&rig.server);
    // Ports that were free a moment ago and have nobody listening now.
    let free = || {
        std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    };
    if let LinkConfig::Ur(ur) = &mut config.link {
        ur.rtde_port = free();
        ur.script_port = free();
    }
    let mut ur = UrClient::from_config(&config, limits()).unwrap();
    let err = bounded("state", ur.state()).await.unwrap_err();
    assert!(matches!(err, RobotError::Connect { .. }), "{err}");
    assert!(matches!(ur.stop().await, Err(RobotError::Connect { .. })));
}

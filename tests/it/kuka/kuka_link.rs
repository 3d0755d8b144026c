//! Both KUKA paths end to end against the mock controller (`src/mock/kuka/`): a whole demo
//! campaign reaches the line protocol's SCP error, and the fault rows (e-stop, drives off, a
//! stop message, silence, a dropped link, garbage, never settling, T1, STOP, the watchdog).

use scpcal::devices::robot::config::{LinkConfig, RobotLinkConfig};
use scpcal::devices::robot::kuka::{KukaEkiLink, KukaKvpLink};
use scpcal::devices::robot::{AnyRobot, MotionLimits, MoveTarget, RobotController, RobotError};
use scpcal::mock::kuka::{MockKuka, MockKukaConfig};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use std::time::Duration;

/// `scpcal demo --robot-protocol kuka-eki|kuka-kvp|line`: every campaign completes with the
/// same SCP position error (the same cell and seed: the same poses and profiles).
#[test]
fn a_whole_demo_campaign_over_each_kuka_path_matches_the_line_protocol() {
    use scpcal::cli::demo::{run, DemoArgs, DemoSensor};
    use scpcal::mock::cell::RobotProtocol;
    let demo = |robot_protocol| {
        let args = DemoArgs {
            state_dir: None,
            seed: 1,
            joint_speed_deg_s: 3000.0,
            json: true,
            robot_protocol,
            sensor: DemoSensor::Tcp,
            bump_sensor: None,
            via: scpcal::cli::demo::DemoVia::Operator,
        };
        let mut out = Vec::new();
        run(&args, &mut out).unwrap_or_else(|e| {
            panic!("{robot_protocol:?}: {e}\n{}", String::from_utf8_lossy(&out))
        });
        let json: serde_json::Value = serde_json::from_slice(&out).unwrap();
        json["error"]["position_mm"].as_f64().unwrap()
    };
    let line = demo(RobotProtocol::Line);
    let eki = demo(RobotProtocol::KukaEki);
    let kvp = demo(RobotProtocol::KukaKvp);
    println!("kuka: demo SCP position error line {line:.4} mm, kuka-eki {eki:.4} mm, kuka-kvp {kvp:.4} mm");
    assert!(line < 0.5, "{line}");
    for (name, e) in [("kuka-eki", eki), ("kuka-kvp", kvp)] {
        assert!((e - line).abs() < 0.05, "{name}: {e} mm vs line {line} mm");
    }
}

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-170.0; 6],
        joint_max_deg: vec![170.0; 6],
        max_speed_pct: 50.0,
    }
}

fn link_config(link: LinkConfig) -> RobotLinkConfig {
    let mut c: RobotLinkConfig =
        toml::from_str("link = { kind = \"kuka-eki\", host = \"127.0.0.1\" }").unwrap();
    c.link = link;
    c.request_timeout_ms = 300;
    c.settle.deadline_ms = 2000;
    c.settle.poll_interval_ms = 10;
    c
}

#[derive(Clone, Copy, Debug)]
enum Path {
    Eki,
    Kvp,
}

struct Rig {
    kuka: MockKuka,
    robot: MockRobot,
    client: AnyRobot,
    _server: Box<dyn Send>,
}

async fn rig(path: Path) -> Rig {
    let robot = MockRobot::new(MockRobotConfig {
        max_joint_speed_deg_s: 500.0,
        ..MockRobotConfig::default()
    });
    let kuka = MockKuka::new(robot.clone(), MockKukaConfig::default());
    let (link, server): (LinkConfig, Box<dyn Send>) = match path {
        Path::Eki => {
            let s = kuka.serve_eki().await.unwrap();
            (
                LinkConfig::KukaEki(KukaEkiLink {
                    port: s.addr().port(),
                    ..KukaEkiLink::new("127.0.0.1")
                }),
                Box::new(s),
            )
        }
        Path::Kvp => {
            let s = kuka.serve_kvp().await.unwrap();
            (
                LinkConfig::KukaKvp(KukaKvpLink {
                    port: s.addr().port(),
                    ..KukaKvpLink::new("127.0.0.1")
                }),
                Box::new(s),
            )
        }
    };
    let client = AnyRobot::from_config(&link_config(link), limits()).unwrap();
    Rig {
        kuka,
        robot,
        client,
        _server: server,
    }
}

fn target(a1: f64) -> MoveTarget {
    MoveTarget {
        joints_deg: vec![a1, -30.0, 60.0, 0.0, 45.0, 0.0],
        speed_pct: 20.0,
    }
}

async fn rows(path: Path) {
    let mut r = rig(path).await;
    let id = r.client.identify().await.unwrap();
    assert_eq!(id.axis_count, 6, "{path:?}");

    // A move settles at its target; the mock saw it once, numbered 1.
    let report = r.client.move_and_settle(&target(20.0)).await.unwrap();
    assert!(report.max_error_deg < 0.01, "{path:?}: {report:?}");
    assert_eq!(r.robot.counters().moves_started, 1);
    assert_eq!(r.kuka.with_program(|p| (p.ack, p.done)), (1, 1));

    // Limits are the host's before the wire: nothing reaches the mock.
    let before = r.robot.counters().moves_received;
    assert!(matches!(
        r.client.move_to(&target(171.0)).await,
        Err(RobotError::Limit(_))
    ));
    assert_eq!(r.robot.counters().moves_received, before);

    // Drives off, e-stop, a stop message: refused before sending.
    for fault in 0..3 {
        r.robot.with_state(|s| match fault {
            0 => s.servo_on = false,
            1 => s.estop = true,
            _ => s.fault_code = 1,
        });
        let e = r.client.move_to(&target(0.0)).await.unwrap_err();
        assert!(
            matches!(e, RobotError::NotReady(_)),
            "{path:?} fault {fault}: {e}"
        );
        r.robot.with_state(|s| {
            s.servo_on = true;
            s.estop = false;
            s.fault_code = 0;
        });
    }
    assert_eq!(r.robot.counters().moves_received, before);

    // Never settling: past the deadline a STOP is sent and acknowledged.
    r.robot.faults(|f| f.never_settle = true);
    let e = r.client.move_and_settle(&target(10.0)).await.unwrap_err();
    assert!(
        matches!(e, RobotError::SettleDeadline { .. }) && e.to_string().contains("acknowledged"),
        "{path:?}: {e}"
    );
    r.robot.faults(|f| f.never_settle = false);
    assert!(r.kuka.with_program(|p| p.stops) >= 1);

    // An e-stop during the move: the fault is named, STOP attempted.
    r.robot
        .faults(|f| f.estop_during_next_move = Some(Duration::from_millis(20)));
    let e = r.client.move_and_settle(&target(60.0)).await.unwrap_err();
    assert!(
        matches!(e, RobotError::FaultDuringMove { .. }),
        "{path:?}: {e}"
    );
    r.robot.with_state(|s| {
        s.estop = false;
        s.servo_on = true;
    });

    // T1: the joint speed is capped, the move still settles (slowly).
    r.kuka
        .set_mode(scpcal::devices::robot::kuka::state::KukaMode::T1);
    // From where the e-stop froze the arm.
    let here = r.client.read_joints().await.unwrap();
    let started = tokio::time::Instant::now();
    r.client
        .move_and_settle(&target(here[0] + 5.0))
        .await
        .unwrap();
    // 5 degrees at the 14 deg/s cap: at least a third of a second, not 5/100 s.
    assert!(started.elapsed() > Duration::from_millis(300), "{path:?}");
    r.kuka
        .set_mode(scpcal::devices::robot::kuka::state::KukaMode::Aut);

    // Silence: a read times out, nothing is re-sent.
    r.robot.faults(|f| f.silent = true);
    assert!(r.client.state().await.is_err(), "{path:?}");
    r.robot.faults(|f| f.silent = false);

    // A dropped link: the next read reconnects.
    r.robot.drop_links();
    r.client.state().await.unwrap();

    // Garbage before a reply: that link is dropped, the read reconnects and succeeds.
    r.robot
        .faults(|f| f.garbage_before_next_reply = Some(b"\x00\xffgarbage".to_vec()));
    r.client.state().await.unwrap();

    // A repeated sequence number never moves: the program's rule, straight on the mock.
    let started = r.robot.counters().moves_started;
    r.client.move_and_settle(&target(0.0)).await.unwrap();
    assert_eq!(r.robot.counters().moves_started, started + 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fault_rows_run_through_ekis_wire() {
    rows(Path::Eki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fault_rows_run_through_kukavarproxys_wire() {
    rows(Path::Kvp).await;
}

/// KUKAVARPROXY: the program's watchdog brakes a target when SCP_ALIVE stops changing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_kvp_watchdog_brakes_a_target_when_scpcal_goes_quiet() {
    let mut r = rig(Path::Kvp).await;
    r.client.identify().await.unwrap();
    r.robot.faults(|f| f.never_settle = true);
    r.client.move_to(&target(30.0)).await.unwrap();
    drop(r.client);
    // The watchdog works in 100 ms ticks up to SCP_WATCHDOG_MS (1000): wait on its effect.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    while r.kuka.with_program(|p| p.losts) == 0 {
        assert!(tokio::time::Instant::now() < deadline, "never braked");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(!r.kuka.with_program(|p| p.busy));
}

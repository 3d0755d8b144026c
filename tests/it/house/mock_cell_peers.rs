//! `scpcal mock-cell` with peers (`protocol/mock-cell.md`): `--robot-protocol kuka-eki` and
//! `kuka-kvp` serve the mock KUKA controller, written into `--write-config` and reached by
//! the daemon's KUKA link, with the robot and KUKA commands of the control port acting on
//! it; and the sensor fault commands act on the mock Gocator as on the line sensor.

use scpcal::cli::mock_cell::{control_command_with, CellPeers};
use scpcal::devices::robot::message::ControllerMode;
use scpcal::devices::robot::{AnyRobot, LinkConfig, MotionLimits};
use scpcal::devices::sensor::{open, LineSensor, Measurement, SensorError};
use scpcal::mock::cell::{MockCell, MockCellConfig};
use std::io::{BufRead, BufReader, Write};

fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-170.0; 6],
        joint_max_deg: vec![170.0; 6],
        max_speed_pct: 50.0,
    }
}

/// Sends `command` to the control port and returns the reply line.
fn control(address: &str, command: &str) -> String {
    let mut s = std::net::TcpStream::connect(address).expect("control port");
    s.write_all(format!("{command}\n").as_bytes()).unwrap();
    let mut reply = String::new();
    BufReader::new(s).read_line(&mut reply).unwrap();
    reply.trim().to_string()
}

struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

async fn kuka_cell_serves(protocol: &str, endpoint: &str) {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("cell.toml");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(["mock-cell", "--robot-protocol", protocol, "--write-config"])
        .arg(&config)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().expect("piped stdout");
    let child = Child(child);
    let mut first = String::new();
    BufReader::new(stdout).read_line(&mut first).unwrap();
    let endpoints: serde_json::Value =
        serde_json::from_str(&first).unwrap_or_else(|e| panic!("{e}: {first}"));
    let served = endpoints[endpoint]
        .as_str()
        .unwrap_or_else(|| panic!("no {endpoint} in {first}"))
        .to_string();
    let control_addr = endpoints["control"].as_str().unwrap().to_string();
    // The configuration written for `serve` points the robot link at that controller.
    let raw: scpcal::daemon::config::RawConfig =
        toml::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    let port = match &raw.links.robot.link {
        LinkConfig::KukaEki(link) if protocol == "kuka-eki" => link.port,
        LinkConfig::KukaKvp(link) if protocol == "kuka-kvp" => link.port,
        other => panic!("{protocol}: the written link is {other:?}"),
    };
    assert!(served.ends_with(&format!(":{port}")), "{served} vs {port}");
    // The daemon's link reaches it, and the control port's commands act on it.
    let mut robot = AnyRobot::from_config(&raw.links.robot, limits()).unwrap();
    assert_eq!(robot.identify().await.unwrap().axis_count, 6, "{protocol}");
    let state = robot.state().await.unwrap();
    assert!(state.servo_on && !state.estop, "{protocol}: {state:?}");
    assert_eq!(state.mode, ControllerMode::Auto, "{protocol}");
    assert_eq!(control(&control_addr, "estop on"), "ok");
    assert_eq!(control(&control_addr, "kuka-mode T1"), "ok");
    let state = robot.state().await.unwrap();
    assert!(state.estop, "{protocol}: {state:?}");
    assert_eq!(state.mode, ControllerMode::Manual, "{protocol}");
    assert_eq!(
        control(&control_addr, "kuka-override 150"),
        "err kuka-override takes a percentage 0..100"
    );
    assert_eq!(
        control(&control_addr, "kuka-mode X9"),
        "err kuka-mode takes T1, T2, AUT or EX"
    );
    drop(child);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mock_cell_serves_the_kuka_eki_controller() {
    kuka_cell_serves("kuka-eki", "kuka_eki").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mock_cell_serves_the_kuka_kvp_controller() {
    kuka_cell_serves("kuka-kvp", "kuka_kvp").await;
}

fn profile(m: Measurement) -> scpcal::core::profile::Profile {
    match m {
        Measurement::Profile(p) => p,
        other => panic!("{other:?}"),
    }
}

/// The sensor fault commands act on the Gocator the cell serves: silence, a dropped link,
/// garbage, stale frames, missed triggers, an aligned sensor.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_sensor_fault_commands_act_on_the_gocator_too() {
    let config = MockCellConfig::default();
    let cell = MockCell::start(&config).await.unwrap();
    let gocator = scpcal::cli::gocator_peer::start(cell.crossing_source(), &config)
        .await
        .unwrap();
    let mut link = scpcal::devices::sensor::SensorLinkConfig::new("");
    scpcal::cli::gocator_peer::point_link_at(
        &gocator,
        scpcal::cli::gocator_peer::standoff_mm(&config),
        &mut link,
    );
    link.trigger_timeout_ms = 400;
    link.connect_timeout_ms = 300;
    let mut sensor: Box<dyn LineSensor> = open(&link).unwrap();
    let peers = CellPeers {
        gocator: Some(gocator.faults()),
        kuka: None,
    };
    let say = |line: &str| {
        let reply = control_command_with(line, &cell, &peers);
        assert_eq!(reply, "ok", "`{line}`");
    };
    let first = profile(sensor.trigger().await.unwrap());

    say("sensor-silent on");
    let e = sensor.trigger().await.unwrap_err();
    assert!(
        matches!(
            e,
            SensorError::NoMeasurement { .. } | SensorError::Connect { .. }
        ),
        "{e}"
    );
    say("sensor-silent off");
    profile(sensor.trigger().await.unwrap());

    let before = sensor.stats();
    say("drop-links");
    profile(sensor.trigger().await.unwrap());
    say("sensor-garbage 64");
    profile(sensor.trigger().await.unwrap());
    let after = sensor.stats();
    assert!(
        after.link_losses >= before.link_losses + 2,
        "{before:?} -> {after:?}"
    );

    let before = sensor.stats();
    say("stale-frames 1");
    let p = profile(sensor.trigger().await.unwrap());
    let after = sensor.stats();
    assert!(p.frame_counter > first.frame_counter);
    assert!(
        after.stale_replies + after.repeated_frames > before.stale_replies + before.repeated_frames,
        "{after:?}"
    );

    let before = sensor.stats().missed_replies;
    say("miss-triggers 1");
    profile(sensor.trigger().await.unwrap());
    assert_eq!(sensor.stats().missed_replies, before + 1);

    // Aligned from now on: the reconnect after a dropped link refuses it by name.
    say("aligned on");
    say("drop-links");
    let e = sensor.trigger().await.unwrap_err();
    assert!(e.to_string().contains("aligned"), "{e}");
    say("aligned off");

    // Without a Gocator, `aligned` says what it needs; the KUKA commands likewise.
    let none = CellPeers::default();
    assert!(control_command_with("aligned on", &cell, &none).starts_with("err"));
    assert!(control_command_with("kuka-mode T1", &cell, &none).starts_with("err"));
}

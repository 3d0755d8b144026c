//! Issue 21, defect 4: `scpcal mock-cell --sensor-only --follow FILE`. The mock sensor reads the
//! joints of a robot it does not drive through the daemon's own robot wire, read-only, and
//! renders the simulated jig there, so a whole campaign runs against a controller (here the
//! line protocol's and UR's mock controllers standing in for a vendor's offline simulator)
//! with no sensor.
//!
//! - Read-only, observed on the robot side of the wire: the follower's requests are readings
//!   only, no MOVE or STOP ever arrives (line protocol), no program is ever sent (UR).
//! - A campaign driven by the daemon against the controller, with a separate `scpcal
//!   mock-cell --sensor-only --follow` process as its only sensor, finds the cell's SCP.

use crate::harness::{result_sensor, scpcal_bin, Daemon, PATIENCE};
use scpcal::core::sim::SimCell;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::operator::OperatorConfig;
use scpcal::devices::robot::config::{LinkConfig, RobotLinkConfig};
use scpcal::devices::robot::message::Request;
use scpcal::devices::robot::UrLinkConfig;
use scpcal::mock::cell::{MockCell, MockCellConfig};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::ur::{MockUr, MockUrConfig};
use std::io::{BufRead, BufReader, Write};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::Instant;

/// A controller standing alone (not a mock cell): the arm at the world's first taught pose.
fn controller_arm(config: &MockCellConfig) -> MockRobot {
    let world = SimCell::new(&config.sim).expect("the default world");
    let n = world.robot_nominal.joint_count();
    MockRobot::new(MockRobotConfig {
        initial_joints_deg: world.truth.placements[0]
            .taught_joints_rad
            .iter()
            .map(|q| q.to_degrees())
            .collect(),
        joint_min_deg: vec![-360.0; n],
        joint_max_deg: vec![360.0; n],
        max_joint_speed_deg_s: 3000.0,
        ..MockRobotConfig::default()
    })
}

fn link(link: LinkConfig) -> RobotLinkConfig {
    let mut c: RobotLinkConfig =
        toml::from_str("link = { kind = \"tcp\", address = \"127.0.0.1:1\" }").unwrap();
    c.link = link;
    c.request_timeout_ms = 300;
    c.connect_timeout_ms = 300;
    c
}

/// The arm moves on its own (another program drives it); the following cell's arm, what its
/// sensor renders, goes where it went.
async fn the_shadow_follows(cell: &MockCell, robot: &MockRobot) {
    let follower = cell.follower().expect("a sensor-only cell");
    assert!(
        follower.reading_after(Instant::now(), PATIENCE).await,
        "a first reading"
    );
    let mut elsewhere = robot.actual_joints_deg();
    elsewhere[0] += 7.5;
    elsewhere[4] -= 3.25;
    robot.with_state(|s| s.place_at(&elsewhere));
    assert!(follower.reading_after(Instant::now(), PATIENCE).await);
    let shadow = cell.robot.actual_joints_deg();
    for (a, b) in shadow.iter().zip(&elsewhere) {
        assert!((a - b).abs() < 1e-6, "{shadow:?} vs {elsewhere:?}");
    }
    assert_eq!(follower.latest().last_error, None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn following_over_the_line_protocol_only_reads() {
    let config = MockCellConfig::default();
    let robot = controller_arm(&config);
    let server = robot.serve_tcp().await.unwrap();
    // The robot side of the wire: every request the controller receives.
    let seen: Arc<Mutex<Vec<Request>>> = Arc::default();
    let record = seen.clone();
    robot.on_request(Some(Box::new(move |request, _| {
        record.lock().unwrap().push(request.clone())
    })));
    let follow = link(LinkConfig::Tcp {
        address: server.addr().to_string(),
    });
    let cell = MockCell::start_following(&config, "127.0.0.1:0", &follow)
        .await
        .expect("a sensor-only cell");
    assert_eq!(cell.served_robot_addr(), None, "no robot served");
    the_shadow_follows(&cell, &robot).await;
    let seen = seen.lock().unwrap().clone();
    assert!(seen.len() >= 4, "{seen:?}");
    assert!(
        seen.iter()
            .all(|r| matches!(r, Request::Identify | Request::State | Request::ReadJoints)),
        "only readings reach the controller: {seen:?}"
    );
    let counters = robot.counters();
    assert_eq!((counters.moves_received, counters.stops), (0, 0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn following_a_ur_controller_sends_no_program() {
    let config = MockCellConfig::default();
    let robot = controller_arm(&config);
    let ur = MockUr::new(robot.clone(), MockUrConfig::default());
    let server = ur.serve().await.unwrap();
    let follow = link(LinkConfig::Ur(UrLinkConfig {
        rtde_port: server.rtde_addr().port(),
        script_port: server.script_addr().port(),
        ..UrLinkConfig::new("127.0.0.1")
    }));
    let cell = MockCell::start_following(&config, "127.0.0.1:0", &follow)
        .await
        .expect("a sensor-only cell");
    the_shadow_follows(&cell, &robot).await;
    let seen = ur.counters();
    assert!(seen.rtde_connections >= 1, "{seen:?}");
    assert_eq!(
        (seen.script_connections, seen.programs_received),
        (0, 0),
        "nothing on the secondary interface, where moves and stops go: {seen:?}"
    );
    assert_eq!(robot.counters().moves_received, 0);
}

/// One control-port command to the child cell; its reply line.
fn control(address: &str, command: &str) -> String {
    let mut stream = std::net::TcpStream::connect(address).expect("the control port");
    stream.write_all(format!("{command}\n").as_bytes()).unwrap();
    let mut reply = String::new();
    BufReader::new(stream).read_line(&mut reply).unwrap();
    reply.trim().to_string()
}

/// Kills the child cell however the test ends.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_against_a_controller_with_a_following_mock_sensor_finds_the_scp() {
    let config = MockCellConfig::default();
    let robot = controller_arm(&config);
    let server = robot.serve_tcp().await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The daemon's robot link, alone in a file: what `--follow` reads.
    let follow_file = dir.path().join("robot.toml");
    std::fs::write(
        &follow_file,
        format!(
            "request_timeout_ms = 300\nlink = {{ kind = \"tcp\", address = \"{}\" }}\n",
            server.addr()
        ),
    )
    .unwrap();
    let cell_file = dir.path().join("cell.toml");
    let mut child = std::process::Command::new(scpcal_bin())
        .args(["mock-cell", "--sensor-only", "--follow"])
        .arg(&follow_file)
        .arg("--write-config")
        .arg(&cell_file)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("scpcal mock-cell starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let child = Child(child);
    let mut first = String::new();
    BufReader::new(stdout).read_line(&mut first).unwrap();
    let endpoints: serde_json::Value =
        serde_json::from_str(&first).unwrap_or_else(|e| panic!("{e}: {first}"));
    assert_eq!(endpoints["robot"], serde_json::Value::Null, "{first}");
    assert_eq!(
        endpoints["follow"],
        format!("tcp {}", server.addr()).as_str(),
        "{first}"
    );
    let cell_control = endpoints["control"].as_str().unwrap().to_string();

    // The configuration the cell wrote: the daemon drives the followed controller, the
    // following cell is its sensor.
    let mut raw: scpcal::daemon::config::RawConfig =
        toml::from_str(&std::fs::read_to_string(&cell_file).unwrap()).unwrap();
    assert_eq!(
        raw.links.robot.link,
        LinkConfig::Tcp {
            address: server.addr().to_string()
        }
    );
    assert_eq!(
        raw.links.sensor.address,
        endpoints["sensor"].as_str().unwrap()
    );
    raw.operator = OperatorConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        ..OperatorConfig::default()
    };
    let daemon = Daemon::start(raw).await;
    let mut operator = daemon.client().await;
    let mut events = daemon.events().await;
    operator
        .call(Command::Start { campaign: None })
        .await
        .expect("start");
    let give_up = Instant::now() + Duration::from_secs(300);
    loop {
        assert!(Instant::now() < give_up, "the campaign did not end");
        match events.next().await {
            Some(Event::Phase { phase, reason, .. }) => match phase {
                Phase::WaitingForJig => {
                    let moved = control(&cell_control, "next-placement");
                    assert!(moved.starts_with("ok placement"), "{moved}");
                    operator.call(Command::Continue).await.expect("continue");
                }
                Phase::AwaitingDecision => break,
                Phase::Paused | Phase::Failed | Phase::Aborted | Phase::Interrupted => {
                    panic!("the campaign stopped: {phase:?} {reason:?}")
                }
                _ => {}
            },
            Some(_) => {}
            None => panic!("the event stream ended"),
        }
    }
    let result = operator
        .call(Command::Result { campaign: None })
        .await
        .unwrap();
    let found = result_sensor(&result);
    let truth = control(&cell_control, "truth");
    let truth: serde_json::Value =
        serde_json::from_str(truth.strip_prefix("ok ").expect("ok {json}")).unwrap();
    let truth: scpcal::core::pose::Pose6 = serde_json::from_value(truth["sensor"].clone()).unwrap();
    let d_pos =
        ((found.x - truth.x).powi(2) + (found.y - truth.y).powi(2) + (found.z - truth.z).powi(2))
            .sqrt();
    println!("mock-cell --sensor-only --follow: SCP position error {d_pos:.4} mm");
    assert!(d_pos < 1.0, "SCP off by {d_pos} mm: {found:?} vs {truth:?}");
    for (f, t) in [
        (found.rx, truth.rx),
        (found.ry, truth.ry),
        (found.rz, truth.rz),
    ] {
        assert!((f - t).abs() < 0.2, "{found:?} vs {truth:?}");
    }
    assert!(
        robot.counters().moves_received >= 18,
        "the daemon drove the arm"
    );
    daemon.stop().await;
    drop(child);
}

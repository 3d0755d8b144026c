//! The independent check of the mock's RTDE side: UR's ecosystem client `ur_rtde` (PyPI,
//! `rtde_receive.RTDEReceiveInterface`, a compiled manylinux wheel) reads `actual_q` and
//! `robot_mode` from the mock UR controller. What our client and our mock agree on is then
//! what a client we did not write speaks too.
//!
//! `ur_rtde` always dials port 30004, so the mock listens on 30004 of a loopback address of
//! its own (`127.x.y.z`, from the process id). Skipped, with the reason printed, when the
//! Python module is absent, unless `SCPCAL_REQUIRE_UR_RTDE` is set (`.ci/run` installs it and
//! sets that).

use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use scpcal::mock::ur::{MockUr, MockUrConfig};
use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

const READER: &str = r#"
import signal, sys, time
import rtde_receive
signal.alarm(40)  # ends the process (no handler) if the client hangs
print("connecting", flush=True)
r = rtde_receive.RTDEReceiveInterface(sys.argv[1], 125.0, ["timestamp", "actual_q", "robot_mode"], True)
print("constructed", flush=True)
deadline = time.time() + 20
q = r.getActualQ()
while not any(abs(v) > 1e-12 for v in q) and time.time() < deadline:
    time.sleep(0.01)
    q = r.getActualQ()
print("connected", r.isConnected())
print("actual_q", " ".join(repr(v) for v in q))
print("robot_mode", r.getRobotMode())
r.disconnect()
"#;

fn python_has_ur_rtde() -> Result<(), String> {
    let out = std::process::Command::new("python3")
        .args(["-c", "import rtde_receive"])
        .output()
        .map_err(|e| format!("python3 not runnable: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import rtde_receive (pip install ur_rtde): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ur_rtde_reads_actual_q_and_robot_mode_from_the_mock() {
    if let Err(why) = python_has_ur_rtde() {
        if std::env::var_os("SCPCAL_REQUIRE_UR_RTDE").is_some() {
            panic!("SCPCAL_REQUIRE_UR_RTDE is set but {why}");
        }
        eprintln!("skipped: {why}");
        return;
    }
    let robot = MockRobot::new(MockRobotConfig {
        initial_joints_deg: vec![10.0, -80.0, 95.0, -15.0, 90.0, 30.0],
        ..MockRobotConfig::default()
    });
    let ur = MockUr::new(robot.clone(), MockUrConfig::default());
    let pid = std::process::id();
    let ip = Ipv4Addr::new(127, 14, (pid >> 8) as u8, (pid as u8).max(2));
    let server = ur
        .serve_on(IpAddr::V4(ip), 30004, 0)
        .await
        .expect("mock UR on port 30004 of its own loopback address");
    let run = tokio::process::Command::new("python3")
        .args(["-u", "-c", READER, &ip.to_string()])
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(60), run)
        .await
        .expect("ur_rtde finished within 60 s")
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "ur_rtde failed: {out:?}\nstdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let field = |name: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(name).map(str::trim))
            .unwrap_or_else(|| panic!("no {name} in {stdout}"))
            .to_string()
    };
    assert_eq!(field("connected"), "True");
    let q: Vec<f64> = field("actual_q")
        .split_whitespace()
        .map(|v| v.parse().expect("a float"))
        .collect();
    let expected: Vec<f64> = robot
        .actual_joints_deg()
        .iter()
        .map(|d| d.to_radians())
        .collect();
    assert_eq!(q.len(), 6, "{stdout}");
    for (got, want) in q.iter().zip(&expected) {
        assert!((got - want).abs() < 1e-12, "actual_q {q:?} vs {expected:?}");
    }
    assert_eq!(field("robot_mode"), "7", "RUNNING");
    assert!(ur.counters().data_packages_sent > 0);
    drop(server);
}

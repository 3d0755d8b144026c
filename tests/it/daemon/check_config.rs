//! `scpcal check-config` as a user runs it, and `serve` accepting exactly the files it accepts.

use crate::harness::*;

#[test]
fn check_config_accepts_the_example_and_names_file_and_line_of_a_mistake() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new(scpcal_bin())
        .args(["check-config", "config/scpcal.toml"])
        .current_dir(root)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("config/scpcal.toml: ok"));

    let dir = tempfile::tempdir().unwrap();
    let bad = EXAMPLE.replacen("[state]\n", "[state]\ncolour = \"red\"\n", 1);
    assert_ne!(bad, EXAMPLE, "the example changed: update this test");
    let line = bad.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
    let path = dir.path().join("broken.toml");
    std::fs::write(&path, &bad).unwrap();
    let out = std::process::Command::new(scpcal_bin())
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{}:{line}:", path.display())) && stderr.contains("colour"),
        "{stderr}"
    );
    // `serve` refuses the same file with the same code, before anything starts.
    let out = std::process::Command::new(scpcal_bin())
        .arg("serve")
        .arg("--config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
}

/// `check-config` and `serve` accept exactly the same files: each of a set of good and bad
/// files is fed to both (serve with its shutdown already asked for, so a good file starts and
/// stops at once). The joint limit beyond the robot client's cap is one `serve` used to refuse
/// after `check-config` had passed it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_config_and_serve_accept_the_same_files() {
    /// The sensor address of `config/scpcal.toml`.
    const SENSOR_ADDRESS: &str = "192.168.10.30:7500";
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let state_file = dir.path().join("a-file");
    std::fs::write(&state_file, "not a directory").unwrap();
    let good = EXAMPLE
        .replacen("listen = \"127.0.0.1:7411\"", "listen = \"127.0.0.1:0\"", 1)
        .replacen(
            "directory = \"/var/lib/scpcal\"",
            &format!("directory = {:?}", state.display().to_string()),
            1,
        );
    assert_ne!(good, EXAMPLE, "the example changed: update this test");
    let cases = [
        ("good", good.clone(), true),
        (
            "unknown key",
            good.replacen("[state]\n", "[state]\ncolour = 1\n", 1),
            false,
        ),
        (
            "limit beyond the client's cap",
            good.replacen("joint_max_deg = [170.0,", "joint_max_deg = [1e9,", 1)
                .replacen("joint_min_deg = [-170.0,", "joint_min_deg = [-1e9,", 1),
            false,
        ),
        (
            "non-loopback without a token",
            good.replacen("listen = \"127.0.0.1:0\"", "listen = \"0.0.0.0:0\"", 1),
            false,
        ),
        (
            "robust loss for the seed",
            good.replacen("method = \"ml\"", "method = \"seed\"", 1)
                .replacen("robust = \"none\"", "robust = \"huber:2\"", 1),
            false,
        ),
        (
            "sensor address without a port",
            good.replacen(
                &format!("address = {SENSOR_ADDRESS:?}"),
                &format!("address = {:?}", SENSOR_ADDRESS.split(':').next().unwrap()),
                1,
            ),
            false,
        ),
        (
            "state directory that is a file",
            good.replacen(
                &format!("directory = {:?}", state.display().to_string()),
                &format!("directory = {:?}", state_file.display().to_string()),
                1,
            ),
            false,
        ),
        (
            "acceptance criteria that cannot judge",
            format!("{good}\n[acceptance]\nvariance_factor_range = [3.0, 1.0]\n"),
            false,
        ),
    ];
    for (name, text, _) in &cases[1..] {
        assert_ne!(text, &good, "{name}: the example changed: update this test");
    }
    for (name, text, expected) in cases {
        let path = dir.path().join("scpcal.toml");
        std::fs::write(&path, &text).unwrap();
        let mut out = Vec::new();
        let checked = scpcal::cli::daemon::check_config(
            &scpcal::cli::daemon::CheckConfigArgs { file: path.clone() },
            &mut out,
        );
        let (_stop, stopped) = tokio::sync::watch::channel(true);
        let served = scpcal::daemon::service::serve_until(&path, stopped).await;
        assert_eq!(
            checked.is_ok(),
            expected,
            "{name}: check-config {checked:?}"
        );
        assert_eq!(served.is_ok(), expected, "{name}: serve {served:?}");
    }
}

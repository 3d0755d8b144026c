//! `protocol/mock-cell.md`: its example transcript, replayed against a running mock cell.

use scpcal::cli::mock_cell::control_command;
use scpcal::mock::cell::{MockCell, MockCellConfig};

fn transcript() -> Vec<(String, String)> {
    let doc = include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/protocol/mock-cell.md"
    ));
    let block = doc
        .split("```transcript\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("the document has a transcript block");
    let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
    lines
        .chunks(2)
        .map(|pair| {
            let request = pair[0]
                .strip_prefix("> ")
                .expect("request line starts with `> `");
            let reply = pair
                .get(1)
                .and_then(|l| l.strip_prefix("< "))
                .expect("reply line starts with `< `");
            (request.to_string(), reply.to_string())
        })
        .collect()
}

#[tokio::test]
async fn the_documented_transcript_holds() {
    let cell = MockCell::start(&MockCellConfig::default()).await.unwrap();
    let pairs = transcript();
    assert!(pairs.len() >= 10);
    for (request, expected) in pairs {
        let got = control_command(&request, &cell);
        if expected == "ok" || expected == "err" {
            assert_eq!(
                got.split_whitespace().next(),
                Some(expected.as_str()),
                "`{request}` -> `{got}`"
            );
        } else {
            assert_eq!(got, expected, "`{request}`");
        }
    }
    // The truth reply carries the documented format.
    let truth = control_command("truth", &cell);
    let json: serde_json::Value = serde_json::from_str(truth.strip_prefix("ok ").unwrap()).unwrap();
    assert_eq!(json["format"], "scpcal.truth/1");
    assert_eq!(json["pose_convention"], "trans-rz-ry-rx");
}

/// `--write-config`: the cell on fixed ports writes a configuration that `check-config`
/// accepts, with the links at those ports, and `--help` names no Rust types.
#[test]
fn mock_cell_writes_a_configuration_for_serve_on_fixed_ports() {
    let dir = std::env::temp_dir().join(format!("scpcal-mock-cell-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("cell.toml");
    // Free ports now; a collision with another process in between would fail the bind loudly.
    let free = || {
        std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .to_string()
    };
    let (robot, sensor, control) = (free(), free(), free());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args([
            "mock-cell",
            "--robot",
            &robot,
            "--sensor",
            &sensor,
            "--control",
            &control,
        ])
        .arg("--write-config")
        .arg(&config)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut first,
    )
    .unwrap();
    let endpoints: Result<serde_json::Value, _> = serde_json::from_str(&first);
    // The control port answers `first-placement` on the fixed address.
    let reply = std::net::TcpStream::connect(&control).and_then(|mut s| {
        use std::io::{BufRead, Write};
        s.write_all(b"next-placement\nfirst-placement\n")?;
        let mut r = std::io::BufReader::new(s);
        let (mut a, mut b) = (String::new(), String::new());
        r.read_line(&mut a)?;
        r.read_line(&mut b)?;
        Ok((a, b))
    });
    let _ = child.kill();
    let _ = child.wait();
    let endpoints = endpoints.unwrap_or_else(|e| panic!("{e}: {first}"));
    assert_eq!(endpoints["robot"], robot.as_str());
    assert_eq!(endpoints["sensor"], sensor.as_str());
    assert_eq!(endpoints["control"], control.as_str());
    let (a, b) = reply.unwrap();
    assert_eq!(a.trim(), "ok placement 1 B");
    assert_eq!(b.trim(), "ok placement 0 A");
    let text = std::fs::read_to_string(&config).unwrap();
    let raw: scpcal::daemon::config::RawConfig = toml::from_str(&text).unwrap();
    assert_eq!(
        raw.links.robot.link,
        scpcal::devices::robot::LinkConfig::Tcp {
            address: robot.clone()
        }
    );
    assert_eq!(raw.links.sensor.address, sensor);
    assert_eq!(raw.state.directory, dir.join("state"));
    assert!(text.contains("trans-rz-ry-rx"), "{text}");
    let check = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .arg("check-config")
        .arg(&config)
        .output()
        .unwrap();
    assert!(check.status.success(), "{check:?}");
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(["mock-cell", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for rust in ["MockCellConfig", "mock::", "::", "Option<", "PathBuf"] {
        assert!(!help.contains(rust), "`{rust}` in the help: {help}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

//! `protocol/mock-cell.md` documents every key `scpcal mock-cell --config FILE` accepts (the
//! `--help` text sends the reader there), its example parses as a mock-cell configuration, and
//! the "Sensor only" example parses as a `--follow` file.

use scpcal::cli::mock_cell::follow_link;
use scpcal::mock::cell::MockCellConfig;

const DOC: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/protocol/mock-cell.md"
));

/// The dotted key paths of a TOML table (tables listed as `[path]` too), `[sim]`'s own keys
/// left out: they are the daemon's, documented in `config/reference.toml`.
fn key_paths(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let path = format!("{prefix}{key}");
        match value {
            toml::Value::Table(_) if path == "sim" => out.push(format!("[{path}]")),
            toml::Value::Table(inner) if path == "sensor.style.background" => {
                out.push(path.clone());
                for k in inner.keys() {
                    out.push(k.clone());
                }
            }
            toml::Value::Table(inner) => {
                out.push(format!("[{path}]"));
                key_paths(inner, &format!("{path}."), out);
            }
            _ => out.push(path),
        }
    }
}

/// The ```toml block after `heading`.
fn toml_block_after(heading: &str) -> &'static str {
    let section = &DOC[DOC
        .find(heading)
        .unwrap_or_else(|| panic!("`{heading}` in the doc"))..];
    let start = section.find("```toml\n").expect("a toml example") + "```toml\n".len();
    let end = section[start..].find("```").expect("its end");
    &section[start..start + end]
}

#[test]
fn every_mock_cell_config_key_is_documented() {
    let value = toml::Value::try_from(MockCellConfig::default()).unwrap();
    let mut paths = Vec::new();
    key_paths(value.as_table().unwrap(), "", &mut paths);
    assert!(paths.len() >= 18, "{paths:?}");
    let section = &DOC[DOC.find("## The configuration file").expect("the section")..];
    let missing: Vec<&String> = paths
        .iter()
        .filter(|p| !section.contains(&format!("`{p}`")))
        .collect();
    assert!(
        missing.is_empty(),
        "undocumented mock-cell keys: {missing:?}"
    );
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(["mock-cell", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(help.contains("protocol/mock-cell.md"), "{help}");
}

#[test]
fn the_documented_examples_parse() {
    let example: MockCellConfig =
        toml::from_str(toml_block_after("## The configuration file")).expect("the example");
    assert_eq!(example.max_joint_speed_deg_s, 3000.0);
    assert_eq!(example.sensor.seed, 7);
    assert_eq!(example.sensor.style.depth_noise_mm, 0.05);
    let follow = follow_link(toml_block_after("## Sensor only")).expect("the --follow example");
    assert!(
        matches!(follow.link, scpcal::devices::robot::LinkConfig::Ur(ref ur) if ur.host == "192.168.56.101"),
        "{follow:?}"
    );
    assert_eq!(follow.request_timeout_ms, 300);
    // The daemon's own configuration works as a --follow file too.
    let daemon = follow_link(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scpcal.toml"
    )))
    .expect("[links.robot]");
    assert!(
        matches!(
            daemon.link,
            scpcal::devices::robot::LinkConfig::Tcp { .. }
                | scpcal::devices::robot::LinkConfig::Serial { .. }
        ),
        "{daemon:?}"
    );
    assert!(follow_link("seed = 1\n")
        .unwrap_err()
        .contains("names no robot link"));
}

//! The examples themselves, the fuzz seed corpora (`fuzz/seeds/<target>/`) and saved crashes
//! (`fuzz/regressions/`) pass the checks.

use super::*;

#[test]
fn the_documented_examples_pass_the_checks() {
    for e in examples::robot() {
        checks::robot_codec(&e);
    }
    for e in examples::sensor() {
        checks::sensor_codec(&e);
    }
    for e in examples::operator() {
        checks::operator_request(&e);
    }
    for e in examples::operator_reply() {
        checks::operator_reply(&e);
    }
    for e in examples::dataset() {
        checks::dataset(&e);
    }
    for e in examples::config() {
        checks::config(&e);
    }
    assert!(examples::simple_message().len() >= 16);
    for e in examples::simple_message() {
        checks::simple_message(&e);
    }
    // And they are accepted, so the mutations start from valid input.
    for e in examples::dataset() {
        scpcal::format::dataset::Dataset::from_json_bytes(&e).expect("dataset example");
    }
    for e in examples::config() {
        let text = String::from_utf8(e).expect("utf-8");
        scpcal::daemon::config::parse(&text, "scpcal.toml").expect("config example");
    }
}

/// Every file under `fuzz/<dir>/<target>/`.
fn corpus(dir: &str, target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let path = Path::new(ROOT).join("fuzz").join(dir).join(target);
    let Ok(entries) = std::fs::read_dir(&path) else {
        return Vec::new();
    };
    let mut files: Vec<(PathBuf, Vec<u8>)> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .map(|p| {
            let data = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, data)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn the_fuzz_seeds_and_saved_crashes_pass_the_checks() {
    type Check = fn(&[u8]);
    let targets: &[(&str, Check)] = &[
        ("simple_message", checks::simple_message),
        ("robot_codec", checks::robot_codec),
        ("sensor_codec", checks::sensor_codec),
        ("operator_request", checks::operator_request),
        ("operator_reply", checks::operator_reply),
        ("dataset", checks::dataset),
        ("journal", checks::journal),
        ("config", checks::config),
        ("ur_rtde", checks::ur_rtde),
        ("export_source", checks::export_source),
        ("genicam_payload", checks::genicam_payload),
        ("modbus_writes", checks::modbus_writes),
        ("opcua_users", checks::opcua_users),
    ];
    for (target, check) in targets {
        let seeds = corpus("seeds", target);
        assert!(!seeds.is_empty(), "fuzz/seeds/{target} is empty");
        for (path, data) in seeds.iter().chain(&corpus("regressions", target)) {
            let outcome = std::panic::catch_unwind(|| check(data));
            assert!(outcome.is_ok(), "{} fails the checks", path.display());
        }
    }
}

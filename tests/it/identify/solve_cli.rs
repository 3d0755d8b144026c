//! `scpcal solve` as a user runs it: the built binary on dataset files the test writes.

use scpcal::core::pose::Pose6;
use scpcal::core::testkit;
use scpcal::format::dataset::{to_json_string, Dataset};
use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output};

fn write_temp(content: &[u8]) -> tempfile::NamedTempFile {
    let mut f = tempfile::Builder::new()
        .suffix(".json")
        .tempfile()
        .expect("temp file");
    f.write_all(content).expect("write dataset");
    f
}

fn scpcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("run scpcal")
}

fn seed_dataset() -> String {
    to_json_string(&testkit::exact_cell().seeded_dataset().expect("dataset"))
        .expect("valid dataset")
}

#[test]
fn solve_json_reports_the_true_sensor_pose() {
    let file = write_temp(seed_dataset().as_bytes());
    let path = file.path().to_str().unwrap();
    let out = scpcal(&["solve", path, "--method", "seed", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(report["pose_convention"], "trans-rz-ry-rx");
    assert_eq!(report["method"], "seed");
    // The (interim) five-point step may refuse near-ambiguous profiles; each is named.
    let used = report["samples_used"].as_u64().unwrap() as usize;
    let skipped = report["skipped_samples"].as_array().unwrap();
    assert_eq!(used + skipped.len(), 21);
    assert!(used >= 15, "{skipped:?}");
    assert!(skipped
        .iter()
        .all(|s| s["reason"].as_str().is_some_and(|r| !r.is_empty())));
    assert_eq!(report["solver"]["converged"], true);
    let truth = Pose6::from_params(&testkit::exact_cell().truth.t_flange_sensor);
    for (i, name) in Pose6::NAMES.iter().enumerate() {
        let got = report["sensor"][name]
            .as_f64()
            .unwrap_or_else(|| panic!("sensor.{name}"));
        // Exact data; what is left is the five-point formula's rounding (see cli/jig_pose.rs).
        assert!(
            (got - truth.component(i)).abs() < 1e-4,
            "{name}: {got} vs {}",
            truth.component(i)
        );
    }
    let before = report["evaluation"]["before"]["max_distance_deviation_mm"]
        .as_f64()
        .unwrap();
    let after = report["evaluation"]["after"]["max_distance_deviation_mm"]
        .as_f64()
        .unwrap();
    assert!(
        before > 0.01 && after < 1e-3,
        "before {before} after {after}"
    );
    assert_eq!(report["residuals"].as_array().unwrap().len(), used);
    assert_eq!(report["parameters"].as_array().unwrap().len(), 6);
    assert_eq!(report["parameters"][5]["name"], "sensor.rz");
    assert_eq!(report["parameters"][5]["unit"], "deg");
}

#[test]
fn noisy_default_cell_solves() {
    let cell = testkit::standard_cell();
    let file = write_temp(
        to_json_string(&cell.seeded_dataset().unwrap())
            .unwrap()
            .as_bytes(),
    );
    let out = scpcal(&["solve", file.path().to_str().unwrap(), "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["solver"]["converged"], true);
    let cost = report["solver"]["final_cost_mm2"].as_f64().unwrap();
    let initial = report["solver"]["initial_cost_mm2"].as_f64().unwrap();
    assert!(cost > 0.0 && cost <= initial, "{initial} -> {cost}");
}

#[test]
fn solve_text_report_and_kinematic_params() {
    let file = write_temp(seed_dataset().as_bytes());
    let path = file.path().to_str().unwrap();
    let out = scpcal(&["solve", path, "--params", "x,y,z,rx,ry,rz,theta5"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    for part in [
        "sensor.x",
        "theta5",
        "converged",
        "Fig. 5",
        "A-01",
        "residuals",
    ] {
        assert!(text.contains(part), "missing `{part}` in\n{text}");
    }
}

#[test]
fn a_sample_without_a_pose_is_skipped_and_named() {
    let mut d = Dataset::from_json_str(&seed_dataset()).unwrap();
    // Squeeze one profile's points together: no jig can produce them.
    for p in d.data.samples[3].points.iter_mut() {
        p.x *= 0.1;
    }
    let file = write_temp(d.to_json_string().unwrap().as_bytes());
    let out = scpcal(&["solve", file.path().to_str().unwrap(), "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let skipped = report["skipped_samples"].as_array().unwrap();
    let a04 = skipped
        .iter()
        .find(|s| s["id"] == "A-04")
        .expect("A-04 skipped");
    assert!(
        a04["reason"].as_str().unwrap().contains("jig side"),
        "{a04}"
    );
    let used = report["samples_used"].as_u64().unwrap() as usize;
    assert_eq!(used + skipped.len(), 21);
    assert!(String::from_utf8_lossy(&out.stderr).contains("A-04"));
}

#[test]
fn malformed_dataset_exits_65_naming_file_and_field() {
    let text = seed_dataset().replacen("\"Bp\": [", "\"Bp\": [1.0, ", 1);
    let file = write_temp(text.as_bytes());
    let path = file.path().to_str().unwrap();
    let out = scpcal(&["solve", path]);
    assert_eq!(out.status.code(), Some(65));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(path), "{err}");
    assert!(
        err.contains("samples[0].points.Bp: invalid length 3, expected [y, z]"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn other_bad_inputs_and_usage_errors() {
    let missing = scpcal(&["solve", "/nonexistent/dataset.json"]);
    assert_eq!(missing.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/dataset.json"));

    let garbage = write_temp(&[0xff, 0xfe, b'{']);
    let out = scpcal(&["solve", garbage.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not UTF-8"));

    let file = write_temp(seed_dataset().as_bytes());
    let path = file.path().to_str().unwrap();
    let out = scpcal(&["solve", path, "--params", "x,theta9"]);
    assert_eq!(out.status.code(), Some(64));
    assert!(String::from_utf8_lossy(&out.stderr).contains("theta9"));
    let out = scpcal(&["solve", path, "--method", "magic"]);
    assert_eq!(out.status.code(), Some(64));
    assert_eq!(scpcal(&["frobnicate"]).status.code(), Some(64));
    assert_eq!(scpcal(&["--help"]).status.code(), Some(0));
}

/// Every report ends with its verdict; `--strict` exits 3 on `fail` after printing the
/// report; the seed estimator never passes; three samples from one placement fail and say
/// why; `--acceptance` reads the `[acceptance]` table of a configuration file.
#[test]
fn the_verdict_is_printed_and_strict_exits_3_on_fail() {
    let cell = testkit::standard_cell();
    let data = cell.seeded_dataset().unwrap();
    let file = write_temp(to_json_string(&data).unwrap().as_bytes());
    let path = file.path().to_str().unwrap();

    let ml = scpcal(&["solve", path, "--strict"]);
    let text = String::from_utf8_lossy(&ml.stdout);
    assert_eq!(
        ml.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&ml.stderr)
    );
    assert!(
        text.trim_end()
            .ends_with("verdict: pass (every [acceptance] criterion is met)"),
        "{text}"
    );

    let seed = scpcal(&["solve", path, "--method", "seed", "--strict"]);
    let text = String::from_utf8_lossy(&seed.stdout);
    assert_eq!(seed.status.code(), Some(3), "{text}");
    assert!(text.contains("\nverdict: fail\n"), "{text}");
    assert!(text.contains("method seed gives no uncertainty"), "{text}");
    assert!(
        String::from_utf8_lossy(&seed.stderr).contains("fails its verdict (--strict)"),
        "{seed:?}"
    );
    // Without --strict the same verdict is printed and the exit is 0.
    assert_eq!(
        scpcal(&["solve", path, "--method", "seed"]).status.code(),
        Some(0)
    );

    let mut few = data.clone();
    few.samples.retain(|s| s.placement == 0);
    few.samples.truncate(3);
    let few_file = write_temp(to_json_string(&few).unwrap().as_bytes());
    let out = scpcal(&["solve", few_file.path().to_str().unwrap(), "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["verdict"]["verdict"], "fail");
    let reasons: Vec<&str> = report["verdict"]["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for needle in [
        "only 3 samples used, at least 15",
        "only 1 placements, at least 3",
    ] {
        assert!(
            reasons.iter().any(|r| r.contains(needle)),
            "{needle}: {reasons:?}"
        );
    }

    let dir = tempfile::tempdir().unwrap();
    let strict_config = dir.path().join("scpcal.toml");
    std::fs::write(&strict_config, "[acceptance]\nmin_samples = 1000\n").unwrap();
    let out = scpcal(&[
        "solve",
        path,
        "--strict",
        "--acceptance",
        strict_config.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("at least 1000 needed (min_samples)"),
        "{out:?}"
    );
    std::fs::write(&strict_config, "[acceptance]\nmin_samples = \"many\"\n").unwrap();
    let out = scpcal(&[
        "solve",
        path,
        "--acceptance",
        strict_config.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("[acceptance]"),
        "{out:?}"
    );
}

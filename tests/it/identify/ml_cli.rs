//! `scpcal solve` with the ML estimator (the default), as a user runs it.

use scpcal::core::pose::Pose6;
use scpcal::core::sim::{SimCell, SimConfig};
use scpcal::format::dataset::to_json_string;
use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output};

fn dataset_file(config: &SimConfig) -> (SimCell, tempfile::NamedTempFile) {
    let cell = SimCell::new(config).unwrap();
    let text = to_json_string(&cell.seeded_dataset().unwrap()).unwrap();
    let mut f = tempfile::Builder::new().suffix(".json").tempfile().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    (cell, f)
}

fn scpcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("run scpcal")
}

fn ok(out: &Output) {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn json_has_sensor_and_sensor_std_and_the_truth_is_inside_four_sigma() {
    let (cell, file) = dataset_file(&SimConfig::default());
    let out = scpcal(&["solve", file.path().to_str().unwrap(), "--json"]);
    ok(&out);
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["method"], "ml");
    assert_eq!(r["samples_used"], 21);
    let truth = Pose6::from_params(&cell.truth.t_flange_sensor);
    for (i, k) in Pose6::NAMES.iter().enumerate() {
        let v = r["sensor"][k].as_f64().unwrap();
        let s = r["sensor_std"][k].as_f64().unwrap();
        assert!(s > 0.0 && s < 1.0, "{k}: std {s}");
        // The default cell has a jig error the noise model does not know: 4 sigma.
        assert!(
            (v - truth.component(i)).abs() < 4.0 * s,
            "{k}: {v} vs {}",
            truth.component(i)
        );
    }
    assert!(r["sensor_origin_error_mm"].as_f64().unwrap() > 0.0);
    for key in [
        "held",
        "conditioning",
        "correlations",
        "sample_residuals",
        "outliers",
        "leave_one_placement_out",
        "jig_poses",
    ] {
        assert!(!r[key].is_null(), "missing {key}");
    }
    assert_eq!(r["leave_one_placement_out"].as_array().unwrap().len(), 3);
    assert_eq!(r["sample_residuals"].as_array().unwrap().len(), 21);
    assert_eq!(
        r["sample_residuals"][0]["per_string_mm"]["Bp"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
}

#[test]
fn unidentifiable_parameters_are_named_held_not_returned_absurd() {
    let (_, file) = dataset_file(&SimConfig::default());
    let out = scpcal(&[
        "solve",
        file.path().to_str().unwrap(),
        "--params",
        "x,y,z,rx,ry,rz,theta1,d1,a2,theta6",
    ]);
    ok(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    for k in ["theta1", "d1", "a2", "theta6"] {
        assert!(
            text.contains(&format!("{k}: not identifiable from these poses")),
            "{k} in\n{text}"
        );
    }
    assert!(text.contains("sensor.rz"));
    assert!(text.contains("leave-one-placement-out"));
    assert!(text.contains("Fig. 5"));
}

#[test]
fn report_svg_is_written_for_both_methods() {
    let (_, file) = dataset_file(&SimConfig::default());
    let dir = tempfile::tempdir().unwrap();
    for method in ["ml", "seed"] {
        let svg = dir.path().join(format!("{method}.svg"));
        let out = scpcal(&[
            "solve",
            file.path().to_str().unwrap(),
            "--method",
            method,
            "--report",
            svg.to_str().unwrap(),
        ]);
        ok(&out);
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<?xml") && text.trim_end().ends_with("</svg>"));
        assert!(text.contains("jig distance deviation per sample (Fig. 5 of the seed paper)"));
        let bars = text.matches("mm</title></line>").count();
        if method == "ml" {
            assert_eq!(bars, 21 * 5, "one bar per sample and string");
        } else {
            assert_eq!(bars, 0, "the seed has no per-string residuals");
            assert!(text.contains("this method gives no residuals per string"));
        }
    }
    let out = scpcal(&[
        "solve",
        file.path().to_str().unwrap(),
        "--report",
        "/nonexistent/dir/x.svg",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/dir/x.svg"));
}

#[test]
fn robust_loss_option_is_checked() {
    let (_, file) = dataset_file(&SimConfig::default());
    let path = file.path().to_str().unwrap();
    let out = scpcal(&["solve", path, "--robust", "huber:0"]);
    assert_eq!(out.status.code(), Some(64));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--robust"));
    ok(&scpcal(&["solve", path, "--robust", "cauchy:2", "--json"]));
    ok(&scpcal(&["solve", path, "--estimate-jig", "--json"]));
}

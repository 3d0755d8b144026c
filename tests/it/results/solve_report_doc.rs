//! The example in `protocol/solve-report.md` has exactly the fields a real `scpcal solve
//! --json` report has (objects: the same keys; arrays: the same element shape), so the
//! document cannot fall behind the code.

use crate::results::dataset_doc::fenced_blocks;
use nalgebra::Vector2;
use scpcal::cli::solve::{solve, SolveArgs};
use scpcal::core::sim::{SimCell, SimConfig};
use scpcal::format::dataset::to_json_string;
use scpcal::solve::Method;
use serde_json::Value;
use std::io::Write;

/// Where the shapes of `doc` and `real` differ (`null` on either side matches anything).
fn differences(path: &str, doc: &Value, real: &Value, out: &mut Vec<String>) {
    match (doc, real) {
        (Value::Null, _) | (_, Value::Null) => {}
        (Value::Object(d), Value::Object(r)) => {
            for k in d.keys().filter(|k| !r.contains_key(*k)) {
                out.push(format!("{path}.{k}: in the document, not in the report"));
            }
            for k in r.keys().filter(|k| !d.contains_key(*k)) {
                out.push(format!("{path}.{k}: in the report, not in the document"));
            }
            for (k, dv) in d {
                if let Some(rv) = r.get(k) {
                    differences(&format!("{path}.{k}"), dv, rv, out);
                }
            }
        }
        (Value::Array(d), Value::Array(r)) => {
            if let (Some(d0), Some(r0)) = (d.first(), r.first()) {
                differences(&format!("{path}[0]"), d0, r0, out);
            }
        }
        (Value::Number(_), Value::Number(_))
        | (Value::String(_), Value::String(_))
        | (Value::Bool(_), Value::Bool(_)) => {}
        _ => out.push(format!(
            "{path}: {doc} in the document, {real} in the report"
        )),
    }
}

#[test]
fn protocol_example_has_the_fields_of_a_real_report() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/protocol/solve-report.md"
    ))
    .expect("protocol/solve-report.md");
    let blocks = fenced_blocks(&doc, "json");
    assert_eq!(blocks.len(), 1, "one json example");
    let example: Value = serde_json::from_str(&blocks[0]).expect("the example is JSON");
    assert_eq!(example["pose_convention"], "trans-rz-ry-rx");

    // A campaign with a skipped sample and an outlier, so those arrays have elements too.
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let mut data = cell.seeded_dataset().unwrap();
    for p in data.samples[3].points.iter_mut() {
        p.x *= 0.1;
    }
    for p in data.samples[16].points.iter_mut() {
        *p += Vector2::new(0.3, -0.3);
    }
    let mut file = tempfile::Builder::new().suffix(".json").tempfile().unwrap();
    file.write_all(to_json_string(&data).unwrap().as_bytes())
        .unwrap();
    let args = SolveArgs {
        dataset: file.path().to_path_buf(),
        method: Method::Ml,
        params: Some(
            ["x", "y", "z", "rx", "ry", "rz", "d1", "a4", "alpha4"]
                .map(String::from)
                .to_vec(),
        ),
        json: true,
        report: None,
        robust: None,
        estimate_jig: false,
        verdict: Default::default(),
        kinematics: scpcal::solve::KinematicsMode::Listed,
        priors: false,
        prior_angle_deg: None,
        prior_length_mm: None,
        prior_jig_mm: None,
        prior_param: Vec::new(),
    };
    let mut real = serde_json::to_value(solve(&args).unwrap().report).unwrap();
    // The kinematic sections come from a MAP solve and a model selection on the same data.
    let map = SolveArgs {
        priors: true,
        ..args.clone()
    };
    let select = SolveArgs {
        kinematics: scpcal::solve::KinematicsMode::Select,
        params: Some(
            ["x", "y", "z", "rx", "ry", "rz", "theta5"]
                .map(String::from)
                .to_vec(),
        ),
        ..args.clone()
    };
    let map = serde_json::to_value(solve(&map).unwrap().report).unwrap();
    let select = serde_json::to_value(solve(&select).unwrap().report).unwrap();
    real["priors"] = map["priors"].clone();
    real["kinematics_selection"] = select["kinematics_selection"].clone();
    assert!(!real["priors"].as_array().unwrap().is_empty());
    assert!(real["kinematics_selection"]["chosen"].is_string());
    for key in ["skipped_samples", "outliers", "held"] {
        assert!(
            !real[key].as_array().unwrap().is_empty(),
            "the test report should have {key}"
        );
    }
    let mut diffs = Vec::new();
    differences("report", &example, &real, &mut diffs);
    assert!(diffs.is_empty(), "{}", diffs.join("\n"));
}

use super::*;
use crate::core::jig::{Jig, StringId};
use nalgebra::Vector2;
use proptest::prelude::*;
use serde_json::{json, Value};

/// A small valid dataset as a JSON value: two samples in two placements.
fn valid() -> Value {
    let joint =
        |t: f64, d: f64, a: f64, al: f64| json!({"theta_offset": t, "d": d, "a": a, "alpha": al});
    let points = json!({"A": [0.0, 200.0], "Bp": [-15.0, 210.0], "B": [-30.0, 252.0],
                        "Cp": [15.0, 210.0], "C": [30.0, 252.0]});
    json!({
        "format": "scpcal.dataset/1",
        "pose_convention": "trans-rz-ry-rx",
        "robot": {"convention": "standard-dh", "joints": [
            joint(0.0, 650.0, 200.0, -90.0), joint(-90.0, 0.0, 770.0, 0.0),
            joint(0.0, 0.0, 150.0, -90.0), joint(0.0, 1000.0, 0.0, 90.0),
            joint(0.0, 0.0, 0.0, -90.0), joint(0.0, 100.0, 0.0, 0.0)]},
        "jig": {"side": 60.0, "height": 80.0},
        "sensor_nominal": {"x": -17.0, "y": -76.0, "z": 117.0, "rx": 0.0, "ry": 0.0, "rz": 20.0},
        "samples": [
            {"id": "A-01", "placement": "A", "joints": [0.0, 10.0, -5.0, 0.0, 30.0, 0.0],
             "points": points.clone()},
            {"id": "B-01", "placement": "B", "joints": [20.0, 10.0, -5.0, 15.0, 30.0, -15.0],
             "points": points}
        ]
    })
}

fn parse(v: &Value) -> Result<Dataset, DatasetError> {
    Dataset::from_json_str(&v.to_string())
}

/// Parses `v` after setting the JSON pointer `at` to `to`, and returns the error text.
fn error_with(at: &str, to: Value) -> String {
    let mut v = valid();
    *v.pointer_mut(at).unwrap_or_else(|| panic!("no {at}")) = to;
    parse(&v).expect_err("must be refused").to_string()
}

fn error_without(parent: &str, key: &str) -> String {
    let mut v = valid();
    v.pointer_mut(parent)
        .and_then(Value::as_object_mut)
        .unwrap()
        .remove(key)
        .unwrap();
    parse(&v).expect_err("must be refused").to_string()
}

fn assert_contains(text: &str, parts: &[&str]) {
    for p in parts {
        assert!(text.contains(p), "`{text}` does not contain `{p}`");
    }
}

#[test]
fn valid_dataset_is_read_in_core_units() {
    let d = parse(&valid()).unwrap();
    let data = &d.data;
    assert_eq!(data.robot_nominal.joint_count(), 6);
    assert!(
        (data.robot_nominal.joints[1].theta_offset_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-15
    );
    assert_eq!(data.placements, vec!["A".to_string(), "B".to_string()]);
    assert_eq!(data.samples[1].placement, 1);
    assert!((data.samples[1].joints_rad[0] - 20f64.to_radians()).abs() < 1e-15);
    assert_eq!(
        data.samples[0].points[StringId::B.index()],
        Vector2::new(-30.0, 252.0)
    );
    assert!((data.t_flange_sensor_nominal.0[5] - 20f64.to_radians()).abs() < 1e-15);
    assert_eq!(data.jig, Jig::ideal(60.0, 80.0).unwrap());
    assert_eq!(d.extras.noise, None);
    assert_eq!(d.extras.samples, vec![SampleExtras::default(); 2]);
}

#[test]
fn pose_convention_may_be_absent_but_not_different() {
    let mut v = valid();
    v.as_object_mut().unwrap().remove("pose_convention");
    assert!(parse(&v).is_ok());
    assert_contains(
        &error_with("/pose_convention", json!("trans-rx-ry-rz")),
        &[
            "pose_convention: expected \"trans-rz-ry-rx\"",
            "trans-rx-ry-rz",
        ],
    );
}

#[test]
fn round_trip_keeps_everything_including_extras_and_measured_strings() {
    let mut v = valid();
    v["noise"] = json!({"sensor_sigma_mm": 0.05, "joint_sigma_deg": 0.002});
    v["jig"]["strings"] = json!({
        "A": [[0.0, 0.0, 0.0], [80.0, 0.0, 0.0]],
        "Bp": [[80.0, 0.0, 0.0], [0.0, -30.0, 51.96]],
        "B": [[0.0, -30.0, 51.96], [80.1, -30.0, 51.96]],
        "Cp": [[0.0, 0.0, 0.0], [80.0, 30.0, 51.96]],
        "C": [[0.0, 30.0, 51.96], [80.0, 30.05, 51.96]]
    });
    v["samples"][0]["timestamp"] = json!(1_765_620_000.25);
    v["samples"][0]["sensor_frame"] = json!(123_456);
    v["samples"][0]["sensor_temperatures"] = json!({"internal_c": 42.5});
    v["samples"][0]["flange_pose_reported"] =
        json!({"x": 1000.0, "y": 20.0, "z": 900.0, "rx": 180.0, "ry": 0.0, "rz": 30.0});
    v["samples"][1]["raw_profile"] = json!([[-40.0, 250.0], null, [0.0, 200.0]]);
    let d = parse(&v).unwrap();
    assert_eq!(d.extras.samples[0].sensor_frame, Some(123_456));
    assert_eq!(
        d.extras.samples[0].sensor_temperatures,
        Some(SensorTemperaturesFile {
            internal_c: Some(42.5),
            laser_c: None
        })
    );
    assert_eq!(d.extras.samples[1].sensor_temperatures, None);
    assert_eq!(d.extras.samples[1].raw_profile.as_ref().unwrap()[1], None);
    assert_ne!(d.data.jig, Jig::ideal(60.0, 80.0).unwrap());
    let text = d.to_json_string().unwrap();
    assert!(text.contains("\"pose_convention\": \"trans-rz-ry-rx\""));
    let back = Dataset::from_json_str(&text).unwrap();
    assert_eq!(back.extras, d.extras);
    assert_eq!(back.data.jig, d.data.jig);
    assert_eq!(back.data.placements, d.data.placements);
    for (a, b) in back.data.samples.iter().zip(&d.data.samples) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.points, b.points);
        for (qa, qb) in a.joints_rad.iter().zip(&b.joints_rad) {
            assert!((qa - qb).abs() < 1e-15);
        }
    }
    // The file form survives unchanged (degrees -> radians -> degrees within rounding).
    let file_a: Value = serde_json::from_str(&text).unwrap();
    let again: Value = serde_json::from_str(&back.to_json_string().unwrap()).unwrap();
    assert_eq!(file_a, again);
}

#[test]
fn ideal_jig_is_written_without_strings() {
    let d = parse(&valid()).unwrap();
    let text = d.to_json_string().unwrap();
    assert!(!text.contains("strings"), "{text}");
}

#[test]
fn writing_non_finite_data_is_refused() {
    let mut d = parse(&valid()).unwrap();
    d.data.samples[1].joints_rad[2] = f64::NAN;
    assert_contains(
        &d.to_json_string().unwrap_err().to_string(),
        &["samples[1].joints[2]: expected a finite number"],
    );
}

#[test]
fn wrong_or_missing_format_tag() {
    assert_contains(
        &error_with("/format", json!("scpcal.dataset/2")),
        &["format: expected \"scpcal.dataset/1\", got \"scpcal.dataset/2\""],
    );
    assert_contains(
        &error_with("/format", json!(1)),
        &["format: expected", "got 1"],
    );
    assert_contains(&error_without("", "format"), &["format: missing"]);
    // A wrong tag wins over other problems in the file.
    let mut v = valid();
    v["format"] = json!("other/1");
    v["samples"] = json!("nonsense");
    assert_contains(&parse(&v).unwrap_err().to_string(), &["format: expected"]);
}

#[test]
fn missing_field_is_named_with_its_parent_path() {
    assert_contains(
        &error_without("/samples/1", "points"),
        &["samples[1]: missing field `points`"],
    );
    assert_contains(
        &error_without("/jig", "height"),
        &["jig: missing field `height`"],
    );
    assert_contains(
        &error_without("", "robot"),
        &["dataset: missing field `robot`"],
    );
    assert_contains(
        &error_without("/samples/0/points", "Cp"),
        &["samples[0].points: missing field `Cp`"],
    );
}

#[test]
fn wrong_type_is_named() {
    assert_contains(
        &error_with("/samples/0/joints", json!("abc")),
        &["samples[0].joints: invalid type: string \"abc\", expected a sequence"],
    );
    assert_contains(
        &error_with("/sensor_nominal/rz", json!("20")),
        &["sensor_nominal.rz: invalid type: string \"20\", expected f64"],
    );
    assert_contains(
        &error_with("/robot/convention", json!("dh")),
        &["robot.convention: unknown variant `dh`", "standard-dh"],
    );
    assert_contains(
        &error_with("/samples/1/id", json!(7)),
        &["samples[1].id: invalid type: integer `7`, expected a string"],
    );
    assert_contains(
        &error_with("", json!([1, 2])),
        &["dataset: expected a JSON object"],
    );
}

#[test]
fn point_that_is_not_a_pair() {
    for bad in [
        json!([1.0, 2.0, 3.0]),
        json!([1.0]),
        json!([]),
        json!("1,2"),
        json!({"y": 1}),
    ] {
        assert_contains(
            &error_with("/samples/1/points/Bp", bad.clone()),
            &["samples[1].points.Bp: ", "expected [y, z]"],
        );
    }
    assert_contains(
        &error_with("/samples/1/points/Bp", json!([1.0, "2"])),
        &["samples[1].points.Bp", "expected f64"],
    );
}

#[test]
fn malformed_string_ends() {
    let mut v = valid();
    v["jig"]["strings"] = json!({
        "A": [[0.0, 0.0, 0.0], [80.0, 0.0]],
        "Bp": [[80.0, 0.0, 0.0], [0.0, -30.0, 51.96]],
        "B": [[0.0, -30.0, 51.96], [80.0, -30.0, 51.96]],
        "Cp": [[0.0, 0.0, 0.0], [80.0, 30.0, 51.96]],
        "C": [[0.0, 30.0, 51.96], [80.0, 30.0, 51.96]]
    });
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["jig.strings.A[1]", "expected [x, y, z]"],
    );
    v["jig"]["strings"]["A"] = json!([[0.0, 0.0, 0.0]]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["jig.strings.A", "expected [[x, y, z], [x, y, z]]"],
    );
    // Both ends at the same place: not a string.
    v["jig"]["strings"]["A"] = json!([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["jig.strings.A: string A"],
    );
}

#[test]
fn nan_like_values_are_refused() {
    // JSON has no NaN; what people write instead must not slip through as a number.
    assert_contains(
        &error_with("/samples/0/joints/3", json!("NaN")),
        &["samples[0].joints[3]", "expected f64"],
    );
    assert_contains(
        &error_with("/samples/0/joints/3", Value::Null),
        &["samples[0].joints[3]", "invalid type: null"],
    );
    let text = valid().to_string().replace("770.0", "1e999");
    assert_contains(
        &Dataset::from_json_str(&text).unwrap_err().to_string(),
        &["not valid JSON: number out of range at robot.joints[1].a"],
    );
    let text = valid().to_string().replace("\"d\":650.0", "\"d\":NaN");
    assert!(text.contains("NaN"));
    assert_contains(
        &Dataset::from_json_str(&text).unwrap_err().to_string(),
        &["not valid JSON"],
    );
    assert_contains(
        &error_with("/jig/side", json!(0.0)),
        &["jig.side: expected a positive"],
    );
    assert_contains(
        &error_with("/jig/height", json!(-80.0)),
        &["jig.height: expected a positive"],
    );
}

#[test]
fn wrong_joint_count() {
    assert_contains(
        &error_with("/samples/1/joints", json!([0.0, 1.0, 2.0, 3.0, 4.0])),
        &["samples[1].joints: expected 6 joint readings (the robot has 6 joints), got 5"],
    );
    assert_contains(
        &error_with("/robot/joints", json!([])),
        &["robot.joints: expected 1 to 32 joints, got 0"],
    );
}

#[test]
fn duplicate_id() {
    assert_contains(
        &error_with("/samples/1/id", json!("A-01")),
        &["samples[1].id: duplicate id \"A-01\" (first used by samples[0])"],
    );
}

#[test]
fn bad_names() {
    assert_contains(
        &error_with("/samples/0/id", json!("")),
        &["samples[0].id: must not be empty"],
    );
    assert_contains(
        &error_with("/samples/0/placement", json!("A\nB")),
        &["samples[0].placement: contains a control character"],
    );
    assert_contains(
        &error_with("/samples/0/id", json!("x".repeat(65))),
        &["samples[0].id: longer than 64"],
    );
}

#[test]
fn empty_samples() {
    assert_contains(
        &error_with("/samples", json!([])),
        &["samples: at least one sample is needed"],
    );
}

#[test]
fn unknown_fields_are_refused() {
    let mut v = valid();
    v["sampels"] = json!([]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["sampels: unknown field `sampels`, expected one of"],
    );
    let mut v = valid();
    v["samples"][1]["joint"] = json!([]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["samples[1].joint: unknown field `joint`"],
    );
    let mut v = valid();
    v["samples"][0]["points"]["D"] = json!([0.0, 0.0]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["samples[0].points.D: unknown field `D`"],
    );
    let mut v = valid();
    v["noise"] = json!({"sensor_sigma_mm": 0.05, "joint_sigma_deg": 0.01, "sigma": 1});
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["noise.sigma: unknown field `sigma`"],
    );
}

#[test]
fn bad_extras() {
    assert_contains(
        &error_with("/samples/0", {
            let mut s = valid()["samples"][0].clone();
            s["timestamp"] = json!(-1.0);
            s
        }),
        &["samples[0].timestamp: expected Unix seconds"],
    );
    assert_contains(
        &error_with("/samples/0", {
            let mut s = valid()["samples"][0].clone();
            s["sensor_frame"] = json!(-3);
            s
        }),
        &["samples[0].sensor_frame", "expected u64"],
    );
    // Centidegrees (the Gocator's wire unit) written by mistake, and a misspelt key.
    assert_contains(
        &error_with("/samples/0", {
            let mut s = valid()["samples"][0].clone();
            s["sensor_temperatures"] = json!({"internal_c": 4187.0});
            s
        }),
        &[
            "samples[0].sensor_temperatures.internal_c: expected degrees Celsius",
            "4187",
        ],
    );
    assert_contains(
        &error_with("/samples/0", {
            let mut s = valid()["samples"][0].clone();
            s["sensor_temperatures"] = json!({"internal": 41.0});
            s
        }),
        &["samples[0].sensor_temperatures", "unknown field `internal`"],
    );
    assert_contains(
        &error_with("/samples/0", {
            let mut s = valid()["samples"][0].clone();
            s["raw_profile"] = json!([[0.0, 1.0], [2.0]]);
            s
        }),
        &["samples[0].raw_profile[1]", "expected [y, z]"],
    );
    let mut v = valid();
    v["samples"][0]["raw_profile"] = json!(vec![[0.0, 1.0]; MAX_RAW_PROFILE_POINTS + 1]);
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["samples[0].raw_profile: 16385 points"],
    );
    let mut v = valid();
    v["noise"] = json!({"sensor_sigma_mm": 0.0, "joint_sigma_deg": 0.01});
    assert_contains(
        &parse(&v).unwrap_err().to_string(),
        &["noise.sensor_sigma_mm: expected a positive"],
    );
}

#[test]
fn truncated_json() {
    let text = valid().to_string();
    for cut in [1, text.len() / 3, text.len() - 1] {
        let err = Dataset::from_json_str(&text[..cut]).unwrap_err();
        assert!(
            matches!(err, DatasetError::Truncated { .. }),
            "cut {cut}: {err}"
        );
        assert_contains(&err.to_string(), &["truncated"]);
    }
    let err = Dataset::from_json_str("").unwrap_err();
    assert!(matches!(err, DatasetError::Truncated { .. }), "{err}");
}

#[test]
fn trailing_garbage_and_syntax_errors() {
    let text = format!("{} x", valid());
    assert_contains(
        &Dataset::from_json_str(&text).unwrap_err().to_string(),
        &["not valid JSON: trailing characters"],
    );
    let text = valid().to_string().replacen(':', "=", 1);
    assert_contains(
        &Dataset::from_json_str(&text).unwrap_err().to_string(),
        &["not valid JSON", "line 1"],
    );
}

#[test]
fn invalid_utf8_bytes() {
    let mut bytes = valid().to_string().into_bytes();
    let at = bytes.len() / 2;
    bytes[at] = 0xff;
    assert_eq!(
        Dataset::from_json_bytes(&bytes),
        Err(DatasetError::NotUtf8 { offset: at })
    );
    assert_contains(
        &Dataset::from_json_bytes(&bytes).unwrap_err().to_string(),
        &["not UTF-8", &format!("offset {at}")],
    );
    assert!(Dataset::from_json_bytes(valid().to_string().as_bytes()).is_ok());
}

#[test]
fn huge_input_is_refused_before_parsing() {
    let huge = vec![b' '; MAX_DATASET_BYTES + 1];
    assert_eq!(
        Dataset::from_json_bytes(&huge),
        Err(DatasetError::TooLarge {
            len: MAX_DATASET_BYTES + 1,
            max: MAX_DATASET_BYTES
        })
    );
    // Deep nesting is bounded by serde_json's recursion limit, not the stack.
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    assert!(Dataset::from_json_str(&deep).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let _ = Dataset::from_json_bytes(&bytes);
    }

    #[test]
    fn arbitrary_strings_never_panic(text in "\\PC{0,512}") {
        let _ = Dataset::from_json_str(&text);
    }

    /// Near misses of a valid file: cut short, a byte replaced, or a span deleted.
    #[test]
    fn damaged_valid_files_never_panic(cut in 0usize..4000, at in 0usize..4000,
                                       byte in any::<u8>(), len in 0usize..40) {
        let text = valid().to_string().into_bytes();
        let n = text.len();
        let _ = Dataset::from_json_bytes(&text[..cut.min(n)]);
        let mut replaced = text.clone();
        replaced[at % n] = byte;
        let _ = Dataset::from_json_bytes(&replaced);
        let mut deleted = text.clone();
        let start = at % n;
        deleted.drain(start..(start + len).min(n));
        let _ = Dataset::from_json_bytes(&deleted);
    }
}

#[test]
fn priors_are_read_checked_and_written_back() {
    let mut v = valid();
    v["priors"] = json!({"length_std_mm": 0.3, "per_param": {"theta2": 0.01}});
    let d = parse(&v).unwrap();
    let p = d.extras.priors.clone().expect("priors read");
    assert_eq!(p.length_std_mm, 0.3);
    assert_eq!(p.angle_std_deg, 0.05, "a missing class takes its default");
    assert_eq!(p.per_param.get("theta2"), Some(&0.01));
    let again = Dataset::from_json_str(&d.to_json_string().unwrap()).unwrap();
    assert_eq!(again.extras.priors, Some(p));

    for (priors, named) in [
        (json!({"angle_std_deg": 0.0}), "priors.angle_std_deg"),
        (json!({"jig_hole_std_mm": -1.0}), "priors.jig_hole_std_mm"),
        (
            json!({"per_param": {"theta9": 0.1}}),
            "priors.per_param.theta9",
        ),
        (json!({"per_param": {"d2": 0.0}}), "priors.per_param.d2"),
        (
            json!({"lenght_std_mm": 0.3}),
            "unknown field `lenght_std_mm`",
        ),
        (json!({"per_param": {"d2": "x"}}), "priors.per_param"),
    ] {
        let mut v = valid();
        v["priors"] = priors;
        assert_contains(&parse(&v).unwrap_err().to_string(), &[named]);
    }
}

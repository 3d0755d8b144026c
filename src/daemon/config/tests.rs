//! The loader's refusals and the example file, end to end through [`super::parse`].

use super::*;
use crate::core::jig::Jig;

const EXAMPLE: &str = include_str!("../../../config/scpcal.toml");

#[test]
fn example_config_loads() {
    let s = parse(EXAMPLE, "config/scpcal.toml").unwrap();
    assert_eq!(s.robot_nominal.joint_count(), 6);
    assert!(s.campaigns.contains_key("default"));
    assert_eq!(s.params.len(), 6);
}

fn err(text: &str) -> String {
    parse(text, "t.toml").unwrap_err().to_string()
}

#[test]
fn unknown_key_names_file_line_and_field() {
    let bad = EXAMPLE.replacen("[state]\n", "[state]\ncolour = \"red\"\n", 1);
    let e = err(&bad);
    let line = bad.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
    assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");
    assert!(e.contains("colour"), "{e}");
}

#[test]
fn wrong_type_names_the_field() {
    let bad = EXAMPLE.replacen(
        "max_speed_percent = 25.0",
        "max_speed_percent = \"fast\"",
        1,
    );
    let e = err(&bad);
    assert!(e.contains("robot.max_speed_percent"), "{e}");
}

#[test]
fn pose_outside_limits_is_refused_with_its_line() {
    let bad = EXAMPLE.replacen(
        "[0.0, 20.0, 5.0, 10.0, -70.0, 30.0]",
        "[0.0, 20.0, 5.0, 10.0, -170.0, 30.0]",
        1,
    );
    assert_ne!(bad, EXAMPLE, "the example changed: update this test");
    let e = err(&bad);
    assert!(e.contains("joint 5: target -170"), "{e}");
    assert!(e.contains("campaigns.default.placements[1]"), "{e}");
    let line = bad
        .lines()
        .position(|l| l.contains("-170.0, 30.0"))
        .unwrap()
        + 1;
    assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");
}

#[test]
fn syntax_errors_and_wrong_convention() {
    assert!(err("robot = [").starts_with("t.toml:1:"));
    let bad = EXAMPLE.replacen(
        "pose_convention = \"trans-rz-ry-rx\"",
        "pose_convention = \"xyz\"",
        1,
    );
    assert!(err(&bad).contains("sensor.pose_convention"));
    let bad = EXAMPLE.replacen("default = \"default\"", "default = \"nope\"", 1);
    assert!(err(&bad).contains("no campaign named `nope`"));
}

/// The ideal jig's strings, as a `strings = {...}` TOML value, with `edit` applied.
fn measured_jig(edit: impl Fn(&mut toml::Table)) -> String {
    let ideal = Jig::ideal(60.0, 80.0).unwrap();
    let mut table = toml::Table::new();
    for id in crate::core::jig::StringId::ALL {
        let s = ideal.string(id);
        let ends = [s.from_jig, s.to_jig]
            .map(|p| toml::Value::Array(vec![p.x.into(), p.y.into(), p.z.into()]));
        table.insert(id.key().into(), toml::Value::Array(ends.to_vec()));
    }
    edit(&mut table);
    let strings = toml::Value::Table(table).to_string();
    EXAMPLE.replacen(
        "height = 80.0\n",
        &format!("height = 80.0\nstrings = {strings}\n"),
        1,
    )
}

#[test]
fn a_measured_jig_is_read_and_its_mistakes_are_named() {
    let text = measured_jig(|t| {
        t["B"][1][2] = toml::Value::Float(0.4);
    });
    let s = parse(&text, "t.toml").expect("a measured jig");
    let b = s.jig.string(crate::core::jig::StringId::B);
    assert!((b.to_jig.z - 0.4).abs() < 1e-12, "{b:?}");

    let e = err(&measured_jig(|t| {
        t.remove("Cp");
    }));
    assert!(e.contains("jig.strings") && e.contains("Cp"), "{e}");
    let e = err(&measured_jig(|t| {
        t.insert("D".into(), toml::Value::Array(vec![]));
    }));
    assert!(e.contains("jig.strings") && e.contains("`D`"), "{e}");
    let e = err(&measured_jig(|t| {
        t["A"][1] = t["A"][0].clone();
    }));
    assert!(e.contains("jig.strings.A"), "{e}");
}

#[test]
fn kinematics_priors_and_whole_arm_placements() {
    let s = parse(EXAMPLE, "t.toml").unwrap();
    assert_eq!(s.kinematics, KinematicsMode::Listed);
    assert!(s.priors.is_none(), "maximum likelihood unless asked");
    let select = EXAMPLE.replacen(
        "[estimator]\n",
        "[estimator.priors]\nlength_std_mm = 0.2\nper_param = { theta2 = 0.01 }\n\n[estimator]\nkinematics = \"select\"\n",
        1,
    );
    let s = parse(&select, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.kinematics, KinematicsMode::Select);
    let p = s.priors.expect("select weighs with the priors");
    assert_eq!(p.length_std_mm, 0.2);
    assert_eq!(p.per_param.get("theta2"), Some(&0.01));
    // The leave-one-placement-out choice by its name, with the priors too.
    let held_out = select.replace(
        "kinematics = \"select\"",
        "kinematics = \"select_held_out\"",
    );
    let s = parse(&held_out, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.kinematics, KinematicsMode::SelectHeldOut);
    assert!(s.priors.is_some());

    let bad = EXAMPLE.replacen(
        "[estimator]\n",
        "[estimator.priors]\nper_param = { theta9 = 0.01 }\n\n[estimator]\nuse_priors = true\n",
        1,
    );
    assert!(
        err(&bad).contains("estimator.priors.per_param.theta9"),
        "{}",
        err(&bad)
    );
    let none = EXAMPLE
        .replacen("[estimator]\n", "[estimator]\nkinematics = \"none\"\n", 1)
        .replacen(
            "params = [\"x\", \"y\", \"z\", \"rx\", \"ry\", \"rz\"]",
            "params = [\"x\", \"y\", \"z\", \"rx\", \"ry\", \"rz\", \"a2\"]",
            1,
        );
    assert!(
        err(&none).contains("`a2` is a kinematic parameter"),
        "{}",
        err(&none)
    );

    let whole = EXAMPLE.replacen(
        "moved_joints = [4, 5, 6], range_deg = [6.0, 6.0, 20.0]",
        "moved_joints = \"all\"",
        1,
    );
    let s = parse(&whole, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    let generated: Vec<bool> = s
        .campaigns
        .values()
        .flatten()
        .filter_map(|p| match &p.poses {
            PoseSource::Generated(g) => Some(g.whole_arm),
            PoseSource::Explicit(_) => None,
        })
        .collect();
    assert_eq!(generated.iter().filter(|w| **w).count(), 1, "{generated:?}");
    let with_range = EXAMPLE.replacen(
        "moved_joints = [4, 5, 6], range_deg",
        "moved_joints = \"all\", range_deg",
        1,
    );
    assert!(
        err(&with_range).contains("without range_deg"),
        "{}",
        err(&with_range)
    );
    let other_name = EXAMPLE.replacen("moved_joints = [4, 5, 6]", "moved_joints = \"most\"", 1);
    assert!(
        err(&other_name).starts_with("t.toml:"),
        "{}",
        err(&other_name)
    );
}

/// The box around where the example's default campaign's taught poses put the sheet's middle
/// (its `[plan.workspace_box]` table), grown by `half_mm`, and the example with it.
fn with_box(half_mm: f64, offset_mm: f64) -> (String, crate::core::plan::workspace::WorkspaceBox) {
    use crate::core::plan::workspace::{sheet_middle_in_base, WorkspaceBox};
    use crate::core::pose::Pose6;
    let s = parse(EXAMPLE, "t.toml").unwrap();
    let t_flange_sensor = s.t_flange_sensor_nominal.to_isometry();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut first = None;
    for p in &s.campaigns["default"] {
        let PoseSource::Explicit(poses) = &p.poses else {
            panic!("the example's default campaign lists its poses");
        };
        let q: Vec<f64> = poses[0].iter().map(|v| v.to_radians()).collect();
        let m = sheet_middle_in_base(&s.robot_nominal, &t_flange_sensor, &s.fov, &q).unwrap();
        for k in 0..3 {
            lo[k] = lo[k].min(m[k] - half_mm + offset_mm);
            hi[k] = hi[k].max(m[k] + half_mm + offset_mm);
        }
        first.get_or_insert_with(|| {
            Pose6::from_isometry(&(s.robot_nominal.t_base_flange(&q).unwrap() * t_flange_sensor))
        });
    }
    let r = first.unwrap();
    let b = WorkspaceBox {
        min_mm: lo,
        max_mm: hi,
        sensor_rxyz_deg: [r.rx, r.ry, r.rz],
        tilt_deg: 10.0,
        poses: 30,
        seed: 3,
    };
    let table = format!(
        "[plan.workspace_box]\nmin_mm = {:?}\nmax_mm = {:?}\nsensor_rxyz_deg = {:?}\ntilt_deg = 10.0\nposes = 30\nseed = 3\n\n[campaign]\n",
        b.min_mm, b.max_mm, b.sensor_rxyz_deg
    );
    (EXAMPLE.replacen("[campaign]\n", &table, 1), b)
}

#[test]
fn a_workspace_box_round_trips_and_an_unreachable_or_inverted_one_is_refused_by_name() {
    let (text, b) = with_box(40.0, 0.0);
    let s = parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.plan.workspace_box.as_ref(), Some(&b));
    // The file as written, written back and read again, is the same.
    let raw: RawConfig = toml::from_str(&text).unwrap();
    let again: RawConfig = toml::from_str(&toml::to_string(&raw).unwrap()).unwrap();
    assert_eq!(again.plan, raw.plan);
    // Defaults: tilt 15 degrees, 60 poses, seed 0.
    let short = text.replacen("tilt_deg = 10.0\nposes = 30\nseed = 3\n", "", 1);
    let s = parse(&short, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    let d = s.plan.workspace_box.unwrap();
    assert_eq!((d.tilt_deg, d.poses, d.seed), (15.0, 60, 0));

    let (far, _) = with_box(40.0, 4000.0);
    let e = err(&far);
    assert!(
        e.contains("plan.workspace_box: only 0 of 30 scan poses"),
        "{e}"
    );
    assert!(e.contains("move the box"), "{e}");
    let line = far
        .lines()
        .position(|l| l == "[plan.workspace_box]")
        .unwrap()
        + 1;
    assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");

    let inverted = text.replacen(
        &format!("max_mm = {:?}", b.max_mm),
        &format!(
            "max_mm = {:?}",
            [b.max_mm[0], b.min_mm[1] - 1.0, b.max_mm[2]]
        ),
        1,
    );
    let e = err(&inverted);
    assert!(
        e.contains("plan.workspace_box.max_mm: the box is inverted: y"),
        "{e}"
    );
}

#[test]
fn viewpoint_ranges_are_read_and_bad_ones_refused_with_the_reason() {
    use crate::core::plan::viewpoints::ViewpointRanges;
    let s = parse(EXAMPLE, "t.toml").unwrap();
    assert_eq!(s.plan.viewpoints, ViewpointRanges::default());
    let text = EXAMPLE.replacen(
        "[campaign]\n",
        "[plan.viewpoints]\nstandoff_mm = [180.0, 260.0]\nyaw_deg = 10.0\n\n[campaign]\n",
        1,
    );
    let s = parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.plan.viewpoints.standoff_mm, Some([180.0, 260.0]));
    assert_eq!(s.plan.viewpoints.yaw_deg, 10.0);
    assert_eq!(
        s.plan.viewpoints.height_fraction,
        ViewpointRanges::default().height_fraction
    );
    let bad = EXAMPLE.replacen(
        "[campaign]\n",
        "[plan.viewpoints]\nheight_fraction = [0.8, 0.2]\n\n[campaign]\n",
        1,
    );
    let e = err(&bad);
    assert!(
        e.contains("plan.viewpoints: ") && e.contains("fractions"),
        "{e}"
    );
    let bad = EXAMPLE.replacen(
        "[campaign]\n",
        "[plan.viewpoints]\nstandoff_mm = [300.0, 200.0]\n\n[campaign]\n",
        1,
    );
    assert!(
        err(&bad).contains("standoff_mm must be 0 < lo <= hi"),
        "{}",
        err(&bad)
    );
}

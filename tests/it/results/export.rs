//! `scpcal export` (`protocol/export.md`): every format is read back by an independent parser
//! written here, its rotation recomposed by hand from the printed numbers (not with nalgebra,
//! not with the exporter's code) and compared with the calibration's matrix to 1e-9; gimbal
//! lock, angle wrapping, a negative-scalar quaternion, the joint-offset notice, the documented
//! examples, and the command on a state directory.
// 3x3 matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use proptest::prelude::*;
use scpcal::cli::export::{run, ExportArgs};
use scpcal::core::pose::Pose6;
use scpcal::export::{
    export, ExportError, ExportFormat, ExportInput, KinematicChange, Provenance, TargetSettings,
};
use std::path::Path;

type M3 = [[f64; 3]; 3];

fn mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn rot_x(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

fn rot_y(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

fn rot_z(a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// `Rz(z) · Ry(y) · Rx(x)`, radians.
fn zyx(z: f64, y: f64, x: f64) -> M3 {
    mul(&rot_z(z), &mul(&rot_y(y), &rot_x(x)))
}

fn from_quaternion(w: f64, x: f64, y: f64, z: f64) -> M3 {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Rodrigues: `R = I + sin θ K + (1 - cos θ) K²` for the unit axis of `r`, θ = |r|.
fn from_rotation_vector(r: [f64; 3]) -> M3 {
    let theta = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if theta == 0.0 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = [r[0] / theta, r[1] / theta, r[2] / theta];
    let km = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let k2 = mul(&km, &km);
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let id = if i == j { 1.0 } else { 0.0 };
            m[i][j] = id + theta.sin() * km[i][j] + (1.0 - theta.cos()) * k2[i][j];
        }
    }
    m
}

/// The calibration's own matrix and tool point: `Trans(x,y,z)·Rz·Ry·Rx`, then the offset in {P}.
fn expected(pose: &Pose6, tcp: [f64; 3]) -> (M3, [f64; 3]) {
    let r = zyx(
        pose.rz.to_radians(),
        pose.ry.to_radians(),
        pose.rx.to_radians(),
    );
    let mut p = [pose.x, pose.y, pose.z];
    for (i, pi) in p.iter_mut().enumerate() {
        *pi += (0..3).map(|k| r[i][k] * tcp[k]).sum::<f64>();
    }
    (r, p)
}

/// What a parser recovered from one output: rotation, tool point in mm, and the printed
/// Euler angles in degrees (z, y, x) where the format has them.
struct Parsed {
    r: M3,
    p_mm: [f64; 3],
    zyx_deg: Option<[f64; 3]>,
    quaternion_w: Option<f64>,
}

fn num(s: &str) -> f64 {
    s.trim()
        .parse()
        .unwrap_or_else(|e| panic!("`{s}` is not a number: {e}"))
}

fn code_lines<'a>(text: &'a str, comment: &str) -> Vec<&'a str> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with(comment))
        .collect()
}

fn numbers_in(s: &str) -> Vec<f64> {
    s.split(|c: char| !(c.is_ascii_digit() || c == '-' || c == '.' || c == 'e' || c == '+'))
        .filter(|t| !t.is_empty())
        .map(num)
        .collect()
}

fn parse(format: ExportFormat, text: &str) -> Parsed {
    let deg = f64::to_radians;
    match format {
        ExportFormat::Rapid => {
            let lines = code_lines(text, "!");
            assert_eq!(lines.len(), 1, "{text}");
            let body = lines[0]
                .strip_prefix("PERS tooldata tScpcal := [TRUE,")
                .expect("tooldata declaration");
            let n = numbers_in(body);
            // [[x,y,z],[q1..q4]],[mass,[cx,cy,cz],[aom q1..q4],ix,iy,iz]
            assert_eq!(n.len(), 18, "{body}");
            assert!(n[7] > 0.0, "ABB needs a positive mass");
            Parsed {
                r: from_quaternion(n[3], n[4], n[5], n[6]),
                p_mm: [n[0], n[1], n[2]],
                zyx_deg: None,
                quaternion_w: Some(n[3]),
            }
        }
        ExportFormat::Fanuc => {
            let mut v = std::collections::HashMap::new();
            for l in code_lines(text, "!") {
                let (k, x) = l.split_once(':').expect("KEY: value");
                v.insert(k.trim().to_string(), num(x));
            }
            let g = |k: &str| v[k];
            Parsed {
                r: zyx(deg(g("R")), deg(g("P")), deg(g("W"))),
                p_mm: [g("X"), g("Y"), g("Z")],
                zyx_deg: Some([g("R"), g("P"), g("W")]),
                quaternion_w: None,
            }
        }
        ExportFormat::Kuka => {
            // `$config.dat`'s two lines of the tool: TOOL_DATA then TOOL_NAME.
            let lines = code_lines(text, ";");
            assert_eq!(lines.len(), 2, "{text}");
            assert!(lines[1].starts_with("TOOL_NAME[1,]=\""), "{text}");
            let inner = lines[0]
                .strip_prefix("TOOL_DATA[1]={")
                .and_then(|s| s.strip_suffix('}'))
                .expect("TOOL_DATA[1]={...}");
            let mut v = std::collections::HashMap::new();
            for item in inner.split(',') {
                let (k, x) = item.split_once(' ').expect("KEY value");
                v.insert(k.to_string(), num(x));
            }
            let g = |k: &str| v[k];
            Parsed {
                r: zyx(deg(g("A")), deg(g("B")), deg(g("C"))),
                p_mm: [g("X"), g("Y"), g("Z")],
                zyx_deg: Some([g("A"), g("B"), g("C")]),
                quaternion_w: None,
            }
        }
        ExportFormat::Yaskawa => {
            let lines = code_lines(text, "'");
            assert_eq!(lines.len(), 1, "{text}");
            let t: Vec<&str> = lines[0].split_whitespace().collect();
            assert_eq!(t.len(), 12);
            let mut v = std::collections::HashMap::new();
            for pair in t.chunks(2) {
                v.insert(pair[0].to_string(), num(pair[1]));
            }
            let g = |k: &str| v[k];
            Parsed {
                r: zyx(deg(g("Rz")), deg(g("Ry")), deg(g("Rx"))),
                p_mm: [g("X"), g("Y"), g("Z")],
                zyx_deg: Some([g("Rz"), g("Ry"), g("Rx")]),
                quaternion_w: None,
            }
        }
        ExportFormat::Ur => {
            let lines = code_lines(text, "#");
            assert_eq!(lines.len(), 1, "{text}");
            let inner = lines[0]
                .strip_prefix("set_tcp(p[")
                .and_then(|s| s.strip_suffix("])"))
                .expect("set_tcp(p[...])");
            let n: Vec<f64> = inner.split(',').map(num).collect();
            assert_eq!(n.len(), 6);
            let angle = (n[3] * n[3] + n[4] * n[4] + n[5] * n[5]).sqrt();
            assert!(angle <= std::f64::consts::PI + 1e-12, "angle {angle}");
            Parsed {
                r: from_rotation_vector([n[3], n[4], n[5]]),
                p_mm: [n[0] * 1000.0, n[1] * 1000.0, n[2] * 1000.0],
                zyx_deg: None,
                quaternion_w: None,
            }
        }
        ExportFormat::Urdf => {
            let attr = |name: &str| -> Vec<f64> {
                let key = format!("{name}=\"");
                let start = text.find(&key).expect(name) + key.len();
                let end = start + text[start..].find('"').unwrap();
                text[start..end].split_whitespace().map(num).collect()
            };
            assert!(text.contains("<joint name=\"tool0_to_scpcal_tool\" type=\"fixed\">"));
            assert!(text.contains("<parent link=\"tool0\"/>"));
            let (xyz, rpy) = (attr("xyz"), attr("rpy"));
            Parsed {
                r: zyx(rpy[2], rpy[1], rpy[0]),
                p_mm: [xyz[0] * 1000.0, xyz[1] * 1000.0, xyz[2] * 1000.0],
                zyx_deg: Some([
                    rpy[2].to_degrees(),
                    rpy[1].to_degrees(),
                    rpy[0].to_degrees(),
                ]),
                quaternion_w: None,
            }
        }
        ExportFormat::Ros1 => {
            let lines = code_lines(text, "#");
            assert_eq!(lines.len(), 1, "{text}");
            let t: Vec<&str> = lines[0].split_whitespace().collect();
            assert_eq!(&t[..3], ["rosrun", "tf2_ros", "static_transform_publisher"]);
            assert_eq!(t.len(), 11, "x y z yaw pitch roll frame child");
            let n: Vec<f64> = t[3..9].iter().map(|s| num(s)).collect();
            assert_eq!(&t[9..], ["tool0", "scpcal_tool"]);
            // Positional: yaw pitch roll.
            let (yaw, pitch, roll) = (n[3], n[4], n[5]);
            Parsed {
                r: zyx(yaw, pitch, roll),
                p_mm: [n[0] * 1000.0, n[1] * 1000.0, n[2] * 1000.0],
                zyx_deg: Some([yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()]),
                quaternion_w: None,
            }
        }
        ExportFormat::Ros2 => {
            let lines = code_lines(text, "#");
            assert_eq!(lines.len(), 1, "{text}");
            let t: Vec<&str> = lines[0].split_whitespace().collect();
            assert_eq!(&t[..3], ["ros2", "run", "tf2_ros"]);
            let flag = |f: &str| -> &str {
                let i = t.iter().position(|x| *x == f).expect(f);
                t[i + 1]
            };
            assert_eq!(flag("--frame-id"), "tool0");
            assert_eq!(flag("--child-frame-id"), "scpcal_tool");
            let g = |f: &str| num(flag(f));
            Parsed {
                r: zyx(g("--yaw"), g("--pitch"), g("--roll")),
                p_mm: [g("--x") * 1000.0, g("--y") * 1000.0, g("--z") * 1000.0],
                zyx_deg: Some([
                    g("--yaw").to_degrees(),
                    g("--pitch").to_degrees(),
                    g("--roll").to_degrees(),
                ]),
                quaternion_w: None,
            }
        }
        ExportFormat::Json => {
            let v: serde_json::Value = serde_json::from_str(text).expect("JSON");
            assert_eq!(v["format"], "scpcal.export/1");
            let m = &v["t_flange_tool"]["matrix_mm"];
            let e = |i: usize, j: usize| m[i][j].as_f64().unwrap();
            for j in 0..4 {
                assert_eq!(e(3, j), if j == 3 { 1.0 } else { 0.0 });
            }
            let r = [
                [e(0, 0), e(0, 1), e(0, 2)],
                [e(1, 0), e(1, 1), e(1, 2)],
                [e(2, 0), e(2, 1), e(2, 2)],
            ];
            let q = &v["t_flange_tool"]["quaternion_wxyz"];
            let q: Vec<f64> = (0..4).map(|i| q[i].as_f64().unwrap()).collect();
            assert_close(
                &from_quaternion(q[0], q[1], q[2], q[3]),
                &r,
                1e-12,
                "json quaternion",
            );
            let pose = &v["t_flange_tool"]["pose"];
            let pg = |k: &str| pose[k].as_f64().unwrap();
            assert_close(
                &zyx(
                    pg("rz").to_radians(),
                    pg("ry").to_radians(),
                    pg("rx").to_radians(),
                ),
                &r,
                1e-12,
                "json pose",
            );
            Parsed {
                r,
                p_mm: [e(0, 3), e(1, 3), e(2, 3)],
                zyx_deg: None,
                quaternion_w: Some(q[0]),
            }
        }
    }
}

fn assert_close(a: &M3, b: &M3, tol: f64, what: &str) {
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (a[i][j] - b[i][j]).abs() <= tol,
                "{what}: entry ({i},{j}) {} vs {} (tolerance {tol})",
                a[i][j],
                b[i][j]
            );
        }
    }
}

fn input(pose: Pose6, tcp: Option<[f64; 3]>) -> ExportInput {
    ExportInput {
        t_flange_sensor: pose,
        tcp_offset_sensor_mm: tcp,
        kinematic_changes: Vec::new(),
        provenance: Provenance {
            source: "cal-000001".into(),
            campaign: Some("000001-default".into()),
            method: "ml".into(),
            t_flange_sensor_std: Some(Pose6 {
                x: 0.21,
                y: 0.25,
                z: 0.19,
                rx: 0.021,
                ry: 0.024,
                rz: 0.018,
            }),
        },
        target: TargetSettings::default(),
    }
}

fn pose(x: f64, y: f64, z: f64, rx: f64, ry: f64, rz: f64) -> Pose6 {
    Pose6 {
        x,
        y,
        z,
        rx,
        ry,
        rz,
    }
}

/// The documented calibration (`protocol/state.md`).
fn documented() -> Pose6 {
    pose(-16.81, -75.49, 116.62, -1.531, 1.604, 22.517)
}

/// Exports `pose` in every format, parses each back and checks it against the calibration.
fn check_all(pose: Pose6, tcp: [f64; 3]) -> Vec<(ExportFormat, Parsed)> {
    let (r, p) = expected(&pose, tcp);
    let inp = input(pose, Some(tcp));
    ExportFormat::ALL
        .into_iter()
        .map(|format| {
            let text = export(&inp, format).unwrap();
            let parsed = parse(format, &text);
            assert_close(
                &parsed.r,
                &r,
                1e-9,
                &format!("{format} rotation of {pose:?}"),
            );
            for i in 0..3 {
                assert!(
                    (parsed.p_mm[i] - p[i]).abs() <= 2e-6,
                    "{format} translation {i}: {} vs {}",
                    parsed.p_mm[i],
                    p[i]
                );
            }
            if let Some([z, y, x]) = parsed.zyx_deg {
                assert!(z > -180.0 - 1e-9 && z <= 180.0 + 1e-9, "{format} z {z}");
                assert!(x > -180.0 - 1e-9 && x <= 180.0 + 1e-9, "{format} x {x}");
                assert!((-90.0 - 1e-9..=90.0 + 1e-9).contains(&y), "{format} y {y}");
            }
            if let Some(w) = parsed.quaternion_w {
                assert!(w >= 0.0, "{format}: scalar {w} < 0");
            }
            (format, parsed)
        })
        .collect()
}

#[test]
fn every_format_reads_back_to_the_calibrations_matrix() {
    check_all(documented(), [0.0, 0.0, 0.0]);
    check_all(documented(), [0.0, 0.0, 225.0]);
    check_all(documented(), [3.5, -12.0, 180.0]);
}

#[test]
fn gimbal_lock_at_plus_and_minus_ninety_degrees() {
    for ry in [90.0, -90.0] {
        for (rx, rz) in [(30.0, 40.0), (-20.0, 75.0), (0.0, 0.0), (179.0, -179.0)] {
            let parsed = check_all(pose(10.0, -20.0, 100.0, rx, ry, rz), [0.0, 0.0, 50.0]);
            for (format, p) in parsed {
                if let Some([_, y, _]) = p.zyx_deg {
                    assert!((y.abs() - 90.0).abs() < 1e-6, "{format}: pitch {y}");
                }
            }
        }
    }
    // And just off it, where the outer angles are barely separable.
    for ry in [89.9999999, -89.99999, 89.9] {
        check_all(pose(1.0, 2.0, 3.0, 12.0, ry, -33.0), [0.0, 0.0, 0.0]);
    }
}

#[test]
fn angles_are_wrapped_and_still_recompose() {
    // rx beyond 180, ry beyond 90 (the same rotation has another, canonical set), rz below -180.
    let parsed = check_all(pose(0.0, 0.0, 0.0, 190.0, 100.0, -200.0), [0.0, 0.0, 0.0]);
    let kuka = parsed
        .iter()
        .find(|(f, _)| *f == ExportFormat::Kuka)
        .and_then(|(_, p)| p.zyx_deg)
        .unwrap();
    assert!(kuka.iter().all(|a| a.abs() <= 180.0), "{kuka:?}");
    assert!(kuka[1].abs() <= 90.0);
    check_all(pose(0.0, 0.0, 0.0, 360.0, -720.0, 540.0), [1.0, 1.0, 1.0]);
}

#[test]
fn a_negative_scalar_quaternion_is_printed_with_the_scalar_positive() {
    // A 270-degree turn about z: the quaternion straight from the angle has w = cos(135°) < 0.
    let p = pose(5.0, 6.0, 7.0, 10.0, 0.0, 270.0);
    check_all(p, [0.0, 0.0, 10.0]);
    let text = export(&input(p, None), ExportFormat::Rapid).unwrap();
    let q1 = numbers_in(code_lines(&text, "!")[0].split_once("TRUE,").unwrap().1)[3];
    assert!(q1 > 0.0, "{text}");
    // A half turn: w = 0, the rotation vector has length π, both hemispheres meet.
    check_all(pose(0.0, 0.0, 0.0, 0.0, 0.0, 180.0), [0.0, 0.0, 0.0]);
    check_all(pose(0.0, 0.0, 0.0, 180.0, 0.0, 0.0), [0.0, 0.0, 0.0]);
    check_all(pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0]);
}

#[test]
fn the_joint_offset_notice_is_in_every_format() {
    let mut inp = input(documented(), None);
    inp.kinematic_changes = vec![
        KinematicChange {
            name: "theta5".into(),
            unit: "deg".into(),
            change: -0.0071,
        },
        KinematicChange {
            name: "theta4".into(),
            unit: "deg".into(),
            change: 0.0123,
        },
        KinematicChange {
            name: "d2".into(),
            unit: "mm".into(),
            change: 0.41,
        },
    ];
    for format in ExportFormat::ALL {
        let text = export(&inp, format).unwrap();
        assert!(
            text.contains("the calibration also changed the robot's kinematics"),
            "{format}:\n{text}"
        );
        assert!(
            text.contains("joint offset corrections, deg (true angle = reading + offset): j4 +0.0123, j5 -0.0071"),
            "{format}:\n{text}"
        );
        assert!(text.contains("d2 +0.4100 mm"), "{format}:\n{text}");
        // Still a valid export of the same frame.
        let (r, _) = expected(&documented(), [0.0; 3]);
        assert_close(&parse(format, &text).r, &r, 1e-9, format.name());
    }
    let json: serde_json::Value =
        serde_json::from_str(&export(&inp, ExportFormat::Json).unwrap()).unwrap();
    assert_eq!(
        json["joint_offset_corrections_deg"],
        serde_json::json!([{ "joint": 4, "offset_deg": 0.0123 }, { "joint": 5, "offset_deg": -0.0071 }])
    );
    // Without kinematic changes the header says the kinematics are nominal.
    let plain = export(&input(documented(), None), ExportFormat::Kuka).unwrap();
    assert!(plain.contains("kinematics: nominal"), "{plain}");
    assert!(!plain.contains("NOTICE"));
}

#[test]
fn bad_inputs_get_named_errors() {
    let mut inp = input(pose(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0), None);
    assert!(matches!(
        export(&inp, ExportFormat::Ur),
        Err(ExportError::NonFinitePose(_))
    ));
    inp.t_flange_sensor = documented();
    inp.tcp_offset_sensor_mm = Some([0.0, f64::INFINITY, 0.0]);
    assert!(matches!(
        export(&inp, ExportFormat::Ur),
        Err(ExportError::NonFiniteTcp(_))
    ));
    inp.tcp_offset_sensor_mm = None;
    inp.target.tool_mass_kg = 0.0;
    assert_eq!(
        export(&inp, ExportFormat::Rapid),
        Err(ExportError::BadMass(0.0))
    );
    inp.target.tool_mass_kg = 1.0;
    inp.target.child_frame = "a b\"<".into();
    let e = export(&inp, ExportFormat::Urdf).unwrap_err();
    assert!(e.to_string().contains("the child frame"), "{e}");
    inp.target.child_frame = "ok".into();
    inp.target.tool_name = "1tool".into();
    assert!(export(&inp, ExportFormat::Rapid).is_err());
}

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The fenced blocks of protocol/export.md tagged `export=FORMAT`.
fn documented_examples() -> Vec<(String, String)> {
    let doc = std::fs::read_to_string(Path::new(ROOT).join("protocol/export.md")).unwrap();
    let mut out = Vec::new();
    let mut current: Option<(String, String)> = None;
    for line in doc.lines() {
        if let Some(info) = line.strip_prefix("```") {
            match current.take() {
                Some(block) => out.push(block),
                None => {
                    if let Some(f) = info
                        .split_whitespace()
                        .find_map(|w| w.strip_prefix("export="))
                    {
                        current = Some((f.to_string(), String::new()));
                    } else if !info.is_empty() {
                        // Another fenced block: skip to its end.
                        current = Some((String::new(), String::new()));
                    }
                }
            }
        } else if let Some((_, text)) = current.as_mut() {
            text.push_str(line);
            text.push('\n');
        }
    }
    out.into_iter().filter(|(f, _)| !f.is_empty()).collect()
}

#[test]
fn the_documented_examples_are_what_export_prints() {
    let examples = documented_examples();
    assert_eq!(examples.len(), ExportFormat::ALL.len());
    let inp = input(documented(), Some([0.0, 0.0, 225.0]));
    for (name, text) in examples {
        let format = ExportFormat::ALL
            .into_iter()
            .find(|f| f.name() == name)
            .unwrap_or_else(|| panic!("unknown format {name}"));
        assert_eq!(export(&inp, format).unwrap(), text, "{name}");
        // And the doc's numbers read back to the documented calibration.
        let (r, _) = expected(&documented(), [0.0, 0.0, 225.0]);
        assert_close(&parse(format, &text).r, &r, 1e-9, &name);
    }
}

const ACTIVE: &str = r#"{
  "format": "scpcal.calibration/1",
  "id": "cal-000001",
  "campaign": "000001-default",
  "accepted_unix_s": 1765620000,
  "pose_convention": "trans-rz-ry-rx",
  "t_flange_sensor": { "x": -16.81, "y": -75.49, "z": 116.62, "rx": -1.531, "ry": 1.604, "rz": 22.517 },
  "t_flange_sensor_std": { "x": 0.21, "y": 0.25, "z": 0.19, "rx": 0.021, "ry": 0.024, "rz": 0.018 },
  "robot": null,
  "method": "ml",
  "summary": null
}"#;

fn args(to: ExportFormat, state: &Path) -> ExportArgs {
    ExportArgs {
        to,
        calibration: None,
        dataset_result: None,
        config: None,
        state_dir: Some(state.to_path_buf()),
        tcp_offset_mm: Some([0.0, 0.0, 225.0]),
        tool_number: 1,
        tool_name: "tScpcal".into(),
        parent_frame: "tool0".into(),
        child_frame: "scpcal_tool".into(),
        tool_mass_kg: 0.5,
    }
}

fn run_to_string(a: &ExportArgs) -> Result<String, scpcal::cli::export::ExportCliError> {
    let mut out = Vec::new();
    run(a, &mut out)?;
    Ok(String::from_utf8(out).unwrap())
}

#[test]
fn the_command_exports_the_active_a_chosen_or_a_reported_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path();
    // Nothing accepted yet.
    let e = run_to_string(&args(ExportFormat::Kuka, state)).unwrap_err();
    assert_eq!(e.exit_code(), 65);
    assert!(e.to_string().contains("no active calibration"), "{e}");

    std::fs::create_dir_all(state.join("calibrations")).unwrap();
    std::fs::write(state.join("active.json"), ACTIVE).unwrap();
    std::fs::write(state.join("calibrations/cal-000001.json"), ACTIVE).unwrap();
    let kuka = run_to_string(&args(ExportFormat::Kuka, state)).unwrap();
    let doc = documented_examples()
        .into_iter()
        .find(|(f, _)| f == "kuka")
        .unwrap()
        .1;
    assert_eq!(kuka, doc);

    // The calibration identified a joint offset (its record's `robot`): the export says so.
    let record_path = state.join("calibrations/cal-000001.json");
    let mut record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&record_path).unwrap()).unwrap();
    record["robot"] = serde_json::json!([
        {"name": "theta6", "unit": "deg", "nominal": 0.0, "value": 0.031, "std": 0.004}
    ]);
    std::fs::write(&record_path, serde_json::to_vec_pretty(&record).unwrap()).unwrap();
    let mut a = args(ExportFormat::Fanuc, state);
    a.calibration = Some("cal-000001".into());
    let fanuc = run_to_string(&a).unwrap();
    assert!(fanuc.contains("j6 +0.0310"), "{fanuc}");

    a.calibration = Some("cal-000009".into());
    let e = run_to_string(&a).unwrap_err();
    assert_eq!(e.exit_code(), 65);
    a.calibration = Some("../active".into());
    assert_eq!(run_to_string(&a).unwrap_err().exit_code(), 64);

    // A solve report.
    let report = dir.path().join("report.json");
    std::fs::write(
        &report,
        r#"{"method": "ml", "pose_convention": "trans-rz-ry-rx",
            "sensor": {"x": 1.0, "y": 2.0, "z": 3.0, "rx": 4.0, "ry": 5.0, "rz": 6.0},
            "sensor_std": {"x": 0.1, "y": 0.1, "z": 0.1, "rx": 0.01, "ry": null, "rz": 0.01}}"#,
    )
    .unwrap();
    let mut a = args(ExportFormat::Ur, state);
    a.dataset_result = Some(report.clone());
    let ur = run_to_string(&a).unwrap();
    let (r, _) = expected(&pose(1.0, 2.0, 3.0, 4.0, 5.0, 6.0), [0.0; 3]);
    assert_close(
        &parse(ExportFormat::Ur, &ur).r,
        &r,
        1e-9,
        "ur from a report",
    );
    assert!(ur.contains("its std: not given"), "{ur}");
    std::fs::write(&report, "{\"sensor\": {\"x\": 1}}").unwrap();
    let e = run_to_string(&a).unwrap_err();
    assert_eq!(e.exit_code(), 65);
    assert!(e.to_string().contains("`sensor`"), "{e}");
}

fn proptest_config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(proptest_config(200))]

    /// Any pose (angles far outside their canonical ranges included) and any tool point:
    /// every format recomposes to the calibration's matrix.
    #[test]
    fn any_pose_reads_back(
        x in -500.0f64..500.0, y in -500.0f64..500.0, z in -500.0f64..500.0,
        rx in -400.0f64..400.0,
        ry in prop_oneof![-400.0f64..400.0, Just(90.0), Just(-90.0), Just(270.0)],
        rz in -400.0f64..400.0,
        tx in -300.0f64..300.0, ty in -300.0f64..300.0, tz in -300.0f64..300.0,
    ) {
        check_all(pose(x, y, z, rx, ry, rz), [tx, ty, tz]);
    }

    /// The report decoder takes any bytes without panicking (the fuzz target's check).
    #[test]
    fn the_report_decoder_takes_any_bytes(data in proptest::collection::vec(any::<u8>(), 0..512)) {
        crate::decoders::checks::export_source(&data);
    }

    /// Near misses of a real report.
    #[test]
    fn the_report_decoder_takes_mutated_reports(
        cut in 0usize..400, flip in 0usize..400, byte in any::<u8>(),
    ) {
        let mut data = br#"{"method": "ml", "pose_convention": "trans-rz-ry-rx", "sensor": {"x": -17.29, "y": -75.56, "z": 116.85, "rx": -1.478, "ry": 1.68, "rz": 22.56}, "sensor_std": {"x": 0.19, "y": 0.13, "z": 0.34, "rx": 0.028, "ry": 0.049, "rz": 0.043}, "parameters": [{"name": "theta4", "unit": "deg", "nominal": 0.0, "identified": 0.01, "change": 0.01}]}"#.to_vec();
        let len = data.len();
        data[flip % len] = byte;
        data.truncate(len - cut % len);
        crate::decoders::checks::export_source(&data);
    }
}

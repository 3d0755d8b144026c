//! `scpcal export --to kuka` (`protocol/export.md`, "KUKA"): the `$config.dat` lines of the
//! tool, KUKA's A-B-C checked against KUKA's own definition (turn about Z, then about the new
//! Y', then about the new X'') built here by turning a frame step by step, the tool's name,
//! and the `BASE_DATA` note where kinematics were identified (the documented example).

use scpcal::core::pose::Pose6;
use scpcal::export::{export, ExportFormat, ExportInput, KinematicChange, Provenance};
use std::path::Path;

/// The documented calibration (`protocol/state.md`).
fn documented() -> Pose6 {
    Pose6 {
        x: -16.81,
        y: -75.49,
        z: 116.62,
        rx: -1.531,
        ry: 1.604,
        rz: 22.517,
    }
}

fn input(pose: Pose6, kinematic_changes: Vec<KinematicChange>) -> ExportInput {
    ExportInput {
        t_flange_sensor: pose,
        tcp_offset_sensor_mm: Some([0.0, 0.0, 225.0]),
        kinematic_changes,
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
        target: Default::default(),
    }
}

fn joint_offsets() -> Vec<KinematicChange> {
    vec![
        KinematicChange {
            name: "theta4".into(),
            unit: "deg".into(),
            change: 0.0123,
        },
        KinematicChange {
            name: "theta5".into(),
            unit: "deg".into(),
            change: -0.0071,
        },
    ]
}

/// `TOOL_DATA[n]={X ..,Y ..,Z ..,A ..,B ..,C ..}` as a map, and the `TOOL_NAME` string.
fn parse(text: &str) -> (std::collections::HashMap<String, f64>, String) {
    let code: Vec<&str> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with(';'))
        .collect();
    assert_eq!(code.len(), 2, "{text}");
    let inner = code[0]
        .strip_prefix("TOOL_DATA[1]={")
        .and_then(|s| s.strip_suffix('}'))
        .expect("TOOL_DATA[1]={...}");
    let values = inner
        .split(',')
        .map(|item| {
            let (k, v) = item.split_once(' ').expect("KEY value");
            (k.to_string(), v.parse::<f64>().expect("a number"))
        })
        .collect();
    let name = code[1]
        .strip_prefix("TOOL_NAME[1,]=\"")
        .and_then(|s| s.strip_suffix('"'))
        .expect("TOOL_NAME[1,]=\"...\"");
    (values, name.to_string())
}

type M3 = [[f64; 3]; 3];

/// The frame `f` turned by `deg` about its own axis `axis` (0 x, 1 y, 2 z): its columns are
/// its axes in the parent, so turning about its own axis is `f · R_axis`.
fn turn_about_own_axis(f: &M3, axis: usize, deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut out = *f;
    for row in 0..3 {
        // The new axis i is c·e_i + s·e_j, the new axis j is -s·e_i + c·e_j.
        out[row][i] = c * f[row][i] + s * f[row][j];
        out[row][j] = -s * f[row][i] + c * f[row][j];
    }
    out
}

#[test]
fn kukas_abc_is_the_projects_rz_ry_rx_and_the_translation_is_in_mm() {
    // No tool-point offset: the tool frame is t_flange_sensor itself.
    let mut inp = input(documented(), Vec::new());
    inp.tcp_offset_sensor_mm = None;
    let text = export(&inp, ExportFormat::Kuka).unwrap();
    let (v, _) = parse(&text);
    let s = documented();
    for (k, want) in [
        ("X", s.x),
        ("Y", s.y),
        ("Z", s.z),
        ("A", s.rz),
        ("B", s.ry),
        ("C", s.rx),
    ] {
        assert!(
            (v[k] - want).abs() < 1e-6,
            "{k}: {} vs {want}\n{text}",
            v[k]
        );
    }
    // KUKA's definition, built by hand: start from the flange frame, turn about Z by A,
    // then about the new Y' by B, then about the new X'' by C.
    let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let kuka = turn_about_own_axis(
        &turn_about_own_axis(&turn_about_own_axis(&identity, 2, v["A"]), 1, v["B"]),
        0,
        v["C"],
    );
    let project = s.to_isometry().rotation.to_rotation_matrix();
    for r in 0..3 {
        for c in 0..3 {
            assert!(
                (kuka[r][c] - project[(r, c)]).abs() < 1e-9,
                "R[{r}][{c}]: KUKA {} vs Trans·Rz·Ry·Rx {}",
                kuka[r][c],
                project[(r, c)]
            );
        }
    }
    assert!(text.contains("A = rz, B = ry, C = rx"), "{text}");
    assert!(text.contains("$config.dat"), "{text}");
}

#[test]
fn the_tool_name_is_a_safe_krl_string_of_at_most_24_characters() {
    let mut inp = input(documented(), Vec::new());
    inp.provenance.source = "result \"of\" a/long/path/to/result.json".into();
    let (_, name) = parse(&export(&inp, ExportFormat::Kuka).unwrap());
    assert!(name.len() <= 24, "{name}");
    assert!(name.starts_with("scpcal result _of_ a"), "{name}");
    assert!(!name.contains('"'), "{name}");
    let (_, plain) = parse(&export(&input(documented(), Vec::new()), ExportFormat::Kuka).unwrap());
    assert_eq!(plain, "scpcal cal-000001");
}

/// The fenced block of protocol/export.md tagged `export-kinematics=kuka`.
fn documented_with_kinematics() -> String {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("protocol/export.md"))
            .unwrap();
    let start = doc
        .find("```text export-kinematics=kuka\n")
        .expect("the example with kinematics");
    let body = &doc[start..];
    let body = &body[body.find('\n').unwrap() + 1..];
    body[..body.find("```").unwrap()].to_string()
}

#[test]
fn where_kinematics_were_identified_the_base_data_note_is_printed_as_documented() {
    let text = export(&input(documented(), joint_offsets()), ExportFormat::Kuka).unwrap();
    assert_eq!(text, documented_with_kinematics());
    assert!(text.contains("BASE_DATA"), "{text}");
    assert!(text.contains("j4 +0.0123, j5 -0.0071"), "{text}");
    // The same tool either way: only the header differs.
    let plain = export(&input(documented(), Vec::new()), ExportFormat::Kuka).unwrap();
    assert!(!plain.contains("BASE_DATA"), "{plain}");
    assert_eq!(parse(&plain), parse(&text));
}

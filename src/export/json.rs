//! The JSON export (`scpcal.export/1`): the tool frame as a 4x4 homogeneous matrix (mm), a unit
//! quaternion (scalar first, `w >= 0`), the translation, and the six-number pose, plus what the
//! tool frame leaves out. Numbers are printed exactly (shortest round-trip form).

use super::rotation::{quaternion_wxyz, ZyxAngles};
use super::{ExportFormat, ExportInput, ToolFrame};
use crate::core::pose::{Pose6, POSE_CONVENTION};
use serde_json::{json, Value};

fn pose_json(p: &Pose6) -> Value {
    json!({ "x": p.x, "y": p.y, "z": p.z, "rx": p.rx, "ry": p.ry, "rz": p.rz })
}

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let r = tool.r;
    let t = tool.p_mm;
    let matrix: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            if i < 3 {
                vec![r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]]
            } else {
                vec![0.0, 0.0, 0.0, 1.0]
            }
        })
        .collect();
    // The exporters' own angle split (exact at gimbal lock too), not nalgebra's.
    let (rz, ry, rx) = ZyxAngles::from_matrix(&r).degrees();
    let t_flange_tool = Pose6 {
        x: t.x,
        y: t.y,
        z: t.z,
        rx,
        ry,
        rz,
    };
    let p = &input.provenance;
    let value = json!({
        "format": "scpcal.export/1",
        "source": p.source,
        "campaign": p.campaign,
        "method": p.method,
        "pose_convention": POSE_CONVENTION,
        "t_flange_sensor": pose_json(&input.t_flange_sensor),
        "t_flange_sensor_std": p.t_flange_sensor_std.as_ref().map(pose_json),
        "tcp_offset_sensor_mm": input.tcp_offset_sensor_mm,
        "t_flange_tool": {
            "matrix_mm": matrix,
            "quaternion_wxyz": quaternion_wxyz(&r),
            "translation_mm": [t.x, t.y, t.z],
            "pose": pose_json(&t_flange_tool),
        },
        "joint_offset_corrections_deg": input
            .joint_offsets_deg()
            .iter()
            .map(|(j, d)| json!({ "joint": j, "offset_deg": d }))
            .collect::<Vec<_>>(),
        "kinematic_changes": input
            .kinematic_changes
            .iter()
            .map(|k| json!({ "name": k.name, "unit": k.unit, "change": k.change }))
            .collect::<Vec<_>>(),
        "notes": input.notes(ExportFormat::Json),
    });
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}

//! Universal Robots URScript `set_tcp(p[x, y, z, rx, ry, rz])`: metres, and the rotation as a
//! rotation vector (unit axis times angle, radians). Sources: python-urx `set_tcp` (metres,
//! jkur/python-urx README), Basler/Roboception rc_cube "pose format UR" (axis-angle); see
//! protocol/export.md.

use super::rotation::rotation_vector;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let r = rotation_vector(&tool.r);
    let t = tool.p_mm / 1000.0;
    let mut out = comment_block("#", &input.notes(ExportFormat::Ur));
    out.push_str(&format!(
        "set_tcp(p[{:.9}, {:.9}, {:.9}, {:.12}, {:.12}, {:.12}])\n",
        t.x, t.y, t.z, r.x, r.y, r.z
    ));
    out
}

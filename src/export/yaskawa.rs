//! Yaskawa Motoman tool file coordinates: X, Y, Z (mm), Rx, Ry, Rz (degrees),
//! `R = Rz(Rz) · Ry(Ry) · Rx(Rx)`, as entered on the pendant's TOOL screen. Source:
//! Basler/Roboception rc_cube "pose format YASKAWA"; see protocol/export.md.

use super::rotation::ZyxAngles;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let (rz, ry, rx) = ZyxAngles::from_matrix(&tool.r).degrees();
    let t = tool.p_mm;
    let mut out = comment_block("'", &input.notes(ExportFormat::Yaskawa));
    out.push_str(&format!(
        "' ROBOT > TOOL > tool {}: weight, centroid and inertia are not part of the calibration\n",
        input.target.tool_number
    ));
    out.push_str(&format!(
        "X {:.6} Y {:.6} Z {:.6} Rx {rx:.9} Ry {ry:.9} Rz {rz:.9}\n",
        t.x, t.y, t.z
    ));
    out
}

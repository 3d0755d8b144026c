//! ABB RAPID `tooldata`: `[robhold, [[x, y, z], [q1, q2, q3, q4]], [mass, [cx, cy, cz], [aom],
//! ix, iy, iz]]`, mm and kg, the quaternion with the scalar first (`q1 = w`).
//! Source: ABB's RAPID reference (tooldata), as summarised in Basler/Roboception's
//! rc_cube "pose format ABB"; see protocol/export.md.

use super::rotation::quaternion_wxyz;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let [w, x, y, z] = quaternion_wxyz(&tool.r);
    let p = tool.p_mm;
    // The load's centre of gravity in the wrist frame: taken at the sensor's origin.
    let cog = input.t_flange_sensor;
    let mut out = comment_block("!", &input.notes(ExportFormat::Rapid));
    out.push_str(&format!(
        "! load: {} kg at the sensor origin, principal axes along the wrist, inertia 0: replace with the sensor's datasheet\n",
        input.target.tool_mass_kg
    ));
    out.push_str(&format!(
        "PERS tooldata {} := [TRUE,[[{:.6},{:.6},{:.6}],[{:.12},{:.12},{:.12},{:.12}]],[{},[{:.3},{:.3},{:.3}],[1,0,0,0],0,0,0]];\n",
        input.target.tool_name, p.x, p.y, p.z, w, x, y, z, input.target.tool_mass_kg, cog.x, cog.y, cog.z
    ));
    out
}

//! Fanuc UTOOL, as typed into the tool frame's Direct Entry screen: X, Y, Z (mm), W, P, R
//! (degrees), `R = Rz(R) · Ry(P) · Rx(W)` (fixed axes x, y, z).
//! Source: Basler/Roboception rc_cube "pose format FANUC"; see protocol/export.md.

use super::rotation::ZyxAngles;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let (r, p, w) = ZyxAngles::from_matrix(&tool.r).degrees();
    let t = tool.p_mm;
    let mut out = comment_block("!", &input.notes(ExportFormat::Fanuc));
    out.push_str(&format!(
        "! MENU > SETUP > Frames > Tool Frame > UTOOL {} > Direct Entry\n",
        input.target.tool_number
    ));
    for (name, value) in [
        ("X", format!("{:.6}", t.x)),
        ("Y", format!("{:.6}", t.y)),
        ("Z", format!("{:.6}", t.z)),
        ("W", format!("{w:.9}")),
        ("P", format!("{p:.9}")),
        ("R", format!("{r:.9}")),
    ] {
        out.push_str(&format!("{name}: {value}\n"));
    }
    out
}

//! KUKA KRL tool frame, the line of `$config.dat` (`DECL FRAME TOOL_DATA[16]`):
//! `TOOL_DATA[n]={X ..,Y ..,Z ..,A ..,B ..,C ..}`, mm and degrees, `R = Rz(A) · Ry(B) · Rx(C)`
//! (intrinsic Z-Y'-X''). Source: Basler/Roboception rc_cube "pose format KUKA"; see
//! protocol/export.md.

use super::rotation::ZyxAngles;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let (a, b, c) = ZyxAngles::from_matrix(&tool.r).degrees();
    let t = tool.p_mm;
    let mut out = comment_block(";", &input.notes(ExportFormat::Kuka));
    out.push_str(&format!(
        "TOOL_DATA[{}]={{X {:.6},Y {:.6},Z {:.6},A {a:.9},B {b:.9},C {c:.9}}}\n",
        input.target.tool_number, t.x, t.y, t.z
    ));
    out
}

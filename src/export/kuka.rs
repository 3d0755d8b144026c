//! KUKA KRL tool frame: the lines of `KRC:\R1\System\$config.dat` that hold tool `n`
//! (`DECL FRAME TOOL_DATA[16]`, `DECL CHAR TOOL_NAME[16,24]`):
//! `TOOL_DATA[n]={X ..,Y ..,Z ..,A ..,B ..,C ..}` and `TOOL_NAME[n,]="..."`.
//!
//! Units and angles: mm and degrees; KUKA's A, B, C turn about Z, then the new Y', then the
//! new X'' (intrinsic Z-Y'-X''), which is the matrix `R = Rz(A) · Ry(B) · Rx(C)` on column
//! vectors: the project's pose convention `Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx)` with
//! `A = rz`, `B = ry`, `C = rx` (of the tool frame `t_flange_tool`). Sources: Basler/
//! Roboception rc_cube "Pose format KUKA"; public `$config.dat` files for the declarations
//! and the line syntax. Where the calibration also identified kinematic parameters, the
//! header says that every `BASE_DATA[n]` measured with the robot carries the old error. See
//! protocol/export.md.

use super::rotation::ZyxAngles;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

/// `TOOL_NAME` is `CHAR [24]` in `$config.dat`.
const TOOL_NAME_CHARS: usize = 24;

pub(super) fn render(input: &ExportInput, tool: &ToolFrame) -> String {
    let (a, b, c) = ZyxAngles::from_matrix(&tool.r).degrees();
    let t = tool.p_mm;
    let n = input.target.tool_number;
    let mut notes = input.notes(ExportFormat::Kuka);
    notes.push(
        "KUKA: A about Z, B about Y', C about X'' (R = Rz(A)·Ry(B)·Rx(C)): A = rz, B = ry, C = rx of the tool frame; X, Y, Z mm in the controller's FLANGE frame"
            .into(),
    );
    if !input.kinematic_changes.is_empty() {
        notes.push(
            "BASE_DATA: every base measured with this robot (BASE_DATA[n], 3-point or indirect method) carries the old kinematic error: measure them again once the corrections above are in the controller"
                .into(),
        );
    }
    notes.push(format!(
        "paste into KRC:\\R1\\System\\$config.dat over tool {n}'s lines (below DECL FRAME TOOL_DATA[16] and DECL CHAR TOOL_NAME[16,24]); a program selects it with $TOOL=TOOL_DATA[{n}]"
    ));
    let mut out = comment_block(";", &notes);
    out.push_str(&format!(
        "TOOL_DATA[{n}]={{X {:.6},Y {:.6},Z {:.6},A {a:.9},B {b:.9},C {c:.9}}}\n",
        t.x, t.y, t.z
    ));
    out.push_str(&format!(
        "TOOL_NAME[{n},]=\"{}\"\n",
        tool_name(&input.provenance.source)
    ));
    out
}

/// `scpcal <calibration id>`, in the characters a KRL string takes safely, cut to 24.
fn tool_name(source: &str) -> String {
    format!("scpcal {source}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, ' ' | '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .take(TOOL_NAME_CHARS)
        .collect()
}

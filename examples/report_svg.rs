//! Draws a stored solve report (`scpcal solve --json`, a campaign's `result.json`) as the SVG
//! report, with the identified SCP, its std and the verdict against the default `[acceptance]`
//! criteria written in the picture. This is how `docs/report.png` is made (README, "Reports").
//!
//! ```sh
//! cargo run --release --example report_svg -- result.json report.svg
//! ```

use scpcal::report::solve_figure::from_solve_report;
use scpcal::report::svg::render_annotated;
use scpcal::report::verdict::AcceptanceCriteria;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output] = args.as_slice() else {
        eprintln!("usage: report_svg RESULT.json OUT.svg");
        return ExitCode::from(64);
    };
    let report: serde_json::Value = match std::fs::read(input)
        .map_err(|e| e.to_string())
        .and_then(|b| serde_json::from_slice(&b).map_err(|e| e.to_string()))
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("report_svg: {input}: {e}");
            return ExitCode::from(65);
        }
    };
    let (figure, notes) = from_solve_report(&report, &AcceptanceCriteria::default());
    if let Err(e) = std::fs::write(output, render_annotated(&figure, &notes)) {
        eprintln!("report_svg: {output}: {e}");
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}

//! The campaign's identification: the same computation as `scpcal solve` on the campaign's
//! dataset file, so any result the daemon shows can be replayed offline from that file.

use super::config::{Method as ConfigMethod, Settings};
use crate::cli::report::Method;
use crate::cli::solve::{solve, SolveArgs};
use std::path::Path;

/// A finished identification: the JSON result (stored as `result.json`, with `sensor` in the
/// `trans-rz-ry-rx` convention), the human report, and a one-line summary for events.
#[derive(Debug, Clone)]
pub struct IdentifyOutput {
    pub result: serde_json::Value,
    pub report: String,
    pub summary: String,
}

/// Identifies from the dataset at `dataset` with the configured estimator and parameters.
pub fn identify(settings: &Settings, dataset: &Path) -> Result<IdentifyOutput, String> {
    let args = SolveArgs {
        dataset: dataset.to_path_buf(),
        method: match settings.method {
            ConfigMethod::Seed => Method::Seed,
            ConfigMethod::Ml => Method::Ml,
        },
        params: Some(
            settings
                .params
                .iter()
                .map(|p| p.to_string().replace("sensor.", ""))
                .collect(),
        ),
        json: true,
        report: None,
        robust: None,
        estimate_jig: false,
    };
    let report = solve(&args).map_err(|e| e.to_string())?;
    let result = serde_json::to_value(&report).map_err(|e| e.to_string())?;
    let s = &report.sensor;
    let summary = format!(
        "sensor x {:.3} y {:.3} z {:.3} mm, rx {:.4} ry {:.4} rz {:.4} deg",
        s.x, s.y, s.z, s.rx, s.ry, s.rz
    );
    Ok(IdentifyOutput {
        result,
        report: report.to_text(),
        summary,
    })
}

//! The picture of a stored solve report: the [`Figure`] and [`Annotations`] of a
//! `scpcal solve --json` object (`protocol/solve-report.md`, a campaign's `result.json`), with
//! the verdict against the given criteria. Missing parts give empty panels, which say so.

use super::svg::{Annotations, Figure, FigurePlacement, FigureSample};
use super::verdict::{figures_from_report, judge, AcceptanceCriteria};
use crate::core::pose::Pose6;
use serde_json::Value;

/// The per-string keys of `sample_residuals[].per_string_mm`, in the figure's order.
const STRINGS: [&str; 5] = ["A", "Bp", "B", "Cp", "C"];

fn f(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64).filter(|x| x.is_finite())
}

fn pose(v: Option<&Value>) -> Option<Pose6> {
    let v = v?;
    Some(Pose6 {
        x: f(v.get("x"))?,
        y: f(v.get("y"))?,
        z: f(v.get("z"))?,
        rx: f(v.get("rx"))?,
        ry: f(v.get("ry"))?,
        rz: f(v.get("rz"))?,
    })
}

fn deviations(report: &Value, which: &str) -> Vec<(String, String, f64)> {
    let mut out = Vec::new();
    let placements = report
        .get("evaluation")
        .and_then(|e| e.get(which))
        .and_then(|e| e.get("placements"))
        .and_then(Value::as_array);
    for p in placements.into_iter().flatten() {
        let name = p.get("name").and_then(Value::as_str).unwrap_or("?");
        for s in p
            .get("samples")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            if let (Some(id), Some(d)) = (
                s.get("id").and_then(Value::as_str),
                f(s.get("distance_deviation_mm")),
            ) {
                out.push((name.to_string(), id.to_string(), d));
            }
        }
    }
    out
}

fn residual(report: &Value, id: &str) -> Option<[f64; 5]> {
    let r = report
        .get("sample_residuals")?
        .as_array()?
        .iter()
        .find(|r| r.get("id").and_then(Value::as_str) == Some(id))?;
    let per = r.get("per_string_mm")?;
    let mut out = [0.0; 5];
    for (slot, key) in out.iter_mut().zip(STRINGS) {
        let yz = per.get(key)?.as_array()?;
        let (y, z) = (f(yz.first())?, f(yz.get(1))?);
        *slot = y.hypot(z);
    }
    Some(out)
}

fn singular_values(report: &Value, which: &str) -> Vec<f64> {
    report
        .get("conditioning")
        .and_then(|c| c.get(which))
        .and_then(|c| c.get("singular_values"))
        .and_then(Value::as_array)
        .map(|v| v.iter().filter_map(|x| f(Some(x))).collect())
        .unwrap_or_default()
}

/// The figure, the SCP with its std and the verdict of one solve report.
pub fn from_solve_report(report: &Value, criteria: &AcceptanceCriteria) -> (Figure, Annotations) {
    let method = report
        .get("method")
        .and_then(Value::as_str)
        .unwrap_or("unknown");
    let before = deviations(report, "before");
    let after = deviations(report, "after");
    let mut placements: Vec<FigurePlacement> = Vec::new();
    for (name, id, d) in &before {
        let sample = FigureSample {
            id: id.clone(),
            deviation_before_mm: Some(*d),
            deviation_after_mm: after.iter().find(|a| &a.1 == id).map(|a| a.2),
            residual_per_string_mm: residual(report, id),
        };
        match placements.iter_mut().find(|p| &p.name == name) {
            Some(p) => p.samples.push(sample),
            None => placements.push(FigurePlacement {
                name: name.clone(),
                samples: vec![sample],
            }),
        }
    }
    let figure = Figure {
        title: format!(
            "scpcal solve {} (method {method})",
            report
                .get("dataset")
                .and_then(Value::as_str)
                .unwrap_or("(dataset)")
        ),
        placements,
        sensor_sigma_mm: f(report.get("noise").and_then(|n| n.get("sensor_sigma_mm"))),
        singular_values_before: singular_values(report, "before"),
        singular_values_after: singular_values(report, "after"),
        before_label: "nominal robot and SCP".into(),
        after_label: format!("identified ({method})"),
    };
    let verdict = judge(&figures_from_report(report), criteria);
    let notes = Annotations {
        scp: pose(report.get("sensor")),
        scp_std: pose(report.get("sensor_std")),
        verdict_pass: Some(verdict.passed()),
        verdict_reasons: verdict.reasons,
    };
    (figure, notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_becomes_a_figure_with_its_scp_and_verdict() {
        let report = serde_json::json!({
            "dataset": "cell.json", "method": "ml",
            "sensor": { "x": 1.0, "y": 2.0, "z": 3.0, "rx": 0.1, "ry": 0.2, "rz": 0.3 },
            "sensor_std": { "x": 0.1, "y": 0.1, "z": 0.1, "rx": 0.01, "ry": 0.01, "rz": 0.01 },
            "samples_used": 2,
            "evaluation": {
                "before": { "placements": [ { "name": "A", "samples": [
                    { "id": "A-01", "distance_deviation_mm": 1.5 },
                    { "id": "A-02", "distance_deviation_mm": -1.5 } ] } ] },
                "after": { "placements": [ { "name": "A", "samples": [
                    { "id": "A-01", "distance_deviation_mm": 0.05 } ] } ] }
            },
            "sample_residuals": [ { "id": "A-01", "per_string_mm": {
                "A": [0.03, 0.04], "Bp": [0.0, 0.1], "B": [0.0, 0.0], "Cp": [0.0, 0.0], "C": [0.0, 0.0] } } ],
            "conditioning": { "before": { "singular_values": [3.0, 1.0] }, "after": { "singular_values": [3.0] } }
        });
        let (fig, notes) = from_solve_report(&report, &AcceptanceCriteria::default());
        assert_eq!(fig.placements.len(), 1);
        let s = &fig.placements[0].samples;
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].deviation_after_mm, Some(0.05));
        assert_eq!(s[1].deviation_after_mm, None);
        let r = s[0].residual_per_string_mm.unwrap();
        assert!((r[0] - 0.05).abs() < 1e-12 && (r[1] - 0.1).abs() < 1e-12);
        assert_eq!(fig.singular_values_after, vec![3.0]);
        assert_eq!(notes.scp.unwrap().z, 3.0);
        // Two samples from one placement: the verdict fails and says why.
        assert_eq!(notes.verdict_pass, Some(false));
        assert!(notes
            .verdict_reasons
            .iter()
            .any(|r| r.contains("only 2 samples")));
        // Nonsense gives an empty figure, not a panic.
        let (fig, notes) =
            from_solve_report(&serde_json::json!([1, 2]), &AcceptanceCriteria::default());
        assert!(fig.placements.is_empty() && notes.scp.is_none());
    }
}

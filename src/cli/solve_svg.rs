//! The picture of `scpcal solve --report FILE.svg`: Fig. 5 before/after for every method, plus
//! residuals per string and the singular value spectrum for the ML estimator.

use crate::core::identify::ml::MlSolution;
use crate::report::svg::{self, Figure, FigurePlacement, FigureSample};
use crate::solve::{Solution, SolveReport};
use std::path::Path;

/// The figure of a report (any method) plus, for ML, its residuals and spectrum. Samples are
/// those of the fit (ML) or of the evaluation (seed); a sample without a five-point pose has
/// no Fig. 5 point.
pub fn figure(report: &SolveReport, sol: Option<&MlSolution>) -> Figure {
    let before = &report.evaluation.before;
    let after = &report.evaluation.after;
    let deviation = |e: &crate::core::identify::evaluation::Evaluation, id: &str| {
        e.placements
            .iter()
            .flat_map(|p| p.samples.iter())
            .find(|s| s.id == id)
            .map(|s| s.distance_deviation_mm)
    };
    let placements: Vec<FigurePlacement> = match sol {
        Some(sol) => sol
            .placements
            .iter()
            .enumerate()
            .filter_map(|(p, name)| {
                let samples: Vec<FigureSample> = sol
                    .residuals
                    .iter()
                    .filter(|r| r.placement == p)
                    .map(|r| FigureSample {
                        id: r.sample.clone(),
                        deviation_before_mm: deviation(before, &r.sample),
                        deviation_after_mm: deviation(after, &r.sample),
                        residual_per_string_mm: Some(std::array::from_fn(|k| {
                            r.per_string_mm[k].norm()
                        })),
                    })
                    .collect();
                (!samples.is_empty()).then(|| FigurePlacement {
                    name: name.clone(),
                    samples,
                })
            })
            .collect(),
        None => before
            .placements
            .iter()
            .map(|b| FigurePlacement {
                name: b.name.clone(),
                samples: b
                    .samples
                    .iter()
                    .map(|sb| FigureSample {
                        id: sb.id.clone(),
                        deviation_before_mm: Some(sb.distance_deviation_mm),
                        deviation_after_mm: deviation(after, &sb.id),
                        residual_per_string_mm: None,
                    })
                    .collect(),
            })
            .collect(),
    };
    let (sv_before, sv_after) = report
        .ml
        .as_ref()
        .map(|m| {
            (
                m.conditioning.before.singular_values.clone(),
                m.conditioning.after.singular_values.clone(),
            )
        })
        .unwrap_or_default();
    Figure {
        title: format!(
            "scpcal solve {} (method {})",
            report.dataset,
            report.method.name()
        ),
        placements,
        sensor_sigma_mm: report.ml.as_ref().map(|m| m.noise.sensor_sigma_mm),
        singular_values_before: sv_before,
        singular_values_after: sv_after,
        before_label: "nominal robot and SCP".into(),
        after_label: format!("identified ({})", report.method.name()),
    }
}

/// Draws a solution into `file`.
pub fn write_svg(file: &Path, solution: &Solution) -> std::io::Result<()> {
    std::fs::write(
        file,
        svg::render(&figure(&solution.report, solution.ml.as_ref())),
    )
}

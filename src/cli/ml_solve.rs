//! `scpcal solve --method ml` (the default): the maximum-likelihood identification with its
//! identifiability analysis, uncertainty and validation, and the `--report FILE.svg` picture.
//!
//! Which samples take part: the ML fit works on the raw points and needs no per-sample jig
//! pose, so a profile that `core::five_point` refuses only because it is ambiguous (two sign
//! hypotheses fit about equally) or a hair short of the jig side (noise on a near-level view)
//! is still good data for it. A profile that no jig could produce (points off the strings,
//! faces that disagree, far too short) is left out and named, as for the seed estimator. The
//! seed's Fig. 5 needs a pose per sample and is drawn for the samples that have one.

use super::report::{BeforeAfter, Method, SkippedSample, SolveReport, SolverReport};
use super::solve::{SolveArgs, SolveError};
use crate::core::data::CalibrationData;
use crate::core::five_point::{
    jig_pose_from_five_points, FivePointError, FivePointTolerances, Labelling,
};
use crate::core::identify::evaluation::evaluate;
use crate::core::identify::ml::{self, MlOptions, MlSolution, NoiseModel, RobustLoss, Unknown};
use crate::core::identify::validation::leave_one_placement_out;
use crate::core::identify::ParamId;
use crate::core::pose::{Iso3, Pose6, POSE_CONVENTION};
use crate::format::dataset::Dataset;
use crate::report::ml::MlSection;
use crate::report::svg::{self, Figure, FigurePlacement, FigureSample};
use std::path::Path;

/// How much shorter than the jig side a face may look and still be used by the ML fit, mm.
/// Noise makes near-level views fall short by hundredths; a wrong profile by millimetres.
const ML_MAX_SHORTFALL_MM: f64 = 1.0;

/// Parses `--robust`: `none`, `huber:K` or `cauchy:K` (K in units of a sample's RMS whitened
/// residual).
pub fn parse_robust(s: &str) -> Result<RobustLoss, String> {
    let bad = || format!("`{s}`: expected none, huber:K or cauchy:K with K > 0");
    if s == "none" {
        return Ok(RobustLoss::None);
    }
    let (kind, k) = s.split_once(':').ok_or_else(bad)?;
    let k: f64 = k.parse().map_err(|_| bad())?;
    if !(k.is_finite() && k > 0.0) {
        return Err(bad());
    }
    match kind {
        "huber" => Ok(RobustLoss::Huber { k }),
        "cauchy" => Ok(RobustLoss::Cauchy { k }),
        _ => Err(bad()),
    }
}

/// Whether a five-point refusal still leaves the sample usable by the ML fit.
fn ml_can_use(e: &FivePointError) -> bool {
    match e {
        FivePointError::Ambiguous { .. }
        | FivePointError::AmbiguousFit { .. }
        | FivePointError::NotConverged { .. } => true,
        FivePointError::TooShort { l, a, .. } => *l >= a - ML_MAX_SHORTFALL_MM,
        _ => false,
    }
}

/// The samples of the fit, the subset with a five-point pose (for Fig. 5) and the skipped ones.
struct Selection {
    fit: CalibrationData,
    with_pose: CalibrationData,
    poses: Vec<Iso3>,
    skipped: Vec<SkippedSample>,
}

fn select(data: &CalibrationData) -> Selection {
    let mut fit = data.clone();
    fit.samples.clear();
    let mut with_pose = fit.clone();
    let mut poses = Vec::new();
    let mut skipped = Vec::new();
    for s in &data.samples {
        let r = jig_pose_from_five_points(
            &data.jig,
            &s.points,
            Labelling::Known,
            &FivePointTolerances::default(),
        );
        match r {
            Ok(e) => {
                fit.samples.push(s.clone());
                with_pose.samples.push(s.clone());
                poses.push(e.t_sensor_jig);
            }
            Err(e) if ml_can_use(&e) => fit.samples.push(s.clone()),
            Err(e) => {
                let placement = data
                    .placements
                    .get(s.placement)
                    .cloned()
                    .unwrap_or_default();
                let reason = e.to_string();
                tracing::warn!(sample = %s.id, %placement, %reason, "sample skipped");
                skipped.push(SkippedSample {
                    id: s.id.clone(),
                    placement,
                    reason,
                });
            }
        }
    }
    Selection {
        fit,
        with_pose,
        poses,
        skipped,
    }
}

/// The ML options of a command line and a dataset: noise figures from the dataset when it
/// states them, the defaults otherwise.
pub fn options(
    args: &SolveArgs,
    dataset: &Dataset,
    params: Vec<ParamId>,
) -> Result<MlOptions, SolveError> {
    let mut opts = MlOptions {
        params,
        estimate_jig_geometry: args.estimate_jig,
        ..MlOptions::default()
    };
    if let Some(n) = &dataset.extras.noise {
        opts.noise = NoiseModel {
            sensor_sigma_mm: n.sensor_sigma_mm,
            joint_sigma_rad: n.joint_sigma_deg.to_radians(),
        };
    }
    if let Some(r) = &args.robust {
        opts.robust = parse_robust(r).map_err(SolveError::Robust)?;
    }
    Ok(opts)
}

/// Sum of squared measured-minus-predicted coordinates at a state, mm².
fn cost_mm2(data: &CalibrationData, state: &ml::MlState) -> f64 {
    ml::sample_residuals_mm(data, state)
        .map(|r| {
            r.iter()
                .flat_map(|s| s.iter())
                .map(|v| v.norm_squared())
                .sum()
        })
        .unwrap_or(f64::NAN)
}

/// The whole `--method ml` computation.
pub fn solve_ml(
    args: &SolveArgs,
    dataset: &Dataset,
    params: Vec<ParamId>,
) -> Result<SolveReport, SolveError> {
    let path = &args.dataset;
    let data = &dataset.data;
    let opts = options(args, dataset, params)?;
    let sel = select(data);
    if sel.fit.samples.is_empty() {
        return Err(SolveError::NoUsableSamples {
            path: path.clone(),
            skipped: sel.skipped.len(),
        });
    }
    let ml_err = |source| SolveError::Ml {
        path: path.clone(),
        source,
    };
    let sol = ml::solve(&sel.fit, &opts).map_err(ml_err)?;
    let lopo = leave_one_placement_out(&sel.fit, &opts, &sol);
    let evaluation = fig5(&sel, &sol).map_err(|source| SolveError::Evaluation {
        path: path.clone(),
        source,
    })?;
    let section = MlSection::new(&sol, &opts.noise, &lopo);
    let report = SolveReport::from_ml(
        path.display().to_string(),
        &sel.fit,
        data.samples.len(),
        sel.skipped,
        &sol,
        evaluation,
        section,
    );
    if let Some(file) = &args.report {
        write_svg(file, &report, &sol)?;
    }
    Ok(report)
}

fn fig5(
    sel: &Selection,
    sol: &MlSolution,
) -> Result<BeforeAfter, crate::core::identify::evaluation::EvaluationError> {
    let d = &sel.with_pose;
    let before = evaluate(d, &d.robot_nominal, &d.t_flange_sensor_nominal, &sel.poses)?;
    let after = evaluate(d, &sol.state.robot, &sol.state.t_flange_sensor, &sel.poses)?;
    Ok(BeforeAfter { before, after })
}

impl SolveReport {
    /// The report of an ML solve on `data` (the samples of the fit).
    pub fn from_ml(
        dataset: String,
        data: &CalibrationData,
        samples_total: usize,
        skipped_samples: Vec<SkippedSample>,
        sol: &MlSolution,
        evaluation: BeforeAfter,
        ml: MlSection,
    ) -> Self {
        let parameters = sol
            .estimates
            .iter()
            .filter(|e| matches!(e.unknown, Unknown::Param(_)))
            .map(|e| {
                let (nominal, identified, _) = e.edge();
                super::report::ParameterReport {
                    name: e.name.clone(),
                    unit: if e.unknown.is_angle() { "deg" } else { "mm" },
                    nominal,
                    identified,
                    change: identified - nominal,
                }
            })
            .collect();
        let residuals = super::report::residuals_of(&evaluation.after);
        SolveReport {
            dataset,
            method: Method::Ml,
            pose_convention: POSE_CONVENTION,
            sensor: Pose6::from_params(&sol.state.t_flange_sensor),
            sensor_nominal: Pose6::from_params(&sol.start.t_flange_sensor),
            parameters,
            samples_total,
            samples_used: data.samples.len(),
            skipped_samples,
            solver: SolverReport {
                iterations: sol.solver.iterations,
                converged: true,
                stop: "LM step below tolerance".into(),
                initial_cost_mm2: cost_mm2(data, &sol.start),
                final_cost_mm2: cost_mm2(data, &sol.state),
                cost_history_mm2: Vec::new(),
                equations: data.samples.len() * ml::ROWS_PER_SAMPLE,
            },
            evaluation,
            residuals,
            ml: Some(ml),
        }
    }
}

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

fn write_svg(file: &Path, report: &SolveReport, sol: &MlSolution) -> Result<(), SolveError> {
    let svg = svg::render(&figure(report, Some(sol)));
    std::fs::write(file, svg).map_err(|source| SolveError::Report {
        path: file.to_path_buf(),
        source,
    })
}

/// The picture of a seed solve (Fig. 5 only: the seed has no residual model or spectrum).
pub fn write_seed_svg(file: &Path, report: &SolveReport) -> Result<(), SolveError> {
    let svg = svg::render(&figure(report, None));
    std::fs::write(file, svg).map_err(|source| SolveError::Report {
        path: file.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_option_parses() {
        assert_eq!(parse_robust("none"), Ok(RobustLoss::None));
        assert_eq!(parse_robust("huber:1.5"), Ok(RobustLoss::Huber { k: 1.5 }));
        assert_eq!(parse_robust("cauchy:2"), Ok(RobustLoss::Cauchy { k: 2.0 }));
        for bad in [
            "huber",
            "huber:0",
            "huber:-1",
            "cauchy:x",
            "tukey:2",
            "huber:inf",
        ] {
            assert!(parse_robust(bad).is_err(), "{bad}");
        }
    }
}

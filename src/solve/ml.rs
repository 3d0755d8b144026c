//! The maximum-likelihood path: the fit with its identifiability analysis, uncertainty and
//! leave-one-placement-out validation, and its report.

use super::kinematics;
use super::report::{
    BeforeAfter, IdentifiedParameter, Method, ParameterReport, ResultSummary, SolveReport,
    SolverReport,
};
use super::select::Selection;
use super::{Solution, SolveError, SolveOptions};
use crate::core::data::CalibrationData;
use crate::core::identify::evaluation::{evaluate, EvaluationError};
use crate::core::identify::ml::{self, MlOptions, MlSolution, NoiseModel, Unknown};
use crate::core::identify::validation::leave_one_placement_out;
use crate::core::identify::ParamId;
use crate::core::pose::{Pose6, POSE_CONVENTION};
use crate::format::dataset::Dataset;
use crate::report::ml::MlSection;

/// The ML options of a solve: noise figures from the options, else from the dataset when it
/// states them, else the defaults.
fn options(dataset: &Dataset, opts: &SolveOptions) -> MlOptions {
    let stated = dataset.extras.noise.as_ref().map(|n| NoiseModel {
        sensor_sigma_mm: n.sensor_sigma_mm,
        joint_sigma_rad: n.joint_sigma_deg.to_radians(),
    });
    MlOptions {
        params: opts.params.clone(),
        estimate_jig_geometry: opts.estimate_jig,
        robust: opts.robust,
        noise: opts.noise.or(stated).unwrap_or_default(),
        priors: opts
            .priors
            .clone()
            .or_else(|| dataset.extras.priors.clone()),
        ..MlOptions::default()
    }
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

pub(super) fn solve(
    dataset: &Dataset,
    sel: Selection,
    opts: &SolveOptions,
) -> Result<Solution, SolveError> {
    let mut ml_opts = options(dataset, opts);
    if sel.fit.samples.is_empty() {
        return Err(SolveError::NoUsableSamples {
            skipped: sel.skipped.len(),
        });
    }
    let selection = kinematics::resolve(&sel.fit, opts.kinematics, &mut ml_opts)?;
    let sol = ml::solve(&sel.fit, &ml_opts)?;
    let lopo = leave_one_placement_out(&sel.fit, &ml_opts, &sol);
    let evaluation = fig5(&sel, &sol)?;
    let section = MlSection::new(&sol, &ml_opts.noise, &lopo);
    let mut report = report(
        opts.dataset_label.clone(),
        &sel.fit,
        dataset.data.samples.len(),
        sel.skipped,
        &sol,
        evaluation,
        section,
    );
    report.priors = kinematics::prior_ratios(&sol);
    report.kinematics_selection = selection;
    Ok(Solution {
        report,
        ml: Some(sol),
    })
}

/// Fig. 5 on the samples that have a five-point pose.
fn fig5(sel: &Selection, sol: &MlSolution) -> Result<BeforeAfter, EvaluationError> {
    let d = &sel.with_pose;
    let poses: Vec<_> = sel.poses.iter().map(|p| p.t_sensor_jig).collect();
    let before = evaluate(d, &d.robot_nominal, &d.t_flange_sensor_nominal, &poses)?;
    let after = evaluate(d, &sol.state.robot, &sol.state.t_flange_sensor, &poses)?;
    Ok(BeforeAfter { before, after })
}

/// The report of an ML solve on `data` (the samples of the fit).
fn report(
    dataset: String,
    data: &CalibrationData,
    samples_total: usize,
    skipped_samples: Vec<super::report::SkippedSample>,
    sol: &MlSolution,
    evaluation: BeforeAfter,
    ml: MlSection,
) -> SolveReport {
    let unit = |u: &Unknown| if u.is_angle() { "deg" } else { "mm" };
    let parameters = sol
        .estimates
        .iter()
        .filter(|e| matches!(e.unknown, Unknown::Param(_)))
        .map(|e| {
            let (nominal, identified, _) = e.edge();
            ParameterReport {
                name: e.name.clone(),
                unit: unit(&e.unknown).into(),
                nominal,
                identified,
                change: identified - nominal,
            }
        })
        .collect();
    let robot = sol
        .estimates
        .iter()
        .filter(|e| matches!(e.unknown, Unknown::Param(ParamId::Kin(_))))
        .map(|e| {
            let (nominal, value, std) = e.edge();
            IdentifiedParameter {
                name: e.name.clone(),
                unit: unit(&e.unknown).into(),
                nominal,
                value,
                std: Some(std),
            }
        })
        .collect();
    let residuals = super::report::residuals_of(&evaluation.after);
    let summary = ResultSummary::new(data.samples.len(), samples_total, &evaluation, Some(&ml));
    SolveReport {
        dataset,
        method: Method::Ml,
        pose_convention: POSE_CONVENTION.into(),
        sensor: Pose6::from_params(&sol.state.t_flange_sensor),
        sensor_nominal: Pose6::from_params(&sol.start.t_flange_sensor),
        parameters,
        robot,
        summary,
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
        priors: Vec::new(),
        kinematics_selection: None,
        ml: Some(ml),
        verdict: None,
    }
}

//! Which kinematic parameters to identify, chosen by the point error each model is predicted
//! to leave, with the priors' scale and the noise's scale estimated from the data.
//!
//! Why not held-out placements ([`crate::core::identify::selection`]): with three placements
//! the leave-one-placement-out error rests on three folds and chose SCP only on cells where
//! MAP with every DH parameter was several times better (issue 26). The prediction here uses
//! every sample at once and no refit per fold.
//!
//! How:
//! 1. MAP with the largest candidate (every kinematic parameter of the candidates) at the
//!    stated priors and noise: the linearisation point, and the estimate `δ̂` (estimate minus
//!    prior mean) of every parameter with a prior.
//! 2. Empirical Bayes (MacKay's evidence fixed point, on the linearised problem): the scale `s`
//!    of the kinematic priors that maximises the Laplace evidence, from
//!    `α = γ / Σ δᵢ²/σᵢ²` with `γ = Σ (1 − α Cov_ii/σᵢ²)` the number of kinematic directions
//!    the data determine, `s = α^-1/2`; the noise variance scale `v` is the fit's variance
//!    factor. `s ≈ 1`: the arm is off nominal as much as the priors say; `s ≪ 1`: the data show
//!    no kinematic error beyond what noise explains.
//! 3. For every candidate, the point error over the campaign's own poses (the dataset's joint
//!    readings, the sheet's mean crossing points) after the best rigid alignment, predicted by
//!    [`PointErrorModel::predicted_rms_mm_given`] with the true spread `{s, v}`: the estimate's
//!    own spread, the prior's pull, and what held parameters do.
//! 4. The smallest prediction wins; a kinematic model must beat SCP only by
//!    `min_relative_gain` (SCP only wins ties: fewer parameters to explain).
//!
//! Units: mm for every figure out; radians inside.

use super::point_error::{ModelSpec, PointErrorError, PointErrorModel, TrueSpread, Workspace};
use crate::core::data::CalibrationData;
use crate::core::identify::ml::{self, MlError, MlOptions, MlSolution, Unknown};
use crate::core::identify::ParamId;
use crate::core::robot::KinParam;
use nalgebra::{DMatrix, DVector};

/// How much better (relative) a kinematic model's predicted point error must be than SCP
/// only's to be chosen.
pub const DEFAULT_PREDICTED_GAIN: f64 = 0.05;

/// The kinematic prior scale is searched within `[1/MAX_SCALE, MAX_SCALE]`.
const MAX_SCALE: f64 = 20.0;

/// One candidate and its predicted point error.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedScore {
    pub name: String,
    pub kinematics: Vec<KinParam>,
    /// Predicted RMS point error over the campaign's poses after rigid alignment, mm.
    pub predicted_mm: Option<f64>,
    /// This cell's estimated point error of the model, mm ([`cell_risks_mm`]): what the
    /// data say about how far its estimate is from the largest model's, less the noise in
    /// that distance, plus the model's own spread.
    pub cell_risk_mm: Option<f64>,
    pub error: Option<String>,
}

/// What the data say about the stated priors and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmpiricalSpread {
    /// The kinematic priors' scale that maximises the evidence (1: as stated).
    pub kin_prior_scale: f64,
    /// The noise variance over the stated (the MAP fit's variance factor).
    pub noise_variance_scale: f64,
    /// How many kinematic directions the data determine (`γ`, 0 to the count of parameters).
    pub determined_kin_directions: f64,
    /// Kinematic parameters with a prior in the largest model.
    pub kin_params: usize,
}

/// The outcome of [`choose_by_predicted_error`].
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedChoice {
    /// SCP only first, then the candidates in their order.
    pub scores: Vec<PredictedScore>,
    pub chosen: usize,
    pub spread: EmpiricalSpread,
}

impl PredictedChoice {
    pub fn chosen(&self) -> &PredictedScore {
        &self.scores[self.chosen]
    }
}

/// Why no choice could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChoiceError {
    #[error(transparent)]
    Ml(#[from] MlError),
    #[error("the point-error prediction: {0}")]
    Prediction(#[from] PointErrorError),
    #[error("the choice by predicted point error needs priors on the kinematic parameters")]
    NoPriors,
}

/// Chooses among SCP only (the SCP components of `base.params`) and each candidate (those plus
/// its kinematic parameters, `base`'s priors), see the module header. Also returns the MAP
/// solution of the largest model (the union of the candidates), which step 1 computed.
pub fn choose_by_predicted_error(
    data: &CalibrationData,
    base: &MlOptions,
    candidates: &[(String, Vec<KinParam>)],
    min_relative_gain: f64,
) -> Result<(PredictedChoice, MlSolution), ChoiceError> {
    let priors = base.priors.as_ref().ok_or(ChoiceError::NoPriors)?;
    let scp: Vec<ParamId> = base
        .params
        .iter()
        .copied()
        .filter(|p| matches!(p, ParamId::Sensor(_)))
        .collect();
    let mut largest: Vec<KinParam> = Vec::new();
    for k in candidates.iter().flat_map(|(_, c)| c) {
        if !largest.contains(k) {
            largest.push(*k);
        }
    }
    let with = |kin: &[KinParam]| -> Vec<ParamId> {
        scp.iter()
            .copied()
            .chain(kin.iter().map(|k| ParamId::Kin(*k)))
            .collect()
    };
    let all_opts = MlOptions {
        params: with(&largest),
        ..base.clone()
    };
    let sol = ml::solve(data, &all_opts)?;

    let configs: Vec<(usize, Vec<f64>)> = data
        .samples
        .iter()
        .map(|s| (s.placement, s.joints_rad.clone()))
        .collect();
    let workspace = campaign_workspace(data);
    let model = PointErrorModel::new(&sol.state, &data.placements, base.noise, priors, &workspace)?;
    let a = model.information(&configs)?;
    let used: Vec<bool> = (0..data.placements.len())
        .map(|p| data.samples_of(p).next().is_some())
        .collect();
    let all_spec = ModelSpec {
        params: all_opts.params.clone(),
        estimate_jig_geometry: base.estimate_jig_geometry,
    };
    let spread = empirical_spread(&model, &a, &all_spec, &used, &sol);
    let truth = TrueSpread {
        kin_prior_scale: spread.kin_prior_scale,
        noise_variance_scale: spread.noise_variance_scale,
    };

    let mut models = vec![("scp".to_string(), Vec::new())];
    models.extend(candidates.iter().cloned());
    let specs: Vec<ModelSpec> = models
        .iter()
        .map(|(_, kinematics)| ModelSpec {
            params: with(kinematics),
            estimate_jig_geometry: base.estimate_jig_geometry,
        })
        .collect();
    let risks = cell_risks_mm(&model, &a, &all_spec, &specs, &used, &sol, truth);
    let scores: Vec<PredictedScore> = models
        .into_iter()
        .zip(specs)
        .zip(risks)
        .map(|(((name, kinematics), spec), cell_risk_mm)| {
            let (predicted_mm, error) = match model.predicted_rms_mm_given(&a, &spec, &used, truth)
            {
                Ok(v) if v.is_finite() => (Some(v), None),
                Ok(v) => (None, Some(format!("the prediction is not finite ({v})"))),
                Err(e) => (None, Some(e.to_string())),
            };
            PredictedScore {
                name,
                kinematics,
                predicted_mm,
                cell_risk_mm,
                error,
            }
        })
        .collect();
    let chosen = choose(&scores, min_relative_gain);
    Ok((
        PredictedChoice {
            scores,
            chosen,
            spread,
        },
        sol,
    ))
}

/// The smallest prediction, a kinematic model only if it beats SCP only (index 0) by `gain`.
fn choose(scores: &[PredictedScore], gain: f64) -> usize {
    choose_by(scores, gain, |s| s.predicted_mm)
}

impl PredictedChoice {
    /// The model [`choose`] would pick by [`PredictedScore::cell_risk_mm`] instead.
    pub fn chosen_by_cell_risk(&self, gain: f64) -> usize {
        choose_by(&self.scores, gain, |s| s.cell_risk_mm)
    }
}

fn choose_by(
    scores: &[PredictedScore],
    gain: f64,
    figure: impl Fn(&PredictedScore) -> Option<f64>,
) -> usize {
    let gain = if gain.is_finite() {
        gain.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let Some(scp) = scores.first().and_then(&figure) else {
        return 0;
    };
    let mut chosen = 0;
    let mut best = scp * (1.0 - gain);
    for (i, s) in scores.iter().enumerate().skip(1) {
        if let Some(v) = figure(s) {
            if v < best {
                best = v;
                chosen = i;
            }
        }
    }
    chosen
}

/// Where the campaign measured: every sample's joint readings, and the mean crossing point of
/// each string over the samples (in the sheet, `{P}`, mm).
fn campaign_workspace(data: &CalibrationData) -> Workspace {
    let n = data.samples.len().max(1) as f64;
    let points_in_sensor = (0..5)
        .map(|k| {
            let (y, z) = data.samples.iter().fold((0.0, 0.0), |(y, z), s| {
                (y + s.points[k].x / n, z + s.points[k].y / n)
            });
            [0.0, y, z]
        })
        .collect();
    Workspace {
        configs_rad: data.samples.iter().map(|s| s.joints_rad.clone()).collect(),
        points_in_sensor,
    }
}

/// Step 2 of the module header on the linearised MAP problem of `spec`: the MAP estimate for
/// prior precision `α Λ` (kinematic columns) follows from the one at `α = 1` as
/// `δ(α) = (A/v + αΛ)⁻¹ (A + Λ) δ̂₁ / v`.
fn empirical_spread(
    model: &PointErrorModel,
    a: &DMatrix<f64>,
    spec: &ModelSpec,
    used: &[bool],
    sol: &MlSolution,
) -> EmpiricalSpread {
    let v = if sol.variance_factor.is_finite() && sol.variance_factor > 0.0 {
        sol.variance_factor
    } else {
        1.0
    };
    let e: Vec<usize> = (0..model.unknowns.len())
        .filter(|&i| match model.unknowns[i] {
            Unknown::JigPose { placement, .. } => used[placement],
            Unknown::Param(p) => spec.params.contains(&p),
            Unknown::JigHole(_) => spec.estimate_jig_geometry,
        })
        .collect();
    let n = e.len();
    let is_kin = |i: usize| matches!(model.unknowns[i], Unknown::Param(ParamId::Kin(_)));
    let lambda: Vec<f64> = e
        .iter()
        .map(|&i| model.prior_std[i].map_or(1e-8, |s| 1.0 / (s * s)))
        .collect();
    let delta1 = DVector::from_iterator(
        n,
        e.iter().map(|&i| {
            let u = &model.unknowns[i];
            if model.prior_std[i].is_some() {
                sol.state.get(u) - sol.start.get(u)
            } else {
                0.0
            }
        }),
    );
    let kin: Vec<usize> = (0..n).filter(|&k| is_kin(e[k])).collect();
    let fallback = EmpiricalSpread {
        kin_prior_scale: 1.0,
        noise_variance_scale: v,
        determined_kin_directions: f64::NAN,
        kin_params: kin.len(),
    };
    if kin.is_empty() {
        return fallback;
    }
    let a_ee = a.select_rows(e.iter()).select_columns(e.iter());
    let precision = |alpha: f64| {
        let mut p = &a_ee / v;
        for k in 0..n {
            p[(k, k)] += if is_kin(e[k]) {
                alpha * lambda[k]
            } else {
                lambda[k]
            };
        }
        p
    };
    let b = (&a_ee + DMatrix::from_diagonal(&DVector::from_column_slice(&lambda))) * delta1 / v;
    let mut alpha = 1.0;
    let mut gamma = f64::NAN;
    for _ in 0..100 {
        let Some(cov) = super::design::invert(&precision(alpha)) else {
            return fallback;
        };
        let delta = &cov * &b;
        gamma = kin
            .iter()
            .map(|&k| 1.0 - alpha * lambda[k] * cov[(k, k)])
            .sum::<f64>()
            .max(0.0);
        let q: f64 = kin.iter().map(|&k| lambda[k] * delta[k] * delta[k]).sum();
        let bound = MAX_SCALE * MAX_SCALE;
        let next = if q > 0.0 && gamma > 0.0 {
            (gamma / q).clamp(1.0 / bound, bound)
        } else {
            bound
        };
        let done = (next / alpha).ln().abs() < 1e-4;
        alpha = next;
        if done {
            break;
        }
    }
    EmpiricalSpread {
        kin_prior_scale: 1.0 / alpha.sqrt(),
        noise_variance_scale: v,
        determined_kin_directions: gamma,
        kin_params: kin.len(),
    }
}

/// The estimated (Mallows-Cp-like) point error of each model on THIS cell, mm, on the
/// linearised problem at the largest model's MAP estimate. Model `m` keeps its unknowns `s` and
/// holds the other kinematic parameters at nominal; its estimate follows from the largest one's
/// as `δ_s = K_s S (A + Λ) δ̂₁`, `K_s = (A_ss + Λ_s)⁻¹`. The squared distance `d²` of the two
/// estimates' points (after rigid alignment, over the campaign's poses) estimates the squared
/// difference of their biases plus the noise in the difference, `tr(M V_diff)`; so
/// `risk_m = max(0, d² − tr(M V_diff)) + E‖bias_all‖² + tr(M V_m)` with `V` the noise
/// covariances (times `v`) and `E‖bias_all‖²` the largest model's prior pull at the true spread.
/// For the largest model `d = 0` and the risk is its prediction.
fn cell_risks_mm(
    model: &PointErrorModel,
    a: &DMatrix<f64>,
    all_spec: &ModelSpec,
    specs: &[ModelSpec],
    used: &[bool],
    sol: &MlSolution,
    truth: TrueSpread,
) -> Vec<Option<f64>> {
    let estimated = |spec: &ModelSpec| -> Vec<usize> {
        (0..model.unknowns.len())
            .filter(|&i| match model.unknowns[i] {
                Unknown::JigPose { placement, .. } => used[placement],
                Unknown::Param(p) => spec.params.contains(&p),
                Unknown::JigHole(_) => spec.estimate_jig_geometry,
            })
            .collect()
    };
    let e = estimated(all_spec);
    let n = e.len();
    let a_all = a.select_rows(e.iter()).select_columns(e.iter());
    let m_all = model.m.select_rows(e.iter()).select_columns(e.iter());
    let lambda = DVector::from_iterator(
        n,
        e.iter()
            .map(|&i| model.prior_std[i].map_or(1e-8, |s| 1.0 / (s * s))),
    );
    let delta1 = DVector::from_iterator(
        n,
        e.iter().map(|&i| {
            let u = &model.unknowns[i];
            if model.prior_std[i].is_some() {
                sol.state.get(u) - sol.start.get(u)
            } else {
                0.0
            }
        }),
    );
    let info_all = &a_all + DMatrix::from_diagonal(&lambda);
    let Some(k_all) = super::design::invert(&info_all) else {
        return vec![None; specs.len()];
    };
    let b = &info_all * &delta1;
    let v = truth.noise_variance_scale;
    let Ok(all_rms) = model.predicted_rms_mm_given(a, all_spec, used, truth) else {
        return vec![None; specs.len()];
    };
    let noise_all = (&m_all * &k_all * &a_all * &k_all).trace() * v;
    let pull_all = (all_rms * all_rms - noise_all).max(0.0);
    specs
        .iter()
        .map(|spec| {
            let keep = estimated(spec);
            let pos: Vec<usize> = keep
                .iter()
                .filter_map(|i| e.iter().position(|j| j == i))
                .collect();
            let ns = pos.len();
            let a_s = a_all.select_rows(pos.iter()).select_columns(pos.iter());
            let mut info_s = a_s.clone();
            for (k, &p) in pos.iter().enumerate() {
                info_s[(k, k)] += lambda[p];
            }
            let k_s = super::design::invert(&info_s)?;
            // The map from the data's gradient (n) to model m's estimate, embedded in n.
            let mut embed = DMatrix::zeros(n, ns);
            for (k, &p) in pos.iter().enumerate() {
                embed[(p, k)] = 1.0;
            }
            let l_s = &embed * &k_s * embed.transpose();
            let delta_s = &l_s * &b;
            let diff = &delta_s - &delta1;
            let d2 = (diff.transpose() * &m_all * &diff)[(0, 0)];
            let map_diff = &l_s - &k_all;
            let v_diff = &map_diff * &a_all * map_diff.transpose() * v;
            let v_s = &l_s * &a_all * &l_s * v;
            let risk =
                (d2 - (&m_all * v_diff).trace()).max(0.0) + pull_all + (&m_all * v_s).trace();
            risk.is_finite().then(|| risk.max(0.0).sqrt())
        })
        .collect()
}

#[cfg(test)]
#[path = "model_choice_tests.rs"]
mod tests;

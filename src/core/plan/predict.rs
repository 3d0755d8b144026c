//! What a set of poses will give, before anything moves: the predicted standard deviation of
//! every parameter the ML estimator would identify, the conditioning, the parameters these
//! poses cannot determine, and whether the SCP reaches a target.
//!
//! The prediction is the Cramér-Rao bound of the ML model ([`crate::core::identify::ml`]) at the
//! nominal robot and SCP and the assumed jig poses, with the configured noise figures, after the
//! same identifiability rule the estimator applies
//! ([`crate::core::identify::observability::predicted_covariance`]). It is what the estimator's
//! spread will be if the noise figures are right and the jig is where it was assumed (the
//! integration test `tests/it/identify/plan.rs` checks it against repeated simulated runs).

use crate::core::identify::ml::{
    whitened_jacobian, HeldParam, MlError, MlState, NoiseModel, Unknown,
};
use crate::core::identify::observability::{
    self, HeldReason, IdentifiabilityOptions, ObservabilityError,
};
use crate::core::identify::ParamId;

/// The predicted std of one identified parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStd {
    pub unknown: Unknown,
    pub name: String,
    /// Edge units: mm or degrees.
    pub std: f64,
}

impl ParamStd {
    pub fn unit(&self) -> &'static str {
        if self.unknown.is_angle() {
            "deg"
        } else {
            "mm"
        }
    }
}

/// The prediction for one set of poses.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanPrediction {
    /// Predicted std of every identified parameter except the jig poses, in priority order.
    pub params: Vec<ParamStd>,
    /// Parameters held at nominal (not selected, not determined by these poses, or weakly).
    pub held: Vec<HeldParam>,
    /// Std of each SCP component (mm, deg), `None` when it would be held.
    pub sensor_std: [Option<f64>; 6],
    /// `sqrt(σx² + σy² + σz²)` of the SCP, mm: components not selected count 0, and it is
    /// `None` when a selected translation component cannot be determined.
    pub sensor_origin_std_mm: Option<f64>,
    /// `sqrt(Σ σ²)` over the six SCP components with angles turned into mm at the lever arm
    /// (the square root of the A-criterion on the SCP without prior), mm; `None` as above.
    pub sensor_combined_std_mm: Option<f64>,
    /// Condition number of the whitened Jacobian of the identified unknowns (jig poses
    /// included) with unit-norm columns.
    pub condition_number: f64,
    /// Poses and whitened rows the prediction is made from.
    pub poses: usize,
}

/// Why no prediction could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    #[error("the model cannot be evaluated at a planned pose: {0}")]
    Model(#[from] MlError),
    #[error(transparent)]
    Observability(#[from] ObservabilityError),
}

/// The unknowns of the ML problem in the estimator's priority order: every placement's jig
/// pose, the selected SCP components, the selected kinematic parameters.
pub fn unknowns_for(params: &[ParamId], placements: usize) -> Vec<Unknown> {
    let mut out: Vec<Unknown> = (0..placements)
        .flat_map(|placement| {
            (0..6).map(move |component| Unknown::JigPose {
                placement,
                component,
            })
        })
        .collect();
    out.extend(
        (0..6)
            .filter(|i| params.contains(&ParamId::Sensor(*i)))
            .map(|i| Unknown::Param(ParamId::Sensor(i))),
    );
    out.extend(
        params
            .iter()
            .filter(|p| matches!(p, ParamId::Kin(_)))
            .map(|p| Unknown::Param(*p)),
    );
    out
}

/// Predicts the uncertainty of the ML estimate from `configs` (`(placement, joints rad)`),
/// identifying the jig poses and `params`, at `state`.
pub fn predict(
    state: &MlState,
    configs: &[(usize, Vec<f64>)],
    params: &[ParamId],
    noise: &NoiseModel,
    placements: &[String],
    opts: &IdentifiabilityOptions,
    lever_arm_mm: f64,
) -> Result<PlanPrediction, PredictError> {
    let unknowns = unknowns_for(params, placements.len());
    let wj = whitened_jacobian(state, configs, &unknowns, noise, placements)?;
    let p = observability::predicted_covariance(&wj, opts)?;
    let columns: Vec<usize> = p
        .estimated
        .iter()
        .filter_map(|u| unknowns.iter().position(|v| v == u))
        .collect();
    let condition_number =
        observability::conditioning(&wj.matrix.select_columns(columns.iter())).condition_number;
    let mut held: Vec<HeldParam> = (0..6)
        .filter(|i| !params.contains(&ParamId::Sensor(*i)))
        .map(|i| {
            let unknown = Unknown::Param(ParamId::Sensor(i));
            HeldParam {
                unknown,
                name: unknown.name(placements),
                reason: HeldReason::NotSelected,
            }
        })
        .collect();
    held.extend(p.held.iter().map(|(unknown, reason)| HeldParam {
        unknown: *unknown,
        name: unknown.name(placements),
        reason: reason.clone(),
    }));
    let params_std: Vec<ParamStd> = p
        .estimated
        .iter()
        .zip(&p.std_edge)
        .filter(|(u, _)| !u.is_nuisance())
        .map(|(u, s)| ParamStd {
            unknown: *u,
            name: u.name(placements),
            std: *s,
        })
        .collect();
    let sensor_std = p.sensor_std_edge();
    // Variance of a component in mm² (angles at the lever arm); 0 when not selected.
    let variance_mm2 = |i: usize| -> Option<f64> {
        if !params.contains(&ParamId::Sensor(i)) {
            return Some(0.0);
        }
        let s = sensor_std[i]?;
        Some(if i < 3 {
            s * s
        } else {
            (s.to_radians() * lever_arm_mm).powi(2)
        })
    };
    let sum = |range: std::ops::Range<usize>| -> Option<f64> {
        range.map(variance_mm2).sum::<Option<f64>>().map(f64::sqrt)
    };
    Ok(PlanPrediction {
        params: params_std,
        held,
        sensor_std,
        sensor_origin_std_mm: sum(0..3),
        sensor_combined_std_mm: sum(0..6),
        condition_number,
        poses: configs.len(),
    })
}

impl PlanPrediction {
    /// A warning when these poses cannot reach `target_mm` on the SCP origin std.
    pub fn target_warning(&self, target_mm: f64) -> Option<String> {
        match self.sensor_origin_std_mm {
            Some(s) if s <= target_mm => None,
            Some(s) => Some(format!(
                "the plan cannot reach the target accuracy: predicted SCP origin std {s:.3} mm \
                 > target {target_mm} mm"
            )),
            None => Some(format!(
                "the plan cannot reach the target accuracy ({target_mm} mm): these poses \
                 cannot determine the SCP origin"
            )),
        }
    }
}

//! The design space of the SCP objective (and the A/D criteria in general): whitened Jacobian
//! blocks of every fixed pose and candidate at the nominal model, once; what not even all
//! candidates together determine is left out and reported.

use super::super::design::{Block, DesignSpace, ROWS};
use super::super::predict::unknowns_for;
use super::options::Objective;
use super::request::{PlanError, PlanRequest};
use crate::core::identify::ml::{whitened_jacobian, HeldParam, MlState, Unknown};
use crate::core::identify::observability::predicted_covariance;
use crate::core::identify::ParamId;

/// Standard deviation of the selection's prior on every length (and on every angle times the
/// lever arm), mm: far weaker than any measurement, so it only keeps the first steps defined.
pub const PRIOR_STD_MM: f64 = 1000.0;

/// The design space of a request with its candidates drawn.
pub(super) struct ScpDesign {
    pub space: DesignSpace,
    /// Index of each placement's first candidate in `space.candidates`.
    pub offsets: Vec<usize>,
    pub undeterminable: Vec<HeldParam>,
}

/// Builds the blocks of every fixed pose and candidate (`candidates[p]`: placement `p`'s).
pub(super) fn scp_design(
    req: &PlanRequest,
    state: &MlState,
    names: &[String],
    candidates: &[Vec<Vec<f64>>],
    lever_arm_mm: f64,
) -> Result<ScpDesign, PlanError> {
    // Every fixed pose, then every candidate, placement by placement.
    let mut configs: Vec<(usize, Vec<f64>)> = Vec::new();
    for (i, p) in req.placements.iter().enumerate() {
        configs.extend(p.fixed_rad.iter().map(|q| (i, q.clone())));
    }
    let fixed_count = configs.len();
    for (i, c) in candidates.iter().enumerate() {
        configs.extend(c.iter().map(|q| (i, q.clone())));
    }
    let unknowns = unknowns_for(&req.params, req.placements.len());
    let wj = whitened_jacobian(state, &configs, &unknowns, &req.noise, names)?;
    let everything = predicted_covariance(&wj, &req.identifiability)?;
    let undeterminable: Vec<HeldParam> = everything
        .held
        .iter()
        .map(|(unknown, reason)| HeldParam {
            unknown: *unknown,
            name: unknown.name(names),
            reason: reason.clone(),
        })
        .collect();
    let design_unknowns = everything.estimated;
    let full_index: Vec<usize> = design_unknowns
        .iter()
        .filter_map(|u| unknowns.iter().position(|v| v == u))
        .collect();
    let interest: Vec<usize> = design_unknowns
        .iter()
        .enumerate()
        .filter(|(_, u)| match u {
            Unknown::Param(ParamId::Sensor(_)) => true,
            Unknown::Param(ParamId::Kin(_)) => req.options.objective == Objective::ScpAndKinematics,
            _ => false,
        })
        .map(|(k, _)| k)
        .collect();
    if interest.is_empty() {
        return Err(PlanError::NothingToImprove);
    }
    let scale = |u: &Unknown| if u.is_angle() { lever_arm_mm } else { 1.0 };
    let interest_scale = interest
        .iter()
        .map(|&k| scale(&design_unknowns[k]))
        .collect();
    let prior_precision = design_unknowns
        .iter()
        .map(|u| (scale(u) / PRIOR_STD_MM).powi(2))
        .collect();
    // Each configuration touches its own jig pose and the global unknowns.
    let block = |row: usize, placement: usize| -> Block {
        let local: Vec<usize> = (0..design_unknowns.len())
            .filter(|&k| match design_unknowns[k] {
                Unknown::JigPose { placement: q, .. } => q == placement,
                _ => true,
            })
            .collect();
        let j = wj
            .matrix
            .view((row * ROWS, 0), (ROWS, wj.matrix.ncols()))
            .select_columns(
                local
                    .iter()
                    .map(|&k| full_index[k])
                    .collect::<Vec<_>>()
                    .iter(),
            );
        Block {
            placement,
            columns: local,
            j,
        }
    };
    let fixed = (0..fixed_count).map(|r| block(r, configs[r].0)).collect();
    let blocks = (fixed_count..configs.len())
        .map(|r| block(r, configs[r].0))
        .collect();
    let mut offsets = Vec::with_capacity(candidates.len());
    let mut at = 0;
    for c in candidates {
        offsets.push(at);
        at += c.len();
    }
    let space = DesignSpace {
        unknowns: design_unknowns.len(),
        interest,
        interest_scale,
        prior_precision,
        fixed,
        candidates: blocks,
        quotas: req.placements.iter().map(|p| p.add).collect(),
        exchange_rounds: req.options.exchange_rounds,
    };
    Ok(ScpDesign {
        space,
        offsets,
        undeterminable,
    })
}

//! The `scp-and-kinematics` design for whole-arm campaigns: from viewpoint candidates
//! ([`super::viewpoints`]) per placement, choose the poses that minimise the predicted point
//! error over the workspace ([`super::point_error`]) of a MAP estimate of the SCP, every
//! kinematic parameter and (optionally) the jig geometry; then say how many placements and
//! poses reach a target at 90 % confidence over cells drawn from the priors
//! ([`super::point_error_quantile`]).
//!
//! Selection: greedy, round-robin over the placements (one pose per placement per round, so
//! every placement gets its quota), each pick the candidate with the largest predicted
//! decrease of `tr(M I⁻¹)`, evaluated by the Woodbury identity: adding a pose's whitened rows
//! `B` lowers it by `tr(S⁻¹ B C M C Bᵀ)`, `C = I⁻¹`, `S = 1 + B C Bᵀ`.

use super::design::invert;
use super::point_error::{ModelSpec, PointErrorError, PointErrorModel};
use crate::core::identify::ParamId;
use nalgebra::DMatrix;

/// One candidate campaign size and its predicted point error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignSize {
    pub placements: usize,
    pub poses_per_placement: usize,
    /// The mean over cells drawn from the priors (and noise draws), mm.
    pub predicted_mm: f64,
    /// The 90 % quantile over the same: nine cells of ten do at least this well, mm.
    pub p90_mm: f64,
}

/// The design's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct WholeArmDesign {
    /// Per placement: indices into its candidates, in the order chosen.
    pub chosen: Vec<Vec<usize>>,
    /// Predicted RMS point error for the first `p` placements with the first `k` poses each
    /// (fixed poses counted), `p = 1..`, `k = 1..`.
    pub curve: Vec<CampaignSize>,
}

impl WholeArmDesign {
    /// The smallest campaign (fewest poses in all, then fewest placements) predicted to reach
    /// `target_mm` at 90 % confidence (its `p90_mm`).
    pub fn needed_for(&self, target_mm: f64) -> Option<CampaignSize> {
        self.curve
            .iter()
            .filter(|c| c.p90_mm <= target_mm)
            .min_by_key(|c| (c.placements * c.poses_per_placement, c.placements))
            .copied()
    }
}

/// The model the design minimises the error of: SCP and every kinematic parameter.
pub fn full_model(model: &PointErrorModel, estimate_jig_geometry: bool) -> ModelSpec {
    let mut params = ParamId::SENSOR_ALL.to_vec();
    params.extend(model.unknowns.iter().filter_map(|u| match u {
        crate::core::identify::ml::Unknown::Param(p @ ParamId::Kin(_)) => Some(*p),
        _ => None,
    }));
    ModelSpec {
        params,
        estimate_jig_geometry,
    }
}

/// Greedy design. `fixed[p]`: configurations already measured at placement `p` (the taught
/// pose); `candidates[p]`: its viewpoint candidates; `poses`: total poses wanted at each.
pub fn design(
    model: &PointErrorModel,
    spec: &ModelSpec,
    fixed: &[Vec<Vec<f64>>],
    candidates: &[Vec<Vec<f64>>],
    poses: usize,
) -> Result<WholeArmDesign, PointErrorError> {
    let totals = vec![poses; fixed.len()];
    design_with_totals(model, spec, fixed, candidates, &totals)
}

/// [`design`] with its own total per placement (`totals[p]`, fixed poses counted).
pub fn design_with_totals(
    model: &PointErrorModel,
    spec: &ModelSpec,
    fixed: &[Vec<Vec<f64>>],
    candidates: &[Vec<Vec<f64>>],
    totals: &[usize],
) -> Result<WholeArmDesign, PointErrorError> {
    let np = fixed.len().min(candidates.len()).min(totals.len());
    let n = model.unknowns.len();
    // Which columns the spec estimates (jig poses of every placement in the design).
    let est: Vec<usize> = (0..n)
        .filter(|&i| match model.unknowns[i] {
            crate::core::identify::ml::Unknown::JigPose { placement, .. } => placement < np,
            crate::core::identify::ml::Unknown::Param(p) => spec.params.contains(&p),
            crate::core::identify::ml::Unknown::JigHole(_) => spec.estimate_jig_geometry,
        })
        .collect();
    let sub = |m: &DMatrix<f64>| m.select_rows(est.iter()).select_columns(est.iter());
    let m_e = sub(&model.m);
    let mut info = DMatrix::zeros(est.len(), est.len());
    for (k, &i) in est.iter().enumerate() {
        let s = model.prior_std[i].unwrap_or(1e4);
        info[(k, k)] += 1.0 / (s * s);
    }
    for (p, qs) in fixed.iter().enumerate().take(np) {
        for q in qs {
            let b = model.rows(p, q)?.select_columns(est.iter());
            info += b.transpose() * &b;
        }
    }
    let blocks: Vec<Vec<DMatrix<f64>>> = candidates
        .iter()
        .enumerate()
        .take(np)
        .map(|(p, qs)| {
            qs.iter()
                .map(|q| Ok(model.rows(p, q)?.select_columns(est.iter())))
                .collect::<Result<Vec<_>, PointErrorError>>()
        })
        .collect::<Result<_, _>>()?;
    let mut chosen: Vec<Vec<usize>> = vec![Vec::new(); np];
    let rounds = (0..np)
        .map(|p| totals[p].saturating_sub(fixed[p].len()))
        .max()
        .unwrap_or(0);
    for _ in 0..rounds {
        for p in 0..np {
            if fixed[p].len() + chosen[p].len() >= totals[p] {
                continue;
            }
            let c = invert(&info).ok_or(PointErrorError::Singular)?;
            let k = &c * &m_e * &c;
            let mut best: Option<(usize, f64)> = None;
            for (i, b) in blocks[p].iter().enumerate() {
                if chosen[p].contains(&i) {
                    continue;
                }
                let u = b * &c;
                let s = DMatrix::identity(b.nrows(), b.nrows()) + &u * b.transpose();
                let w = b * &k * b.transpose();
                let Some(s_inv) = s.cholesky().map(|ch| ch.inverse()) else {
                    continue;
                };
                let gain = (s_inv * w).trace();
                if best.is_none_or(|(_, g)| gain > g) {
                    best = Some((i, gain));
                }
            }
            let Some((i, _)) = best else { continue };
            info += blocks[p][i].transpose() * &blocks[p][i];
            chosen[p].push(i);
        }
    }
    let curve = curve(model, spec, fixed, candidates, &chosen)?;
    Ok(WholeArmDesign { chosen, curve })
}

/// Predicted RMS point error for the first `p` placements with the first `k` poses each
/// (fixed ones first, then `chosen[p]` in its order), `p = 1..`, `k = 1..`.
pub fn curve(
    model: &PointErrorModel,
    spec: &ModelSpec,
    fixed: &[Vec<Vec<f64>>],
    candidates: &[Vec<Vec<f64>>],
    chosen: &[Vec<usize>],
) -> Result<Vec<CampaignSize>, PointErrorError> {
    let np = fixed.len().min(candidates.len()).min(chosen.len());
    let mut curve = Vec::new();
    let max_k = (0..np)
        .map(|p| fixed[p].len() + chosen[p].len())
        .max()
        .unwrap_or(0);
    for pp in 1..=np {
        for k in 1..=max_k {
            let mut configs = Vec::new();
            for p in 0..pp {
                let seq: Vec<&Vec<f64>> = fixed[p]
                    .iter()
                    .chain(chosen[p].iter().filter_map(|&i| candidates[p].get(i)))
                    .collect();
                configs.extend(seq.into_iter().take(k).map(|q| (p, q.clone())));
            }
            let a = model.information(&configs)?;
            let mut used_pp = vec![false; model_placements(model)];
            for u in used_pp.iter_mut().take(pp) {
                *u = true;
            }
            let predicted_mm = model.predicted_rms_mm(&a, spec, &used_pp)?;
            let p90_mm = model.predicted_p90_mm(&a, spec, &used_pp)?;
            curve.push(CampaignSize {
                placements: pp,
                poses_per_placement: k,
                predicted_mm,
                p90_mm,
            });
        }
    }
    Ok(curve)
}

fn model_placements(model: &PointErrorModel) -> usize {
    model
        .unknowns
        .iter()
        .filter_map(|u| match u {
            crate::core::identify::ml::Unknown::JigPose { placement, .. } => Some(placement + 1),
            _ => None,
        })
        .max()
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::plan::point_error::tests::setup;

    #[test]
    fn the_whole_arm_design_beats_the_first_candidates_on_its_criterion() {
        let (cell, model, views) = setup();
        let spec = full_model(&model, false);
        let fixed: Vec<Vec<Vec<f64>>> = cell
            .truth
            .placements
            .iter()
            .map(|p| vec![p.taught_joints_rad.clone()])
            .collect();
        let d = design(&model, &spec, &fixed, &views, 5).unwrap();
        assert!(d.chosen.iter().all(|c| c.len() == 4));
        let last = d.curve.last().unwrap();
        assert_eq!((last.placements, last.poses_per_placement), (3, 5));
        // The first four candidates of each placement, for comparison.
        let configs: Vec<(usize, Vec<f64>)> = (0..3)
            .flat_map(|p| {
                std::iter::once((p, fixed[p][0].clone()))
                    .chain(views[p].iter().take(4).map(move |q| (p, q.clone())))
            })
            .collect();
        let a = model.information(&configs).unwrap();
        let naive = model.predicted_rms_mm(&a, &spec, &[true; 3]).unwrap();
        assert!(
            last.predicted_mm <= naive,
            "{} vs {naive}",
            last.predicted_mm
        );
        assert!(last.p90_mm > last.predicted_mm);
        assert!(d.needed_for(last.p90_mm).is_some());
        assert!(d
            .needed_for(last.predicted_mm)
            .is_none_or(|c| c.p90_mm <= last.predicted_mm));
        assert!(d.needed_for(0.0).is_none());
    }
}

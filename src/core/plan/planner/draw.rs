//! The candidates of every placement: uniform moves of the chosen joints around the taught
//! pose ([`super::super::candidates`]), or whole-arm viewpoints reached by inverse kinematics
//! ([`super::super::viewpoints`]), each placement from its own seed.

use super::super::candidates::{draw_candidates, CandidateSettings};
use super::super::viewpoints::{draw_viewpoints, ViewpointContext};
use super::request::{placement_error, PlacementRequest, PlanError, PlanRequest};
use crate::core::five_point::FivePointTolerances;
use crate::core::pose::Iso3;
use crate::core::profile::ExtractionSettings;
use rand::SeedableRng;

/// The candidates of every placement (none where nothing is added), radians.
pub(super) fn draw_all(req: &PlanRequest) -> Result<Vec<Vec<Vec<f64>>>, PlanError> {
    let t_flange_sensor = req.t_flange_sensor.to_isometry();
    let mut candidates = Vec::with_capacity(req.placements.len());
    for p in &req.placements {
        if p.add == 0 {
            candidates.push(Vec::new());
            continue;
        }
        let settings = CandidateSettings {
            moved_joints: p.moved_joints.clone(),
            range_rad: p.range_rad.clone(),
            count: p.candidates,
            required: p.add,
            max_draws: p.candidates.saturating_mul(req.options.draws_per_candidate),
            joint_min_rad: req.joint_min_rad.clone(),
            joint_max_rad: req.joint_max_rad.clone(),
            fov_margin_mm: req.options.fov_margin_mm,
            string_margin: req.options.string_margin,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(p.seed);
        if p.whole_arm {
            candidates.push(whole_arm_candidates(req, p, &t_flange_sensor, &mut rng)?);
            continue;
        }
        let drawn = draw_candidates(
            &req.robot,
            &t_flange_sensor,
            &req.jig,
            &p.t_base_jig,
            &req.fov,
            &p.taught_rad,
            &settings,
            &mut rng,
        )
        .map_err(|source| PlanError::Candidates {
            placement: p.name.clone(),
            source,
        })?;
        candidates.push(drawn);
    }
    Ok(candidates)
}

/// Whole-arm candidates of one placement: viewpoints reached by inverse kinematics.
fn whole_arm_candidates(
    req: &PlanRequest,
    p: &PlacementRequest,
    t_flange_sensor: &Iso3,
    rng: &mut rand::rngs::StdRng,
) -> Result<Vec<Vec<f64>>, PlanError> {
    let ctx = ViewpointContext {
        robot: &req.robot,
        t_flange_sensor,
        jig: &req.jig,
        t_base_jig: &p.t_base_jig,
        fov: &req.fov,
        taught_rad: &p.taught_rad,
        joint_min_rad: &req.joint_min_rad,
        joint_max_rad: &req.joint_max_rad,
        extraction: &ExtractionSettings::default(),
        gate: &FivePointTolerances::default(),
        sensor_sigma_mm: req.noise.sensor_sigma_mm,
    };
    let max_draws = p.candidates.saturating_mul(req.options.draws_per_candidate);
    let drawn = draw_viewpoints(
        &ctx,
        &req.options.viewpoints,
        p.candidates,
        p.add,
        max_draws,
        rng,
    )
    .map_err(|e| placement_error(p, e.to_string()))?;
    Ok(drawn.into_iter().map(|v| v.joints_rad).collect())
}

//! The pose planner: from taught poses and assumed (or measured) jig poses to the poses to
//! measure and their predicted accuracy.
//!
//! 1. Candidates ([`super::candidates`]): around each placement's taught pose, uniform moves of
//!    the chosen joints within the limits, kept when the nominal model predicts a measurable
//!    view of all five strings with the planning margins.
//! 2. Whitened Jacobian blocks ([`crate::core::identify::ml::whitened_jacobian`]) of every
//!    fixed pose and every candidate at the nominal robot and SCP and the jig poses, once.
//!    Parameters that even the fixed poses plus *all* candidates cannot determine (the
//!    estimator's identifiability rule) are left out of the design and reported.
//! 3. Selection ([`super::design`]): greedy, then exchange, per-placement quotas; A-optimal on
//!    the SCP block by default, angles turned into mm by the lever arm (default: the middle of
//!    the sensor's stand-off range, where the jig sits), or D_s-optimal. Prior for the selection
//!    only: every unknown independent with 1 m standard deviation (angles: 1 m at the lever arm).
//! 4. Order ([`super::candidates::order_for_short_travel`]) from the last fixed pose (the taught
//!    pose), and the prediction ([`super::predict`]) of the whole plan without any prior.

use super::candidates::{
    draw_candidates, grown_fov, order_for_short_travel, path_travel, predicted_view,
    CandidateError, CandidateSettings,
};
use super::design::{Block, Criterion, Design, DesignError, DesignSpace, ROWS};
use super::point_error::PointErrorError;
use super::point_plan::{PointErrorPlan, PointErrorSetup};
use super::predict::{predict, unknowns_for, PlanPrediction, PredictError};
use super::viewpoints::{draw_viewpoints, ViewpointContext, ViewpointRanges};
use crate::core::five_point::FivePointTolerances;
use crate::core::fov::SensorFov;
use crate::core::identify::ml::{
    whitened_jacobian, HeldParam, MlError, MlState, NoiseModel, Unknown,
};
use crate::core::identify::observability::{
    predicted_covariance, IdentifiabilityOptions, ObservabilityError,
};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use crate::core::jig::Jig;
use crate::core::pose::{Iso3, PoseParams};
use crate::core::robot::RobotModel;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// Standard deviation of the selection's prior on every length (and on every angle times the
/// lever arm), mm: far weaker than any measurement, so it only keeps the first steps defined.
pub const PRIOR_STD_MM: f64 = 1000.0;

/// Most candidates per placement, poses per placement and placements the planner accepts.
pub const MAX_CANDIDATES: usize = 100_000;
pub const MAX_POSES: usize = 1000;
pub const MAX_PLACEMENTS: usize = 100;

/// What the plan minimises the uncertainty of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Objective {
    /// The six SCP components.
    #[default]
    #[serde(rename = "scp")]
    Scp,
    /// The SCP and every identified kinematic parameter.
    #[serde(rename = "scp-and-kinematics")]
    ScpAndKinematics,
}

/// How the planner chooses (the `[plan]` section of the daemon's configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanOptions {
    pub criterion: Criterion,
    pub objective: Objective,
    /// mm per radian that makes SCP angles commensurable with lengths in the A-criterion
    /// (default: the middle of the sensor's stand-off range).
    pub lever_arm_mm: Option<f64>,
    /// Candidates must keep the crossings this far inside the field of view's width and depth
    /// range, mm.
    pub fov_margin_mm: f64,
    /// ... and this much more of each string's length clear of its ends (fraction). The
    /// default, 0.05 (4 mm on an 80 mm jig), covers where the sheet really crosses when the
    /// true SCP is a few degrees off the nominal one: on the seed's simulated cell the true
    /// crossings of planned poses differ from the nominal ones by up to 0.037 of the length.
    pub string_margin: f64,
    /// Most exchange rounds after the greedy selection (0: greedy only).
    pub exchange_rounds: usize,
    /// Draws per wanted candidate before giving up.
    pub draws_per_candidate: usize,
    /// `scp-and-kinematics`: where the cell scans, joint readings in degrees (empty: every
    /// placement's taught or given poses).
    pub workspace_poses_deg: Vec<Vec<f64>>,
    /// `scp-and-kinematics`: sheet points `[y, z]` in `{P}`, mm, measured at each workspace
    /// pose (empty: three across the middle of the field of view at mid stand-off).
    pub workspace_points_yz_mm: Vec<[f64; 2]>,
    /// `scp-and-kinematics`: the plan says how many placements x poses reach this predicted
    /// point error, mm.
    pub target_point_error_mm: Option<f64>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            criterion: Criterion::A,
            objective: Objective::Scp,
            lever_arm_mm: None,
            fov_margin_mm: 5.0,
            string_margin: 0.05,
            exchange_rounds: 20,
            draws_per_candidate: 50,
            workspace_poses_deg: Vec::new(),
            workspace_points_yz_mm: Vec::new(),
            target_point_error_mm: None,
        }
    }
}

impl PlanOptions {
    /// The lever arm in use for `fov`, mm.
    pub fn lever_arm_for(&self, fov: &SensorFov) -> f64 {
        self.lever_arm_mm
            .unwrap_or(0.5 * (fov.z_min_mm + fov.z_max_mm))
    }

    pub fn validate(&self) -> Result<(), &'static str> {
        if let Some(l) = self.lever_arm_mm {
            if !(l.is_finite() && l > 0.0) {
                return Err("lever_arm_mm must be a positive number");
            }
        }
        if !(self.fov_margin_mm.is_finite() && self.fov_margin_mm >= 0.0) {
            return Err("fov_margin_mm must be zero or positive");
        }
        if !(self.string_margin.is_finite() && (0.0..0.4).contains(&self.string_margin)) {
            return Err("string_margin must be in [0, 0.4)");
        }
        if self.exchange_rounds > 1000 || !(1..=10_000).contains(&self.draws_per_candidate) {
            return Err("exchange_rounds must be at most 1000 and draws_per_candidate 1..=10000");
        }
        if self.workspace_poses_deg.len() > MAX_POSES
            || self.workspace_points_yz_mm.len() > MAX_POSES
            || !self
                .workspace_poses_deg
                .iter()
                .flatten()
                .chain(self.workspace_points_yz_mm.iter().flatten())
                .all(|v| v.is_finite())
        {
            return Err("workspace_poses_deg and workspace_points_yz_mm: at most 1000 entries of finite numbers");
        }
        if let Some(t) = self.target_point_error_mm {
            if !(t.is_finite() && t > 0.0) {
                return Err("target_point_error_mm must be a positive number");
            }
        }
        Ok(())
    }
}

/// One placement to plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacementRequest {
    pub name: String,
    /// The jig's pose in the base (assumed, or estimated from the taught pose's measurement).
    pub t_base_jig: Iso3,
    /// The taught pose, joint readings, radians: the centre of the candidates.
    pub taught_rad: Vec<f64>,
    /// Configurations already in the plan (the taught pose, or what was measured), radians;
    /// at least one. The robot is at the last one when the added poses start.
    pub fixed_rad: Vec<Vec<f64>>,
    /// Poses to add.
    pub add: usize,
    /// Joints moved (0-based) and the half-range of each move, radians.
    pub moved_joints: Vec<usize>,
    pub range_rad: Vec<f64>,
    /// Candidates to draw.
    pub candidates: usize,
    /// Seed of the candidate draw.
    pub seed: u64,
    /// Whole-arm candidates (`moved_joints = "all"`): viewpoints around the jig reached by
    /// inverse kinematics ([`super::viewpoints`]), every joint moving; `moved_joints` and
    /// `range_rad` are then unused.
    pub whole_arm: bool,
}

/// Everything the planner needs.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    pub robot: RobotModel,
    pub t_flange_sensor: PoseParams,
    pub jig: Jig,
    pub fov: SensorFov,
    pub joint_min_rad: Vec<f64>,
    pub joint_max_rad: Vec<f64>,
    pub noise: NoiseModel,
    /// The parameters the estimator identifies (jig poses always).
    pub params: Vec<ParamId>,
    pub options: PlanOptions,
    pub identifiability: IdentifiabilityOptions,
    pub placements: Vec<PlacementRequest>,
    /// `scp-and-kinematics`: the priors of the MAP estimate whose point error is predicted.
    pub priors: PriorOptions,
    /// `scp-and-kinematics`: the jig's holes are estimated too.
    pub estimate_jig: bool,
}

/// Why no plan could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("no placement to plan")]
    NoPlacements,
    #[error("too large: at most {MAX_PLACEMENTS} placements, {MAX_POSES} poses and {MAX_CANDIDATES} candidates per placement")]
    TooLarge,
    #[error("bad plan options: {0}")]
    Options(&'static str),
    #[error("placement {placement}: {message}")]
    Placement { placement: String, message: String },
    #[error("placement {placement}: {source}")]
    Candidates {
        placement: String,
        source: CandidateError,
    },
    #[error("the model cannot be evaluated: {0}")]
    Model(#[from] MlError),
    #[error(transparent)]
    Observability(#[from] ObservabilityError),
    #[error("no parameter the plan is asked to improve can be determined from any candidate")]
    NothingToImprove,
    #[error(transparent)]
    Design(#[from] DesignError),
    #[error(transparent)]
    Predict(#[from] PredictError),
    #[error("point error prediction: {0}")]
    PointError(#[from] PointErrorError),
}

/// The poses of one placement.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPlacement {
    pub name: String,
    pub t_base_jig: Iso3,
    /// The fixed poses, then the added ones in travel order, radians.
    pub poses_rad: Vec<Vec<f64>>,
    /// How many of `poses_rad` were fixed.
    pub fixed: usize,
    /// Candidates drawn (0 when nothing was added).
    pub candidates: usize,
    /// Whether the nominal model predicts each pose to see all five strings, within the
    /// planning margins (`fov_margin_mm`, `string_margin`) outside the real field of view: the
    /// nominal SCP is a few degrees off the true one, so a pose the nominal model puts just
    /// outside may well be seen, and only a pose outside by more than that is predicted not to.
    pub visible: Vec<bool>,
    /// Largest-joint travel along the poses from the first, radians.
    pub travel_rad: f64,
}

/// How the selection went.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSummary {
    pub greedy_value: f64,
    pub value: f64,
    pub swaps: usize,
    pub rounds: usize,
}

/// A plan and its prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub placements: Vec<PlannedPlacement>,
    pub prediction: PlanPrediction,
    pub criterion: Criterion,
    pub objective: Objective,
    pub lever_arm_mm: f64,
    /// Parameters not even all candidates together can determine (left out of the design).
    pub undeterminable: Vec<HeldParam>,
    /// `None` when nothing was selected (every pose fixed) or the selection minimised the
    /// point error.
    pub design: Option<DesignSummary>,
    /// `scp-and-kinematics`: the predicted point error over the workspace.
    pub point_error: Option<PointErrorPlan>,
}

/// A request with its candidates drawn and their Jacobian blocks built: select, or evaluate
/// any selection (the tests compare random ones).
#[derive(Debug, Clone)]
pub struct Prepared {
    request: PlanRequest,
    state: MlState,
    names: Vec<String>,
    candidates: Vec<Vec<Vec<f64>>>,
    /// Index of each placement's first candidate in `space.candidates`.
    offsets: Vec<usize>,
    space: DesignSpace,
    undeterminable: Vec<HeldParam>,
    lever_arm_mm: f64,
    /// `scp-and-kinematics`: the point-error model the selection minimises.
    point_error: Option<PointErrorSetup>,
}

fn placement_error(p: &PlacementRequest, message: impl Into<String>) -> PlanError {
    PlanError::Placement {
        placement: p.name.clone(),
        message: message.into(),
    }
}

fn validate(req: &PlanRequest) -> Result<(), PlanError> {
    if req.placements.is_empty() {
        return Err(PlanError::NoPlacements);
    }
    req.options.validate().map_err(PlanError::Options)?;
    let n = req.robot.joint_count();
    if req.joint_min_rad.len() != n || req.joint_max_rad.len() != n {
        return Err(PlanError::Options("joint limits do not match the robot"));
    }
    if req.placements.len() > MAX_PLACEMENTS {
        return Err(PlanError::TooLarge);
    }
    for p in &req.placements {
        if p.candidates > MAX_CANDIDATES || p.add > MAX_POSES || p.fixed_rad.len() > MAX_POSES * 100
        {
            return Err(PlanError::TooLarge);
        }
        if p.fixed_rad.is_empty() {
            return Err(placement_error(
                p,
                "no fixed pose: the taught pose must be in the plan",
            ));
        }
        let finite = |q: &[f64]| q.len() == n && q.iter().all(|v| v.is_finite());
        if !finite(&p.taught_rad) || !p.fixed_rad.iter().all(|q| finite(q)) {
            return Err(placement_error(
                p,
                format!("every pose must have {n} finite joint values"),
            ));
        }
        if p.add > p.candidates {
            return Err(placement_error(
                p,
                format!(
                    "{} poses to add but only {} candidates to draw",
                    p.add, p.candidates
                ),
            ));
        }
    }
    Ok(())
}

impl Prepared {
    /// Draws the candidates and builds their Jacobian blocks.
    pub fn new(request: &PlanRequest) -> Result<Prepared, PlanError> {
        validate(request)?;
        let req = request.clone();
        let names: Vec<String> = req.placements.iter().map(|p| p.name.clone()).collect();
        let state = MlState::new(
            req.robot.clone(),
            req.t_flange_sensor,
            req.jig.clone(),
            req.placements.iter().map(|p| p.t_base_jig).collect(),
        );
        let t_flange_sensor = req.t_flange_sensor.to_isometry();
        let lever_arm_mm = req.options.lever_arm_for(&req.fov);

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
                candidates.push(whole_arm_candidates(&req, p, &t_flange_sensor, &mut rng)?);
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
        let wj = whitened_jacobian(&state, &configs, &unknowns, &req.noise, &names)?;
        let everything = predicted_covariance(&wj, &req.identifiability)?;
        let undeterminable: Vec<HeldParam> = everything
            .held
            .iter()
            .map(|(unknown, reason)| HeldParam {
                unknown: *unknown,
                name: unknown.name(&names),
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
                Unknown::Param(ParamId::Kin(_)) => {
                    req.options.objective == Objective::ScpAndKinematics
                }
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
        for c in &candidates {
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
        let point_error = (req.options.objective == Objective::ScpAndKinematics)
            .then(|| PointErrorSetup::new(&req, &state, &names))
            .transpose()?;
        Ok(Prepared {
            request: req,
            state,
            names,
            candidates,
            offsets,
            space,
            undeterminable,
            lever_arm_mm,
            point_error,
        })
    }

    /// The candidates of placement `p` (radians).
    pub fn candidates(&self, p: usize) -> &[Vec<f64>] {
        &self.candidates[p]
    }

    /// The poses to add to placement `p`.
    pub fn quota(&self, p: usize) -> usize {
        self.request.placements[p].add
    }

    pub fn placements(&self) -> usize {
        self.candidates.len()
    }

    fn flat(&self, selection: &[Vec<usize>]) -> Vec<usize> {
        selection
            .iter()
            .enumerate()
            .flat_map(|(p, s)| s.iter().map(move |i| self.offsets[p] + i))
            .collect()
    }

    /// The design criterion (with the selection prior) of a selection: candidate indices per
    /// placement.
    pub fn criterion_value(&self, selection: &[Vec<usize>]) -> Option<f64> {
        self.space
            .value(&self.flat(selection), self.request.options.criterion)
    }

    /// The optimal selection: candidate indices per placement.
    pub fn select(&self) -> Result<(Vec<Vec<usize>>, Option<Design>), PlanError> {
        if self.space.quotas.iter().all(|q| *q == 0) {
            return Ok((vec![Vec::new(); self.placements()], None));
        }
        if let Some(pe) = &self.point_error {
            return Ok((pe.select(&self.request, &self.candidates)?, None));
        }
        let design = self.space.select(self.request.options.criterion)?;
        let mut out = vec![Vec::new(); self.placements()];
        for &i in &design.selected {
            let p = self.space.candidates[i].placement;
            out[p].push(i - self.offsets[p]);
        }
        Ok((out, Some(design)))
    }

    /// The plan of a selection (candidate indices per placement): ordered and predicted.
    pub fn plan_with(
        &self,
        selection: &[Vec<usize>],
        design: Option<&Design>,
    ) -> Result<Plan, PlanError> {
        let req = &self.request;
        let t_flange_sensor = req.t_flange_sensor.to_isometry();
        let mut placements = Vec::with_capacity(req.placements.len());
        let mut configs = Vec::new();
        for (p, r) in req.placements.iter().enumerate() {
            let chosen: Vec<Vec<f64>> = selection
                .get(p)
                .map(|s| {
                    s.iter()
                        .filter_map(|&i| self.candidates[p].get(i).cloned())
                        .collect()
                })
                .unwrap_or_default();
            let start = r.fixed_rad.last().unwrap_or(&r.taught_rad);
            let mut poses = r.fixed_rad.clone();
            poses.extend(order_for_short_travel(start, chosen));
            let could_see = grown_fov(
                &req.fov,
                req.options.fov_margin_mm,
                req.options.string_margin,
            );
            let visible = poses
                .iter()
                .map(|q| {
                    predicted_view(
                        &req.robot,
                        &t_flange_sensor,
                        &req.jig,
                        &r.t_base_jig,
                        &could_see,
                        q,
                    )
                    .is_ok()
                })
                .collect();
            configs.extend(poses.iter().map(|q| (p, q.clone())));
            placements.push(PlannedPlacement {
                name: r.name.clone(),
                t_base_jig: r.t_base_jig,
                travel_rad: path_travel(&poses[0], &poses[1..]),
                fixed: r.fixed_rad.len(),
                candidates: self.candidates[p].len(),
                visible,
                poses_rad: poses,
            });
        }
        let point_error = self
            .point_error
            .as_ref()
            .map(|pe| pe.summarise(req, &self.candidates, selection))
            .transpose()?;
        let prediction = predict(
            &self.state,
            &configs,
            &req.params,
            &req.noise,
            &self.names,
            &req.identifiability,
            self.lever_arm_mm,
        )?;
        Ok(Plan {
            placements,
            prediction,
            criterion: req.options.criterion,
            objective: req.options.objective,
            lever_arm_mm: self.lever_arm_mm,
            undeterminable: self.undeterminable.clone(),
            design: design.map(|d| DesignSummary {
                greedy_value: d.greedy_value,
                value: d.value,
                swaps: d.swaps,
                rounds: d.rounds,
            }),
            point_error,
        })
    }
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
        extraction: &crate::core::profile::ExtractionSettings::default(),
        gate: &FivePointTolerances::default(),
        sensor_sigma_mm: req.noise.sensor_sigma_mm,
    };
    let max_draws = p.candidates.saturating_mul(req.options.draws_per_candidate);
    let drawn = draw_viewpoints(
        &ctx,
        &ViewpointRanges::default(),
        p.candidates,
        p.add,
        max_draws,
        rng,
    )
    .map_err(|e| placement_error(p, e.to_string()))?;
    Ok(drawn.into_iter().map(|v| v.joints_rad).collect())
}

/// Plans: candidates, selection, order, prediction.
pub fn plan(request: &PlanRequest) -> Result<Plan, PlanError> {
    let prepared = Prepared::new(request)?;
    let (selection, design) = prepared.select()?;
    prepared.plan_with(&selection, design.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};
    use rand::seq::SliceRandom;

    /// The planning request of the default simulated cell: its taught poses, the jig where the
    /// nominal model puts it from the cell's `t_sensor_jig_at_taught`, wrist moves.
    fn request(cell: &SimCell, add: usize, candidates: usize) -> PlanRequest {
        let n = cell.robot_nominal.joint_count();
        let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
        PlanRequest {
            robot: cell.robot_nominal.clone(),
            t_flange_sensor: cell.t_flange_sensor_nominal,
            jig: cell.jig_nominal.clone(),
            fov: cell.fov,
            joint_min_rad: vec![-3.0; n],
            joint_max_rad: vec![3.0; n],
            noise: NoiseModel::default(),
            params: ParamId::SENSOR_ALL.to_vec(),
            options: PlanOptions::default(),
            identifiability: IdentifiabilityOptions::default(),
            priors: PriorOptions::default(),
            estimate_jig: false,
            placements: cell
                .config
                .placements
                .iter()
                .zip(&cell.truth.placements)
                .enumerate()
                .map(|(i, (c, t))| {
                    let taught = t.taught_joints_rad.clone();
                    let t_base_jig = cell.robot_nominal.t_base_flange(&taught).unwrap()
                        * t_flange_sensor
                        * c.t_sensor_jig_at_taught.to_isometry();
                    PlacementRequest {
                        name: c.name.clone(),
                        t_base_jig,
                        fixed_rad: vec![taught.clone()],
                        taught_rad: taught,
                        add,
                        moved_joints: vec![3, 4, 5],
                        range_rad: [6.0f64, 6.0, 20.0].map(f64::to_radians).to_vec(),
                        candidates,
                        seed: 10 + i as u64,
                        whole_arm: false,
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn a_plan_has_the_taught_pose_first_and_only_visible_poses_within_limits() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let req = request(&cell, 6, 120);
        let plan = plan(&req).unwrap();
        assert_eq!(plan.placements.len(), 3);
        for (p, r) in plan.placements.iter().zip(&req.placements) {
            assert_eq!(p.poses_rad.len(), 7);
            assert_eq!(p.poses_rad[0], r.taught_rad);
            assert!(p.visible.iter().all(|v| *v), "{:?}", p.visible);
            for q in &p.poses_rad {
                for (j, v) in q.iter().enumerate() {
                    assert!(*v >= req.joint_min_rad[j] && *v <= req.joint_max_rad[j]);
                }
                // Only the wrist moves.
                assert_eq!(q[..3], r.taught_rad[..3]);
            }
        }
        let pred = &plan.prediction;
        assert_eq!(pred.poses, 21);
        assert!(pred.sensor_std.iter().all(|s| s.is_some()));
        assert!(pred.condition_number.is_finite() && pred.condition_number > 1.0);
        let design = plan.design.as_ref().unwrap();
        assert!(design.value <= design.greedy_value);
    }

    #[test]
    fn the_plan_beats_random_selections_from_the_same_candidates() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let prepared = Prepared::new(&request(&cell, 6, 200)).unwrap();
        let (selection, _) = prepared.select().unwrap();
        let planned = prepared.criterion_value(&selection).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut random: Vec<f64> = (0..40)
            .map(|_| {
                let s: Vec<Vec<usize>> = (0..prepared.placements())
                    .map(|p| {
                        let mut idx: Vec<usize> = (0..prepared.candidates(p).len()).collect();
                        idx.shuffle(&mut rng);
                        idx.truncate(prepared.quota(p));
                        idx
                    })
                    .collect();
                prepared.criterion_value(&s).unwrap()
            })
            .collect();
        random.sort_by(f64::total_cmp);
        assert!(
            planned < random[0],
            "planned {planned} vs best random {}",
            random[0]
        );
    }

    #[test]
    fn bad_inputs_get_named_errors() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        // A taught pose that does not see the jig.
        let mut req = request(&cell, 6, 50);
        req.placements[1].t_base_jig.translation.vector.z += 2000.0;
        match plan(&req) {
            Err(PlanError::Candidates {
                placement,
                source: CandidateError::TaughtNotVisible(_),
            }) => assert_eq!(placement, "B"),
            other => panic!("{other:?}"),
        }
        // No feasible candidate: moves so large that none keeps the jig in view.
        let mut req = request(&cell, 6, 20);
        req.placements[0].range_rad = vec![3.0; 3];
        req.options.draws_per_candidate = 1;
        req.options.fov_margin_mm = 60.0;
        assert!(matches!(
            plan(&req),
            Err(PlanError::Candidates {
                source: CandidateError::NoFeasibleCandidate { .. },
                ..
            })
        ));
        // The taught pose outside the limits.
        let mut req = request(&cell, 6, 20);
        req.joint_max_rad[4] = req.placements[2].taught_rad[4] - 0.1;
        assert!(matches!(
            plan(&req),
            Err(PlanError::Candidates {
                source: CandidateError::TaughtOutsideLimits { joint: 5 },
                ..
            })
        ));
        let mut req = request(&cell, 6, 20);
        req.placements.clear();
        assert_eq!(plan(&req), Err(PlanError::NoPlacements));
        let mut req = request(&cell, 6, 20);
        req.placements[0].fixed_rad.clear();
        assert!(matches!(plan(&req), Err(PlanError::Placement { .. })));
    }

    /// `moved_joints = "all"` with the `scp-and-kinematics` objective: whole-arm candidates,
    /// the selection minimising the predicted point error, whose curve falls with the poses,
    /// and the campaign size that reaches a target the plan itself reached.
    #[test]
    fn whole_arm_plan_predicts_the_point_error_and_the_campaign_it_takes() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let mut req = request(&cell, 5, 40);
        for p in &mut req.placements {
            p.whole_arm = true;
        }
        req.options.objective = Objective::ScpAndKinematics;
        let plan = plan(&req).unwrap();
        let pe = plan.point_error.clone().expect("a point-error prediction");
        assert_eq!(pe.workspace_poses, 3, "the taught poses");
        assert!(pe.predicted_mm > 0.0 && pe.predicted_mm <= pe.scp_only_mm * (1.0 + 1e-9));
        let last = pe.curve.last().unwrap();
        assert_eq!((last.placements, last.poses_per_placement), (3, 6));
        assert!((last.predicted_mm - pe.predicted_mm).abs() < 1e-9 * pe.predicted_mm);
        let first_full = pe.curve.iter().find(|c| c.placements == 3).unwrap();
        assert!(last.predicted_mm <= first_full.predicted_mm);
        assert!(pe.needed.is_none(), "no target, no answer");
        for (p, r) in plan.placements.iter().zip(&req.placements) {
            assert_eq!(p.poses_rad.len(), 6);
            assert_eq!(p.poses_rad[0], r.taught_rad);
            // Whole-arm: some pose moves a base or shoulder joint.
            assert!(p.poses_rad[1..]
                .iter()
                .any(|q| (q[0] - r.taught_rad[0]).abs() > 1e-3
                    || (q[1] - r.taught_rad[1]).abs() > 1e-3));
        }
        req.options.target_point_error_mm = Some(last.predicted_mm);
        let again = plan_again(&req);
        let needed = again.needed.expect("the plan's own figure is reachable");
        assert!(needed.predicted_mm <= last.predicted_mm);
        req.options.target_point_error_mm = Some(-1.0);
        assert!(matches!(super::plan(&req), Err(PlanError::Options(_))));
    }

    fn plan_again(req: &PlanRequest) -> PointErrorPlan {
        plan(req).unwrap().point_error.unwrap()
    }

    #[test]
    fn wrist_moves_cannot_determine_upper_arm_errors_and_the_plan_says_so() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let mut req = request(&cell, 4, 60);
        let a2 = crate::core::robot::KinParam::parse("a2", 6).unwrap();
        req.params.push(ParamId::Kin(a2));
        req.options.objective = Objective::ScpAndKinematics;
        let plan = plan(&req).unwrap();
        assert!(plan
            .undeterminable
            .iter()
            .any(|h| h.unknown == Unknown::Param(ParamId::Kin(a2))));
        assert!(plan
            .prediction
            .held
            .iter()
            .any(|h| h.unknown == Unknown::Param(ParamId::Kin(a2))));
        assert!(plan.prediction.sensor_std.iter().all(|s| s.is_some()));
    }
}

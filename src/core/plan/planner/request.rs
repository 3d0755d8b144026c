//! What the planner is asked (placements, the model, the options), the checks of a request
//! before anything is drawn, and why a plan can fail.

use super::super::candidates::CandidateError;
use super::super::design::DesignError;
use super::super::point_error::PointErrorError;
use super::super::predict::PredictError;
use super::super::workspace::WorkspaceBoxError;
use super::options::{PlanOptions, PlanOptionsError, MAX_CANDIDATES, MAX_PLACEMENTS, MAX_POSES};
use crate::core::fov::SensorFov;
use crate::core::identify::ml::{MlError, NoiseModel};
use crate::core::identify::observability::{IdentifiabilityOptions, ObservabilityError};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use crate::core::jig::Jig;
use crate::core::pose::{Iso3, PoseParams};
use crate::core::robot::RobotModel;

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
    Options(#[from] PlanOptionsError),
    #[error("joint limits do not match the robot")]
    Limits,
    #[error("workspace_box: {0}")]
    WorkspaceBox(#[from] WorkspaceBoxError),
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

pub(super) fn placement_error(p: &PlacementRequest, message: impl Into<String>) -> PlanError {
    PlanError::Placement {
        placement: p.name.clone(),
        message: message.into(),
    }
}

pub(super) fn validate(req: &PlanRequest) -> Result<(), PlanError> {
    if req.placements.is_empty() {
        return Err(PlanError::NoPlacements);
    }
    req.options.validate()?;
    let n = req.robot.joint_count();
    if req.joint_min_rad.len() != n || req.joint_max_rad.len() != n {
        return Err(PlanError::Limits);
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

//! The planner's settings (the `[plan]` section of the daemon's configuration) and their
//! validation, with the sizes it accepts.

use super::super::design::Criterion;
use super::super::viewpoints::{ViewpointError, ViewpointRanges};
use super::super::workspace::{WorkspaceBox, WorkspaceBoxError};
use crate::core::fov::SensorFov;
use serde::{Deserialize, Serialize};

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
    /// `scp-and-kinematics`: where the cell scans as a box in the base frame (drawn scan
    /// poses, [`super::super::workspace`]); with `workspace_poses_deg` too, both are used.
    pub workspace_box: Option<WorkspaceBox>,
    /// The ranges whole-arm viewpoints (`moved_joints = "all"`) are drawn from.
    pub viewpoints: ViewpointRanges,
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
            workspace_box: None,
            viewpoints: ViewpointRanges::default(),
        }
    }
}

impl PlanOptions {
    /// The lever arm in use for `fov`, mm.
    pub fn lever_arm_for(&self, fov: &SensorFov) -> f64 {
        self.lever_arm_mm
            .unwrap_or(0.5 * (fov.z_min_mm + fov.z_max_mm))
    }

    /// Every check that needs nothing but the options (the box's reachability needs the
    /// robot: [`super::super::workspace::box_poses`]).
    pub fn validate(&self) -> Result<(), PlanOptionsError> {
        let bad = |field: &str, message: &str| {
            Err(PlanOptionsError {
                field: field.to_string(),
                message: message.to_string(),
            })
        };
        if let Some(l) = self.lever_arm_mm {
            if !(l.is_finite() && l > 0.0) {
                return bad("lever_arm_mm", "must be a positive number");
            }
        }
        if !(self.fov_margin_mm.is_finite() && self.fov_margin_mm >= 0.0) {
            return bad("fov_margin_mm", "must be zero or positive");
        }
        if !(self.string_margin.is_finite() && (0.0..0.4).contains(&self.string_margin)) {
            return bad("string_margin", "must be in [0, 0.4)");
        }
        if self.exchange_rounds > 1000 {
            return bad("exchange_rounds", "must be at most 1000");
        }
        if !(1..=10_000).contains(&self.draws_per_candidate) {
            return bad("draws_per_candidate", "must be in 1..=10000");
        }
        let finite = |v: &f64| v.is_finite();
        if self.workspace_poses_deg.len() > MAX_POSES
            || !self.workspace_poses_deg.iter().flatten().all(finite)
        {
            return bad(
                "workspace_poses_deg",
                "at most 1000 entries of finite numbers",
            );
        }
        if self.workspace_points_yz_mm.len() > MAX_POSES
            || !self.workspace_points_yz_mm.iter().flatten().all(finite)
        {
            return bad(
                "workspace_points_yz_mm",
                "at most 1000 entries of finite numbers",
            );
        }
        if let Some(t) = self.target_point_error_mm {
            if !(t.is_finite() && t > 0.0) {
                return bad("target_point_error_mm", "must be a positive number");
            }
        }
        if let Some(b) = &self.workspace_box {
            b.validate().map_err(|e| match e {
                WorkspaceBoxError::Invalid { field, message } => PlanOptionsError {
                    field: format!("workspace_box.{field}"),
                    message,
                },
                other => PlanOptionsError {
                    field: "workspace_box".into(),
                    message: other.to_string(),
                },
            })?;
        }
        check_viewpoint_ranges(&self.viewpoints).map_err(|e| PlanOptionsError {
            field: "viewpoints".into(),
            message: match e {
                ViewpointError::Ranges(m) => m.to_string(),
                other => other.to_string(),
            },
        })
    }
}

/// A bad `[plan]` setting: the field (relative to `[plan]`, dotted) and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct PlanOptionsError {
    pub field: String,
    pub message: String,
}

/// [`super::super::viewpoints`]'s own check of the ranges (the one the draw makes).
fn check_viewpoint_ranges(ranges: &ViewpointRanges) -> Result<(), ViewpointError> {
    ranges.validate()
}

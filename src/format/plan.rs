//! The plan file (`protocol/plan.md`): the poses a campaign will measure and the accuracy they
//! predict, in millimetres and degrees. `scpcal plan --json` prints it; the daemon stores it as
//! `campaigns/<id>/plan.json`.

use crate::core::identify::ml::HeldParam;
use crate::core::plan::{Criterion, Objective, Plan};
use crate::core::pose::{Pose6, POSE_CONVENTION};
use serde::{Deserialize, Serialize};

/// The value of the `format` field.
pub const FORMAT_TAG: &str = "scpcal.plan/1";
/// Largest plan file read, bytes.
pub const MAX_PLAN_BYTES: usize = 16 << 20;

/// Where a placement's jig pose came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JigPoseSource {
    /// `t_sensor_jig_at_taught` in the configuration.
    Configured,
    /// The built-in simulated cell's placement of the same name (or index).
    SimulatedCell,
    /// The documented default: centred in the field of view at mid stand-off.
    Default,
    /// Estimated from the measurement of the placement's first sample.
    Measured,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    pub format: String,
    /// Always `trans-rz-ry-rx` (the `t_base_jig` poses).
    pub pose_convention: String,
    pub campaign: String,
    /// When the plan was made: `offline`, `preflight`, or `after <sample id>`.
    pub stage: String,
    pub criterion: Criterion,
    pub objective: Objective,
    /// mm per radian that turns SCP angles into lengths in the A-criterion.
    pub lever_arm_mm: f64,
    pub noise: PlanNoise,
    pub placements: Vec<PlanPlacement>,
    pub prediction: PlanFilePrediction,
    /// `scp-and-kinematics` only: the predicted point error over the workspace.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_error: Option<PointErrorEntry>,
}

/// The predicted point error of a plan, mm: RMS over the workspace's points after the best
/// rigid alignment, of a MAP estimate of the SCP and every DH parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointErrorEntry {
    pub workspace_poses: usize,
    pub workspace_points_per_pose: usize,
    /// How many of `workspace_poses` are scan poses drawn in `[plan.workspace_box]` and
    /// reached, of how many drawn (both 0 without a box; absent in older files).
    #[serde(default)]
    pub workspace_from_box: usize,
    #[serde(default)]
    pub workspace_box_drawn: usize,
    /// The whole plan: the mean over cells drawn from the priors.
    pub predicted_mm: f64,
    /// Its 90 % quantile over cells (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p90_mm: Option<f64>,
    /// The same poses with only the SCP identified.
    pub scp_only_mm: f64,
    pub target_point_error_mm: Option<f64>,
    /// The smallest campaign predicted to reach the target at 90 % confidence (`null`: none
    /// up to this plan's size, or no target).
    pub needed: Option<CampaignSizeEntry>,
    /// The first `placements` placements with the first `poses_per_placement` poses each (in
    /// the order the design chose them).
    pub curve: Vec<CampaignSizeEntry>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSizeEntry {
    pub placements: usize,
    pub poses_per_placement: usize,
    pub predicted_mm: f64,
    /// The 90 % quantile over cells (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p90_mm: Option<f64>,
}

impl From<&crate::core::plan::whole_arm::CampaignSize> for CampaignSizeEntry {
    fn from(c: &crate::core::plan::whole_arm::CampaignSize) -> Self {
        CampaignSizeEntry {
            placements: c.placements,
            poses_per_placement: c.poses_per_placement,
            predicted_mm: c.predicted_mm,
            p90_mm: Some(c.p90_mm),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanNoise {
    pub sensor_sigma_mm: f64,
    pub joint_sigma_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanPlacement {
    pub name: String,
    pub jig_pose_source: JigPoseSource,
    /// The jig pose the plan assumes, `trans-rz-ry-rx`, mm/deg.
    pub t_base_jig: Pose6,
    /// How many of `poses_deg` were given (taught or measured); the rest were chosen.
    pub fixed: usize,
    /// Candidates drawn for this placement (0 when none was chosen).
    pub candidates: usize,
    /// Joint readings, degrees, in the order they are measured.
    pub poses_deg: Vec<Vec<f64>>,
    /// Whether the nominal model predicts each pose to see all five strings.
    pub visible: Vec<bool>,
    /// Largest-joint travel along the poses, degrees.
    pub travel_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFilePrediction {
    pub poses: usize,
    /// Predicted std of each identified parameter (jig poses left out).
    pub params: Vec<ParamEntry>,
    /// `null` when a selected translation component cannot be determined.
    pub sensor_origin_std_mm: Option<f64>,
    pub sensor_combined_std_mm: Option<f64>,
    /// `null` when infinite.
    pub condition_number: Option<f64>,
    /// Parameters these poses leave at nominal, and why.
    pub held: Vec<HeldEntry>,
    /// Parameters not even all candidates could determine (left out of the selection).
    pub undeterminable: Vec<HeldEntry>,
    pub target_sensor_std_mm: Option<f64>,
    /// Set when the plan cannot reach the target.
    pub warning: Option<String>,
    /// The selection's criterion values (with its prior), `null` when nothing was chosen.
    pub design: Option<DesignEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamEntry {
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub std: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeldEntry {
    pub name: String,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignEntry {
    pub greedy_value: f64,
    pub value: f64,
    pub swaps: usize,
    pub rounds: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanFileError {
    #[error("plan file is {len} bytes, larger than the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("plan file: {0}")]
    Json(String),
    #[error("plan file: format is `{0}`, expected `{FORMAT_TAG}`")]
    WrongFormat(String),
    #[error("plan file: pose_convention is `{0}`, expected `{POSE_CONVENTION}`")]
    WrongConvention(String),
    #[error("plan file: placement {placement}: {message}")]
    Placement { placement: String, message: String },
    #[error("plan file: a number is not finite")]
    NotFinite,
}

fn held(h: &HeldParam) -> HeldEntry {
    HeldEntry {
        name: h.name.clone(),
        reason: h.reason.to_string(),
    }
}

/// Degrees to 1e-9 (the radian round trip turns 30 into 29.999999999999996).
fn round_deg(v: f64) -> f64 {
    (v * 1e9).round() / 1e9
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// What the file says besides the plan itself.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanContext {
    pub campaign: String,
    pub stage: String,
    pub noise: PlanNoise,
    pub sources: Vec<JigPoseSource>,
    pub target_sensor_std_mm: Option<f64>,
}

impl PlanFile {
    pub fn new(plan: &Plan, context: &PlanContext) -> PlanFile {
        let p = &plan.prediction;
        PlanFile {
            format: FORMAT_TAG.into(),
            pose_convention: POSE_CONVENTION.into(),
            campaign: context.campaign.clone(),
            stage: context.stage.clone(),
            criterion: plan.criterion,
            objective: plan.objective,
            lever_arm_mm: plan.lever_arm_mm,
            noise: context.noise,
            placements: plan
                .placements
                .iter()
                .enumerate()
                .map(|(i, pl)| PlanPlacement {
                    name: pl.name.clone(),
                    jig_pose_source: context
                        .sources
                        .get(i)
                        .copied()
                        .unwrap_or(JigPoseSource::Default),
                    t_base_jig: Pose6::from_isometry(&pl.t_base_jig),
                    fixed: pl.fixed,
                    candidates: pl.candidates,
                    poses_deg: pl
                        .poses_rad
                        .iter()
                        .map(|q| q.iter().map(|v| round_deg(v.to_degrees())).collect())
                        .collect(),
                    visible: pl.visible.clone(),
                    travel_deg: pl.travel_rad.to_degrees(),
                })
                .collect(),
            prediction: PlanFilePrediction {
                poses: p.poses,
                params: p
                    .params
                    .iter()
                    .map(|s| ParamEntry {
                        name: s.name.clone(),
                        unit: s.unit().into(),
                        std: s.std,
                    })
                    .collect(),
                sensor_origin_std_mm: p.sensor_origin_std_mm,
                sensor_combined_std_mm: p.sensor_combined_std_mm,
                condition_number: finite(p.condition_number),
                held: p.held.iter().map(held).collect(),
                undeterminable: plan.undeterminable.iter().map(held).collect(),
                target_sensor_std_mm: context.target_sensor_std_mm,
                warning: context
                    .target_sensor_std_mm
                    .and_then(|t| p.target_warning(t)),
                design: plan.design.as_ref().map(|d| DesignEntry {
                    greedy_value: d.greedy_value,
                    value: d.value,
                    swaps: d.swaps,
                    rounds: d.rounds,
                }),
            },
            point_error: plan.point_error.as_ref().map(|e| PointErrorEntry {
                workspace_poses: e.workspace_poses,
                workspace_points_per_pose: e.workspace_points,
                workspace_from_box: e.workspace_from_box,
                workspace_box_drawn: e.workspace_box_drawn,
                predicted_mm: e.predicted_mm,
                p90_mm: Some(e.p90_mm),
                scp_only_mm: e.scp_only_mm,
                target_point_error_mm: e.target_mm,
                needed: e.needed.as_ref().map(CampaignSizeEntry::from),
                curve: e.curve.iter().map(CampaignSizeEntry::from).collect(),
            }),
        }
    }

    pub fn to_json_string(&self) -> Result<String, PlanFileError> {
        self.validate()?;
        serde_json::to_string_pretty(self).map_err(|e| PlanFileError::Json(e.to_string()))
    }

    pub fn from_json_str(text: &str) -> Result<PlanFile, PlanFileError> {
        if text.len() > MAX_PLAN_BYTES {
            return Err(PlanFileError::TooLarge {
                len: text.len(),
                max: MAX_PLAN_BYTES,
            });
        }
        let file: PlanFile =
            serde_json::from_str(text).map_err(|e| PlanFileError::Json(e.to_string()))?;
        file.validate()?;
        Ok(file)
    }

    fn validate(&self) -> Result<(), PlanFileError> {
        if self.format != FORMAT_TAG {
            return Err(PlanFileError::WrongFormat(self.format.clone()));
        }
        if self.pose_convention != POSE_CONVENTION {
            return Err(PlanFileError::WrongConvention(self.pose_convention.clone()));
        }
        if let Some(e) = &self.point_error {
            let finite = [e.predicted_mm, e.scp_only_mm]
                .into_iter()
                .chain(e.target_point_error_mm)
                .chain(e.p90_mm)
                .chain(
                    e.needed
                        .iter()
                        .flat_map(|c| [Some(c.predicted_mm), c.p90_mm])
                        .flatten(),
                )
                .chain(
                    e.curve
                        .iter()
                        .flat_map(|c| [Some(c.predicted_mm), c.p90_mm])
                        .flatten(),
                )
                .all(f64::is_finite);
            if !finite {
                return Err(PlanFileError::Json(
                    "point_error: every figure must be a finite number".into(),
                ));
            }
        }
        for p in &self.placements {
            let bad = |message: &str| PlanFileError::Placement {
                placement: p.name.clone(),
                message: message.into(),
            };
            if p.visible.len() != p.poses_deg.len() || p.fixed > p.poses_deg.len() {
                return Err(bad("visible and fixed must match poses_deg"));
            }
            let joints = p.poses_deg.first().map_or(0, Vec::len);
            if p.poses_deg.iter().any(|q| q.len() != joints) {
                return Err(bad("every pose must have the same number of joints"));
            }
            if !p.t_base_jig.is_finite()
                || !p.travel_deg.is_finite()
                || p.poses_deg.iter().flatten().any(|v| !v.is_finite())
            {
                return Err(PlanFileError::NotFinite);
            }
        }
        let pr = &self.prediction;
        let numbers = [
            self.lever_arm_mm,
            self.noise.sensor_sigma_mm,
            self.noise.joint_sigma_deg,
        ]
        .into_iter()
        .chain(pr.params.iter().map(|p| p.std))
        .chain(pr.sensor_origin_std_mm)
        .chain(pr.sensor_combined_std_mm)
        .chain(pr.condition_number)
        .chain(pr.target_sensor_std_mm);
        if numbers.into_iter().any(|v| !v.is_finite()) {
            return Err(PlanFileError::NotFinite);
        }
        Ok(())
    }
}

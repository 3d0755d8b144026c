//! The `[campaigns.<name>]` tables as written: placements with explicit poses or a `generate`
//! table (poses planned around a taught pose). Checked by [`super::campaigns`].

use crate::core::pose::Pose6;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCampaign {
    pub placements: Vec<RawPlacement>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlacement {
    pub name: String,
    /// Explicit poses, joint readings in degrees.
    #[serde(default)]
    pub poses: Option<Vec<Vec<f64>>>,
    /// Or poses generated around a taught pose.
    #[serde(default)]
    pub generate: Option<RawGenerate>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGenerate {
    /// The taught pose, degrees.
    pub taught: Vec<f64>,
    /// Joints (1-based) moved around it, or `"all"`: whole-arm viewpoints around the jig
    /// reached by inverse kinematics (then no `range_deg`).
    pub moved_joints: MovedJoints,
    /// Half-range of each moved joint, degrees.
    #[serde(default)]
    pub range_deg: Vec<f64>,
    /// Poses to measure.
    pub count: usize,
    /// Candidates drawn before the plan picks `count` of them.
    #[serde(default = "default_candidates")]
    pub candidates: usize,
    #[serde(default)]
    pub seed: u64,
    /// Where the jig sits as seen by the sensor at the taught pose (`t_sensor_jig`,
    /// trans-rz-ry-rx, mm/deg), for planning before anything is measured. Absent: the built-in
    /// simulated cell's placement of the same name (else index), else the jig centred in the
    /// field of view at mid stand-off. The daemon replaces it by the measured pose.
    #[serde(default)]
    pub t_sensor_jig_at_taught: Option<Pose6>,
}

/// `moved_joints`: a list of 1-based joints, or `"all"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MovedJoints {
    List(Vec<usize>),
    Named(WholeArm),
}

/// The one name `moved_joints` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WholeArm {
    #[serde(rename = "all")]
    All,
}

fn default_candidates() -> usize {
    500
}

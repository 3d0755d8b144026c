//! The validated, typed settings the daemon runs on (stage two's output), built by
//! [`Settings::from_raw`] in [`super::validate`].

use super::raw::{CampaignDefaults, NoiseFigures, RawLinks};
use super::{KinematicsMode, Method};
use crate::core::fov::SensorFov;
use crate::core::identify::ml::{NoiseModel, RobustLoss};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use crate::core::jig::Jig;
use crate::core::plan::PlanOptions;
use crate::core::pose::{Pose6, PoseParams};
use crate::core::profile::ExtractionSettings;
use crate::core::robot::RobotModel;
use crate::core::sim::SimConfig;
use crate::daemon::operator::OperatorSettings;
use crate::daemon::plc::modbus::ModbusSettings;
use crate::daemon::plc::opcua::OpcuaSettings;
use crate::devices::robot::MotionLimits;
use crate::report::verdict::AcceptanceCriteria;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// How a placement's poses are obtained.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseSource {
    Explicit(Vec<Vec<f64>>),
    Generated(GenerateSettings),
}

#[derive(Debug, Clone, PartialEq)]
pub struct GenerateSettings {
    pub taught_deg: Vec<f64>,
    /// Whole-arm viewpoints (`moved_joints = "all"`); `moved_joints` is then empty.
    pub whole_arm: bool,
    pub moved_joints: Vec<usize>,
    pub range_deg: Vec<f64>,
    pub count: usize,
    pub candidates: usize,
    pub seed: u64,
    pub t_sensor_jig_at_taught: Option<Pose6>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlacementSettings {
    pub name: String,
    pub poses: PoseSource,
}

/// The validated settings the daemon runs on: every field is checked, nothing of the file is
/// kept beyond what is typed here (the links stay in their documented form because the device
/// seams build their clients from it; `from_raw` has built them once to prove it can).
#[derive(Debug, Clone)]
pub struct Settings {
    pub robot_nominal: RobotModel,
    pub limits: MotionLimits,
    pub speed_percent: f64,
    pub jig: Jig,
    pub t_flange_sensor_nominal: PoseParams,
    pub fov: SensorFov,
    pub extraction: ExtractionSettings,
    pub links: RawLinks,
    pub operator: OperatorSettings,
    /// `[modbus]`, when enabled.
    pub modbus: Option<ModbusSettings>,
    /// `[opcua]`, when enabled (only in a build with the `opcua` feature).
    pub opcua: Option<OpcuaSettings>,
    pub state_dir: PathBuf,
    pub noise: NoiseFigures,
    pub method: Method,
    pub params: Vec<ParamId>,
    /// ML only: the robust loss of the identification.
    pub robust: RobustLoss,
    /// ML only: estimate the jig's string geometry too.
    pub estimate_jig: bool,
    /// Preflight refuses a plan predicting a worse SCP origin std than this, mm.
    pub target_sensor_std_mm: Option<f64>,
    /// Measure anyway when the plan misses the target.
    pub allow_poor_plan: bool,
    /// Which kinematic parameters the identification estimates.
    pub kinematics: KinematicsMode,
    /// The priors of a MAP identification; `None`: maximum likelihood.
    pub priors: Option<PriorOptions>,
    /// The campaign `start` runs by default, retakes, quality gate.
    pub campaign: CampaignDefaults,
    pub campaigns: BTreeMap<String, Vec<PlacementSettings>>,
    /// How generated poses are chosen.
    pub plan: PlanOptions,
    pub sim: SimConfig,
    /// `[acceptance]`: the verdict's criteria.
    pub acceptance: AcceptanceCriteria,
    /// `[verify]`: the verification test's false-alarm rate and limits.
    pub verify: crate::core::verify::VerifyOptions,
    /// `[verify] every`, `at`, `unattended`: the checks the daemon runs on its own.
    pub verify_schedule: super::raw_verify::VerifySchedule,
}

impl Settings {
    /// The noise figures as the estimator takes them.
    pub fn noise_model(&self) -> NoiseModel {
        NoiseModel {
            sensor_sigma_mm: self.noise.sensor_sigma_mm,
            joint_sigma_rad: self.noise.joint_sigma_deg.to_radians(),
        }
    }
}

//! The file as written (stage one): serde structs mirroring `scpcal.toml` section by section,
//! unknown keys refused, defaults filled in. Nothing here checks more than one field; that is
//! [`super::validate`]'s job. The campaign tables are in [`super::raw_campaign`].

use super::raw_campaign::RawCampaign;
use super::{KinematicsMode, Method};
use crate::core::fov::SensorFov;
use crate::core::identify::prior::PriorOptions;
use crate::core::plan::PlanOptions;
use crate::core::pose::Pose6;
use crate::core::profile::ExtractionSettings;
use crate::core::robot::{DhConvention, DhJointDeg};
use crate::core::sim::SimConfig;
use crate::daemon::operator::OperatorConfig;
use crate::daemon::plc::modbus::ModbusConfig;
use crate::daemon::plc::opcua::OpcuaConfig;
use crate::devices::robot::RobotLinkConfig;
use crate::devices::sensor::SensorLinkConfig;
use crate::report::verdict::AcceptanceCriteria;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    pub robot: RawRobot,
    pub jig: RawJig,
    pub sensor: RawSensor,
    pub state: RawState,
    /// How the daemon reaches the robot controller and the sensor.
    pub links: RawLinks,
    #[serde(default)]
    pub operator: OperatorConfig,
    /// The PLC's Modbus TCP register map (`protocol/modbus.md`); off by default.
    #[serde(default)]
    pub modbus: ModbusConfig,
    /// The OPC UA server (`protocol/opcua.md`); off by default, and refused when enabled on a
    /// build without the `opcua` feature.
    #[serde(default)]
    pub opcua: OpcuaConfig,
    #[serde(default)]
    pub noise: NoiseFigures,
    #[serde(default)]
    pub estimator: RawEstimator,
    #[serde(default)]
    pub campaign: CampaignDefaults,
    #[serde(default)]
    pub campaigns: BTreeMap<String, RawCampaign>,
    /// How generated poses are chosen (`core::plan`).
    #[serde(default)]
    pub plan: PlanOptions,
    /// The simulated cell `mock-cell` and `demo` serve (absent: the built-in default cell).
    #[serde(default)]
    pub sim: Option<SimConfig>,
    /// When a result is good enough to accept, and `verify`'s threshold.
    #[serde(default)]
    pub acceptance: AcceptanceCriteria,
    /// `ctl verify`'s statistical test (`core::verify`) and the scheduled checks.
    #[serde(default)]
    pub verify: super::raw_verify::RawVerify,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    pub convention: DhConvention,
    /// Nominal DH parameters, mm and degrees, base to flange.
    pub joints: Vec<DhJointDeg>,
    /// Software joint limits, degrees; no move outside them ever reaches the controller.
    pub joint_min_deg: Vec<f64>,
    pub joint_max_deg: Vec<f64>,
    /// Speed cap for every move, percent of the controller's maximum.
    pub max_speed_percent: f64,
    /// Speed used for calibration moves (at most `max_speed_percent`).
    #[serde(default = "default_speed")]
    pub speed_percent: f64,
}

fn default_speed() -> f64 {
    10.0
}

/// `[jig]`: the same shape as a dataset's `jig` (the nominal prism, optionally its measured
/// strings keyed `A Bp B Cp C`, each `[from, to]` in `{J}`, mm).
pub type RawJig = crate::format::dataset::JigFile;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensor {
    /// Must be `trans-rz-ry-rx`: stated so that nobody reads the pose in another convention.
    pub pose_convention: String,
    /// Nominal `t_flange_sensor`, mm and degrees.
    pub nominal: Pose6,
    #[serde(default)]
    pub fov: SensorFov,
    /// How the strings are found in a profile.
    #[serde(default)]
    pub extraction: ExtractionSettings,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLinks {
    pub robot: RobotLinkConfig,
    pub sensor: SensorLinkConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawState {
    /// Where campaigns, results and the active calibration live (systemd: `StateDirectory=`).
    pub directory: PathBuf,
}

/// The noise figures the estimator weights with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseFigures {
    /// Sensor noise per coordinate, mm.
    pub sensor_sigma_mm: f64,
    /// Joint-reading noise, degrees.
    pub joint_sigma_deg: f64,
}

impl Default for NoiseFigures {
    fn default() -> Self {
        NoiseFigures {
            sensor_sigma_mm: 0.05,
            joint_sigma_deg: 0.002,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawEstimator {
    pub method: Method,
    /// Parameters to identify: `x y z rx ry rz`, `theta<N>`, `d<N>`, `a<N>`, `alpha<N>`.
    pub params: Vec<String>,
    /// ML only: robust loss against bad samples, `none`, `huber:K` or `cauchy:K`.
    pub robust: String,
    /// ML only: also estimate the jig's string geometry (the drilled holes' positions).
    pub estimate_jig: bool,
    /// Preflight fails when the planned poses predict a worse SCP origin std than this, mm.
    pub target_sensor_std_mm: Option<f64>,
    /// Measure anyway when the plan predicts a worse SCP origin std than the target (the
    /// warning stays in the campaign's `plan.json`).
    pub allow_poor_plan: bool,
    /// Which kinematic parameters: `listed` (those in `params`), `none` (SCP only) or
    /// `select` (chosen on held-out placements, ML only).
    pub kinematics: KinematicsMode,
    /// ML only: maximum a posteriori with `priors` on every identified kinematic parameter
    /// (always so for `kinematics = "select"`).
    pub use_priors: bool,
    /// Prior std per class (angles degrees, lengths mm, optionally jig holes mm) with
    /// per-parameter overrides.
    pub priors: PriorOptions,
}

impl Default for RawEstimator {
    fn default() -> Self {
        RawEstimator {
            method: Method::Ml,
            params: Pose6::NAMES.iter().map(|s| s.to_string()).collect(),
            robust: "none".into(),
            estimate_jig: false,
            target_sensor_std_mm: None,
            allow_poor_plan: false,
            kinematics: KinematicsMode::Listed,
            use_priors: false,
            priors: PriorOptions::default(),
        }
    }
}

/// Settings shared by every campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CampaignDefaults {
    /// The campaign `start` runs when none is named.
    pub default: String,
    /// Retakes of a pose whose measurement fails the quality gate before it is skipped.
    pub retakes: u32,
    /// A sample is refused when the two `h1` estimates of its jig pose differ by more, mm.
    pub max_h1_disagreement_mm: f64,
}

impl CampaignDefaults {
    /// The quality gate these settings configure (`core::five_point::QualityGate`).
    pub fn quality_gate(&self) -> crate::core::five_point::QualityGate {
        crate::core::five_point::QualityGate {
            retakes: self.retakes,
            max_h1_disagreement_mm: self.max_h1_disagreement_mm,
        }
    }
}

impl Default for CampaignDefaults {
    fn default() -> Self {
        CampaignDefaults {
            default: "default".into(),
            retakes: 2,
            max_h1_disagreement_mm: 3.0,
        }
    }
}

//! The daemon's configuration file (`config/scpcal.toml` is the documented example).
//!
//! Two stages, as ripgrep does it: [`RawConfig`] mirrors the file exactly (serde, unknown keys
//! refused), then [`Settings::from_raw`] checks everything that involves more than one field and
//! builds the typed settings the daemon runs on. Every error names the file, the line and the
//! field (`scpcal.toml:42: campaigns.default.placements[1].poses[3]: joint 5 = 200° is outside
//! its limits [-120, 120]`).

use crate::core::fov::SensorFov;
use crate::core::identify::ml::{NoiseModel, RobustLoss};
use crate::core::identify::prior::{PriorError, PriorOptions};
use crate::core::identify::ParamId;
use crate::core::jig::{Jig, JigError};
use crate::core::plan::PlanOptions;
use crate::core::pose::{Pose6, PoseParams, POSE_CONVENTION};
use crate::core::profile::ExtractionSettings;
use crate::core::robot::{DhConvention, DhJoint, DhJointDeg, RobotModel};
use crate::core::sim::SimConfig;
use crate::daemon::operator::{OperatorConfig, OperatorSettings};
use crate::devices::robot::{AnyRobot, MotionLimits, MoveTarget, RobotLinkConfig};
use crate::devices::sensor::{self, SensorLinkConfig};
use crate::report::verdict::AcceptanceCriteria;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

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

/// Which estimator the campaign's identification uses (the same type as `scpcal solve
/// --method`).
pub use crate::solve::{KinematicsMode, Method};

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

impl RawEstimator {
    /// The kinematics mode and the priors the identification uses (`None`: maximum
    /// likelihood), checked against the parameter list and the robot.
    fn kinematic_model(
        &self,
        params: &[ParamId],
        robot: &RobotModel,
    ) -> Result<(KinematicsMode, Option<PriorOptions>), Problem> {
        let at = |field: &str| FieldPath::at(&[key("estimator"), key(field)]);
        if self.kinematics == KinematicsMode::None {
            if let Some(k) = params.iter().find(|p| matches!(p, ParamId::Kin(_))) {
                return Err((
                    at("params"),
                    format!("kinematics = \"none\" but `{k}` is a kinematic parameter"),
                ));
            }
        }
        let map = self.use_priors || self.kinematics == KinematicsMode::Select;
        if map && self.method != Method::Ml {
            let field = if self.use_priors {
                "use_priors"
            } else {
                "kinematics"
            };
            return Err((at(field), "applies to method = \"ml\" only".into()));
        }
        self.priors.validate(robot).map_err(|e| {
            let field = match &e {
                PriorError::NotPositive { name, .. } | PriorError::UnknownParam { name, .. }
                    if !["angle_std_deg", "length_std_mm", "jig_hole_std_mm"]
                        .contains(&name.as_str()) =>
                {
                    FieldPath::at(&[key("estimator"), key("priors"), key("per_param"), key(name)])
                }
                PriorError::NotPositive { name, .. } | PriorError::UnknownParam { name, .. } => {
                    FieldPath::at(&[key("estimator"), key("priors"), key(name)])
                }
            };
            (field, e.to_string())
        })?;
        Ok((self.kinematics, map.then(|| self.priors.clone())))
    }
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

impl Default for CampaignDefaults {
    fn default() -> Self {
        CampaignDefaults {
            default: "default".into(),
            retakes: 2,
            max_h1_disagreement_mm: 3.0,
        }
    }
}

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

/// One step of a path into the file: a key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathSeg {
    Key(String),
    Index(usize),
}

fn key(s: &str) -> PathSeg {
    PathSeg::Key(s.to_string())
}

/// A field path such as `campaigns.default.placements[1].poses[3]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FieldPath(pub Vec<PathSeg>);

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                PathSeg::Key(k) if i == 0 => write!(f, "{k}")?,
                PathSeg::Key(k) => write!(f, ".{k}")?,
                PathSeg::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

impl FieldPath {
    fn at(items: &[PathSeg]) -> Self {
        FieldPath(items.to_vec())
    }
}

/// A configuration error: which file, where, what.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {message}")]
    Read { file: String, message: String },
    #[error("{file}:{line}: {field}{sep}{message}", sep = if field.is_empty() { "" } else { ": " })]
    Invalid {
        file: String,
        /// 1-based line, 0 when unknown.
        line: usize,
        field: String,
        message: String,
    },
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<Settings, ConfigError> {
    parse(&load_text(path)?, &path.display().to_string())
}

/// A configuration file's text (UTF-8), unvalidated.
pub fn load_text(path: &Path) -> Result<String, ConfigError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ConfigError::Read {
        file: file.clone(),
        message: e.to_string(),
    })?;
    String::from_utf8(bytes).map_err(|e| ConfigError::Invalid {
        file,
        line: 0,
        field: String::new(),
        message: format!(
            "not UTF-8 (first bad byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })
}

/// Parses and validates configuration text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Settings, ConfigError> {
    // Fields and messages can quote the file's own keys and names: clipped, so that a
    // mangled file cannot make an error (and the log line showing it) as long as itself.
    let invalid = |line: usize, field: String, message: String| ConfigError::Invalid {
        file: file.to_string(),
        line,
        field: clip(&field, 200),
        message: clip(&message, 500),
    };
    let doc = toml_edit::ImDocument::parse(text).map_err(|e| {
        let line = e.span().map(|s| line_of(text, s.start)).unwrap_or(0);
        invalid(line, String::new(), first_line(e.message()))
    })?;
    let de = toml::Deserializer::new(text);
    let raw: RawConfig = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let line = inner.span().map(|s| line_of(text, s.start)).unwrap_or(0);
        let field = if field == "." { String::new() } else { field };
        invalid(line, field, first_line(inner.message()))
    })?;
    Settings::from_raw(raw).map_err(|(path, message)| {
        let line = span_of(&doc, &path.0)
            .map(|s| line_of(text, s))
            .unwrap_or(0);
        invalid(line, path.to_string(), message)
    })
}

/// At most `max` characters of `text`.
fn clip(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        Some((end, _)) => format!("{}...", &text[..end]),
        None => text.to_owned(),
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").trim().to_string()
}

fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Byte offset of the item at `path` in the document (the deepest part of it that exists).
fn span_of(doc: &toml_edit::ImDocument<&str>, path: &[PathSeg]) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best = None;
    for seg in path {
        let next = match seg {
            PathSeg::Key(k) => item.get(k.as_str()),
            PathSeg::Index(i) => item.get(*i),
        };
        match next {
            Some(n) => {
                item = n;
                if let Some(s) = item.span() {
                    best = Some(s.start);
                } else if let Some(s) = item
                    .as_table_like()
                    .and_then(|_| item.as_table())
                    .and_then(|t| t.span())
                {
                    best = Some(s.start);
                }
            }
            None => break,
        }
    }
    best
}

type Problem = (FieldPath, String);

fn finite(path: &[PathSeg], what: &str, v: f64) -> Result<(), Problem> {
    if v.is_finite() {
        Ok(())
    } else {
        Err((
            FieldPath::at(path),
            format!("{what} must be a finite number"),
        ))
    }
}

impl Settings {
    /// Cross-field validation of a parsed file.
    pub fn from_raw(raw: RawConfig) -> Result<Settings, Problem> {
        let n = raw.robot.joints.len();
        let robot_path = [key("robot")];
        if n == 0 {
            return Err((
                FieldPath::at(&[key("robot"), key("joints")]),
                "at least one joint is needed".into(),
            ));
        }
        for (i, j) in raw.robot.joints.iter().enumerate() {
            for (name, v) in [
                ("theta_offset", j.theta_offset),
                ("d", j.d),
                ("a", j.a),
                ("alpha", j.alpha),
            ] {
                finite(
                    &[key("robot"), key("joints"), PathSeg::Index(i), key(name)],
                    name,
                    v,
                )?;
            }
        }
        for (field, limits) in [
            ("joint_min_deg", &raw.robot.joint_min_deg),
            ("joint_max_deg", &raw.robot.joint_max_deg),
        ] {
            if limits.len() != n {
                return Err((
                    FieldPath::at(&[key("robot"), key(field)]),
                    format!("has {} entries, the robot has {n} joints", limits.len()),
                ));
            }
        }
        for (i, (lo, hi)) in raw
            .robot
            .joint_min_deg
            .iter()
            .zip(&raw.robot.joint_max_deg)
            .enumerate()
        {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err((
                    FieldPath::at(&[key("robot"), key("joint_min_deg"), PathSeg::Index(i)]),
                    format!(
                        "joint {}: limits [{lo}, {hi}] are not a finite, non-empty range",
                        i + 1
                    ),
                ));
            }
        }
        let speed_ok = |v: f64| v.is_finite() && v > 0.0 && v <= 100.0;
        if !speed_ok(raw.robot.max_speed_percent) {
            return Err((
                FieldPath::at(&[key("robot"), key("max_speed_percent")]),
                "must be in (0, 100]".into(),
            ));
        }
        if !speed_ok(raw.robot.speed_percent)
            || raw.robot.speed_percent > raw.robot.max_speed_percent
        {
            return Err((
                FieldPath::at(&[key("robot"), key("speed_percent")]),
                format!(
                    "must be in (0, max_speed_percent = {}]",
                    raw.robot.max_speed_percent
                ),
            ));
        }
        let _ = robot_path;
        let robot_nominal = RobotModel {
            convention: raw.robot.convention,
            joints: raw.robot.joints.iter().map(|j| DhJoint::from(*j)).collect(),
        };
        let limits = MotionLimits {
            joint_min_deg: raw.robot.joint_min_deg.clone(),
            joint_max_deg: raw.robot.joint_max_deg.clone(),
            max_speed_pct: raw.robot.max_speed_percent,
        };
        limits.validate().map_err(|e| {
            (
                FieldPath::at(&[key("robot"), key("joint_min_deg")]),
                e.to_string(),
            )
        })?;

        let jig = jig_from_raw(&raw.jig)?;

        if raw.sensor.pose_convention != POSE_CONVENTION {
            return Err((
                FieldPath::at(&[key("sensor"), key("pose_convention")]),
                format!("must be \"{POSE_CONVENTION}\" (Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx), mm and degrees)"),
            ));
        }
        if !raw.sensor.nominal.is_finite() {
            return Err((
                FieldPath::at(&[key("sensor"), key("nominal")]),
                "all six numbers must be finite".into(),
            ));
        }
        raw.links
            .robot
            .validate()
            .map_err(|e| (FieldPath::at(&[key("links"), key("robot")]), e.to_string()))?;
        raw.links
            .sensor
            .validate()
            .map_err(|e| (FieldPath::at(&[key("links"), key("sensor")]), e.to_string()))?;
        // The seams build their clients from the link sections: built once here (nothing
        // connects yet), so a file `check-config` accepts is one `serve` can start with.
        AnyRobot::from_config(&raw.links.robot, limits.clone())
            .map_err(|e| (FieldPath::at(&[key("links"), key("robot")]), e.to_string()))?;
        sensor::open(&raw.links.sensor)
            .map_err(|e| (FieldPath::at(&[key("links"), key("sensor")]), e.to_string()))?;
        let operator = raw
            .operator
            .validate()
            .map_err(|e| (FieldPath::at(&[key("operator")]), e.to_string()))?;
        raw.sensor.extraction.validate().map_err(|e| {
            (
                FieldPath::at(&[key("sensor"), key("extraction")]),
                e.to_string(),
            )
        })?;
        raw.sensor
            .fov
            .validate()
            .map_err(|e| (FieldPath::at(&[key("sensor"), key("fov")]), e.to_string()))?;

        let noise_ok = |v: f64| v.is_finite() && v > 0.0;
        if !noise_ok(raw.noise.sensor_sigma_mm) {
            return Err((
                FieldPath::at(&[key("noise"), key("sensor_sigma_mm")]),
                "must be a positive number".into(),
            ));
        }
        if !(raw.noise.joint_sigma_deg.is_finite() && raw.noise.joint_sigma_deg >= 0.0) {
            return Err((
                FieldPath::at(&[key("noise"), key("joint_sigma_deg")]),
                "must be zero or positive".into(),
            ));
        }

        let mut params = Vec::new();
        for (i, p) in raw.estimator.params.iter().enumerate() {
            let id = ParamId::parse(p, &robot_nominal).map_err(|m| {
                (
                    FieldPath::at(&[key("estimator"), key("params"), PathSeg::Index(i)]),
                    m,
                )
            })?;
            if params.contains(&id) {
                return Err((
                    FieldPath::at(&[key("estimator"), key("params"), PathSeg::Index(i)]),
                    format!("`{p}` is listed twice"),
                ));
            }
            params.push(id);
        }
        if params.is_empty() {
            return Err((
                FieldPath::at(&[key("estimator"), key("params")]),
                "name at least one parameter".into(),
            ));
        }
        let (kinematics, priors) = raw.estimator.kinematic_model(&params, &robot_nominal)?;
        let robust = crate::solve::parse_robust(&raw.estimator.robust)
            .map_err(|m| (FieldPath::at(&[key("estimator"), key("robust")]), m))?;
        if raw.estimator.method != Method::Ml {
            let ml_only = if robust != RobustLoss::None {
                Some("robust")
            } else if raw.estimator.estimate_jig {
                Some("estimate_jig")
            } else {
                None
            };
            if let Some(field) = ml_only {
                return Err((
                    FieldPath::at(&[key("estimator"), key(field)]),
                    "applies to method = \"ml\" only".into(),
                ));
            }
        }
        if let Some(t) = raw.estimator.target_sensor_std_mm {
            if !noise_ok(t) {
                return Err((
                    FieldPath::at(&[key("estimator"), key("target_sensor_std_mm")]),
                    "must be a positive number".into(),
                ));
            }
        }
        raw.plan
            .validate()
            .map_err(|m| (FieldPath::at(&[key("plan")]), m.to_string()))?;
        if !(raw.campaign.max_h1_disagreement_mm.is_finite()
            && raw.campaign.max_h1_disagreement_mm > 0.0)
        {
            return Err((
                FieldPath::at(&[key("campaign"), key("max_h1_disagreement_mm")]),
                "must be a positive number".into(),
            ));
        }

        raw.acceptance.validate().map_err(|e| {
            let message = e.to_string();
            let field = match e {
                crate::report::verdict::AcceptanceError::NotPositive(k) => k,
                crate::report::verdict::AcceptanceError::BadRange => "variance_factor_range",
            };
            (FieldPath::at(&[key("acceptance"), key(field)]), message)
        })?;
        // `serve` opens (and creates) the directory: a path that is already a file, or
        // cannot be looked at, is refused here so `check-config` refuses it too.
        match std::fs::metadata(&raw.state.directory) {
            Ok(m) if !m.is_dir() => {
                return Err((
                    FieldPath::at(&[key("state"), key("directory")]),
                    format!(
                        "{} exists and is not a directory",
                        raw.state.directory.display()
                    ),
                ))
            }
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err((
                    FieldPath::at(&[key("state"), key("directory")]),
                    format!("{}: {e}", raw.state.directory.display()),
                ))
            }
            _ => {}
        }

        let mut campaigns = BTreeMap::new();
        for (name, c) in &raw.campaigns {
            let base = [key("campaigns"), key(name)];
            campaigns.insert(
                name.clone(),
                campaign_from_raw(&base, c, &limits, raw.robot.speed_percent)?,
            );
        }
        if !campaigns.contains_key(&raw.campaign.default) {
            return Err((
                FieldPath::at(&[key("campaign"), key("default")]),
                format!(
                    "no campaign named `{}` under [campaigns]",
                    raw.campaign.default
                ),
            ));
        }

        Ok(Settings {
            robot_nominal,
            limits,
            speed_percent: raw.robot.speed_percent,
            jig,
            t_flange_sensor_nominal: raw.sensor.nominal.to_params(),
            fov: raw.sensor.fov,
            extraction: raw.sensor.extraction.clone(),
            links: raw.links,
            operator,
            state_dir: raw.state.directory,
            noise: raw.noise,
            method: raw.estimator.method,
            params,
            robust,
            estimate_jig: raw.estimator.estimate_jig,
            target_sensor_std_mm: raw.estimator.target_sensor_std_mm,
            allow_poor_plan: raw.estimator.allow_poor_plan,
            kinematics,
            priors,
            campaign: raw.campaign,
            campaigns,
            plan: raw.plan,
            sim: raw.sim.unwrap_or_default(),
            acceptance: raw.acceptance,
        })
    }
}

fn jig_from_raw(raw: &RawJig) -> Result<Jig, Problem> {
    let path = |k: &str| FieldPath::at(&[key("jig"), key(k)]);
    raw.core_jig().map_err(|e| {
        let field = match e {
            JigError::BadSide(_) => path("side"),
            JigError::BadHeight(_) => path("height"),
            JigError::BadString(id) => FieldPath::at(&[key("jig"), key("strings"), key(id.key())]),
        };
        (field, e.to_string())
    })
}

fn campaign_from_raw(
    base: &[PathSeg],
    c: &RawCampaign,
    limits: &MotionLimits,
    speed_pct: f64,
) -> Result<Vec<PlacementSettings>, Problem> {
    let n = limits.axis_count();
    let mut out = Vec::new();
    if c.placements.is_empty() {
        let mut p = base.to_vec();
        p.push(key("placements"));
        return Err((FieldPath(p), "at least one placement is needed".into()));
    }
    for (i, p) in c.placements.iter().enumerate() {
        let mut at = base.to_vec();
        at.extend([key("placements"), PathSeg::Index(i)]);
        if out.iter().any(|o: &PlacementSettings| o.name == p.name) || p.name.trim().is_empty() {
            let mut f = at.clone();
            f.push(key("name"));
            return Err((
                FieldPath(f),
                format!("placement name `{}` is empty or used twice", p.name),
            ));
        }
        let check_pose = |field: &[PathSeg], q: &[f64]| -> Result<(), Problem> {
            if q.len() != n {
                return Err((
                    FieldPath::at(field),
                    format!("has {} joints, the robot has {n}", q.len()),
                ));
            }
            let target = MoveTarget {
                joints_deg: q.to_vec(),
                speed_pct,
            };
            limits
                .check(&target)
                .map_err(|e| (FieldPath::at(field), e.to_string()))
        };
        let poses = match (&p.poses, &p.generate) {
            (Some(poses), None) => {
                if poses.is_empty() {
                    let mut f = at.clone();
                    f.push(key("poses"));
                    return Err((FieldPath(f), "no poses listed".into()));
                }
                for (k, q) in poses.iter().enumerate() {
                    let mut f = at.clone();
                    f.extend([key("poses"), PathSeg::Index(k)]);
                    check_pose(&f, q)?;
                }
                PoseSource::Explicit(poses.clone())
            }
            (None, Some(g)) => {
                let mut f = at.clone();
                f.push(key("generate"));
                let mut taught = f.clone();
                taught.push(key("taught"));
                check_pose(&taught, &g.taught)?;
                let (whole_arm, moved_joints) = match &g.moved_joints {
                    MovedJoints::Named(WholeArm::All) => (true, Vec::new()),
                    MovedJoints::List(list) => (false, list.clone()),
                };
                let joints_ok = if whole_arm {
                    g.range_deg.is_empty()
                } else {
                    moved_joints.len() == g.range_deg.len()
                        && !moved_joints.is_empty()
                        && moved_joints.iter().all(|j| (1..=n).contains(j))
                        && g.range_deg.iter().all(|r| r.is_finite() && *r > 0.0)
                };
                if !joints_ok {
                    return Err((
                        FieldPath(f),
                        format!("moved_joints (1..={n}) and range_deg (> 0) must be non-empty lists of equal length, or moved_joints = \"all\" without range_deg"),
                    ));
                }
                if g.count < 2 || g.candidates < g.count || g.candidates > 100_000 {
                    return Err((
                        FieldPath(f),
                        format!(
                            "count must be at least 2 and candidates between count and 100000 (got count {}, candidates {})",
                            g.count, g.candidates
                        ),
                    ));
                }
                if g.t_sensor_jig_at_taught.is_some_and(|p| !p.is_finite()) {
                    let mut j = f.clone();
                    j.push(key("t_sensor_jig_at_taught"));
                    return Err((FieldPath(j), "all six numbers must be finite".into()));
                }
                PoseSource::Generated(GenerateSettings {
                    taught_deg: g.taught.clone(),
                    whole_arm,
                    moved_joints,
                    range_deg: g.range_deg.clone(),
                    count: g.count,
                    candidates: g.candidates,
                    seed: g.seed,
                    t_sensor_jig_at_taught: g.t_sensor_jig_at_taught,
                })
            }
            _ => {
                return Err((
                    FieldPath(at),
                    "give exactly one of `poses` or `generate`".into(),
                ));
            }
        };
        out.push(PlacementSettings {
            name: p.name.clone(),
            poses,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = include_str!("../../config/scpcal.toml");

    #[test]
    fn example_config_loads() {
        let s = parse(EXAMPLE, "config/scpcal.toml").unwrap();
        assert_eq!(s.robot_nominal.joint_count(), 6);
        assert!(s.campaigns.contains_key("default"));
        assert_eq!(s.params.len(), 6);
    }

    fn err(text: &str) -> String {
        parse(text, "t.toml").unwrap_err().to_string()
    }

    #[test]
    fn unknown_key_names_file_line_and_field() {
        let bad = EXAMPLE.replacen("[state]\n", "[state]\ncolour = \"red\"\n", 1);
        let e = err(&bad);
        let line = bad.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
        assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let bad = EXAMPLE.replacen(
            "max_speed_percent = 25.0",
            "max_speed_percent = \"fast\"",
            1,
        );
        let e = err(&bad);
        assert!(e.contains("robot.max_speed_percent"), "{e}");
    }

    #[test]
    fn pose_outside_limits_is_refused_with_its_line() {
        let bad = EXAMPLE.replacen(
            "[0.0, 20.0, 5.0, 10.0, -70.0, 30.0]",
            "[0.0, 20.0, 5.0, 10.0, -170.0, 30.0]",
            1,
        );
        assert_ne!(bad, EXAMPLE, "the example changed: update this test");
        let e = err(&bad);
        assert!(e.contains("joint 5: target -170"), "{e}");
        assert!(e.contains("campaigns.default.placements[1]"), "{e}");
        let line = bad
            .lines()
            .position(|l| l.contains("-170.0, 30.0"))
            .unwrap()
            + 1;
        assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");
    }

    #[test]
    fn syntax_errors_and_wrong_convention() {
        assert!(err("robot = [").starts_with("t.toml:1:"));
        let bad = EXAMPLE.replacen(
            "pose_convention = \"trans-rz-ry-rx\"",
            "pose_convention = \"xyz\"",
            1,
        );
        assert!(err(&bad).contains("sensor.pose_convention"));
        let bad = EXAMPLE.replacen("default = \"default\"", "default = \"nope\"", 1);
        assert!(err(&bad).contains("no campaign named `nope`"));
    }

    /// The ideal jig's strings, as a `strings = {...}` TOML value, with `edit` applied.
    fn measured_jig(edit: impl Fn(&mut toml::Table)) -> String {
        let ideal = Jig::ideal(60.0, 80.0).unwrap();
        let mut table = toml::Table::new();
        for id in crate::core::jig::StringId::ALL {
            let s = ideal.string(id);
            let ends = [s.from_jig, s.to_jig]
                .map(|p| toml::Value::Array(vec![p.x.into(), p.y.into(), p.z.into()]));
            table.insert(id.key().into(), toml::Value::Array(ends.to_vec()));
        }
        edit(&mut table);
        let strings = toml::Value::Table(table).to_string();
        EXAMPLE.replacen(
            "height = 80.0\n",
            &format!("height = 80.0\nstrings = {strings}\n"),
            1,
        )
    }

    #[test]
    fn a_measured_jig_is_read_and_its_mistakes_are_named() {
        let text = measured_jig(|t| {
            t["B"][1][2] = toml::Value::Float(0.4);
        });
        let s = parse(&text, "t.toml").expect("a measured jig");
        let b = s.jig.string(crate::core::jig::StringId::B);
        assert!((b.to_jig.z - 0.4).abs() < 1e-12, "{b:?}");

        let e = err(&measured_jig(|t| {
            t.remove("Cp");
        }));
        assert!(e.contains("jig.strings") && e.contains("Cp"), "{e}");
        let e = err(&measured_jig(|t| {
            t.insert("D".into(), toml::Value::Array(vec![]));
        }));
        assert!(e.contains("jig.strings") && e.contains("`D`"), "{e}");
        let e = err(&measured_jig(|t| {
            t["A"][1] = t["A"][0].clone();
        }));
        assert!(e.contains("jig.strings.A"), "{e}");
    }

    #[test]
    fn kinematics_priors_and_whole_arm_placements() {
        let s = parse(EXAMPLE, "t.toml").unwrap();
        assert_eq!(s.kinematics, KinematicsMode::Listed);
        assert!(s.priors.is_none(), "maximum likelihood unless asked");
        let select = EXAMPLE.replacen(
            "[estimator]\n",
            "[estimator.priors]\nlength_std_mm = 0.2\nper_param = { theta2 = 0.01 }\n\n[estimator]\nkinematics = \"select\"\n",
            1,
        );
        let s = parse(&select, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.kinematics, KinematicsMode::Select);
        let p = s.priors.expect("select weighs with the priors");
        assert_eq!(p.length_std_mm, 0.2);
        assert_eq!(p.per_param.get("theta2"), Some(&0.01));

        let bad = EXAMPLE.replacen(
            "[estimator]\n",
            "[estimator.priors]\nper_param = { theta9 = 0.01 }\n\n[estimator]\nuse_priors = true\n",
            1,
        );
        assert!(
            err(&bad).contains("estimator.priors.per_param.theta9"),
            "{}",
            err(&bad)
        );
        let none = EXAMPLE
            .replacen("[estimator]\n", "[estimator]\nkinematics = \"none\"\n", 1)
            .replacen(
                "params = [\"x\", \"y\", \"z\", \"rx\", \"ry\", \"rz\"]",
                "params = [\"x\", \"y\", \"z\", \"rx\", \"ry\", \"rz\", \"a2\"]",
                1,
            );
        assert!(
            err(&none).contains("`a2` is a kinematic parameter"),
            "{}",
            err(&none)
        );

        let whole = EXAMPLE.replacen(
            "moved_joints = [4, 5, 6], range_deg = [6.0, 6.0, 20.0]",
            "moved_joints = \"all\"",
            1,
        );
        let s = parse(&whole, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        let generated: Vec<bool> = s
            .campaigns
            .values()
            .flatten()
            .filter_map(|p| match &p.poses {
                PoseSource::Generated(g) => Some(g.whole_arm),
                PoseSource::Explicit(_) => None,
            })
            .collect();
        assert_eq!(generated.iter().filter(|w| **w).count(), 1, "{generated:?}");
        let with_range = EXAMPLE.replacen(
            "moved_joints = [4, 5, 6], range_deg",
            "moved_joints = \"all\", range_deg",
            1,
        );
        assert!(
            err(&with_range).contains("without range_deg"),
            "{}",
            err(&with_range)
        );
        let other_name = EXAMPLE.replacen("moved_joints = [4, 5, 6]", "moved_joints = \"most\"", 1);
        assert!(
            err(&other_name).starts_with("t.toml:"),
            "{}",
            err(&other_name)
        );
    }
}

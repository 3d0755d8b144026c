//! The dataset file (`protocol/dataset.md`): everything one identification needs, as JSON, in
//! millimetres and degrees, so a solve can be replayed on another machine.
//!
//! Reading goes through three stages so every refusal names the offending field:
//! 1. size and UTF-8 checks on the raw bytes, then the `format` tag alone (a file of another
//!    format gets "wrong format", not a confusing complaint about some field inside it);
//! 2. the serde edge types ([`DatasetFile`] and friends, `deny_unknown_fields` everywhere so
//!    typos surface) through `serde_path_to_error`, so type errors carry their path
//!    (`samples[3].points.Bp: invalid length 3, expected [y, z]`);
//! 3. a validation pass for what serde cannot express (finite numbers, joint counts, unique ids,
//!    size caps), with the same kind of path.
//!
//! Only then is the file converted to the core's [`CalibrationData`] (radians); the optional
//! per-sample extras that the core does not use travel alongside in [`DatasetExtras`].

use crate::core::data::{CalibrationData, Sample};
use crate::core::identify::prior::{PriorError, PriorOptions};
use crate::core::jig::{FivePoints, Jig, JigError, JigString, StringId};
use crate::core::pose::{Pose6, POSE_CONVENTION};
use crate::core::robot::{DhConvention, DhJoint, DhJointDeg, RobotModel};
use nalgebra::{Point3, Vector2};
use serde::de::{self, Deserializer, Expected, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fmt;

/// The value of the `format` field of every dataset this version reads and writes.
pub const FORMAT_TAG: &str = "scpcal.dataset/1";
/// Largest dataset accepted, in bytes (a 1000-sample dataset with raw profiles is a few MB).
pub const MAX_DATASET_BYTES: usize = 64 << 20;
/// Most samples in one dataset.
pub const MAX_SAMPLES: usize = 100_000;
/// Most joints in one robot.
pub const MAX_JOINTS: usize = 32;
/// Longest sample id or placement name, in characters.
pub const MAX_NAME_CHARS: usize = 64;
/// Most points in one stored raw profile.
pub const MAX_RAW_PROFILE_POINTS: usize = 16_384;

/// Why a dataset was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset is {len} bytes, larger than the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("dataset is not UTF-8 text: invalid byte at offset {offset}")]
    NotUtf8 { offset: usize },
    /// Not JSON. `path` is the field being read when the parser gave up, if known.
    #[error(
        "not valid JSON: {message}{} (line {line}, column {column})",
        at_path(path)
    )]
    Syntax {
        message: String,
        path: Option<String>,
        line: usize,
        column: usize,
    },
    #[error("truncated: the JSON ends early (line {line}, column {column})")]
    Truncated { line: usize, column: usize },
    /// A field is missing, has the wrong type or an invalid value. `path` is the field's
    /// path (`samples[3].points.Bp`, or `dataset` for the top level).
    #[error("{path}: {message}")]
    Field { path: String, message: String },
}

fn at_path(path: &Option<String>) -> String {
    path.as_ref()
        .map(|p| format!(" at {p}"))
        .unwrap_or_default()
}

impl DatasetError {
    fn field(path: impl Into<String>, message: impl Into<String>) -> Self {
        DatasetError::Field {
            path: path.into(),
            message: message.into(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Edge types: the file as serde sees it.
// ---------------------------------------------------------------------------------------------

/// The whole file, as written (mm, degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetFile {
    /// Always [`FORMAT_TAG`].
    pub format: String,
    /// Always written as [`POSE_CONVENTION`]; optional when read, but if present must equal it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_convention: Option<String>,
    pub robot: RobotFile,
    pub jig: JigFile,
    /// Nominal `t_flange_sensor` (the design values), the estimators' starting point.
    pub sensor_nominal: Pose6,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseFigures>,
    /// The priors a MAP identification weights the kinematic parameters (and the jig's holes)
    /// with, stored so a replay uses the same ones: degrees for angles, mm for lengths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub priors: Option<PriorOptions>,
    pub samples: Vec<SampleFile>,
}

/// The nominal robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    pub convention: DhConvention,
    pub joints: Vec<DhJointDeg>,
}

/// The jig: the nominal prism, and optionally its measured strings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JigFile {
    /// Side `a` of the nominal triangle, mm.
    pub side: f64,
    /// Height `h` of the nominal prism, mm.
    pub height: f64,
    /// Measured string end points in `{J}`; absent means the ideal prism.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strings: Option<JigStringsFile>,
}

/// The five strings' end points, each `[from, to]` in `{J}`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JigStringsFile {
    #[serde(rename = "A")]
    pub a: StringEnds,
    #[serde(rename = "Bp")]
    pub bp: StringEnds,
    #[serde(rename = "B")]
    pub b: StringEnds,
    #[serde(rename = "Cp")]
    pub cp: StringEnds,
    #[serde(rename = "C")]
    pub c: StringEnds,
}

/// The estimator's noise figures, stored so a replay uses the same weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseFigures {
    /// Standard deviation of each sensor coordinate (`y` and `z`), mm.
    pub sensor_sigma_mm: f64,
    /// Standard deviation of each joint reading, degrees.
    pub joint_sigma_deg: f64,
}

/// One sample as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleFile {
    pub id: String,
    /// Name of the jig placement this sample belongs to.
    pub placement: String,
    /// Joint readings, degrees.
    pub joints: Vec<f64>,
    pub points: PointsFile,
    /// When the profile was taken: Unix time in seconds (UTC, fractions allowed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp: Option<f64>,
    /// The sensor's frame counter for the profile.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_frame: Option<u64>,
    /// The flange pose the controller reported, `t_base_flange` (mm, degrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flange_pose_reported: Option<Pose6>,
    /// The whole profile, `(y, z)` per point, `null` for points the sensor marked invalid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_profile: Option<Vec<Option<Yz>>>,
}

impl SampleFile {
    /// The optional fields, as kept beside the core sample.
    pub fn extras(&self) -> SampleExtras {
        SampleExtras {
            timestamp: self.timestamp,
            sensor_frame: self.sensor_frame,
            flange_pose_reported: self.flange_pose_reported,
            raw_profile: self.raw_profile.clone(),
        }
    }
}

/// The five crossings `(y, z)` in `{P}`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsFile {
    #[serde(rename = "A")]
    pub a: Yz,
    #[serde(rename = "Bp")]
    pub bp: Yz,
    #[serde(rename = "B")]
    pub b: Yz,
    #[serde(rename = "Cp")]
    pub cp: Yz,
    #[serde(rename = "C")]
    pub c: Yz,
}

/// Optional per-sample fields the estimators do not need but a replay or an audit may
/// (the same fields as in [`SampleFile`], same units).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SampleExtras {
    /// Unix time in seconds (UTC).
    pub timestamp: Option<f64>,
    pub sensor_frame: Option<u64>,
    /// `t_base_flange` as the controller reported it (mm, degrees).
    pub flange_pose_reported: Option<Pose6>,
    /// `(y, z)` per profile point, `None` for invalid points.
    pub raw_profile: Option<Vec<Option<Yz>>>,
}

/// A sheet point `[y, z]`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Yz(pub [f64; 2]);

/// A point `[x, y, z]`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Xyz(pub [f64; 3]);

/// One string's ends `[[x, y, z], [x, y, z]]` (from, to), mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct StringEnds(pub [Xyz; 2]);

/// Reads exactly `N` elements, refusing fewer or more with `expected` in the message.
fn visit_exact<'de, A, T, const N: usize>(
    mut seq: A,
    expected: &dyn Expected,
) -> Result<[T; N], A::Error>
where
    A: SeqAccess<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    let mut out = [T::default(); N];
    for (i, slot) in out.iter_mut().enumerate() {
        *slot = seq
            .next_element()?
            .ok_or_else(|| de::Error::invalid_length(i, expected))?;
    }
    if seq.next_element::<de::IgnoredAny>()?.is_some() {
        return Err(de::Error::invalid_length(N + 1, expected));
    }
    Ok(out)
}

macro_rules! fixed_seq_deserialize {
    ($ty:ident, $elem:ty, $n:literal, $expecting:literal) => {
        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $ty;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        f.write_str($expecting)
                    }
                    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<$ty, A::Error> {
                        visit_exact::<A, $elem, $n>(seq, &self).map($ty)
                    }
                }
                d.deserialize_seq(V)
            }
        }
    };
}

fixed_seq_deserialize!(Yz, f64, 2, "[y, z]");
fixed_seq_deserialize!(Xyz, f64, 3, "[x, y, z]");
fixed_seq_deserialize!(
    StringEnds,
    Xyz,
    2,
    "[[x, y, z], [x, y, z]] (from end, to end)"
);

impl Default for Xyz {
    fn default() -> Self {
        Xyz([0.0; 3])
    }
}

// ---------------------------------------------------------------------------------------------
// The dataset in core units.
// ---------------------------------------------------------------------------------------------

/// Dataset-level extras the core type has no place for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DatasetExtras {
    pub noise: Option<NoiseFigures>,
    /// The priors of a MAP identification (`priors` in the file).
    pub priors: Option<PriorOptions>,
    /// One entry per sample of [`Dataset::data`], same order (missing entries mean "none").
    pub samples: Vec<SampleExtras>,
}

/// A read dataset: the core's view plus the extras, so a read-write round trip keeps them.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub data: CalibrationData,
    pub extras: DatasetExtras,
}

impl Dataset {
    /// A dataset without extras.
    pub fn new(data: CalibrationData) -> Self {
        Dataset {
            data,
            extras: DatasetExtras::default(),
        }
    }

    /// Reads a dataset from raw bytes (e.g. a file's content): size cap, UTF-8, then
    /// [`Dataset::from_json_str`].
    pub fn from_json_bytes(bytes: &[u8]) -> Result<Self, DatasetError> {
        check_size(bytes.len())?;
        let text = std::str::from_utf8(bytes).map_err(|e| DatasetError::NotUtf8 {
            offset: e.valid_up_to(),
        })?;
        Self::from_json_str(text)
    }

    /// Reads and validates a dataset.
    pub fn from_json_str(text: &str) -> Result<Self, DatasetError> {
        DatasetFile::parse(text)?.into_dataset()
    }

    /// Writes the dataset as pretty JSON. Refuses data that the reader would refuse (a
    /// non-finite number, say), so every file written can be read back.
    pub fn to_json_string(&self) -> Result<String, DatasetError> {
        let file = DatasetFile::from_dataset(self);
        file.validate()?;
        serde_json::to_string_pretty(&file)
            .map_err(|e| DatasetError::field("dataset", e.to_string()))
    }
}

/// Writes calibration data without extras (see [`Dataset::to_json_string`]).
pub fn to_json_string(data: &CalibrationData) -> Result<String, DatasetError> {
    Dataset::new(data.clone()).to_json_string()
}

fn check_size(len: usize) -> Result<(), DatasetError> {
    if len > MAX_DATASET_BYTES {
        return Err(DatasetError::TooLarge {
            len,
            max: MAX_DATASET_BYTES,
        });
    }
    Ok(())
}

/// Maps a serde_json error to ours, keeping the field path when there is one.
fn from_json_error(path: String, e: &serde_json::Error) -> DatasetError {
    let (line, column) = (e.line(), e.column());
    // Paths and serde's messages quote the file's own keys: a hostile file must not make
    // the error as long as itself.
    let path = if path.is_empty() || path == "." {
        None
    } else {
        Some(truncate(&path, 200))
    };
    let text = e.to_string();
    let message = truncate(
        text.strip_suffix(&format!(" at line {line} column {column}"))
            .unwrap_or(&text),
        300,
    );
    match e.classify() {
        serde_json::error::Category::Eof => DatasetError::Truncated { line, column },
        serde_json::error::Category::Syntax | serde_json::error::Category::Io => {
            DatasetError::Syntax {
                message,
                path,
                line,
                column,
            }
        }
        serde_json::error::Category::Data => DatasetError::field(
            path.unwrap_or_else(|| "dataset".to_string()),
            format!("{message} (line {line}, column {column})"),
        ),
    }
}

/// The `format` field alone, read when the full parse failed: a file of another format gets
/// "wrong format" rather than a complaint about some field inside it.
#[derive(Deserialize)]
struct FormatTag {
    format: Option<serde_json::Value>,
}

fn check_format_tag(text: &str) -> Result<(), DatasetError> {
    let Ok(tag) = serde_json::from_str::<FormatTag>(text) else {
        // Not even that parses: the full parse's error says why.
        return Ok(());
    };
    match tag.format {
        None => Err(DatasetError::field(
            "format",
            format!("missing; expected \"{FORMAT_TAG}\""),
        )),
        Some(serde_json::Value::String(s)) if s == FORMAT_TAG => Ok(()),
        Some(other) => Err(DatasetError::field(
            "format",
            format!(
                "expected \"{FORMAT_TAG}\", got {}",
                truncate(&other.to_string(), 80)
            ),
        )),
    }
}

fn truncate(s: &str, max_chars: usize) -> String {
    if s.chars().count() <= max_chars {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(max_chars).collect();
        t.push('…');
        t
    }
}

impl DatasetFile {
    /// Parses and validates the edge form (no unit conversion yet).
    pub fn from_json_str(text: &str) -> Result<Self, DatasetError> {
        let file = Self::parse(text)?;
        file.validate()?;
        Ok(file)
    }

    /// Stages 1 and 2: size, format tag, serde.
    fn parse(text: &str) -> Result<Self, DatasetError> {
        check_size(text.len())?;
        // serde would also read a struct from a JSON array (positionally); the file is an
        // object, so say so rather than accept or misreport an array.
        match text.trim_start().chars().next() {
            None => return Err(DatasetError::Truncated { line: 1, column: 0 }),
            Some('{') => {}
            Some(_) => {
                return Err(DatasetError::field(
                    "dataset",
                    "expected a JSON object (`{ \"format\": \"scpcal.dataset/1\", ... }`)",
                ))
            }
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let file: DatasetFile = match serde_path_to_error::deserialize(&mut de) {
            Ok(file) => file,
            Err(e) => {
                let err = from_json_error(e.path().to_string(), e.inner());
                if matches!(err, DatasetError::Field { .. }) {
                    check_format_tag(text)?;
                }
                return Err(err);
            }
        };
        de.end().map_err(|e| from_json_error(String::new(), &e))?;
        Ok(file)
    }

    /// Everything serde cannot check: finite numbers, counts, unique ids, caps.
    pub fn validate(&self) -> Result<(), DatasetError> {
        if self.format != FORMAT_TAG {
            return Err(DatasetError::field(
                "format",
                format!(
                    "expected \"{FORMAT_TAG}\", got \"{}\"",
                    truncate(&self.format, 80)
                ),
            ));
        }
        if let Some(c) = &self.pose_convention {
            if c != POSE_CONVENTION {
                return Err(DatasetError::field(
                    "pose_convention",
                    format!(
                        "expected \"{POSE_CONVENTION}\", got \"{}\"",
                        truncate(c, 80)
                    ),
                ));
            }
        }
        self.validate_robot()?;
        self.validate_jig()?;
        finite_pose("sensor_nominal", &self.sensor_nominal)?;
        if let Some(n) = &self.noise {
            positive("noise.sensor_sigma_mm", n.sensor_sigma_mm)?;
            positive("noise.joint_sigma_deg", n.joint_sigma_deg)?;
        }
        self.validate_priors()?;
        if self.samples.is_empty() {
            return Err(DatasetError::field(
                "samples",
                "at least one sample is needed",
            ));
        }
        if self.samples.len() > MAX_SAMPLES {
            return Err(DatasetError::field(
                "samples",
                format!(
                    "{} samples, more than the limit of {MAX_SAMPLES}",
                    self.samples.len()
                ),
            ));
        }
        let mut first_use: HashMap<&str, usize> = HashMap::with_capacity(self.samples.len());
        for (i, s) in self.samples.iter().enumerate() {
            let at = |field: &str| format!("samples[{i}].{field}");
            name(&at("id"), &s.id)?;
            if let Some(first) = first_use.insert(s.id.as_str(), i) {
                return Err(DatasetError::field(
                    at("id"),
                    format!("duplicate id \"{}\" (first used by samples[{first}])", s.id),
                ));
            }
            name(&at("placement"), &s.placement)?;
            if s.joints.len() != self.robot.joints.len() {
                return Err(DatasetError::field(
                    at("joints"),
                    format!(
                        "expected {} joint readings (the robot has {} joints), got {}",
                        self.robot.joints.len(),
                        self.robot.joints.len(),
                        s.joints.len()
                    ),
                ));
            }
            for (j, q) in s.joints.iter().enumerate() {
                finite(&format!("samples[{i}].joints[{j}]"), *q)?;
            }
            for (id, p) in s.points.as_array().iter().enumerate() {
                let key = StringId::ALL[id].key();
                finite_slice(&at(&format!("points.{key}")), &p.0)?;
            }
            self.validate_extras(i, s)?;
        }
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), DatasetError> {
        let joints = &self.robot.joints;
        if joints.is_empty() || joints.len() > MAX_JOINTS {
            return Err(DatasetError::field(
                "robot.joints",
                format!("expected 1 to {MAX_JOINTS} joints, got {}", joints.len()),
            ));
        }
        for (j, dh) in joints.iter().enumerate() {
            for (field, v) in [
                ("theta_offset", dh.theta_offset),
                ("d", dh.d),
                ("a", dh.a),
                ("alpha", dh.alpha),
            ] {
                finite(&format!("robot.joints[{j}].{field}"), v)?;
            }
        }
        Ok(())
    }

    fn validate_jig(&self) -> Result<(), DatasetError> {
        positive("jig.side", self.jig.side)?;
        positive("jig.height", self.jig.height)?;
        self.jig.to_jig().map(|_| ())
    }

    fn validate_extras(&self, i: usize, e: &SampleFile) -> Result<(), DatasetError> {
        if let Some(t) = e.timestamp {
            if !(t.is_finite() && t >= 0.0) {
                return Err(DatasetError::field(
                    format!("samples[{i}].timestamp"),
                    format!("expected Unix seconds (a finite number >= 0), got {t}"),
                ));
            }
        }
        if let Some(p) = &e.flange_pose_reported {
            finite_pose(&format!("samples[{i}].flange_pose_reported"), p)?;
        }
        if let Some(profile) = &e.raw_profile {
            if profile.len() > MAX_RAW_PROFILE_POINTS {
                return Err(DatasetError::field(
                    format!("samples[{i}].raw_profile"),
                    format!(
                        "{} points, more than the limit of {MAX_RAW_PROFILE_POINTS}",
                        profile.len()
                    ),
                ));
            }
            for (k, p) in profile.iter().enumerate() {
                if let Some(p) = p {
                    finite_slice(&format!("samples[{i}].raw_profile[{k}]"), &p.0)?;
                }
            }
        }
        Ok(())
    }

    /// The priors' figures are positive and every override names a parameter of the robot.
    fn validate_priors(&self) -> Result<(), DatasetError> {
        let Some(p) = &self.priors else {
            return Ok(());
        };
        if self.robot.joints.len() > MAX_JOINTS {
            // validate_robot has refused it already; no model to check the names against.
            return Ok(());
        }
        let robot = RobotModel {
            convention: self.robot.convention,
            joints: self
                .robot
                .joints
                .iter()
                .map(|j| DhJoint::from(*j))
                .collect(),
        };
        p.validate(&robot).map_err(|e| {
            let field = match &e {
                PriorError::NotPositive { name, .. } | PriorError::UnknownParam { name, .. } => {
                    if ["angle_std_deg", "length_std_mm", "jig_hole_std_mm"]
                        .contains(&name.as_str())
                    {
                        format!("priors.{name}")
                    } else {
                        format!("priors.per_param.{}", truncate(name, 40))
                    }
                }
            };
            DatasetError::field(field, e.to_string())
        })
    }

    /// Validates the file and converts it to core units.
    pub fn into_dataset(self) -> Result<Dataset, DatasetError> {
        self.validate()?;
        let robot_nominal = RobotModel {
            convention: self.robot.convention,
            joints: self
                .robot
                .joints
                .iter()
                .map(|j| DhJoint::from(*j))
                .collect(),
        };
        let jig = self.jig.to_jig()?;
        let mut placements: Vec<String> = Vec::new();
        let mut placement_index: HashMap<String, usize> = HashMap::new();
        let mut samples = Vec::with_capacity(self.samples.len());
        let mut extras = Vec::with_capacity(self.samples.len());
        for s in self.samples {
            extras.push(s.extras());
            let placement = *placement_index
                .entry(s.placement.clone())
                .or_insert_with(|| {
                    placements.push(s.placement.clone());
                    placements.len() - 1
                });
            samples.push(Sample {
                id: s.id,
                placement,
                joints_rad: s.joints.iter().map(|q| q.to_radians()).collect(),
                points: s.points.to_five_points(),
            });
        }
        Ok(Dataset {
            data: CalibrationData {
                robot_nominal,
                jig,
                t_flange_sensor_nominal: self.sensor_nominal.to_params(),
                placements,
                samples,
            },
            extras: DatasetExtras {
                noise: self.noise,
                priors: self.priors,
                samples: extras,
            },
        })
    }

    /// The file form of a dataset (mm, degrees). Does not validate; see
    /// [`Dataset::to_json_string`].
    pub fn from_dataset(d: &Dataset) -> Self {
        let data = &d.data;
        let samples = data
            .samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let extras = d.extras.samples.get(i).cloned().unwrap_or_default();
                SampleFile {
                    id: s.id.clone(),
                    placement: data
                        .placements
                        .get(s.placement)
                        .cloned()
                        .unwrap_or_else(|| format!("#{}", s.placement)),
                    joints: s.joints_rad.iter().map(|q| q.to_degrees()).collect(),
                    points: PointsFile::from_five_points(&s.points),
                    timestamp: extras.timestamp,
                    sensor_frame: extras.sensor_frame,
                    flange_pose_reported: extras.flange_pose_reported,
                    raw_profile: extras.raw_profile,
                }
            })
            .collect();
        DatasetFile {
            format: FORMAT_TAG.to_string(),
            pose_convention: Some(POSE_CONVENTION.to_string()),
            robot: RobotFile {
                convention: data.robot_nominal.convention,
                joints: data
                    .robot_nominal
                    .joints
                    .iter()
                    .map(|j| DhJointDeg::from(*j))
                    .collect(),
            },
            jig: JigFile::from_jig(&data.jig),
            sensor_nominal: Pose6::from_params(&data.t_flange_sensor_nominal),
            noise: d.extras.noise,
            priors: d.extras.priors.clone(),
            samples,
        }
    }
}

impl JigFile {
    /// The core jig: the ideal prism, or the measured strings when given.
    pub fn to_jig(&self) -> Result<Jig, DatasetError> {
        self.core_jig().map_err(|e| match e {
            JigError::BadSide(_) => DatasetError::field("jig.side", e.to_string()),
            JigError::BadHeight(_) => DatasetError::field("jig.height", e.to_string()),
            JigError::BadString(id) => {
                DatasetError::field(format!("jig.strings.{}", id.key()), e.to_string())
            }
        })
    }

    /// [`JigFile::to_jig`] with the core's error, for a reader that names fields its own way
    /// (the daemon configuration's `[jig]` is this type too).
    pub fn core_jig(&self) -> Result<Jig, JigError> {
        match &self.strings {
            None => Jig::ideal(self.side, self.height),
            Some(s) => {
                let strings = s.as_array().map(|ends| JigString {
                    from_jig: Point3::from(ends.0[0].0),
                    to_jig: Point3::from(ends.0[1].0),
                });
                Jig::measured(self.side, self.height, strings)
            }
        }
    }

    /// Writes only `side` and `height` for an ideal jig, the strings as well otherwise.
    pub fn from_jig(jig: &Jig) -> Self {
        let ideal = Jig::ideal(jig.side_mm, jig.height_mm).ok();
        let strings = if ideal.as_ref() == Some(jig) {
            None
        } else {
            let ends = |id: StringId| {
                let s = jig.string(id);
                StringEnds([
                    Xyz([s.from_jig.x, s.from_jig.y, s.from_jig.z]),
                    Xyz([s.to_jig.x, s.to_jig.y, s.to_jig.z]),
                ])
            };
            Some(JigStringsFile {
                a: ends(StringId::A),
                bp: ends(StringId::Bp),
                b: ends(StringId::B),
                cp: ends(StringId::Cp),
                c: ends(StringId::C),
            })
        };
        JigFile {
            side: jig.side_mm,
            height: jig.height_mm,
            strings,
        }
    }
}

impl JigStringsFile {
    /// By [`StringId::index`].
    pub fn as_array(&self) -> [StringEnds; 5] {
        [self.a, self.bp, self.b, self.cp, self.c]
    }
}

impl PointsFile {
    /// By [`StringId::index`].
    pub fn as_array(&self) -> [Yz; 5] {
        [self.a, self.bp, self.b, self.cp, self.c]
    }

    pub fn to_five_points(&self) -> FivePoints {
        self.as_array().map(|p| Vector2::new(p.0[0], p.0[1]))
    }

    pub fn from_five_points(p: &FivePoints) -> Self {
        let yz = |id: StringId| {
            let v = p[id.index()];
            Yz([v.x, v.y])
        };
        PointsFile {
            a: yz(StringId::A),
            bp: yz(StringId::Bp),
            b: yz(StringId::B),
            cp: yz(StringId::Cp),
            c: yz(StringId::C),
        }
    }
}

fn finite(path: &str, v: f64) -> Result<(), DatasetError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(DatasetError::field(
            path,
            format!("expected a finite number, got {v}"),
        ))
    }
}

fn finite_slice(path: &str, v: &[f64]) -> Result<(), DatasetError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(k) => Err(DatasetError::field(
            path,
            format!("expected finite numbers, element {k} is {}", v[k]),
        )),
    }
}

fn positive(path: &str, v: f64) -> Result<(), DatasetError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(DatasetError::field(
            path,
            format!("expected a positive finite number, got {v}"),
        ))
    }
}

fn finite_pose(path: &str, p: &Pose6) -> Result<(), DatasetError> {
    for (i, n) in Pose6::NAMES.iter().enumerate() {
        finite(&format!("{path}.{n}"), p.component(i))?;
    }
    Ok(())
}

/// Ids and placement names: non-empty, at most [`MAX_NAME_CHARS`], no control characters (they
/// end up in reports and log lines).
fn name(path: &str, s: &str) -> Result<(), DatasetError> {
    if s.is_empty() {
        return Err(DatasetError::field(path, "must not be empty"));
    }
    if s.chars().count() > MAX_NAME_CHARS {
        return Err(DatasetError::field(
            path,
            format!("longer than {MAX_NAME_CHARS} characters"),
        ));
    }
    if s.chars().any(char::is_control) {
        return Err(DatasetError::field(path, "contains a control character"));
    }
    Ok(())
}

#[cfg(test)]
mod tests;

//! Reading a dataset file, stages 1 to 3 of [`super`]: size and format tag, serde with the
//! field's path in every error, then what serde cannot check (finite numbers, joint counts,
//! unique ids, caps).

use super::edge::{DatasetFile, SampleFile};
use super::{
    DatasetError, FORMAT_TAG, MAX_DATASET_BYTES, MAX_JOINTS, MAX_NAME_CHARS,
    MAX_RAW_PROFILE_POINTS, MAX_SAMPLES, MAX_TEMPERATURE_C, MIN_TEMPERATURE_C,
};
use crate::core::identify::prior::PriorError;
use crate::core::jig::StringId;
use crate::core::pose::{Pose6, POSE_CONVENTION};
use crate::core::robot::{DhJoint, RobotModel};
use serde::Deserialize;
use std::collections::HashMap;

pub(super) fn check_size(len: usize) -> Result<(), DatasetError> {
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

pub(crate) fn truncate(s: &str, max_chars: usize) -> String {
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
    pub(super) fn parse(text: &str) -> Result<Self, DatasetError> {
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
            if let Some(first) = first_use.insert(s.id.as_str(), i) {
                return Err(DatasetError::field(
                    at("id"),
                    format!("duplicate id \"{}\" (first used by samples[{first}])", s.id),
                ));
            }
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
            check_sample(&format!("samples[{i}]"), s)?;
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
}

/// One sample on its own, its fields named under `at` (`samples[3]`, `line 7`): names, finite
/// numbers and the extras' limits; what needs the whole file (unique ids, the robot's joint
/// count) is [`DatasetFile::validate`]'s. The campaign journal checks each line with it.
pub(crate) fn check_sample(at: &str, s: &SampleFile) -> Result<(), DatasetError> {
    name(&format!("{at}.id"), &s.id)?;
    name(&format!("{at}.placement"), &s.placement)?;
    for (j, q) in s.joints.iter().enumerate() {
        finite(&format!("{at}.joints[{j}]"), *q)?;
    }
    for (id, p) in s.points.as_array().iter().enumerate() {
        let key = StringId::ALL[id].key();
        finite_slice(&format!("{at}.points.{key}"), &p.0)?;
    }
    check_extras(at, s)
}

fn check_extras(at: &str, e: &SampleFile) -> Result<(), DatasetError> {
    if let Some(t) = e.timestamp {
        if !(t.is_finite() && t >= 0.0) {
            return Err(DatasetError::field(
                format!("{at}.timestamp"),
                format!("expected Unix seconds (a finite number >= 0), got {t}"),
            ));
        }
    }
    if let Some(p) = &e.flange_pose_reported {
        finite_pose(&format!("{at}.flange_pose_reported"), p)?;
    }
    if let Some(t) = &e.sensor_temperatures {
        for (name, value) in [("internal_c", t.internal_c), ("laser_c", t.laser_c)] {
            match value {
                Some(c)
                    if !(c.is_finite() && (MIN_TEMPERATURE_C..=MAX_TEMPERATURE_C).contains(&c)) =>
                {
                    return Err(DatasetError::field(
                        format!("{at}.sensor_temperatures.{name}"),
                        format!("expected degrees Celsius from {MIN_TEMPERATURE_C} to {MAX_TEMPERATURE_C}, got {c}"),
                    ));
                }
                _ => {}
            }
        }
    }
    if let Some(profile) = &e.raw_profile {
        if profile.len() > MAX_RAW_PROFILE_POINTS {
            return Err(DatasetError::field(
                format!("{at}.raw_profile"),
                format!(
                    "{} points, more than the limit of {MAX_RAW_PROFILE_POINTS}",
                    profile.len()
                ),
            ));
        }
        for (k, p) in profile.iter().enumerate() {
            if let Some(p) = p {
                finite_slice(&format!("{at}.raw_profile[{k}]"), &p.0)?;
            }
        }
    }
    Ok(())
}

impl DatasetFile {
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

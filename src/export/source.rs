//! Reading the calibration to export out of a solve report (`protocol/solve-report.md`, the
//! daemon's `result.json`): the identified `sensor` pose, its std and the identified kinematic
//! parameters. Any byte sequence gives a value or an error naming what is wrong.

use super::KinematicChange;
use crate::core::pose::Pose6;
use serde_json::Value;

/// The calibration figures an export needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportCalibration {
    /// Identified `t_flange_sensor`, mm and degrees, `trans-rz-ry-rx`.
    pub t_flange_sensor: Pose6,
    /// Its std where every component has one.
    pub t_flange_sensor_std: Option<Pose6>,
    pub method: String,
    pub kinematic_changes: Vec<KinematicChange>,
}

/// A report that cannot be exported from.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SourceError {
    #[error("not JSON: {0}")]
    NotJson(String),
    #[error("the report has no `{0}`")]
    Missing(&'static str),
    #[error("`{field}` is not right: {message}")]
    Bad { field: String, message: String },
    #[error("the report's pose_convention is `{0}`, expected `trans-rz-ry-rx`")]
    Convention(String),
}

fn pose(value: &Value, field: &'static str) -> Result<Pose6, SourceError> {
    let pose: Pose6 = serde_json::from_value(value.clone()).map_err(|e| SourceError::Bad {
        field: field.into(),
        message: e.to_string(),
    })?;
    if !pose.is_finite() {
        return Err(SourceError::Bad {
            field: field.into(),
            message: "a component is not finite".into(),
        });
    }
    Ok(pose)
}

/// The identified kinematic parameters of a report's `parameters` array (everything that is
/// not `sensor.*` or `jig.*`), as changes from nominal. A missing array means none.
pub fn kinematic_changes(report: &Value) -> Result<Vec<KinematicChange>, SourceError> {
    let Some(params) = report.get("parameters") else {
        return Ok(Vec::new());
    };
    let params = params.as_array().ok_or_else(|| SourceError::Bad {
        field: "parameters".into(),
        message: "not an array".into(),
    })?;
    let mut changes = Vec::new();
    for (i, p) in params.iter().enumerate() {
        let bad = |message: &str| SourceError::Bad {
            field: format!("parameters[{i}]"),
            message: message.into(),
        };
        let name = p
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| bad("no `name` string"))?;
        if name.starts_with("sensor.") || name.starts_with("jig.") {
            continue;
        }
        let unit = p
            .get("unit")
            .and_then(Value::as_str)
            .ok_or_else(|| bad("no `unit` string"))?;
        let change = p
            .get("change")
            .and_then(Value::as_f64)
            .filter(|c| c.is_finite())
            .ok_or_else(|| bad("no finite `change` number"))?;
        changes.push(KinematicChange {
            name: name.into(),
            unit: unit.into(),
            change,
        });
    }
    Ok(changes)
}

/// The std of a report's `sensor_std` when all six components are numbers.
pub fn sensor_std(report: &Value) -> Option<Pose6> {
    let s = report.get("sensor_std")?;
    let get = |k: &str| s.get(k).and_then(Value::as_f64).filter(|v| v.is_finite());
    Some(Pose6 {
        x: get("x")?,
        y: get("y")?,
        z: get("z")?,
        rx: get("rx")?,
        ry: get("ry")?,
        rz: get("rz")?,
    })
}

/// The calibration in a solve report's text.
pub fn from_solve_report(text: &[u8]) -> Result<ReportCalibration, SourceError> {
    let mut report: Value =
        serde_json::from_slice(text).map_err(|e| SourceError::NotJson(e.to_string()))?;
    // A campaign's `result.json` (`protocol/state.md`) wraps the solve report with its format
    // tag and campaign.
    let wrapped = report
        .get("format")
        .and_then(Value::as_str)
        .is_some_and(|f| f.starts_with("scpcal.result/"));
    if wrapped {
        report = report
            .get_mut("report")
            .map(Value::take)
            .ok_or(SourceError::Missing("report"))?;
    }
    if let Some(c) = report.get("pose_convention") {
        let c = c.as_str().unwrap_or("(not a string)");
        if c != crate::core::pose::POSE_CONVENTION {
            return Err(SourceError::Convention(c.into()));
        }
    }
    let sensor = report.get("sensor").ok_or(SourceError::Missing("sensor"))?;
    Ok(ReportCalibration {
        t_flange_sensor: pose(sensor, "sensor")?,
        t_flange_sensor_std: sensor_std(&report),
        method: report
            .get("method")
            .and_then(Value::as_str)
            .unwrap_or("unknown")
            .into(),
        kinematic_changes: kinematic_changes(&report)?,
    })
}

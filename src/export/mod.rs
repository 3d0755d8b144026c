//! The calibration in the syntax of the software that uses it: robot controllers' tool frames,
//! URDF and ROS transforms, and a plain JSON record (`protocol/export.md`).
//!
//! Every exporter is a pure function of an [`ExportInput`]: the identified `t_flange_sensor`
//! (mm, degrees, `trans-rz-ry-rx`: `T = Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx)`), an optional
//! tool-point offset in the sensor frame `{P}`, the kinematic corrections a tool frame cannot
//! carry, and where the numbers came from. The exported frame is the tool frame
//! `t_flange_tool = t_flange_sensor · Trans(tcp_offset_sensor_mm)`: same rotation as the sensor
//! frame, origin moved to the tool point.

mod fanuc;
mod json;
mod kuka;
mod rapid;
mod ros;
pub mod rotation;
pub mod source;
mod ur;
mod yaskawa;

use crate::core::pose::{Iso3, Pose6};
use nalgebra::{Matrix3, Translation3, Vector3};
use std::fmt;

/// A target format of `scpcal export --to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// ABB RAPID `tooldata` (mm, quaternion scalar first).
    Rapid,
    /// Fanuc UTOOL direct entry X Y Z W P R (mm, degrees).
    Fanuc,
    /// KUKA `TOOL_DATA[n]={X ..,Y ..,Z ..,A ..,B ..,C ..}` (mm, degrees).
    Kuka,
    /// Yaskawa tool file X Y Z Rx Ry Rz (mm, degrees).
    Yaskawa,
    /// Universal Robots `set_tcp(p[...])` (metres, rotation vector in radians).
    Ur,
    /// A URDF fixed `<joint>` with `<origin xyz rpy>` (metres, radians).
    Urdf,
    /// ROS 1 `rosrun tf2_ros static_transform_publisher x y z yaw pitch roll ...`.
    Ros1,
    /// ROS 2 `ros2 run tf2_ros static_transform_publisher --x ... --roll ...`.
    Ros2,
    /// JSON: 4x4 matrix (mm), quaternion, angles (`scpcal.export/1`).
    Json,
}

impl ExportFormat {
    pub const ALL: [ExportFormat; 9] = [
        ExportFormat::Rapid,
        ExportFormat::Fanuc,
        ExportFormat::Kuka,
        ExportFormat::Yaskawa,
        ExportFormat::Ur,
        ExportFormat::Urdf,
        ExportFormat::Ros1,
        ExportFormat::Ros2,
        ExportFormat::Json,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ExportFormat::Rapid => "rapid",
            ExportFormat::Fanuc => "fanuc",
            ExportFormat::Kuka => "kuka",
            ExportFormat::Yaskawa => "yaskawa",
            ExportFormat::Ur => "ur",
            ExportFormat::Urdf => "urdf",
            ExportFormat::Ros1 => "ros1",
            ExportFormat::Ros2 => "ros2",
            ExportFormat::Json => "json",
        }
    }
}

impl fmt::Display for ExportFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One identified kinematic parameter that changed from nominal: a tool frame cannot carry it.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicChange {
    /// `theta1` ... `theta6` (joint offsets), `d2`, `a3`, `alpha4`, ...
    pub name: String,
    /// `deg` or `mm`.
    pub unit: String,
    /// Identified minus nominal, in `unit`.
    pub change: f64,
}

impl KinematicChange {
    /// The joint number when this is a joint offset (`theta<n>`).
    pub fn joint(&self) -> Option<usize> {
        self.name.strip_prefix("theta")?.parse().ok()
    }
}

/// Where the exported numbers came from, printed in every format's header.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Provenance {
    /// Calibration id (`cal-000003`), or the result file's name.
    pub source: String,
    /// The campaign, when known.
    pub campaign: Option<String>,
    /// The estimator (`ml`, `seed`).
    pub method: String,
    /// Standard deviations of `t_flange_sensor` (mm, degrees), when the estimator gives them.
    pub t_flange_sensor_std: Option<Pose6>,
}

/// Names and numbers the target needs but the calibration does not determine.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSettings {
    /// Tool number on the controller (KUKA `TOOL_DATA[n]`, Fanuc UTOOL n, Yaskawa tool n).
    pub tool_number: u32,
    /// Name of the RAPID `tooldata` variable.
    pub tool_name: String,
    /// ROS/URDF frame of the robot flange `{6}` (the parent).
    pub parent_frame: String,
    /// ROS/URDF frame of the tool (the child).
    pub child_frame: String,
    /// The sensor's mass for ABB's load data (must be > 0), kg.
    pub tool_mass_kg: f64,
}

impl Default for TargetSettings {
    fn default() -> Self {
        TargetSettings {
            tool_number: 1,
            tool_name: "tScpcal".into(),
            parent_frame: "tool0".into(),
            child_frame: "scpcal_tool".into(),
            // A typical laser line sensor head with its cable bracket; replace it with the
            // datasheet figure (ABB refuses a zero mass).
            tool_mass_kg: 0.5,
        }
    }
}

/// Everything an exporter prints.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportInput {
    /// The identified sensor frame `{P}` in the flange frame `{6}`: mm, degrees, `trans-rz-ry-rx`.
    pub t_flange_sensor: Pose6,
    /// The tool point in `{P}`, mm (for example the middle of the measuring range); `None`
    /// puts it at the sensor frame's origin.
    pub tcp_offset_sensor_mm: Option<[f64; 3]>,
    /// Identified kinematic changes; the joint offsets among them are printed per joint.
    pub kinematic_changes: Vec<KinematicChange>,
    pub provenance: Provenance,
    pub target: TargetSettings,
}

/// An input that cannot be exported.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExportError {
    #[error("t_flange_sensor has a non-finite component: {0:?}")]
    NonFinitePose(Pose6),
    #[error("the TCP offset has a non-finite component: {0:?}")]
    NonFiniteTcp([f64; 3]),
    #[error("the kinematic change `{0}` is not finite")]
    NonFiniteChange(String),
    #[error("the tool mass must be a positive finite number of kg, got {0}")]
    BadMass(f64),
    #[error("{what} `{name}` must be non-empty and made of letters, digits, `_`, `-`, `/` or `.`")]
    BadName { what: &'static str, name: String },
}

/// The tool frame every format prints, derived once.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ToolFrame {
    /// `t_flange_tool` rotation.
    pub r: Matrix3<f64>,
    /// `t_flange_tool` translation, mm.
    pub p_mm: Vector3<f64>,
}

impl ToolFrame {
    fn of(input: &ExportInput) -> ToolFrame {
        let t_flange_sensor: Iso3 = input.t_flange_sensor.to_isometry();
        let offset = input.tcp_offset_sensor_mm.unwrap_or([0.0; 3]);
        let t_flange_tool = t_flange_sensor * Translation3::new(offset[0], offset[1], offset[2]);
        ToolFrame {
            r: *t_flange_tool.rotation.to_rotation_matrix().matrix(),
            p_mm: t_flange_tool.translation.vector,
        }
    }
}

fn check_name(what: &'static str, name: &str) -> Result<(), ExportError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '/' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ExportError::BadName {
            what,
            name: name.into(),
        })
    }
}

impl ExportInput {
    fn validate(&self) -> Result<(), ExportError> {
        if !self.t_flange_sensor.is_finite() {
            return Err(ExportError::NonFinitePose(self.t_flange_sensor));
        }
        if let Some(o) = self.tcp_offset_sensor_mm {
            if !o.iter().all(|v| v.is_finite()) {
                return Err(ExportError::NonFiniteTcp(o));
            }
        }
        if let Some(k) = self
            .kinematic_changes
            .iter()
            .find(|k| !k.change.is_finite())
        {
            return Err(ExportError::NonFiniteChange(k.name.clone()));
        }
        let m = self.target.tool_mass_kg;
        if !(m.is_finite() && m > 0.0) {
            return Err(ExportError::BadMass(m));
        }
        check_name("the tool name", &self.target.tool_name)?;
        check_name("the parent frame", &self.target.parent_frame)?;
        check_name("the child frame", &self.target.child_frame)?;
        // RAPID identifiers start with a letter and have no `-`, `/` or `.`.
        let t = &self.target.tool_name;
        if !t.starts_with(|c: char| c.is_ascii_alphabetic())
            || !t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(ExportError::BadName {
                what: "the RAPID tool name",
                name: t.clone(),
            });
        }
        Ok(())
    }

    /// The joint offset corrections, `(joint number, degrees)`, in joint order.
    pub fn joint_offsets_deg(&self) -> Vec<(usize, f64)> {
        let mut j: Vec<(usize, f64)> = self
            .kinematic_changes
            .iter()
            .filter_map(|k| k.joint().map(|n| (n, k.change)))
            .collect();
        j.sort_by_key(|(n, _)| *n);
        j
    }

    /// The header lines every format prints as comments: provenance, convention, and what the
    /// tool frame leaves out.
    pub(crate) fn notes(&self, format: ExportFormat) -> Vec<String> {
        let p = &self.provenance;
        let mut notes = vec![format!(
            "scpcal {} export of {}{} (method {})",
            format,
            p.source,
            p.campaign
                .as_deref()
                .map(|c| format!(", campaign {c}"))
                .unwrap_or_default(),
            p.method
        )];
        let s = &self.t_flange_sensor;
        notes.push(format!(
            "t_flange_sensor (trans-rz-ry-rx, mm/deg): x {:.4} y {:.4} z {:.4} rx {:.4} ry {:.4} rz {:.4}",
            s.x, s.y, s.z, s.rx, s.ry, s.rz
        ));
        match &p.t_flange_sensor_std {
            Some(d) => notes.push(format!(
                "its std: x {:.3} y {:.3} z {:.3} mm, rx {:.4} ry {:.4} rz {:.4} deg",
                d.x, d.y, d.z, d.rx, d.ry, d.rz
            )),
            None => notes.push("its std: not given by this estimator".into()),
        }
        match self.tcp_offset_sensor_mm {
            Some(o) => notes.push(format!(
                "tool point: ({:.4}, {:.4}, {:.4}) mm in the sensor frame {{P}}",
                o[0], o[1], o[2]
            )),
            None => notes.push("tool point: the sensor frame's origin".into()),
        }
        let joints = self.joint_offsets_deg();
        let others: Vec<&KinematicChange> = self
            .kinematic_changes
            .iter()
            .filter(|k| k.joint().is_none())
            .collect();
        if joints.is_empty() && others.is_empty() {
            notes.push("kinematics: nominal (no kinematic parameter was identified)".into());
        } else {
            notes.push(
                "NOTICE: the calibration also changed the robot's kinematics; a tool frame cannot carry that:"
                    .into(),
            );
            if !joints.is_empty() {
                let list: Vec<String> = joints
                    .iter()
                    .map(|(n, d)| format!("j{n} {d:+.4}"))
                    .collect();
                notes.push(format!(
                    "joint offset corrections, deg (true angle = reading + offset): {}",
                    list.join(", ")
                ));
            }
            if !others.is_empty() {
                let list: Vec<String> = others
                    .iter()
                    .map(|k| format!("{} {:+.4} {}", k.name, k.change, k.unit))
                    .collect();
                notes.push(format!("other kinematic changes: {}", list.join(", ")));
            }
            notes.push(
                "enter them in the controller's joint calibration (mastering) or this tool frame is only right with them"
                    .into(),
            );
        }
        notes
    }
}

/// The calibration in `format`, ready to paste (with a trailing newline).
pub fn export(input: &ExportInput, format: ExportFormat) -> Result<String, ExportError> {
    input.validate()?;
    let tool = ToolFrame::of(input);
    Ok(match format {
        ExportFormat::Rapid => rapid::render(input, &tool),
        ExportFormat::Fanuc => fanuc::render(input, &tool),
        ExportFormat::Kuka => kuka::render(input, &tool),
        ExportFormat::Yaskawa => yaskawa::render(input, &tool),
        ExportFormat::Ur => ur::render(input, &tool),
        ExportFormat::Urdf => ros::render_urdf(input, &tool),
        ExportFormat::Ros1 => ros::render_ros1(input, &tool),
        ExportFormat::Ros2 => ros::render_ros2(input, &tool),
        ExportFormat::Json => json::render(input, &tool),
    })
}

/// Comment lines with a prefix (`!`, `;`, `#`, `'`).
pub(crate) fn comment_block(prefix: &str, lines: &[String]) -> String {
    lines
        .iter()
        .map(|l| format!("{prefix} {l}\n"))
        .collect::<String>()
}

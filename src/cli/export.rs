//! `scpcal export`: the active (or a chosen) calibration in a controller's or ROS's syntax
//! (`protocol/export.md`), read from the state directory without writing to it, or from a
//! solve report.

use super::{EXIT_CONFIG, EXIT_DATA, EXIT_FAILURE, EXIT_USAGE};
use crate::daemon::config::{self, ConfigError};
use crate::daemon::store::CalibrationRecord;
use crate::export::source::{self, SourceError};
use crate::export::{
    export, ExportError, ExportFormat, ExportInput, KinematicChange, Provenance, TargetSettings,
};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The state directory the packaged unit uses (`StateDirectory=scpcal`).
pub const DEFAULT_STATE_DIR: &str = "/var/lib/scpcal";

#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The target format.
    #[arg(long = "to", value_enum)]
    pub to: ExportFormat,
    /// Export this accepted calibration (`cal-000002`) instead of the active one.
    #[arg(long, conflicts_with = "dataset_result")]
    pub calibration: Option<String>,
    /// Export from a solve report (`scpcal solve --json`, a campaign's result.json) instead of
    /// the state directory.
    #[arg(long, value_name = "FILE")]
    pub dataset_result: Option<PathBuf>,
    /// The daemon's configuration file: its `[state] directory` is read.
    #[arg(long, conflicts_with = "state_dir")]
    pub config: Option<PathBuf>,
    /// The daemon's state directory (default /var/lib/scpcal).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Move the tool point from the sensor frame's origin by x,y,z mm in the sensor frame {P}
    /// (for example to the middle of the measuring range: 0,0,STANDOFF).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_offset, allow_hyphen_values = true)]
    pub tcp_offset_mm: Option<[f64; 3]>,
    /// The controller's tool number (KUKA TOOL_DATA[n], Fanuc UTOOL n, Yaskawa tool n).
    #[arg(long, default_value_t = 1)]
    pub tool_number: u32,
    /// The RAPID tooldata variable name.
    #[arg(long, default_value = "tScpcal")]
    pub tool_name: String,
    /// URDF/ROS parent frame: the robot's flange {6}.
    #[arg(long, default_value = "tool0")]
    pub parent_frame: String,
    /// URDF/ROS child frame: the tool.
    #[arg(long, default_value = "scpcal_tool")]
    pub child_frame: String,
    /// The sensor's mass for ABB load data, kg (ABB refuses 0).
    #[arg(long, default_value_t = 0.5)]
    pub tool_mass_kg: f64,
}

fn parse_offset(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected three numbers x,y,z in mm, got `{s}`"));
    }
    let mut v = [0.0; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{p}` is not a finite number of mm"))?;
    }
    Ok(v)
}

#[derive(Debug, thiserror::Error)]
pub enum ExportCliError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("no active calibration in {0} (accept one with `scpcal ctl accept`, or give --dataset-result)")]
    NoActive(PathBuf),
    #[error("no calibration `{id}` in {dir}")]
    NoCalibration { id: String, dir: PathBuf },
    #[error("`{0}` is not a calibration id (like cal-000002)")]
    BadId(String),
    #[error("reading {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: {error}")]
    Source { path: PathBuf, error: SourceError },
    #[error("cannot export: {0}")]
    Export(#[from] ExportError),
    #[error("writing the export: {0}")]
    Output(#[from] std::io::Error),
}

impl ExportCliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            ExportCliError::Config(_) => EXIT_CONFIG,
            ExportCliError::BadId(_) => EXIT_USAGE,
            ExportCliError::NoActive(_)
            | ExportCliError::NoCalibration { .. }
            | ExportCliError::Source { .. }
            | ExportCliError::Export(_) => EXIT_DATA,
            ExportCliError::Read { .. } | ExportCliError::Output(_) => EXIT_FAILURE,
        }
    }
}

fn read(path: &Path) -> Result<Vec<u8>, ExportCliError> {
    std::fs::read(path).map_err(|e| ExportCliError::Read {
        path: path.into(),
        message: e.to_string(),
    })
}

/// The calibration record at `path`, through the store's own type.
fn read_record(path: &Path) -> Result<CalibrationRecord, ExportCliError> {
    let bytes = read(path)?;
    serde_json::from_slice(&bytes).map_err(|e| ExportCliError::Source {
        path: path.into(),
        error: SourceError::NotJson(e.to_string()),
    })
}

fn state_dir(args: &ExportArgs) -> Result<PathBuf, ExportCliError> {
    if let Some(dir) = &args.state_dir {
        return Ok(dir.clone());
    }
    if let Some(file) = &args.config {
        return Ok(config::load(file)?.state_dir);
    }
    Ok(PathBuf::from(DEFAULT_STATE_DIR))
}

/// The kinematic changes behind an accepted calibration: the identified kinematic parameters
/// its record carries (`protocol/state.md`), as changes from nominal.
fn record_kinematics(record: &CalibrationRecord) -> Vec<KinematicChange> {
    record
        .robot
        .iter()
        .flatten()
        .map(|p| KinematicChange {
            name: p.name.clone(),
            unit: p.unit.clone(),
            change: p.value - p.nominal,
        })
        .collect()
}

/// The export input the arguments name.
pub fn input(args: &ExportArgs) -> Result<ExportInput, ExportCliError> {
    let target = TargetSettings {
        tool_number: args.tool_number,
        tool_name: args.tool_name.clone(),
        parent_frame: args.parent_frame.clone(),
        child_frame: args.child_frame.clone(),
        tool_mass_kg: args.tool_mass_kg,
    };
    if let Some(path) = &args.dataset_result {
        let cal =
            source::from_solve_report(&read(path)?).map_err(|error| ExportCliError::Source {
                path: path.clone(),
                error,
            })?;
        return Ok(ExportInput {
            t_flange_sensor: cal.t_flange_sensor,
            tcp_offset_sensor_mm: args.tcp_offset_mm,
            kinematic_changes: cal.kinematic_changes,
            provenance: Provenance {
                source: path.display().to_string(),
                campaign: None,
                method: cal.method,
                t_flange_sensor_std: cal.t_flange_sensor_std,
            },
            target,
        });
    }
    let dir = state_dir(args)?;
    let record = match &args.calibration {
        Some(id) => {
            let valid = id.starts_with("cal-")
                && id.len() <= 40
                && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-');
            if !valid {
                return Err(ExportCliError::BadId(id.clone()));
            }
            let path = dir.join("calibrations").join(format!("{id}.json"));
            if !path.is_file() {
                return Err(ExportCliError::NoCalibration {
                    id: id.clone(),
                    dir: dir.join("calibrations"),
                });
            }
            read_record(&path)?
        }
        None => {
            let path = dir.join("active.json");
            if !path.is_file() {
                return Err(ExportCliError::NoActive(dir));
            }
            read_record(&path)?
        }
    };
    Ok(ExportInput {
        t_flange_sensor: record.t_flange_sensor,
        tcp_offset_sensor_mm: args.tcp_offset_mm,
        kinematic_changes: record_kinematics(&record),
        provenance: Provenance {
            source: record.id.clone(),
            campaign: Some(record.campaign.clone()),
            method: record.method.name().to_string(),
            t_flange_sensor_std: record.t_flange_sensor_std,
        },
        target,
    })
}

pub fn run(args: &ExportArgs, out: &mut dyn Write) -> Result<(), ExportCliError> {
    let input = input(args)?;
    out.write_all(export(&input, args.to)?.as_bytes())?;
    Ok(())
}

//! `scpcal simulate`: a dataset from the built-in simulated cell, with its ground truth.

use crate::core::sim::{SimCell, SimConfig, SimError};
use crate::daemon::atomic::{write_atomic, StoreIoError};
use crate::format::dataset::{Dataset, DatasetError, DatasetExtras, NoiseFigures};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Seed of every random draw (jig error, poses, noise). Default: the cell's own (1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The cell as a TOML file with the fields of `[sim]` (see config/scpcal.toml); default:
    /// the seed paper's experiment.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Poses per placement (default 7).
    #[arg(long)]
    pub poses: Option<usize>,
    /// Sensor noise, mm per coordinate (default 0.05).
    #[arg(long)]
    pub sensor_sigma_mm: Option<f64>,
    /// Where to write the dataset (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where to write the ground truth (true SCP, robot, jig, placements).
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Write(#[from] StoreIoError),
    #[error("writing the dataset: {0}")]
    Output(#[from] std::io::Error),
}

impl SimulateError {
    pub fn exit_code(&self) -> u8 {
        match self {
            SimulateError::Config { .. } | SimulateError::Sim(_) => super::EXIT_CONFIG,
            SimulateError::Dataset(_) => super::EXIT_DATA,
            SimulateError::Write(_) | SimulateError::Output(_) => super::EXIT_FAILURE,
        }
    }
}

pub fn run(args: &SimulateArgs, out: &mut dyn Write) -> Result<(), SimulateError> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| SimulateError::Config {
                path: path.clone(),
                message: e.to_string(),
            })?;
            toml::from_str::<SimConfig>(&text).map_err(|e| SimulateError::Config {
                path: path.clone(),
                message: e.to_string(),
            })?
        }
        None => SimConfig::default(),
    };
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(poses) = args.poses {
        config.poses_per_placement = poses;
    }
    if let Some(sigma) = args.sensor_sigma_mm {
        config.sensor_sigma_mm = sigma;
    }
    let cell = SimCell::new(&config)?;
    let data = cell.seeded_dataset()?;
    let dataset = Dataset {
        data,
        extras: DatasetExtras {
            noise: Some(NoiseFigures {
                sensor_sigma_mm: config.sensor_sigma_mm,
                joint_sigma_deg: config.joint_sigma_deg,
            }),
            priors: None,
            samples: Vec::new(),
        },
    };
    let mut json = dataset.to_json_string()?;
    json.push('\n');
    match &args.out {
        Some(path) => write_atomic(path, json.as_bytes())?,
        None => out.write_all(json.as_bytes())?,
    }
    if let Some(path) = &args.truth {
        let mut truth =
            serde_json::to_string_pretty(&cell.truth_file()).map_err(std::io::Error::other)?;
        truth.push('\n');
        write_atomic(path, truth.as_bytes())?;
    }
    Ok(())
}

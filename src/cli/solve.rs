//! `scpcal solve DATASET [--method ml|seed] [--params x,y,z,...] [--json] [--report FILE.svg]`:
//! load a dataset, identify, report. `ml` (the default) is in `ml_solve`; `seed` gets each
//! sample's jig pose from its five points and runs the seed's differencing.

use super::jig_pose::jig_pose;
use super::report::{BeforeAfter, Method, SkippedSample, SolveReport};
use super::{EXIT_DATA, EXIT_FAILURE, EXIT_USAGE};
use crate::core::data::CalibrationData;
use crate::core::identify::evaluation::{evaluate, EvaluationError};
use crate::core::identify::ml::MlError;
use crate::core::identify::seed::{self, SeedError, SeedOptions};
use crate::core::identify::ParamId;
use crate::core::pose::Iso3;
use crate::format::dataset::{Dataset, DatasetError, MAX_DATASET_BYTES};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Arguments of `scpcal solve`.
#[derive(Debug, Clone, clap::Args)]
pub struct SolveArgs {
    /// The dataset file (protocol/dataset.md).
    pub dataset: PathBuf,
    /// The estimator: `ml` (maximum likelihood, with uncertainty and validation) or `seed`
    /// (the seed paper's differencing, kept as a baseline).
    #[arg(long, value_enum, default_value = "ml")]
    pub method: Method,
    /// Parameters to identify, comma separated: the SCP's `x,y,z,rx,ry,rz` and kinematic ones
    /// (`theta4`, `d1`, `a2`, `alpha3`; 1-based joints). Default: the six SCP parameters.
    #[arg(long, value_delimiter = ',')]
    pub params: Option<Vec<String>>,
    /// Print the report as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also draw the report as an SVG picture into this file (Fig. 5 before/after, residuals
    /// per sample and string, singular value spectrum).
    #[arg(long, value_name = "FILE.svg")]
    pub report: Option<PathBuf>,
    /// ML only: robust loss against bad samples, `none`, `huber:K` or `cauchy:K` (K in units of
    /// a sample's RMS whitened residual, e.g. `huber:2`). Default: none.
    #[arg(long, value_name = "LOSS")]
    pub robust: Option<String>,
    /// ML only: also estimate the jig's string geometry (the drilled holes' positions).
    #[arg(long)]
    pub estimate_jig: bool,
}

/// Why a solve failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Dataset { path: PathBuf, source: DatasetError },
    #[error("--params: {0}")]
    Params(String),
    #[error("{path}: no sample gave a usable jig pose ({skipped} skipped)")]
    NoUsableSamples { path: PathBuf, skipped: usize },
    #[error("{path}: seed estimator: {source}")]
    Seed { path: PathBuf, source: SeedError },
    #[error("{path}: ML estimator: {source}")]
    Ml { path: PathBuf, source: MlError },
    #[error("--robust: {0}")]
    Robust(String),
    #[error("writing the report picture {path}: {source}")]
    Report {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: evaluation: {source}")]
    Evaluation {
        path: PathBuf,
        source: EvaluationError,
    },
    #[error("writing the report: {0}")]
    Output(std::io::Error),
}

impl SolveError {
    pub fn exit_code(&self) -> u8 {
        match self {
            SolveError::Params(_) | SolveError::Robust(_) => EXIT_USAGE,
            SolveError::Read { .. }
            | SolveError::Dataset { .. }
            | SolveError::NoUsableSamples { .. }
            | SolveError::Seed { .. }
            | SolveError::Ml { .. }
            | SolveError::Evaluation { .. } => EXIT_DATA,
            SolveError::Output(_) | SolveError::Report { .. } => EXIT_FAILURE,
        }
    }
}

/// Reads a dataset file, refusing files over the size cap before reading them whole.
pub fn read_dataset(path: &Path) -> Result<Dataset, SolveError> {
    let read_err = |source| SolveError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    let mut bytes = Vec::new();
    // One byte past the cap is enough to know the file is too large.
    file.take(MAX_DATASET_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(read_err)?;
    Dataset::from_json_bytes(&bytes).map_err(|source| SolveError::Dataset {
        path: path.to_path_buf(),
        source,
    })
}

/// The parameter list from `--params`, or the six SCP parameters.
pub fn parse_params(
    names: Option<&[String]>,
    data: &CalibrationData,
) -> Result<Vec<ParamId>, SolveError> {
    let Some(names) = names else {
        return Ok(ParamId::SENSOR_ALL.to_vec());
    };
    let mut params = Vec::with_capacity(names.len());
    for name in names {
        let name = name.trim();
        if name.is_empty() {
            return Err(SolveError::Params("empty parameter name".into()));
        }
        let p = ParamId::parse(name, &data.robot_nominal).map_err(SolveError::Params)?;
        if params.contains(&p) {
            return Err(SolveError::Params(format!("`{name}` is listed twice")));
        }
        params.push(p);
    }
    if params.is_empty() {
        return Err(SolveError::Params("no parameters given".into()));
    }
    Ok(params)
}

/// The samples whose jig pose could be computed, with those poses, and the others with why.
fn usable_samples(data: &CalibrationData) -> (CalibrationData, Vec<Iso3>, Vec<SkippedSample>) {
    let mut used = data.clone();
    used.samples.clear();
    let mut poses = Vec::new();
    let mut skipped = Vec::new();
    for s in &data.samples {
        match jig_pose(&data.jig, &s.points) {
            Ok(pose) => {
                used.samples.push(s.clone());
                poses.push(pose);
            }
            Err(reason) => {
                let placement = data
                    .placements
                    .get(s.placement)
                    .cloned()
                    .unwrap_or_default();
                tracing::warn!(sample = %s.id, %placement, %reason, "sample skipped: no jig pose");
                skipped.push(SkippedSample {
                    id: s.id.clone(),
                    placement,
                    reason,
                });
            }
        }
    }
    (used, poses, skipped)
}

/// Builds the report without printing it (the command's whole computation).
pub fn solve(args: &SolveArgs) -> Result<SolveReport, SolveError> {
    let path = &args.dataset;
    let dataset = read_dataset(path)?;
    let data = &dataset.data;
    let params = parse_params(args.params.as_deref(), data)?;
    match args.method {
        Method::Ml => super::ml_solve::solve_ml(args, &dataset, params),
        Method::Seed => {
            let (used, poses, skipped) = usable_samples(data);
            if used.samples.is_empty() {
                return Err(SolveError::NoUsableSamples {
                    path: path.clone(),
                    skipped: skipped.len(),
                });
            }
            let result = seed::identify(&used, &poses, &params, &SeedOptions::default()).map_err(
                |source| SolveError::Seed {
                    path: path.clone(),
                    source,
                },
            )?;
            let eval_err = |source| SolveError::Evaluation {
                path: path.clone(),
                source,
            };
            let before = evaluate(
                &used,
                &used.robot_nominal,
                &used.t_flange_sensor_nominal,
                &poses,
            )
            .map_err(eval_err)?;
            let after = evaluate(&used, &result.robot, &result.t_flange_sensor, &poses)
                .map_err(eval_err)?;
            let report = SolveReport::from_seed(
                path.display().to_string(),
                &used,
                data.samples.len(),
                skipped,
                &result,
                BeforeAfter { before, after },
            );
            if let Some(file) = &args.report {
                super::ml_solve::write_seed_svg(file, &report)?;
            }
            Ok(report)
        }
    }
}

/// Runs `scpcal solve`, writing the report to `out`.
pub fn run(args: &SolveArgs, out: &mut dyn Write) -> Result<(), SolveError> {
    let report = solve(args)?;
    let text = if args.json {
        let mut json = serde_json::to_string_pretty(&report)
            .map_err(|e| SolveError::Output(std::io::Error::other(e)))?;
        json.push('\n');
        json
    } else {
        report.to_text()
    };
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(SolveError::Output)
}

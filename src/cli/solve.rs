//! `scpcal solve DATASET [--method ml|seed] [--params x,y,z,...] [--kinematics listed|none|select]
//! [--priors] [--prior-angle-deg D] [--prior-length-mm L] [--prior-jig-mm H] [--prior-param NAME=STD]
//! [--json] [--report FILE.svg] [--strict] [--acceptance FILE.toml]`: the command's edge around
//! [`crate::solve`]: arguments, reading the file, printing the report with its verdict (and
//! drawing it, `solve_svg`), exit codes (3: `--strict` and the verdict is `fail`).

use super::{EXIT_CONFIG, EXIT_DATA, EXIT_FAILURE, EXIT_USAGE, EXIT_VERDICT_FAIL};
use crate::core::data::CalibrationData;
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use crate::format::dataset::{Dataset, DatasetError, MAX_DATASET_BYTES};
use crate::report::verdict::AcceptanceCriteria;
use crate::solve::{self as solver, KinematicsMode, Method, Solution, SolveOptions};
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
    /// Which kinematic parameters: `listed` (those in --params), `none` (SCP only; a
    /// kinematic name in --params is refused) or `select` (ML only: chosen on held-out
    /// placements among joint offsets, offsets and lengths, every DH parameter, MAP with
    /// priors).
    #[arg(long, value_enum, default_value = "listed")]
    pub kinematics: KinematicsMode,
    /// ML only: maximum a posteriori, a prior on every kinematic parameter (the dataset's
    /// priors when it states them, else 0.05 deg for angles and 0.5 mm for lengths). Implied
    /// by any --prior-* option.
    #[arg(long)]
    pub priors: bool,
    /// Prior std of every kinematic angle (joint offsets, alpha), degrees.
    #[arg(long, value_name = "DEG")]
    pub prior_angle_deg: Option<f64>,
    /// Prior std of every kinematic length (d, a), mm.
    #[arg(long, value_name = "MM")]
    pub prior_length_mm: Option<f64>,
    /// Prior std of every free jig hole coordinate, mm (with --estimate-jig).
    #[arg(long, value_name = "MM")]
    pub prior_jig_mm: Option<f64>,
    /// Per-parameter prior std in the parameter's unit, comma separated (`theta2=0.01,d1=1`).
    #[arg(long, value_delimiter = ',', value_name = "NAME=STD")]
    pub prior_param: Vec<String>,
    #[command(flatten)]
    pub verdict: VerdictArgs,
}

/// How `scpcal solve` judges its result (`[acceptance]`, protocol/solve-report.md).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct VerdictArgs {
    /// Exit with status 3 when the verdict is `fail` (the report is printed all the same).
    #[arg(long)]
    pub strict: bool,
    /// Judge against the `[acceptance]` table of this TOML file (the daemon's configuration,
    /// say; other tables are ignored). Default: the built-in criteria of config/reference.toml.
    #[arg(long, value_name = "FILE.toml")]
    pub acceptance: Option<PathBuf>,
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
    #[error("--robust: {0}")]
    Robust(String),
    #[error("prior: {0}")]
    Priors(String),
    #[error("{path}: {source}")]
    Solve {
        path: PathBuf,
        source: solver::SolveError,
    },
    #[error("writing the report picture {path}: {source}")]
    Report {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the report: {0}")]
    Output(std::io::Error),
    #[error("--acceptance {path}: {message}")]
    Acceptance { path: PathBuf, message: String },
    #[error("the result fails its verdict (--strict): {0}")]
    VerdictFailed(String),
}

impl SolveError {
    pub fn exit_code(&self) -> u8 {
        match self {
            SolveError::Params(_) | SolveError::Robust(_) | SolveError::Priors(_) => EXIT_USAGE,
            SolveError::Read { .. } | SolveError::Dataset { .. } | SolveError::Solve { .. } => {
                EXIT_DATA
            }
            SolveError::Output(_) | SolveError::Report { .. } => EXIT_FAILURE,
            SolveError::Acceptance { .. } => EXIT_CONFIG,
            SolveError::VerdictFailed(_) => EXIT_VERDICT_FAIL,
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

/// The priors of the --prior* options on top of the dataset's (or the class defaults); `None`
/// when no option asks for a prior (the solve then uses the dataset's, if any).
pub fn prior_options(
    args: &SolveArgs,
    dataset: &Dataset,
) -> Result<Option<PriorOptions>, SolveError> {
    let asked = args.priors
        || args.prior_angle_deg.is_some()
        || args.prior_length_mm.is_some()
        || args.prior_jig_mm.is_some()
        || !args.prior_param.is_empty();
    if !asked {
        return Ok(None);
    }
    let mut priors = dataset.extras.priors.clone().unwrap_or_default();
    if let Some(v) = args.prior_angle_deg {
        priors.angle_std_deg = v;
    }
    if let Some(v) = args.prior_length_mm {
        priors.length_std_mm = v;
    }
    if let Some(v) = args.prior_jig_mm {
        priors.jig_hole_std_mm = Some(v);
    }
    for item in &args.prior_param {
        let (name, value) = item
            .split_once('=')
            .ok_or_else(|| SolveError::Priors(format!("`{item}`: expected NAME=STD")))?;
        let value: f64 = value
            .trim()
            .parse()
            .map_err(|_| SolveError::Priors(format!("`{item}`: STD is not a number")))?;
        priors.per_param.insert(name.trim().to_string(), value);
    }
    priors
        .validate(&dataset.data.robot_nominal)
        .map_err(|e| SolveError::Priors(e.to_string()))?;
    Ok(Some(priors))
}

/// The solve options of a command line on a dataset.
pub fn options(args: &SolveArgs, dataset: &Dataset) -> Result<SolveOptions, SolveError> {
    let robust = match &args.robust {
        Some(r) => solver::parse_robust(r).map_err(SolveError::Robust)?,
        None => crate::core::identify::ml::RobustLoss::None,
    };
    Ok(SolveOptions {
        method: args.method,
        params: parse_params(args.params.as_deref(), &dataset.data)?,
        robust,
        estimate_jig: args.estimate_jig,
        noise: None,
        kinematics: args.kinematics,
        priors: prior_options(args, dataset)?,
        dataset_label: args.dataset.display().to_string(),
    })
}

/// Reads the dataset, solves, draws the picture when asked: the command's whole computation
/// without printing.
pub fn solve(args: &SolveArgs) -> Result<Solution, SolveError> {
    let dataset = read_dataset(&args.dataset)?;
    let opts = options(args, &dataset)?;
    let criteria = acceptance_criteria(&args.verdict)?;
    let mut solution = solver::solve(&dataset, &opts).map_err(|source| SolveError::Solve {
        path: args.dataset.clone(),
        source,
    })?;
    solution.report.judge(&criteria);
    if let Some(file) = &args.report {
        super::solve_svg::write_svg(file, &solution).map_err(|source| SolveError::Report {
            path: file.clone(),
            source,
        })?;
    }
    Ok(solution)
}

/// Runs `scpcal solve`, writing the report to `out`.
pub fn run(args: &SolveArgs, out: &mut dyn Write) -> Result<(), SolveError> {
    let report = solve(args)?.report;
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
        .map_err(SolveError::Output)?;
    strict_outcome(&args.verdict, &report)
}

/// The `[acceptance]` criteria `--acceptance` names, or the defaults.
pub fn acceptance_criteria(args: &VerdictArgs) -> Result<AcceptanceCriteria, SolveError> {
    let Some(path) = &args.acceptance else {
        return Ok(AcceptanceCriteria::default());
    };
    let bad = |message: String| SolveError::Acceptance {
        path: path.clone(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.message().to_string()))?;
    let criteria: AcceptanceCriteria = match table.get("acceptance") {
        None => AcceptanceCriteria::default(),
        Some(value) => value
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| bad(format!("[acceptance]: {}", e.message())))?,
    };
    criteria.validate().map_err(|e| bad(e.to_string()))?;
    Ok(criteria)
}

/// `--strict`: a failing verdict is an error (after the report was printed).
fn strict_outcome(args: &VerdictArgs, report: &solver::SolveReport) -> Result<(), SolveError> {
    match &report.verdict {
        Some(v) if args.strict && !v.passed() => {
            Err(SolveError::VerdictFailed(v.reasons.join("; ")))
        }
        _ => Ok(()),
    }
}

//! The identification layer: one dataset in, one typed [`Solution`] out. `scpcal solve` (file
//! in, report out) and the daemon's campaign (in-memory dataset and the jig poses its quality
//! gate already found) both call [`solve`]; neither knows how the other uses it.
//!
//! - [`report`]: the report of a solve (`--json`, `result.json`, the text report).
//! - `select`: which samples take part (the one selection both estimators use).
//! - `ml`, `seed`: the two estimators' paths from selected samples to a report.
//! - [`kinematics`]: which kinematic parameters (`none`, `listed`, `select` by predicted point
//!   error, `select_held_out` on held-out placements), and the report's prior and
//!   model-selection sections.
//!
//! Pure: no files, no sockets, no async. The caller reads the dataset and writes the outputs.

pub mod kinematics;
mod ml;
pub mod report;
mod seed;
mod select;

pub use kinematics::KinematicsMode;
pub use report::{IdentifiedParameter, Method, ResultSummary, SolveReport};
pub use select::SamplePose;

use crate::core::identify::evaluation::EvaluationError;
use crate::core::identify::ml::{MlError, MlSolution, NoiseModel, RobustLoss};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::seed::SeedError;
use crate::core::identify::ParamId;
use crate::format::dataset::Dataset;

/// What to identify and how.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveOptions {
    pub method: Method,
    /// The unknowns: SCP components and kinematic parameters.
    pub params: Vec<ParamId>,
    /// ML only: the robust loss against bad samples.
    pub robust: RobustLoss,
    /// ML only: also estimate the jig's string geometry.
    pub estimate_jig: bool,
    /// The noise figures the ML fit weights with; `None`: the dataset's own figures when it
    /// states them, else the defaults.
    pub noise: Option<NoiseModel>,
    /// Which kinematic parameters: those listed in `params` (the default), none, or chosen
    /// on held-out placements (ML only).
    pub kinematics: KinematicsMode,
    /// ML only: maximum a posteriori with these priors on the kinematic parameters (and the
    /// jig's holes); `None`: the dataset's priors when it states them, else maximum
    /// likelihood (`select` then uses the class defaults).
    pub priors: Option<PriorOptions>,
    /// How the report names the dataset (a file path, a campaign id).
    pub dataset_label: String,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            method: Method::Ml,
            params: ParamId::SENSOR_ALL.to_vec(),
            robust: RobustLoss::None,
            estimate_jig: false,
            noise: None,
            kinematics: KinematicsMode::Listed,
            priors: None,
            dataset_label: String::new(),
        }
    }
}

/// Why a solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("no parameter to identify")]
    NoParams,
    #[error("`{0}` is listed twice")]
    DuplicateParam(String),
    #[error("kinematics = none, but the parameter list names the kinematic parameter `{0}`")]
    KinematicsNone(String),
    #[error("{0} applies to the ML estimator only")]
    MlOnly(&'static str),
    #[error("{given} jig poses given for {samples} samples")]
    PosesMismatch { given: usize, samples: usize },
    #[error("no sample gave a usable jig pose ({skipped} skipped)")]
    NoUsableSamples { skipped: usize },
    #[error("seed estimator: {0}")]
    Seed(#[from] SeedError),
    #[error("ML estimator: {0}")]
    Ml(#[from] MlError),
    #[error("evaluation: {0}")]
    Evaluation(#[from] EvaluationError),
    #[error("kinematics = select: {0}")]
    Choice(String),
}

/// A finished identification.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Everything reported (serialisable; the text report is rendered from it).
    pub report: SolveReport,
    /// The ML estimator's whole solution (residual model, spectrum) for pictures; `None` for
    /// the seed.
    pub ml: Option<MlSolution>,
}

/// Identifies from a dataset, computing every sample's jig pose from its five points.
pub fn solve(dataset: &Dataset, opts: &SolveOptions) -> Result<Solution, SolveError> {
    solve_with_poses(dataset, &[], opts)
}

/// [`solve`] with the jig poses already known: `poses[i]` is sample `i`'s (or `None` where it
/// must be computed); an empty slice means none is known.
pub fn solve_with_poses(
    dataset: &Dataset,
    poses: &[Option<SamplePose>],
    opts: &SolveOptions,
) -> Result<Solution, SolveError> {
    let samples = dataset.data.samples.len();
    if !poses.is_empty() && poses.len() != samples {
        return Err(SolveError::PosesMismatch {
            given: poses.len(),
            samples,
        });
    }
    if opts.params.is_empty() {
        return Err(SolveError::NoParams);
    }
    for (i, p) in opts.params.iter().enumerate() {
        if opts.params[..i].contains(p) {
            return Err(SolveError::DuplicateParam(p.to_string()));
        }
    }
    if opts.method == Method::Seed {
        if opts.kinematics.is_select() {
            return Err(SolveError::MlOnly("kinematics = select"));
        }
        if opts.priors.is_some() {
            return Err(SolveError::MlOnly("a prior"));
        }
        if let Some(k) = opts.params.iter().find(|p| matches!(p, ParamId::Kin(_))) {
            if opts.kinematics == KinematicsMode::None {
                return Err(SolveError::KinematicsNone(k.to_string()));
            }
        }
    }
    let selection = select::select(&dataset.data, poses);
    match opts.method {
        Method::Ml => ml::solve(dataset, selection, opts),
        Method::Seed => seed::solve(&dataset.data, selection, opts),
    }
}

/// Parses a robust loss as written in `--robust` and `[estimator] robust`: `none`, `huber:K`
/// or `cauchy:K` (K > 0, in units of a sample's RMS whitened residual).
pub fn parse_robust(s: &str) -> Result<RobustLoss, String> {
    let bad = || format!("`{s}`: expected none, huber:K or cauchy:K with K > 0");
    if s == "none" {
        return Ok(RobustLoss::None);
    }
    let (kind, k) = s.split_once(':').ok_or_else(bad)?;
    let k: f64 = k.parse().map_err(|_| bad())?;
    if !(k.is_finite() && k > 0.0) {
        return Err(bad());
    }
    match kind {
        "huber" => Ok(RobustLoss::Huber { k }),
        "cauchy" => Ok(RobustLoss::Cauchy { k }),
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};

    #[test]
    fn robust_option_parses() {
        assert_eq!(parse_robust("none"), Ok(RobustLoss::None));
        assert_eq!(parse_robust("huber:1.5"), Ok(RobustLoss::Huber { k: 1.5 }));
        assert_eq!(parse_robust("cauchy:2"), Ok(RobustLoss::Cauchy { k: 2.0 }));
        for bad in [
            "huber",
            "huber:0",
            "huber:-1",
            "cauchy:x",
            "tukey:2",
            "huber:inf",
        ] {
            assert!(parse_robust(bad).is_err(), "{bad}");
        }
    }

    fn dataset() -> Dataset {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        Dataset::new(cell.seeded_dataset().unwrap())
    }

    #[test]
    fn bad_options_are_refused_before_any_arithmetic() {
        let d = dataset();
        let none = SolveOptions {
            params: vec![],
            ..SolveOptions::default()
        };
        assert_eq!(solve(&d, &none).unwrap_err(), SolveError::NoParams);
        let twice = SolveOptions {
            params: vec![ParamId::Sensor(0), ParamId::Sensor(0)],
            ..SolveOptions::default()
        };
        assert!(matches!(
            solve(&d, &twice).unwrap_err(),
            SolveError::DuplicateParam(_)
        ));
        let short = [None; 2];
        assert!(matches!(
            solve_with_poses(&d, &short, &SolveOptions::default()).unwrap_err(),
            SolveError::PosesMismatch { given: 2, .. }
        ));
    }

    #[test]
    fn a_kinematic_parameter_is_reported_in_robot_and_the_report_round_trips() {
        let d = dataset();
        let robot = &d.data.robot_nominal;
        let mut params = ParamId::SENSOR_ALL.to_vec();
        params.push(ParamId::parse("alpha4", robot).unwrap());
        for method in [Method::Ml, Method::Seed] {
            let opts = SolveOptions {
                method,
                params: params.clone(),
                ..SolveOptions::default()
            };
            let sol = solve(&d, &opts).unwrap();
            let names: Vec<&str> = sol.report.robot.iter().map(|p| p.name.as_str()).collect();
            assert_eq!(names, ["alpha4"], "{method:?}");
            assert_eq!(sol.report.robot[0].unit, "deg");
            assert_eq!(sol.report.robot[0].std.is_some(), method == Method::Ml);
            assert_eq!(sol.report.summary.samples_used, sol.report.samples_used);
            // The stored form reads back with every field (numbers as JSON parses them).
            let json = serde_json::to_string(&sol.report).unwrap();
            let back: SolveReport = serde_json::from_str(&json).unwrap();
            let as_read: serde_json::Value = serde_json::from_str(&json).unwrap();
            assert_eq!(serde_json::to_value(&back).unwrap(), as_read, "{method:?}");
            assert_eq!(back.ml.is_some(), method == Method::Ml);
            assert_eq!(back.robot.len(), 1);
        }
    }
}

//! The solve report: one serializable struct that `scpcal solve --json` prints as is, the
//! daemon stores inside `result.json`, and the human report is rendered from, so all three
//! always say the same thing. Units at this edge: mm and degrees; poses `trans-rz-ry-rx`.
//!
//! Method-specific figures go in their own optional fields (the ML estimator adds standard
//! deviations and its own solver figures the same way) so a reader of the JSON can rely on
//! `sensor`, `parameters`, `evaluation` and `residuals` whatever the method.

use crate::core::data::CalibrationData;
use crate::core::identify::evaluation::Evaluation;
use crate::core::identify::seed::SeedResult;
use crate::core::identify::ParamId;
use crate::core::pose::{Pose6, POSE_CONVENTION};
use crate::core::robot::RobotModel;
use crate::report::verdict::{self, AcceptanceCriteria, Verdict};
use serde::{Deserialize, Serialize};
use std::fmt::{self, Write as _};

/// The estimator that produced a report.
///
/// The one method type of the project: `scpcal solve --method`, the configuration's
/// `[estimator] method` and every report name it the same way (`ml`, `seed`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Maximum likelihood in the sensor's own measurements (the default).
    #[default]
    Ml,
    /// The seed paper's jig-origin differencing (Section 2).
    Seed,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ml => "ml",
            Method::Seed => "seed",
        }
    }
}

/// Everything `scpcal solve` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// The dataset file, as given on the command line.
    pub dataset: String,
    pub method: Method,
    /// The convention of `sensor` and `sensor_nominal`.
    pub pose_convention: String,
    /// The identified `t_flange_sensor` (mm, degrees).
    pub sensor: Pose6,
    /// The nominal `t_flange_sensor` from the dataset.
    pub sensor_nominal: Pose6,
    /// Every estimated parameter, nominal against identified.
    pub parameters: Vec<ParameterReport>,
    /// The identified kinematic parameters alone (empty when only the SCP was estimated).
    pub robot: Vec<IdentifiedParameter>,
    /// The headline figures.
    pub summary: ResultSummary,
    pub samples_total: usize,
    pub samples_used: usize,
    /// Samples left out because their jig pose could not be computed.
    pub skipped_samples: Vec<SkippedSample>,
    pub solver: SolverReport,
    /// The seed's Fig. 5 figures, with the nominal and the identified model.
    pub evaluation: BeforeAfter,
    /// After calibration: each sample's jig-origin deviation from its placement's mean.
    pub residuals: Vec<SampleResidual>,
    /// MAP only: every parameter with a prior, and how much the data moved it beyond it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub priors: Vec<super::kinematics::PriorRatioReport>,
    /// `kinematics = "select"` only: the candidate models' held-out errors and the choice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kinematics_selection: Option<super::kinematics::ModelSelectionReport>,
    /// The ML estimator's sections (`sensor_std`, held parameters, conditioning, residuals
    /// per string, validation), at the top level of the JSON.
    #[serde(flatten)]
    pub ml: Option<crate::report::ml::MlSection>,
    /// The verdict against the `[acceptance]` criteria ([`SolveReport::judge`]); absent only
    /// in results stored before verdicts were kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
}

/// One estimated parameter at the edge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterReport {
    /// `sensor.x` ... `sensor.rz`, or a kinematic name (`theta4`, `d1`, `a2`, `alpha3`).
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub nominal: f64,
    pub identified: f64,
    pub change: f64,
}

/// One identified kinematic parameter of the robot, as `active.json` carries it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentifiedParameter {
    /// `theta4`, `d1`, `a2`, `alpha3` (1-based joints, standard or modified DH as configured).
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub nominal: f64,
    pub value: f64,
    /// Standard deviation (same unit), `null` when the estimator gives none (seed).
    pub std: Option<f64>,
}

/// The headline figures of a solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultSummary {
    pub samples_used: usize,
    pub samples_total: usize,
    /// Seed Fig. 5: the largest distance deviation from its placement's mean, mm, with the
    /// nominal model and with the identified one.
    pub max_distance_deviation_before_mm: f64,
    pub max_distance_deviation_after_mm: f64,
    /// The largest 3-D jig-origin deviation with the identified model, mm.
    pub max_origin_deviation_after_mm: f64,
    /// ML only: RMS of the measured-minus-predicted coordinates, mm.
    pub rms_mm: Option<f64>,
    /// ML only: expected (RMS) error of the sensor origin on the flange, mm.
    pub sensor_origin_error_mm: Option<f64>,
}

/// A sample that did not take part, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedSample {
    pub id: String,
    pub placement: String,
    pub reason: String,
}

/// How the iteration went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverReport {
    pub iterations: usize,
    pub converged: bool,
    /// Why it stopped, in words.
    pub stop: String,
    /// The estimator's objective at the start and at the end, mm².
    pub initial_cost_mm2: f64,
    pub final_cost_mm2: f64,
    pub cost_history_mm2: Vec<f64>,
    /// Scalar equations used.
    pub equations: usize,
}

/// The same evaluation for the nominal and the identified model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeforeAfter {
    pub before: Evaluation,
    pub after: Evaluation,
}

/// One sample's residual after calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleResidual {
    pub id: String,
    pub placement: String,
    /// Jig origin minus the placement's mean jig origin, in `{B}`, mm.
    pub deviation_mm: [f64; 3],
    pub deviation_norm_mm: f64,
}

/// Each sample's jig-origin deviation from its placement's mean, from an evaluation.
pub(crate) fn residuals_of(after: &Evaluation) -> Vec<SampleResidual> {
    after
        .placements
        .iter()
        .flat_map(|p| {
            p.samples.iter().map(|s| SampleResidual {
                id: s.id.clone(),
                placement: p.name.clone(),
                deviation_mm: s.origin_deviation_mm,
                deviation_norm_mm: s.origin_deviation_norm_mm,
            })
        })
        .collect()
}

/// The value of one parameter at the edge (mm or degrees).
pub fn edge_value(p: ParamId, robot: &RobotModel, sensor: &Pose6) -> f64 {
    match p {
        ParamId::Sensor(i) => sensor.component(i),
        ParamId::Kin(k) => {
            let v = robot.param(k);
            if k.kind.is_angle() {
                v.to_degrees()
            } else {
                v
            }
        }
    }
}

impl ResultSummary {
    /// The figures of a solve on `samples_used` of `samples_total` samples.
    pub fn new(
        samples_used: usize,
        samples_total: usize,
        evaluation: &BeforeAfter,
        ml: Option<&crate::report::ml::MlSection>,
    ) -> Self {
        ResultSummary {
            samples_used,
            samples_total,
            max_distance_deviation_before_mm: evaluation.before.max_distance_deviation_mm,
            max_distance_deviation_after_mm: evaluation.after.max_distance_deviation_mm,
            max_origin_deviation_after_mm: evaluation.after.max_origin_deviation_mm,
            rms_mm: ml.map(|m| m.rms_mm),
            sensor_origin_error_mm: ml.map(|m| m.sensor_origin_error_mm),
        }
    }
}

impl SolveReport {
    /// The identified sensor pose's standard deviations, when the estimator gave all six.
    pub fn sensor_std(&self) -> Option<Pose6> {
        let s = &self.ml.as_ref()?.sensor_std;
        Some(Pose6 {
            x: s.x?,
            y: s.y?,
            z: s.z?,
            rx: s.rx?,
            ry: s.ry?,
            rz: s.rz?,
        })
    }

    /// Judges the report against `criteria` and keeps the verdict in it (a verdict already
    /// there is replaced). The figures are read from the report's own JSON, as a reader of
    /// `--json` would read them.
    pub fn judge(&mut self, criteria: &AcceptanceCriteria) -> &Verdict {
        self.verdict = None;
        let figures = serde_json::to_value(&*self)
            .map(|json| verdict::figures_from_report(&json))
            .unwrap_or_default();
        self.verdict.insert(verdict::judge(&figures, criteria))
    }

    /// One line for events and logs: the identified sensor pose, and the verdict.
    pub fn one_line(&self) -> String {
        let s = &self.sensor;
        let verdict = match self.verdict.as_ref().map(|v| v.verdict) {
            Some(verdict::Outcome::Pass) => "; verdict: pass",
            Some(verdict::Outcome::Fail) => "; verdict: fail",
            None => "",
        };
        format!(
            "sensor x {:.3} y {:.3} z {:.3} mm, rx {:.4} ry {:.4} rz {:.4} deg{verdict}",
            s.x, s.y, s.z, s.rx, s.ry, s.rz
        )
    }

    /// Builds the report of a seed solve on `data` (the samples that were used).
    pub fn from_seed(
        dataset: String,
        data: &CalibrationData,
        samples_total: usize,
        skipped_samples: Vec<SkippedSample>,
        result: &SeedResult,
        evaluation: BeforeAfter,
    ) -> Self {
        let sensor_nominal = Pose6::from_params(&data.t_flange_sensor_nominal);
        let sensor = Pose6::from_params(&result.t_flange_sensor);
        let parameters = result
            .params
            .iter()
            .map(|p| {
                let nominal = edge_value(*p, &data.robot_nominal, &sensor_nominal);
                let identified = edge_value(*p, &result.robot, &sensor);
                ParameterReport {
                    name: p.to_string(),
                    unit: p.unit().into(),
                    nominal,
                    identified,
                    change: identified - nominal,
                }
            })
            .collect();
        let robot = result
            .params
            .iter()
            .filter(|p| matches!(p, ParamId::Kin(_)))
            .map(|p| IdentifiedParameter {
                name: p.to_string(),
                unit: p.unit().into(),
                nominal: edge_value(*p, &data.robot_nominal, &sensor_nominal),
                value: edge_value(*p, &result.robot, &sensor),
                std: None,
            })
            .collect();
        let residuals = residuals_of(&evaluation.after);
        let summary = ResultSummary::new(data.samples.len(), samples_total, &evaluation, None);
        SolveReport {
            dataset,
            method: Method::Seed,
            pose_convention: POSE_CONVENTION.into(),
            sensor,
            sensor_nominal,
            parameters,
            robot,
            summary,
            samples_total,
            samples_used: data.samples.len(),
            skipped_samples,
            solver: SolverReport {
                iterations: result.iterations,
                converged: result.converged(),
                stop: result.stop.describe().to_string(),
                initial_cost_mm2: result.initial_cost_mm2,
                final_cost_mm2: result.final_cost_mm2,
                cost_history_mm2: result.cost_history_mm2.clone(),
                equations: result.equations,
            },
            evaluation,
            residuals,
            priors: Vec::new(),
            kinematics_selection: None,
            ml: None,
            verdict: None,
        }
    }

    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        // Writing to a String cannot fail.
        let _ = self.write_text(&mut s);
        s
    }

    fn write_text(&self, s: &mut String) -> fmt::Result {
        writeln!(
            s,
            "scpcal solve {} (method: {})",
            self.dataset,
            self.method.name()
        )?;
        writeln!(
            s,
            "samples: {} used of {}",
            self.samples_used, self.samples_total
        )?;
        for k in &self.skipped_samples {
            writeln!(
                s,
                "  skipped {} (placement {}): {}",
                k.id, k.placement, k.reason
            )?;
        }
        writeln!(s)?;
        if let Some(ml) = &self.ml {
            ml.write_parameters(s)?;
        } else {
            writeln!(
                s,
                "{:<14} {:>4} {:>14} {:>14} {:>12}",
                "parameter", "unit", "nominal", "identified", "change"
            )?;
            for p in &self.parameters {
                writeln!(
                    s,
                    "{:<14} {:>4} {:>14.4} {:>14.4} {:>+12.4}",
                    p.name, p.unit, p.nominal, p.identified, p.change
                )?;
            }
        }
        if !self.priors.is_empty() {
            writeln!(s)?;
            super::kinematics::write_prior_ratios(&self.priors, s)?;
        }
        if let Some(k) = &self.kinematics_selection {
            writeln!(s)?;
            k.write_text(s)?;
        }
        let v = &self.sensor;
        writeln!(
            s,
            "sensor ({}): x {:.4} y {:.4} z {:.4} mm, rx {:.4} ry {:.4} rz {:.4} deg",
            self.pose_convention, v.x, v.y, v.z, v.rx, v.ry, v.rz
        )?;
        writeln!(s)?;
        let o = &self.solver;
        writeln!(
            s,
            "solver: {} iterations, cost {:.6} -> {:.6} mm² ({} equations), {} ({})",
            o.iterations,
            o.initial_cost_mm2,
            o.final_cost_mm2,
            o.equations,
            if o.converged {
                "converged"
            } else {
                "NOT converged"
            },
            o.stop
        )?;
        writeln!(s)?;
        writeln!(
            s,
            "distance base -> jig origin, largest deviation from the placement mean (seed Fig. 5), mm:"
        )?;
        writeln!(
            s,
            "{:<12} {:>12} {:>12} {:>12}",
            "placement", "mean", "before", "after"
        )?;
        for (b, a) in self
            .evaluation
            .before
            .placements
            .iter()
            .zip(&self.evaluation.after.placements)
        {
            writeln!(
                s,
                "{:<12} {:>12.3} {:>12.4} {:>12.4}",
                b.name,
                a.mean_distance_mm,
                b.max_distance_deviation_mm,
                a.max_distance_deviation_mm
            )?;
        }
        writeln!(
            s,
            "{:<12} {:>12} {:>12.4} {:>12.4}",
            "all",
            "",
            self.evaluation.before.max_distance_deviation_mm,
            self.evaluation.after.max_distance_deviation_mm
        )?;
        writeln!(
            s,
            "largest jig-origin deviation (3-D), mm: before {:.4}, after {:.4}",
            self.evaluation.before.max_origin_deviation_mm,
            self.evaluation.after.max_origin_deviation_mm
        )?;
        writeln!(s)?;
        writeln!(
            s,
            "residuals after calibration (jig origin minus placement mean, in {{B}}, mm):"
        )?;
        writeln!(
            s,
            "{:<16} {:<10} {:>9} {:>9} {:>9} {:>9}",
            "sample", "placement", "dx", "dy", "dz", "|d|"
        )?;
        for r in &self.residuals {
            let d = r.deviation_mm;
            writeln!(
                s,
                "{:<16} {:<10} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
                r.id, r.placement, d[0], d[1], d[2], r.deviation_norm_mm
            )?;
        }
        if let Some(ml) = &self.ml {
            writeln!(s)?;
            ml.write_details(s)?;
        }
        if let Some(v) = &self.verdict {
            writeln!(s)?;
            write!(s, "{}", v.to_text())?;
        }
        Ok(())
    }
}

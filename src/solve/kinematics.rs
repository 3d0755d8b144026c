//! The kinematic model of a solve: which kinematic parameters are identified beside the SCP
//! (`--kinematics`, `[estimator] kinematics`), the priors they are weighted with, and the two
//! report sections that say what the data did: per parameter the posterior over prior standard
//! deviation, and for `select` the held-out error of every candidate model.
//!
//! Units at this edge: mm and degrees.

use super::SolveError;
use crate::core::data::CalibrationData;
use crate::core::identify::ml::{MlOptions, MlSolution};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::selection::{
    default_candidates, select_kinematics, ModelSelection, DEFAULT_MIN_RELATIVE_GAIN,
};
use crate::core::identify::ParamId;
use crate::core::robot::KinParam;
use serde::{Deserialize, Serialize};
use std::fmt::{self, Write as _};

/// Which kinematic parameters a solve identifies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum KinematicsMode {
    /// The SCP only: a kinematic parameter in the parameter list is refused.
    None,
    /// Exactly the kinematic parameters in the parameter list (the default; the default list
    /// names none, so the default solve is SCP only).
    #[default]
    Listed,
    /// Chosen on held-out placements: SCP only, + joint offsets, + offsets and lengths, +
    /// every DH parameter (and the listed kinematic parameters as one more candidate), each
    /// MAP with priors; the one with the smallest leave-one-placement-out error wins if it
    /// beats SCP only by [`DEFAULT_MIN_RELATIVE_GAIN`]. ML only.
    Select,
}

impl KinematicsMode {
    pub fn name(self) -> &'static str {
        match self {
            KinematicsMode::None => "none",
            KinematicsMode::Listed => "listed",
            KinematicsMode::Select => "select",
        }
    }
}

/// How much the data moved one parameter beyond its prior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorRatioReport {
    /// `theta2`, `a3`, `jig.B_top.z`, ...
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub prior_std: f64,
    /// The posterior std with the noise figures as configured, NOT scaled by the variance
    /// factor (unlike the estimate's std in the report's parameters): the same footing as the
    /// prior and `ratio`, so `posterior_std = ratio * prior_std`. Scaling it would mix the
    /// data's fit into a comparison with a tolerance that the fit does not change.
    pub posterior_std: f64,
    /// Posterior over prior std with the noise figures as configured (at most 1): 1 when the
    /// data added nothing, 0.1 when they know the parameter ten times better than the prior.
    pub ratio: f64,
}

/// One candidate model of `kinematics = "select"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelScoreReport {
    /// `scp`, `scp+joint-offsets`, `scp+offsets+lengths`, `scp+all-dh`, `scp+listed`.
    pub name: String,
    /// The kinematic parameters it identifies beside the SCP.
    pub kinematics: Vec<String>,
    /// Leave-one-placement-out RMS of the measured-minus-predicted `(y, z)`, mm; `null` when
    /// some placement could not be predicted (then `error` says why).
    pub held_out_rms_mm: Option<f64>,
    pub error: Option<String>,
}

/// What `kinematics = "select"` chose and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSelectionReport {
    pub candidates: Vec<ModelScoreReport>,
    /// The name of the chosen candidate (its parameters are the report's `robot`).
    pub chosen: String,
    /// Held-out error without kinematic parameters (SCP only) and with the chosen ones, mm.
    pub held_out_without_mm: Option<f64>,
    pub held_out_with_mm: Option<f64>,
    /// How much better (relative) than SCP only a kinematic model had to predict.
    pub min_relative_gain: f64,
}

impl ModelSelectionReport {
    fn new(sel: &ModelSelection, min_relative_gain: f64) -> Self {
        ModelSelectionReport {
            candidates: sel
                .scores
                .iter()
                .map(|s| ModelScoreReport {
                    name: s.name.clone(),
                    kinematics: s.kinematics.iter().map(KinParam::to_string).collect(),
                    held_out_rms_mm: s.held_out_rms_mm,
                    error: s.error.clone(),
                })
                .collect(),
            chosen: sel.chosen().name.clone(),
            held_out_without_mm: sel.without_kinematics_mm(),
            held_out_with_mm: sel.with_chosen_mm(),
            min_relative_gain,
        }
    }

    pub fn write_text(&self, s: &mut String) -> fmt::Result {
        let mm = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.4}"));
        writeln!(
            s,
            "kinematic model chosen on held-out placements (leave one placement out, RMS of \
             measured - predicted (y, z), mm; a kinematic model must beat SCP only by {:.0} %):",
            100.0 * self.min_relative_gain
        )?;
        for c in &self.candidates {
            let mark = if c.name == self.chosen { "*" } else { " " };
            write!(
                s,
                " {mark} {:<22} {:>10} ({} kinematic parameters)",
                c.name,
                mm(c.held_out_rms_mm),
                c.kinematics.len()
            )?;
            match &c.error {
                Some(e) => writeln!(s, ": {e}")?,
                None => writeln!(s)?,
            }
        }
        writeln!(
            s,
            "held-out error: {} mm without kinematic parameters, {} mm with the chosen ones ({})",
            mm(self.held_out_without_mm),
            mm(self.held_out_with_mm),
            self.chosen
        )
    }
}

/// The posterior over prior std of every parameter of `sol` that had a prior.
pub fn prior_ratios(sol: &MlSolution) -> Vec<PriorRatioReport> {
    sol.prior_ratios()
        .into_iter()
        .map(|r| PriorRatioReport {
            name: r.name,
            unit: if r.unknown.is_angle() { "deg" } else { "mm" }.into(),
            prior_std: r.prior_std,
            // `r.posterior_std` is the estimate's std, scaled by the variance factor; the
            // ratio is not: the section reports both on the ratio's footing.
            posterior_std: r.prior_std * r.ratio,
            ratio: r.ratio,
        })
        .collect()
}

/// The prior table of a report.
pub fn write_prior_ratios(ratios: &[PriorRatioReport], s: &mut String) -> fmt::Result {
    writeln!(
        s,
        "priors (MAP): how much the data moved each parameter beyond its prior \
         (posterior / prior std; 1 = the data added nothing):"
    )?;
    writeln!(
        s,
        "{:<20} {:>4} {:>12} {:>14} {:>8}",
        "parameter", "unit", "prior std", "posterior std", "ratio"
    )?;
    for r in ratios {
        writeln!(
            s,
            "{:<20} {:>4} {:>12.4} {:>14.4} {:>8.3}",
            r.name, r.unit, r.prior_std, r.posterior_std, r.ratio
        )?;
    }
    Ok(())
}

/// Checks the mode against the listed parameters and, for `select`, chooses the kinematic
/// parameters on held-out placements: `ml_opts.params` and `ml_opts.priors` become the chosen
/// model's (priors: as given, else the class defaults).
pub(super) fn resolve(
    data: &CalibrationData,
    mode: KinematicsMode,
    ml_opts: &mut MlOptions,
) -> Result<Option<ModelSelectionReport>, SolveError> {
    let listed: Vec<KinParam> = ml_opts
        .params
        .iter()
        .filter_map(|p| match p {
            ParamId::Kin(k) => Some(*k),
            ParamId::Sensor(_) => None,
        })
        .collect();
    match mode {
        KinematicsMode::Listed => Ok(None),
        KinematicsMode::None => match listed.first() {
            Some(k) => Err(SolveError::KinematicsNone(k.to_string())),
            None => Ok(None),
        },
        KinematicsMode::Select => {
            let mut base = ml_opts.clone();
            base.params.retain(|p| matches!(p, ParamId::Sensor(_)));
            if base.priors.is_none() {
                base.priors = Some(PriorOptions::default());
            }
            let mut candidates = default_candidates(&data.robot_nominal);
            if !listed.is_empty() && !candidates.iter().any(|(_, c)| *c == listed) {
                candidates.push(("scp+listed".to_string(), listed));
            }
            let selection = select_kinematics(data, &base, &candidates, DEFAULT_MIN_RELATIVE_GAIN)?;
            base.params.extend(
                selection
                    .chosen()
                    .kinematics
                    .iter()
                    .map(|k| ParamId::Kin(*k)),
            );
            *ml_opts = base;
            Ok(Some(ModelSelectionReport::new(
                &selection,
                DEFAULT_MIN_RELATIVE_GAIN,
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};
    use crate::format::dataset::Dataset;
    use crate::solve::{solve, Method, SolveOptions};

    fn dataset() -> Dataset {
        Dataset::new(
            SimCell::new(&SimConfig::default())
                .unwrap()
                .seeded_dataset()
                .unwrap(),
        )
    }

    fn with_kinematics(d: &Dataset, names: &[&str]) -> Vec<ParamId> {
        let mut params = ParamId::SENSOR_ALL.to_vec();
        params.extend(
            names
                .iter()
                .map(|n| ParamId::parse(n, &d.data.robot_nominal).unwrap()),
        );
        params
    }

    #[test]
    fn none_refuses_a_kinematic_parameter_and_seed_refuses_map() {
        let d = dataset();
        let opts = SolveOptions {
            params: with_kinematics(&d, &["theta2"]),
            kinematics: KinematicsMode::None,
            ..SolveOptions::default()
        };
        for method in [Method::Ml, Method::Seed] {
            let e = solve(
                &d,
                &SolveOptions {
                    method,
                    ..opts.clone()
                },
            )
            .unwrap_err();
            assert_eq!(e, SolveError::KinematicsNone("theta2".into()), "{method:?}");
        }
        let seed_select = SolveOptions {
            method: Method::Seed,
            kinematics: KinematicsMode::Select,
            ..SolveOptions::default()
        };
        assert!(matches!(
            solve(&d, &seed_select).unwrap_err(),
            SolveError::MlOnly(_)
        ));
        // SCP only under `none` is the default solve.
        let none = solve(
            &d,
            &SolveOptions {
                kinematics: KinematicsMode::None,
                ..SolveOptions::default()
            },
        )
        .unwrap();
        let default = solve(&d, &SolveOptions::default()).unwrap();
        assert_eq!(none.report.sensor, default.report.sensor);
        assert!(default.report.priors.is_empty());
        assert!(default.report.kinematics_selection.is_none());
    }

    #[test]
    fn listed_with_priors_reports_every_ratio() {
        let d = dataset();
        let opts = SolveOptions {
            params: with_kinematics(&d, &["d1", "a2", "alpha4"]),
            priors: Some(PriorOptions::default()),
            ..SolveOptions::default()
        };
        let report = solve(&d, &opts).unwrap().report;
        let names: Vec<&str> = report.priors.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["d1", "a2", "alpha4"]);
        for p in &report.priors {
            assert!(p.ratio > 0.0 && p.ratio <= 1.0 + 1e-9, "{p:?}");
            assert!(p.posterior_std > 0.0 && p.prior_std > 0.0, "{p:?}");
            // One footing: the posterior std is never wider than the prior (a std scaled by
            // a variance factor above 1 could be) and is the ratio's numerator.
            assert!(p.posterior_std <= p.prior_std * (1.0 + 1e-9), "{p:?}");
            assert!(
                (p.posterior_std / p.prior_std - p.ratio).abs() < 1e-12,
                "{p:?}"
            );
        }
        // d1 moves the whole cell along the base z axis: jig-relative data cannot see it, so
        // its posterior is its prior.
        assert!(report.priors[0].ratio > 0.99, "{:?}", report.priors[0]);
        assert_eq!(report.priors[0].unit, "mm");
        assert_eq!(report.priors[2].unit, "deg");
        let text = report.to_text();
        assert!(text.contains("priors (MAP)"), "{text}");
        // The dataset's priors are used when the options name none.
        let mut stated = d.clone();
        stated.extras.priors = Some(PriorOptions::default());
        let replay = solve(
            &stated,
            &SolveOptions {
                priors: None,
                ..opts.clone()
            },
        )
        .unwrap()
        .report;
        assert_eq!(replay.priors, report.priors);
    }

    #[test]
    fn select_reports_the_candidates_and_is_never_worse_than_scp_only() {
        let d = dataset();
        let opts = SolveOptions {
            kinematics: KinematicsMode::Select,
            params: with_kinematics(&d, &["theta5"]),
            ..SolveOptions::default()
        };
        let report = solve(&d, &opts).unwrap().report;
        let sel = report.kinematics_selection.clone().expect("a selection");
        let names: Vec<&str> = sel.candidates.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "scp",
                "scp+joint-offsets",
                "scp+offsets+lengths",
                "scp+all-dh",
                "scp+listed"
            ]
        );
        let (without, with) = (
            sel.held_out_without_mm.unwrap(),
            sel.held_out_with_mm.unwrap(),
        );
        assert!(with <= without, "{with} > {without}");
        let chosen = sel
            .candidates
            .iter()
            .find(|c| c.name == sel.chosen)
            .unwrap();
        let robot: Vec<&str> = report.robot.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(robot, chosen.kinematics);
        assert_eq!(report.priors.len(), chosen.kinematics.len());
        let json = serde_json::to_value(&report).unwrap();
        assert_eq!(json["kinematics_selection"]["chosen"], sel.chosen.as_str());
        assert!(report.to_text().contains("held-out error:"));
    }
}

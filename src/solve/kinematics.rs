//! The kinematic model of a solve: which kinematic parameters are identified beside the SCP
//! (`--kinematics`, `[estimator] kinematics`), the priors they are weighted with, and the two
//! report sections that say what the data did: per parameter the posterior over prior standard
//! deviation, and for `select` the predicted point error of every candidate model (for
//! `select_held_out` its leave-one-placement-out error).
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
use crate::core::plan::model_choice::{
    choose_by_predicted_error, ChoiceError, PredictedChoice, DEFAULT_PREDICTED_GAIN,
};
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
    /// Chosen by the point error each model is predicted to leave
    /// ([`crate::core::plan::model_choice`]): SCP only, + joint offsets, + offsets and
    /// lengths, + every DH parameter (and the listed kinematic parameters as one more
    /// candidate), each MAP with priors, the priors' and the noise's scale estimated from the
    /// residuals; a kinematic model must beat SCP only by [`DEFAULT_PREDICTED_GAIN`]. ML only.
    Select,
    /// The same candidates chosen by the leave-one-placement-out error (the choice before
    /// issue 26; noisy with three placements): the smallest wins if it beats SCP only by
    /// [`DEFAULT_MIN_RELATIVE_GAIN`]. ML only.
    #[value(name = "select_held_out")]
    SelectHeldOut,
}

impl KinematicsMode {
    pub fn name(self) -> &'static str {
        match self {
            KinematicsMode::None => "none",
            KinematicsMode::Listed => "listed",
            KinematicsMode::Select => "select",
            KinematicsMode::SelectHeldOut => "select_held_out",
        }
    }

    /// `select` or `select_held_out`: the kinematic model is chosen (MAP, ML only).
    pub fn is_select(self) -> bool {
        matches!(self, KinematicsMode::Select | KinematicsMode::SelectHeldOut)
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

/// One candidate model of `kinematics = "select"` / `"select_held_out"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelScoreReport {
    /// `scp`, `scp+joint-offsets`, `scp+offsets+lengths`, `scp+all-dh`, `scp+listed`.
    pub name: String,
    /// The kinematic parameters it identifies beside the SCP.
    pub kinematics: Vec<String>,
    /// `select`: the predicted RMS point error over the campaign's poses after the best
    /// rigid alignment, mm; `null` under `select_held_out` or when it cannot be predicted.
    pub predicted_mm: Option<f64>,
    /// `select_held_out`: leave-one-placement-out RMS of the measured-minus-predicted
    /// `(y, z)`, mm; `null` under `select` or when some placement could not be predicted.
    pub held_out_rms_mm: Option<f64>,
    pub error: Option<String>,
}

/// What `kinematics = "select"` (or `"select_held_out"`) chose and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSelectionReport {
    /// `predicted_point_error` (`select`) or `held_out_placements` (`select_held_out`).
    pub criterion: String,
    pub candidates: Vec<ModelScoreReport>,
    /// The name of the chosen candidate (its parameters are the report's `robot`).
    pub chosen: String,
    /// `select`: the kinematic priors' scale the residuals support (empirical Bayes; 1: as
    /// stated) and the noise variance over the stated (the variance factor); `null` otherwise.
    pub kin_prior_scale: Option<f64>,
    pub noise_variance_scale: Option<f64>,
    /// The criterion's figure without kinematic parameters (SCP only) and with the chosen
    /// ones, mm (predicted point error or held-out error).
    pub without_mm: Option<f64>,
    pub with_mm: Option<f64>,
    /// How much better (relative) than SCP only a kinematic model had to be.
    pub min_relative_gain: f64,
}

impl ModelSelectionReport {
    fn held_out(sel: &ModelSelection, min_relative_gain: f64) -> Self {
        ModelSelectionReport {
            criterion: "held_out_placements".into(),
            candidates: sel
                .scores
                .iter()
                .map(|s| ModelScoreReport {
                    name: s.name.clone(),
                    kinematics: s.kinematics.iter().map(KinParam::to_string).collect(),
                    predicted_mm: None,
                    held_out_rms_mm: s.held_out_rms_mm,
                    error: s.error.clone(),
                })
                .collect(),
            chosen: sel.chosen().name.clone(),
            kin_prior_scale: None,
            noise_variance_scale: None,
            without_mm: sel.without_kinematics_mm(),
            with_mm: sel.with_chosen_mm(),
            min_relative_gain,
        }
    }

    fn predicted(choice: &PredictedChoice, min_relative_gain: f64) -> Self {
        ModelSelectionReport {
            criterion: "predicted_point_error".into(),
            candidates: choice
                .scores
                .iter()
                .map(|s| ModelScoreReport {
                    name: s.name.clone(),
                    kinematics: s.kinematics.iter().map(KinParam::to_string).collect(),
                    predicted_mm: s.predicted_mm,
                    held_out_rms_mm: None,
                    error: s.error.clone(),
                })
                .collect(),
            chosen: choice.chosen().name.clone(),
            kin_prior_scale: Some(choice.spread.kin_prior_scale),
            noise_variance_scale: Some(choice.spread.noise_variance_scale),
            without_mm: choice.scores[0].predicted_mm,
            with_mm: choice.chosen().predicted_mm,
            min_relative_gain,
        }
    }

    pub fn write_text(&self, s: &mut String) -> fmt::Result {
        let mm = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.4}"));
        let predicted = self.criterion == "predicted_point_error";
        if predicted {
            writeln!(
                s,
                "kinematic model chosen by predicted point error (RMS over the campaign's poses \
                 after the best rigid alignment, mm; a kinematic model must beat SCP only by \
                 {:.0} %):",
                100.0 * self.min_relative_gain
            )?;
        } else {
            writeln!(
                s,
                "kinematic model chosen on held-out placements (leave one placement out, RMS of \
                 measured - predicted (y, z), mm; a kinematic model must beat SCP only by {:.0} %):",
                100.0 * self.min_relative_gain
            )?;
        }
        for c in &self.candidates {
            let mark = if c.name == self.chosen { "*" } else { " " };
            let figure = if predicted {
                c.predicted_mm
            } else {
                c.held_out_rms_mm
            };
            write!(
                s,
                " {mark} {:<22} {:>10} ({} kinematic parameters)",
                c.name,
                mm(figure),
                c.kinematics.len()
            )?;
            match &c.error {
                Some(e) => writeln!(s, ": {e}")?,
                None => writeln!(s)?,
            }
        }
        if let (Some(k), Some(v)) = (self.kin_prior_scale, self.noise_variance_scale) {
            writeln!(
                s,
                "the residuals support kinematic errors {k:.2} times the priors and a noise \
                 variance {v:.2} times the stated"
            )?;
        }
        writeln!(
            s,
            "{} error: {} mm without kinematic parameters, {} mm with the chosen ones ({})",
            if predicted { "predicted" } else { "held-out" },
            mm(self.without_mm),
            mm(self.with_mm),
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
        KinematicsMode::Select | KinematicsMode::SelectHeldOut => {
            let mut base = ml_opts.clone();
            base.params.retain(|p| matches!(p, ParamId::Sensor(_)));
            if base.priors.is_none() {
                base.priors = Some(PriorOptions::default());
            }
            let mut candidates = default_candidates(&data.robot_nominal);
            if !listed.is_empty() && !candidates.iter().any(|(_, c)| *c == listed) {
                candidates.push(("scp+listed".to_string(), listed));
            }
            let (kinematics, report) = if mode == KinematicsMode::SelectHeldOut {
                let selection =
                    select_kinematics(data, &base, &candidates, DEFAULT_MIN_RELATIVE_GAIN)?;
                (
                    selection.chosen().kinematics.clone(),
                    ModelSelectionReport::held_out(&selection, DEFAULT_MIN_RELATIVE_GAIN),
                )
            } else {
                let (choice, _) =
                    choose_by_predicted_error(data, &base, &candidates, DEFAULT_PREDICTED_GAIN)
                        .map_err(|e| match e {
                            ChoiceError::Ml(e) => SolveError::Ml(e),
                            other => SolveError::Choice(other.to_string()),
                        })?;
                (
                    choice.chosen().kinematics.clone(),
                    ModelSelectionReport::predicted(&choice, DEFAULT_PREDICTED_GAIN),
                )
            };
            base.params
                .extend(kinematics.iter().map(|k| ParamId::Kin(*k)));
            *ml_opts = base;
            Ok(Some(report))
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
    fn select_held_out_reports_the_candidates_and_is_never_worse_than_scp_only() {
        let d = dataset();
        let opts = SolveOptions {
            kinematics: KinematicsMode::SelectHeldOut,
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
        assert_eq!(sel.criterion, "held_out_placements");
        let (without, with) = (sel.without_mm.unwrap(), sel.with_mm.unwrap());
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

    /// `select` on the seed's wrist-only campaign: every candidate predicted, the chosen one
    /// the smallest (or SCP only within the margin), the spread reported.
    #[test]
    fn select_reports_the_predicted_point_error_of_every_candidate() {
        let d = dataset();
        let opts = SolveOptions {
            kinematics: KinematicsMode::Select,
            ..SolveOptions::default()
        };
        let report = solve(&d, &opts).unwrap().report;
        let sel = report.kinematics_selection.clone().expect("a selection");
        assert_eq!(sel.criterion, "predicted_point_error");
        assert_eq!(sel.candidates.len(), 4);
        let figures: Vec<f64> = sel
            .candidates
            .iter()
            .map(|c| c.predicted_mm.expect("predicted"))
            .collect();
        assert!(sel.candidates.iter().all(|c| c.held_out_rms_mm.is_none()));
        let with = sel.with_mm.unwrap();
        let without = sel.without_mm.unwrap();
        assert_eq!(without, figures[0]);
        if sel.chosen == "scp" {
            assert!(figures[1..]
                .iter()
                .all(|v| *v >= without * (1.0 - DEFAULT_PREDICTED_GAIN)));
        } else {
            assert!(with < without * (1.0 - DEFAULT_PREDICTED_GAIN));
            assert_eq!(with, figures.iter().copied().fold(f64::INFINITY, f64::min));
        }
        assert!(sel.kin_prior_scale.unwrap() > 0.0);
        assert!(sel.noise_variance_scale.unwrap() > 0.0);
        let text = report.to_text();
        assert!(text.contains("chosen by predicted point error"), "{text}");
        // The seed method refuses both selections.
        for kinematics in [KinematicsMode::Select, KinematicsMode::SelectHeldOut] {
            let seed = SolveOptions {
                method: Method::Seed,
                kinematics,
                ..SolveOptions::default()
            };
            assert!(matches!(
                solve(&d, &seed).unwrap_err(),
                SolveError::MlOnly(_)
            ));
        }
    }
}

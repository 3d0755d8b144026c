//! The verdict on a calibration result: does it meet the cell's `[acceptance]` criteria?
//!
//! A pure function of plain figures ([`VerdictFigures`]), so the CLI, the daemon and tests
//! judge alike. Every criterion is checked, and every failing one is named with its figure and
//! its limit. A figure that is missing fails its criterion: a result is accepted on evidence,
//! never for lack of it. In particular an estimator that gives no uncertainty (the seed's)
//! can never pass.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// `[acceptance]` in the configuration. Lengths mm, angles degrees. The defaults fit the seed
/// cell (three placements of seven poses, sensor noise 0.05 mm): its ML results have a largest
/// position std of 0.29-0.40 mm, a largest rotation std of about 0.05 deg, leave-one-placement-out
/// RMS of 0.06-0.10 mm with a largest sample RMS of 0.09-0.13 mm, and a variance factor of
/// 1.08-1.23 (`scpcal simulate --seed N` for N = 1..5, then `scpcal solve --json`); the demo's
/// campaign through the mock sensor's rendered profiles has a variance factor of 0.29.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AcceptanceCriteria {
    /// Largest standard deviation of the SCP's x, y, z, mm.
    pub max_position_std_mm: f64,
    /// Largest standard deviation of the SCP's rx, ry, rz, degrees.
    pub max_rotation_std_deg: f64,
    /// Largest leave-one-placement-out prediction RMS over the placements, mm.
    pub max_lopo_rms_mm: f64,
    /// Largest single-sample RMS in the leave-one-placement-out predictions, mm.
    pub max_lopo_residual_mm: f64,
    /// The a-posteriori variance factor must lie in `[low, high]`: above 1 the noise figures
    /// are too optimistic (or the model is wrong) and the stds too small; below 1 they are
    /// pessimistic, which errs on the safe side, so only a factor far below 1 (noise figures
    /// plainly wrong) fails. The demo's cell, whose extracted profiles are less noisy than the
    /// configured 0.05 mm, gives 0.29.
    pub variance_factor_range: [f64; 2],
    /// Fewest samples the estimator used.
    pub min_samples: usize,
    /// Fewest placements of the jig with samples.
    pub min_placements: usize,
    /// `scpcal ctl verify`: the largest jig-origin deviation between its poses that still
    /// passes, mm. The seed cell's identified model leaves a largest 3-D jig-origin deviation
    /// of 0.4-0.7 mm within a placement (`summary.max_origin_deviation_after_mm`), so 1 mm
    /// leaves room for a fresh view without hiding a calibration that no longer fits.
    pub max_verify_deviation_mm: f64,
}

impl Default for AcceptanceCriteria {
    fn default() -> Self {
        AcceptanceCriteria {
            max_position_std_mm: 0.5,
            max_rotation_std_deg: 0.1,
            max_lopo_rms_mm: 0.15,
            max_lopo_residual_mm: 0.3,
            variance_factor_range: [0.1, 3.0],
            min_samples: 15,
            min_placements: 3,
            max_verify_deviation_mm: 1.0,
        }
    }
}

/// Criteria that cannot judge anything.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AcceptanceError {
    #[error("[acceptance] {0} must be a positive finite number")]
    NotPositive(&'static str),
    #[error("[acceptance] variance_factor_range must be [low, high] with 0 <= low < high, finite")]
    BadRange,
}

impl AcceptanceCriteria {
    pub fn validate(&self) -> Result<(), AcceptanceError> {
        for (name, v) in [
            ("max_position_std_mm", self.max_position_std_mm),
            ("max_rotation_std_deg", self.max_rotation_std_deg),
            ("max_lopo_rms_mm", self.max_lopo_rms_mm),
            ("max_lopo_residual_mm", self.max_lopo_residual_mm),
            ("max_verify_deviation_mm", self.max_verify_deviation_mm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AcceptanceError::NotPositive(name));
            }
        }
        let [lo, hi] = self.variance_factor_range;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi) {
            return Err(AcceptanceError::BadRange);
        }
        Ok(())
    }
}

/// The figures a verdict is made of, all at the edge (mm, degrees). `None` is "the result
/// does not give it".
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VerdictFigures {
    /// The estimator (`ml`, `seed`), for the messages.
    pub method: String,
    /// Whether the estimator gives an uncertainty at all.
    pub has_uncertainty: bool,
    /// Largest std of x, y, z, mm.
    pub max_position_std_mm: Option<f64>,
    /// Largest std of rx, ry, rz, degrees.
    pub max_rotation_std_deg: Option<f64>,
    /// Largest leave-one-placement-out RMS over the placements, mm.
    pub lopo_rms_mm: Option<f64>,
    /// Largest single-sample RMS in those predictions, mm.
    pub lopo_max_residual_mm: Option<f64>,
    pub variance_factor: Option<f64>,
    /// Samples the estimator used.
    pub samples: usize,
    /// Placements with samples.
    pub placements: usize,
}

/// `pass` or `fail`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Pass,
    Fail,
}

/// One criterion, checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    /// The `[acceptance]` key.
    pub criterion: String,
    /// The result's figure, `null` when it has none.
    pub figure: Option<f64>,
    /// The limit, in words (`<= 0.5 mm`, `in [0.3, 3]`).
    pub limit: String,
    pub passed: bool,
    /// A sentence with the figure, for people.
    pub message: String,
}

/// The verdict: `pass` only when every check passed; `reasons` are the failed checks' messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Verdict {
    pub verdict: Outcome,
    pub reasons: Vec<String>,
    pub checks: Vec<Check>,
}

impl Verdict {
    pub fn passed(&self) -> bool {
        self.verdict == Outcome::Pass
    }

    /// `verdict: pass` or `verdict: fail` and one indented line per reason.
    pub fn to_text(&self) -> String {
        let mut s = match self.verdict {
            Outcome::Pass => "verdict: pass (every [acceptance] criterion is met)\n".to_string(),
            Outcome::Fail => "verdict: fail\n".to_string(),
        };
        for r in &self.reasons {
            s.push_str(&format!("  - {r}\n"));
        }
        s
    }
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

fn at_most(
    criterion: &'static str,
    what: &str,
    figure: Option<f64>,
    limit: f64,
    unit: &str,
) -> Check {
    let figure = finite(figure);
    let limit_text = format!("<= {limit} {unit}");
    match figure {
        Some(f) => Check {
            criterion: criterion.into(),
            figure: Some(f),
            passed: f <= limit,
            message: if f <= limit {
                format!("{what} {f:.4} {unit} is within {limit} {unit}")
            } else {
                format!("{what} {f:.4} {unit} exceeds {limit} {unit} ({criterion})")
            },
            limit: limit_text,
        },
        None => Check {
            criterion: criterion.into(),
            figure: None,
            passed: false,
            message: format!(
                "{what}: the result gives none, so it cannot be checked ({criterion})"
            ),
            limit: limit_text,
        },
    }
}

fn at_least(criterion: &'static str, what: &str, figure: usize, limit: usize) -> Check {
    Check {
        criterion: criterion.into(),
        figure: Some(figure as f64),
        limit: format!(">= {limit}"),
        passed: figure >= limit,
        message: if figure >= limit {
            format!("{figure} {what} (at least {limit})")
        } else {
            format!("only {figure} {what}, at least {limit} needed ({criterion})")
        },
    }
}

/// Judges `figures` against `criteria`.
pub fn judge(figures: &VerdictFigures, criteria: &AcceptanceCriteria) -> Verdict {
    let mut checks = Vec::new();
    checks.push(Check {
        criterion: "uncertainty".into(),
        figure: None,
        limit: "the estimator gives one".into(),
        passed: figures.has_uncertainty,
        message: if figures.has_uncertainty {
            format!("method {} gives an uncertainty", figures.method)
        } else {
            format!(
                "method {} gives no uncertainty, so nothing shows the result is good enough (use method ml)",
                figures.method
            )
        },
    });
    checks.push(at_least(
        "min_samples",
        "samples used",
        figures.samples,
        criteria.min_samples,
    ));
    checks.push(at_least(
        "min_placements",
        "placements",
        figures.placements,
        criteria.min_placements,
    ));
    checks.push(at_most(
        "max_position_std_mm",
        "largest SCP position std",
        figures.max_position_std_mm,
        criteria.max_position_std_mm,
        "mm",
    ));
    checks.push(at_most(
        "max_rotation_std_deg",
        "largest SCP rotation std",
        figures.max_rotation_std_deg,
        criteria.max_rotation_std_deg,
        "deg",
    ));
    checks.push(at_most(
        "max_lopo_rms_mm",
        "leave-one-placement-out RMS",
        figures.lopo_rms_mm,
        criteria.max_lopo_rms_mm,
        "mm",
    ));
    checks.push(at_most(
        "max_lopo_residual_mm",
        "largest leave-one-placement-out sample RMS",
        figures.lopo_max_residual_mm,
        criteria.max_lopo_residual_mm,
        "mm",
    ));
    let [lo, hi] = criteria.variance_factor_range;
    let vf = finite(figures.variance_factor);
    checks.push(Check {
        criterion: "variance_factor_range".into(),
        figure: vf,
        limit: format!("in [{lo}, {hi}]"),
        passed: vf.is_some_and(|v| (lo..=hi).contains(&v)),
        message: match vf {
            Some(v) if (lo..=hi).contains(&v) => {
                format!("variance factor {v:.3} is in [{lo}, {hi}]")
            }
            Some(v) => format!(
                "variance factor {v:.3} is outside [{lo}, {hi}]: the noise figures do not fit the data (variance_factor_range)"
            ),
            None => "variance factor: the result gives none (variance_factor_range)".into(),
        },
    });
    let reasons: Vec<String> = checks
        .iter()
        .filter(|c| !c.passed)
        .map(|c| c.message.clone())
        .collect();
    Verdict {
        verdict: if reasons.is_empty() {
            Outcome::Pass
        } else {
            Outcome::Fail
        },
        reasons,
        checks,
    }
}

/// `verify`'s verdict: the largest jig-origin deviation between its poses against
/// `max_verify_deviation_mm`.
pub fn judge_verify(max_deviation_mm: f64, criteria: &AcceptanceCriteria) -> Verdict {
    let check = at_most(
        "max_verify_deviation_mm",
        "largest jig-origin deviation between the verify poses",
        Some(max_deviation_mm),
        criteria.max_verify_deviation_mm,
        "mm",
    );
    Verdict {
        verdict: if check.passed {
            Outcome::Pass
        } else {
            Outcome::Fail
        },
        reasons: (!check.passed)
            .then(|| check.message.clone())
            .into_iter()
            .collect(),
        checks: vec![check],
    }
}

/// The figures of a solve report (`protocol/solve-report.md`); fields it lacks stay `None`.
pub fn figures_from_report(report: &Value) -> VerdictFigures {
    let num = |v: Option<&Value>| v.and_then(Value::as_f64);
    let method = report
        .get("method")
        .and_then(Value::as_str)
        .unwrap_or("unknown")
        .to_string();
    let std = report.get("sensor_std").filter(|s| s.is_object());
    // A component held at nominal has no std (null): it does not count towards the largest.
    let largest = |keys: [&str; 3]| -> Option<f64> {
        let s = std?;
        keys.iter()
            .filter_map(|k| num(s.get(*k)))
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    };
    let lopo = report
        .get("leave_one_placement_out")
        .and_then(Value::as_array);
    // Any placement that could not be predicted leaves the figure unknown.
    let lopo_max = |key: &str| -> Option<f64> {
        let entries = lopo?;
        if entries.is_empty() {
            return None;
        }
        entries
            .iter()
            .try_fold(f64::NEG_INFINITY, |m, e| num(e.get(key)).map(|v| m.max(v)))
    };
    let placements = report
        .get("evaluation")
        .and_then(|e| e.get("after"))
        .and_then(|a| a.get("placements"))
        .and_then(Value::as_array)
        .map(|p| {
            p.iter()
                .filter(|p| {
                    p.get("samples")
                        .and_then(Value::as_array)
                        .is_some_and(|s| !s.is_empty())
                })
                .count()
        })
        .unwrap_or(0);
    VerdictFigures {
        has_uncertainty: std.is_some(),
        method,
        max_position_std_mm: largest(["x", "y", "z"]),
        max_rotation_std_deg: largest(["rx", "ry", "rz"]),
        lopo_rms_mm: lopo_max("rms_mm"),
        lopo_max_residual_mm: lopo_max("max_sample_rms_mm"),
        variance_factor: num(report.get("variance_factor")),
        samples: report
            .get("samples_used")
            .and_then(Value::as_u64)
            .map_or(0, |n| n as usize),
        placements,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> VerdictFigures {
        VerdictFigures {
            method: "ml".into(),
            has_uncertainty: true,
            max_position_std_mm: Some(0.34),
            max_rotation_std_deg: Some(0.049),
            lopo_rms_mm: Some(0.076),
            lopo_max_residual_mm: Some(0.12),
            variance_factor: Some(1.23),
            samples: 21,
            placements: 3,
        }
    }

    #[test]
    fn the_seed_cells_ml_figures_pass_the_defaults() {
        let v = judge(&good(), &AcceptanceCriteria::default());
        assert!(v.passed(), "{v:?}");
        assert!(v.reasons.is_empty());
        assert_eq!(v.checks.len(), 8);
        assert!(v.to_text().starts_with("verdict: pass"));
    }

    #[test]
    fn the_seed_estimator_never_passes() {
        // Even with figures that would otherwise be perfect, and with the loosest criteria.
        let seed = VerdictFigures {
            method: "seed".into(),
            has_uncertainty: false,
            ..good()
        };
        let loose = AcceptanceCriteria {
            max_position_std_mm: 1e9,
            max_rotation_std_deg: 1e9,
            max_lopo_rms_mm: 1e9,
            max_lopo_residual_mm: 1e9,
            variance_factor_range: [0.0, 1e9],
            min_samples: 0,
            min_placements: 0,
            max_verify_deviation_mm: 1e9,
        };
        let v = judge(&seed, &loose);
        assert_eq!(v.verdict, Outcome::Fail);
        assert_eq!(v.reasons.len(), 1, "{:?}", v.reasons);
        assert!(
            v.reasons[0].contains("seed gives no uncertainty"),
            "{:?}",
            v.reasons
        );
        // And what a seed report really carries (no std, no LOPO) fails on every such figure.
        let bare = VerdictFigures {
            method: "seed".into(),
            samples: 21,
            placements: 3,
            ..VerdictFigures::default()
        };
        let v = judge(&bare, &AcceptanceCriteria::default());
        assert!(!v.passed());
        assert_eq!(v.reasons.len(), 6, "{:?}", v.reasons);
    }

    #[test]
    fn three_samples_from_one_placement_fail_with_the_reasons() {
        let few = VerdictFigures {
            samples: 3,
            placements: 1,
            ..good()
        };
        let v = judge(&few, &AcceptanceCriteria::default());
        assert!(!v.passed());
        assert!(
            v.reasons
                .iter()
                .any(|r| r.contains("only 3 samples used, at least 15")),
            "{:?}",
            v.reasons
        );
        assert!(
            v.reasons
                .iter()
                .any(|r| r.contains("only 1 placements, at least 3")),
            "{:?}",
            v.reasons
        );
    }

    #[test]
    fn every_failing_figure_is_named_with_its_value() {
        let bad = VerdictFigures {
            max_position_std_mm: Some(0.81),
            max_rotation_std_deg: Some(0.2),
            lopo_rms_mm: Some(0.4),
            lopo_max_residual_mm: Some(0.9),
            variance_factor: Some(7.5),
            ..good()
        };
        let v = judge(&bad, &AcceptanceCriteria::default());
        let text = v.to_text();
        for needle in [
            "0.8100 mm exceeds 0.5 mm (max_position_std_mm)",
            "0.2000 deg exceeds 0.1 deg (max_rotation_std_deg)",
            "0.4000 mm exceeds 0.15 mm (max_lopo_rms_mm)",
            "0.9000 mm exceeds 0.3 mm (max_lopo_residual_mm)",
            "variance factor 7.500 is outside [0.1, 3]",
        ] {
            assert!(text.contains(needle), "{needle} not in\n{text}");
        }
        assert_eq!(v.reasons.len(), 5);
    }

    #[test]
    fn verify_passes_within_its_threshold_only() {
        let c = AcceptanceCriteria::default();
        assert!(judge_verify(0.42, &c).passed());
        let v = judge_verify(1.7, &c);
        assert!(!v.passed());
        assert!(
            v.reasons[0].contains("1.7000 mm exceeds 1 mm (max_verify_deviation_mm)"),
            "{v:?}"
        );
        assert!(!judge_verify(f64::NAN, &c).passed());
    }

    #[test]
    fn a_verdict_round_trips_through_json() {
        let v = judge(&good(), &AcceptanceCriteria::default());
        let back: Verdict = serde_json::from_value(serde_json::to_value(&v).unwrap()).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn a_non_finite_figure_fails_rather_than_passes() {
        let nan = VerdictFigures {
            max_position_std_mm: Some(f64::NAN),
            variance_factor: Some(f64::INFINITY),
            ..good()
        };
        let v = judge(&nan, &AcceptanceCriteria::default());
        assert_eq!(v.reasons.len(), 2, "{:?}", v.reasons);
    }

    #[test]
    fn criteria_parse_with_defaults_and_refuse_nonsense() {
        let c: AcceptanceCriteria = toml::from_str("max_position_std_mm = 0.3").unwrap();
        assert_eq!(c.max_position_std_mm, 0.3);
        assert_eq!(c.min_placements, 3);
        assert!(toml::from_str::<AcceptanceCriteria>("max_std = 1").is_err());
        let bad = AcceptanceCriteria {
            variance_factor_range: [2.0, 1.0],
            ..AcceptanceCriteria::default()
        };
        assert_eq!(bad.validate(), Err(AcceptanceError::BadRange));
        let bad = AcceptanceCriteria {
            max_lopo_rms_mm: -1.0,
            ..AcceptanceCriteria::default()
        };
        assert!(bad.validate().is_err());
        assert!(AcceptanceCriteria::default().validate().is_ok());
    }

    #[test]
    fn figures_come_out_of_a_solve_report() {
        let report = serde_json::json!({
            "method": "ml",
            "samples_used": 20,
            "sensor_std": { "x": 0.2, "y": 0.1, "z": 0.35, "rx": 0.02, "ry": null, "rz": 0.04 },
            "variance_factor": 1.1,
            "leave_one_placement_out": [
                { "placement": "A", "rms_mm": 0.07, "max_sample_rms_mm": 0.1 },
                { "placement": "B", "rms_mm": 0.09, "max_sample_rms_mm": 0.13 }
            ],
            "evaluation": { "after": { "placements": [
                { "name": "A", "samples": [{}] }, { "name": "B", "samples": [{}] }, { "name": "C", "samples": [] }
            ] } }
        });
        let f = figures_from_report(&report);
        assert!(f.has_uncertainty);
        assert_eq!(f.max_position_std_mm, Some(0.35));
        assert_eq!(f.max_rotation_std_deg, Some(0.04));
        assert_eq!(f.lopo_rms_mm, Some(0.09));
        assert_eq!(f.lopo_max_residual_mm, Some(0.13));
        assert_eq!((f.samples, f.placements), (20, 2));
        // A placement that could not be predicted: the LOPO figure is unknown, hence a failure.
        let mut r2 = report.clone();
        r2["leave_one_placement_out"][1]["rms_mm"] = Value::Null;
        assert_eq!(figures_from_report(&r2).lopo_rms_mm, None);
        // A seed report: no std.
        let seed = serde_json::json!({ "method": "seed", "samples_used": 21 });
        assert!(!figures_from_report(&seed).has_uncertainty);
    }
}

//! The maximum-likelihood part of the solve report, at the edge (mm and degrees): what was
//! identified and how well, what was held and why, conditioning, residuals and validation.
//! Serialised as is into `--json`, rendered as text for the terminal.

use crate::core::identify::ml::{MlSolution, NoiseModel, Unknown};
use crate::core::identify::noise_scale::{check_noise_scale, DEFAULT_NOISE_CONFIDENCE};
use crate::core::identify::observability::{Conditioning, HeldReason};
use crate::core::identify::validation::PlacementPrediction;
use crate::core::jig::StringId;
use crate::core::pose::Pose6;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::{self, Write as _};

/// Standard deviations of a six-number pose (`x y z` mm, `rx ry rz` degrees); `None` for a
/// component that was not estimated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseStd {
    pub x: Option<f64>,
    pub y: Option<f64>,
    pub z: Option<f64>,
    pub rx: Option<f64>,
    pub ry: Option<f64>,
    pub rz: Option<f64>,
}

impl PoseStd {
    /// From core-unit std (mm, radians) in `x y z rx ry rz` order.
    pub fn from_core(s: [Option<f64>; 6]) -> Self {
        let deg = |v: Option<f64>| v.map(f64::to_degrees);
        PoseStd {
            x: s[0],
            y: s[1],
            z: s[2],
            rx: deg(s[3]),
            ry: deg(s[4]),
            rz: deg(s[5]),
        }
    }

    pub fn component(&self, i: usize) -> Option<f64> {
        [self.x, self.y, self.z, self.rx, self.ry, self.rz][i]
    }
}

/// One identified (non-nuisance) parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlParameter {
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub nominal: f64,
    pub identified: f64,
    pub std: f64,
}

/// One parameter held at nominal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldReport {
    pub name: String,
    /// `not_selected`, `no_effect`, `not_identifiable` or `weakly_determined`.
    pub kind: String,
    /// The reason in words.
    pub reason: String,
}

/// Conditioning of the whitened Jacobian with unit-norm columns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditioningReport {
    pub unknowns: usize,
    pub rows: usize,
    pub condition_number: Option<f64>,
    pub observability_index: f64,
    pub singular_values: Vec<f64>,
}

impl From<&Conditioning> for ConditioningReport {
    fn from(c: &Conditioning) -> Self {
        ConditioningReport {
            unknowns: c.singular_values.len(),
            rows: c.rows,
            // JSON has no infinity: a singular problem has no condition number.
            condition_number: c.condition_number.is_finite().then_some(c.condition_number),
            observability_index: c.observability_index,
            singular_values: c.singular_values.clone(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditioningBeforeAfter {
    /// Every candidate unknown at the start values.
    pub before: ConditioningReport,
    /// The estimated unknowns at the solution.
    pub after: ConditioningReport,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorrelationReport {
    pub a: String,
    pub b: String,
    pub rho: f64,
}

/// One jig placement's estimated pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JigPoseReport {
    pub placement: String,
    /// `t_base_jig` (trans-rz-ry-rx, mm/deg).
    pub t_base_jig: Pose6,
    /// Std of the local perturbation `t_base_jig_start · T(δ)` (mm/deg, in the jig's frame).
    pub std: PoseStd,
}

/// One sample's fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlSampleResidual {
    pub id: String,
    pub placement: String,
    pub rms_mm: f64,
    /// Measured minus predicted `[y, z]` per string (keys `A`, `Bp`, `B`, `Cp`, `C`), mm.
    pub per_string_mm: BTreeMap<String, [f64; 2]>,
    /// Squared whitened residual (10 coordinates; about 10 for a sample that fits the noise).
    pub whitened_sq: f64,
    /// Robust weight (1 without a robust loss).
    pub weight: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutlierReport {
    pub id: String,
    pub placement: String,
    pub statistic: f64,
    pub threshold: f64,
    pub rms_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionReport {
    pub placement: String,
    pub samples: usize,
    /// RMS prediction error of the placement's coordinates, mm (`null` if it failed).
    pub rms_mm: Option<f64>,
    pub max_sample_rms_mm: Option<f64>,
    /// SCP identified without this placement minus the full estimate.
    pub sensor_shift: Option<Pose6>,
    pub error: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseReport {
    pub sensor_sigma_mm: f64,
    pub joint_sigma_deg: f64,
}

/// Is the stated noise right ([`crate::core::identify::noise_scale`])?
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseCheckReport {
    pub confidence: f64,
    /// Where the variance factor lies with that probability if the noise is as stated.
    pub interval: [f64; 2],
    /// The residuals' noise over the stated (`sqrt(variance_factor)`).
    pub noise_scale: f64,
    /// The variance factor is outside `interval`.
    pub stated_noise_wrong: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlSolverReport {
    pub passes: usize,
    pub iterations: usize,
    pub evaluations: usize,
}

/// Everything the ML estimator adds to a solve report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlSection {
    /// Std of the identified `t_flange_sensor` (the report's `sensor`).
    pub sensor_std: PoseStd,
    /// Expected (RMS) error of the sensor frame's origin on the flange, mm.
    pub sensor_origin_error_mm: f64,
    pub noise: NoiseReport,
    /// Identified SCP and kinematic (and jig-geometry) parameters.
    pub ml_parameters: Vec<MlParameter>,
    pub held: Vec<HeldReport>,
    pub jig_poses: Vec<JigPoseReport>,
    pub conditioning: ConditioningBeforeAfter,
    /// Pairs of identified parameters correlated above the limit.
    pub correlations: Vec<CorrelationReport>,
    /// A-posteriori variance of unit weight (1 when the noise figures fit the data).
    pub variance_factor: f64,
    pub degrees_of_freedom: usize,
    /// The variance factor against its 99 % interval under the stated noise; `null` without
    /// degrees of freedom.
    pub noise_check: Option<NoiseCheckReport>,
    /// RMS of all measured-minus-predicted coordinates, mm.
    pub rms_mm: f64,
    pub sample_residuals: Vec<MlSampleResidual>,
    pub outliers: Vec<OutlierReport>,
    pub leave_one_placement_out: Vec<PredictionReport>,
    pub ml_solver: MlSolverReport,
}

fn held_kind(r: &HeldReason) -> &'static str {
    match r {
        HeldReason::NotSelected => "not_selected",
        HeldReason::NoEffect => "no_effect",
        HeldReason::Dependent { .. } => "not_identifiable",
        HeldReason::Weak { .. } => "weakly_determined",
    }
}

impl MlSection {
    pub fn new(sol: &MlSolution, noise: &NoiseModel, lopo: &[PlacementPrediction]) -> Self {
        let name_of = |p: usize| sol.placements.get(p).cloned().unwrap_or_default();
        let ml_parameters = sol
            .estimates
            .iter()
            .filter(|e| !e.unknown.is_nuisance())
            .map(|e| {
                let (nominal, identified, std) = e.edge();
                MlParameter {
                    name: e.name.clone(),
                    unit: if e.unknown.is_angle() { "deg" } else { "mm" }.into(),
                    nominal,
                    identified,
                    std,
                }
            })
            .collect();
        let jig_poses = (0..sol.placements.len())
            .filter_map(|p| {
                let std: [Option<f64>; 6] = std::array::from_fn(|component| {
                    sol.estimate(&Unknown::JigPose {
                        placement: p,
                        component,
                    })
                    .map(|e| e.std)
                });
                std[0]?;
                Some(JigPoseReport {
                    placement: name_of(p),
                    t_base_jig: Pose6::from_isometry(&sol.state.t_base_jig(p)),
                    std: PoseStd::from_core(std),
                })
            })
            .collect();
        let sample_residuals = sol
            .residuals
            .iter()
            .map(|r| MlSampleResidual {
                id: r.sample.clone(),
                placement: name_of(r.placement),
                rms_mm: r.rms_mm(),
                per_string_mm: StringId::ALL
                    .iter()
                    .map(|id| {
                        let v = r.per_string_mm[id.index()];
                        (id.key().to_string(), [v.x, v.y])
                    })
                    .collect(),
                whitened_sq: r.whitened_sq,
                weight: r.weight,
            })
            .collect();
        let leave_one_placement_out = lopo
            .iter()
            .map(|p| {
                let ok = p.error.is_none();
                PredictionReport {
                    placement: p.placement.clone(),
                    samples: p.samples,
                    rms_mm: ok.then_some(p.rms_mm),
                    max_sample_rms_mm: ok.then_some(p.max_sample_rms_mm),
                    sensor_shift: ok.then_some(p.sensor_shift),
                    error: p.error.clone(),
                }
            })
            .collect();
        MlSection {
            sensor_std: PoseStd::from_core(sol.sensor_std()),
            sensor_origin_error_mm: sol.sensor_origin_error_mm(),
            noise: NoiseReport {
                sensor_sigma_mm: noise.sensor_sigma_mm,
                joint_sigma_deg: noise.joint_sigma_rad.to_degrees(),
            },
            ml_parameters,
            held: sol
                .held
                .iter()
                .map(|h| HeldReport {
                    name: h.name.clone(),
                    kind: held_kind(&h.reason).into(),
                    reason: h.reason.to_string(),
                })
                .collect(),
            jig_poses,
            conditioning: ConditioningBeforeAfter {
                before: (&sol.conditioning_before).into(),
                after: (&sol.conditioning_after).into(),
            },
            correlations: sol
                .correlations
                .iter()
                .map(|c| CorrelationReport {
                    a: c.a.clone(),
                    b: c.b.clone(),
                    rho: c.rho,
                })
                .collect(),
            variance_factor: sol.variance_factor,
            degrees_of_freedom: sol.degrees_of_freedom,
            noise_check: check_noise_scale(
                sol.variance_factor,
                sol.degrees_of_freedom,
                DEFAULT_NOISE_CONFIDENCE,
            )
            .map(|c| NoiseCheckReport {
                confidence: c.confidence,
                interval: c.interval,
                noise_scale: c.noise_scale,
                stated_noise_wrong: c.stated_noise_wrong(),
            }),
            rms_mm: sol.rms_mm(),
            sample_residuals,
            outliers: sol
                .outliers
                .iter()
                .map(|o| OutlierReport {
                    id: o.sample.clone(),
                    placement: name_of(o.placement),
                    statistic: o.statistic,
                    threshold: o.threshold,
                    rms_mm: o.rms_mm,
                })
                .collect(),
            leave_one_placement_out,
            ml_solver: MlSolverReport {
                passes: sol.solver.passes,
                iterations: sol.solver.iterations,
                evaluations: sol.solver.evaluations,
            },
        }
    }

    /// The SCP as identified, mm/deg (the report's `sensor`).
    pub fn sensor(sol: &MlSolution) -> Pose6 {
        Pose6::from_params(&sol.state.t_flange_sensor)
    }

    /// The SCP's nominal value, mm/deg.
    pub fn sensor_nominal(sol: &MlSolution) -> Pose6 {
        Pose6::from_params(&sol.start.t_flange_sensor)
    }

    /// The human-readable ML sections.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        // Writing to a String cannot fail.
        let _ = self.write_text(&mut s);
        s
    }

    pub fn write_text(&self, s: &mut String) -> fmt::Result {
        self.write_parameters(s)?;
        writeln!(s)?;
        self.write_details(s)
    }

    /// The parameter table: nominal, identified, std.
    pub fn write_parameters(&self, s: &mut String) -> fmt::Result {
        writeln!(
            s,
            "{:<20} {:>4} {:>14} {:>14} {:>10}",
            "parameter", "unit", "nominal", "identified", "std"
        )?;
        for p in &self.ml_parameters {
            writeln!(
                s,
                "{:<20} {:>4} {:>14.4} {:>14.4} {:>10.4}",
                p.name, p.unit, p.nominal, p.identified, p.std
            )?;
        }
        writeln!(
            s,
            "sensor origin: expected error {:.3} mm (RMS over x, y, z)",
            self.sensor_origin_error_mm
        )
    }

    /// Held parameters, correlations, conditioning, fit, outliers, validation, residuals.
    pub fn write_details(&self, s: &mut String) -> fmt::Result {
        if !self.held.is_empty() {
            writeln!(s, "held at nominal:")?;
            for h in &self.held {
                writeln!(s, "  {}: {}, held at nominal", h.name, h.reason)?;
            }
        }
        if !self.correlations.is_empty() {
            writeln!(s, "\ncorrelations above the limit:")?;
            for c in &self.correlations {
                writeln!(s, "  {} ~ {}: {:+.3}", c.a, c.b, c.rho)?;
            }
        }
        writeln!(
            s,
            "\nconditioning (whitened Jacobian, columns scaled to unit norm):"
        )?;
        for (label, c) in [
            ("before", &self.conditioning.before),
            ("after", &self.conditioning.after),
        ] {
            let cond = c
                .condition_number
                .map(|v| format!("{v:.3e}"))
                .unwrap_or_else(|| "infinite".into());
            writeln!(
                s,
                "  {label:<6} {} unknowns, condition number {cond}, observability index O1 {:.3e}, \
                 smallest singular value {:.3e}",
                c.unknowns,
                c.observability_index,
                c.singular_values.last().copied().unwrap_or(0.0)
            )?;
        }
        writeln!(
            s,
            "\nfit: rms {:.4} mm; variance factor {:.3} over {} degrees of freedom (1 = the noise \
             figures fit: sensor {} mm, joints {} deg)",
            self.rms_mm,
            self.variance_factor,
            self.degrees_of_freedom,
            self.noise.sensor_sigma_mm,
            self.noise.joint_sigma_deg
        )?;
        if let Some(c) = &self.noise_check {
            if c.stated_noise_wrong {
                writeln!(
                    s,
                    "stated noise is wrong: the residuals are {:.2} times the stated noise \
                     (variance factor {:.3} outside [{:.3}, {:.3}], the {:.0} % interval of the \
                     stated noise); the stds are scaled by it",
                    c.noise_scale,
                    self.variance_factor,
                    c.interval[0],
                    c.interval[1],
                    100.0 * c.confidence
                )?;
            } else {
                writeln!(
                    s,
                    "stated noise fits: variance factor within [{:.3}, {:.3}] ({:.0} %)",
                    c.interval[0],
                    c.interval[1],
                    100.0 * c.confidence
                )?;
            }
        }
        writeln!(
            s,
            "solver: {} pass(es), {} iterations, {} evaluations",
            self.ml_solver.passes, self.ml_solver.iterations, self.ml_solver.evaluations
        )?;
        if self.outliers.is_empty() {
            writeln!(s, "outliers: none")?;
        } else {
            writeln!(s, "outliers (residuals that do not fit the noise model):")?;
            for o in &self.outliers {
                writeln!(
                    s,
                    "  {} (placement {}): rms {:.4} mm, statistic {:.1} > {:.1}",
                    o.id, o.placement, o.rms_mm, o.statistic, o.threshold
                )?;
            }
        }
        if !self.leave_one_placement_out.is_empty() {
            writeln!(
                s,
                "\nleave-one-placement-out (identify without it, predict its measurements):"
            )?;
            writeln!(
                s,
                "{:<12} {:>7} {:>10} {:>12} {:>14} {:>14}",
                "placement", "samples", "rms mm", "worst mm", "SCP shift mm", "SCP shift deg"
            )?;
            for p in &self.leave_one_placement_out {
                match (&p.error, p.rms_mm, p.max_sample_rms_mm, p.sensor_shift) {
                    (None, Some(rms), Some(max), Some(d)) => writeln!(
                        s,
                        "{:<12} {:>7} {:>10.4} {:>12.4} {:>14.3} {:>14.3}",
                        p.placement,
                        p.samples,
                        rms,
                        max,
                        (d.x.powi(2) + d.y.powi(2) + d.z.powi(2)).sqrt(),
                        (d.rx.powi(2) + d.ry.powi(2) + d.rz.powi(2)).sqrt()
                    )?,
                    (error, ..) => writeln!(
                        s,
                        "{:<12} {:>7} failed: {}",
                        p.placement,
                        p.samples,
                        error.as_deref().unwrap_or("no result")
                    )?,
                }
            }
        }
        writeln!(
            s,
            "\nresiduals per sample (measured - predicted, |(y, z)| per string, mm):"
        )?;
        write!(s, "{:<16} {:<10} {:>8}", "sample", "placement", "rms")?;
        for id in StringId::ALL {
            write!(s, " {:>7}", id.to_string())?;
        }
        writeln!(s, " {:>7}", "weight")?;
        for r in &self.sample_residuals {
            write!(s, "{:<16} {:<10} {:>8.4}", r.id, r.placement, r.rms_mm)?;
            for id in StringId::ALL {
                let v = r.per_string_mm.get(id.key()).copied().unwrap_or([0.0; 2]);
                write!(s, " {:>7.4}", (v[0].powi(2) + v[1].powi(2)).sqrt())?;
            }
            writeln!(s, " {:>7.3}", r.weight)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::identify::ml::{solve, MlOptions};
    use crate::core::identify::validation::leave_one_placement_out;
    use crate::core::identify::ParamId;
    use crate::core::robot::KinParam;
    use crate::core::sim::{SimCell, SimConfig};

    #[test]
    fn section_names_what_was_held_and_serialises_the_sensor_std() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let data = cell.seeded_dataset().unwrap();
        let mut opts = MlOptions::default();
        opts.params
            .push(ParamId::Kin(KinParam::parse("d1", 6).unwrap()));
        let sol = solve(&data, &opts).unwrap();
        let lopo = leave_one_placement_out(&data, &opts, &sol);
        let section = MlSection::new(&sol, &opts.noise, &lopo);
        let text = section.to_text();
        assert!(
            text.contains("d1: not identifiable from these poses"),
            "{text}"
        );
        assert!(text.contains("held at nominal"));
        assert!(text.contains("leave-one-placement-out"));
        assert_eq!(section.ml_parameters.len(), 6);
        let json = serde_json::to_value(&section).unwrap();
        for k in Pose6::NAMES {
            let v = json["sensor_std"][k].as_f64().unwrap();
            assert!(v > 0.0 && v < 1.0, "{k}: {v}");
        }
        assert_eq!(json["held"][0]["kind"], "not_identifiable");
        assert_eq!(json["sample_residuals"].as_array().unwrap().len(), 21);
        assert_eq!(
            json["conditioning"]["before"]["singular_values"]
                .as_array()
                .unwrap()
                .len(),
            25
        );
        // A singular candidate set has no finite condition number: null, not a bad number.
        assert!(json["conditioning"]["before"]["condition_number"].is_null());
    }
}

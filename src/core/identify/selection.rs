//! Model selection on held-out placements: which kinematic parameters to identify, chosen by
//! the leave-one-placement-out prediction error ([`super::validation::leave_one_placement_out`]:
//! identify without a placement, fit only that placement's jig pose, i.e. the best rigid
//! alignment of the jig to its measurements, and measure what is left).
//!
//! Candidates are nested families (none, joint offsets, offsets and lengths, every DH
//! parameter); with priors ([`super::prior`]) adding parameters cannot make the prediction
//! worse in expectation, and the held-out error decides whether it makes it better on these
//! data. The SCP-only model is always a candidate and wins ties, so the choice is never worse
//! than SCP only on the held-out measure.

use super::ml::{self, MlError, MlOptions};
use super::validation::leave_one_placement_out;
use super::ParamId;
use crate::core::data::CalibrationData;
use crate::core::robot::{KinParam, KinParamKind, RobotModel};

/// How much better (relative) a kinematic model must predict the held-out placements than the
/// SCP-only model to be chosen: a few placements give a noisy held-out figure, and a model
/// that merely ties is not worth its parameters.
pub const DEFAULT_MIN_RELATIVE_GAIN: f64 = 0.1;

/// One candidate model and its held-out error.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelScore {
    pub name: String,
    /// Kinematic parameters identified beside the SCP.
    pub kinematics: Vec<KinParam>,
    /// RMS over all held-out samples of the measured-minus-predicted `(y, z)`, mm; `None` when
    /// some placement could not be predicted (its reason in `error`).
    pub held_out_rms_mm: Option<f64>,
    pub error: Option<String>,
}

/// The outcome of [`select_kinematics`].
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSelection {
    pub scores: Vec<ModelScore>,
    /// Index into `scores` of the chosen model (0, SCP only, unless another predicts better).
    pub chosen: usize,
}

impl ModelSelection {
    pub fn chosen(&self) -> &ModelScore {
        &self.scores[self.chosen]
    }

    /// Held-out error without kinematics (SCP only), mm.
    pub fn without_kinematics_mm(&self) -> Option<f64> {
        self.scores[0].held_out_rms_mm
    }

    /// Held-out error of the chosen model, mm.
    pub fn with_chosen_mm(&self) -> Option<f64> {
        self.chosen().held_out_rms_mm
    }
}

/// The default nested candidates: joint offsets; offsets, `d` and `a`; every DH parameter.
pub fn default_candidates(robot: &RobotModel) -> Vec<(String, Vec<KinParam>)> {
    let of = |kinds: &[KinParamKind]| -> Vec<KinParam> {
        robot
            .all_params()
            .into_iter()
            .filter(|k| kinds.contains(&k.kind))
            .collect()
    };
    vec![
        (
            "scp+joint-offsets".to_string(),
            of(&[KinParamKind::ThetaOffset]),
        ),
        (
            "scp+offsets+lengths".to_string(),
            of(&[KinParamKind::ThetaOffset, KinParamKind::D, KinParamKind::A]),
        ),
        ("scp+all-dh".to_string(), robot.all_params()),
    ]
}

/// Scores SCP only (`base.params` as given, without kinematic parameters) and each candidate
/// (the SCP of `base` plus its kinematic parameters, with `base`'s priors), and chooses the one
/// with the smallest held-out error, provided it beats SCP only by `min_relative_gain` (e.g.
/// [`DEFAULT_MIN_RELATIVE_GAIN`]). Needs two placements with samples.
pub fn select_kinematics(
    data: &CalibrationData,
    base: &MlOptions,
    candidates: &[(String, Vec<KinParam>)],
    min_relative_gain: f64,
) -> Result<ModelSelection, MlError> {
    let scp_only: Vec<ParamId> = base
        .params
        .iter()
        .copied()
        .filter(|p| matches!(p, ParamId::Sensor(_)))
        .collect();
    let mut models = vec![("scp".to_string(), Vec::new())];
    models.extend(candidates.iter().cloned());
    let mut scores = Vec::with_capacity(models.len());
    for (name, kinematics) in models {
        let mut opts = base.clone();
        opts.params = scp_only.clone();
        opts.params
            .extend(kinematics.iter().map(|k| ParamId::Kin(*k)));
        let mut score = ModelScore {
            name,
            kinematics,
            held_out_rms_mm: None,
            error: None,
        };
        match ml::solve(data, &opts) {
            Ok(full) => {
                let predictions = leave_one_placement_out(data, &opts, &full);
                if predictions.is_empty() {
                    return Err(MlError::NotConverged(
                        "model selection needs two placements with samples".into(),
                    ));
                }
                if let Some(bad) = predictions.iter().find(|p| p.error.is_some()) {
                    score.error = Some(format!(
                        "placement {}: {}",
                        bad.placement,
                        bad.error.clone().unwrap_or_default()
                    ));
                } else {
                    let samples: usize = predictions.iter().map(|p| p.samples).sum();
                    let sq: f64 = predictions
                        .iter()
                        .map(|p| p.rms_mm * p.rms_mm * p.samples as f64)
                        .sum();
                    score.held_out_rms_mm = Some((sq / samples.max(1) as f64).sqrt());
                }
            }
            Err(e) => score.error = Some(e.to_string()),
        }
        scores.push(score);
    }
    let mut chosen = 0;
    let gain = if min_relative_gain.is_finite() {
        min_relative_gain.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let bar = scores[0].held_out_rms_mm.map(|v| v * (1.0 - gain));
    for (i, s) in scores.iter().enumerate().skip(1) {
        if let (Some(v), Some(bar)) = (s.held_out_rms_mm, bar) {
            let best = if chosen == 0 {
                bar
            } else {
                scores[chosen].held_out_rms_mm.unwrap_or(bar)
            };
            if v < best {
                chosen = i;
            }
        }
    }
    Ok(ModelSelection { scores, chosen })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::identify::prior::PriorOptions;
    use crate::core::sim::{SimCell, SimConfig};

    /// On the seed's wrist-only campaign the choice is never worse than SCP only on the
    /// held-out measure, and every score is reported.
    #[test]
    fn the_choice_is_never_worse_than_scp_only() {
        let data = SimCell::new(&SimConfig::default())
            .unwrap()
            .seeded_dataset()
            .unwrap();
        let base = MlOptions {
            priors: Some(PriorOptions::default()),
            ..MlOptions::default()
        };
        let sel = select_kinematics(
            &data,
            &base,
            &default_candidates(&data.robot_nominal),
            DEFAULT_MIN_RELATIVE_GAIN,
        )
        .unwrap();
        assert_eq!(sel.scores.len(), 4);
        assert_eq!(sel.scores[0].name, "scp");
        let without = sel.without_kinematics_mm().unwrap();
        let with = sel.with_chosen_mm().unwrap();
        assert!(with <= without, "{with} > {without}");
        assert!(without > 0.0 && without < 1.0, "{without}");
        // One placement cannot be left out.
        let one = data.without_placement(1).without_placement(2);
        assert!(select_kinematics(&one, &base, &[], 0.0).is_err());
        // Without a margin the smallest held-out error wins.
        let sel0 =
            select_kinematics(&data, &base, &default_candidates(&data.robot_nominal), 0.0).unwrap();
        let min = sel0
            .scores
            .iter()
            .filter_map(|s| s.held_out_rms_mm)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(sel0.with_chosen_mm(), Some(min));
    }
}

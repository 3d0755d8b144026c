//! The seed's evaluation (Fig. 5): with the jig fixed, the distance from the robot base to the
//! jig origin should be the same for every sample of a placement; each placement's largest
//! deviation from its mean distance measures how well a robot model and SCP explain the data
//! (the seed: 5 mm with the design values, 1.4 mm calibrated).
//!
//! The seed measured the distance from "the initially fixed 4th joint coordinate frame"; with
//! wrist-only moves that frame does not move, so distances from `{B}`'s origin differ from those
//! by a constant per placement and the deviations are the same. This module uses `{B}`.
//!
//! Besides the seed's scalar distance, each sample's full jig-origin deviation from the
//! placement mean (a 3-vector, mm) is given: the distance is blind to motion across the line of
//! sight from the base, the vector is not.

use super::seed::jig_origin_base;
use crate::core::data::CalibrationData;
use crate::core::pose::{Iso3, PoseParams};
use crate::core::robot::{KinematicsError, RobotModel};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One sample in the evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleEvaluation {
    pub id: String,
    /// Jig origin in `{B}`, mm.
    pub jig_origin_base_mm: [f64; 3],
    /// Distance from the base origin to the jig origin, mm.
    pub distance_mm: f64,
    /// `distance_mm` minus the placement's mean distance, mm.
    pub distance_deviation_mm: f64,
    /// Jig origin minus the placement's mean jig origin, mm (in `{B}`).
    pub origin_deviation_mm: [f64; 3],
    /// Length of `origin_deviation_mm`.
    pub origin_deviation_norm_mm: f64,
}

/// One placement in the evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacementEvaluation {
    pub name: String,
    pub mean_distance_mm: f64,
    /// Largest `|distance_deviation_mm|` of the placement (the seed's figure).
    pub max_distance_deviation_mm: f64,
    /// Largest `origin_deviation_norm_mm` of the placement.
    pub max_origin_deviation_mm: f64,
    pub samples: Vec<SampleEvaluation>,
}

/// The evaluation of one robot model and SCP on a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Placements with at least one sample, in dataset order.
    pub placements: Vec<PlacementEvaluation>,
    /// Largest distance deviation over all placements, mm (the seed's 1.4 mm vs 5 mm).
    pub max_distance_deviation_mm: f64,
    /// Largest jig-origin deviation over all placements, mm.
    pub max_origin_deviation_mm: f64,
}

/// Why an evaluation could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvaluationError {
    #[error("{got} jig poses given for {expected} samples")]
    PoseCount { expected: usize, got: usize },
    #[error("sample {sample}: placement index {index} out of range")]
    PlacementIndex { sample: String, index: usize },
    #[error("sample {sample}: {source}")]
    Kinematics {
        sample: String,
        source: KinematicsError,
    },
    #[error("sample {sample}: the jig origin is not finite")]
    NotFinite { sample: String },
}

/// Evaluates `robot` and `t_flange_sensor` on `data`, with `t_sensor_jig[i]` the jig pose of
/// `data.samples[i]`. Before calibration pass the nominal robot and SCP, after it the identified.
pub fn evaluate(
    data: &CalibrationData,
    robot: &RobotModel,
    t_flange_sensor: &PoseParams,
    t_sensor_jig: &[Iso3],
) -> Result<Evaluation, EvaluationError> {
    if t_sensor_jig.len() != data.samples.len() {
        return Err(EvaluationError::PoseCount {
            expected: data.samples.len(),
            got: t_sensor_jig.len(),
        });
    }
    let t_fs = t_flange_sensor.to_isometry();
    let mut by_placement: Vec<Vec<(String, Vector3<f64>)>> =
        vec![Vec::new(); data.placements.len()];
    for (s, pose) in data.samples.iter().zip(t_sensor_jig) {
        let x = jig_origin_base(robot, &t_fs, &s.joints_rad, pose).map_err(|source| {
            EvaluationError::Kinematics {
                sample: s.id.clone(),
                source,
            }
        })?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(EvaluationError::NotFinite {
                sample: s.id.clone(),
            });
        }
        by_placement
            .get_mut(s.placement)
            .ok_or_else(|| EvaluationError::PlacementIndex {
                sample: s.id.clone(),
                index: s.placement,
            })?
            .push((s.id.clone(), x));
    }
    let placements: Vec<PlacementEvaluation> = by_placement
        .into_iter()
        .zip(&data.placements)
        .filter(|(samples, _)| !samples.is_empty())
        .map(|(samples, name)| evaluate_placement(name, &samples))
        .collect();
    let max = |f: fn(&PlacementEvaluation) -> f64| placements.iter().map(f).fold(0.0, f64::max);
    Ok(Evaluation {
        max_distance_deviation_mm: max(|p| p.max_distance_deviation_mm),
        max_origin_deviation_mm: max(|p| p.max_origin_deviation_mm),
        placements,
    })
}

fn evaluate_placement(name: &str, samples: &[(String, Vector3<f64>)]) -> PlacementEvaluation {
    let n = samples.len() as f64;
    let mean_origin = samples.iter().map(|(_, x)| x).sum::<Vector3<f64>>() / n;
    let mean_distance = samples.iter().map(|(_, x)| x.norm()).sum::<f64>() / n;
    let samples: Vec<SampleEvaluation> = samples
        .iter()
        .map(|(id, x)| {
            let dev = x - mean_origin;
            SampleEvaluation {
                id: id.clone(),
                jig_origin_base_mm: [x.x, x.y, x.z],
                distance_mm: x.norm(),
                distance_deviation_mm: x.norm() - mean_distance,
                origin_deviation_mm: [dev.x, dev.y, dev.z],
                origin_deviation_norm_mm: dev.norm(),
            }
        })
        .collect();
    PlacementEvaluation {
        name: name.to_string(),
        mean_distance_mm: mean_distance,
        max_distance_deviation_mm: samples
            .iter()
            .map(|s| s.distance_deviation_mm.abs())
            .fold(0.0, f64::max),
        max_origin_deviation_mm: samples
            .iter()
            .map(|s| s.origin_deviation_norm_mm)
            .fold(0.0, f64::max),
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::identify::testkit::scenario;

    #[test]
    fn truth_gives_zero_deviation_and_nominal_does_not() {
        let cell = scenario(3, 7, 15.0, 3);
        let truth = evaluate(
            &cell.data,
            &cell.robot_true,
            &cell.t_flange_sensor_true,
            &cell.t_sensor_jig,
        )
        .unwrap();
        assert_eq!(truth.placements.len(), 3);
        assert!(truth.max_distance_deviation_mm < 1e-9);
        assert!(truth.max_origin_deviation_mm < 1e-9);
        for (p, pe) in truth.placements.iter().enumerate() {
            assert_eq!(pe.samples.len(), 7);
            let want = cell.t_base_jig[p].translation.vector.norm();
            assert!((pe.mean_distance_mm - want).abs() < 1e-9);
            assert_eq!(pe.samples[0].id, format!("{}-01", pe.name));
        }
        let nominal = evaluate(
            &cell.data,
            &cell.data.robot_nominal,
            &cell.data.t_flange_sensor_nominal,
            &cell.t_sensor_jig,
        )
        .unwrap();
        assert!(nominal.max_origin_deviation_mm > 0.5, "{nominal:?}");
        assert!(nominal.max_distance_deviation_mm > 0.01);
        assert!(nominal.max_distance_deviation_mm <= nominal.max_origin_deviation_mm + 1e-12);
    }

    #[test]
    fn deviations_are_about_the_mean() {
        let cell = scenario(2, 5, 15.0, 4);
        let e = evaluate(
            &cell.data,
            &cell.data.robot_nominal,
            &cell.data.t_flange_sensor_nominal,
            &cell.t_sensor_jig,
        )
        .unwrap();
        for p in &e.placements {
            let sum: f64 = p.samples.iter().map(|s| s.distance_deviation_mm).sum();
            assert!(sum.abs() < 1e-9);
            for k in 0..3 {
                let sum: f64 = p.samples.iter().map(|s| s.origin_deviation_mm[k]).sum();
                assert!(sum.abs() < 1e-9);
            }
            let s = &p.samples[2];
            let d = Vector3::from(s.jig_origin_base_mm).norm();
            assert!((s.distance_mm - d).abs() < 1e-12);
            assert!((s.distance_deviation_mm - (d - p.mean_distance_mm)).abs() < 1e-12);
        }
        let json = serde_json::to_value(&e).unwrap();
        assert!(json["placements"][0]["samples"][0]["distance_mm"].is_number());
    }

    #[test]
    fn bad_input_is_refused() {
        let cell = scenario(1, 3, 15.0, 5);
        let r = &cell.data.robot_nominal;
        let s = &cell.data.t_flange_sensor_nominal;
        assert_eq!(
            evaluate(&cell.data, r, s, &cell.t_sensor_jig[..2]),
            Err(EvaluationError::PoseCount {
                expected: 3,
                got: 2
            })
        );
        let mut d = cell.data.clone();
        d.samples[1].joints_rad[0] = f64::NAN;
        assert!(matches!(
            evaluate(&d, r, s, &cell.t_sensor_jig),
            Err(EvaluationError::Kinematics { .. })
        ));
        let mut d = cell.data.clone();
        d.samples[1].placement = 4;
        assert!(matches!(
            evaluate(&d, r, s, &cell.t_sensor_jig),
            Err(EvaluationError::PlacementIndex { index: 4, .. })
        ));
    }
}

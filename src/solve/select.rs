//! Which samples take part in a solve: the one selection both estimators use.
//!
//! The ML fit works on the raw points and needs no per-sample jig pose, so a profile that
//! `core::five_point` refuses only because it is ambiguous (two sign hypotheses fit about
//! equally) or a hair short of the jig side (noise on a near-level view) is still good data for
//! it. A profile that no jig could produce (points off the strings, faces that disagree, far
//! too short) is left out and named. The seed estimator and the seed's Fig. 5 need a pose per
//! sample and take the samples that have one.

use super::report::SkippedSample;
use crate::core::data::CalibrationData;
use crate::core::five_point::{
    jig_pose_from_five_points, FivePointError, FivePointTolerances, JigPoseEstimate, Labelling,
};
use crate::core::pose::Iso3;

/// How much shorter than the jig side a face may look and still be used by the ML fit, mm.
/// Noise makes near-level views fall short by hundredths; a wrong profile by millimetres.
const ML_MAX_SHORTFALL_MM: f64 = 1.0;

/// A sample's jig pose from its five points, as the caller may already know it (the daemon's
/// quality gate computes it for every sample it keeps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplePose {
    /// `t_sensor_jig`, refined in the sensor's coordinates (Fig. 5 of the ML report).
    pub t_sensor_jig: Iso3,
    /// The seed paper's pose, without the refinement (the seed estimator's input).
    pub t_sensor_jig_seed: Iso3,
}

impl From<&JigPoseEstimate> for SamplePose {
    fn from(e: &JigPoseEstimate) -> Self {
        SamplePose {
            t_sensor_jig: e.t_sensor_jig,
            t_sensor_jig_seed: e.t_sensor_jig_seed,
        }
    }
}

/// Whether a five-point refusal still leaves the sample usable by the ML fit.
fn ml_can_use(e: &FivePointError) -> bool {
    match e {
        FivePointError::Ambiguous { .. }
        | FivePointError::AmbiguousFit { .. }
        | FivePointError::NotConverged { .. } => true,
        FivePointError::TooShort { l, a, .. } => *l >= a - ML_MAX_SHORTFALL_MM,
        _ => false,
    }
}

/// The samples of a solve.
#[derive(Debug, Clone)]
pub struct Selection {
    /// The samples the ML fit uses.
    pub fit: CalibrationData,
    /// The samples with a jig pose (the seed's input, Fig. 5), and those poses.
    pub with_pose: CalibrationData,
    pub poses: Vec<SamplePose>,
    /// The samples the ML fit leaves out, with why.
    pub skipped: Vec<SkippedSample>,
    /// Every sample without a jig pose (those the seed leaves out), with why.
    pub without_pose: Vec<SkippedSample>,
}

/// Selects the samples of `data`. `known[i]`, when given, is sample `i`'s pose already found
/// (the sample is then taken as is); the others are computed here with the dataset's labels.
pub fn select(data: &CalibrationData, known: &[Option<SamplePose>]) -> Selection {
    let mut fit = data.clone();
    fit.samples.clear();
    let mut with_pose = fit.clone();
    let mut poses = Vec::new();
    let mut skipped = Vec::new();
    let mut without_pose = Vec::new();
    for (i, s) in data.samples.iter().enumerate() {
        let pose = match known.get(i).copied().flatten() {
            Some(pose) => Ok(pose),
            None => jig_pose_from_five_points(
                &data.jig,
                &s.points,
                Labelling::Known,
                &FivePointTolerances::default(),
            )
            .map(|e| SamplePose::from(&e)),
        };
        match pose {
            Ok(pose) => {
                fit.samples.push(s.clone());
                with_pose.samples.push(s.clone());
                poses.push(pose);
            }
            Err(e) => {
                let placement = data
                    .placements
                    .get(s.placement)
                    .cloned()
                    .unwrap_or_default();
                let left_out = SkippedSample {
                    id: s.id.clone(),
                    placement,
                    reason: e.to_string(),
                };
                if ml_can_use(&e) {
                    fit.samples.push(s.clone());
                } else {
                    tracing::warn!(sample = %left_out.id, placement = %left_out.placement,
                        reason = %left_out.reason, "sample skipped");
                    skipped.push(left_out.clone());
                }
                without_pose.push(left_out);
            }
        }
    }
    Selection {
        fit,
        with_pose,
        poses,
        skipped,
        without_pose,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};

    #[test]
    fn known_poses_are_taken_as_given_and_bad_profiles_are_named() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let mut data = cell.seeded_dataset().unwrap();
        for p in data.samples[3].points.iter_mut() {
            p.x *= 0.1;
        }
        let computed = select(&data, &[]);
        assert_eq!(computed.skipped.len(), 1);
        assert_eq!(computed.skipped[0].id, data.samples[3].id);
        assert_eq!(computed.fit.samples.len(), data.samples.len() - 1);
        assert_eq!(computed.poses.len(), computed.with_pose.samples.len());

        // A pose handed in is used instead of computing one (here: an obviously different one).
        let mut known = vec![None; data.samples.len()];
        let marker = SamplePose {
            t_sensor_jig: Iso3::identity(),
            t_sensor_jig_seed: Iso3::identity(),
        };
        known[0] = Some(marker);
        let given = select(&data, &known);
        assert_eq!(given.poses[0], marker);
        assert_ne!(computed.poses[0], marker);
    }
}

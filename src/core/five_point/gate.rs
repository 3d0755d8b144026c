//! The campaign's quality gate on one measurement, written once: the jig's pose from the five
//! points (labelling unknown) within the configured tolerances, the points labelled as the jig
//! has them. The engine (`daemon/engine/measure.rs`), `scpcal visibility` and the kinematics
//! bench (`examples/kinematics_bench/`) all call [`QualityGate::check`] with the settings of
//! the configuration's `[campaign]` table, so a refusal means the same everywhere.
//!
//! Poses: `t_sensor_jig` maps `{J}` to `{P}`, mm and degrees, `trans-rz-ry-rx`
//! (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`, see `protocol/geometry.md`).

use super::{
    jig_pose_from_five_points, mirrored, FivePointError, FivePointTolerances, JigPoseEstimate,
    Labelling,
};
use crate::core::jig::{FivePoints, Jig};

/// What `[campaign]` configures of the gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityGate {
    /// Measurements of a refused pose taken again before the campaign skips it.
    pub retakes: u32,
    /// A measurement is refused when the two `h1` estimates of its jig pose differ by more, mm.
    pub max_h1_disagreement_mm: f64,
}

impl QualityGate {
    /// The five-point tolerances the gate applies: the configured `h1` disagreement, the
    /// defaults for the rest.
    pub fn tolerances(&self) -> FivePointTolerances {
        FivePointTolerances {
            max_h1_disagreement_mm: self.max_h1_disagreement_mm,
            ..FivePointTolerances::default()
        }
    }

    /// The jig's pose from `points` and the points labelled as the jig has them (B and C
    /// swapped when the pose came from the mirrored labelling), or why the gate refuses them.
    pub fn check(
        &self,
        jig: &Jig,
        points: &FivePoints,
    ) -> Result<(JigPoseEstimate, FivePoints), FivePointError> {
        let est = jig_pose_from_five_points(jig, points, Labelling::Unknown, &self.tolerances())?;
        let labelled = if est.mirrored {
            mirrored(points)
        } else {
            *points
        };
        Ok((est, labelled))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;

    fn view() -> crate::core::pose::Iso3 {
        // The standard cell's first view (`core::testkit::standard_view`), written out: the
        // testkit builds on `sim`, which builds on this module.
        Pose6 {
            x: -40.0,
            y: 0.0,
            z: 200.0,
            rx: 3.0,
            ry: 12.0,
            rz: -8.0,
        }
        .to_isometry()
    }

    #[test]
    fn exact_points_pass_and_come_back_labelled_as_the_jig_has_them() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        let crossings = jig.crossings(&view()).unwrap();
        let points: FivePoints = std::array::from_fn(|i| crossings[i].yz_sensor);
        let gate = QualityGate {
            retakes: 2,
            max_h1_disagreement_mm: 3.0,
        };
        let (est, labelled) = gate.check(&jig, &points).expect("exact points pass");
        assert_eq!(labelled, points);
        let d = (est.t_sensor_jig.translation.vector - view().translation.vector).norm();
        assert!(d < 1e-6, "{d} mm");
    }

    #[test]
    fn the_configured_disagreement_is_the_one_applied() {
        let gate = QualityGate {
            retakes: 0,
            max_h1_disagreement_mm: 0.25,
        };
        assert_eq!(gate.tolerances().max_h1_disagreement_mm, 0.25);
        assert_eq!(
            FivePointTolerances {
                max_h1_disagreement_mm: 0.25,
                ..gate.tolerances()
            },
            gate.tolerances()
        );
    }
}

//! Where a point the sensor measured lands in the robot's base frame, given a calibration:
//! the formula cell software applies on the PC (documented in `protocol/kinematics.md`).
//!
//! `p_base = t_base_flange(q + theta_offset; DH) · t_flange_sensor · p_sensor`
//!
//! with `t_base_flange` the calibrated robot's forward kinematics (standard or modified DH,
//! [`crate::core::robot`]) at the joint *readings* `q` (the calibrated joint offsets are part
//! of the model: true link angle = reading + `theta_offset`), `t_flange_sensor` the calibrated
//! SCP (`trans-rz-ry-rx`), and `p_sensor = (0, y, z)` for a profile point `(y, z)` of the laser
//! sheet in the sensor frame `{P}` (the sheet is the sensor's `x = 0` plane).

use super::pose::PoseParams;
use super::robot::{KinematicsError, RobotModel};
use nalgebra::{Point3, Vector2};

/// What a calibration gives the cell software: the robot with every identified kinematic
/// parameter applied (parameters not identified at their nominal values) and the SCP.
/// Core units: mm and radians.
#[derive(Debug, Clone, PartialEq)]
pub struct CellCalibration {
    pub robot: RobotModel,
    /// `t_flange_sensor`, the sensor's pose in the flange frame `{6}`.
    pub t_flange_sensor: PoseParams,
}

/// A measured point in the base frame `{B}`, mm. `joint_readings_rad`: what the controller
/// reports, radians, one per joint; `point_in_sensor`: a point in `{P}`, mm.
pub fn point_in_base(
    calibration: &CellCalibration,
    joint_readings_rad: &[f64],
    point_in_sensor: &Point3<f64>,
) -> Result<Point3<f64>, KinematicsError> {
    let t_base_flange = calibration.robot.t_base_flange(joint_readings_rad)?;
    Ok(t_base_flange * calibration.t_flange_sensor.to_isometry() * point_in_sensor)
}

/// A profile point `(y, z)` of the laser sheet as a point of `{P}` (the sheet is `x = 0`).
pub fn sheet_point(yz_mm: &Vector2<f64>) -> Point3<f64> {
    Point3::new(0.0, yz_mm.x, yz_mm.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;
    use crate::core::robot::{DhConvention, DhJoint, DhJointDeg};

    fn two_link() -> RobotModel {
        let j = |theta_offset, d, a, alpha| {
            DhJoint::from(DhJointDeg {
                theta_offset,
                d,
                a,
                alpha,
            })
        };
        RobotModel {
            convention: DhConvention::StandardDh,
            joints: vec![j(0.0, 100.0, 300.0, 0.0), j(10.0, 0.0, 200.0, 0.0)],
        }
    }

    /// The planar example: [`two_link`] at joints 30 and 20 degrees, a sensor 50 mm out along
    /// the flange's z and turned 90 degrees about it, measuring the sheet point (5, 7).
    fn planar_example_point() -> Point3<f64> {
        let calibration = CellCalibration {
            robot: two_link(),
            t_flange_sensor: Pose6 {
                x: 0.0,
                y: 0.0,
                z: 50.0,
                rx: 0.0,
                ry: 0.0,
                rz: 90.0,
            }
            .to_params(),
        };
        let q = [30f64.to_radians(), 20f64.to_radians()];
        point_in_base(&calibration, &q, &sheet_point(&Vector2::new(5.0, 7.0))).unwrap()
    }

    /// By hand: a planar two-link arm (standard DH, all `alpha` 0) with a 10 degree offset on
    /// joint 2, a sensor 50 mm out along the flange's z and turned 90 degrees about it.
    #[test]
    fn a_planar_arm_by_hand() {
        let p = planar_example_point();
        // Flange: x = 300 cos 30 + 200 cos(30 + 20 + 10), same with sin, z = 100.
        let (c1, s1) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let (c12, s12) = (60f64.to_radians().cos(), 60f64.to_radians().sin());
        let flange = Point3::new(300.0 * c1 + 200.0 * c12, 300.0 * s1 + 200.0 * s12, 100.0);
        // {P} in {6}: rotated 90 degrees about z, so the sensor's y is the flange's -x; the
        // flange frame is turned by 60 degrees about the base z.
        let in_flange = nalgebra::Vector3::new(-5.0, 0.0, 50.0 + 7.0);
        let rot60 =
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 60f64.to_radians());
        let expected = flange + rot60 * in_flange;
        assert!((p - expected).norm() < 1e-9, "{p} vs {expected}");
    }

    /// `protocol/kinematics.md` states the planar example's result; it is what the code gives.
    #[test]
    fn the_documented_example_is_what_the_code_computes() {
        let doc = include_str!("../../protocol/kinematics.md");
        let p = planar_example_point();
        let stated = format!("= ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z);
        assert!(doc.contains(&stated), "the doc should state {stated}");
    }

    #[test]
    fn bad_readings_are_an_error_not_a_panic() {
        let calibration = CellCalibration {
            robot: two_link(),
            t_flange_sensor: PoseParams::default(),
        };
        let origin = Point3::origin();
        assert!(point_in_base(&calibration, &[0.0], &origin).is_err());
        assert!(point_in_base(&calibration, &[0.0, f64::NAN], &origin).is_err());
    }
}

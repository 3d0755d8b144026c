//! The jig's pose in the sensor frame from one sample's five points: the starting point of the
//! maximum-likelihood solve and the per-sample pose of the Fig. 5 evaluation.
//!
//! TEMPORARY: this is a stand-in for `core::five_point::jig_pose_from_five_points` (branch
//! `fivepoint`), to be switched to it when it lands on `main`. It is the only place that
//! computes a pose from five points, so the switch is one function body.
//!
//! The stand-in: a first guess with the strings perpendicular to the sheet (the triangle in the
//! sheet, `y_J` along `C - B`, the height of the crossing from the two diagonals), refined by a
//! damped Gauss-Newton fit of the five predicted crossings to the five points.

use crate::core::jig::{FivePoints, Jig, StringId};
use crate::core::measurement::CrossingModel;
use crate::core::pose::{Iso3, PoseParams};
use nalgebra::{Matrix3, Matrix6, Rotation3, Vector2, Vector3, Vector6};

/// Why no jig pose fits a sample's five points.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartPoseError {
    #[error("the five points do not form the jig's triangle (B and C coincide)")]
    Degenerate,
    #[error("no jig pose fits the five points (rms misfit {rms_mm:.3} mm)")]
    NoFit { rms_mm: f64 },
}

/// Misfit above which a five-point pose is rejected, mm rms over the ten coordinates. Sensor
/// noise is tens of micrometres; a wrong labelling or a missing string gives millimetres.
const MAX_RMS_MM: f64 = 1.0;

/// `t_sensor_jig` from one sample's five points (labelled, `{P}`, mm).
pub fn t_sensor_jig_from_five_points(
    jig: &Jig,
    points: &FivePoints,
) -> Result<Iso3, StartPoseError> {
    let guess = perpendicular_guess(jig, points)?;
    refine(jig, points, guess)
}

fn point3(p: &Vector2<f64>) -> Vector3<f64> {
    Vector3::new(0.0, p.x, p.y)
}

/// The pose the jig would have if its strings were perpendicular to the sheet.
fn perpendicular_guess(jig: &Jig, points: &FivePoints) -> Result<Iso3, StartPoseError> {
    let at = |id: StringId| point3(&points[id.index()]);
    let (a, b, c) = (at(StringId::A), at(StringId::B), at(StringId::C));
    let (bp, cp) = (at(StringId::Bp), at(StringId::Cp));
    let bc = c - b;
    if bc.norm() < 1e-6 {
        return Err(StartPoseError::Degenerate);
    }
    let y_jig = bc.normalize();
    // B and C lie at +z_J from A: choose the sign of x_J that makes the frame right-handed.
    let mid_bc = (b + c) / 2.0 - a;
    let mut x_jig = Vector3::x();
    if x_jig.cross(&y_jig).dot(&mid_bc) < 0.0 {
        x_jig = -x_jig;
    }
    let z_jig = x_jig.cross(&y_jig);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_jig, y_jig, z_jig]));
    // Height of the sheet on A from the diagonals (geometry.md: B' falls from the top of A,
    // C' rises from its bottom).
    let h = jig.height_mm;
    let ratio = |p: Vector3<f64>, q: Vector3<f64>| {
        let l = (q - a).norm();
        if l > 1e-9 {
            ((p - a).norm() / l).clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    let h1 = 0.5 * (h * (1.0 - ratio(bp, b)) + h * ratio(cp, c));
    let origin = a - x_jig * h1;
    Ok(Iso3::from_parts(
        nalgebra::Translation3::from(origin),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// Damped Gauss-Newton on the ten coordinates, the pose perturbed locally at each step.
fn refine(jig: &Jig, points: &FivePoints, start: Iso3) -> Result<Iso3, StartPoseError> {
    let identity = Iso3::identity();
    let mut t_sensor_jig = start;
    let mut rms = f64::INFINITY;
    let mut lambda = 1e-3;
    for _ in 0..50 {
        let Some((cost, jtj, jtr)) = normal_equations(jig, points, &t_sensor_jig, &identity) else {
            return Err(StartPoseError::NoFit { rms_mm: rms });
        };
        rms = (cost / 10.0).sqrt();
        let mut damped = jtj;
        for i in 0..6 {
            damped[(i, i)] *= 1.0 + lambda;
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&jtr)) else {
            return Err(StartPoseError::NoFit { rms_mm: rms });
        };
        let candidate = t_sensor_jig * PoseParams(step.into()).to_isometry();
        let new_cost = normal_equations(jig, points, &candidate, &identity).map(|n| n.0);
        match new_cost {
            Some(c) if c <= cost => {
                t_sensor_jig = candidate;
                lambda = (lambda * 0.3).max(1e-9);
                rms = (c / 10.0).sqrt();
                if step.norm() < 1e-10 {
                    break;
                }
            }
            _ => lambda *= 10.0,
        }
        if lambda > 1e8 {
            break;
        }
    }
    if rms.is_finite() && rms <= MAX_RMS_MM {
        Ok(t_sensor_jig)
    } else {
        Err(StartPoseError::NoFit { rms_mm: rms })
    }
}

/// Cost, `JᵀJ` and `Jᵀr` of the fit at `t_sensor_jig`, for a local perturbation of the jig.
fn normal_equations(
    jig: &Jig,
    points: &FivePoints,
    t_sensor_jig: &Iso3,
    identity: &Iso3,
) -> Option<(f64, Matrix6<f64>, Vector6<f64>)> {
    let d = PoseParams::default().derivatives(t_sensor_jig);
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    let mut cost = 0.0;
    for id in StringId::ALL {
        let m = CrossingModel::new(jig, id, identity, t_sensor_jig)?;
        let r = points[id.index()] - m.yz();
        cost += r.norm_squared();
        let cols: Vec<Vector2<f64>> = d.iter().map(|di| m.d_yz_jig(di)).collect();
        for i in 0..6 {
            jtr[i] += cols[i].dot(&r);
            for k in 0..6 {
                jtj[(i, k)] += cols[i].dot(&cols[k]);
            }
        }
    }
    cost.is_finite().then_some((cost, jtj, jtr))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;

    #[test]
    fn recovers_the_pose_of_tilted_views() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        for (i, p) in [
            [-40.0, 0.0, 200.0, 3.0, 12.0, -8.0],
            [-35.0, 5.0, 215.0, -4.0, -10.0, 10.0],
            [-45.0, -5.0, 190.0, 5.0, 8.0, 15.0],
            [-30.0, 10.0, 250.0, -12.0, 15.0, -20.0],
        ]
        .iter()
        .enumerate()
        {
            let truth = Pose6 {
                x: p[0],
                y: p[1],
                z: p[2],
                rx: p[3],
                ry: p[4],
                rz: p[5],
            }
            .to_isometry();
            let c = jig.crossings(&truth).unwrap();
            let points = c.map(|c| c.yz_sensor);
            let got = t_sensor_jig_from_five_points(&jig, &points).unwrap();
            let err = got.inverse() * truth;
            assert!(err.translation.vector.norm() < 1e-6, "view {i}: {err:?}");
            assert!(err.rotation.angle() < 1e-8, "view {i}");
        }
    }

    #[test]
    fn refuses_points_that_are_not_the_jig() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        let mut points = [Vector2::new(0.0, 200.0); 5];
        points[StringId::B.index()] = Vector2::new(-30.0, 250.0);
        points[StringId::C.index()] = Vector2::new(30.0, 250.0);
        points[StringId::Bp.index()] = Vector2::new(-45.0, 180.0);
        points[StringId::Cp.index()] = Vector2::new(45.0, 310.0);
        assert!(t_sensor_jig_from_five_points(&jig, &points).is_err());
        let same = [Vector2::new(1.0, 2.0); 5];
        assert_eq!(
            t_sensor_jig_from_five_points(&jig, &same),
            Err(StartPoseError::Degenerate)
        );
    }
}

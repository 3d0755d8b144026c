//! The jig pose from one profile's five points, behind one function.
//!
//! TEMPORARY: `core::five_point` (another branch) is the real implementation, with unknown
//! labelling, measured-jig support and calibrated tolerances. Until it is on main, this module
//! holds a small known-labelling version of geometry.md's steps 1-5 for the nominal prism.
//! Switching is one line in [`jig_pose`]:
//! `five_point::jig_pose_from_five_points(jig, points, Labelling::Known,
//! &FivePointTolerances::default()).map(|e| e.t_sensor_jig).map_err(|e| e.to_string())`.

use crate::core::jig::{FivePoints, Jig, StringId};
use crate::core::pose::Iso3;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};

/// The jig's pose in the sensor frame, `t_sensor_jig`, or why it cannot be computed.
pub(crate) fn jig_pose(jig: &Jig, points: &FivePoints) -> Result<Iso3, String> {
    interim::jig_pose_known_labelling(jig, points)
}

mod interim {
    use super::*;

    /// How far (mm) a string-to-string distance may fall short of the side before the profile
    /// is refused, and how far the two `h1` may disagree (Eq. 7 multiplies the sensor's noise
    /// by about `h/a + 1`, so 0.05 mm of noise gives disagreements of a millimetre or two).
    const SIDE_SLACK_MM: f64 = 0.5;
    const H1_DISAGREEMENT_MM: f64 = 5.0;
    /// How much worse the second-best sign combination must agree than the best. On the
    /// default simulated cell 1 mm refuses about 2 of 21 noise-free profiles and avoids the
    /// wrong-configuration picks that 0.05 mm of noise otherwise causes.
    const AMBIGUITY_MARGIN_MM: f64 = 1.0;

    pub(super) fn jig_pose_known_labelling(jig: &Jig, p: &FivePoints) -> Result<Iso3, String> {
        if !p.iter().all(|v| v.iter().all(|c| c.is_finite())) {
            return Err("a point is not finite".into());
        }
        let (a, h) = (jig.side_mm, jig.height_mm);
        let at = |id: StringId| p[id.index()];
        let pa = at(StringId::A);
        let (b, c) = (at(StringId::B) - pa, at(StringId::C) - pa);
        let (bp, cp) = (at(StringId::Bp) - pa, at(StringId::Cp) - pa);
        let (l1, l2, d1, d2) = (b.norm(), c.norm(), bp.norm(), cp.norm());
        let elevation = |l: f64, name: &str| -> Result<f64, String> {
            if l < a - SIDE_SLACK_MM {
                return Err(format!(
                    "A-{name} is {l:.2} mm, shorter than the jig side {a} mm"
                ));
            }
            Ok((a / l).min(1.0).acos())
        };
        let (t1, t2) = (elevation(l1, "B")?, elevation(l2, "C")?);
        // The four sign combinations, best agreement of the two h1 first.
        let mut hypotheses: Vec<(f64, f64, f64, f64)> = Vec::with_capacity(4);
        for s1 in [1.0, -1.0] {
            for s2 in [1.0, -1.0] {
                let (th1, th2) = (s1 * t1, s2 * t2);
                let h1_ab = h - d1 * th1.cos() * (h / a) - d1 * th1.sin();
                let h1_ac = d2 * th2.cos() * (h / a) - d2 * th2.sin();
                hypotheses.push(((h1_ab - h1_ac).abs(), (h1_ab + h1_ac) / 2.0, th1, th2));
            }
        }
        hypotheses.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (gap, h1, th1, th2) = hypotheses[0];
        if gap > H1_DISAGREEMENT_MM {
            return Err(format!(
                "the two diagonals disagree on the height of A by {gap:.2} mm"
            ));
        }
        // A sign is only meaningful when the elevation is clearly non-zero; otherwise the
        // runner-up agrees about as well and the choice would be a guess (geometry.md).
        let runner_up = hypotheses[1..]
            .iter()
            .find(|x| (x.2 - th1).abs() + (x.3 - th2).abs() > 1e-3)
            .map_or(f64::INFINITY, |x| x.0);
        if runner_up - gap < AMBIGUITY_MARGIN_MM {
            return Err(format!(
                "ambiguous: two configurations agree within {:.2} mm",
                runner_up - gap
            ));
        }
        let (h2, h3) = (h1 + l1 * th1.sin(), h1 + l2 * th2.sin());
        for (name, height) in [("A", h1), ("B", h2), ("C", h3)] {
            if !(-SIDE_SLACK_MM..=h + SIDE_SLACK_MM).contains(&height) {
                return Err(format!(
                    "string {name} would be crossed at {height:.1} mm, outside the jig (0 to {h} mm)"
                ));
            }
        }
        let back = 3f64.sqrt() / 2.0 * a;
        let a_j = Point3::new(h1, 0.0, 0.0);
        let b_j = Point3::new(h2, -a / 2.0, back);
        let c_j = Point3::new(h3, a / 2.0, back);
        let mut jig_points = [Point3::origin(); 5];
        jig_points[StringId::A.index()] = a_j;
        jig_points[StringId::B.index()] = b_j;
        jig_points[StringId::C.index()] = c_j;
        jig_points[StringId::Bp.index()] = a_j + (b_j - a_j) * (d1 / l1);
        jig_points[StringId::Cp.index()] = a_j + (c_j - a_j) * (d2 / l2);
        let sensor_points = p.map(|v: Vector2<f64>| Point3::new(0.0, v.x, v.y));
        Ok(rigid_fit(&jig_points, &sensor_points))
    }

    /// Least-squares rigid transform mapping `from` onto `to` (Kabsch, with the reflection
    /// guard, which also settles the mirror ambiguity of coplanar point sets).
    fn rigid_fit(from: &[Point3<f64>; 5], to: &[Point3<f64>; 5]) -> Iso3 {
        let mean = |ps: &[Point3<f64>; 5]| ps.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 5.0;
        let (mf, mt) = (mean(from), mean(to));
        let mut cov = Matrix3::zeros();
        for (f, t) in from.iter().zip(to) {
            cov += (t.coords - mt) * (f.coords - mf).transpose();
        }
        let svd = cov.svd(true, true);
        let (u, v_t) = (svd.u.unwrap_or_default(), svd.v_t.unwrap_or_default());
        let d = (u * v_t).determinant().signum();
        let correction = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
        let r = u * correction * v_t;
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = mt - rotation * mf;
        Iso3::from_parts(Translation3::from(t), rotation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;

    #[test]
    fn exact_points_give_the_pose_back() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        // Strings square to the sheet are the seed formula's weak spot: acos(a/l) near l = a
        // turns rounding in l into ~1e-8 rad, so that case gets a looser tolerance.
        for (x, rx, ry, rz, tol) in [
            (-40.0, 3.0, 0.0, 0.0, 1e-5),
            (-25.0, -10.0, 8.0, 15.0, 1e-9),
            (-55.0, 12.0, -6.0, -20.0, 1e-9),
        ] {
            let truth = Pose6 {
                x,
                y: 3.0,
                z: 210.0,
                rx,
                ry,
                rz,
            }
            .to_isometry();
            let c = jig.crossings(&truth).unwrap();
            let pose = jig_pose(&jig, &c.map(|c| c.yz_sensor)).unwrap();
            let err = pose.inverse() * truth;
            assert!(
                err.translation.vector.norm() < tol,
                "{x} {rx} {ry} {rz}: {}",
                err.translation.vector.norm()
            );
            assert!(err.rotation.angle() < tol / 10.0);
        }
    }

    #[test]
    fn impossible_points_are_refused() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        let squeezed = [Vector2::new(0.0, 200.0); 5];
        assert!(jig_pose(&jig, &squeezed)
            .unwrap_err()
            .contains("shorter than the jig side"));
        let mut nan = [Vector2::new(0.0, 200.0); 5];
        nan[2].x = f64::NAN;
        assert!(jig_pose(&jig, &nan).is_err());
    }
}

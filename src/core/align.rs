//! The rigid motion that best aligns two point sets (least squares, Kabsch/Horn via SVD), and
//! the RMS distance left after it: how a scanning cell judges a calibration on poses it was not
//! calibrated on, since a rotation of the whole cell about the base cannot be seen from
//! jig-relative data.

use super::pose::Iso3;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Why two point sets cannot be aligned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    #[error("the point sets differ in size ({0} and {1})")]
    SizeMismatch(usize, usize),
    #[error("at least three points are needed, got {0}")]
    TooFew(usize),
    #[error("a point is not finite")]
    NotFinite,
}

/// The rigid motion `t` minimising `Σ |t·from_i - to_i|²`, and the RMS of `|t·from_i - to_i|`.
pub fn best_rigid_alignment(
    from: &[Point3<f64>],
    to: &[Point3<f64>],
) -> Result<(Iso3, f64), AlignError> {
    if from.len() != to.len() {
        return Err(AlignError::SizeMismatch(from.len(), to.len()));
    }
    if from.len() < 3 {
        return Err(AlignError::TooFew(from.len()));
    }
    if from
        .iter()
        .chain(to)
        .any(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(AlignError::NotFinite);
    }
    let n = from.len() as f64;
    let cf = from.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let ct = to.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in from.iter().zip(to) {
        h += (a.coords - cf) * (b.coords - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(AlignError::NotFinite);
    };
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(v_t.transpose() * d * u.transpose());
    let t = ct - r * cf;
    let iso = Iso3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&r),
    );
    let ms = from
        .iter()
        .zip(to)
        .map(|(a, b)| (iso * a - b).norm_squared())
        .sum::<f64>()
        / n;
    Ok((iso, ms.sqrt()))
}

/// The RMS distance between two point sets after their best rigid alignment, mm.
pub fn rigid_aligned_rms(from: &[Point3<f64>], to: &[Point3<f64>]) -> Result<f64, AlignError> {
    best_rigid_alignment(from, to).map(|(_, rms)| rms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;
    use proptest::prelude::*;

    fn cloud() -> Vec<Point3<f64>> {
        (0..20)
            .map(|i| {
                let k = i as f64;
                Point3::new(
                    800.0 + 300.0 * (k * 0.7).sin(),
                    200.0 * (k * 1.3).cos(),
                    500.0 + 150.0 * (k * 2.1).sin(),
                )
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(15), ..ProptestConfig::default() })]
        /// A rigidly moved copy aligns to zero; independent offsets on each point remain.
        #[test]
        fn a_rigid_motion_is_removed_and_nothing_else(
            x in -500.0..500.0f64, y in -500.0..500.0f64, z in -500.0..500.0f64,
            rx in -180.0..180.0f64, ry in -89.0..89.0f64, rz in -180.0..180.0f64,
        ) {
            let t = Pose6 { x, y, z, rx, ry, rz }.to_isometry();
            let from = cloud();
            let to: Vec<Point3<f64>> = from.iter().map(|p| t * p).collect();
            let (found, rms) = best_rigid_alignment(&from, &to).unwrap();
            prop_assert!(rms < 1e-8, "rms {}", rms);
            prop_assert!((found.translation.vector - t.translation.vector).norm() < 1e-6);
        }
    }

    #[test]
    fn a_deformation_is_what_is_left() {
        let from = cloud();
        // Stretch along x by 1e-4: not a rigid motion, so a residual of the order of the
        // stretch times the spread remains.
        let to: Vec<Point3<f64>> = from
            .iter()
            .map(|p| Point3::new(p.x * (1.0 + 1e-4), p.y, p.z))
            .collect();
        let rms = rigid_aligned_rms(&from, &to).unwrap();
        assert!(rms > 0.005 && rms < 0.05, "{rms}");
        assert!(rigid_aligned_rms(&from[..2], &to[..2]).is_err());
        assert!(rigid_aligned_rms(&from, &to[..5]).is_err());
    }
}

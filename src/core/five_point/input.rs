//! The input checks of [`super::jig_pose_from_five_points`] (tolerances, jig, the five points)
//! and the few readings of the five points in the sheet that the other steps share.

use super::{FivePointError, FivePointTolerances};
use crate::core::jig::{FivePoints, Jig, StringId};
use nalgebra::Vector2;

/// Relative slack below which a distance A-B shorter than the side `a` is taken as rounding and
/// clamped to `θ = 0` rather than rejected.
pub(super) const NUMERIC_SLACK_REL: f64 = 1e-9;

pub(super) fn check_tolerances(tol: &FivePointTolerances) -> Result<(), FivePointError> {
    let values = [
        ("max_h1_disagreement_mm", tol.max_h1_disagreement_mm),
        ("min_margin_mm", tol.min_margin_mm),
        ("string_end_margin_mm", tol.string_end_margin_mm),
        ("max_length_shortfall_mm", tol.max_length_shortfall_mm),
        ("max_fit_rms_mm", tol.max_fit_rms_mm),
        (
            "refine_competitors_within_mm",
            tol.refine_competitors_within_mm,
        ),
        ("min_fit_gap_mm", tol.min_fit_gap_mm),
        ("same_pose_mm", tol.same_pose_mm),
        ("max_abs_coordinate_mm", tol.max_abs_coordinate_mm),
    ];
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some(&(name, value)) => Err(FivePointError::BadTolerance { name, value }),
        None => Ok(()),
    }
}

pub(super) fn check_jig(jig: &Jig) -> Result<(), FivePointError> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if ok(jig.side_mm) && ok(jig.height_mm) {
        Ok(())
    } else {
        Err(FivePointError::BadJig {
            side: jig.side_mm,
            height: jig.height_mm,
        })
    }
}

/// Finite, within the cap, pairwise distinct, and A, B, C spanning a triangle.
pub(super) fn check_points(
    points: &FivePoints,
    side_mm: f64,
    tol: &FivePointTolerances,
) -> Result<(), FivePointError> {
    for id in StringId::ALL {
        let p = points[id.index()];
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(FivePointError::NotFinite {
                string: id,
                y: p.x,
                z: p.y,
            });
        }
        if let Some(&value) = p.iter().find(|v| v.abs() > tol.max_abs_coordinate_mm) {
            return Err(FivePointError::OutOfRange {
                string: id,
                value,
                max: tol.max_abs_coordinate_mm,
            });
        }
    }
    let tiny = NUMERIC_SLACK_REL * side_mm;
    for (i, &first) in StringId::ALL.iter().enumerate() {
        for &second in &StringId::ALL[i + 1..] {
            if (points[first.index()] - points[second.index()]).norm() <= tiny {
                return Err(FivePointError::Degenerate { first, second });
            }
        }
    }
    let (b, c) = shifted_to_a(points);
    if cross2(&b, &c).abs() <= NUMERIC_SLACK_REL * b.norm() * c.norm() {
        return Err(FivePointError::Collinear);
    }
    Ok(())
}

pub(super) fn at(points: &FivePoints, id: StringId) -> Vector2<f64> {
    points[id.index()]
}

/// `B - A` and `C - A` in the sheet.
pub(super) fn shifted_to_a(points: &FivePoints) -> (Vector2<f64>, Vector2<f64>) {
    let a = at(points, StringId::A);
    (at(points, StringId::B) - a, at(points, StringId::C) - a)
}

/// The z-component of the cross product of two sheet vectors `(y, z)`: `x_P · (u × v)`.
pub(super) fn cross2(u: &Vector2<f64>, v: &Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

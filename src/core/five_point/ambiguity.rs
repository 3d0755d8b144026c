//! Ambiguity: whether another hypothesis, refined, reaches a different pose that fits about as
//! well as the chosen one (see the parent module's documentation for why poses are compared).

use super::closed_form::{check_on_strings, height_range, on_strings, Hypothesis};
use super::refine::{crossings_along_strings, refine, Refined};
use super::{FivePointError, FivePointTolerances};
use crate::core::jig::Jig;
use crate::core::pose::Iso3;

/// The gap to the next physically possible hypothesis with a different pose.
///
/// Competitors whose disagreement comes within [`FivePointTolerances::refine_competitors_within_mm`]
/// of the best are refined too, because near a level face or a string end the closed form's
/// ideal prism is a poor judge (its `acos` turns small errors of noise or of the jig into large
/// ones). A refined competitor counts only if it would pass on its own: crossings on the jig's
/// own strings, an acceptable fit. Then:
/// - one that lands on the best pose is the same configuration (typically `±θ` around a level
///   face) and is no competitor at all;
/// - a different pose closer than `min_margin_mm` makes the measurement ambiguous;
/// - a different pose that fits the points about as well as the best (or better) makes it
///   ambiguous too: the `h1` ranking alone would be a guess.
pub(super) fn margin_to_other_poses(
    jig: &Jig,
    hypotheses: &[Hypothesis],
    best_index: usize,
    refined_best: &Refined,
    tol: &FivePointTolerances,
) -> Result<f64, FivePointError> {
    let best = &hypotheses[best_index];
    let mut margin = f64::INFINITY;
    for (i, other) in hypotheses.iter().enumerate() {
        if i == best_index
            || pose_distance(jig, &other.t_sensor_jig, &best.t_sensor_jig) <= tol.same_pose_mm
        {
            continue;
        }
        let gap = other.disagreement - best.disagreement;
        if gap >= tol.min_margin_mm.max(tol.refine_competitors_within_mm) {
            if on_strings(&other.heights, jig.height_mm, tol.string_end_margin_mm) {
                margin = margin.min(gap);
            }
            continue;
        }
        let Some(refined_other) = viable_refinement(jig, other, tol) else {
            continue;
        };
        let moved = pose_distance(jig, &refined_other.t_sensor_jig, &refined_best.t_sensor_jig);
        if moved <= tol.same_pose_mm {
            continue;
        }
        if gap < tol.min_margin_mm {
            return Err(FivePointError::Ambiguous {
                best: best.disagreement,
                second: other.disagreement,
            });
        }
        if fit_gap(refined_best, &refined_other) < tol.min_fit_gap_mm {
            return Err(FivePointError::AmbiguousFit {
                best_h1: best.disagreement,
                best_rms: refined_best.rms,
                other_h1: other.disagreement,
                other_rms: refined_other.rms,
            });
        }
        margin = margin.min(gap);
    }
    Ok(margin)
}

/// A competitor's refined pose, if it would pass on its own: it converges, fits within the
/// tolerance and crosses the jig's own strings.
pub(super) fn viable_refinement(
    jig: &Jig,
    hypothesis: &Hypothesis,
    tol: &FivePointTolerances,
) -> Option<Refined> {
    let refined = refine(jig, &hypothesis.points, &hypothesis.t_sensor_jig).ok()?;
    if refined.rms > tol.max_fit_rms_mm {
        return None;
    }
    let (heights, _) = crossings_along_strings(jig, &refined.t_sensor_jig).ok()?;
    check_on_strings(
        &heights,
        |id| height_range(jig, id),
        tol.string_end_margin_mm,
    )
    .ok()?;
    Some(refined)
}

/// How much worse `other` fits than `best`: the root of the extra sum of squared residuals, mm
/// (negative when `other` fits better).
pub(super) fn fit_gap(best: &Refined, other: &Refined) -> f64 {
    let extra = 5.0 * (other.rms * other.rms - best.rms * best.rms);
    extra.signum() * extra.abs().sqrt()
}

/// The largest distance any string end point moves between two poses of the jig, mm.
pub(super) fn pose_distance(jig: &Jig, t1: &Iso3, t2: &Iso3) -> f64 {
    jig.strings
        .iter()
        .flat_map(|s| [s.from_jig, s.to_jig])
        .map(|p| (t1 * p - t2 * p).norm())
        .fold(0.0, f64::max)
}

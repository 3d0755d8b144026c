//! Pose of the jig in the sensor frame from the five points of one laser profile.
//!
//! This is the seed's Section 3 as restored in geometry.md ("Pose of the jig from one profile"),
//! followed by a least-squares refinement in the sensor's own coordinates:
//!
//! 1. For every labelling (the given one and, when it is unknown, its mirror) and every sign
//!    combination of the elevation angles `θ1`, `θ2`, the closed form places the five points on
//!    the ideal prism in `{J}` and measures how well the two faces agree on the height of A
//!    (`h1`). That disagreement selects the hypothesis.
//! 2. A rigid fit (Kabsch, SVD with the reflection guard) maps those five `{J}` points onto the
//!    five `{P}` points.
//! 3. Levenberg-Marquardt moves that pose until the predicted sheet crossings of the jig's *own*
//!    strings (the measurement model of [`super::measurement`]) match the measured points. The
//!    closed form knows only the ideal prism; the refinement makes the pose exact for a measured
//!    jig on noise-free data, and on noisy data it is the least-squares pose in the coordinates
//!    the noise lives in. It runs for the ideal jig too: the cost is a few iterations, and the
//!    fit residual it leaves is the quality figure that does not depend on the closed form.
//! 4. Competing hypotheses that come close in `h1` are refined as well; if one of them reaches a
//!    different pose that fits about as well, the measurement is rejected.
//!
//! Why the mirrored labelling needs a hint. The ideal jig is symmetric under the half turn
//! `(x, y, z) -> (h - x, -y, z)` about the line through the middle of A parallel to `z_J`: it
//! maps A onto itself and swaps B with C and B' with C'. So the mirrored labelling always fits
//! exactly as well as the true one: it describes the jig standing on its head. The five points
//! cannot tell the two apart; what differs is on which side of the sheet the top of the jig lies,
//! which is the turning sense of the triangle A, B, C in the sheet. [`JigTopSide`] supplies that
//! one bit; without it an unknown labelling is rejected as ambiguous, never guessed.
//!
//! Why poses, not hypotheses, are compared for ambiguity. At `θ = 0` both signs give the same
//! pose, and near it (with noise) they give closed-form poses a few tenths of a millimetre apart
//! that the refinement pulls onto the same least-squares pose. Only two *different* poses that
//! fit about equally well make a measurement ambiguous.
//!
//! Where five points are weak (found in simulation; worth knowing when planning poses):
//! - A level face (sheet perpendicular to the strings on that face, `θ ≈ 0`): the tilt of the
//!   sheet along the face is then seen only to second order, through `|AB| = a / cos θ`. With
//!   noise, `|AB|` falls below `a` about half the time (rejected as too short by default), and
//!   the two signs give poses millimetres apart that fit equally well (ambiguous).
//! - A tilt about the axis parallel to B-C only (`θ1 = θ2`) with the sheet near mid-height: the
//!   hypothesis with both signs flipped, a pose some 15 mm away, then fits almost exactly.
//!
//! Views in which both faces are clearly tilted (`|θ|` of ten degrees or more) and tilted
//! differently (`θ1 ≠ θ2`, i.e. a tilt about `z_P` as well as about `y_P`) avoid both.
//!
//! The steps live in one file each: [`input`] (the checks of what comes in), [`closed_form`]
//! (the hypotheses and the seed's choice), [`refine`] (the least-squares pose), [`ambiguity`]
//! (whether another pose fits as well), [`gate`] (the campaign's quality gate on top); this file holds the types and the function that runs
//! them in order.

mod ambiguity;
mod closed_form;
mod gate;
mod input;
mod refine;

pub use closed_form::mirrored;
pub use gate::QualityGate;

use super::jig::{FivePoints, Jig, StringId};
use super::pose::Iso3;
use ambiguity::margin_to_other_poses;
use closed_form::{all_hypotheses, check_on_strings, choose_hypothesis, height_range};
use input::{check_jig, check_points, check_tolerances};
use refine::{crossings_along_strings, refine, MAX_REFINE_ITERATIONS};

/// Whether the caller knows which string each point belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Labelling {
    /// Point `i` lies on string `StringId::ALL[i]`.
    Known,
    /// The points are in line order, but which end is B is unknown: the mirrored labelling
    /// (B <-> C, B' <-> C') is tried too, and [`FivePointTolerances::unknown_labelling_top_side`]
    /// decides between the two (see the module documentation for why it must).
    Unknown,
}

/// On which side of the laser sheet the top end (`x_J = h`) of the jig lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JigTopSide {
    /// The top lies at `x_P > 0`: the sensor sees the jig upright (the seed's and the
    /// simulator's setup).
    PositiveX,
    /// The top lies at `x_P < 0`: the sensor is rolled half a turn relative to the jig.
    NegativeX,
    /// No prior. An unknown labelling of an ideal jig is then always ambiguous.
    Either,
}

impl JigTopSide {
    fn admits(self, side: JigTopSide) -> bool {
        self == JigTopSide::Either || self == side
    }
}

/// What a measurement must satisfy to yield a pose, and how near two hypotheses may come.
#[derive(Debug, Clone, PartialEq)]
pub struct FivePointTolerances {
    /// Largest accepted disagreement between the two faces' estimates of `h1`, mm.
    pub max_h1_disagreement_mm: f64,
    /// Smallest accepted gap between the best hypothesis' disagreement and that of the next
    /// hypothesis that gives a different pose, mm.
    pub min_margin_mm: f64,
    /// How far beyond a string's end a crossing may fall before it counts as off the string, mm
    /// (measured as height `x_J`).
    pub string_end_margin_mm: f64,
    /// How far the distance A-B (or A-C) may fall below the side `a` before the measurement is
    /// rejected as too short, mm; within it the face is taken as level (`θ = 0`). A relative
    /// `1e-9` of rounding slack is always allowed on top. Noise and jig error make near-level
    /// views fall short by a few hundredths of a millimetre; raise this to keep them.
    pub max_length_shortfall_mm: f64,
    /// Largest accepted RMS distance between the measured points and the crossings predicted
    /// from the returned pose, mm.
    pub max_fit_rms_mm: f64,
    /// Competing hypotheses whose disagreement lies within this of the best one's are refined
    /// as well, and must fit the points worse than the best, mm. Wrong hypotheses of a
    /// well-conditioned view lie much further off, so they cost nothing.
    pub refine_competitors_within_mm: f64,
    /// How much worse a refined competitor must fit than the best (root of its extra sum of
    /// squared residuals over the five points, mm); about three times the sensor noise.
    pub min_fit_gap_mm: f64,
    /// Two poses whose string end points all lie within this distance are the same pose, mm
    /// (the default, a micrometre, is far below any sensor's noise and far above the precision
    /// the refinement reaches).
    pub same_pose_mm: f64,
    /// Largest accepted absolute value of any measured coordinate, mm (a cap on device input).
    pub max_abs_coordinate_mm: f64,
    /// Which side of the sheet the jig's top lies on; consulted only for [`Labelling::Unknown`].
    pub unknown_labelling_top_side: JigTopSide,
}

impl Default for FivePointTolerances {
    fn default() -> Self {
        FivePointTolerances {
            max_h1_disagreement_mm: 3.0,
            min_margin_mm: 1.0,
            string_end_margin_mm: 1.0,
            // Noise and jig error make near-level views fall short of `a` by hundredths of a
            // millimetre: refusing them cost 19 % of the simulated campaign for no accuracy gain.
            max_length_shortfall_mm: 0.3,
            max_fit_rms_mm: 0.5,
            refine_competitors_within_mm: 3.0,
            min_fit_gap_mm: 0.15,
            same_pose_mm: 1e-3,
            max_abs_coordinate_mm: 1e5,
            unknown_labelling_top_side: JigTopSide::PositiveX,
        }
    }
}

/// The jig's pose found from one profile, with the figures that say how far to trust it.
#[derive(Debug, Clone, PartialEq)]
pub struct JigPoseEstimate {
    /// Pose of `{J}` in `{P}`: the rigid fit refined in the sensor's own coordinates (the
    /// least-squares pose for this one profile).
    pub t_sensor_jig: Iso3,
    /// The seed paper's pose (Section 3 as restored in geometry.md): the closed form of the
    /// chosen hypothesis and the rigid fit of its five points, without the refinement. Its
    /// error grows with Eq. 7's noise amplification; the seed estimator uses it, to stay a
    /// faithful baseline.
    pub t_sensor_jig_seed: Iso3,
    /// `|h1(face AB) - h1(face AC)|` of the chosen hypothesis, mm.
    pub h1_disagreement_mm: f64,
    /// RMS over the five strings of the distance between the measured point and the crossing
    /// predicted from `t_sensor_jig` (the refined rigid fit), mm.
    pub fit_rms_mm: f64,
    /// Disagreement of the next-best hypothesis that gives a different pose, minus the best's,
    /// mm; infinite when no other physically possible pose exists.
    pub margin_mm: f64,
    /// Height `x_J` at which the sheet crosses each string, by [`StringId::index`] of the jig's
    /// strings in the returned pose, mm.
    pub heights_mm: [f64; 5],
    /// The same as the fraction along each string (0 at its `from` end, 1 at its `to` end).
    pub fractions: [f64; 5],
    /// The points were relabelled (B <-> C, B' <-> C'): the point given for B lies on string C.
    pub mirrored: bool,
    /// Signs of `θ1` (face AB) and `θ2` (face AC) of the chosen hypothesis; 0 for a level face.
    pub sign_hypothesis: (i8, i8),
}

/// Why no pose could be found; every message names what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FivePointError {
    #[error("point {string} is not finite: ({y}, {z})")]
    NotFinite { string: StringId, y: f64, z: f64 },
    #[error("point {string} has a coordinate of {value} mm, beyond the cap of {max} mm")]
    OutOfRange {
        string: StringId,
        value: f64,
        max: f64,
    },
    #[error("points {first} and {second} coincide")]
    Degenerate { first: StringId, second: StringId },
    #[error("points A, B and C are collinear; the sheet cannot cross a prism that way")]
    Collinear,
    #[error("distance from A to {string} is {l} mm, shorter than the jig side {a} mm")]
    TooShort { string: StringId, l: f64, a: f64 },
    #[error(
        "the sheet crosses string {string} at height {height} mm, outside the string ({} to {} mm)",
        .range.0, .range.1
    )]
    OffString {
        string: StringId,
        height: f64,
        range: (f64, f64),
    },
    #[error("the two faces disagree on the height of A by {disagreement} mm (at most {max} mm allowed): the points do not fit the jig")]
    Inconsistent { disagreement: f64, max: f64 },
    #[error("two different jig poses fit about equally well (h1 disagreement {best} mm vs {second} mm); the measurement is ambiguous")]
    Ambiguous { best: f64, second: f64 },
    #[error("the best pose leaves an RMS residual of {rms} mm (at most {max} mm allowed)")]
    PoorFit { rms: f64, max: f64 },
    #[error("a different jig pose (h1 disagreement {other_h1} mm, RMS {other_rms} mm) fits the points about as well as the best (h1 disagreement {best_h1} mm, RMS {best_rms} mm); the measurement is ambiguous")]
    AmbiguousFit {
        best_h1: f64,
        best_rms: f64,
        other_h1: f64,
        other_rms: f64,
    },
    #[error("string {string} runs parallel to the sheet in the fitted pose")]
    ParallelString { string: StringId },
    #[error("the pose refinement did not converge in {iterations} iterations")]
    NotConverged { iterations: usize },
    #[error("tolerance {name} must be finite and not negative, got {value}")]
    BadTolerance { name: &'static str, value: f64 },
    #[error("jig side {side} mm and height {height} mm must be positive and finite")]
    BadJig { side: f64, height: f64 },
}

/// Pose of the jig in the sensor frame from the five sheet points of one profile.
///
/// `points` are the `(y, z)` crossings in `{P}` by [`StringId::index`]. The result is rejected,
/// never guessed, when the points are invalid, do not fit the jig, or fit two different poses
/// about equally well.
pub fn jig_pose_from_five_points(
    jig: &Jig,
    points: &FivePoints,
    labelling: Labelling,
    tol: &FivePointTolerances,
) -> Result<JigPoseEstimate, FivePointError> {
    check_tolerances(tol)?;
    check_jig(jig)?;
    check_points(points, jig.side_mm, tol)?;
    let hypotheses = all_hypotheses(jig, points, labelling, tol)?;
    let best_index = choose_hypothesis(jig, &hypotheses, tol)?;
    let best = &hypotheses[best_index];
    let refined = refine(jig, &best.points, &best.t_sensor_jig)?;
    // A fit still this poor after the iteration limit is rejected as poor; only a fit that was
    // still on its way to an acceptable residual counts as not converged.
    if refined.rms > tol.max_fit_rms_mm {
        return Err(FivePointError::PoorFit {
            rms: refined.rms,
            max: tol.max_fit_rms_mm,
        });
    }
    if !refined.converged {
        return Err(FivePointError::NotConverged {
            iterations: MAX_REFINE_ITERATIONS,
        });
    }
    let margin_mm = margin_to_other_poses(jig, &hypotheses, best_index, &refined, tol)?;
    let (heights_mm, fractions) = crossings_along_strings(jig, &refined.t_sensor_jig)?;
    check_on_strings(
        &heights_mm,
        |id| height_range(jig, id),
        tol.string_end_margin_mm,
    )?;
    Ok(JigPoseEstimate {
        t_sensor_jig: refined.t_sensor_jig,
        t_sensor_jig_seed: best.t_sensor_jig,
        h1_disagreement_mm: best.disagreement,
        fit_rms_mm: refined.rms,
        margin_mm,
        heights_mm,
        fractions,
        mirrored: best.mirrored,
        sign_hypothesis: best.signs,
    })
}

#[cfg(test)]
mod tests;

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

use super::jig::{FivePoints, Jig, StringId};
use super::lsq::{self, Damping, LsqProblem, LsqSettings, NormalEquations, Stop};
use super::measurement::CrossingModel;
use super::pose::{Iso3, SpatialDerivative};
use nalgebra::{
    Matrix2x6, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
    Vector6, U6,
};

/// Relative slack below which a distance A-B shorter than the side `a` is taken as rounding and
/// clamped to `θ = 0` rather than rejected.
const NUMERIC_SLACK_REL: f64 = 1e-9;
/// Refinement iterations allowed before it gives up. A well-conditioned view converges in a
/// handful; along the flat valley of a near-level view convergence is only linear.
const MAX_REFINE_ITERATIONS: usize = 200;
/// Damping of the first refinement step, relative to the mean diagonal of `JᵀJ`; it falls
/// tenfold with every successful step down to the floor, and rises tenfold on a failed one.
const INITIAL_DAMPING: f64 = 1e-3;
const MIN_DAMPING: f64 = 1e-15;
/// Damping raises tried before a step that does not lower the cost counts as convergence.
const MAX_DAMPING_RAISES: usize = 30;
/// A refinement step shorter than this (mm, rotations scaled by the jig height) is convergence.
const CONVERGED_STEP_MM: f64 = 1e-11;
/// So is a step that lowers a non-zero cost by less than this fraction: on noisy data the pose
/// is then within ~`sqrt(1e-12 · cost)` (far below a micrometre) of the minimum, and along the
/// flat valley of a level view the data say no more anyway.
const STALLED_COST_REL: f64 = 1e-12;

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

// ---------------------------------------------------------------------------------------------
// Input checks

fn check_tolerances(tol: &FivePointTolerances) -> Result<(), FivePointError> {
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

fn check_jig(jig: &Jig) -> Result<(), FivePointError> {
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
fn check_points(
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

fn at(points: &FivePoints, id: StringId) -> Vector2<f64> {
    points[id.index()]
}

/// `B - A` and `C - A` in the sheet.
fn shifted_to_a(points: &FivePoints) -> (Vector2<f64>, Vector2<f64>) {
    let a = at(points, StringId::A);
    (at(points, StringId::B) - a, at(points, StringId::C) - a)
}

/// The z-component of the cross product of two sheet vectors `(y, z)`: `x_P · (u × v)`.
fn cross2(u: &Vector2<f64>, v: &Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

// ---------------------------------------------------------------------------------------------
// Hypotheses: the closed form of geometry.md steps 1-5

/// One labelling and sign combination, carried through the closed form and the rigid fit.
#[derive(Debug, Clone)]
struct Hypothesis {
    mirrored: bool,
    signs: (i8, i8),
    /// The measured points in this hypothesis' labelling.
    points: FivePoints,
    disagreement: f64,
    /// Closed-form heights `x_J` on the ideal prism, by string index.
    heights: [f64; 5],
    t_sensor_jig: Iso3,
}

/// What one face (A with B and B', or A with C and C') measures in the sheet.
#[derive(Debug, Clone, Copy)]
struct FaceMeasure {
    /// `|end - A|`.
    l: f64,
    /// Distance of the diagonal's point from A, along the line A-end.
    d: f64,
    /// `cos θ` and `|sin θ|` of the face's elevation angle.
    cos_theta: f64,
    sin_theta_abs: f64,
}

impl FaceMeasure {
    /// `end` is B (or C) and `diagonal` B' (or C'), both relative to A. The diagonal point's
    /// distance is its component along A-end rather than `|b'|` (geometry.md): the same on
    /// exact data, but blind to noise across the line and signed when the point falls beyond A.
    fn new(
        end: Vector2<f64>,
        diagonal: Vector2<f64>,
        end_id: StringId,
        side_mm: f64,
        tol: &FivePointTolerances,
    ) -> Result<Self, FivePointError> {
        let l = end.norm();
        let slack = tol.max_length_shortfall_mm + NUMERIC_SLACK_REL * side_mm;
        if l < side_mm - slack {
            return Err(FivePointError::TooShort {
                string: end_id,
                l,
                a: side_mm,
            });
        }
        let (cos_theta, sin_theta_abs) = if l <= side_mm {
            (1.0, 0.0)
        } else {
            // sqrt((l - a)(l + a)) keeps small angles accurate where acos(a / l) would not.
            (side_mm / l, ((l - side_mm) * (l + side_mm)).sqrt() / l)
        };
        Ok(FaceMeasure {
            l,
            d: diagonal.dot(&end) / l,
            cos_theta,
            sin_theta_abs,
        })
    }

    /// The sign choices worth trying: a level face has only one.
    fn signs(&self) -> &'static [i8] {
        if self.sin_theta_abs == 0.0 {
            &[0]
        } else {
            &[1, -1]
        }
    }

    fn sin_theta(&self, sign: i8) -> f64 {
        f64::from(sign) * self.sin_theta_abs
    }
}

/// Every hypothesis the labelling and the side hint allow, each with its rigid-fit pose.
fn all_hypotheses(
    jig: &Jig,
    points: &FivePoints,
    labelling: Labelling,
    tol: &FivePointTolerances,
) -> Result<Vec<Hypothesis>, FivePointError> {
    let mut out = Vec::with_capacity(8);
    for (mirrored, labelled) in labellings(points, labelling, tol.unknown_labelling_top_side) {
        let a = at(&labelled, StringId::A);
        let ab = FaceMeasure::new(
            at(&labelled, StringId::B) - a,
            at(&labelled, StringId::Bp) - a,
            if mirrored { StringId::C } else { StringId::B },
            jig.side_mm,
            tol,
        )?;
        let ac = FaceMeasure::new(
            at(&labelled, StringId::C) - a,
            at(&labelled, StringId::Cp) - a,
            if mirrored { StringId::B } else { StringId::C },
            jig.side_mm,
            tol,
        )?;
        for &s1 in ab.signs() {
            for &s2 in ac.signs() {
                if let Some(h) = hypothesis(jig, &labelled, mirrored, (s1, s2), &ab, &ac) {
                    out.push(h);
                }
            }
        }
    }
    if out.is_empty() {
        // Only a rigid fit that fails on finite, non-degenerate input lands here.
        return Err(FivePointError::Collinear);
    }
    Ok(out)
}

/// The labellings to try: the given one, and for an unknown labelling its mirror, each kept
/// only when its triangle A, B, C turns the way the side hint requires.
fn labellings(
    points: &FivePoints,
    labelling: Labelling,
    top_side: JigTopSide,
) -> impl Iterator<Item = (bool, FivePoints)> {
    let given = (false, *points);
    let mirror = (true, mirrored(points));
    let candidates = match labelling {
        Labelling::Known => [Some(given), None],
        Labelling::Unknown => [Some(given), Some(mirror)],
    };
    candidates
        .into_iter()
        .flatten()
        .filter(move |(_, p)| labelling == Labelling::Known || top_side.admits(top_side_of(p)))
}

/// The same five points with B <-> C and B' <-> C' swapped (the mirrored labelling).
pub fn mirrored(points: &FivePoints) -> FivePoints {
    let mut m = *points;
    m.swap(StringId::B.index(), StringId::C.index());
    m.swap(StringId::Bp.index(), StringId::Cp.index());
    m
}

/// The side of the sheet the jig's top lies on, were these labels right. In `{J}` the normal
/// `AB × AC` of the sheet has `x_J`-component `-√3/2·a²` whatever the pose, so the top lies on
/// the `+x_P` side exactly when `A, B, C` turn clockwise in the `(y, z)` sheet.
fn top_side_of(points: &FivePoints) -> JigTopSide {
    let (b, c) = shifted_to_a(points);
    if cross2(&b, &c) < 0.0 {
        JigTopSide::PositiveX
    } else {
        JigTopSide::NegativeX
    }
}

/// Steps 3-5 of geometry.md for one sign combination: `h1` from both faces (Eq. 7), the five
/// points on the ideal prism, and the rigid fit onto the sheet points.
fn hypothesis(
    jig: &Jig,
    labelled: &FivePoints,
    mirrored: bool,
    signs: (i8, i8),
    ab: &FaceMeasure,
    ac: &FaceMeasure,
) -> Option<Hypothesis> {
    let (a, h) = (jig.side_mm, jig.height_mm);
    let (sin1, sin2) = (ab.sin_theta(signs.0), ac.sin_theta(signs.1));
    // Face AB's diagonal falls from the top of A, face AC's rises from its bottom.
    let h1_ab = h - ab.d * ab.cos_theta * (h / a) - ab.d * sin1;
    let h1_ac = ac.d * ac.cos_theta * (h / a) - ac.d * sin2;
    let h1 = 0.5 * (h1_ab + h1_ac);
    let mut heights = [0.0; 5];
    heights[StringId::A.index()] = h1;
    heights[StringId::B.index()] = h1 + ab.l * sin1;
    heights[StringId::C.index()] = h1 + ac.l * sin2;
    heights[StringId::Bp.index()] = h1 + ab.d * sin1;
    heights[StringId::Cp.index()] = h1 + ac.d * sin2;
    let jig_points = prism_points(&heights, a, ab, ac);
    let sensor_points = labelled.map(|p| Point3::new(0.0, p.x, p.y));
    let t_sensor_jig = rigid_fit(&jig_points, &sensor_points)?;
    Some(Hypothesis {
        mirrored,
        signs,
        points: *labelled,
        disagreement: (h1_ab - h1_ac).abs(),
        heights,
        t_sensor_jig,
    })
}

/// The five crossings on the ideal prism in `{J}`; B' and C' keep their measured fraction of the
/// way from A to B and C.
fn prism_points(
    heights: &[f64; 5],
    a: f64,
    ab: &FaceMeasure,
    ac: &FaceMeasure,
) -> [Point3<f64>; 5] {
    let back = 3f64.sqrt() / 2.0 * a;
    let pa = Point3::new(heights[StringId::A.index()], 0.0, 0.0);
    let pb = Point3::new(heights[StringId::B.index()], -a / 2.0, back);
    let pc = Point3::new(heights[StringId::C.index()], a / 2.0, back);
    let mut out = [Point3::origin(); 5];
    out[StringId::A.index()] = pa;
    out[StringId::B.index()] = pb;
    out[StringId::C.index()] = pc;
    out[StringId::Bp.index()] = pa + (pb - pa) * (ab.d / ab.l);
    out[StringId::Cp.index()] = pa + (pc - pa) * (ac.d / ac.l);
    out
}

/// Least-squares rigid transform taking `from` onto `to` (Kabsch). Both sets are planar here,
/// so the smallest singular value is zero and the reflection guard is what picks the proper
/// rotation. `None` only if the SVD fails to converge.
fn rigid_fit(from: &[Point3<f64>; 5], to: &[Point3<f64>; 5]) -> Option<Iso3> {
    let centroid =
        |pts: &[Point3<f64>; 5]| pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 5.0;
    let (c_from, c_to) = (centroid(from), centroid(to));
    let cov: Matrix3<f64> = from
        .iter()
        .zip(to)
        .map(|(f, t)| (f.coords - c_from) * (t.coords - c_to).transpose())
        .sum();
    let svd = cov.try_svd(true, true, f64::EPSILON, 200)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    // Singular values come sorted in descending order; flip the last axis if needed.
    let det = (v_t.transpose() * u.transpose()).determinant();
    let guard = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, det.signum()));
    let r = v_t.transpose() * guard * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = c_to - rotation * c_from;
    Some(Iso3::from_parts(Translation3::from(translation), rotation))
}

/// The seed's choice: of the hypotheses that cross every string on the jig, the one whose two
/// faces agree best. When none of those agrees well enough, the error says why: a hypothesis
/// that agrees but crosses beyond a string's end means the sheet missed the jig; otherwise the
/// points do not fit the jig at all.
fn choose_hypothesis(
    jig: &Jig,
    hypotheses: &[Hypothesis],
    tol: &FivePointTolerances,
) -> Result<usize, FivePointError> {
    let on_jig = |h: &Hypothesis| on_strings(&h.heights, jig.height_mm, tol.string_end_margin_mm);
    let best_on_jig = index_of_best(hypotheses, on_jig);
    if let Some(i) = best_on_jig {
        if hypotheses[i].disagreement <= tol.max_h1_disagreement_mm {
            return Ok(i);
        }
    }
    let best_any = index_of_best(hypotheses, |_| true).unwrap_or(0);
    let h = &hypotheses[best_any];
    if h.disagreement <= tol.max_h1_disagreement_mm {
        let nominal_range = (0.0, jig.height_mm);
        check_on_strings(&h.heights, |_| nominal_range, tol.string_end_margin_mm)?;
    }
    Err(FivePointError::Inconsistent {
        disagreement: best_on_jig.map_or(h.disagreement, |i| hypotheses[i].disagreement),
        max: tol.max_h1_disagreement_mm,
    })
}

/// Among the hypotheses `keep` admits, the one with the smallest disagreement (the first among
/// equals).
fn index_of_best(hypotheses: &[Hypothesis], keep: impl Fn(&Hypothesis) -> bool) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, h) in hypotheses.iter().enumerate() {
        if keep(h) && best.is_none_or(|b| h.disagreement < hypotheses[b].disagreement) {
            best = Some(i);
        }
    }
    best
}

/// The first string whose crossing height lies outside its range by more than the margin.
fn check_on_strings(
    heights: &[f64; 5],
    range: impl Fn(StringId) -> (f64, f64),
    margin_mm: f64,
) -> Result<(), FivePointError> {
    for id in StringId::ALL {
        let (lo, hi) = range(id);
        let height = heights[id.index()];
        if !(height >= lo - margin_mm && height <= hi + margin_mm) {
            return Err(FivePointError::OffString {
                string: id,
                height,
                range: (lo, hi),
            });
        }
    }
    Ok(())
}

fn on_strings(heights: &[f64; 5], h: f64, margin_mm: f64) -> bool {
    check_on_strings(heights, |_| (0.0, h), margin_mm).is_ok()
}

/// The range of `x_J` a (possibly measured) string spans.
fn height_range(jig: &Jig, id: StringId) -> (f64, f64) {
    let s = jig.string(id);
    let (x0, x1) = (s.from_jig.x, s.to_jig.x);
    (x0.min(x1), x0.max(x1))
}

// ---------------------------------------------------------------------------------------------
// Ambiguity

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
fn margin_to_other_poses(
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
fn viable_refinement(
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
fn fit_gap(best: &Refined, other: &Refined) -> f64 {
    let extra = 5.0 * (other.rms * other.rms - best.rms * best.rms);
    extra.signum() * extra.abs().sqrt()
}

/// The largest distance any string end point moves between two poses of the jig, mm.
fn pose_distance(jig: &Jig, t1: &Iso3, t2: &Iso3) -> f64 {
    jig.strings
        .iter()
        .flat_map(|s| [s.from_jig, s.to_jig])
        .map(|p| (t1 * p - t2 * p).norm())
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------------
// Refinement in the sensor's coordinates

/// A refined pose, with its RMS crossing residual over the five strings.
#[derive(Debug, Clone)]
struct Refined {
    t_sensor_jig: Iso3,
    rms: f64,
    /// False when the iteration limit came first (the pose is then the last iterate).
    converged: bool,
}

/// Levenberg-Marquardt on the ten residuals `predicted (y, z) - measured (y, z)`.
///
/// The damping matters near a level view: there one direction of the pose is observable only to
/// second order, and a hypothesis started on the ridge between the two `±θ` minima would make
/// plain Gauss-Newton take huge, useless steps. Far from that the damping falls away and the
/// iteration is Gauss-Newton, quadratically convergent on exact data.
fn refine(jig: &Jig, measured: &FivePoints, start: &Iso3) -> Result<Refined, FivePointError> {
    let mut problem = FitProblem::new(jig, measured);
    if !problem.cost(start).is_finite() {
        return Err(FivePointError::NotConverged { iterations: 0 });
    }
    let settings = LsqSettings {
        damping: Damping::Levenberg,
        initial_lambda: INITIAL_DAMPING,
        min_lambda: MIN_DAMPING,
        max_lambda: f64::INFINITY,
        max_rejections: MAX_DAMPING_RAISES,
        max_iterations: MAX_REFINE_ITERATIONS,
        cost_tolerance: 0.0,
        relative_cost_tolerance: STALLED_COST_REL,
        step_tolerance: CONVERGED_STEP_MM,
    };
    let out = lsq::minimize(&mut problem, *start, &settings)?;
    let converged = match out.stop {
        Stop::Converged | Stop::NoDescent => true,
        Stop::IterationLimit => false,
        Stop::Singular => {
            return Err(FivePointError::NotConverged {
                iterations: out.attempts,
            })
        }
    };
    Ok(refined(out.point, out.normal.cost, converged))
}

fn refined(t_sensor_jig: Iso3, cost: f64, converged: bool) -> Refined {
    Refined {
        t_sensor_jig,
        rms: (cost / 5.0).sqrt(),
        converged,
    }
}

/// The least-squares problem of one profile, over a local perturbation of the pose: a
/// translation `u` and a rotation `w` about a pivot at the measured points (rotating about the
/// sensor origin, 200 mm away, would couple the two badly). Rotations are scaled by the jig
/// height so that all six unknowns are in millimetres.
struct FitProblem<'a> {
    jig: &'a Jig,
    measured: &'a FivePoints,
    pivot: Vector3<f64>,
    scale: f64,
}

impl<'a> FitProblem<'a> {
    fn new(jig: &'a Jig, measured: &'a FivePoints) -> Self {
        let pivot = measured
            .iter()
            .map(|p| Vector3::new(0.0, p.x, p.y))
            .sum::<Vector3<f64>>()
            / 5.0;
        FitProblem {
            jig,
            measured,
            pivot,
            scale: jig.height_mm,
        }
    }

    /// Sum of squared crossing residuals; infinite when a string runs parallel to the sheet.
    fn cost(&self, t: &Iso3) -> f64 {
        StringId::ALL
            .iter()
            .map(|&id| match self.jig.crossing(t, id) {
                Some(c) => (c.yz_sensor - at(self.measured, id)).norm_squared(),
                None => f64::INFINITY,
            })
            .sum()
    }

    /// `Trans(pivot + u) · Rot(w) · Trans(-pivot) · t`: to first order every point moves by
    /// `u + w × (p - pivot)`, the motion [`FitProblem::motions`] describes.
    fn perturbed(&self, t: &Iso3, step: &Vector6<f64>) -> Iso3 {
        let u = Vector3::new(step[0], step[1], step[2]);
        let w = Vector3::new(step[3], step[4], step[5]) / self.scale;
        let rotate = UnitQuaternion::from_scaled_axis(w);
        let about_pivot = Iso3::from_parts(Translation3::from(self.pivot + u), rotate)
            * Iso3::from_parts(Translation3::from(-self.pivot), UnitQuaternion::identity());
        about_pivot * t
    }

    /// The six unknowns' motions as spatial derivatives in `{P}`.
    fn motions(&self) -> [SpatialDerivative; 6] {
        let e = [Vector3::x(), Vector3::y(), Vector3::z()];
        let rotate = |axis: Vector3<f64>| {
            SpatialDerivative::rotation_about(axis, &self.pivot).scaled(1.0 / self.scale)
        };
        [
            SpatialDerivative::translation(e[0]),
            SpatialDerivative::translation(e[1]),
            SpatialDerivative::translation(e[2]),
            rotate(e[0]),
            rotate(e[1]),
            rotate(e[2]),
        ]
    }
}

impl LsqProblem<U6> for FitProblem<'_> {
    type Point = Iso3;
    type Error = FivePointError;

    /// `JᵀJ` and `Jᵀr` of the ten residuals, from the measurement model's derivatives with the
    /// sensor as base frame.
    fn linearize(&mut self, t: &Iso3) -> Result<NormalEquations<U6>, FivePointError> {
        let motions = self.motions();
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        let mut cost = 0.0;
        for id in StringId::ALL {
            // A string parallel to the sheet: the refinement cannot go on from here.
            let model = CrossingModel::new(self.jig, id, &Iso3::identity(), t)
                .ok_or(FivePointError::NotConverged { iterations: 0 })?;
            let residual = model.yz() - at(self.measured, id);
            let mut block = Matrix2x6::zeros();
            for (k, motion) in motions.iter().enumerate() {
                block.set_column(k, &model.d_yz_jig(motion));
            }
            jtj += block.transpose() * block;
            jtr += block.transpose() * residual;
            cost += residual.norm_squared();
        }
        Ok(NormalEquations { jtj, jtr, cost })
    }

    fn trial_cost(&self, t: &Iso3) -> Option<f64> {
        Some(self.cost(t))
    }

    fn apply(&self, t: &Iso3, step: &Vector6<f64>) -> Iso3 {
        self.perturbed(t, step)
    }
}

/// Heights `x_J` and fractions of the crossings of the jig's own strings in pose `t`.
fn crossings_along_strings(jig: &Jig, t: &Iso3) -> Result<([f64; 5], [f64; 5]), FivePointError> {
    let mut heights = [0.0; 5];
    let mut fractions = [0.0; 5];
    for id in StringId::ALL {
        let c = jig
            .crossing(t, id)
            .ok_or(FivePointError::ParallelString { string: id })?;
        let s = jig.string(id);
        heights[id.index()] = s.from_jig.x + c.fraction * (s.to_jig.x - s.from_jig.x);
        fractions[id.index()] = c.fraction;
    }
    Ok((heights, fractions))
}

#[cfg(test)]
mod tests;

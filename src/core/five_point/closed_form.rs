//! The hypotheses: the seed's closed form (geometry.md steps 1-5) for every labelling and sign
//! combination, its rigid fit onto the sheet points, and the seed's choice among them by the
//! faces' agreement on `h1`.

use super::input::{at, cross2, shifted_to_a, NUMERIC_SLACK_REL};
use super::{FivePointError, FivePointTolerances, JigTopSide, Labelling};
use crate::core::jig::{FivePoints, Jig, StringId};
use crate::core::pose::Iso3;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};

/// One labelling and sign combination, carried through the closed form and the rigid fit.
#[derive(Debug, Clone)]
pub(super) struct Hypothesis {
    pub(super) mirrored: bool,
    pub(super) signs: (i8, i8),
    /// The measured points in this hypothesis' labelling.
    pub(super) points: FivePoints,
    pub(super) disagreement: f64,
    /// Closed-form heights `x_J` on the ideal prism, by string index.
    pub(super) heights: [f64; 5],
    pub(super) t_sensor_jig: Iso3,
}

/// What one face (A with B and B', or A with C and C') measures in the sheet.
#[derive(Debug, Clone, Copy)]
pub(super) struct FaceMeasure {
    /// `|end - A|`.
    pub(super) l: f64,
    /// Distance of the diagonal's point from A, along the line A-end.
    pub(super) d: f64,
    /// `cos θ` and `|sin θ|` of the face's elevation angle.
    pub(super) cos_theta: f64,
    pub(super) sin_theta_abs: f64,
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
pub(super) fn all_hypotheses(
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
pub(super) fn labellings(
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
pub(super) fn top_side_of(points: &FivePoints) -> JigTopSide {
    let (b, c) = shifted_to_a(points);
    if cross2(&b, &c) < 0.0 {
        JigTopSide::PositiveX
    } else {
        JigTopSide::NegativeX
    }
}

/// Steps 3-5 of geometry.md for one sign combination: `h1` from both faces (Eq. 7), the five
/// points on the ideal prism, and the rigid fit onto the sheet points.
pub(super) fn hypothesis(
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
pub(super) fn prism_points(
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
pub(super) fn rigid_fit(from: &[Point3<f64>; 5], to: &[Point3<f64>; 5]) -> Option<Iso3> {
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
pub(super) fn choose_hypothesis(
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
pub(super) fn index_of_best(
    hypotheses: &[Hypothesis],
    keep: impl Fn(&Hypothesis) -> bool,
) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, h) in hypotheses.iter().enumerate() {
        if keep(h) && best.is_none_or(|b| h.disagreement < hypotheses[b].disagreement) {
            best = Some(i);
        }
    }
    best
}

/// The first string whose crossing height lies outside its range by more than the margin.
pub(super) fn check_on_strings(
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

pub(super) fn on_strings(heights: &[f64; 5], h: f64, margin_mm: f64) -> bool {
    check_on_strings(heights, |_| (0.0, h), margin_mm).is_ok()
}

/// The range of `x_J` a (possibly measured) string spans.
pub(super) fn height_range(jig: &Jig, id: StringId) -> (f64, f64) {
    let s = jig.string(id);
    let (x0, x1) = (s.from_jig.x, s.to_jig.x);
    (x0.min(x1), x0.max(x1))
}

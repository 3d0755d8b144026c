//! Tests of the pose from five points: the shared views and jigs, and exact recovery on
//! noise-free views of an ideal and of a measured jig (here); every rejection
//! (`rejections.rs`), behaviour under noise (`noise.rs`), arbitrary input (`arbitrary.rs`).

use super::ambiguity::pose_distance;
use super::closed_form::top_side_of;
use super::*;
use crate::core::jig::JigString;
use crate::core::pose::Pose6;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

mod arbitrary;
mod noise;
mod rejections;

const SIDE: f64 = 60.0;
const HEIGHT: f64 = 80.0;

fn ideal_jig() -> Jig {
    Jig::ideal(SIDE, HEIGHT).unwrap()
}

/// The ideal jig with every string end moved by up to ±0.1 mm per axis (a jig made to 0.1 mm).
fn measured_jig(rng: &mut StdRng) -> Jig {
    let ideal = ideal_jig();
    let mut wiggle = |p: Point3<f64>| {
        p + Vector3::new(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
        )
    };
    let strings = ideal.strings.map(|s| JigString {
        from_jig: wiggle(s.from_jig),
        to_jig: wiggle(s.to_jig),
    });
    Jig::measured(SIDE, HEIGHT, strings).unwrap()
}

/// A random view of the jig in front of the sensor: A crossed between 10% and 90% of its
/// height, 150-300 mm deep, up to 30° of tilt about `y_P` and `z_P` and 8° about `x_P`, kept
/// only when the sheet crosses every string inside it.
fn random_view(rng: &mut StdRng, jig: &Jig) -> Iso3 {
    loop {
        let deg = |rng: &mut StdRng, max: f64| rng.random_range(-max..max).to_radians();
        let (rx, ry, rz) = (deg(rng, 8.0), deg(rng, 30.0), deg(rng, 30.0));
        let rotation = UnitQuaternion::from_euler_angles(rx, ry, rz);
        let fraction_on_a = rng.random_range(0.1..0.9);
        let on_sheet = Vector3::new(
            0.0,
            rng.random_range(-20.0..20.0),
            rng.random_range(150.0..300.0),
        );
        let origin = on_sheet - rotation * Vector3::new(fraction_on_a * HEIGHT, 0.0, 0.0);
        let t_sensor_jig = Iso3::from_parts(Translation3::from(origin), rotation);
        if let Ok(c) = jig.crossings(&t_sensor_jig) {
            if c.iter().all(|c| (0.0..=1.0).contains(&c.fraction)) {
                return t_sensor_jig;
            }
        }
    }
}

fn points_of(jig: &Jig, t_sensor_jig: &Iso3) -> FivePoints {
    jig.crossings(t_sensor_jig).unwrap().map(|c| c.yz_sensor)
}

/// The seed's first placement as seen by the sensor (a typical, well-conditioned view).
fn placement_a_view() -> Iso3 {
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

fn gaussian(rng: &mut StdRng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// For an ideal jig, the h1 disagreements of the three wrong sign hypotheses, from the true
/// crossing heights (derived by hand from Eq. 7): flipping θ1 alone gives `2·t1·|Δ1|`, θ2 alone
/// `2·t2·|Δ2|`, both `2·|t1·Δ1 - t2·Δ2|`, with `Δ = h_B - h_A` (or `h_C - h_A`) and `t` the
/// fraction of the way from A to B (C) at which B' (C') lies.
fn wrong_sign_disagreements(heights: &[f64; 5]) -> [f64; 3] {
    let h1 = heights[StringId::A.index()];
    let d1 = heights[StringId::B.index()] - h1;
    let d2 = heights[StringId::C.index()] - h1;
    let t1 = (HEIGHT - h1) / (HEIGHT + d1);
    let t2 = h1 / (HEIGHT - d2);
    [
        2.0 * t1 * d1.abs(),
        2.0 * t2 * d2.abs(),
        2.0 * (t1 * d1 - t2 * d2).abs(),
    ]
}

fn true_heights(jig: &Jig, t: &Iso3) -> [f64; 5] {
    crossings_along_strings(jig, t).unwrap().0
}

/// How one batch of random views went: how many were recovered, and which rejections came.
#[derive(Debug, Default)]
struct Tally {
    recovered: usize,
    rejected: std::collections::BTreeMap<&'static str, usize>,
    worst_error_mm: f64,
}

impl Tally {
    fn rejections(&self) -> usize {
        self.rejected.values().sum()
    }
}

fn variant_name(e: &FivePointError) -> &'static str {
    match e {
        FivePointError::Ambiguous { .. } => "Ambiguous",
        FivePointError::AmbiguousFit { .. } => "AmbiguousFit",
        FivePointError::OffString { .. } => "OffString",
        FivePointError::Inconsistent { .. } => "Inconsistent",
        _ => "other",
    }
}

/// Runs `views` random views through the estimator and checks every answer: an accepted pose
/// must match the truth (and its heights and fractions the true crossings); a rejection must be
/// one that `explains` accounts for from the true pose.
fn run_views(
    jig: &Jig,
    views: usize,
    seed: u64,
    labelling: Labelling,
    feed_mirrored: bool,
    tol: &FivePointTolerances,
    explains: impl Fn(&Iso3, &FivePointError) -> bool,
) -> Tally {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut tally = Tally::default();
    for _ in 0..views {
        let truth = random_view(&mut rng, jig);
        let points = points_of(jig, &truth);
        let input = if feed_mirrored {
            mirrored(&points)
        } else {
            points
        };
        match jig_pose_from_five_points(jig, &input, labelling, tol) {
            Ok(est) => {
                let err = pose_distance(jig, &est.t_sensor_jig, &truth);
                assert!(err < 1e-9, "pose off by {err} mm for {truth:?}");
                assert_eq!(est.mirrored, feed_mirrored);
                let crossings = jig.crossings(&truth).unwrap();
                let heights = true_heights(jig, &truth);
                for id in StringId::ALL {
                    let i = id.index();
                    assert!((est.fractions[i] - crossings[i].fraction).abs() < 1e-9);
                    assert!((est.heights_mm[i] - heights[i]).abs() < 1e-9);
                }
                assert!(est.fit_rms_mm < 1e-9 && est.h1_disagreement_mm.is_finite());
                assert!(est.margin_mm >= tol.min_margin_mm);
                tally.recovered += 1;
                tally.worst_error_mm = tally.worst_error_mm.max(err);
            }
            Err(e) => {
                assert!(explains(&truth, &e), "view {truth:?} rejected: {e}");
                *tally.rejected.entry(variant_name(&e)).or_default() += 1;
            }
        }
    }
    tally
}

/// The least disagreement a wrong sign combination of the ideal prism reaches at this view.
fn closest_wrong_sign(jig: &Jig, t: &Iso3) -> f64 {
    let wrong = wrong_sign_disagreements(&true_heights(jig, t));
    wrong.into_iter().fold(f64::INFINITY, f64::min)
}

/// Tolerances for noise-free data: no allowance for sensor noise in the fit comparison.
fn noise_free_tolerances() -> FivePointTolerances {
    FivePointTolerances {
        min_fit_gap_mm: 0.0,
        ..Default::default()
    }
}

#[test]
fn noise_free_views_of_an_ideal_jig_give_the_true_pose() {
    let jig = ideal_jig();
    let tol = noise_free_tolerances();
    // The only rejection allowed: a wrong sign combination that genuinely fits about as well,
    // as the closed form of the true heights confirms.
    let explains = |t: &Iso3, e: &FivePointError| {
        matches!(e, FivePointError::Ambiguous { best, second } if second - best < tol.min_margin_mm)
            && closest_wrong_sign(&jig, t) < tol.min_margin_mm
    };
    let views = 2500;
    for (labelling, feed_mirrored) in [
        (Labelling::Known, false),
        (Labelling::Unknown, false),
        (Labelling::Unknown, true),
    ] {
        let tally = run_views(&jig, views, 11, labelling, feed_mirrored, &tol, explains);
        eprintln!("ideal jig, {labelling:?}, mirrored input {feed_mirrored}: {tally:?}");
        assert!(tally.recovered >= 2000, "{tally:?}");
        // Ambiguity is confined to views near the loci where a wrong sign fits exactly.
        assert!(tally.rejections() * 20 < views, "{tally:?}");
    }
}

#[test]
fn noise_free_views_with_the_default_noise_allowance() {
    // With the default allowance for sensor noise, wrong poses that fit within it count as
    // competitors too: a few more views are rejected, and every one as ambiguous.
    let jig = ideal_jig();
    let tol = FivePointTolerances::default();
    let explains = |_: &Iso3, e: &FivePointError| match e {
        FivePointError::Ambiguous { best, second } => second - best < tol.min_margin_mm,
        FivePointError::AmbiguousFit {
            best_rms,
            other_rms,
            ..
        } => 5f64.sqrt() * other_rms < tol.min_fit_gap_mm && *best_rms < 1e-9,
        _ => false,
    };
    let views = 2500;
    let tally = run_views(&jig, views, 11, Labelling::Known, false, &tol, explains);
    eprintln!("ideal jig, default tolerances: {tally:?}");
    assert!(tally.recovered >= 2000, "{tally:?}");
    assert!(tally.rejections() * 10 < views, "{tally:?}");
}

#[test]
fn without_a_margin_every_noise_free_view_is_recovered() {
    // With no margin demanded nothing is ambiguous, and the exact hypothesis must always win.
    let jig = ideal_jig();
    let tol = FivePointTolerances {
        min_margin_mm: 0.0,
        ..noise_free_tolerances()
    };
    let tally = run_views(&jig, 2000, 12, Labelling::Known, false, &tol, |_, _| false);
    assert_eq!(tally.recovered, 2000, "{tally:?}");
}

#[test]
fn noise_free_views_of_a_measured_jig_give_the_true_pose_after_refinement() {
    let mut rng = StdRng::seed_from_u64(21);
    let jig = measured_jig(&mut rng);
    // The closed form knows only the ideal prism: near-level faces of a measured jig can fall a
    // little short of the side (kept here, to show the refinement copes).
    // Its h1 disagreement carries the jig's deviation from the prism too, amplified near a level
    // face: up to ~3.5 mm for this jig.
    let tol = FivePointTolerances {
        max_length_shortfall_mm: 0.5,
        max_h1_disagreement_mm: 5.0,
        ..noise_free_tolerances()
    };
    // On the ideal prism the closed form is off by up to a few millimetres near a level face or
    // an end, so a rejection is explained when a wrong sign of the ideal prism comes within the
    // refinement window (plus a millimetre for the jig's deviation), or a crossing lies within a
    // few millimetres of a string end.
    let explains = |t: &Iso3, e: &FivePointError| match e {
        FivePointError::Ambiguous { .. } | FivePointError::AmbiguousFit { .. } => {
            closest_wrong_sign(&jig, t) < tol.refine_competitors_within_mm + 1.0
        }
        FivePointError::OffString { string, .. } => {
            let h = true_heights(&jig, t)[string.index()];
            h.min(HEIGHT - h) < 3.0
        }
        _ => false,
    };
    let views = 2500;
    for (labelling, feed_mirrored) in [(Labelling::Known, false), (Labelling::Unknown, true)] {
        let tally = run_views(&jig, views, 22, labelling, feed_mirrored, &tol, explains);
        eprintln!("measured jig, {labelling:?}, mirrored input {feed_mirrored}: {tally:?}");
        assert!(tally.recovered >= 2000, "{tally:?}");
        assert!(tally.rejections() * 20 < views, "{tally:?}");
    }
}

#[test]
fn the_closed_form_alone_is_not_exact_for_a_measured_jig() {
    // Shows the refinement is doing the work in the test above.
    let mut rng = StdRng::seed_from_u64(23);
    let jig = measured_jig(&mut rng);
    let truth = placement_a_view();
    let points = points_of(&jig, &truth);
    let tol = FivePointTolerances::default();
    let hypotheses = all_hypotheses(&jig, &points, Labelling::Known, &tol).unwrap();
    let best = &hypotheses[choose_hypothesis(&jig, &hypotheses, &tol).unwrap()];
    let closed_form_error = pose_distance(&jig, &best.t_sensor_jig, &truth);
    assert!(closed_form_error > 1e-3, "{closed_form_error}");
    let est = jig_pose_from_five_points(&jig, &points, Labelling::Known, &tol).unwrap();
    assert!(pose_distance(&jig, &est.t_sensor_jig, &truth) < 1e-9);
}

#[test]
fn an_upside_down_view_needs_the_other_side_hint() {
    // The sensor rolled half a turn about its depth axis: the jig's top is now at x_P < 0.
    let jig = ideal_jig();
    let roll = Iso3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI),
    );
    let truth = roll * placement_a_view();
    let points = points_of(&jig, &truth);
    assert_eq!(top_side_of(&points), JigTopSide::NegativeX);
    let known = jig_pose_from_five_points(&jig, &points, Labelling::Known, &Default::default());
    assert!(pose_distance(&jig, &known.unwrap().t_sensor_jig, &truth) < 1e-9);
    let hint = FivePointTolerances {
        unknown_labelling_top_side: JigTopSide::NegativeX,
        ..Default::default()
    };
    let unknown = jig_pose_from_five_points(&jig, &points, Labelling::Unknown, &hint).unwrap();
    assert!(!unknown.mirrored);
    assert!(pose_distance(&jig, &unknown.t_sensor_jig, &truth) < 1e-9);
    // With the default (upright) hint the same points read as the jig's twin on its head.
    let wrong =
        jig_pose_from_five_points(&jig, &points, Labelling::Unknown, &Default::default()).unwrap();
    assert!(wrong.mirrored);
    assert!(pose_distance(&jig, &wrong.t_sensor_jig, &truth) > 10.0);
}

fn placement_a_points() -> FivePoints {
    points_of(&ideal_jig(), &placement_a_view())
}

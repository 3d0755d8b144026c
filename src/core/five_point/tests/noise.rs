//! The pose from five points under sensor noise: quality figures, near twins, no wrong
//! hypothesis accepted.

use super::*;

/// The exact points of a view plus Gaussian noise of `sigma_mm` per coordinate.
fn noisy(exact: &FivePoints, sigma_mm: f64, rng: &mut StdRng) -> FivePoints {
    exact.map(|p| p + Vector2::new(gaussian(rng), gaussian(rng)) * sigma_mm)
}

#[test]
fn quality_figures_behave_under_sensor_noise() {
    // A well-conditioned view: both faces clearly tilted.
    let sigma = 0.05;
    let jig = ideal_jig();
    let truth = Pose6 {
        x: -40.0,
        y: 0.0,
        z: 200.0,
        rx: 3.0,
        ry: 20.0,
        rz: -12.0,
    }
    .to_isometry();
    let exact = points_of(&jig, &truth);
    let tol = FivePointTolerances::default();
    let mut rng = StdRng::seed_from_u64(31);
    let draws = 1000;
    let mut stats = NoiseStats::default();
    for _ in 0..draws {
        let points = noisy(&exact, sigma, &mut rng);
        let est = jig_pose_from_five_points(&jig, &points, Labelling::Known, &tol).unwrap();
        stats.add(&est, pose_distance(&jig, &est.t_sensor_jig, &truth));
    }
    eprintln!("noise {sigma} mm: {stats:?}");
    let n = draws as f64;
    // Ten residuals, six unknowns: a least-squares fit leaves E[rms²] = σ²·(10 - 6)/5.
    let expected_rms2 = sigma * sigma * 4.0 / 5.0;
    let mean_rms2 = stats.sum_rms2 / n;
    assert!(
        (mean_rms2 / expected_rms2 - 1.0).abs() < 0.1,
        "{mean_rms2} vs {expected_rms2}"
    );
    // The faces agree to a few noise levels, the wrong hypotheses stay far away.
    assert!(stats.sum_disagreement / n < 4.0 * sigma, "{stats:?}");
    assert!(
        stats.worst_disagreement < 0.5 * tol.max_h1_disagreement_mm,
        "{stats:?}"
    );
    assert!(stats.least_margin > 5.0 * tol.min_margin_mm, "{stats:?}");
    // The pose itself: noise times the lever of the jig over its 60 mm base, no more.
    assert!((stats.sum_err2 / n).sqrt() < 10.0 * sigma, "{stats:?}");
}

#[derive(Debug)]
struct NoiseStats {
    sum_rms2: f64,
    sum_err2: f64,
    sum_disagreement: f64,
    worst_disagreement: f64,
    least_margin: f64,
}

impl Default for NoiseStats {
    fn default() -> Self {
        NoiseStats {
            sum_rms2: 0.0,
            sum_err2: 0.0,
            sum_disagreement: 0.0,
            worst_disagreement: 0.0,
            least_margin: f64::INFINITY,
        }
    }
}

impl NoiseStats {
    fn add(&mut self, est: &JigPoseEstimate, err_mm: f64) {
        self.sum_rms2 += est.fit_rms_mm.powi(2);
        self.sum_err2 += err_mm * err_mm;
        self.sum_disagreement += est.h1_disagreement_mm;
        self.worst_disagreement = self.worst_disagreement.max(est.h1_disagreement_mm);
        self.least_margin = self.least_margin.min(est.margin_mm);
    }
}

#[test]
fn a_view_with_a_near_twin_is_rejected_rather_than_answered_with_the_twin() {
    // Pure tilt about y_P crossing A near mid-height: the hypothesis with both signs flipped
    // (a pose ~15 mm away) fits the points almost exactly, so under noise the two cannot be
    // told apart reliably. Whatever is accepted must be the truth, never the twin.
    let sigma = 0.05;
    let jig = ideal_jig();
    let truth = Pose6 {
        x: -40.0,
        y: 0.0,
        z: 200.0,
        rx: 5.0,
        ry: 8.0,
        rz: 0.0,
    }
    .to_isometry();
    let exact = points_of(&jig, &truth);
    let tol = FivePointTolerances::default();
    let twin_distance = all_hypotheses(&jig, &exact, Labelling::Known, &tol)
        .unwrap()
        .iter()
        .map(|h| {
            let r = refine(&jig, &h.points, &h.t_sensor_jig).unwrap();
            assert!(r.rms < 0.05, "the twin fits to {} mm", r.rms);
            pose_distance(&jig, &r.t_sensor_jig, &truth)
        })
        .fold(0.0, f64::max);
    assert!(twin_distance > 10.0, "{twin_distance}");
    let mut rng = StdRng::seed_from_u64(33);
    for _ in 0..300 {
        let points = noisy(&exact, sigma, &mut rng);
        match jig_pose_from_five_points(&jig, &points, Labelling::Known, &tol) {
            Ok(est) => {
                let err = pose_distance(&jig, &est.t_sensor_jig, &truth);
                assert!(err < 0.2 * twin_distance, "answered {err} mm off");
            }
            Err(FivePointError::Ambiguous { .. } | FivePointError::AmbiguousFit { .. }) => {}
            Err(e) => panic!("{e}"),
        }
    }
}

#[test]
fn under_noise_an_accepted_pose_is_never_a_wrong_hypothesis() {
    // Random views with 0.05 mm of noise. An answer may be off by the noise (more in poorly
    // conditioned views), but it must be the hypothesis nearest the truth: had a wrong sign or
    // labelling won, another hypothesis' refined pose would lie much closer to the truth.
    let sigma = 0.05;
    let jig = ideal_jig();
    let tol = FivePointTolerances::default();
    let mut rng = StdRng::seed_from_u64(41);
    let views = 1500;
    let mut accepted = 0;
    for _ in 0..views {
        let truth = random_view(&mut rng, &jig);
        let points = noisy(&points_of(&jig, &truth), sigma, &mut rng);
        let Ok(est) = jig_pose_from_five_points(&jig, &points, Labelling::Unknown, &tol) else {
            continue;
        };
        accepted += 1;
        let err = pose_distance(&jig, &est.t_sensor_jig, &truth);
        let any_labelling = FivePointTolerances {
            unknown_labelling_top_side: JigTopSide::Either,
            max_length_shortfall_mm: 1.0,
            ..tol.clone()
        };
        let nearest = all_hypotheses(&jig, &points, Labelling::Unknown, &any_labelling)
            .unwrap()
            .iter()
            .filter_map(|h| refine(&jig, &h.points, &h.t_sensor_jig).ok())
            .map(|r| pose_distance(&jig, &r.t_sensor_jig, &truth))
            .fold(f64::INFINITY, f64::min);
        assert!(
            err <= nearest + 0.5,
            "answer {err} mm off, a hypothesis {nearest} mm off"
        );
    }
    assert!(
        accepted * 10 > views * 8,
        "only {accepted} of {views} accepted"
    );
}

//! The pose from five points on the simulated cell: the seed's campaign measured the way the
//! daemon measures it (unknown labelling, the nominal jig, 0.05 mm of sensor noise, a jig made
//! to a few hundredths of a millimetre).

use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::five_point::{
    jig_pose_from_five_points, FivePointError, FivePointTolerances, Labelling,
};
use scpcal::core::pose::Iso3;
use scpcal::core::sim::SimCell;

/// How a batch of simulated profiles went.
#[derive(Debug, Default)]
struct Outcome {
    accepted: usize,
    too_short: usize,
    ambiguous: usize,
    sum_err2: f64,
    worst_err_mm: f64,
}

/// The largest distance any string end of the true jig lies from where `estimate` puts it.
fn pose_error(cell: &SimCell, estimate: &Iso3, truth: &Iso3) -> f64 {
    cell.truth
        .jig
        .strings
        .iter()
        .flat_map(|s| [s.from_jig, s.to_jig])
        .map(|p| (estimate * p - truth * p).norm())
        .fold(0.0, f64::max)
}

/// 300 wrist poses around each taught pose, one noisy profile each.
fn run(cell: &SimCell, tol: &FivePointTolerances) -> Outcome {
    let mut rng = StdRng::seed_from_u64(5);
    let mut out = Outcome::default();
    for p in 0..cell.truth.placements.len() {
        for q in cell.poses_around(p, 300, &mut rng).unwrap() {
            let points = cell.measure(p, &q, &mut rng).unwrap();
            let t_base_sensor = cell.t_base_sensor_true(&q).unwrap();
            let truth = t_base_sensor.inverse() * cell.truth.placements[p].t_base_jig;
            match jig_pose_from_five_points(&cell.jig_nominal, &points, Labelling::Unknown, tol) {
                Ok(est) => {
                    // The simulator labels its points, and sees the jig upright.
                    assert!(!est.mirrored);
                    let err = pose_error(cell, &est.t_sensor_jig, &truth);
                    out.accepted += 1;
                    out.sum_err2 += err * err;
                    out.worst_err_mm = out.worst_err_mm.max(err);
                }
                Err(FivePointError::TooShort { .. }) => out.too_short += 1,
                Err(FivePointError::Ambiguous { .. } | FivePointError::AmbiguousFit { .. }) => {
                    out.ambiguous += 1
                }
                Err(e) => panic!("placement {p}, joints {q:?}: {e}"),
            }
        }
    }
    out
}

#[test]
fn the_seed_campaign_gives_jig_poses_within_a_millimetre() {
    let cell = scpcal::core::testkit::standard_cell();
    let total = 3 * 300;
    for (shortfall, min_accepted) in [(0.0, 0.65), (0.3, 0.85)] {
        let tol = FivePointTolerances {
            max_length_shortfall_mm: shortfall,
            ..Default::default()
        };
        let out = run(&cell, &tol);
        eprintln!("max_length_shortfall_mm {shortfall}: {out:?}");
        assert!(
            out.accepted as f64 >= min_accepted * total as f64,
            "{out:?}"
        );
        // A wrong sign or labelling would put the jig 10 mm or more off; noise alone does not.
        let rms = (out.sum_err2 / out.accepted as f64).sqrt();
        assert!(rms < 1.0 && out.worst_err_mm < 5.0, "{out:?}");
        if shortfall == 0.0 {
            // Near-level faces: noise and jig error push |AB| below the side.
            assert!(out.too_short > 0, "{out:?}");
        } else {
            assert_eq!(out.too_short, 0, "{out:?}");
        }
    }
}

//! Leave-one-placement-out and the outlier report of the ML estimator.

use nalgebra::Vector2;
use scpcal::core::identify::ml::{solve, MlOptions};
use scpcal::core::identify::validation::leave_one_placement_out;
use scpcal::core::testkit;

#[test]
fn each_placement_is_predicted_to_the_noise_level() {
    let cell = testkit::standard_cell();
    let data = cell.seeded_dataset().unwrap();
    let opts = MlOptions::default();
    let full = solve(&data, &opts).unwrap();
    let lopo = leave_one_placement_out(&data, &opts, &full);
    assert_eq!(lopo.len(), 3);
    for p in &lopo {
        assert!(p.error.is_none(), "{p:?}");
        assert_eq!(p.samples, 7);
        // Sensor noise is 0.05 mm per coordinate; the SCP from two placements adds a little.
        assert!(p.rms_mm > 0.02 && p.rms_mm < 0.12, "{p:?}");
        // The SCP from two placements stays within a millimetre of the full estimate.
        let shift = p.sensor_shift;
        assert!(
            (shift.x.powi(2) + shift.y.powi(2) + shift.z.powi(2)).sqrt() < 1.5,
            "{p:?}"
        );
    }
}

#[test]
fn a_placement_whose_jig_moved_stands_out() {
    let cell = testkit::standard_cell();
    let mut data = cell.seeded_dataset().unwrap();
    // Placement B's jig was knocked half-way: its last four profiles are 0.4 mm off.
    for s in data.samples.iter_mut().filter(|s| s.placement == 1).skip(3) {
        for p in s.points.iter_mut() {
            *p += Vector2::new(0.4, -0.3);
        }
    }
    let opts = MlOptions::default();
    let full = solve(&data, &opts).unwrap();
    let lopo = leave_one_placement_out(&data, &opts, &full);
    let b = lopo.iter().find(|p| p.placement == "B").unwrap();
    for other in lopo.iter().filter(|p| p.placement != "B") {
        assert!(b.rms_mm > 2.0 * other.rms_mm, "{b:?} vs {other:?}");
    }
    // And the per-sample test names samples of B, none of the others.
    assert!(!full.outliers.is_empty());
    assert!(
        full.outliers.iter().all(|o| o.placement == 1),
        "{:?}",
        full.outliers
    );
}

#[test]
fn a_single_placement_has_nothing_to_leave_out() {
    let cell = testkit::standard_cell();
    let mut data = cell.seeded_dataset().unwrap();
    data.samples.retain(|s| s.placement == 0);
    let opts = MlOptions::default();
    let full = solve(&data, &opts).unwrap();
    assert!(leave_one_placement_out(&data, &opts, &full).is_empty());
}

//! The ML estimator's self-check: on many seeded simulated cells the true SCP lies inside the
//! reported intervals as often as the intervals claim.
//!
//! The default cell has a systematic jig manufacturing error that the noise model does not
//! describe; a covariance cannot cover an error it is not told about. The main check therefore
//! sets it to 0; the second one keeps it and estimates the jig's string geometry instead.

use scpcal::core::identify::ml::{solve, MlOptions};
use scpcal::core::sim::{SimCell, SimConfig};

struct Coverage {
    components: usize,
    within_1: usize,
    within_3: usize,
    mean_error_mm: f64,
}

fn coverage(seeds: std::ops::Range<u64>, base: &SimConfig, opts: &MlOptions) -> Coverage {
    let mut c = Coverage {
        components: 0,
        within_1: 0,
        within_3: 0,
        mean_error_mm: 0.0,
    };
    let n = seeds.end - seeds.start;
    for seed in seeds {
        let config = SimConfig {
            seed,
            ..base.clone()
        };
        let cell = SimCell::new(&config).unwrap();
        let data = cell.seeded_dataset().unwrap();
        let sol = solve(&data, opts).unwrap();
        let truth = cell.truth.t_flange_sensor.0;
        for (i, std) in sol.sensor_std().iter().enumerate() {
            let std = std.expect("every SCP component is identifiable on the seed's campaign");
            let e = (sol.state.t_flange_sensor.0[i] - truth[i]).abs();
            c.components += 1;
            c.within_1 += usize::from(e <= std);
            c.within_3 += usize::from(e <= 3.0 * std);
        }
        c.mean_error_mm += (sol.state.t_flange_sensor.translation()
            - cell.truth.t_flange_sensor.translation())
        .norm()
            / n as f64;
    }
    c
}

#[test]
fn true_scp_is_inside_the_reported_intervals_as_often_as_claimed() {
    let base = SimConfig {
        jig_manufacturing_sigma_mm: 0.0,
        ..SimConfig::default()
    };
    let c = coverage(0..100, &base, &MlOptions::default());
    let f1 = c.within_1 as f64 / c.components as f64;
    let f3 = c.within_3 as f64 / c.components as f64;
    println!(
        "coverage over {} components: 1 sigma {f1:.3} (expect 0.683), 3 sigma {f3:.3} (expect \
         0.997), mean origin error {:.3} mm",
        c.components, c.mean_error_mm
    );
    assert!(f3 >= 0.95, "3-sigma coverage {f3}");
    // Not absurdly wide either: about two thirds inside one sigma.
    assert!((0.55..=0.80).contains(&f1), "1-sigma coverage {f1}");
}

#[test]
fn with_a_jig_error_estimating_the_jig_geometry_keeps_the_intervals_honest() {
    let opts = MlOptions {
        estimate_jig_geometry: true,
        ..MlOptions::default()
    };
    let c = coverage(1000..1040, &SimConfig::default(), &opts);
    let f1 = c.within_1 as f64 / c.components as f64;
    let f3 = c.within_3 as f64 / c.components as f64;
    println!("with jig error, geometry estimated: 1 sigma {f1:.3}, 3 sigma {f3:.3}, mean origin error {:.3} mm", c.mean_error_mm);
    assert!(f3 >= 0.93, "3-sigma coverage {f3}");
    assert!((0.5..=0.85).contains(&f1), "1-sigma coverage {f1}");
}

/// What the same check shows when the jig error is present but not modelled: printed for
/// the record, asserted only loosely (the intervals are then too narrow by design).
#[test]
fn unmodelled_jig_error_is_visible_in_the_variance_factor() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let data = cell.seeded_dataset().unwrap();
    let plain = solve(&data, &MlOptions::default()).unwrap();
    let with_geometry = solve(
        &data,
        &MlOptions {
            estimate_jig_geometry: true,
            ..MlOptions::default()
        },
    )
    .unwrap();
    println!(
        "variance factor: jig nominal {:.3}, jig geometry estimated {:.3}",
        plain.variance_factor, with_geometry.variance_factor
    );
    assert!(with_geometry.variance_factor < plain.variance_factor);
}

//! Tests of `core/sim.rs`.

use super::*;

#[test]
fn default_cell_gives_the_seed_campaign() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let data = cell.seeded_dataset().unwrap();
    assert_eq!(data.placements, vec!["A", "B", "C"]);
    assert_eq!(data.samples.len(), 21);
    assert_eq!(data.samples[0].id, "A-01");
    // Only the wrist moves within a placement.
    for s in &data.samples {
        let taught = &cell.truth.placements[s.placement].taught_joints_rad;
        for (reading, taught) in s.joints_rad.iter().zip(taught).take(3) {
            assert!((reading - taught).abs() < 1e-3);
        }
    }
    // The same seed gives the same data.
    assert_eq!(cell.seeded_dataset().unwrap(), data);
}

#[test]
fn noise_free_measurement_is_the_truth() {
    let config = SimConfig {
        sensor_sigma_mm: 0.0,
        joint_sigma_deg: 0.0,
        ..SimConfig::default()
    };
    let cell = SimCell::new(&config).unwrap();
    let data = cell.seeded_dataset().unwrap();
    for s in &data.samples {
        let t_base_sensor = cell.t_base_sensor_true(&s.joints_rad).unwrap();
        let t_base_jig = cell.truth.placements[s.placement].t_base_jig;
        let c = predict_all(&cell.truth.jig, &t_base_sensor, &t_base_jig).unwrap();
        for id in StringId::ALL {
            assert!((c[id.index()].yz_sensor - s.points[id.index()]).norm() < 1e-9);
        }
    }
}

#[test]
fn gaussian_has_unit_variance() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let n = 20000;
    let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    assert!(mean.abs() < 0.03, "{mean}");
    assert!((var - 1.0).abs() < 0.05, "{var}");
}

#[test]
fn bad_configs_are_named() {
    let mut c = SimConfig::default();
    c.robot_errors.pop();
    assert!(matches!(SimCell::new(&c), Err(SimError::ErrorCount { .. })));
    let mut c = SimConfig::default();
    c.placements[1].t_sensor_jig_at_taught.z = 1000.0;
    assert!(matches!(
        SimCell::new(&c),
        Err(SimError::TaughtNotVisible { .. })
    ));
    let c = SimConfig {
        sensor_sigma_mm: f64::NAN,
        ..SimConfig::default()
    };
    assert!(matches!(SimCell::new(&c), Err(SimError::BadNoise)));
}

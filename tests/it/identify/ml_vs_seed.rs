//! The ML estimator against the seed's, on the seed's scenario (`SimConfig::default()`: three
//! placements x seven wrist-only poses, 0.05 mm sensor noise, jig manufacturing error).
//!
//! The seed estimator gets what the seed paper computes: each sample's jig pose from Section 3
//! (closed form and rigid fit, `JigPoseEstimate::t_sensor_jig_seed`), whose Eq. 7 amplifies the
//! sensor noise into the pose. The ML fit works on the raw points. Measured (SCP origin error,
//! `cargo test --release --test it ml_vs_seed -- --nocapture`): default scenario ML 0.52 mm vs
//! seed 11.6 mm (22x); mean over 20 cells (seeds 100..120) ML 0.36 mm vs seed 4.35 mm (12x).
//! The ML error is at its Cramér-Rao level (its reported std covers the truth as often as
//! claimed: `ml_coverage`).

use scpcal::core::data::CalibrationData;
use scpcal::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use scpcal::core::identify::ml::{solve, MlOptions};
use scpcal::core::identify::seed::{identify, SeedOptions};
use scpcal::core::identify::ParamId;
use scpcal::core::pose::{Iso3, PoseParams};
use scpcal::core::sim::{SimCell, SimConfig};

/// The samples with a five-point pose (what both estimators get), and those poses.
fn usable(data: &CalibrationData) -> (CalibrationData, Vec<Iso3>) {
    let mut used = data.clone();
    used.samples.clear();
    let mut poses = Vec::new();
    for s in &data.samples {
        if let Ok(e) = jig_pose_from_five_points(
            &data.jig,
            &s.points,
            Labelling::Known,
            &FivePointTolerances::default(),
        ) {
            used.samples.push(s.clone());
            poses.push(e.t_sensor_jig_seed);
        }
    }
    (used, poses)
}

fn origin_error(estimate: &PoseParams, truth: &PoseParams) -> f64 {
    (estimate.translation() - truth.translation()).norm()
}

/// SCP origin errors (ML, seed) on the cell of `config`. Each estimator gets what it can use
/// of the same dataset: the seed's differencing needs a five-point pose per sample, so it gets
/// the samples `core::five_point` accepts; the ML fit works on the raw points of all samples.
fn errors(config: &SimConfig) -> (f64, f64) {
    let cell = SimCell::new(config).unwrap();
    let all = cell.seeded_dataset().unwrap();
    let (data, poses) = usable(&all);
    let ml = solve(&all, &MlOptions::default()).unwrap();
    let seed = identify(&data, &poses, &ParamId::SENSOR_ALL, &SeedOptions::default()).unwrap();
    let truth = &cell.truth.t_flange_sensor;
    (
        origin_error(&ml.state.t_flange_sensor, truth),
        origin_error(&seed.t_flange_sensor, truth),
    )
}

#[test]
fn ml_is_at_least_ten_times_closer_than_the_seed_on_its_own_scenario() {
    let (ml, seed) = errors(&SimConfig::default());
    println!("default scenario: SCP origin error ML {ml:.3} mm, seed {seed:.3} mm");
    assert!(ml < 1.0, "ML {ml} mm");
    assert!(ml * 10.0 <= seed, "ML {ml} mm vs seed {seed} mm");
}

#[test]
fn over_many_cells_ml_is_five_times_closer_than_the_seed() {
    let n = 20;
    let (mut ml_sum, mut seed_sum) = (0.0, 0.0);
    for seed in 100..100 + n {
        let (ml, s) = errors(&SimConfig {
            seed,
            ..SimConfig::default()
        });
        ml_sum += ml;
        seed_sum += s;
    }
    let (ml, seed) = (ml_sum / n as f64, seed_sum / n as f64);
    println!("mean over {n} cells: SCP origin error ML {ml:.3} mm, seed {seed:.3} mm");
    assert!(ml * 5.0 <= seed, "ML {ml} mm vs seed {seed} mm");
}

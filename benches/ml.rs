//! Maximum-likelihood solve: the seed's 21-sample scenario, and 1000 samples with and
//! without kinematic parameters, plus a scaling series to show the cost grows linearly.
//!
//! `cargo bench --bench ml`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use scpcal::core::data::CalibrationData;
use scpcal::core::identify::ml::{solve, MlOptions};
use scpcal::core::identify::ParamId;
use scpcal::core::sim::{SimCell, SimConfig};
use scpcal::core::testkit;
use std::hint::black_box;

/// The default cell with `samples` samples (three placements, wrist-only moves).
fn dataset(samples: usize) -> CalibrationData {
    let config = SimConfig {
        poses_per_placement: samples.div_ceil(3),
        ..testkit::standard_config()
    };
    let mut data = SimCell::new(&config).unwrap().seeded_dataset().unwrap();
    data.samples.truncate(samples);
    data
}

/// SCP plus every kinematic parameter of the robot (the unidentifiable ones are held by the
/// identifiability stage, which is part of the measured cost).
fn with_kinematics(data: &CalibrationData) -> MlOptions {
    let mut opts = MlOptions::default();
    opts.params.extend(
        data.robot_nominal
            .all_params()
            .into_iter()
            .map(ParamId::Kin),
    );
    opts
}

fn bench(c: &mut Criterion) {
    let seed_scenario = dataset(21);
    c.bench_function("ml_solve_21_samples_scp", |b| {
        b.iter(|| solve(black_box(&seed_scenario), &MlOptions::default()).unwrap())
    });
    let opts = with_kinematics(&seed_scenario);
    c.bench_function("ml_solve_21_samples_scp_and_kinematics", |b| {
        b.iter(|| solve(black_box(&seed_scenario), &opts).unwrap())
    });

    let mut group = c.benchmark_group("ml_solve_scaling");
    group.sample_size(10);
    for n in [100, 300, 1000] {
        let data = dataset(n);
        group.bench_with_input(BenchmarkId::new("scp", n), &data, |b, d| {
            b.iter(|| solve(d, &MlOptions::default()).unwrap())
        });
        let opts = with_kinematics(&data);
        group.bench_with_input(BenchmarkId::new("scp_and_kinematics", n), &data, |b, d| {
            b.iter(|| solve(d, &opts).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

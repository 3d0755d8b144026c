//! The seed estimator on the seed's experiment (3 placements x 7 poses) and on 1000 samples.
//! Run: `cargo bench --bench identify`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::identify::seed::{identify, SeedOptions};
use scpcal::core::identify::testkit::{perturb_poses, scenario};
use scpcal::core::identify::ParamId;

fn seed_estimator(c: &mut Criterion) {
    let mut group = c.benchmark_group("seed_identify");
    for (name, placements, per_placement) in [("21_samples", 3, 7), ("1000_samples", 10, 100)] {
        let cell = scenario(placements, per_placement, 15.0, 1);
        // Noisy jig poses, so the iteration does real work (noise-free data converge in a
        // few steps too, but end at zero cost).
        let mut rng = StdRng::seed_from_u64(2);
        let poses = perturb_poses(&cell.t_sensor_jig, 0.05, 0.05f64.to_radians(), &mut rng);
        let options = SeedOptions::default();
        let r = identify(&cell.data, &poses, &ParamId::SENSOR_ALL, &options).expect("solvable");
        assert!(r.converged());
        eprintln!(
            "{name}: {} iterations, final cost {:.4} mm²",
            r.iterations, r.final_cost_mm2
        );
        group.bench_function(name, |b| {
            b.iter(|| {
                identify(
                    black_box(&cell.data),
                    black_box(&poses),
                    &ParamId::SENSOR_ALL,
                    &options,
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, seed_estimator);
criterion_main!(benches);

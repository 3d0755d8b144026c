//! The seed estimator on the seed's experiment (3 placements x 7 poses) and on 1000 samples of
//! the same simulated cell. Run: `cargo bench --bench identify`.
//!
//! The estimator takes each sample's jig pose as input; here it is the true `t_sensor_jig`
//! disturbed by 0.05 mm / 0.05° per axis, so the iteration ends at a non-zero cost as on real
//! data. (Timing the pose-from-five-points is `benches/five_point.rs`'s job.)

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::data::{CalibrationData, Sample};
use scpcal::core::identify::seed::{identify, SeedOptions};
use scpcal::core::identify::ParamId;
use scpcal::core::pose::Iso3;
use scpcal::core::sim::gaussian;
use scpcal::core::testkit;

/// `total` samples spread over the default cell's placements, with disturbed jig poses.
fn campaign(total: usize) -> (CalibrationData, Vec<Iso3>) {
    let cell = testkit::standard_cell();
    let placements = cell.truth.placements.len();
    let mut rng = StdRng::seed_from_u64(3);
    let mut samples = Vec::with_capacity(total);
    let mut poses = Vec::with_capacity(total);
    for p in 0..placements {
        let count = total / placements + usize::from(p < total % placements);
        let t_base_jig = cell.truth.placements[p].t_base_jig;
        for (k, q) in cell
            .poses_around(p, count, &mut rng)
            .expect("visible poses")
            .into_iter()
            .enumerate()
        {
            let t_sensor_jig =
                cell.t_base_sensor_true(&q).expect("6 joints").inverse() * t_base_jig;
            let mut g = || gaussian(&mut rng);
            let dt = Vector3::new(g(), g(), g()) * 0.05;
            let dr = Vector3::new(g(), g(), g()) * 0.05f64.to_radians();
            poses.push(
                t_sensor_jig
                    * Iso3::from_parts(
                        Translation3::from(dt),
                        UnitQuaternion::from_scaled_axis(dr),
                    ),
            );
            samples.push(Sample {
                id: format!("{}-{:03}", cell.truth.placements[p].name, k + 1),
                placement: p,
                joints_rad: cell.read_joints(&q, &mut rng),
                points: [nalgebra::Vector2::zeros(); 5],
            });
        }
    }
    let data = CalibrationData {
        robot_nominal: cell.robot_nominal.clone(),
        jig: cell.jig_nominal.clone(),
        t_flange_sensor_nominal: cell.t_flange_sensor_nominal,
        placements: cell
            .truth
            .placements
            .iter()
            .map(|p| p.name.clone())
            .collect(),
        samples,
    };
    (data, poses)
}

fn seed_estimator(c: &mut Criterion) {
    let mut group = c.benchmark_group("seed_identify");
    for (name, total) in [("21_samples", 21), ("1000_samples", 1000)] {
        let (data, poses) = campaign(total);
        let options = SeedOptions::default();
        let r = identify(&data, &poses, &ParamId::SENSOR_ALL, &options).expect("solvable");
        assert!(r.converged());
        eprintln!(
            "{name}: {} iterations, final cost {:.4} mm²",
            r.iterations, r.final_cost_mm2
        );
        group.bench_function(name, |b| {
            b.iter(|| {
                identify(
                    black_box(&data),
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

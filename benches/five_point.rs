//! Pose of the jig from the five points of one profile: known and unknown labelling, for the
//! ideal prism and for a measured jig (string ends off by up to 0.1 mm).
//!
//! The view is the seed's first placement as the simulator sets it up, with 0.05 mm of sensor
//! noise on the points, so the figures include the refinement a real profile needs.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use scpcal::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use scpcal::core::jig::{FivePoints, Jig};
use scpcal::core::testkit;

/// A deterministic stand-in for noise: fixed offsets of about 0.05 mm.
const OFFSETS_MM: [[f64; 2]; 5] = [
    [0.031, -0.047],
    [-0.052, 0.018],
    [0.044, 0.061],
    [-0.012, -0.038],
    [0.057, -0.021],
];

/// The standard view (`core::testkit`) with the offsets above on its points.
fn profile(jig: &Jig) -> FivePoints {
    let exact = testkit::five_points_of(jig, &testkit::standard_view());
    std::array::from_fn(|i| exact[i] + Vector2::new(OFFSETS_MM[i][0], OFFSETS_MM[i][1]))
}

fn bench_five_point(c: &mut Criterion) {
    let tol = FivePointTolerances::default();
    let jigs = [
        ("ideal", testkit::standard_jig()),
        ("measured", testkit::measured_jig()),
    ];
    let mut group = c.benchmark_group("jig_pose_from_five_points");
    for (jig_name, jig) in &jigs {
        let points = profile(jig);
        for (labelling_name, labelling) in
            [("known", Labelling::Known), ("unknown", Labelling::Unknown)]
        {
            // Fail loudly rather than time the rejection path.
            jig_pose_from_five_points(jig, &points, labelling, &tol).expect("a pose");
            group.bench_function(format!("{jig_name}/{labelling_name}"), |b| {
                b.iter(|| {
                    jig_pose_from_five_points(black_box(jig), black_box(&points), labelling, &tol)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_five_point);
criterion_main!(benches);

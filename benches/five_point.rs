//! Pose of the jig from the five points of one profile: known and unknown labelling, for the
//! ideal prism and for a measured jig (string ends off by up to 0.1 mm).
//!
//! The view is the seed's first placement as the simulator sets it up, with 0.05 mm of sensor
//! noise on the points, so the figures include the refinement a real profile needs.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use scpcal::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use scpcal::core::jig::{FivePoints, Jig, JigString};
use scpcal::core::pose::Pose6;

const SIDE_MM: f64 = 60.0;
const HEIGHT_MM: f64 = 80.0;

/// A deterministic stand-in for noise: fixed offsets of about 0.05 mm.
const OFFSETS_MM: [[f64; 2]; 5] = [
    [0.031, -0.047],
    [-0.052, 0.018],
    [0.044, 0.061],
    [-0.012, -0.038],
    [0.057, -0.021],
];

fn measured_jig() -> Jig {
    let ideal = Jig::ideal(SIDE_MM, HEIGHT_MM).expect("valid jig");
    let mut k = 0.0_f64;
    let mut wiggle = |p: nalgebra::Point3<f64>| {
        k += 1.0;
        p + Vector3::new((k * 0.7).sin(), (k * 1.3).cos(), (k * 2.1).sin()) * 0.1
    };
    let strings = ideal.strings.map(|s| JigString {
        from_jig: wiggle(s.from_jig),
        to_jig: wiggle(s.to_jig),
    });
    Jig::measured(SIDE_MM, HEIGHT_MM, strings).expect("valid jig")
}

fn profile(jig: &Jig) -> FivePoints {
    let t_sensor_jig = Pose6 {
        x: -40.0,
        y: 0.0,
        z: 200.0,
        rx: 3.0,
        ry: 12.0,
        rz: -8.0,
    }
    .to_isometry();
    let crossings = jig
        .crossings(&t_sensor_jig)
        .expect("the sheet crosses every string");
    std::array::from_fn(|i| {
        crossings[i].yz_sensor + Vector2::new(OFFSETS_MM[i][0], OFFSETS_MM[i][1])
    })
}

fn bench_five_point(c: &mut Criterion) {
    let tol = FivePointTolerances::default();
    let jigs = [
        ("ideal", Jig::ideal(SIDE_MM, HEIGHT_MM).expect("valid jig")),
        ("measured", measured_jig()),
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

//! Pose planning: 3 placements x 7 poses (the taught pose + 6 chosen) from 500 candidates each,
//! on the documented configuration's `planned` campaign; the whole pipeline (candidate draw,
//! Jacobian blocks, greedy + exchange selection, ordering, prediction), and the selection alone.
//!
//! `cargo bench --bench plan`

use criterion::{criterion_group, criterion_main, Criterion};
use scpcal::core::plan::{plan, Prepared};
use scpcal::daemon::config;
use scpcal::daemon::plan::campaign_request;
use std::hint::black_box;

const EXAMPLE: &str = include_str!("../config/scpcal.toml");

fn bench(c: &mut Criterion) {
    let settings = config::parse(EXAMPLE, "config/scpcal.toml").unwrap();
    let (request, _) = campaign_request(&settings, "planned", None, None).unwrap();
    assert!(request
        .placements
        .iter()
        .all(|p| p.candidates == 500 && p.add == 6));
    let mut group = c.benchmark_group("plan_3x7_from_500");
    group.sample_size(10);
    group.bench_function("whole_pipeline", |b| {
        b.iter(|| plan(black_box(&request)).unwrap())
    });
    let prepared = Prepared::new(&request).unwrap();
    group.bench_function("selection_only", |b| {
        b.iter(|| black_box(&prepared).select().unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

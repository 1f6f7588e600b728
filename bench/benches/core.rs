//! Criterion benches of core's operations, on the workloads of
//! this crate (the same ones `cosearch bench` times): `cargo bench -p
//! cosearch-bench`.
//!
//! - filter update plus resampling at N in {256, 1000, 4096};
//! - single MI, direct and fast, at Q in {64, 256, 1024} (N = 1000);
//! - pairwise MI, direct and fast, on the 64-bin pair grid (N = 1000);
//! - one planning step (all rounds of Algorithm 1) for 2, 3 and 4 vehicles,
//!   single and pairwise;
//! - one full step of the 4-vehicle pairwise team.

use cosearch_bench::report::{fixture, team};
use cosearch_bench::{plan_team, team_step};
use cosearch_core::agent::Strategy;
use cosearch_core::{MiMethod, Rng};
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use std::hint::black_box;

fn filter(c: &mut Criterion) {
    let mut g = c.benchmark_group("filter update + resample");
    for n in [256, 1000, 4096] {
        let mut f = fixture(n).expect("fixture");
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| black_box(f.filter_update().expect("update")))
        });
    }
    g.finish();
}

fn mi(c: &mut Criterion) {
    let mut f = fixture(1000).expect("fixture");
    let mut g = c.benchmark_group("single MI");
    g.sample_size(10);
    for q in [64, 256, 1024] {
        let grid = f.grid(q).expect("grid");
        for (name, method) in [("fast", MiMethod::Fast), ("direct", MiMethod::Direct)] {
            g.bench_function(BenchmarkId::new(name, q), |b| {
                b.iter(|| black_box(f.single(&grid, method).expect("mi")))
            });
        }
    }
    g.bench_function("bearings only", |b| b.iter(|| black_box(f.bearings())));
    g.finish();
    let mut g = c.benchmark_group("pair MI, 64 bins");
    g.sample_size(10);
    let q64 = f.grid(64).expect("grid");
    for (name, method) in [("fast", MiMethod::Fast), ("direct", MiMethod::Direct)] {
        g.bench_function(name, |b| {
            b.iter(|| black_box(f.pair(&q64, &q64, method).expect("mi")))
        });
    }
    g.finish();
}

fn planning(c: &mut Criterion) {
    let mut g = c.benchmark_group("planning step");
    g.sample_size(10);
    for (name, strategy) in [
        ("single", Strategy::Single),
        ("pairwise", Strategy::Pairwise),
    ] {
        for n in 2..=4 {
            let template = team(n, strategy).expect("team");
            let mut tick = 1u64;
            g.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter_batched_ref(
                    || template.clone(),
                    |agents| black_box(plan_team(agents, &mut tick).expect("plan")),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
    let template = team(4, Strategy::Pairwise).expect("team");
    let (mut world, mut tick) = (Rng::new(7), 1u64);
    let mut g = c.benchmark_group("team step");
    g.sample_size(10);
    g.bench_function("4 vehicles pairwise", |b| {
        b.iter_batched_ref(
            || template.clone(),
            |agents| team_step(agents, &mut world, &mut tick).expect("step"),
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, filter, mi, planning);
criterion_main!(benches);

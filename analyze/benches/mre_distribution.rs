//! How long the exact MRE distribution takes to build for the start-up
//! case and its neighbours, and how long the search for budget bounds takes
//! on it (`DetectorSetup::new` does both once per analysis):
//!
//! ```text
//! cargo bench -p meshwatch-analyze --bench mre_distribution
//! ```

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use meshwatch_analyze::MreDistribution;

fn build(c: &mut Criterion) {
    let mut group = c.benchmark_group("mre_distribution_build");
    group.sample_size(10);
    for (tau, ell) in [(3, 100.0), (3, 50.0), (6, 100.0), (3, 500.0)] {
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("tau{tau}_ell{ell}")),
            &(tau, ell),
            |b, &(tau, ell)| b.iter(|| MreDistribution::new(black_box(tau), 0.5, black_box(ell))),
        );
    }
    group.finish();
}

fn bounds_search(c: &mut Criterion) {
    let d = MreDistribution::new(3, 0.5, 100.0);
    let (iterations, change) = d.convergence();
    eprintln!("tau 3, ell 100: {iterations} iterations, last change {change:.3e}");
    c.bench_function("bounds_for_exit_rate_tau3_ell100", |b| {
        b.iter(|| d.bounds_for_exit_rate(black_box(1e-7)))
    });
}

criterion_group!(benches, build, bounds_search);
criterion_main!(benches);

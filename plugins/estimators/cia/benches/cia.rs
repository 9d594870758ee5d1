//! CIA over 10^6 samples of second-order models (the budget: <= 0.3 s).
//!
//! `cargo bench -p sysid-cia --bench cia`
#![allow(missing_docs, clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use sysid_cia::CiaEstimator;
use sysid_core::{Estimator, FitContext, RawParams};

const N: usize = 1_000_000;

fn bench(c: &mut Criterion) {
    // Paper 000 eq. 15 at 100 Hz for 10^4 s, 5 cm noise.
    let altitude = common::altitude_record(0.01, (N - 1) as f64 * 0.01, 60.0, 100, 0.05, 1);
    assert_eq!(altitude.len(), N);
    // (2 s + 30) / (s^2 + 6 s + 25) at 100 Hz.
    let ct = common::tf_record(
        &[2.0, 30.0],
        &[1.0, 6.0, 25.0],
        0.01,
        (N - 1) as f64 * 0.01,
        1.0,
        10,
        0.01,
        2,
    );
    assert_eq!(ct.len(), N);
    let ctx = FitContext::default();
    let mut group = c.benchmark_group("cia_1e6_samples");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    group.bench_function("altitude", |b| {
        let p = RawParams::new();
        b.iter(|| black_box(CiaEstimator.fit(black_box(&altitude), &p, &ctx).unwrap()))
    });
    group.bench_function("ct_n2_m1", |b| {
        let p = RawParams::new()
            .with("model", "ct")
            .with("n", 2)
            .with("m", 1);
        b.iter(|| black_box(CiaEstimator.fit(black_box(&ct), &p, &ctx).unwrap()))
    });
    group.bench_function("ct_n2_m1_constant", |b| {
        let p = RawParams::new()
            .with("model", "ct")
            .with("n", 2)
            .with("m", 1)
            .with("constant", true);
        b.iter(|| black_box(CiaEstimator.fit(black_box(&ct), &p, &ctx).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

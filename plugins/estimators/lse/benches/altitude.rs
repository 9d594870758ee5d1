//! Altitude fit with the state-variable filter on 10^6 samples (50 Hz, about 5.5 hours).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};
use sysid_lse::LseParams;

/// `z'' + 0.804 z' = 0.016 Uz - 9.744` simulated exactly (Uz held between samples).
fn dataset(n: usize) -> Dataset {
    let (k, ku, g, ts): (f64, f64, f64, f64) = (0.804, 0.016, 9.744, 0.02);
    let mut rng = Rng::new(42);
    let mut u = Vec::with_capacity(n);
    let mut level = 0.0;
    for i in 0..n {
        if i % 40 == 0 {
            level = 40.0 * (2.0 * rng.uniform() - 1.0);
        }
        u.push(g / ku + level);
    }
    let (mut z, mut v) = (0.0f64, 0.0f64);
    let e = (-k * ts).exp();
    let mut y = Vec::with_capacity(n);
    for uk in &u {
        y.push(z + 0.003 * rng.normal());
        let vs = (ku * uk - g) / k;
        z += vs * ts + (v - vs) * (1.0 - e) / k;
        v = vs + (v - vs) * e;
    }
    Dataset::new(ts, vec![u], y, vec!["Uz".into()], "z".into()).expect("valid dataset")
}

fn bench(c: &mut Criterion) {
    let data = dataset(1_000_000);
    let lse = LseParams::default().check().expect("default parameters");
    let ctx = FitContext::default();
    let mut group = c.benchmark_group("lse");
    group.sample_size(10);
    group.bench_function("altitude_svf_1e6", |b| {
        b.iter(|| black_box(lse.fit(black_box(&data), &ctx).expect("fit")))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

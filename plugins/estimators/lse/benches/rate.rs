//! The rate template's delay search on 10^5 samples (400 Hz, about 4 minutes), beside one solve
//! at a held delay, the search's unit: their ratio is the cost of the search in solves. The
//! same search with a reference (two-stage least squares, three passes per solve).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext, RawParams};
use sysid_lse::LseParams;

/// `p' = -5 p + 0.4 u(t - 0.044) + c` simulated exactly (commands held, delayed switches).
fn dataset(n: usize) -> Dataset {
    let (a, b, c, ts, tau): (f64, f64, f64, f64, f64) = (5.0, 0.4, -2.0, 0.0025, 0.044);
    let mut rng = Rng::new(42);
    let mut u = Vec::with_capacity(n);
    let mut level = 0.0;
    for i in 0..n {
        if i % 40 == 0 {
            level = 30.0 * (2.0 * rng.uniform() - 1.0);
        }
        u.push(level);
    }
    let x = tau / ts;
    let d = x.floor() as usize;
    let frac = x - d as f64;
    let relax = |p: f64, v: f64, h: f64| {
        let e = (-a * h).exp();
        p * e + v * (1.0 - e) / a
    };
    let mut p = 0.0;
    let mut y = Vec::with_capacity(n);
    for k in 0..n {
        y.push(p + 0.05 * rng.normal());
        p = relax(p, b * u[k.saturating_sub(d + 1)] + c, frac * ts);
        p = relax(p, b * u[k.saturating_sub(d)] + c, (1.0 - frac) * ts);
    }
    Dataset::new(ts, vec![u], y, vec!["u".into()], "p".into()).expect("valid dataset")
}

fn lse(pairs: &[&str]) -> sysid_lse::Lse {
    let raw = RawParams::parse_pairs(pairs).expect("pairs");
    LseParams::from_raw(&raw)
        .expect("parameters")
        .check()
        .expect("checked parameters")
}

fn bench(c: &mut Criterion) {
    let data = dataset(100_000);
    // Open loop, so the command itself is a valid reference: the instruments' cost without
    // changing the data.
    let with_reference = data
        .clone()
        .with_reference("r", data.inputs[0].clone())
        .expect("reference");
    let ctx = FitContext::default();
    let search = lse(&["model=rate"]);
    let held = lse(&["model=rate", "delay_min=0.044", "delay_max=0.044"]);
    let mut group = c.benchmark_group("lse");
    group.sample_size(10);
    // 41 grid delays (0..0.1 s at 2.5 ms), the refinement and the covariance solve.
    group.bench_function("rate_delay_search_1e5", |b| {
        b.iter(|| black_box(search.fit(black_box(&data), &ctx).expect("fit")))
    });
    group.bench_function("rate_held_delay_1e5", |b| {
        b.iter(|| black_box(held.fit(black_box(&data), &ctx).expect("fit")))
    });
    group.bench_function("rate_two_stage_search_1e5", |b| {
        b.iter(|| black_box(search.fit(black_box(&with_reference), &ctx).expect("fit")))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

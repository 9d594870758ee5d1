//! Altitude fit with the state-variable filter on 10^6 samples (50 Hz, about 5.5 hours).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};
use sysid_lse::LseParams;
use sysid_lse::svf::{Hold, Svf, SvfState};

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
    // The filtering part alone (three signals through (s + 5)^-2), to split the figure above
    // between the filters and the least squares.
    let fz = Svf::new(2, 5.0, data.sample_time, Hold::Foh).expect("filter");
    let fu = Svf::new(2, 5.0, data.sample_time, Hold::Zoh).expect("filter");
    group.bench_function("svf_filters_only_1e6", |b| {
        b.iter(|| {
            let (y, u) = (&data.output, &data.inputs[0]);
            let (mut sz, mut su, mut s1) = (
                SvfState::default(),
                SvfState::default(),
                SvfState::default(),
            );
            let (mut oz, mut ou, mut o1) = ([0.0; 3], [0.0; 3], [0.0; 3]);
            let mut acc = 0.0;
            for k in 0..y.len() {
                let next = y.get(k + 1).copied().unwrap_or(y[k]);
                fz.outputs(&sz, y[k], &mut oz);
                fu.outputs(&su, u[k], &mut ou);
                fu.outputs(&s1, 1.0, &mut o1);
                acc += oz[2] + ou[0] + o1[0];
                fz.step(&mut sz, y[k], next);
                fu.step(&mut su, u[k], u[k]);
                fu.step(&mut s1, 1.0, 1.0);
            }
            black_box(acc)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

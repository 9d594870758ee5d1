//! Benchmarks of the `freq` estimator: composite spectra on a long record and a complete
//! transfer-function fit on a flight-test-sized sweep.
//!
//! `cargo bench -p sysid-frequency --bench frequency`

use std::f64::consts::PI;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};
use sysid_frequency::composite::{auto_windows, composite};
use sysid_frequency::{Freq, FreqParams};

fn long_record(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(1);
    let u = rng.white(n, 1.0);
    let e = rng.white(n, 0.1);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.6 * y[k - 1] - 0.7 * y[k - 2] + 0.05 * u[k - 1] + e[k];
    }
    (u, y)
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Composite spectra, five windows, 200 log-spaced frequencies, 10^6 samples at 100 Hz.
fn bench_composite(c: &mut Criterion) {
    let n = 1_000_000;
    let ts = 0.01;
    let (u, y) = long_record(n);
    let (w_min, w_max) = (0.5, 50.0);
    let windows = auto_windows(n as f64 * ts, ts, w_min, w_max, 5).expect("windows");
    let w = log_grid(w_min, w_max, 200);
    let mut g = c.benchmark_group("composite");
    g.sample_size(10);
    g.bench_function("5_windows_200_freqs_1e6_samples", |b| {
        b.iter(|| composite(black_box(&[&u, &y]), ts, &windows, 0.5, &w).expect("composite"))
    });
    g.finish();
}

/// The whole `freq` fit (spectra, conditioning, seeds, multi-start NAVFIT) on a 120 s
/// logarithmic sweep at 40 Hz through a second-order system with delay.
fn bench_fit(c: &mut Criterion) {
    let ts = 0.025;
    let t_end = 120.0;
    let n = (t_end / ts) as usize;
    let chirp = |t: f64| {
        let k = (200.0f64).ln() / t_end;
        if t <= 0.0 {
            0.0
        } else {
            (2.0 * PI * 0.1 * ((k * t).exp() - 1.0) / k).sin()
        }
    };
    // Exact enough for timing: the discrete system from the sampled input.
    let u: Vec<f64> = (0..n).map(|k| chirp(k as f64 * ts)).collect();
    let mut y = vec![0.0; n];
    let noise = Rng::new(3).white(n, 0.02);
    for k in 4..n {
        y[k] = 1.6 * y[k - 1] - 0.75 * y[k - 2] + 0.1 * u[k - 3] + 0.05 * u[k - 4];
    }
    let y: Vec<f64> = y.iter().zip(&noise).map(|(a, b)| a + b).collect();
    let data = Dataset::new(ts, vec![u], y, vec!["u".into()], "y".into()).expect("dataset");
    let params = FreqParams {
        delay_max: 0.15,
        w_min: Some(1.0),
        w_max: Some(40.0),
        ..FreqParams::default()
    }
    .check()
    .expect("params");
    let est = Freq::new(params);
    let ctx = FitContext::default();
    let mut g = c.benchmark_group("fit");
    g.sample_size(20);
    g.bench_function("freq_fit_120s_sweep_den2_delay", |b| {
        b.iter(|| est.fit(black_box(&data), &ctx).expect("fit"))
    });
    g.finish();
}

criterion_group!(benches, bench_composite, bench_fit);
criterion_main!(benches);

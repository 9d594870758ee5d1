//! ARX(2,2,1) and ARMAX(2,2,1,1) by ELS on 10^6 samples, one thread.
//!
//! Goals on the 2-core development machine: ARX <= 20 ms, ARMAX ELS <= 0.5 s
//! (`cargo bench -p sysid-polynomial`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};
use sysid_polynomial::{Armax, ArmaxParams, Arx, ArxParams};

const N: usize = 1_000_000;

/// y(k) = 1.5 y(k-1) - 0.7 y(k-2) + u(k-1) + 0.5 u(k-2) + e(k) + 0.3 e(k-1)
fn data() -> Dataset {
    let mut rng = Rng::new(42);
    let u = rng.prbs(N, 1.0, 1);
    let e = rng.white(N, 0.1);
    let mut y = vec![0.0; N];
    for k in 2..N {
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + u[k - 1] + 0.5 * u[k - 2] + e[k] + 0.3 * e[k - 1];
    }
    Dataset::new(0.01, vec![u], y, vec!["u".into()], "y".into()).expect("valid dataset")
}

fn bench(c: &mut Criterion) {
    let data = data();
    let ctx = FitContext::default();
    let arx = Arx::new(ArxParams::new().check(1).expect("valid params"));
    let armax = Armax::new(ArmaxParams::new().check(1).expect("valid params"));
    let mut g = c.benchmark_group("fit_1e6");
    g.sample_size(10);
    g.bench_function("arx_2_2_1", |b| {
        b.iter(|| black_box(arx.fit(black_box(&data), &ctx).expect("fit")))
    });
    let fitted = armax.fit(&data, &ctx).expect("fit");
    eprintln!(
        "armax els: {} iterations, converged {}",
        fitted.iterations, fitted.converged
    );
    g.bench_function("armax_2_2_1_1_els", |b| {
        b.iter(|| black_box(armax.fit(black_box(&data), &ctx).expect("fit")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

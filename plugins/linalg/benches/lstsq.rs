//! Streaming least squares: 10^6 rows of 4 and 6 regressors pushed as column slices, one
//! thread (`cargo bench -p sysid-linalg`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sysid_linalg::LeastSquares;

const N: usize = 1_000_000;

fn signal(n: usize, seed: u64) -> Vec<f64> {
    // A cheap deterministic pseudo-random sequence (LCG), good enough to be well conditioned.
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let cols: Vec<Vec<f64>> = (0..6).map(|j| signal(N, j as u64 + 1)).collect();
    let y = signal(N, 99);
    let mut g = c.benchmark_group("lstsq_1e6_rows");
    g.sample_size(10);
    for d in [4usize, 6] {
        let refs: Vec<&[f64]> = cols[..d].iter().map(|c| c.as_slice()).collect();
        g.bench_function(format!("push_columns_d{d}"), |b| {
            b.iter(|| {
                let mut ls = LeastSquares::new(d);
                ls.push_columns(black_box(&refs), black_box(&y));
                black_box(ls.finish().expect("well posed"))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

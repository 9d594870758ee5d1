//! Decoding speed: 10^6-row `t,u,y` CSVs generated in memory, one with full-length mantissas
//! and one shaped like the server's upload benchmark (`tests/benches/load.rs`: short times,
//! `u` = +-1, six decimals of `y`), whose decode is the upload's critical path.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sysid_core::DecodeOptions;

fn table(rows: usize) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = String::with_capacity(rows * 32);
    s.push_str("t,u,y\n");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for k in 0..rows {
        // xorshift: values with full-length mantissas, as real logs have.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        let y = (k as f64 * 0.01).sin() + 0.1 * u;
        let _ = writeln!(s, "{},{u:.6},{y:.9}", k as f64 * 0.004);
    }
    s.into_bytes()
}

/// The rows of `tests/benches/load.rs`'s `csv_bytes`: about 20.6 bytes per row.
fn upload_table(rows: usize) -> Vec<u8> {
    use std::fmt::Write;
    let mut state = 2u64 ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut s = String::with_capacity(rows * 24 + 16);
    s.push_str("time,u,y\n");
    let (mut y1, mut y2, mut u1) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..rows {
        let u = if next() > 0.0 { 1.0 } else { -1.0 };
        let y = 1.5 * y1 - 0.7 * y2 + u1 + 0.02 * next();
        let _ = writeln!(s, "{:.2},{u},{y:.6}", k as f64 * 0.01);
        (y2, y1, u1) = (y1, y, u);
    }
    s.into_bytes()
}

fn bench(c: &mut Criterion) {
    let bytes = table(1_000_000);
    let decoder = sysid_format_csv::decoder();
    let options = DecodeOptions::default();
    let mut group = c.benchmark_group("csv");
    group.sample_size(10);
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("decode_1e6_rows_t_u_y", |b| {
        b.iter(|| {
            let log = decoder
                .decode(&mut bytes.as_slice(), &options)
                .expect("the generated table decodes");
            assert_eq!(log.channels.len(), 2);
            log
        })
    });
    let upload = upload_table(1_000_000);
    group.throughput(Throughput::Bytes(upload.len() as u64));
    group.bench_function("decode_1e6_rows_upload_shape", |b| {
        b.iter(|| {
            let log = decoder
                .decode(&mut upload.as_slice(), &options)
                .expect("the generated table decodes");
            assert_eq!(log.channels.len(), 2);
            log
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

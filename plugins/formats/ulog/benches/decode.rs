//! Decoding throughput on the real PX4 logs, from memory.
//!
//! `cargo bench -p sysid-format-ulog --bench decode`. Each iteration decodes the file as many
//! times as it takes to reach 100 MB (sample.ulg: 25 x 4.05 MB = 101 MB);
//! criterion reports the rate in bytes per second of input. About half of the time is page
//! faults on the fresh output (13 MB of f64 for sample.ulg): glibc hands freed memory back
//! to the kernel between iterations. For the steady state of a long-running process run with
//! `GLIBC_TUNABLES=glibc.malloc.trim_threshold=2000000000:glibc.malloc.mmap_threshold=2000000000`.
#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// Bytes decoded per measured iteration: each file is decoded as many times as it takes to
/// reach this (a ULog file cannot be repeated into one valid, longer log by concatenation).
const TARGET: usize = 100_000_000;

fn read(name: &str) -> Vec<u8> {
    let path = format!(
        "{}/../../../../shared/data/logs/px4/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(path).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("ulog_decode");
    group.sample_size(10);
    for name in [
        "sample.ulg",
        "sample_appended_multiple.ulg",
        "sample_log_small.ulg",
        "sample_logging_tagged_and_default_params.ulg",
        "sample_px4_events.ulg",
    ] {
        let bytes = read(name);
        let repeat = TARGET.div_ceil(bytes.len());
        group.throughput(Throughput::Bytes((bytes.len() * repeat) as u64));
        group.bench_function(format!("{name} x{repeat}"), |b| {
            b.iter(|| {
                for _ in 0..repeat {
                    let log = sysid_format_ulog::decode_bytes(black_box(&bytes)).unwrap();
                    black_box(log.channels.len());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

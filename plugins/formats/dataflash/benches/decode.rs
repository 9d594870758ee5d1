//! DataFlash decoding throughput on a real log, from memory.
//!
//! `cargo bench -p sysid-format-dataflash --bench decode`
//!
//! - `log171`: the 2.98 MB ArduCopter 3.3 log decoded once per iteration (criterion runs it
//!   hundreds of times, well over 100 MB in all).
//! - `log171_x34`: the same log concatenated 34 times (101 MB) and decoded as one stream, so the
//!   channels grow to 25 M samples as a long log's would.
//!
//! Criterion reports MB/s from the byte throughput. pymavlink on the same file, for the ratio:
//! `/root/.cache/sysid-oracles/bin/python -c "import time; from pymavlink import mavutil; \
//!  t=time.time(); m=mavutil.mavlink_connection('log171.bin'); n=0
//!  while m.recv_msg() is not None: n+=1
//!  print(n, time.time()-t)"`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use sysid_format_dataflash::DataflashDecoder;

const LOG171: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/ardupilot/log171.bin"
);

fn decode(c: &mut Criterion) {
    let one = match std::fs::read(LOG171) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("skipping the DataFlash bench: cannot read {LOG171}: {e}");
            return;
        }
    };
    let decoder = DataflashDecoder::new();
    let mut g = c.benchmark_group("dataflash_decode");
    g.throughput(Throughput::Bytes(one.len() as u64));
    g.measurement_time(Duration::from_secs(8));
    g.bench_function("log171", |b| {
        b.iter(|| {
            let log = decoder.decode_log(&mut black_box(one.as_slice()));
            black_box(log.map(|l| l.log.channels.len()).unwrap_or(0))
        })
    });

    let big = one.repeat(34);
    g.throughput(Throughput::Bytes(big.len() as u64));
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(10));
    g.bench_function("log171_x34", |b| {
        b.iter(|| {
            let log = decoder.decode_log(&mut black_box(big.as_slice()));
            black_box(log.map(|l| l.log.channels.len()).unwrap_or(0))
        })
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);

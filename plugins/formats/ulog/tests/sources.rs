//! The two inputs of the one parser, a reader ([`Decoder::decode`], a read window) and bytes in
//! memory ([`sysid_format_ulog::decode_bytes`], read in place), give the same log or the same
//! error, byte for byte: on the shared logs, cut at many offsets, damaged at random, and on the
//! synthetic appended-data and sync-marker cases where the two skip differently.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Read;

use common::{LOGS, Writer, XorShift, damaged, read_log};
use sysid_core::{DecodeOptions, Decoder, FlightLog, Result};
use sysid_format_ulog::{UlogDecoder, decode_bytes};

/// A reader handing out at most `step` bytes per call, so messages straddle the read window.
struct Dribble<'a> {
    rest: &'a [u8],
    step: usize,
}

impl Read for Dribble<'_> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let n = self.rest.len().min(out.len()).min(self.step);
        out[..n].copy_from_slice(&self.rest[..n]);
        self.rest = &self.rest[n..];
        Ok(n)
    }
}

fn streamed(bytes: &[u8], step: usize) -> Result<FlightLog> {
    let mut r = Dribble { rest: bytes, step };
    UlogDecoder.decode(&mut r, &DecodeOptions::default())
}

/// The logs are equal down to the bits of every value and time (NaN included).
fn assert_same(a: &Result<FlightLog>, b: &Result<FlightLog>, what: &str) {
    let (a, b) = match (a, b) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(a), Err(b)) => {
            assert_eq!(a.to_string(), b.to_string(), "{what}: different errors");
            return;
        }
        _ => panic!("{what}: one input decoded, the other failed: {a:?} / {b:?}"),
    };
    assert_eq!(a.format, b.format, "{what}");
    assert_eq!(a.metadata, b.metadata, "{what}: metadata");
    assert_eq!(a.warnings, b.warnings, "{what}: warnings");
    assert_eq!(a.channels.len(), b.channels.len(), "{what}: channel count");
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (x, y) in a.channels.iter().zip(&b.channels) {
        assert_eq!(x.name, y.name, "{what}");
        assert_eq!(x.unit, y.unit, "{what}: {}", x.name);
        assert_eq!(bits(&x.time), bits(&y.time), "{what}: {} time", x.name);
        assert_eq!(
            bits(&x.values),
            bits(&y.values),
            "{what}: {} values",
            x.name
        );
    }
}

#[test]
fn every_shared_log_decodes_the_same_from_memory_and_from_a_reader() {
    for name in LOGS {
        let bytes = read_log(name);
        let mem = decode_bytes(&bytes);
        assert!(mem.as_ref().is_ok_and(|l| !l.channels.is_empty()), "{name}");
        // Odd read sizes: a prime that splits messages, and a large one that fills the window.
        for step in [4093, 1 << 20] {
            assert_same(
                &mem,
                &streamed(&bytes, step),
                &format!("{name}, reads of {step}"),
            );
        }
    }
}

#[test]
fn a_cut_log_gives_the_same_warning_or_error_from_memory_and_from_a_reader() {
    let bytes = read_log("sample_appended_multiple.ulg");
    let mut cuts: Vec<usize> = (0..600).collect();
    cuts.extend((600..bytes.len()).step_by(7919));
    cuts.push(bytes.len() - 1);
    for cut in cuts {
        let part = &bytes[..cut];
        assert_same(
            &decode_bytes(part),
            &streamed(part, 997),
            &format!("cut at {cut}"),
        );
    }
}

#[test]
fn random_damage_gives_the_same_result_from_memory_and_from_a_reader() {
    let bytes = read_log("sample_logging_tagged_and_default_params.ulg");
    let head = &bytes[..120_000];
    let mut rng = XorShift(0x2545_f491_4f6c_dd1d);
    for round in 0..60 {
        let m = damaged(head, &mut rng);
        assert_same(
            &decode_bytes(&m),
            &streamed(&m, 3001),
            &format!("round {round}"),
        );
    }
}

#[test]
fn resynchronising_and_appended_sections_skip_the_same_bytes_from_memory_and_from_a_reader() {
    let record = |ts: u64, v: f32| {
        let mut r = ts.to_le_bytes().to_vec();
        r.extend_from_slice(&v.to_le_bytes());
        r
    };
    // A corrupt header followed by a sync marker, then more data.
    let mut w = Writer::new(0);
    w.format("t:uint64_t timestamp;float v;")
        .subscribe(0, 1, "t");
    w.data(1, &record(1, 1.0));
    w.bytes.extend_from_slice(&[0, 0, 0, 0xde, 0xad]);
    w.sync();
    w.data(1, &record(2, 2.0));
    let synced = w.bytes.clone();
    // The same without a sync marker: the rest is dropped.
    let mut w = Writer::new(0);
    w.format("t:uint64_t timestamp;float v;")
        .subscribe(0, 1, "t");
    w.data(1, &record(1, 1.0));
    w.bytes.extend_from_slice(&[0, 0, 0, 1, 2, 3]);
    w.data(1, &record(2, 2.0));
    let unsynced = w.bytes.clone();
    // An appended section starting inside a data message, and one past the end of the file.
    let mut w = Writer::new(0);
    w.flags(1, [0; 3])
        .format("t:uint64_t timestamp;float v;")
        .subscribe(0, 1, "t");
    w.data(1, &record(1, 1.0));
    let at = w.bytes.len() + 7;
    w.data(1, &record(3, 3.0));
    w.bytes.truncate(at);
    w.data(1, &record(4, 4.0));
    let mut appended = w.bytes.clone();
    appended[35..43].copy_from_slice(&(at as u64).to_le_bytes());
    let mut past_end = w.bytes.clone();
    past_end[35..43].copy_from_slice(&(10 * at as u64).to_le_bytes());

    for (what, bytes) in [
        ("sync marker", &synced),
        ("no sync marker", &unsynced),
        ("appended section", &appended),
        ("appended section past the end", &past_end),
    ] {
        let mem = decode_bytes(bytes);
        assert!(mem.is_ok(), "{what}: {mem:?}");
        for step in [1, 5, 64] {
            assert_same(
                &mem,
                &streamed(bytes, step),
                &format!("{what}, reads of {step}"),
            );
        }
    }
}

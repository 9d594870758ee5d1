//! `sysid-format-ulog`: the PX4 ULog decoder plugin (decoder id `ulog`).
//!
//! What it is: a streaming reader of the [ULog format] that turns a log into a
//! [`sysid_core::FlightLog`], agreeing with pyulog (1.3.0) on topics, instances, sample counts
//! and values. It covers format definitions with nested types and arrays, info and multi-info
//! messages, parameters (initial and changed) and default parameters, several instances of a
//! topic, logged and tagged logged strings, dropouts, sync markers and appended data
//! sections.
//!
//! What it is not: no writer, no ULog events decoding (`event` topics come through as plain
//! numeric channels), no units (ULog has none).
//!
//! # Mapping
//!
//! | ULog | FlightLog |
//! |---|---|
//! | data of topic `t`, multi id `i`, numeric field `f` | channel `t[i]/f`; array elements `f[3]`, nested types `outer.inner` (pyulog's flattened names) |
//! | top-level `uint64_t timestamp` (µs since boot) | channel time in s (`timestamp / 1e6`): the log's origin is the vehicle's boot |
//! | `char` fields, `_padding*` fields | not channels |
//! | info `I` | `metadata.info[key]`: strings as text, numbers as numbers, other bytes as hex |
//! | multi-info `M` | `metadata.info[key]` (`key[i]` when the key has several values), parts joined |
//! | info `sys_uuid` | `metadata.vehicle` |
//! | parameters `P` | `metadata.parameters` with the latest value; the count of in-flight changes in `info["param_changes"]` |
//! | default parameters `Q` | `metadata.info["param_default.system.NAME"]`, `["param_default.current_setup.NAME"]` |
//! | logged strings `L`, tagged `C` | `metadata.messages` (level name as pyulog gives it; tagged ones start with `[tag N]`) |
//! | `vehicle_status[0]/nav_state` | `metadata.modes` with PX4 names (see `nav_state` notes below) |
//! | GPS `time_utc_usec` | `metadata.start_time` (ISO 8601, UTC) when a fix has one |
//! | dropouts `O` | one warning: count, total duration, the first few times |
//!
//! Values are `f64`: 64-bit integers above 2^53 (rare outside time stamps) lose their lowest
//! bits. Times are as logged: a few PX4 topics (`commander_state`, `sensor_preflight`, ...)
//! repeat or reorder time stamps; their samples are kept, as pyulog keeps them, and a warning
//! names them, because a resampling step must not use them blindly.
//!
//! Navigation states whose meaning changed between PX4 releases (6-9, 11, 16) and unknown ones
//! are given as the number in text.
//!
//! # Damage
//!
//! A zero-length file, a wrong magic, a header cut short and unknown incompatible flag bits are
//! errors ([`sysid_core::Error::Decode`] with `format = "ulog"` and the byte offset). Anything
//! later keeps the data before it and becomes a warning: a message running past the end of the
//! file, a corrupt message header (decoding resumes after the next sync marker, as pyulog
//! does), unknown message types (skipped), malformed messages, data of unknown message ids or
//! of the wrong size. If nothing could be decoded before the damage, it is an error again.
//! Memory is the decoded channels, the raw records until their topic is cut into columns (at
//! most the file size, freed topic by topic) and a read window of at most 256 KiB; no
//! allocation is sized from a length field without checking it against the largest possible
//! message first (peak figures under Performance).
//!
//! Appended data: the flag-bits message may name offsets where appended sections start (crash
//! dumps); as in pyulog, a message running over such an offset is dropped and reading goes on
//! at the offset. Unlike pyulog, subscriptions stay valid across sections (pyulog forgets
//! them, so it would drop data messages in appended sections; PX4 appends info messages only).
//!
//! # Performance
//!
//! One pass over the input: a data message costs a table look-up by message id and a copy of
//! its record into its topic's chunk. At the end each topic is cut into f64 columns of their
//! final size from L1-sized blocks of records (each record is read once, however many fields
//! it has), and its records are freed before the next topic. Definitions are parsed once, at
//! the byte level, and shared; channel names are built once while flattening. Nothing is
//! allocated per sample or hashed per message.
//!
//! Most of the cost is the output itself. A [`sysid_core::Channel`] owns f64 time and value
//! vectors, so `sample.ulg` (4.05 MB) decodes to 13.2 MB and a 100 MB log to 331 MB: 3.3 bytes
//! out per byte in, where pyulog keeps the raw records (about 1x). With glibc's default malloc
//! settings every log gets that memory fresh from the kernel, and on this machine the page
//! faults cost about as much as the decoding; the `ulog_output_floor` bench (allocate and
//! write the same vectors, decode nothing) bounds the throughput from above.
//!
//! `bench/ulog_vs_pyulog.sh` (2026-12-13, 2 shared cores, load average 4.5-6.5 for the whole
//! run): CPU time per decode streaming the file from disk as `sysid` does, at least 100 MB per
//! process, median of 5 interleaved rounds, against `pyulog.ULog(path)` (1.3.0, best of 3 in
//! one process, CPU time). "Kept" runs with glibc keeping freed memory
//! (`GLIBC_TUNABLES=glibc.malloc.trim_threshold=2000000000:glibc.malloc.mmap_threshold=2000000000`),
//! as a long-running process that decodes log after log would with a caching allocator. The
//! "before" column is the same script run just before on the sources of commit `dfa2113`
//! (ratio with defaults / kept).
//!
//! | log | MB | MB/s | kept | pyulog MB/s | ratio | kept | before | peak RSS |
//! |---|---|---|---|---|---|---|---|---|
//! | sample.ulg | 4.05 | 368 | 656 | 48.3 | 8.5x | 15.5x | 7.7x / 13.2x | 17.6 MB |
//! | sample_appended_multiple.ulg | 0.49 | 495 | 633 | 38.2 | 13.7x | 17.1x | 12.4x / 15.4x | 4.2 MB |
//! | sample_log_small.ulg | 0.92 | 629 | 576 | 39.9 | 15.8x | 15.6x | 13.6x / 15.4x | 5.9 MB |
//! | sample_logging_tagged_and_default_params.ulg | 1.94 | 451 | 615 | 50.3 | 9.4x | 12.5x | 7.0x / 10.0x | 10.4 MB |
//! | sample_px4_events.ulg | 1.56 | 554 | 678 | 35.9 | 16.4x | 18.6x | 10.0x / 11.1x | 8.4 MB |
//! | sample.ulg's data x25 (one log) | 100.47 | 373 | | 45.9 | 8.1x | | 5.1x | 395 MB |
//!
//! Peak RSS is the whole `ulog_decode` example process (about 2 MB with no log). On the
//! 100 MB log it is 3.9x the file, of which the returned channels are 3.3x (331 MB), against
//! 4.2x before; pyulog needs 94 MB above its import there. The same loop from memory (the
//! criterion bench's setting) went 1.1-1.6x faster in CPU time with this tuning, interleaved
//! old against new (e.g. `sample_log_small.ulg` 1.81 -> 1.17 ms, `sample.ulg` 10.2 -> 9.0 ms
//! per decode). At quieter moments earlier the same day (load 2.5-3, `perf stat -e task-clock`
//! of `ulog_decode sample.ulg --mem --repeat 100`, best of 3-7) `sample.ulg` took 2.65-2.7 ms
//! with kept memory (1.5 GB/s) and 6.5-8.1 ms with glibc's defaults; pyulog had taken 87.5 ms
//! at load 1.5 (wall clock, best of 3): about 32x and 11-13x, but not from one run.
//!
//! So the goal of issue 3, 25x pyulog, is not met as measured here: the ratio is 8-19x and
//! depends more on the allocator and the machine's load than on the decoder. What would move
//! it is the output contract (each `Channel` repeats its topic's time vector: sharing it
//! would halve the bytes written and faulted in) or an allocator that keeps memory, not this
//! decoder's inner loop: with glibc's defaults, the page faults for the output of
//! `sample.ulg` now cost about as much CPU time as all the decoding.
//!
//! # Why not the `px4-ulog` crate
//!
//! `px4-ulog` 0.6.1 (PX4's own) covers the message types, but not what this plugin must
//! guarantee: its parser indexes payloads without length checks in places (an empty `P`
//! message panics with an index out of bounds; checked against 0.6.1), stops at the first
//! data message of an unknown id or the wrong size (pyulog skips it and goes on), refuses
//! duplicate definitions that pyulog accepts, flattens every definition up front (memory not
//! bounded by the data in the file), gives no byte offsets in its errors, and handles appended
//! data only for a seekable `File`, while [`sysid_core::Decoder::decode`] reads a `dyn Read`.
//! So the decoder here is written by hand.
//!
//! [ULog format]: https://docs.px4.io/main/en/dev_log/ulog_file_format.html

mod decode;
mod format;
mod modes;
mod stream;

use std::io::Read;

use sysid_core::{DecodeOptions, Decoder, FlightLog, Result};

/// The decoder id, `ulog`.
pub const ID: &str = decode::ID;

/// The first seven bytes of every ULog file: `ULog` 01 12 35.
pub const MAGIC: [u8; 7] = decode::MAGIC;

/// The PX4 ULog decoder; it has no options.
#[derive(Debug, Clone, Copy, Default)]
pub struct UlogDecoder;

impl Decoder for UlogDecoder {
    fn id(&self) -> &'static str {
        ID
    }

    fn summary(&self) -> &'static str {
        "PX4 ULog (.ulg): topics as `topic[instance]/field`, info, parameters, messages, flight modes"
    }

    fn sniff(&self, head: &[u8]) -> bool {
        head.starts_with(&MAGIC)
    }

    fn decode(&self, reader: &mut dyn Read, _options: &DecodeOptions) -> Result<FlightLog> {
        decode::decode(reader)
    }
}

/// The decoder as the registry holds it.
pub fn decoder() -> Box<dyn Decoder> {
    Box::new(UlogDecoder)
}

/// Decodes a ULog file held in memory (a shorthand for [`Decoder::decode`] on a slice).
pub fn decode_bytes(bytes: &[u8]) -> Result<FlightLog> {
    let mut reader = bytes;
    decode::decode(&mut reader)
}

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
//! it has), and its records are freed before the next topic. Topics are cut largest first and
//! their chunks grow to 4 MiB, so the records a topic frees hold the columns of the topics cut
//! after it (the channels keep the log's order). Definitions are parsed once, at
//! the byte level (delimiters found eight bytes at a time), and shared; channel names are
//! built once while flattening. Info values and parameters are gathered in a buffer and the
//! maps built in bulk (PX4 writes parameters sorted, so one insert each cost a walk down the
//! tree). Nothing is allocated per sample or hashed per message. Bytes already in memory
//! ([`decode_bytes`], [`Decoder::decode_bytes`], which the registry and the server use for a
//! stored log) are parsed in place; a reader goes through a read window of at most 256 KiB.
//!
//! Most of the cost is the output itself. The channels of one topic instance share one time
//! vector ([`sysid_core::Times`]), so `sample.ulg` (4.05 MB) decodes to 7.1 MB and a 100 MB
//! log to 178 MB: 1.8 bytes out per byte in, where pyulog keeps the raw records (about 1x).
//! On this machine (a VM: a page fault costs 1.5-2.5 us) memory fresh from the kernel costs
//! about as much as the decoding, so the `sysid` and `sysid-server` binaries use mimalloc as
//! their global allocator, which reuses freed memory (as do the `ulog_decode` example and the
//! criterion bench, so they measure what users run). It is built with `no_thp`: with
//! transparent huge pages (`madvise` mode here) a 100 MB decode took 0.11 s or 0.6-0.8 s from
//! run to run (the kernel clearing fresh 2 MiB pages), against a steady 0.16-0.17 s with
//! 4 KiB pages.
//!
//! `ROUNDS=5 bench/ulog_vs_pyulog.sh` (2026-12-13 14:52 UTC, commit `4498087`, 2 cores, load
//! average 0.66 at the start and 1.04 at the end, nothing else running), against
//! `pyulog.ULog(path)` (1.3.0) measured in the same run:
//!
//! | log | MB | from memory: MB/s | ratio | from disk: MB/s (CPU) | ratio | pyulog MB/s | peak RSS |
//! |---|---|---|---|---|---|---|---|
//! | sample.ulg | 4.05 | 2177 | 40.7x | 1292 | 23.9x | 53.5 | 13.7 MB |
//! | sample_appended_multiple.ulg | 0.49 | 1618 | 36.1x | 1091 | 23.7x | 44.8 | 4.6 MB |
//! | sample_log_small.ulg | 0.92 | 1464 | 31.8x | 1151 | 24.8x | 46.0 | 5.8 MB |
//! | sample_logging_tagged_and_default_params.ulg | 1.94 | 1644 | 27.8x | 1210 | 20.3x | 59.1 | 9.0 MB |
//! | sample_px4_events.ulg | 1.56 | 1453 | 34.3x | 1053 | 25.2x | 42.4 | 7.8 MB |
//! | sample.ulg's data x25 (one log, fresh process) | 100.47 | | | 617 | 11.2x | 55.0 | 209 MB |
//!
//! - **From memory** is the criterion bench (`benches/decode.rs`): one process decoding the
//!   file at least 100 MB worth per iteration, median of 10, wall clock, against pyulog's
//!   wall-clock rate. This is the measure issue 3 sets (25x): met on all five logs, in this
//!   run and in the two before it on this session's commits (26.3x-40.4x and 26.6x-39.7x,
//!   the lowest always `sample_logging_tagged_and_default_params.ulg`).
//! - **From disk** is the `ulog_decode` example streaming the file through a 64 KiB
//!   `BufReader` as `sysid` does, at least 100 MB per process, CPU time, median of 5
//!   interleaved rounds. It is noisier: the same binary run again in the same rounds gave
//!   25.3x, 18.4x, 24.8x, 20.9x and 24.6x, and the run before (commit `169a68d`) 30.4x, 23.6x,
//!   23.0x, 20.2x and 27.1x. The read system calls are about 10% of it.
//! - **The 100 MB log in a fresh process** is bound by the output: allocating and writing its
//!   178 MB of f64 vectors alone, nothing read or decoded (`ulog_decode --floor`), took 78 ms
//!   of CPU, so pyulog / floor = 23.8x (26.1x and 25.4x in the runs before) is the most any
//!   decoder returning f64 channels can reach there on this machine. The decode takes about
//!   2.1 times the floor. The only way past it is typed columns (f32 channels as f32) in
//!   [`sysid_core::Channel`], a change to the core contract.
//!
//! Peak RSS is the whole example process (about 2 MB with no log). On the 100 MB log it is
//! 2.1x the file, of which the returned channels are 1.8x (178 MB; cutting topics in file
//! order with 64 KiB chunks it was 2.7x); pyulog needs 94 MB above its import there.
//!
//! Where the time goes on the small logs (`perf`, from memory, on
//! `sample_logging_tagged_and_default_params.ulg`): cutting records into columns 38% (the
//! output: about 3 cycles a value, bound by writing 3.7 MB of fresh cache lines), copying
//! records 11-13%, allocation about 10% (one vector per channel: this log has 2181), the read
//! loop with the data messages 10%, parsing and flattening definitions 7%.
//!
//! Tried and dropped:
//! - keeping only the offsets of the records when the input is in memory (no copy): slower on
//!   three of the five logs and by 40% on the 100 MB log, because the records of one topic lie
//!   scattered over the file, so cutting them into columns missed the cache at every record;
//! - converting each topic's records to columns a block at a time during the pass (no raw
//!   records kept, columns grown by doubling): a quarter fewer page faults on the 100 MB log,
//!   but slower on every repeated decode (reallocation copies);
//! - reading a file whole and decoding it in place instead of streaming it: no faster beyond
//!   the noise on the small logs, slower on the 100 MB log (another 100 MB of fresh memory);
//! - parsing a definition in one byte-by-byte pass with a state per field (slower than the
//!   slice splits it replaced: a branch per byte).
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

    fn decode_bytes(&self, bytes: &[u8], _options: &DecodeOptions) -> Result<FlightLog> {
        decode::decode_slice(bytes)
    }
}

/// The decoder as the registry holds it.
pub fn decoder() -> Box<dyn Decoder> {
    Box::new(UlogDecoder)
}

/// Decodes a ULog file held in memory, as [`Decoder::decode_bytes`] does.
///
/// The same log as [`Decoder::decode`] on a reader of the same bytes, but messages are read
/// where they lie instead of through a read window.
pub fn decode_bytes(bytes: &[u8]) -> Result<FlightLog> {
    decode::decode_slice(bytes)
}

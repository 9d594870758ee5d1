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
//! the byte level (delimiters found eight bytes at a time), and shared; channel names are
//! built once while flattening. Info values and parameters are gathered in a buffer and the
//! maps built in bulk (PX4 writes parameters sorted, so one insert each cost a walk down the
//! tree). Nothing is allocated per sample or hashed per message.
//!
//! Most of the cost is the output itself. The channels of one topic instance share one time
//! vector ([`sysid_core::Times`]), so `sample.ulg` (4.05 MB) decodes to 7.1 MB and a 100 MB
//! log to 178 MB: 1.8 bytes out per byte in (3.3 before the time vector was shared), where
//! pyulog keeps the raw records (about 1x). With glibc's malloc a log gets much of that memory
//! fresh from the kernel, and on this machine (a VM: a page fault costs 1.5-2.5 us, with
//! memory-cgroup accounting) the page faults cost about as much as the decoding. So the `sysid`
//! and `sysid-server` binaries use mimalloc as their global allocator, which reuses freed memory
//! (as do the `ulog_decode` example and the criterion bench, so they measure what users run).
//! It is built with `no_thp`: with transparent huge pages (`madvise` mode here) a 100 MB decode
//! took 0.11 s or 0.6-0.8 s from run to run (the kernel clearing fresh 2 MiB pages, 88% of the
//! slow runs), against a steady 0.16-0.17 s with 4 KiB pages and with glibc. The
//! `ulog_output_floor` bench (allocate and write the same vectors, decode nothing) bounds the
//! throughput from above.
//!
//! `ROUNDS=3 CRITERION=0 bench/ulog_vs_pyulog.sh` (2026-12-13 12:58, commit `9891090`, 2
//! shared cores, load average 2.0-2.5 with another engineer's bench running): CPU time per
//! decode streaming the file from disk as `sysid` does, at least 100 MB per process, median of
//! 3 interleaved rounds, against `pyulog.ULog(path)` (1.3.0, best of 3 in one process, CPU
//! time). The "b860215" column is the same script before the fixed costs below were cut (5
//! rounds, load 1.6-2.6); the "glibc" column the script on commit `d67de95`, before mimalloc
//! (ratio with glibc's defaults / with
//! `GLIBC_TUNABLES=glibc.malloc.trim_threshold=2000000000:glibc.malloc.mmap_threshold=2000000000`,
//! which keeps freed memory).
//!
//! | log | MB | MB/s | pyulog MB/s | ratio | b860215 | glibc | peak RSS |
//! |---|---|---|---|---|---|---|---|
//! | sample.ulg | 4.05 | 886 | 47.9 | 25.2x | 28.7x | 18.9x / 29.7x | 14.6 MB |
//! | sample_appended_multiple.ulg | 0.49 | 720 | 37.3 | 27.3x | 21.0x | 16.6x / 13.3x | 4.7 MB |
//! | sample_log_small.ulg | 0.92 | 1005 | 39.2 | 26.7x | 21.6x | 14.8x / 18.6x | 5.7 MB |
//! | sample_logging_tagged_and_default_params.ulg | 1.94 | 1011 | 50.2 | 20.6x | 20.4x | 13.2x / 16.1x | 9.2 MB |
//! | sample_px4_events.ulg | 1.56 | 719 | 37.1 | 23.6x | 24.8x | 18.0x / 22.7x | 7.7 MB |
//! | sample.ulg's data x25 (one log) | 100.47 | 414 | 46.7 | 8.9x | 9.7x | 8.5x | 274 MB |
//!
//! The load made this run noisy (MB/s and ratios are medians taken separately, so they do not
//! divide; a run 8 minutes earlier gave 17.9x, 25.0x, 23.8x, 20.9x, 25.5x and 9.4x, its
//! `sample.ulg` figure pulled down by a few slow decodes). The fairer comparison is an A/B of
//! the example built on `52ed6b8` and on `9891090`, alternated 5 times on the same machine
//! (`--repeat 300`, least CPU time per decode of the 5): `sample_appended_multiple.ulg`
//! 551 -> 423 us (1.30x), `sample_log_small.ulg` 928 -> 810 us (1.15x),
//! `sample_logging_tagged_and_default_params.ulg` 1547 -> 1432 us (1.08x),
//! `sample_px4_events.ulg` 1369 -> 1293 us (1.06x), `sample.ulg` 2456 -> 2505 us (unchanged
//! within the noise: its time is the columns). From memory (criterion, one process decoding at
//! least 100 MB per iteration, wall clock, against pyulog's wall-clock rate in the earlier run)
//! the ratios were 35.1x (`sample.ulg`), 27.5x, 26.9x, 23.9x and 27.0x (33.2x, 23.0x, 25.2x,
//! 22.7x and 26.5x on `b860215`), and the output floor 226x. In a 5-round A/B of the example
//! built with glibc's malloc and with mimalloc, interleaved on the same machine, mimalloc was
//! 1.23-1.52x faster on the five logs and 1.07x on the 100 MB log. The small logs vary by about
//! 20% from run to run (pyulog too: 37.3-51.6 MB/s from run to run).
//!
//! Peak RSS is the whole `ulog_decode` example process (about 2 MB with no log; mimalloc adds
//! 1-3 MB on the small logs). On the 100 MB log it is 2.7x the file (as with glibc), of which
//! the returned channels are 1.8x (178 MB); pyulog needs 94 MB above its import there.
//!
//! So the goal of issue 3, 25x pyulog, is met from disk by CPU time on `sample.ulg`,
//! `sample_appended_multiple.ulg` and `sample_log_small.ulg` in this run and from memory on
//! all five logs but `sample_logging_tagged_and_default_params.ulg` (23.9x); it is missed by
//! up to a fifth on that log and `sample_px4_events.ulg` from disk, and by 2.8x on the 100 MB
//! log in a fresh process. What is left there: in a fresh process the 100 MB log's 66 k page
//! faults are about 60% of its CPU time (`perf stat`: 0.09-0.13 of 0.15-0.17 s in the kernel;
//! huge pages would cut the faults but are erratic here, above). On the small logs (`perf` on
//! 3000 decodes of `sample_appended_multiple.ulg` after the changes): cutting records into
//! columns 17% (the output), the read loop with the data messages 12%, copying records
//! (`memmove`) 10%,
//! reading the file in the kernel 11%, parsing definitions 7% (was 10-13%), allocation about
//! 10%, UTF-8 checks 4%, the info and parameter maps under 2% (was about 12%).
//! Converting each topic's records to columns a block at a time during the pass (no raw
//! records kept, columns grown by doubling) was tried: it removed a quarter of the page
//! faults on the 100 MB log but was slower on every repeated decode (reallocation copies,
//! glibc's dynamic mmap threshold), so the records stay. Also tried and dropped: parsing a
//! definition in one byte-by-byte pass with a state per field (slower than the slice splits it
//! replaced: a branch per byte), and growing the read window into a new buffer that takes only
//! the unread bytes (no difference beyond the noise).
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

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
//! message first. Measured on `sample.ulg` (4.1 MB, 13.2 MB of channel data), streamed from
//! the file: 15 MB peak RSS above the baseline.
//!
//! Appended data: the flag-bits message may name offsets where appended sections start (crash
//! dumps); as in pyulog, a message running over such an offset is dropped and reading goes on
//! at the offset. Unlike pyulog, subscriptions stay valid across sections (pyulog forgets
//! them, so it would drop data messages in appended sections; PX4 appends info messages only).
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

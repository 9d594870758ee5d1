//! `sysid-format-tlog`: the MAVLink telemetry log (`.tlog`) decoder plugin.
//!
//! What it is: a streaming decoder of the telemetry logs ground stations (Mission Planner,
//! QGroundControl, MAVProxy) save, into a [`sysid_core::FlightLog`], implementing
//! [`sysid_core::Decoder`] with id `tlog`. Frames are decoded against the `mavlink` crate's
//! `ardupilotmega` dialect (which includes `common`). It reads through a fixed 64 KiB buffer,
//! so memory is that buffer, one record (at most 288 bytes), two 64 Ki-entry look-up tables
//! and the decoded channels; nothing is allocated from a length the file states. It agrees with pymavlink's
//! `mavutil.mavlink_connection` on message counts, field sums, parameters, texts and modes of
//! the reference tlog (`tests/pymavlink_agreement.rs`).
//!
//! What it is not: no writer, no Mission Planner text timestamps (`planner_format`), no
//! MAVLink 2 signature verification (signed frames are read, their signature is not checked),
//! no units (the crate does not expose the XML units), no dialect but `ardupilotmega`.
//!
//! # The format
//!
//! A tlog is a sequence of records, each an 8-byte **big-endian** timestamp (µs since the Unix
//! epoch, the ground station's receive time) followed by one MAVLink frame:
//!
//! | frame | bytes |
//! |---|---|
//! | MAVLink 1 | `FE len seq sysid compid msgid payload[len] crc16` |
//! | MAVLink 2 | `FD len incompat compat seq sysid compid msgid[3] payload[len] crc16 [signature 13]` |
//!
//! The CRC (X.25) covers header and payload and is seeded with the message's CRC extra byte,
//! so it also checks that the sender's definition of the message is the dialect's. A MAVLink 2
//! payload may be cut after its last non-zero byte; the rest reads as zeros.
//!
//! # Detection
//!
//! A tlog has no magic number; [`sniff`] recognises its structure: the file starts with a
//! timestamp between 2000 and 2100, a start byte `FE` or `FD`, and a frame that fits, and the
//! head holds three such records back to back (fewer only when the whole file is shorter), at
//! least one of a known message with a matching CRC. ULog and DataFlash files fail at the
//! first timestamp (their magic bytes read as a date after 2100).
//!
//! # Channels
//!
//! - Names: `MESSAGE/field` as the MAVLink XML spells them (`ATTITUDE/roll`, `RAW_IMU/xacc`,
//!   `HEARTBEAT/type`), array elements as `field[i]` (`ATTITUDE_QUATERNION/repr_offset_q[0]`).
//! - Time: the tlog timestamp, in seconds from the first record's (the log's origin); the
//!   message's own `time_boot_ms` / `time_usec` remain channels. Channels whose stamps do not
//!   strictly increase (a ground station stamping two frames in the same µs) are kept as
//!   logged and named in one warning.
//! - Values: numbers as sent; enum and bitmask fields as their integer values. Not channels:
//!   `char[N]` text fields, `uint8_t`/`int8_t` arrays longer than 32 (opaque byte payloads:
//!   FTP, RTCM, tunnels, serial pass-through), and the STATUSTEXT and PARAM_VALUE messages,
//!   which go to metadata.
//! - **Several systems or components.** The *vehicle* is the source (system id, component id)
//!   of the first HEARTBEAT whose `autopilot` is not `MAV_AUTOPILOT_INVALID` and whose `type`
//!   is not `MAV_TYPE_GCS`; without one, the source with the most messages among those that
//!   sent no HEARTBEAT at all (with a warning); a source whose HEARTBEAT says it is a ground
//!   station or a non-autopilot component is never the vehicle. The vehicle's messages are
//!   `MESSAGE/field`; every other source's (ground station, gimbal, companion computer, a
//!   second vehicle) are kept as `MESSAGE[sysid:compid]/field`, e.g.
//!   `RC_CHANNELS_OVERRIDE[255:190]/chan1_raw`. (The brackets hold a source, not an instance
//!   number, so `FlightLog::channel`'s `[0]` fallback does not apply to them.)
//!
//! # Metadata
//!
//! - `start_time`: the first record's timestamp, RFC 3339 UTC with µs.
//! - `vehicle`: the vehicle's AUTOPILOT_VERSION `uid2` (hex), else its `uid` (hex), else
//!   `mavlink-sysid-<sysid>`.
//! - `info`: `sysid`, `compid`, `mav_type` and `autopilot` (enum names, e.g.
//!   `MAV_TYPE_QUADROTOR`), `mavlink` (`1`, `2` or `1 and 2`), `sources` (every source with its
//!   message count), and from AUTOPILOT_VERSION `flight_sw_version` (`4.6.2 (official)`),
//!   `os_sw_version`, `board_version`, `vendor_id`, `product_id`, `flight_custom_version`,
//!   `uid`, `uid2`.
//! - `parameters`: the vehicle's PARAM_VALUE `param_id` -> `param_value`, the last value
//!   winning. PX4 (autopilot 12) sends integer parameters byte-wise in the float: they are
//!   read back as integers; ArduPilot sends every type converted to float.
//! - `messages`: STATUSTEXT of the vehicle's system (any component), level the severity name
//!   (`INFO`, `WARNING`, ...), MAVLink 2 chunked texts joined.
//! - `modes`: HEARTBEAT `custom_mode` changes of the vehicle as segments; ArduCopter names
//!   (`STABILIZE`, `LOITER`, ...) when the autopilot is ArduPilot and the type a multirotor or
//!   helicopter, the number as text otherwise.
//!
//! # Damage
//!
//! Empty input, or a first record that is not one (timestamp, start byte, frame structure), is
//! an [`Error::Decode`](sysid_core::Error::Decode) naming `tlog` and byte 0. Inside the file:
//!
//! - a frame whose CRC does not match is skipped and counted, and the decoder scans byte by
//!   byte for the next record of a known message with a good CRC (the length byte of a damaged
//!   frame is not trusted);
//! - a frame of a message id the dialect does not define is stepped over by its length when its
//!   timestamp is within three days of the last good one and a record follows; otherwise it
//!   counts as damage and is scanned past;
//! - a record cut off by the end of the input ends decoding with a warning; everything before
//!   it is kept. When a good record still follows inside the claimed length, the length byte
//!   was damaged instead: the bytes are skipped as damage and decoding goes on.
//!
//! Each kind is one warning with its count and first byte offset. When no record at all could
//! be decoded the damage is an error. The decoder never panics on input (fuzzed, see `fuzz/`).
//!
//! # How the dialect is read
//!
//! Field names, order, types and widths come from the `mavlink` crate's generated structs (in
//! wire order, serialized with `serde`), the widths of enum and `char[N]` fields from its parser
//! (see `layout.rs`); every one of the 301 messages both know agrees with pymavlink's layout.
//! Values are then read from the payload by those offsets rather than through the crate's typed
//! structs, because the typed decode refuses a whole message whose enum field holds a value
//! newer than the crate's XML, where pymavlink (and this decoder) keep the number.

mod crc;
mod decode;
mod frame;
mod layout;
mod meta;
mod source;

use std::collections::BTreeMap;
use std::io::Read;

use sysid_core::Result;
use sysid_core::log::{DecodeOptions, Decoder, FlightLog};

/// The decoder id.
pub const ID: &str = "tlog";

/// A (system id, component id) that sent messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceSummary {
    /// MAVLink system id.
    pub sysid: u8,
    /// MAVLink component id.
    pub compid: u8,
    /// Good frames it sent.
    pub messages: u64,
    /// `MAV_TYPE` of its first autopilot HEARTBEAT, if it sent one.
    pub mav_type: Option<u8>,
    /// `MAV_AUTOPILOT` of that HEARTBEAT.
    pub autopilot: Option<u8>,
}

/// What the decoder skipped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Damage {
    /// Frames whose CRC did not match.
    pub bad_crc: u64,
    /// Frames of message ids the dialect does not define, stepped over by their length.
    pub unknown_id: u64,
    /// Bytes skipped while looking for the next good record (bad-CRC frames included).
    pub skipped_bytes: u64,
    /// The input ended inside a record.
    pub truncated_tail: bool,
}

/// A decoded tlog plus what the decoder saw.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedTlog {
    /// The flight log.
    pub log: FlightLog,
    /// Good frames per message name, all sources together (STATUSTEXT and PARAM_VALUE
    /// included); unknown ids as `UNKNOWN_<id>`.
    pub message_counts: BTreeMap<String, u64>,
    /// Every source in the order it first appeared.
    pub sources: Vec<SourceSummary>,
    /// (sysid, compid) taken as the vehicle.
    pub vehicle: Option<(u8, u8)>,
    /// What was skipped.
    pub damage: Damage,
}

/// The tlog decoder.
#[derive(Debug, Clone, Copy, Default)]
pub struct TlogDecoder;

impl TlogDecoder {
    /// Decodes a whole tlog and also returns counts, sources and damage.
    ///
    /// # Errors
    /// [`sysid_core::Error::Decode`] when the input is empty, does not start with a tlog
    /// record, or holds no decodable record; [`sysid_core::Error::Io`] when reading fails.
    pub fn decode_log(&self, reader: &mut dyn Read) -> Result<DecodedTlog> {
        decode::decode(reader)
    }
}

/// Records that must follow one another at the start of the head.
const SNIFF_RECORDS: usize = 3;
/// Heads at least this long are not the whole file (the registry passes up to 4 KiB).
const SNIFF_HEAD: usize = 4096;

/// True when `head` starts with tlog records: see the crate documentation, *Detection*.
pub fn sniff(head: &[u8]) -> bool {
    let mut at = 0;
    let mut records = 0;
    let mut verified = false;
    while records < SNIFF_RECORDS {
        let Some((f, crc_checked)) = frame::check(&head[at..]) else {
            break;
        };
        verified |= crc_checked;
        records += 1;
        at += f.total;
    }
    let whole_file = head.len() < SNIFF_HEAD && at == head.len();
    verified && (records >= SNIFF_RECORDS || (records > 0 && whole_file))
}

impl Decoder for TlogDecoder {
    fn id(&self) -> &'static str {
        ID
    }

    fn summary(&self) -> &'static str {
        "MAVLink telemetry log (.tlog): timestamped MAVLink 1/2 frames, ardupilotmega dialect"
    }

    fn sniff(&self, head: &[u8]) -> bool {
        sniff(head)
    }

    fn decode(&self, reader: &mut dyn Read, _options: &DecodeOptions) -> Result<FlightLog> {
        Ok(self.decode_log(reader)?.log)
    }
}

/// The decoder as the plugin registry holds it.
pub fn decoder() -> Box<dyn Decoder> {
    Box::new(TlogDecoder)
}

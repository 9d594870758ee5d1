//! `sysid-format-dataflash`: the ArduPilot DataFlash (`.bin`) decoder plugin.
//!
//! What it is: a streaming decoder of ArduPilot's binary DataFlash logs into a
//! [`sysid_core::FlightLog`], implementing [`sysid_core::Decoder`] with id `dataflash`. It reads
//! through a fixed 64 KiB buffer, so memory is that buffer, the largest record and the decoded
//! channels; nothing is allocated from a length the file states. It agrees with pymavlink's
//! `DFReader` (2.4.50) on message counts and field values of the two reference logs (see
//! `tests/pymavlink_agreement.rs`).
//!
//! What it is not: no writer, no text (`.log`) DataFlash, no MAVLink telemetry (`.tlog`), no
//! GPS-interpolated clock (times are the autopilot's time since boot).
//!
//! # The format
//!
//! A log is a sequence of records `A3 95 <type> <body>`. Type 128 (FMT, 89 bytes, layout `BBnNZ`)
//! defines the other types: type number, record length, 4-character name, format string (one
//! character per field) and comma-separated column names. Modern logs add UNIT (unit id ->
//! label), MULT (multiplier id -> factor) and FMTU (per type: one unit id and one multiplier id
//! per column; unit `#` marks the instance column).
//!
//! | char | read as | value |
//! |---|---|---|
//! | `b` `B` `h` `H` `i` `I` `q` `Q` | int8, uint8, int16, uint16, int32, uint32, int64, uint64 | as is |
//! | `f` `d` `g` | float32, float64, float16 | as is |
//! | `c` `C` | int16, uint16 | / 100 |
//! | `e` `E` | int32, uint32 | / 100 |
//! | `L` | int32 latitude/longitude | / 1e7 (degrees) |
//! | `M` | uint8 flight mode | as is |
//! | `n` `N` `Z` | char\[4\], char\[16\], char\[64\] | text: not a channel |
//! | `a` | int16\[32\] | 32 channels `Field[0]` .. `Field[31]` |
//!
//! # Channels
//!
//! - Names: `MSG/Field`, or `MSG[i]/Field` for a message with an instance column: the FMTU `#`
//!   column; in old logs without FMTU, an integer column named `I` or `Instance` (e.g. log171's
//!   `UBX1[0]/jamInd`). Old logs that number instances in the message name keep those names
//!   (`IMU`, `IMU2`, `IMU3`), as pymavlink does. The instance column itself is not a channel.
//!   Should two message types carry one name (a damaged log), the second one's channels are
//!   named `MSG#<type>/Field` rather than mixed into the first one's.
//! - Time: `TimeUS / 1e6` or `TimeMS / 1e3` seconds since boot; old GPS records, whose `TimeMS`
//!   is the GPS time of week, use their `T` column (ms since boot) and keep `GPS/TimeMS` as a
//!   channel. The time column is not a channel. **Records without a time field (old `PARM`,
//!   `EV`, `D32`, ...) take the time of the last timed record before them (0 before the first).**
//!   Channels whose stamps do not strictly increase are reported in one warning.
//! - Values are what pymavlink returns: the format-character scaling above applied, **FMTU
//!   multipliers not applied** (pymavlink's `DFReader` does not apply them either). The
//!   multiplier is carried in [`Channel::unit`](sysid_core::Channel::unit) instead, as pymavlink
//!   does: `cm` for metres with multiplier 0.01, `µs`, or `1e-07 deg` where no SI prefix fits.
//!   [`DataflashOptions::apply_multipliers`] multiplies the values instead and keeps the base
//!   unit. Old logs have no units.
//! - Not channels: text fields; FMT, FMTU, UNIT, MULT; PARM (it goes to parameters).
//! - [`sysid_core::DecodeOptions`] has nothing for this format (it is self-describing) and is
//!   ignored; [`DataflashOptions`] holds the DataFlash choices.
//!
//! # Metadata
//!
//! - `parameters`: every PARM `Name` -> `Value` (the last value wins, as in pymavlink).
//! - `messages`: every MSG `Message`, with its time; no level (ArduPilot logs none).
//! - `modes`: MODE records (`ModeNum`, else `Mode`) as segments, consecutive repeats merged, the
//!   last one ending at the log's last time stamp. ArduCopter names (`STABILIZE`, `LOITER`, ...)
//!   when the vehicle is a copter; the number as text when it is not, or the number is unknown.
//! - `info`: `firmware` (the banner, e.g. `ArduCopter V4.6.2 (1ebd4d99)`), `vehicle_type`
//!   (from the banner or VER `BU`), `os`, `board` and `board_uid` (from the start-up line
//!   `Pixhawk4 0047002B 34385105 36363539`), `frame`, `sysid_thismav`, and `ver.*` from VER.
//! - `vehicle`: `"<board> <uid>"` from that line (the flight controller's unique id), else
//!   `SYSID_THISMAV=<n>`, else none.
//! - `start_time`: UTC of t = 0 (boot) from the first GPS record with a 3D fix and a GPS week,
//!   as ISO 8601 with milliseconds.
//!
//! # Damage
//!
//! Empty input, a file shorter than a record header, or one that does not start with `A3 95`
//! is an [`Error::Decode`](sysid_core::Error::Decode) naming `dataflash` and byte 0. Inside the
//! file, bytes that do not start a decodable record (no header, unknown type, a type whose FMT is
//! inconsistent) are skipped one by one until the next header, as pymavlink does, with a warning
//! giving the byte offset and the number of bytes skipped. A record cut off by the end of the
//! file ends decoding with a warning; everything before it is kept. When no record at all could
//! be decoded the damage is an error. The decoder never panics on input (fuzzed, see `fuzz/`).
//!
//! # Why not the `ardupilot-binlog` crate
//!
//! `ardupilot-binlog` 0.2.0 was evaluated and not used: it allocates a payload vector and one
//! value per field for every record (slow), does not read FMTU/UNIT/MULT (no units, no instance
//! fields), leaves `L` unscaled, stops silently after 256 consecutive bad records and at a
//! truncated record (no warning, no offset), loses up to two bytes of a header when resyncing,
//! and computes `msg_len - 3` on an untrusted length (underflow on a corrupt FMT).

mod decode;
mod format;
mod meta;
mod source;

use std::collections::BTreeMap;
use std::io::Read;

use sysid_core::Result;
use sysid_core::log::{DecodeOptions, Decoder, FlightLog};

/// The decoder id.
pub const ID: &str = "dataflash";

/// Choices specific to DataFlash; the defaults agree with pymavlink.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DataflashOptions {
    /// Multiply values by their FMTU multiplier and report the base unit (`m` rather than
    /// `cm`). Off by default: pymavlink returns values without it. Format-character scaling
    /// (`c`, `C`, `e`, `E`, `L`) is always applied.
    pub apply_multipliers: bool,
}

/// Per message type, what the decoder saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageType {
    /// Message name from its FMT record.
    pub name: String,
    /// Records decoded.
    pub count: u64,
    /// Column used as time (`TimeUS`, `TimeMS`, `T`), if any.
    pub time_field: Option<String>,
    /// Column used as instance, if any.
    pub instance_field: Option<String>,
}

/// A decoded log plus what the decoder saw per message type.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedLog {
    /// The flight log.
    pub log: FlightLog,
    /// Message types by name (FMT included).
    pub message_types: BTreeMap<String, MessageType>,
}

/// The DataFlash decoder.
#[derive(Debug, Clone, Default)]
pub struct DataflashDecoder {
    options: DataflashOptions,
}

impl DataflashDecoder {
    /// A decoder with pymavlink-compatible defaults.
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder with the given options.
    pub fn with_options(options: DataflashOptions) -> Self {
        DataflashDecoder { options }
    }

    /// Decodes a whole log and also returns per-message-type counts.
    ///
    /// # Errors
    /// [`sysid_core::Error::Decode`] when the input is empty, does not start with a DataFlash
    /// record header, or holds no decodable record; [`sysid_core::Error::Io`] when reading fails.
    pub fn decode_log(&self, reader: &mut dyn Read) -> Result<DecodedLog> {
        decode::decode(reader, &self.options)
    }
}

/// True when `head` starts with an FMT record header (`A3 95 80`), as every ArduPilot log does.
pub fn sniff(head: &[u8]) -> bool {
    head.starts_with(&[format::HEAD1, format::HEAD2, format::FMT_TYPE])
}

impl Decoder for DataflashDecoder {
    fn id(&self) -> &'static str {
        ID
    }

    fn summary(&self) -> &'static str {
        "ArduPilot DataFlash binary log (.bin): FMT/FMTU self-described, TimeUS or TimeMS"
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
    Box::new(DataflashDecoder::new())
}

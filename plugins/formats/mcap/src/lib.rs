//! `sysid-format-mcap`: the MCAP decoder plugin (decoder id `mcap`) and an MCAP writer.
//!
//! What it is: a reader of [MCAP] files that turns numeric message fields into
//! [`sysid_core::FlightLog`] channels, for three message encodings — `json`, `protobuf`
//! (decoded from the schema's `FileDescriptorSet` at run time) and ROS 2 `cdr` with `ros2msg`
//! schemas — and [`write_mcap`], which writes any `FlightLog` as an MCAP file with protobuf or
//! JSON messages, so a real ULog or DataFlash flight becomes a real MCAP flight log. Records are
//! parsed with the `mcap` crate.
//!
//! What it is not: no `ros1`, `cbor`, `msgpack` or `flatbuffer` messages (such topics are
//! skipped with a warning), no `ros2idl` schemas, no attachments, no streaming from a
//! non-seekable source: [`sysid_core::Decoder::decode`] reads the whole file into memory
//! (memory is bounded by the file size, see below), because summary-indexed reading needs
//! random access.
//!
//! # Reading
//!
//! Detection is by content: the file starts with the magic bytes `89 4D 43 41 50 30 0D 0A`.
//! When the file has a summary with chunk indexes, chunks are visited through the index (in
//! file order); a damaged chunk, or an index entry overlapping another chunk, is skipped with a
//! warning and the other chunks still decode. Without a summary, when the summary is damaged
//! (framing or CRC), or when its statistics count messages outside the indexed chunks
//! (without statistics the index is trusted), the data section is read from the start; damage
//! there (a truncated file, a length pointing past the end) ends the reading with a warning
//! that names the byte offset, keeping every message before it, also the messages of a chunk
//! cut short. A file with nothing decodable before the damage is an error naming the offset.
//! A message that does not decode (a CDR payload shorter than its schema, a sequence longer
//! than the bytes left, invalid JSON) is skipped and counted in a warning per topic.
//!
//! | MCAP | FlightLog |
//! |---|---|
//! | numeric field `f.g` of topic `/t` | channel `/t/f.g`; array elements `f[3]`; nested types `outer.inner` |
//! | arrays (fixed, bounded, sequences, repeated, JSON) | `f[i]` for the indices present, at most [`ARRAY_CAP`] (64) per array; longer arrays warn once per topic |
//! | bools | 0 / 1 |
//! | strings, bytes | not channels |
//! | `log_time` (ns) | channel time in s from the log's first stamp, `(log_time - origin) / 1e9` in integer nanoseconds (exact; the origin goes to `metadata.origin_ns` and, for epoch stamps, `metadata.origin` in RFC 3339); or `header.stamp` `sec * 1e9 + nanosec` with [`TimeSource::HeaderStamp`], the same way |
//! | ROS 2 `rcl_interfaces/msg/Log` topics (`/rosout`) | `metadata.messages` (`[name] msg`, level `DEBUG`..`FATAL`), no channels |
//! | header `profile`, `library` | `metadata.info["mcap.profile"]`, `["mcap.library"]` |
//! | metadata record `name` | `metadata.info["mcap.metadata.name.key"]` |
//! | first `log_time` when it is after 2000-01-01 as ns since the epoch | `metadata.start_time` (µs since the epoch) |
//!
//! Channels come in MCAP channel-id order, fields in the order first met (JSON keys sorted).
//! The `header.stamp` fields are channels too. [`sysid_core::DecodeOptions`] has nothing that
//! applies to MCAP; [`McapOptions`] (through [`decoder_with`]) chooses the time source.
//!
//! Samples of a channel are sorted by time where the file has them out of order, and a sample
//! repeating the previous time stamp is dropped (warned): channels have strictly increasing
//! times. So a source log whose channels repeat time stamps (the DataFlash decoder warns about
//! such records) comes back from a round trip without the repeats. Two fields with the same full name (a JSON key `a.b` next to an object `a` with key
//! `b`) get `#2` appended, with a warning.
//!
//! Memory: the file's bytes, one decompressed chunk at a time (all chunks together may
//! decompress to at most 64 times the file size, at least 16 MiB; a chunk beyond that is
//! refused with a warning), and the samples, which are capped at 16 per byte of file plus 4 Mi
//! (16 bytes each; [`McapOptions::max_samples`] sets another cap); a file needing more stops
//! decoding there with a warning.
//!
//! # Writing
//!
//! [`write_mcap`] groups channels into topics by the part of the name before the last `/`
//! (`IMU[0]/GyrX` -> topic `IMU[0]`, field `GyrX`; names without `/`, and names like `/x`,
//! go to topic `/`).
//! Channels of one topic with the same time vector become one message per time stamp;
//! channels of that topic with a different time vector go to a second topic `IMU[0]#2` (then
//! `#3`, ...). One MCAP channel per topic, with a schema: a `jsonschema`
//! (`{"type":"object","properties":{...}}`) for [`Encoding::Json`], where the keys are the raw
//! field names and non-finite values are the strings `"NaN"`, `"Infinity"`, `"-Infinity"`; or
//! for [`Encoding::Protobuf`] a generated proto3 `FileDescriptorSet` with one `double` field
//! per channel (field names made into identifiers, the original name in `json_name`). Chunks
//! are zstd-compressed. `log_time = round(t * 1e9)` ns; when a log has times before 0, every
//! time is shifted by the same whole number of nanoseconds so the earliest is 0 (other tools
//! see the shifted times; this decoder shifts back).
//!
//! Every channel of a topic is written in every message, zeros included (protobuf writers
//! usually omit them), so values keep their exact bits.
//!
//! Round trip: decoding a file this crate wrote gives the original channel names exactly
//! (fields with dots or brackets included), in the original order, with units, values equal
//! bit for bit (protobuf) or as f64 (JSON), and times within 1 ns. The channel metadata keys
//! `sysid.prefix` (the name up to and including its last `/`, which need not match the topic:
//! `IMU[0]/` for topic `IMU[0]#2`; decoded names are this prefix followed by the field),
//! `sysid.fields` (the raw field names in field-number order) and `sysid.units` carry what
//! MCAP has no place for; metadata records `sysid.log` (source format, vehicle, start time,
//! time offset), `sysid.info`, `sysid.parameters`, `sysid.modes`, `sysid.messages` and
//! `sysid.channels` (channel order) restore the [`sysid_core::Metadata`]. The decoded
//! `format` is `mcap`; the log's warnings are not stored.
//!
//! [MCAP]: https://mcap.dev/spec

mod cdr;
mod json;
mod proto;
mod read;
mod records;
mod sink;
mod write;

use std::io::Read;

use sysid_core::{DecodeOptions, Decoder, Error, FlightLog, Result};

pub use sink::ARRAY_CAP;
pub use write::{Encoding, WriteSummary, write_mcap};

/// Names this crate writes into MCAP files and reads back.
pub(crate) mod keys {
    /// Channel metadata: the channel-name prefix.
    pub const PREFIX: &str = "sysid.prefix";
    /// Channel metadata: JSON array of the raw field names, in field-number order.
    pub const FIELDS: &str = "sysid.fields";
    /// Channel metadata: JSON object field -> unit.
    pub const UNITS: &str = "sysid.units";
    /// Metadata record: source format, vehicle, start time, time offset.
    pub const LOG: &str = "sysid.log";
    /// Metadata record: `Metadata::info`.
    pub const INFO: &str = "sysid.info";
    /// Metadata record: `Metadata::parameters`.
    pub const PARAMETERS: &str = "sysid.parameters";
    /// Metadata record: `Metadata::modes`.
    pub const MODES: &str = "sysid.modes";
    /// Metadata record: `Metadata::messages`.
    pub const MESSAGES: &str = "sysid.messages";
    /// Metadata record: channel order.
    pub const CHANNELS: &str = "sysid.channels";

    /// Protobuf field number of the `i`-th field (0-based), skipping the reserved
    /// 19000..=19999.
    pub fn field_number(i: usize) -> u32 {
        let n = u32::try_from(i)
            .unwrap_or(u32::MAX - 2000)
            .saturating_add(1);
        if n >= 19_000 { n + 1000 } else { n }
    }
}

/// Where channel times come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum TimeSource {
    /// The message record's `log_time` (ns) / 1e9: the default, always present.
    #[default]
    LogTime,
    /// The message's `header.stamp` (`sec + nanosec * 1e-9`, ROS 2 `std_msgs/Header`); messages
    /// without one fall back to `log_time`, with a warning per topic. On log topics
    /// (`rcl_interfaces/msg/Log`) the message's `stamp`.
    HeaderStamp,
}

/// Options of the MCAP decoder beyond [`DecodeOptions`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct McapOptions {
    /// Where channel times come from.
    pub time_source: TimeSource,
    /// Most samples to keep (16 bytes each) before decoding stops with a warning; `None` for
    /// the default of 16 per byte of file plus 4 Mi.
    pub max_samples: Option<usize>,
}

/// The MCAP decoder; see the crate documentation for the mapping.
#[derive(Debug, Clone, Default)]
pub struct McapDecoder {
    options: McapOptions,
}

impl McapDecoder {
    /// A decoder with the given options.
    pub fn new(options: McapOptions) -> Self {
        McapDecoder { options }
    }

    /// Decodes an MCAP file already in memory.
    pub fn decode_bytes(&self, bytes: &[u8]) -> Result<FlightLog> {
        read::decode(bytes, &self.options)
    }
}

impl Decoder for McapDecoder {
    fn id(&self) -> &'static str {
        "mcap"
    }

    fn summary(&self) -> &'static str {
        "MCAP (json, protobuf and ROS 2 cdr messages)"
    }

    fn sniff(&self, head: &[u8]) -> bool {
        head.starts_with(records::MAGIC)
    }

    fn decode(&self, reader: &mut dyn Read, options: &DecodeOptions) -> Result<FlightLog> {
        let mut bytes = Vec::new();
        reader.read_to_end(&mut bytes).map_err(Error::Io)?;
        if options.header_stamp {
            let opts = McapOptions {
                time_source: TimeSource::HeaderStamp,
                ..self.options.clone()
            };
            return read::decode(&bytes, &opts);
        }
        self.decode_bytes(&bytes)
    }
}

/// The MCAP decoder with default options (times from `log_time`).
pub fn decoder() -> Box<dyn Decoder> {
    Box::new(McapDecoder::default())
}

/// The MCAP decoder with the given options, e.g. times from `header.stamp`.
pub fn decoder_with(options: McapOptions) -> Box<dyn Decoder> {
    Box::new(McapDecoder::new(options))
}

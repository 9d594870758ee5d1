//! Helpers shared by the integration tests: the real files and small MCAP builders.
#![allow(clippy::unwrap_used, dead_code)]

use std::collections::BTreeMap;
use std::io::Cursor;

use mcap::records::MessageHeader;
use sysid_core::FlightLog;
use sysid_format_mcap::{McapDecoder, McapOptions};

/// Bytes of a bundled file in `tests/fixtures/logs/mcap`.
pub fn real(name: &str) -> Vec<u8> {
    let p = format!(
        "{}/../../../tests/fixtures/logs/mcap/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&p).unwrap_or_else(|e| panic!("{p}: {e}"))
}

/// Decodes with default options.
pub fn decode(bytes: &[u8]) -> sysid_core::Result<FlightLog> {
    McapDecoder::default().decode_bytes(bytes)
}

/// Decodes with options.
pub fn decode_with(bytes: &[u8], options: McapOptions) -> sysid_core::Result<FlightLog> {
    McapDecoder::new(options).decode_bytes(bytes)
}

/// Total samples over all channels.
pub fn samples(log: &FlightLog) -> usize {
    log.channels.iter().map(|c| c.len()).sum()
}

/// One topic to write with the mcap crate: (topic, message encoding, schema (name, encoding,
/// data) or none, messages (log_time, payload)).
pub struct Topic<'a> {
    pub topic: &'a str,
    pub encoding: &'a str,
    pub schema: Option<(&'a str, &'a str, Vec<u8>)>,
    pub messages: Vec<(u64, Vec<u8>)>,
}

/// Writes topics with the mcap crate, messages in the given order, topic after topic.
pub fn write(options: mcap::WriteOptions, topics: &[Topic<'_>]) -> Vec<u8> {
    let mut buf = Vec::new();
    {
        let mut w = options.create(Cursor::new(&mut buf)).unwrap();
        let mut ids = Vec::new();
        for t in topics {
            let sid = match &t.schema {
                Some((name, enc, data)) => w.add_schema(name, enc, data).unwrap(),
                None => 0,
            };
            ids.push(
                w.add_channel(sid, t.topic, t.encoding, &BTreeMap::new())
                    .unwrap(),
            );
        }
        for (t, id) in topics.iter().zip(&ids) {
            for (seq, (time, payload)) in t.messages.iter().enumerate() {
                w.write_to_known_channel(
                    &MessageHeader {
                        channel_id: *id,
                        sequence: seq as u32,
                        log_time: *time,
                        publish_time: *time,
                    },
                    payload,
                )
                .unwrap();
            }
        }
        w.finish().unwrap();
    }
    buf
}

/// The footer's summary start set to 0: the same file read as if it had no summary.
pub fn without_summary(bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let footer_body = b.len() - 8 - 20;
    b[footer_body..footer_body + 16].fill(0);
    b
}

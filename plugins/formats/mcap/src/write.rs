//! Writing a [`FlightLog`] as MCAP; the mapping is in the crate documentation.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};
use std::io::{Seek, Write};

use mcap::records::{MessageHeader, Metadata as McapMetadata};
use mcap::{Compression, McapError, WriteOptions};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use sysid_core::{Error, FlightLog, Result};

use crate::keys;

/// Message encoding of a written file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// JSON objects with a `jsonschema` schema.
    Json,
    /// Protobuf messages with a generated proto3 `FileDescriptorSet` schema.
    Protobuf,
}

/// What [`write_mcap`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriteSummary {
    /// MCAP channels (topics) written.
    pub topics: usize,
    /// Message records written.
    pub messages: u64,
    /// Things the user should know (times shifted, empty channels).
    pub warnings: Vec<String>,
}

/// One topic to write: channels sharing a name prefix and a time vector.
struct Group<'a> {
    prefix: &'a str,
    topic: String,
    fields: Vec<&'a str>,
    channels: Vec<usize>,
    /// log_time of each sample (ns, offset applied).
    times: Vec<u64>,
}

/// (prefix including its trailing `/`, field): `IMU[0]/GyrX` -> (`IMU[0]/`, `GyrX`), `/x` ->
/// (`/`, `x`), `u1` -> (``, `u1`). Prefix + field is the name again, whatever it holds.
fn split_name(name: &str) -> (&str, &str) {
    match name.rfind('/') {
        Some(i) => (&name[..=i], &name[i + 1..]),
        None => ("", name),
    }
}

/// `t` seconds as integer nanoseconds, rounding the fraction only: `t` near 1.6e9 s keeps
/// its precision instead of rounding `t * 1e9` in f64.
fn s_to_ns(t: f64) -> i128 {
    let s = t.trunc();
    let frac = t - s;
    (s as i128) * 1_000_000_000 + (frac * 1e9).round() as i128
}

/// Makes a protobuf identifier: letters, digits and `_`, starting with a letter.
fn ident(s: &str, lead: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !out.starts_with(|c: char| c.is_ascii_alphabetic()) {
        out.insert_str(0, lead);
    }
    out
}

fn unique(base: String, taken: &mut HashSet<String>) -> String {
    if taken.insert(base.clone()) {
        return base;
    }
    let mut k = 2;
    loop {
        let c = format!("{base}_{k}");
        if taken.insert(c.clone()) {
            return c;
        }
        k += 1;
    }
}

fn mcap_err(e: McapError) -> Error {
    match e {
        McapError::Io(io) => Error::Io(io),
        McapError::TooManyChannels | McapError::TooManySchemas => Error::data(format!(
            "cannot write MCAP: {e}; the log has too many topics (channel prefixes and time \
             vectors) for one file"
        )),
        other => Error::Internal(format!("the MCAP writer failed: {other}")),
    }
}

/// Writes `log` as an MCAP file to `out` with messages in `encoding`.
///
/// Errors: a channel whose time and value vectors differ in length, a non-finite time, or a
/// time more than 584 years from the earliest (beyond u64 nanoseconds) is refused with
/// [`Error::Data`] naming the channel; writing failures are [`Error::Io`].
pub fn write_mcap<W: Write + Seek>(
    log: &FlightLog,
    out: W,
    encoding: Encoding,
) -> Result<WriteSummary> {
    let mut summary = WriteSummary::default();
    // Times as integer nanoseconds, checked.
    let mut min_ns: i128 = 0;
    let mut ns_of: Vec<Vec<i128>> = Vec::with_capacity(log.channels.len());
    for c in &log.channels {
        if c.time.len() != c.values.len() {
            return Err(Error::data(format!(
                "cannot write MCAP: channel `{}` has {} times but {} values",
                c.name,
                c.time.len(),
                c.values.len()
            )));
        }
        if let Some(t) = c.time.iter().find(|t| !t.is_finite() || t.abs() > 1.8e10) {
            return Err(Error::data(format!(
                "cannot write MCAP: channel `{}` has time {t} s, which MCAP's u64 nanosecond \
                 log_time cannot hold",
                c.name
            )));
        }
        let ns: Vec<i128> = c.time.iter().map(|&t| s_to_ns(t)).collect();
        if let Some(m) = ns.iter().min() {
            min_ns = min_ns.min(*m);
        }
        ns_of.push(ns);
    }
    let offset = -min_ns;
    if offset > 0 {
        summary.warnings.push(format!(
            "the log has times before 0 (earliest {} s); every log_time was shifted by {offset} \
             ns so the earliest is 0 (recorded in the `sysid.log` metadata; sysid shifts back \
             when it reads the file)",
            super::sink::ns_to_s(min_ns)
        ));
    }
    // Group channels: (prefix, identical time vector).
    let mut groups: Vec<Group<'_>> = Vec::new();
    let mut by_key: HashMap<(&str, Vec<u64>), usize> = HashMap::new();
    let mut topics_taken: HashSet<String> = HashSet::new();
    let mut prefix_count: HashMap<&str, usize> = HashMap::new();
    for (ci, c) in log.channels.iter().enumerate() {
        let (prefix, field) = split_name(&c.name);
        let bits: Vec<u64> = c.time.iter().map(|t| t.to_bits()).collect();
        let key = (prefix, bits);
        if let Some(&g) = by_key.get(&key) {
            groups[g].fields.push(field);
            groups[g].channels.push(ci);
            continue;
        }
        let n = prefix_count.entry(prefix).or_insert(0);
        *n += 1;
        // The topic is the prefix without its `/`; `/` when that leaves nothing.
        let base = match prefix.strip_suffix('/').unwrap_or(prefix) {
            "" => "/",
            b => b,
        };
        let mut topic = if *n == 1 {
            base.to_string()
        } else {
            format!("{base}#{n}")
        };
        while !topics_taken.insert(topic.clone()) {
            *n += 1;
            topic = format!("{base}#{n}");
        }
        let mut times = Vec::with_capacity(c.time.len());
        for &ns in &ns_of[ci] {
            let t = u64::try_from(ns + offset).map_err(|_| {
                Error::data(format!(
                    "cannot write MCAP: channel `{}` spans more than u64 nanoseconds allow",
                    c.name
                ))
            })?;
            times.push(t);
        }
        by_key.insert(key, groups.len());
        groups.push(Group {
            prefix,
            topic,
            fields: vec![field],
            channels: vec![ci],
            times,
        });
    }
    drop(ns_of);

    let opts = WriteOptions::new()
        .profile("")
        .library(format!(
            "sysid-format-mcap/{} ({})",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
        .compression(Some(Compression::Zstd));
    let mut w = opts.create(out).map_err(mcap_err)?;

    for rec in metadata_records(log, offset) {
        w.write_metadata(&rec).map_err(mcap_err)?;
    }

    let mut msg_names = HashSet::new();
    let mut channel_ids = Vec::with_capacity(groups.len());
    let mut payloads: Vec<Payload> = Vec::with_capacity(groups.len());
    for g in &groups {
        let mut meta = BTreeMap::new();
        meta.insert(keys::PREFIX.to_string(), g.prefix.to_string());
        meta.insert(
            keys::FIELDS.to_string(),
            serde_json::to_string(&g.fields).map_err(|e| Error::Internal(e.to_string()))?,
        );
        let units: BTreeMap<&str, &str> = g
            .fields
            .iter()
            .zip(&g.channels)
            .filter_map(|(f, &ci)| log.channels[ci].unit.as_deref().map(|u| (*f, u)))
            .collect();
        if !units.is_empty() {
            meta.insert(
                keys::UNITS.to_string(),
                serde_json::to_string(&units).map_err(|e| Error::Internal(e.to_string()))?,
            );
        }
        let (schema_id, message_encoding) = match encoding {
            Encoding::Json => {
                let schema = json_schema(log, g);
                let id = w
                    .add_schema(&g.topic, "jsonschema", schema.as_bytes())
                    .map_err(mcap_err)?;
                payloads.push(Payload::json(&g.fields));
                (id, "json")
            }
            Encoding::Protobuf => {
                let msg = unique(ident(&g.topic, "T_"), &mut msg_names);
                let (full, fds) = proto_schema(&msg, &g.fields);
                let id = w.add_schema(&full, "protobuf", &fds).map_err(mcap_err)?;
                payloads.push(Payload::proto(g.fields.len()));
                (id, "protobuf")
            }
        };
        let cid = w
            .add_channel(schema_id, &g.topic, message_encoding, &meta)
            .map_err(mcap_err)?;
        channel_ids.push(cid);
    }

    // Messages in log-time order across topics.
    let mut heap: BinaryHeap<Reverse<(u64, usize, usize)>> = groups
        .iter()
        .enumerate()
        .filter(|(_, g)| !g.times.is_empty())
        .map(|(gi, g)| Reverse((g.times[0], gi, 0)))
        .collect();
    let mut buf = Vec::new();
    while let Some(Reverse((t, gi, j))) = heap.pop() {
        let g = &groups[gi];
        buf.clear();
        payloads[gi].encode(log, g, j, &mut buf);
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: channel_ids[gi],
                sequence: j as u32,
                log_time: t,
                publish_time: t,
            },
            &buf,
        )
        .map_err(mcap_err)?;
        summary.messages += 1;
        if j + 1 < g.times.len() {
            heap.push(Reverse((g.times[j + 1], gi, j + 1)));
        }
    }
    w.finish().map_err(mcap_err)?;
    summary.topics = groups.len();
    let empty = groups.iter().filter(|g| g.times.is_empty()).count();
    if empty > 0 {
        summary.warnings.push(format!(
            "{empty} topics have channels without samples; they were written as channels with \
             no messages"
        ));
    }
    Ok(summary)
}

/// How one topic's messages are encoded.
enum Payload {
    /// JSON keys, each already quoted and followed by `:`.
    Json(Vec<String>),
    /// Protobuf field keys (tag varint for wire type 1).
    Proto(Vec<Vec<u8>>),
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

impl Payload {
    fn json(fields: &[&str]) -> Payload {
        Payload::Json(
            fields
                .iter()
                .map(|f| {
                    let mut k = serde_json::to_string(f).unwrap_or_else(|_| "\"\"".into());
                    k.push(':');
                    k
                })
                .collect(),
        )
    }

    fn proto(n: usize) -> Payload {
        Payload::Proto(
            (0..n)
                .map(|i| {
                    let mut k = Vec::new();
                    varint((u64::from(keys::field_number(i)) << 3) | 1, &mut k);
                    k
                })
                .collect(),
        )
    }

    fn encode(&self, log: &FlightLog, g: &Group<'_>, j: usize, out: &mut Vec<u8>) {
        match self {
            Payload::Json(keys) => {
                out.push(b'{');
                for (i, (k, &ci)) in keys.iter().zip(&g.channels).enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    out.extend_from_slice(k.as_bytes());
                    let v = log.channels[ci].values[j];
                    if v.is_nan() {
                        out.extend_from_slice(b"\"NaN\"");
                    } else if v == f64::INFINITY {
                        out.extend_from_slice(b"\"Infinity\"");
                    } else if v == f64::NEG_INFINITY {
                        out.extend_from_slice(b"\"-Infinity\"");
                    } else if serde_json::to_writer(&mut *out, &v).is_err() {
                        out.extend_from_slice(b"null");
                    }
                }
                out.push(b'}');
            }
            Payload::Proto(keys) => {
                // Every field explicitly, zeros included, so the value's exact bits (-0.0,
                // NaN payloads) survive.
                for (k, &ci) in keys.iter().zip(&g.channels) {
                    out.extend_from_slice(k);
                    out.extend_from_slice(&log.channels[ci].values[j].to_le_bytes());
                }
            }
        }
    }
}

fn json_schema(log: &FlightLog, g: &Group<'_>) -> String {
    let mut props = serde_json::Map::new();
    for (f, &ci) in g.fields.iter().zip(&g.channels) {
        let c = &log.channels[ci];
        let mut p = serde_json::Map::new();
        if c.values.iter().all(|v| v.is_finite()) {
            p.insert("type".into(), "number".into());
        } else {
            p.insert(
                "oneOf".into(),
                serde_json::json!([{"type": "number"}, {"enum": ["NaN", "Infinity", "-Infinity"]}]),
            );
        }
        if let Some(u) = &c.unit {
            p.insert("description".into(), format!("unit: {u}").into());
        }
        props.insert((*f).to_string(), p.into());
    }
    serde_json::json!({
        "type": "object",
        "title": g.topic,
        "properties": props,
    })
    .to_string()
}

/// A proto3 file `sysid/<msg>.proto` with `message <msg> { double f = 1; ... }`.
fn proto_schema(msg: &str, fields: &[&str]) -> (String, Vec<u8>) {
    let mut taken = HashSet::new();
    let field = fields
        .iter()
        .enumerate()
        .map(|(i, f)| FieldDescriptorProto {
            name: Some(unique(ident(f, "f_"), &mut taken)),
            number: Some(keys::field_number(i) as i32),
            label: Some(Label::Optional as i32),
            r#type: Some(Type::Double as i32),
            json_name: Some((*f).to_string()),
            ..Default::default()
        })
        .collect();
    let file = FileDescriptorProto {
        name: Some(format!("sysid/{msg}.proto")),
        package: Some("sysid".into()),
        syntax: Some("proto3".into()),
        message_type: vec![DescriptorProto {
            name: Some(msg.to_string()),
            field,
            ..Default::default()
        }],
        ..Default::default()
    };
    (
        format!("sysid.{msg}"),
        FileDescriptorSet { file: vec![file] }.encode_to_vec(),
    )
}

fn record(name: &str, metadata: BTreeMap<String, String>) -> McapMetadata {
    McapMetadata {
        name: name.to_string(),
        metadata,
    }
}

fn metadata_records(log: &FlightLog, offset: i128) -> Vec<McapMetadata> {
    let m = &log.metadata;
    let mut head = BTreeMap::new();
    head.insert("source_format".to_string(), log.format.clone());
    if let Some(v) = &m.vehicle {
        head.insert("vehicle".into(), v.clone());
    }
    if let Some(o) = m.origin_ns {
        head.insert("origin_ns".into(), o.to_string());
    }
    if let Some(o) = &m.origin {
        head.insert("origin".into(), o.clone());
    }
    if let Some(s) = &m.start_time {
        head.insert("start_time".into(), s.clone());
    }
    if offset != 0 {
        head.insert("time_offset_ns".into(), offset.to_string());
    }
    let params = m
        .parameters
        .iter()
        .map(|(k, v)| (k.clone(), format!("{v:?}")))
        .collect();
    let modes: Vec<(String, String, String)> = m
        .modes
        .iter()
        .map(|s| {
            (
                s.mode.clone(),
                format!("{:?}", s.start),
                format!("{:?}", s.end),
            )
        })
        .collect();
    let messages: Vec<(String, Option<String>, String)> = m
        .messages
        .iter()
        .map(|l| (format!("{:?}", l.time), l.level.clone(), l.text.clone()))
        .collect();
    let order: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    let one = |k: &str, v: String| {
        let mut b = BTreeMap::new();
        b.insert(k.to_string(), v);
        b
    };
    // Serializing strings and tuples of strings cannot fail.
    let modes = serde_json::to_string(&modes).unwrap_or_default();
    let messages = serde_json::to_string(&messages).unwrap_or_default();
    let order = serde_json::to_string(&order).unwrap_or_default();
    vec![
        record(keys::LOG, head),
        record(keys::INFO, m.info.clone()),
        record(keys::PARAMETERS, params),
        record(keys::MODES, one("segments", modes)),
        record(keys::MESSAGES, one("messages", messages)),
        record(keys::CHANNELS, one("order", order)),
    ]
}

//! Decoding a whole MCAP file held in memory into a [`FlightLog`].
//!
//! With a summary (footer, chunk indexes), chunks are visited through the index; a damaged
//! chunk is skipped with a warning and the others still decode. Without one, or when the
//! summary is damaged or does not cover every message, the data section is read from the
//! start; damage there ends the reading, keeping what came before it.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{Record, op};
use sysid_core::log::{LogMessage, ModeSegment};
use sysid_core::{Channel, Error, FlightLog, Metadata, Result};

use crate::keys;
use crate::records::{self, Cut, MAGIC, Raw};
use crate::sink::{
    ARRAY_CAP, FastMap, PathTree, Role, Scratch, channel_name, make_strictly_increasing, ns_to_s,
};
use crate::{McapOptions, TimeSource, cdr, json, proto};

const FORMAT: &str = "mcap";

/// Samples allowed per byte of file, on top of [`BASE_SAMPLES`]: bounds memory on files whose
/// messages are mostly implicit zeros or compress extremely well.
const SAMPLES_PER_BYTE: usize = 16;
/// Samples always allowed.
const BASE_SAMPLES: usize = 4 << 20;

/// Samples a decode may keep.
fn sample_budget(file_len: usize, options: &McapOptions) -> usize {
    options.max_samples.unwrap_or_else(|| {
        file_len
            .saturating_mul(SAMPLES_PER_BYTE)
            .saturating_add(BASE_SAMPLES)
    })
}

/// Decodes a whole MCAP file.
pub fn decode(bytes: &[u8], options: &McapOptions) -> Result<FlightLog> {
    if bytes.is_empty() {
        return Err(Error::decode(
            FORMAT,
            Some(0),
            "the file is empty (0 bytes); an MCAP file starts with the 8 magic bytes \
             89 4D 43 41 50 30 0D 0A",
        ));
    }
    if !bytes.starts_with(MAGIC) {
        if bytes.len() < MAGIC.len() && MAGIC.starts_with(bytes) {
            return Err(Error::decode(
                FORMAT,
                Some(bytes.len() as u64),
                format!(
                    "the file is truncated: it ends after {} of the 8 magic bytes",
                    bytes.len()
                ),
            ));
        }
        let head: Vec<String> = bytes
            .iter()
            .take(MAGIC.len())
            .map(|b| format!("{b:02X}"))
            .collect();
        return Err(Error::decode(
            FORMAT,
            Some(0),
            format!(
                "not an MCAP file: it starts with {} where MCAP has 89 4D 43 41 50 30 0D 0A",
                head.join(" ")
            ),
        ));
    }
    let mut notes = Vec::new();
    match read_summary(bytes) {
        Ok(Some(summary)) if !summary.chunks.is_empty() => {
            let mut r = Reading::new(bytes, options);
            r.indexed(&summary);
            let complete = match summary.message_count {
                Some(n) => r.messages_seen >= n || r.chunk_damage,
                None => true,
            };
            if complete {
                return r.finish();
            }
            // Some messages live outside the indexed chunks: read the data section instead.
        }
        Ok(_) => {}
        Err(reason) => {
            if bytes.ends_with(MAGIC) {
                notes.push(format!(
                    "the summary section is damaged ({reason}); the data section was read \
                     from the start instead"
                ));
            }
        }
    }
    let mut r = Reading::new(bytes, options);
    r.warnings.extend(notes);
    r.stream();
    r.finish()
}

/// What the summary section says.
#[derive(Default)]
struct Summary {
    chunks: Vec<mcap::records::ChunkIndex>,
    metadata: Vec<mcap::records::MetadataIndex>,
    message_count: Option<u64>,
    per_channel: BTreeMap<u16, u64>,
    schema_records: Vec<(mcap::records::SchemaHeader, Vec<u8>)>,
    channel_records: Vec<mcap::records::Channel>,
}

/// Reads the summary section, `Ok(None)` when the file has none (or no footer).
fn read_summary(bytes: &[u8]) -> std::result::Result<Option<Summary>, String> {
    let Some((start, crc)) = records::footer(bytes) else {
        return if bytes.ends_with(MAGIC) && bytes.len() > MAGIC.len() {
            Err("the file ends with the magic bytes but no footer record before them".into())
        } else {
            Ok(None)
        };
    };
    if start == 0 {
        return Ok(None);
    }
    let end = records::footer_offset(bytes);
    if start < MAGIC.len() as u64 || start > end as u64 {
        return Err(format!(
            "the footer puts the summary at byte {start}, outside the file's data ({}..{end})",
            MAGIC.len()
        ));
    }
    if crc != 0 {
        // The CRC covers the summary and the footer up to its own field.
        let covered = &bytes[start as usize..end + records::PREFIX + 16];
        let computed = crc32fast::hash(covered);
        if computed != crc {
            return Err(format!(
                "its CRC does not match (stored {crc:08x}, computed {computed:08x})"
            ));
        }
    }
    let section = &bytes[..end];
    let mut s = Summary::default();
    let mut pos = start as usize;
    while pos < end {
        let raw = records::frame(section, pos, 0).map_err(|c| c.reason("summary section"))?;
        pos = raw.end();
        match raw.opcode {
            op::SCHEMA | op::CHANNEL | op::CHUNK_INDEX | op::METADATA_INDEX | op::STATISTICS => {}
            _ => continue,
        }
        match records::parse(&raw)? {
            Record::Schema { header, data } => s.schema_records.push((header, data.into_owned())),
            Record::Channel(c) => s.channel_records.push(c),
            Record::ChunkIndex(c) => s.chunks.push(c),
            Record::MetadataIndex(m) => s.metadata.push(m),
            Record::Statistics(st) => {
                s.message_count = Some(st.message_count);
                s.per_channel = st.channel_message_counts;
            }
            _ => {}
        }
    }
    Ok(Some(s))
}

enum Codec {
    Cdr(cdr::Plan),
    Proto(proto::Plan),
    Json,
    /// Not decodable; the reason for the warning.
    Skip(String),
}

struct Topic {
    id: u16,
    topic: String,
    prefix: String,
    /// Written by sysid: names are `prefix + path` exactly.
    sysid: bool,
    codec: Codec,
    tree: PathTree,
    log_topic: bool,
    units: HashMap<String, String>,
    /// Nodes in the order their channels were made.
    made: u32,
    count: u64,
    failed: u64,
    first_failure: Option<String>,
    capped: BTreeMap<String, usize>,
    no_stamp: u64,
}

/// A log text before its time is converted.
struct PendingLog {
    ns: i64,
    level: Option<String>,
    text: String,
}

struct Buf {
    name: String,
    unit: Option<String>,
    order: (u32, u32),
    ns: Vec<i64>,
    values: Vec<f64>,
}

/// Where decoded samples go; apart from [`Reading`] so a topic can be borrowed beside it.
struct Out {
    options: McapOptions,
    file_len: usize,
    bufs: Vec<Buf>,
    names: HashMap<String, usize>,
    renamed: Vec<String>,
    budget: usize,
    /// Samples reserved ahead from the statistics, never beyond the budget.
    reserved: usize,
    /// Messages per channel id, from the summary's statistics.
    expected: HashMap<u16, u64>,
    stopped: Option<String>,
    scratch: Scratch,
    stack: proto::Stack,
    logs: Vec<PendingLog>,
    first_log_time: Option<u64>,
}

struct Reading<'a> {
    bytes: &'a [u8],
    /// Uncompressed chunk bytes still allowed, over the whole file.
    limit: usize,
    acc: ChannelAccumulator<'static>,
    topics: Vec<Topic>,
    topic_index: FastMap<u16, usize>,
    out: Out,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    header: Option<(String, String)>,
    warnings: Vec<String>,
    messages_seen: u64,
    unknown_channel: (u64, usize),
    /// Damage that ended the reading: (offset, reason).
    damage: Option<(usize, String)>,
    chunk_damage: bool,
    record_problems: Vec<String>,
    ended_cleanly: bool,
    /// Channel ids defined so far, in definition order.
    defined: Vec<u16>,
}

impl<'a> Reading<'a> {
    fn new(bytes: &'a [u8], options: &McapOptions) -> Self {
        Reading {
            bytes,
            limit: records::chunk_limit(bytes.len()),
            acc: ChannelAccumulator::default(),
            topics: Vec::new(),
            topic_index: FastMap::default(),
            out: Out {
                options: options.clone(),
                file_len: bytes.len(),
                bufs: Vec::new(),
                names: HashMap::new(),
                renamed: Vec::new(),
                budget: sample_budget(bytes.len(), options),
                reserved: 0,
                expected: HashMap::new(),
                stopped: None,
                scratch: Scratch::default(),
                stack: proto::Stack::default(),
                logs: Vec::new(),
                first_log_time: None,
            },
            metadata: Vec::new(),
            header: None,
            warnings: Vec::new(),
            messages_seen: 0,
            unknown_channel: (0, 0),
            damage: None,
            chunk_damage: false,
            record_problems: Vec::new(),
            ended_cleanly: false,
            defined: Vec::new(),
        }
    }

    fn problem(&mut self, p: String) {
        // Keep a few; more say nothing new.
        if self.record_problems.len() < 5 {
            self.record_problems.push(p);
        }
    }

    /// Reads through the summary's chunk and metadata indexes.
    fn indexed(&mut self, s: &Summary) {
        self.out.expected = s.per_channel.iter().map(|(k, v)| (*k, *v)).collect();
        for (h, d) in &s.schema_records {
            if let Err(e) = self
                .acc
                .add_schema(h.clone(), std::borrow::Cow::Owned(d.clone()))
            {
                self.problem(format!("summary schema `{}`: {e}", h.name));
            }
        }
        for c in &s.channel_records {
            match self.acc.add_channel(c.clone()) {
                Ok(()) => self.defined.push(c.id),
                Err(e) => self.problem(format!("summary channel `{}`: {e}", c.topic)),
            }
        }
        let bytes = self.bytes;
        // The header record opens the data section; the summary does not repeat it.
        if let Ok(raw) = records::frame(bytes, MAGIC.len(), 0)
            && raw.opcode == op::HEADER
        {
            self.on_record(&raw);
        }
        for m in &s.metadata {
            match record_at(bytes, m.offset, m.length, op::METADATA) {
                Ok(raw) => self.on_record(&raw),
                Err(e) => self.problem(format!("metadata `{}`: {e}", m.name)),
            }
        }
        let mut chunks: Vec<&mcap::records::ChunkIndex> = s.chunks.iter().collect();
        // File order: a channel's messages then arrive in the order they were written, even
        // when chunks of several channels overlap in time.
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let mut end = 0u64;
        for c in chunks {
            if self.out.stopped.is_some() {
                break;
            }
            // Chunks cannot overlap; an index that says so (or repeats a chunk) is damaged, and
            // following it could decode the same bytes many times.
            if c.chunk_start_offset < end {
                self.chunk_damage = true;
                self.warnings.push(format!(
                    "the chunk index entry for byte {} overlaps the chunk before it (which ends \
                     at byte {end}); it was skipped",
                    c.chunk_start_offset
                ));
                continue;
            }
            end = c.chunk_start_offset.saturating_add(c.chunk_length);
            match record_at(bytes, c.chunk_start_offset, c.chunk_length, op::CHUNK) {
                Ok(raw) => self.on_chunk(raw.offset, raw.body),
                Err(e) => {
                    self.chunk_damage = true;
                    self.warnings.push(format!(
                        "the chunk index points at byte {}: {e}; that chunk was skipped",
                        c.chunk_start_offset
                    ));
                }
            }
        }
        self.ended_cleanly = true;
    }

    /// Reads the data section from the start.
    fn stream(&mut self) {
        let bytes = self.bytes;
        let mut pos = MAGIC.len();
        loop {
            if pos >= bytes.len() {
                self.damage = Some((
                    bytes.len(),
                    format!(
                        "the file ends at byte {} without a data end record or footer \
                         (truncated)",
                        bytes.len()
                    ),
                ));
                return;
            }
            if self.out.stopped.is_some() {
                return;
            }
            match records::frame(bytes, pos, 0) {
                Ok(raw) => {
                    pos = raw.end();
                    match raw.opcode {
                        op::DATA_END | op::FOOTER => {
                            self.ended_cleanly = true;
                            if !bytes.ends_with(MAGIC) {
                                self.warnings.push(format!(
                                    "the file ends without its footer and closing magic (the \
                                     summary after byte {pos} is cut short); every message \
                                     was read"
                                ));
                            }
                            return;
                        }
                        op::CHUNK => self.on_chunk(raw.offset, raw.body),
                        _ => self.on_record(&raw),
                    }
                }
                Err(cut) => {
                    self.damage = Some((cut.offset, cut_reason(&cut)));
                    if cut.opcode == Some(op::CHUNK) {
                        self.on_chunk(cut.offset, cut.partial);
                    }
                    return;
                }
            }
        }
    }

    /// Schemas, channels, messages and metadata (outside chunks, or inside one).
    fn on_record(&mut self, raw: &Raw<'_>) {
        match raw.opcode {
            op::MESSAGE => {
                let Some((head, payload)) = records::message(raw.body) else {
                    self.problem(format!(
                        "message record at byte {} has {} bytes, fewer than its 22-byte header",
                        raw.offset,
                        raw.body.len()
                    ));
                    return;
                };
                self.on_message(raw.offset, head, payload);
            }
            op::HEADER | op::SCHEMA | op::CHANNEL | op::METADATA => {
                let rec = match records::parse(raw) {
                    Ok(r) => r,
                    Err(e) => {
                        self.problem(e);
                        return;
                    }
                };
                let res = match rec {
                    Record::Header(h) => {
                        self.header = Some((h.profile, h.library));
                        Ok(())
                    }
                    Record::Schema { header, data } => self.acc.add_schema(header, data),
                    Record::Channel(c) => {
                        let id = c.id;
                        let r = self.acc.add_channel(c);
                        if r.is_ok() {
                            self.defined.push(id);
                        }
                        r
                    }
                    Record::Metadata(m) => {
                        self.metadata.push((m.name, m.metadata));
                        Ok(())
                    }
                    _ => Ok(()),
                };
                if let Err(e) = res {
                    self.problem(format!(
                        "{} at byte {}: {e}",
                        records::opcode_name(raw.opcode),
                        raw.offset
                    ));
                }
            }
            _ => {}
        }
    }

    fn on_chunk(&mut self, offset: usize, body: &[u8]) {
        let head = match records::chunk_head(body) {
            Ok(h) => h,
            Err(e) => {
                self.chunk_damage = true;
                self.warnings
                    .push(format!("chunk at byte {offset}: {e}; it was skipped"));
                return;
            }
        };
        let start = head.data_start;
        let declared_end = (start as u64).saturating_add(head.compressed_size);
        let data = &body[start..body.len().min(declared_end.min(usize::MAX as u64) as usize)];
        // One budget for all chunks: many small chunks that each decompress to the limit
        // would otherwise cost time without bound.
        let unpacked = match records::unpack(&head, data, self.limit) {
            Ok(u) => {
                self.limit -= u.data.len().min(self.limit);
                u
            }
            Err(e) => {
                self.chunk_damage = true;
                self.warnings
                    .push(format!("chunk at byte {offset}: {e}; it was skipped"));
                return;
            }
        };
        if unpacked.problem.is_none() && head.crc != 0 {
            let crc = crc32fast::hash(&unpacked.data);
            if crc != head.crc {
                self.chunk_damage = true;
                self.warnings.push(format!(
                    "chunk at byte {offset}: its records fail their CRC (stored {:08x}, computed \
                     {crc:08x}); the chunk was skipped",
                    head.crc
                ));
                return;
            }
        }
        let data: &[u8] = &unpacked.data;
        let mut pos = 0;
        let mut cut_inside = None;
        while pos < data.len() {
            if self.out.stopped.is_some() {
                return;
            }
            match records::frame(data, pos, 0) {
                Ok(inner) => {
                    pos = inner.end();
                    // Offsets inside a chunk are reported as the chunk's, plus where in the
                    // records the damage is.
                    let located = Raw { offset, ..inner };
                    match inner.opcode {
                        op::SCHEMA | op::CHANNEL | op::MESSAGE => self.on_record(&located),
                        _ => {}
                    }
                }
                Err(cut) => {
                    cut_inside = Some(cut.reason("chunk's records"));
                    break;
                }
            }
        }
        if let Some(p) = unpacked.problem.or(cut_inside) {
            self.chunk_damage = true;
            self.warnings.push(format!(
                "chunk at byte {offset}: {p}; the messages before that point were kept"
            ));
        }
    }

    fn on_message(&mut self, offset: usize, head: records::MessageHead, payload: &[u8]) {
        self.messages_seen += 1;
        if self.out.stopped.is_some() {
            return;
        }
        let ti = match self.topic_index.get(&head.channel_id) {
            Some(&i) => i,
            None => {
                let Some(channel) = self.acc.get(head.channel_id) else {
                    if self.unknown_channel.0 == 0 {
                        self.unknown_channel.1 = offset;
                    }
                    self.unknown_channel.0 += 1;
                    return;
                };
                let t = self.out.topic_for(&channel);
                self.topics.push(t);
                self.topic_index
                    .insert(head.channel_id, self.topics.len() - 1);
                self.topics.len() - 1
            }
        };
        self.out
            .message_into(&mut self.topics[ti], offset, head, payload);
    }
}

impl Out {
    fn topic_for(&mut self, channel: &Arc<mcap::Channel<'static>>) -> Topic {
        // A sysid file gives the exact name prefix, `/` included; others get `topic/`.
        let (prefix, sysid) = match channel.metadata.get(keys::PREFIX) {
            Some(p) => (p.clone(), true),
            None => (channel.topic.clone(), false),
        };
        let sysid_fields: Option<Vec<String>> = channel
            .metadata
            .get(keys::FIELDS)
            .and_then(|f| serde_json::from_str(f).ok());
        let units: HashMap<String, String> = channel
            .metadata
            .get(keys::UNITS)
            .and_then(|u| serde_json::from_str(u).ok())
            .unwrap_or_default();
        let schema = channel.schema.as_ref();
        let schema_name = schema.map(|s| s.name.as_str()).unwrap_or("");
        let log_topic = channel.message_encoding == "cdr"
            && matches!(schema_name, "rcl_interfaces/msg/Log" | "rcl_interfaces/Log");
        let codec = match (channel.message_encoding.as_str(), schema) {
            ("json", _) => Codec::Json,
            ("cdr", Some(s)) if s.encoding == "ros2msg" => match std::str::from_utf8(&s.data) {
                Ok(text) => match cdr::compile(&s.name, text) {
                    Ok(p) => Codec::Cdr(p),
                    Err(e) => Codec::Skip(format!("its ros2msg schema `{}`: {e}", s.name)),
                },
                Err(_) => Codec::Skip(format!("its ros2msg schema `{}` is not UTF-8", s.name)),
            },
            ("cdr", Some(s)) => Codec::Skip(format!(
                "cdr messages with a `{}` schema are not supported (ros2msg schemas are)",
                s.encoding
            )),
            ("cdr", None) => {
                Codec::Skip("cdr messages need a ros2msg schema, and it has none".into())
            }
            ("protobuf", Some(s)) if s.encoding == "protobuf" => {
                let top: Option<HashMap<u32, String>> = sysid_fields.as_ref().map(|f| {
                    f.iter()
                        .enumerate()
                        .map(|(i, n)| (keys::field_number(i), n.clone()))
                        .collect()
                });
                match proto::compile(&s.name, &s.data, top.as_ref()) {
                    Ok(p) => Codec::Proto(p),
                    Err(e) => Codec::Skip(format!("its protobuf schema `{}`: {e}", s.name)),
                }
            }
            ("protobuf", _) => Codec::Skip(
                "protobuf messages need a schema with encoding `protobuf`, and it has none".into(),
            ),
            (other, _) => Codec::Skip(format!(
                "message encoding `{other}` is not supported (json, protobuf and cdr with \
                 ros2msg schemas are)"
            )),
        };
        let mut topic = Topic {
            id: channel.id,
            topic: channel.topic.clone(),
            prefix,
            sysid,
            codec,
            tree: PathTree::new(log_topic),
            log_topic,
            units,
            made: 0,
            count: 0,
            failed: 0,
            first_failure: None,
            capped: BTreeMap::new(),
            no_stamp: 0,
        };
        // Channels a sysid file declares exist even when they have no samples.
        if let Some(fields) = sysid_fields {
            for (i, name) in fields.iter().enumerate() {
                let node = match topic.codec {
                    Codec::Json => topic.tree.named(PathTree::ROOT, name),
                    Codec::Proto(_) => {
                        topic
                            .tree
                            .field(PathTree::ROOT, keys::field_number(i), || name.clone())
                    }
                    _ => continue,
                };
                self.channel_of(&mut topic, node);
            }
        }
        topic
    }

    fn channel_of(&mut self, topic: &mut Topic, node: u32) -> usize {
        if let Some(c) = topic.tree.node(node).channel {
            return c;
        }
        let path = topic.tree.node(node).path.clone();
        let mut name = if topic.sysid {
            format!("{}{path}", topic.prefix)
        } else {
            channel_name(&topic.prefix, &path)
        };
        if self.names.contains_key(&name) {
            let mut k = 2;
            while self.names.contains_key(&format!("{name}#{k}")) {
                k += 1;
            }
            let new = format!("{name}#{k}");
            self.renamed.push(format!("`{name}` -> `{new}`"));
            name = new;
        }
        let idx = self.bufs.len();
        self.names.insert(name.clone(), idx);
        // Size the buffers from the statistics' message count, which is untrusted: only while
        // the total stays within the sample budget.
        let expected = self
            .expected
            .get(&topic.id)
            .and_then(|&n| usize::try_from(n).ok())
            .filter(|&n| self.reserved.saturating_add(n) <= self.budget)
            .unwrap_or(0);
        self.reserved += expected;
        self.bufs.push(Buf {
            name,
            unit: topic.units.get(&path).cloned(),
            order: (u32::from(topic.id), topic.made),
            ns: Vec::with_capacity(expected),
            values: Vec::with_capacity(expected),
        });
        topic.made += 1;
        topic.tree.set_channel(node, idx);
        idx
    }

    fn message_into(
        &mut self,
        topic: &mut Topic,
        offset: usize,
        head: records::MessageHead,
        payload: &[u8],
    ) {
        topic.count += 1;
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        scratch.want_text = topic.log_topic;
        let res = match &topic.codec {
            Codec::Skip(_) => {
                self.scratch = scratch;
                return;
            }
            Codec::Cdr(plan) => {
                cdr::decode(plan, payload, &mut topic.tree, &mut scratch).map_err(|e| e.to_string())
            }
            Codec::Proto(plan) => proto::decode(
                plan,
                payload,
                &mut topic.tree,
                &mut scratch,
                &mut self.stack,
            )
            .map_err(|e| e.to_string()),
            Codec::Json => json::decode(payload, &mut topic.tree, &mut scratch),
        };
        if let Err(e) = res {
            topic.failed += 1;
            if topic.first_failure.is_none() {
                topic.first_failure = Some(format!("message at byte {offset}: {e}"));
            }
            self.scratch = scratch;
            return;
        }
        for (node, len) in &scratch.capped {
            let path = topic.tree.node(*node).path.clone();
            let e = topic.capped.entry(path).or_insert(0);
            *e = (*e).max(*len);
        }
        let log_ns = i64::try_from(head.log_time).unwrap_or(i64::MAX);
        self.first_log_time = Some(
            self.first_log_time
                .map_or(head.log_time, |t| t.min(head.log_time)),
        );
        let ns = match self.options.time_source {
            TimeSource::LogTime => log_ns,
            TimeSource::HeaderStamp => {
                let mut sec = None;
                let mut nsec = None;
                for (node, v) in &scratch.numbers {
                    match topic.tree.node(*node).role {
                        Role::StampSec => sec = Some(*v),
                        Role::StampNanosec => nsec = Some(*v),
                        Role::Plain => {}
                    }
                }
                match (sec, nsec) {
                    (Some(s), Some(n)) => (s as i64)
                        .saturating_mul(1_000_000_000)
                        .saturating_add(n as i64),
                    _ => {
                        topic.no_stamp += 1;
                        log_ns
                    }
                }
            }
        };
        if topic.log_topic {
            self.log_from(topic, &scratch, ns);
            self.scratch = scratch;
            return;
        }
        if scratch.numbers.len() > self.budget {
            self.stopped = Some(format!(
                "decoding stopped at the message at byte {offset}: the log would hold more than \
                 {} samples, the limit for this {}-byte file (by default {SAMPLES_PER_BYTE} per \
                 byte plus {BASE_SAMPLES}, to bound memory); the rest of the file was not read",
                sample_budget(self.file_len, &self.options),
                self.file_len
            ));
            self.scratch = scratch;
            return;
        }
        self.budget -= scratch.numbers.len();
        for (node, v) in &scratch.numbers {
            let c = self.channel_of(topic, *node);
            let b = &mut self.bufs[c];
            b.ns.push(ns);
            b.values.push(*v);
        }
        self.scratch = scratch;
    }

    fn log_from(&mut self, topic: &Topic, scratch: &Scratch, ns: i64) {
        let mut level = None;
        let mut name = String::new();
        let mut msg = String::new();
        for (node, v) in &scratch.numbers {
            if topic.tree.node(*node).path == "level" {
                level = Some(match *v as i64 {
                    10 => "DEBUG".to_string(),
                    20 => "INFO".to_string(),
                    30 => "WARN".to_string(),
                    40 => "ERROR".to_string(),
                    50 => "FATAL".to_string(),
                    n => n.to_string(),
                });
            }
        }
        for (node, s) in &scratch.texts {
            match topic.tree.node(*node).path.as_str() {
                "name" => name = s.clone(),
                "msg" => msg = s.clone(),
                _ => {}
            }
        }
        let text = if name.is_empty() {
            msg
        } else {
            format!("[{name}] {msg}")
        };
        self.logs.push(PendingLog { ns, level, text });
    }
}

impl Reading<'_> {
    fn finish(mut self) -> Result<FlightLog> {
        // Channels a sysid file declares exist even when their topic has no message.
        for id in std::mem::take(&mut self.defined) {
            if self.topic_index.contains_key(&id) {
                continue;
            }
            if let Some(ch) = self.acc.get(id)
                && ch.metadata.contains_key(keys::FIELDS)
            {
                let t = self.out.topic_for(&ch);
                self.topics.push(t);
                self.topic_index.insert(id, self.topics.len() - 1);
            }
        }
        let any_data =
            !self.out.bufs.is_empty() || !self.out.logs.is_empty() || self.messages_seen > 0;
        if let Some((offset, reason)) = self.damage.take() {
            if !any_data && self.metadata.is_empty() {
                return Err(Error::decode(
                    FORMAT,
                    Some(offset as u64),
                    format!(
                        "{reason}; nothing before it could be decoded (check that the file was \
                         copied completely)"
                    ),
                ));
            }
            self.warnings.push(format!(
                "{reason} (byte {offset}); the {} messages before it were decoded",
                self.messages_seen
            ));
        }
        if let Some(s) = self.out.stopped.take() {
            self.warnings.push(s);
        }
        let mut metadata = Metadata::default();
        let mut offset_ns: i128 = 0;
        let mut order: Option<Vec<String>> = None;
        let sysid = self.metadata.iter().any(|(n, _)| n == keys::LOG);
        for (name, map) in std::mem::take(&mut self.metadata) {
            match name.as_str() {
                keys::LOG if sysid => {
                    metadata.vehicle = map.get("vehicle").cloned();
                    metadata.start_time = map.get("start_time").cloned();
                    metadata.origin_ns = map.get("origin_ns").and_then(|s| s.parse().ok());
                    metadata.origin = map.get("origin").cloned();
                    offset_ns = map
                        .get("time_offset_ns")
                        .and_then(|s| s.parse().ok())
                        .unwrap_or(0);
                }
                keys::INFO if sysid => metadata.info = map,
                keys::PARAMETERS if sysid => {
                    for (k, v) in map {
                        match v.parse::<f64>() {
                            Ok(x) => {
                                metadata.parameters.insert(k, x);
                            }
                            Err(_) => self.warnings.push(format!(
                                "parameter `{k}` has value `{v}`, not a number; skipped"
                            )),
                        }
                    }
                }
                keys::MODES if sysid => {
                    if let Some(m) = map.get("segments") {
                        match parse_modes(m) {
                            Some(modes) => metadata.modes = modes,
                            None => self.warnings.push(
                                "the sysid.modes record is not readable; modes were skipped".into(),
                            ),
                        }
                    }
                }
                keys::MESSAGES if sysid => {
                    if let Some(m) = map.get("messages") {
                        match parse_messages(m) {
                            Some(msgs) => metadata.messages = msgs,
                            None => self.warnings.push(
                                "the sysid.messages record is not readable; messages were skipped"
                                    .into(),
                            ),
                        }
                    }
                }
                keys::CHANNELS if sysid => {
                    order = map.get("order").and_then(|o| serde_json::from_str(o).ok());
                }
                _ => {
                    for (k, v) in map {
                        metadata.info.insert(format!("mcap.metadata.{name}.{k}"), v);
                    }
                }
            }
        }
        if !sysid {
            if let Some((profile, library)) = &self.header {
                if !profile.is_empty() {
                    metadata.info.insert("mcap.profile".into(), profile.clone());
                }
                if !library.is_empty() {
                    metadata.info.insert("mcap.library".into(), library.clone());
                }
            }
            // log_time is nanoseconds since the epoch by convention when it is that large.
            if let Some(t) = self.out.first_log_time
                && t >= 946_684_800_000_000_000
            {
                metadata.start_time = Some((t / 1000).to_string());
            }
        }
        if !sysid {
            // Channel times count from the log's first time stamp (integer nanoseconds, so
            // exact): epoch stamps (1.7e18 ns) would keep only ~0.2 us in f64 seconds.
            let first = self
                .out
                .bufs
                .iter()
                .filter_map(|b| b.ns.iter().min().copied())
                .chain(self.out.logs.iter().map(|l| l.ns))
                .min();
            if let Some(first) = first {
                offset_ns = i128::from(first);
                (metadata.origin_ns, metadata.origin) = sysid_core::time::origin_of(first);
            }
        }
        let to_s = |ns: i64| ns_to_s(i128::from(ns).saturating_sub(offset_ns));
        for l in std::mem::take(&mut self.out.logs) {
            metadata.messages.push(LogMessage {
                time: to_s(l.ns),
                level: l.level,
                text: l.text,
            });
        }
        if !sysid {
            metadata.messages.sort_by(|a, b| a.time.total_cmp(&b.time));
        }
        self.topic_warnings();
        let mut bufs = std::mem::take(&mut self.out.bufs);
        if let Some(order) = order {
            let pos: HashMap<&str, usize> = order
                .iter()
                .enumerate()
                .map(|(i, n)| (n.as_str(), i))
                .collect();
            bufs.sort_by_key(|b| {
                (
                    pos.get(b.name.as_str()).copied().unwrap_or(usize::MAX),
                    b.order,
                )
            });
        } else {
            bufs.sort_by_key(|b| b.order);
        }
        let mut reordered = 0usize;
        let mut dropped = 0usize;
        let mut channels: Vec<Channel> = Vec::with_capacity(bufs.len());
        for mut b in bufs {
            let (unsorted, d) = make_strictly_increasing(&mut b.ns, &mut b.values);
            reordered += usize::from(unsorted);
            dropped += d;
            // Distinct nanosecond stamps far from zero (epoch times) can round to one f64
            // second value: keep times strictly increasing after the conversion too.
            let mut time: Vec<f64> = Vec::with_capacity(b.ns.len());
            let mut values = Vec::with_capacity(b.values.len());
            for (&n, &v) in b.ns.iter().zip(&b.values) {
                let t = to_s(n);
                if time.last().is_none_or(|&last| t > last) {
                    time.push(t);
                    values.push(v);
                } else {
                    dropped += 1;
                }
            }
            // The fields of one MCAP channel come one after another with the same stamps:
            // they share one time vector (sysid_core::Times).
            let time = match channels.last() {
                Some(prev) if *prev.time == *time => prev.time.clone(),
                _ => time.into(),
            };
            channels.push(Channel {
                name: b.name,
                unit: b.unit,
                time,
                values,
            });
        }
        if reordered > 0 {
            self.warnings.push(format!(
                "{reordered} channels had samples out of time order; they were sorted by time"
            ));
        }
        if dropped > 0 {
            self.warnings.push(format!(
                "{dropped} samples repeated the time stamp of the sample before them in their \
                 channel and were dropped (the first was kept)"
            ));
        }
        if !self.out.renamed.is_empty() {
            self.warnings.push(format!(
                "channel names met twice were made unique: {}",
                self.out.renamed.join(", ")
            ));
        }
        if self.unknown_channel.0 > 0 {
            self.warnings.push(format!(
                "{} messages (the first at byte {}) name a channel id the file never defines; \
                 they were skipped",
                self.unknown_channel.0, self.unknown_channel.1
            ));
        }
        for p in std::mem::take(&mut self.record_problems) {
            self.warnings.push(format!("{p}; the record was skipped"));
        }
        if self.messages_seen == 0 && self.ended_cleanly {
            self.warnings.push("the file holds no messages".into());
        }
        Ok(FlightLog {
            format: FORMAT.to_string(),
            metadata,
            channels,
            warnings: self.warnings,
        })
    }

    fn topic_warnings(&mut self) {
        let mut topics: Vec<&Topic> = self.topics.iter().collect();
        topics.sort_by_key(|t| t.id);
        for t in topics {
            if let Codec::Skip(why) = &t.codec {
                self.warnings.push(format!(
                    "topic `{}`: {why}; its {} messages were skipped",
                    t.topic, t.count
                ));
                continue;
            }
            if t.failed > 0 {
                self.warnings.push(format!(
                    "topic `{}`: {} of {} messages could not be decoded and were skipped (first: {})",
                    t.topic,
                    t.failed,
                    t.count,
                    t.first_failure.as_deref().unwrap_or("")
                ));
            }
            for (path, len) in &t.capped {
                self.warnings.push(format!(
                    "topic `{}`: array `{path}` has up to {len} elements; only the first \
                     {ARRAY_CAP} became channels",
                    t.topic
                ));
            }
            if t.no_stamp > 0 {
                self.warnings.push(format!(
                    "topic `{}`: {} messages have no {}stamp.sec/nanosec; their log_time was used",
                    t.topic,
                    t.no_stamp,
                    if t.log_topic { "" } else { "header." }
                ));
            }
        }
    }
}

fn cut_reason(cut: &Cut<'_>) -> String {
    match (cut.opcode, cut.declared) {
        (Some(opc), Some(n)) => format!(
            "the file is truncated or damaged: the {} at byte {} declares {n} bytes but only {} \
             are left",
            records::opcode_name(opc),
            cut.offset,
            cut.partial.len()
        ),
        _ => format!(
            "the file is truncated: it ends inside a record header at byte {}",
            cut.offset
        ),
    }
}

/// The record at an indexed offset, checked to be of the expected kind and length.
fn record_at<'b>(
    bytes: &'b [u8],
    offset: u64,
    length: u64,
    opcode: u8,
) -> std::result::Result<Raw<'b>, String> {
    let fits = offset
        .checked_add(length)
        .is_some_and(|end| end <= bytes.len() as u64);
    if !fits || offset < MAGIC.len() as u64 {
        return Err(format!(
            "{} bytes at byte {offset} lie outside the {}-byte file",
            length,
            bytes.len()
        ));
    }
    let raw = records::frame(bytes, offset as usize, 0).map_err(|c| c.reason("file"))?;
    if raw.opcode != opcode {
        return Err(format!(
            "found a {} where a {} should be",
            records::opcode_name(raw.opcode),
            records::opcode_name(opcode)
        ));
    }
    if (raw.body.len() + records::PREFIX) as u64 != length {
        return Err(format!(
            "the {} is {} bytes long but the index says {length}",
            records::opcode_name(opcode),
            raw.body.len() + records::PREFIX
        ));
    }
    Ok(raw)
}

fn parse_modes(s: &str) -> Option<Vec<ModeSegment>> {
    let rows: Vec<(String, String, String)> = serde_json::from_str(s).ok()?;
    rows.into_iter()
        .map(|(mode, start, end)| {
            Some(ModeSegment {
                mode,
                start: start.parse().ok()?,
                end: end.parse().ok()?,
            })
        })
        .collect()
}

fn parse_messages(s: &str) -> Option<Vec<LogMessage>> {
    let rows: Vec<(String, Option<String>, String)> = serde_json::from_str(s).ok()?;
    rows.into_iter()
        .map(|(time, level, text)| {
            Some(LogMessage {
                time: time.parse().ok()?,
                level,
                text,
            })
        })
        .collect()
}

//! The ULog state machine: header, definitions section, data section, appended sections.
//!
//! Data messages are copied, as raw records, into chunks of their topic instance (the hot loop
//! is a table look-up and a short `memcpy`). At the end each topic is cut into columns
//! allocated at their final size, and its chunks are freed before the next topic, so memory
//! peaks at the output plus the records of one topic (and the records are never more than
//! the file).
//!
//! Keeping only the offsets of the records when the input is in memory was tried: it was
//! slower on three of the five logs and by 40% on a 100 MB log (the records of one topic are
//! scattered over the file, so cutting them into columns missed the cache at every record,
//! where the copy made during the sequential pass is read back sequentially).

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Read;

use sysid_core::log::LogMessage;
use sysid_core::{Channel, Error, FlightLog, Metadata, ModeSegment, Result, Times};

use crate::format::{FlatField, Formats, Kind, MAX_NAME, Shape, le_u64, lossy, parse_format};
use crate::modes::nav_state_name;
use crate::stream::{Slice, Source, Stream};

pub(crate) const ID: &str = "ulog";
pub(crate) const MAGIC: [u8; 7] = [0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35];
const SYNC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];
const HEADER_LEN: usize = 16;
/// Subscription table entries that are not topic indices.
const NO_TOPIC: u32 = u32::MAX;
const DEAD: u32 = u32::MAX - 1;
/// Dropouts listed one by one in the warning; the rest are only counted.
const DROPOUTS_LISTED: usize = 5;

/// Largest chunk of raw records; chunks start small so a topic with few samples stays small.
/// Large chunks matter for a large log: freed, a few MiB in one piece can hold the columns of
/// the topics cut after it (with 64 KiB chunks the freed records were holes nothing reused).
const CHUNK_MAX: usize = 4 * 1024 * 1024;
const CHUNK_MIN: usize = 1024;

/// The raw records of one topic instance, in chunks that are never reallocated.
#[derive(Default)]
struct Records {
    /// The chunk being filled, kept inline so a push touches no other heap memory.
    cur: Vec<u8>,
    full: Vec<Vec<u8>>,
    count: usize,
}

impl Records {
    #[inline]
    fn push(&mut self, rec: &[u8]) {
        if self.cur.capacity() - self.cur.len() < rec.len() {
            self.grow(rec.len());
        }
        self.cur.extend_from_slice(rec);
        self.count += 1;
    }

    #[cold]
    fn grow(&mut self, need: usize) {
        let cap = match self.cur.capacity() {
            0 => CHUNK_MIN,
            c => (c * 2).min(CHUNK_MAX),
        }
        .max(need);
        let done = std::mem::replace(&mut self.cur, Vec::with_capacity(cap));
        if !done.is_empty() {
            self.full.push(done);
        }
    }

    /// The columns of `fields` (`(offset, kind)` in records of `size` bytes) as f64, each
    /// allocated at its final length.
    ///
    /// The records are walked in blocks small enough for the L1 cache and every column takes
    /// its values from the block in turn, so each record is read from memory once, however
    /// many fields it has, and every column is written sequentially.
    fn columns(&self, size: usize, fields: &[(usize, Kind)]) -> Vec<Vec<f64>> {
        let mut out: Vec<Vec<f64>> = fields
            .iter()
            .map(|_| Vec::with_capacity(self.count))
            .collect();
        if size == 0 {
            // Not reachable (every topic has a time stamp), but `chunks_exact(0)` would panic.
            return out;
        }
        let block = size * (BLOCK_BYTES / size).max(1);
        for c in self.full.iter().chain(std::iter::once(&self.cur)) {
            for b in c.chunks(block) {
                for (col, &(offset, kind)) in out.iter_mut().zip(fields) {
                    extend_column(col, b, size, offset, kind);
                }
            }
        }
        out
    }
}

/// Bytes of records converted per pass over the columns of a topic (a third of a typical L1
/// data cache).
const BLOCK_BYTES: usize = 16 * 1024;

/// Appends the `kind` value at `offset` of every `size`-byte record in `block` to `out`.
fn extend_column(out: &mut Vec<f64>, block: &[u8], size: usize, offset: usize, kind: Kind) {
    macro_rules! col {
        ($n:literal, $conv:expr) => {
            out.extend(block.chunks_exact(size).map(|r| {
                let mut a = [0u8; $n];
                a.copy_from_slice(&r[offset..offset + $n]);
                $conv(a)
            }))
        };
    }
    match kind {
        Kind::I8 | Kind::Bool | Kind::Char => col!(1, |a: [u8; 1]| f64::from(a[0] as i8)),
        Kind::U8 => col!(1, |a: [u8; 1]| f64::from(a[0])),
        Kind::I16 => col!(2, |a| f64::from(i16::from_le_bytes(a))),
        Kind::U16 => col!(2, |a| f64::from(u16::from_le_bytes(a))),
        Kind::I32 => col!(4, |a| f64::from(i32::from_le_bytes(a))),
        Kind::U32 => col!(4, |a| f64::from(u32::from_le_bytes(a))),
        Kind::F32 => col!(4, |a| f64::from(f32::from_le_bytes(a))),
        Kind::I64 => col!(8, |a| i64::from_le_bytes(a) as f64),
        Kind::U64 => col!(8, |a| u64::from_le_bytes(a) as f64),
        Kind::F64 => col!(8, f64::from_le_bytes),
    }
}

/// One topic instance (`name[multi_id]`) and its records so far.
struct Topic {
    name: String,
    multi_id: u8,
    shape: Shape,
    timestamp: usize,
    records: Records,
}

/// A kind of problem that did not stop decoding, counted so a damaged file cannot flood the
/// warnings.
struct Issue {
    what: &'static str,
    count: u64,
    first: u64,
    detail: String,
}

#[derive(Default)]
struct Issues(Vec<Issue>);

impl Issues {
    fn add(&mut self, what: &'static str, offset: u64, detail: impl FnOnce() -> String) {
        if let Some(i) = self.0.iter_mut().find(|i| i.what == what) {
            i.count += 1;
        } else {
            self.0.push(Issue {
                what,
                count: 1,
                first: offset,
                detail: detail(),
            });
        }
    }
}

/// Entries of a `BTreeMap` gathered in a buffer and added in bulk.
///
/// A log's parameters arrive sorted by name (PX4 writes them in its sorted table order) and
/// one `insert` each walked the rightmost path of the tree, comparing the new name with about
/// thirty others: a tenth of a small log's decoding. `BTreeMap::from_iter` sorts stably
/// (linear on sorted input) and builds the tree in one pass, keeping the last value of a
/// repeated key, as inserting in order does. The buffer holds at most [`BATCH`] entries, so a
/// file repeating one key does not grow it beyond that.
struct Batched<V> {
    map: BTreeMap<String, V>,
    pending: Vec<(String, V)>,
}

/// Entries buffered before they are added to the map.
const BATCH: usize = 4096;

impl<V> Default for Batched<V> {
    fn default() -> Self {
        Batched {
            map: BTreeMap::new(),
            pending: Vec::new(),
        }
    }
}

impl<V> Batched<V> {
    fn insert(&mut self, key: String, value: V) {
        self.pending.push((key, value));
        if self.pending.len() >= BATCH {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        if self.map.is_empty() {
            self.map = pending.into_iter().collect();
        } else {
            self.map.extend(pending);
        }
    }

    /// The value `key` has now (the last one inserted).
    fn get(&self, key: &str) -> Option<&V> {
        match self.pending.iter().rev().find(|(k, _)| k == key) {
            Some((_, v)) => Some(v),
            None => self.map.get(key),
        }
    }

    fn into_map(mut self) -> BTreeMap<String, V> {
        self.flush();
        self.map
    }
}

/// Multi-part info values (`M` messages) of one key.
struct MultiInfo {
    key: String,
    ty: Vec<u8>,
    groups: Vec<Vec<u8>>,
}

struct Parser {
    formats: Formats,
    /// msg_id -> topic index, [`NO_TOPIC`] or [`DEAD`]; as long as the largest msg_id
    /// subscribed (PX4 numbers them densely from 0).
    subs: Vec<u32>,
    topics: Vec<Topic>,
    topic_ids: HashMap<(String, u8), u32>,
    in_data: bool,
    start_ts: u64,
    last_ts: u64,
    appended: VecDeque<u64>,
    meta: Metadata,
    /// `meta.info` and `meta.parameters` until [`Parser::finish`].
    info: Batched<String>,
    params: Batched<f64>,
    multi: Vec<MultiInfo>,
    multi_ids: HashMap<String, usize>,
    param_changes: u64,
    dropouts: Vec<(u64, u16)>,
    issues: Issues,
    /// First damage (offset, what), the error to give if nothing could be decoded.
    damage: Option<(u64, String)>,
    tail: Option<String>,
}

/// Decodes a whole ULog stream.
pub(crate) fn decode(reader: &mut dyn Read) -> Result<FlightLog> {
    run(&mut Stream::new(reader))
}

/// Decodes a ULog file in memory, reading its messages in place (no read window).
pub(crate) fn decode_slice(bytes: &[u8]) -> Result<FlightLog> {
    run(&mut Slice::new(bytes))
}

/// The one parser of both inputs.
fn run<S: Source>(s: &mut S) -> Result<FlightLog> {
    let have = s.fill(HEADER_LEN)?;
    let head = s.available();
    if have == 0 {
        return Err(Error::decode(
            ID,
            Some(0),
            "empty input (0 bytes); a PX4 ULog file starts with the bytes `ULog` 01 12 35",
        ));
    }
    let n = have.min(MAGIC.len());
    if head[..n] != MAGIC[..n] {
        return Err(Error::decode(
            ID,
            Some(0),
            format!(
                "not a ULog file: it starts with {}, a ULog file with 55 4c 6f 67 01 12 35 \
                 (`ULog`); check the file or choose the decoder for its format",
                hex(&head[..n])
            ),
        ));
    }
    if have < HEADER_LEN {
        return Err(Error::decode(
            ID,
            Some(have as u64),
            format!(
                "the file is {have} bytes long, shorter than the {HEADER_LEN}-byte ULog header; \
                 it is truncated: copy it again from the vehicle"
            ),
        ));
    }
    let version = head[7];
    let start_ts = le_u64(&head[8..16]);
    s.consume(HEADER_LEN);
    let mut p = Parser::new(start_ts);
    if version > 1 {
        p.issues.add("unknown ULog version", 7, || {
            format!("the header says version {version}; decoding as version 1")
        });
    }

    loop {
        let off = s.offset();
        let have = s.fill(3)?;
        if have == 0 {
            break;
        }
        if have < 3 {
            p.cut(
                off,
                format!("the file ends {have} byte(s) into a message header"),
            );
            break;
        }
        let a = s.available();
        let size = usize::from(u16::from_le_bytes([a[0], a[1]]));
        let typ = a[2];
        if p.in_data
            && let Some(&limit) = p.appended.front()
            && off + 3 + size as u64 > limit
        {
            // pyulog's rule: a section ends where the next appended one begins; a message
            // running over that offset is dropped.
            p.appended.pop_front();
            if limit >= off {
                if !s.skip_to(limit)? {
                    p.cut(
                        off,
                        format!(
                            "the appended data section at byte {limit} is past the end of the file"
                        ),
                    );
                    break;
                }
            } else {
                p.issues.add(
                    "ignored appended-data offsets that point backwards",
                    off,
                    || format!("offset {limit} is before the current position {off}"),
                );
            }
            continue;
        }
        if corrupt_header(typ, size) {
            s.consume(1);
            if s.skip_past(&SYNC)? {
                let resumed = s.offset();
                p.note_damage(
                    off,
                    format!("corrupt message header (type 0x{typ:02x}, size {size})"),
                );
                p.issues.add(
                    "skipped corrupt bytes up to the next sync marker",
                    off,
                    || {
                        format!(
                            "type 0x{typ:02x}, size {size}; decoding resumed at byte {resumed} \
                         after {} skipped bytes",
                            resumed - off
                        )
                    },
                );
                continue;
            }
            p.cut(
                off,
                format!(
                    "corrupt message header (type 0x{typ:02x}, size {size}) and no sync marker \
                     after it; the rest of the file is ignored"
                ),
            );
            break;
        }
        let have = s.fill(3 + size)?;
        if have < 3 + size {
            p.cut(
                off,
                format!(
                    "the file ends inside a {}-byte `{}` message ({} of its bytes are present)",
                    3 + size,
                    printable(typ),
                    have
                ),
            );
            break;
        }
        let payload = &s.available()[3..3 + size];
        // Data messages are nearly all of them: dispatched here, so their short path does not
        // pay for the large stack frame of the other message types.
        if typ == b'D' {
            p.data(payload, off);
        } else {
            p.handle(typ, payload, off)?;
        }
        s.consume(3 + size);
    }
    p.finish()
}

/// pyulog's test for a header that cannot start a message.
fn corrupt_header(typ: u8, size: usize) -> bool {
    let known = matches!(
        typ,
        b'B' | b'F' | b'I' | b'M' | b'P' | b'Q' | b'A' | b'R' | b'D' | b'L' | b'C' | b'S' | b'O'
    );
    !known && (typ == 0 || size == 0 || size > 10_000)
}

fn printable(typ: u8) -> String {
    if typ.is_ascii_graphic() {
        char::from(typ).to_string()
    } else {
        format!("0x{typ:02x}")
    }
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Splits an info-style payload `key_len, "type name", value` into its parts. The key is
/// cut at its first space as bytes: lossy UTF-8 decoding never swallows a space, so this is
/// the split of the decoded key. The type stays bytes: parameters only look its kind up.
fn key_value(p: &[u8]) -> Option<(&[u8], String, &[u8])> {
    let len = usize::from(*p.first()?);
    let key = p.get(1..1 + len)?;
    let space = key.iter().position(|&b| b == b' ')?;
    let name = lossy(&key[space + 1..]).into_owned();
    Some((&key[..space], name, &p[1 + len..]))
}

/// A number of a basic type as text, when `b` has exactly its size.
fn number_text(ty: &[u8], b: &[u8]) -> Option<String> {
    let kind = Kind::parse_bytes(ty)?;
    if b.len() != kind.size() {
        return None;
    }
    Some(match kind {
        Kind::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]).to_string(),
        Kind::F64 => f64::from_bits(le_u64(b)).to_string(),
        Kind::U64 => le_u64(b).to_string(),
        Kind::I64 => (le_u64(b) as i64).to_string(),
        _ => format!("{}", kind.read(b)),
    })
}

fn number(ty: &[u8], b: &[u8]) -> Option<f64> {
    let kind = Kind::parse_bytes(ty)?;
    (b.len() == kind.size()).then(|| kind.read(b))
}

/// Text of an info value: strings as text, numbers as numbers, other bytes as hex (or just
/// their length when long).
fn info_text(ty: &[u8], b: &[u8]) -> String {
    if ty.starts_with(b"char[") {
        return lossy(b).trim_end_matches('\0').to_string();
    }
    if let Some(t) = number_text(ty, b) {
        return t;
    }
    if b.len() <= 64 {
        hex(b).replace(' ', "")
    } else {
        format!("<{} bytes of {}>", b.len(), lossy(ty))
    }
}

fn level_name(level: u8) -> String {
    let name = match level {
        b'0' => "EMERGENCY",
        b'1' => "ALERT",
        b'2' => "CRITICAL",
        b'3' => "ERROR",
        b'4' => "WARNING",
        b'5' => "NOTICE",
        b'6' => "INFO",
        b'7' => "DEBUG",
        _ => return level.to_string(),
    };
    name.to_string()
}

impl Parser {
    fn new(start_ts: u64) -> Self {
        Parser {
            formats: Formats::default(),
            subs: Vec::new(),
            topics: Vec::new(),
            topic_ids: HashMap::new(),
            in_data: false,
            start_ts,
            last_ts: start_ts,
            appended: VecDeque::new(),
            // Boot clock: channel times are microseconds since boot, exact in f64.
            meta: Metadata {
                origin_ns: Some(0),
                ..Metadata::default()
            },
            info: Batched::default(),
            params: Batched::default(),
            multi: Vec::new(),
            multi_ids: HashMap::new(),
            param_changes: 0,
            dropouts: Vec::new(),
            issues: Issues::default(),
            damage: None,
            tail: None,
        }
    }

    fn note_damage(&mut self, off: u64, what: String) {
        if self.damage.is_none() {
            self.damage = Some((off, what));
        }
    }

    /// The input ends (or becomes unreadable) at `off`.
    fn cut(&mut self, off: u64, what: String) {
        self.tail = Some(format!(
            "truncated or damaged log at byte {off}: {what}; everything before it is decoded"
        ));
        self.note_damage(off, what);
    }

    fn malformed(&mut self, off: u64, typ: u8, len: usize) {
        self.issues.add("skipped malformed messages", off, || {
            format!(
                "a {len}-byte `{}` message too short or inconsistent",
                printable(typ)
            )
        });
    }

    fn handle(&mut self, typ: u8, p: &[u8], off: u64) -> Result<()> {
        match typ {
            b'D' => self.data(p, off),
            b'A' => {
                self.in_data = true;
                self.subscribe(p, off);
            }
            b'F' => self.format(p, off),
            b'I' => match key_value(p) {
                Some((ty, key, v)) => {
                    let text = info_text(ty, v);
                    self.info.insert(key, text);
                }
                None => self.malformed(off, typ, p.len()),
            },
            b'M' => self.multi_info(p, off),
            b'P' => match key_value(p).and_then(|(ty, k, v)| Some((k, number(ty, v)?))) {
                Some((key, value)) => {
                    if self.in_data {
                        self.param_changes += 1;
                    }
                    self.params.insert(key, value);
                }
                None => self.malformed(off, typ, p.len()),
            },
            b'Q' => self.default_param(p, off),
            b'L' | b'C' => {
                self.in_data = true;
                self.logged(typ, p, off);
            }
            b'O' => match p.get(..2) {
                Some(d) => self
                    .dropouts
                    .push((self.last_ts, u16::from_le_bytes([d[0], d[1]]))),
                None => self.malformed(off, typ, p.len()),
            },
            // Sync markers matter only when resynchronising; pyulog also ignores `R`, and a
            // re-used message id arrives with a new `A` anyway.
            b'S' | b'R' => {}
            b'B' => self.flags(p, off)?,
            _ => self
                .issues
                .add("skipped messages of unknown type", off, || {
                    format!(
                        "type `{}` ({} bytes); a newer ULog version may define it",
                        printable(typ),
                        p.len()
                    )
                }),
        }
        Ok(())
    }

    #[inline]
    fn data(&mut self, p: &[u8], off: u64) {
        if p.len() < 2 {
            self.malformed(off, b'D', p.len());
            return;
        }
        let id = usize::from(u16::from_le_bytes([p[0], p[1]]));
        let ti = self.subs.get(id).copied().unwrap_or(NO_TOPIC);
        if ti >= DEAD {
            if ti == NO_TOPIC {
                self.issues.add(
                    "skipped data messages of an unsubscribed message id",
                    off,
                    || format!("message id {id}"),
                );
            }
            return;
        }
        let t = &mut self.topics[ti as usize];
        let rec = &p[2..];
        if rec.len() != t.shape.size {
            let (name, want) = (t.name.clone(), t.shape.size);
            self.issues.add(
                "skipped data messages whose size does not match their format",
                off,
                || format!("`{name}`: {} bytes where the format has {want}", rec.len()),
            );
            return;
        }
        t.records.push(rec);
        let ts = le_u64(&rec[t.timestamp..]);
        if ts > self.last_ts {
            self.last_ts = ts;
        }
    }

    fn subscribe(&mut self, p: &[u8], off: u64) {
        if p.len() < 4 {
            self.malformed(off, b'A', p.len());
            return;
        }
        let multi_id = p[0];
        let id = usize::from(u16::from_le_bytes([p[1], p[2]]));
        if self.subs.len() <= id {
            self.subs.resize(id + 1, NO_TOPIC);
        }
        let name = lossy(&p[3..]).into_owned();
        let key = (name, multi_id);
        if let Some(&ti) = self.topic_ids.get(&key) {
            self.subs[id] = ti;
            return;
        }
        let (name, multi_id) = key;
        if name.len() > MAX_NAME {
            self.subs[id] = DEAD;
            self.issues
                .add("skipped topics with over-long names", off, || {
                    format!("a {}-byte name (at most {MAX_NAME} allowed)", name.len())
                });
            return;
        }
        let shape = match self.formats.shape(&name) {
            Ok(s) => s,
            Err(e) => {
                self.subs[id] = DEAD;
                self.issues
                    .add("skipped topics whose format cannot be used", off, || {
                        format!("`{name}`: {e}")
                    });
                return;
            }
        };
        let Some(timestamp) = shape.timestamp else {
            self.subs[id] = DEAD;
            self.issues.add(
                "skipped topics without a `uint64_t timestamp` field",
                off,
                || format!("`{name}`"),
            );
            return;
        };
        let ti = self.topics.len() as u32;
        self.topics.push(Topic {
            name: name.clone(),
            multi_id,
            shape,
            timestamp,
            records: Records::default(),
        });
        self.topic_ids.insert((name, multi_id), ti);
        self.subs[id] = ti;
    }

    fn format(&mut self, p: &[u8], off: u64) {
        if self.in_data {
            // pyulog reads definitions only before the first subscription or logged string.
            self.issues.add(
                "ignored format definitions inside the data section",
                off,
                || lossy(&p[..p.len().min(60)]).into_owned(),
            );
            return;
        }
        match parse_format(p) {
            Ok((name, f)) => self.formats.insert(name, f),
            Err(e) => self
                .issues
                .add("skipped unreadable format definitions", off, || e),
        }
    }

    fn multi_info(&mut self, p: &[u8], off: u64) {
        let Some((&continued, rest)) = p.split_first() else {
            self.malformed(off, b'M', p.len());
            return;
        };
        let Some((ty, key, value)) = key_value(rest) else {
            self.malformed(off, b'M', p.len());
            return;
        };
        match self.multi_ids.get(&key) {
            Some(&i) => {
                let m = &mut self.multi[i];
                match m.groups.last_mut() {
                    Some(g) if continued != 0 => g.extend_from_slice(value),
                    _ => m.groups.push(value.to_vec()),
                }
            }
            None => {
                self.multi_ids.insert(key.clone(), self.multi.len());
                self.multi.push(MultiInfo {
                    key,
                    ty: ty.to_vec(),
                    groups: vec![value.to_vec()],
                });
            }
        }
    }

    fn default_param(&mut self, p: &[u8], off: u64) {
        let parsed = p.split_first().and_then(|(&bits, rest)| {
            let (ty, key, v) = key_value(rest)?;
            Some((bits, key, number_text(ty, v)?))
        });
        let Some((bits, key, text)) = parsed else {
            self.malformed(off, b'Q', p.len());
            return;
        };
        for bit in 0..8 {
            if bits & (1 << bit) != 0 {
                let which = match bit {
                    0 => "system".to_string(),
                    1 => "current_setup".to_string(),
                    b => format!("type{b}"),
                };
                self.info
                    .insert(format!("param_default.{which}.{key}"), text.clone());
            }
        }
    }

    fn logged(&mut self, typ: u8, p: &[u8], off: u64) {
        let head = if typ == b'C' { 11 } else { 9 };
        if p.len() < head {
            self.malformed(off, typ, p.len());
            return;
        }
        let ts = le_u64(&p[head - 8..head]);
        let text = lossy(&p[head..]);
        let text = if typ == b'C' {
            format!("[tag {}] {text}", u16::from_le_bytes([p[1], p[2]]))
        } else {
            text.into_owned()
        };
        self.meta.messages.push(LogMessage {
            time: ts as f64 / 1e6,
            level: Some(level_name(p[0])),
            text,
        });
    }

    fn flags(&mut self, p: &[u8], off: u64) -> Result<()> {
        if off != HEADER_LEN as u64 {
            self.issues
                .add("flag bits message is not the first message", off, || {
                    "applied anyway, as pyulog does".to_string()
                });
        }
        if p.len() < 40 {
            self.malformed(off, b'B', p.len());
            return Ok(());
        }
        let incompat = &p[8..16];
        if incompat[0] & !1 != 0 || incompat[1..].iter().any(|b| *b != 0) {
            return Err(Error::decode(
                ID,
                Some(off),
                format!(
                    "the log sets incompatible flag bits {} that this decoder does not know, so \
                     its data cannot be read safely; it was written by a newer logger: convert \
                     it with a matching PX4 tool",
                    hex(incompat)
                ),
            ));
        }
        if incompat[0] & 1 != 0 {
            let mut offsets: Vec<u64> = (0..3).map(|i| le_u64(&p[16 + 8 * i..])).collect();
            while offsets.last() == Some(&0) {
                offsets.pop();
            }
            self.appended = offsets.into();
        }
        Ok(())
    }

    fn finish(mut self) -> Result<FlightLog> {
        // Flattened first, so the channel list is allocated once at its final length.
        let topics = std::mem::take(&mut self.topics);
        let mut flat = Vec::with_capacity(topics.len());
        for t in topics {
            if t.records.count == 0 {
                continue;
            }
            let prefix = format!("{}[{}]/", t.name, t.multi_id);
            match self.formats.flatten(&t.name, &prefix) {
                Ok(fields) => flat.push((t, prefix, fields)),
                Err(e) => {
                    let name = t.name.clone();
                    self.issues
                        .add("skipped topics whose format cannot be used", 0, || {
                            format!("`{name}`: {e}")
                        });
                }
            }
        }
        // Each topic gives its fields, or its time stamp alone. Topics are cut largest first:
        // the records each frees are then reused for the columns of the smaller ones after
        // it, where in file order much of the output was fresh memory (peak RSS on a 100 MB
        // log 2.3x the file instead of 2.7x). The channels keep the file's order.
        let mut order: Vec<usize> = (0..flat.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(flat[i].0.records.count * flat[i].0.shape.size));
        let mut pending: Vec<Option<_>> = flat.into_iter().map(Some).collect();
        let mut cut: Vec<(Vec<Channel>, Option<String>)> = Vec::new();
        cut.resize_with(pending.len(), Default::default);
        for i in order {
            if let Some((t, prefix, fields)) = pending[i].take() {
                cut[i] = cut_topic(t, &prefix, fields);
            }
        }
        let mut channels = Vec::with_capacity(cut.iter().map(|(c, _)| c.len()).sum());
        let mut unordered = Vec::new();
        for (c, u) in cut {
            channels.extend(c);
            unordered.extend(u);
        }

        let end = self.last_ts as f64 / 1e6;
        self.meta.modes = modes(&channels, end);
        // Before the multi-info values, as a `sys_uuid` among them is not the vehicle's.
        self.meta.vehicle = self.info.get("sys_uuid").cloned();
        self.meta.start_time = gps_start(&channels, self.start_ts);
        for m in std::mem::take(&mut self.multi) {
            let several = m.groups.len() > 1;
            for (i, g) in m.groups.iter().enumerate() {
                let key = if several {
                    format!("{}[{i}]", m.key)
                } else {
                    m.key.clone()
                };
                self.info.insert(key, info_text(&m.ty, g));
            }
        }
        if self.param_changes > 0 {
            self.info
                .insert("param_changes".into(), self.param_changes.to_string());
        }
        self.meta.info = std::mem::take(&mut self.info).into_map();
        self.meta.parameters = std::mem::take(&mut self.params).into_map();

        let mut warnings = Vec::new();
        if let Some(t) = self.tail.take() {
            warnings.push(t);
        }
        for i in &self.issues.0 {
            warnings.push(format!(
                "{} ({}x, first at byte {}: {})",
                i.what, i.count, i.first, i.detail
            ));
        }
        if !self.dropouts.is_empty() {
            warnings.push(dropout_warning(&self.dropouts));
        }
        if !unordered.is_empty() {
            warnings.push(format!(
                "time stamps do not increase in {} topic(s): {}; their samples are kept as \
                 logged, so resample other channels or pick a window without the repeats",
                unordered.len(),
                unordered.join(", ")
            ));
        }
        if channels.is_empty() {
            if let Some((off, what)) = self.damage {
                return Err(Error::decode(
                    ID,
                    Some(off),
                    format!(
                        "{what}, and no data came before it: the file is cut short or damaged; \
                         copy it again from the vehicle"
                    ),
                ));
            }
            warnings.push("the log has no data messages, so it has no channels".to_string());
        }
        Ok(FlightLog {
            format: ID.to_string(),
            metadata: self.meta,
            channels,
            warnings,
        })
    }
}

/// Flight-mode segments from `vehicle_status[0]/nav_state`, ignoring samples at time 0 as
/// pyulog's `list_value_changes` does.
/// The channels of one topic instance, cut from its records (freed before returning), and the
/// note for the warning when its time stamps do not increase.
fn cut_topic(t: Topic, prefix: &str, fields: Vec<FlatField>) -> (Vec<Channel>, Option<String>) {
    let size = t.shape.size;
    // One pass over the records: the raw time stamps first, then every field.
    let plan: Vec<(usize, Kind)> = std::iter::once((t.timestamp, Kind::U64))
        .chain(fields.iter().map(|f| (f.offset, f.kind)))
        .collect();
    let mut columns = t.records.columns(size, &plan).into_iter();
    drop(t.records);
    let mut time = columns.next().unwrap_or_default();
    // A topic with nothing but a time stamp stays visible, with its sample count.
    let raw_time = fields.is_empty().then(|| time.clone());
    // Converted and checked in one pass (`prev` starts as NaN: no pair yet).
    let mut backwards = 0usize;
    let mut prev = f64::NAN;
    for x in &mut time {
        *x /= 1e6;
        backwards += usize::from(*x <= prev);
        prev = *x;
    }
    // Moved, not copied: one time vector per topic, shared by its fields.
    let time = Times::from(time);
    let unordered = (backwards > 0).then(|| format!("{}[{}] ({backwards}x)", t.name, t.multi_id));
    if let Some(values) = raw_time {
        let channel = Channel {
            name: format!("{prefix}timestamp"),
            unit: None,
            values,
            time,
        };
        return (vec![channel], unordered);
    }
    let channels = fields
        .into_iter()
        .zip(columns)
        .map(|(f, values)| Channel {
            name: f.name,
            unit: None,
            time: time.clone(),
            values,
        })
        .collect();
    (channels, unordered)
}

fn modes(channels: &[Channel], end: f64) -> Vec<ModeSegment> {
    let Some(c) = channels
        .iter()
        .find(|c| c.name == "vehicle_status[0]/nav_state")
    else {
        return Vec::new();
    };
    let mut segments: Vec<ModeSegment> = Vec::new();
    let mut current = None;
    for (&t, &v) in c.time.iter().zip(&c.values) {
        if t == 0.0 || current == Some(v) {
            continue;
        }
        current = Some(v);
        if let Some(s) = segments.last_mut() {
            s.end = t;
        }
        segments.push(ModeSegment {
            mode: nav_state_name(v as u8),
            start: t,
            end: t,
        });
    }
    if let Some(s) = segments.last_mut() {
        s.end = end.max(s.start);
    }
    segments
}

/// Wall-clock time of the log start from the first GPS fix with a UTC time, as ISO 8601.
fn gps_start(channels: &[Channel], start_ts: u64) -> Option<String> {
    let names = [
        "vehicle_gps_position[0]/time_utc_usec",
        "sensor_gps[0]/time_utc_usec",
    ];
    for name in names {
        let Some(c) = channels.iter().find(|c| c.name == name) else {
            continue;
        };
        if let Some((t, utc)) = c.time.iter().zip(&c.values).find(|(_, v)| **v > 0.0) {
            let utc_start = *utc - (t * 1e6 - start_ts as f64);
            return Some(iso8601(utc_start.round() as i64));
        }
    }
    None
}

/// `2024-03-18T14:49:10.346000Z` from microseconds since the Unix epoch.
fn iso8601(us: i64) -> String {
    let secs = us.div_euclid(1_000_000);
    let frac = us.rem_euclid(1_000_000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{frac:06}Z",
        sod / 3600,
        sod / 60 % 60,
        sod % 60
    )
}

fn dropout_warning(d: &[(u64, u16)]) -> String {
    let total: u64 = d.iter().map(|(_, ms)| u64::from(*ms)).sum();
    let listed: Vec<String> = d
        .iter()
        .take(DROPOUTS_LISTED)
        .map(|(ts, ms)| format!("{ms} ms at t = {:.3} s", *ts as f64 / 1e6))
        .collect();
    let more = if d.len() > DROPOUTS_LISTED {
        ", ..."
    } else {
        ""
    };
    format!(
        "{} logging dropout(s) totalling {total} ms ({}{more}): the logger lost messages of \
         every topic there, so those stretches are gaps in the data",
        d.len(),
        listed.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_maps_keep_the_last_value_of_a_key_as_inserts_do() {
        let mut b = Batched::default();
        let mut m = BTreeMap::new();
        // Twice the buffer, so both the bulk build and the extend after it are exercised.
        for i in 0..2 * BATCH + 7 {
            let k = format!("k{}", (i * 7919) % 1000);
            b.insert(k.clone(), i);
            m.insert(k.clone(), i);
            assert_eq!(b.get(&k), Some(&i));
        }
        assert_eq!(b.get("k3"), m.get("k3"));
        assert_eq!(b.get("absent"), None);
        assert_eq!(b.into_map(), m);
    }

    #[test]
    fn iso8601_matches_known_instants() {
        assert_eq!(iso8601(0), "1970-01-01T00:00:00.000000Z");
        assert_eq!(
            iso8601(1_710_773_350_346_000),
            "2024-03-18T14:49:10.346000Z"
        );
        assert_eq!(iso8601(951_782_400_000_001), "2000-02-29T00:00:00.000001Z");
    }

    #[test]
    fn info_values_read_as_text_numbers_or_hex() {
        assert_eq!(info_text(b"char[3]", b"PX4"), "PX4");
        assert_eq!(info_text(b"int32_t", &(-5i32).to_le_bytes()), "-5");
        assert_eq!(info_text(b"float", &1.5f32.to_le_bytes()), "1.5");
        assert_eq!(info_text(b"uint8_t[3]", &[1, 0xab, 2]), "01ab02");
        assert_eq!(
            info_text(b"uint8_t[100]", &[0; 100]),
            "<100 bytes of uint8_t[100]>"
        );
    }
}

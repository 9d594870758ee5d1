//! The streaming decoder: records into per-source, per-message column groups, metadata and
//! warnings.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::hash::{BuildHasherDefault, Hasher};
use std::io::Read;
use std::sync::OnceLock;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};
use sysid_core::log::{Channel, FlightLog, LogMessage, Metadata, ModeSegment, Times};
use sysid_core::{Error, Result};

use crate::frame::{self, Frame, Head, MAX_RECORD, TS_LEN};
use crate::layout::{self, Kind, Layout, MAX_PAYLOAD, Prim};
use crate::meta;
use crate::source::Source;
use crate::{Damage, DecodedTlog, ID, SourceSummary};

const HEARTBEAT: u32 = 0;
const PARAM_VALUE: u32 = 22;
const AUTOPILOT_VERSION: u32 = 148;
const STATUSTEXT: u32 = 253;
/// `uint8_t`/`int8_t` arrays longer than this carry opaque bytes (FTP, RTCM, tunnels, serial
/// pass-through, log transfer): they are not signals and do not become channels.
pub(crate) const MAX_BYTE_ARRAY: usize = 32;
/// An unknown message id is skipped by its length only when its timestamp is this close to the
/// last good one (pymavlink's tlog reader allows the same three days when it resynchronises).
const UNKNOWN_TS_WINDOW_US: u64 = 3 * 24 * 3600 * 1_000_000;

fn err(offset: u64, reason: impl std::fmt::Display) -> Error {
    Error::decode(ID, Some(offset), reason)
}

/// A message layout with the columns it gives.
struct Compiled {
    layout: Layout,
    /// Numeric leaves: (payload offset, type, channel suffix such as `roll` or `q[2]`).
    columns: Vec<(usize, Prim, String)>,
    /// STATUSTEXT and PARAM_VALUE go to metadata, not channels.
    metadata_only: bool,
}

impl Compiled {
    fn new(layout: Layout) -> Self {
        let mut columns = Vec::new();
        for f in &layout.fields {
            match f.kind {
                Kind::Num(p) => columns.push((f.offset, p, f.name.clone())),
                Kind::Array(p, n) => {
                    let bytes = matches!(p, Prim::U8 | Prim::I8) && n > MAX_BYTE_ARRAY;
                    if !bytes {
                        for i in 0..n {
                            columns.push((f.offset + i * p.size(), p, format!("{}[{i}]", f.name)));
                        }
                    }
                }
                Kind::Text(_) => {}
            }
        }
        let metadata_only = matches!(layout.id, STATUSTEXT | PARAM_VALUE);
        Compiled {
            layout,
            columns,
            metadata_only,
        }
    }

    fn num(&self, p: &[u8], name: &str) -> Option<f64> {
        let f = self.layout.field(name)?;
        match f.kind {
            Kind::Num(prim) => Some(prim.read(p, f.offset)),
            _ => None,
        }
    }

    fn bytes<'p>(&self, p: &'p [u8], name: &str) -> &'p [u8] {
        self.layout
            .field(name)
            .and_then(|f| p.get(f.offset..f.offset + f.kind.size()))
            .unwrap_or(&[])
    }

    fn text(&self, p: &[u8], name: &str) -> String {
        match self.layout.field(name) {
            Some(f) => match f.kind {
                Kind::Text(n) => layout::text(p, f.offset, n),
                _ => String::new(),
            },
            None => String::new(),
        }
    }
}

/// The samples of one message type from one source.
struct Group {
    source: usize,
    compiled: usize,
    time: Vec<f64>,
    values: Vec<Vec<f64>>,
    last_ts: u64,
    not_increasing: u64,
}

/// What one (system id, component id) sent.
struct SourceState {
    sysid: u8,
    compid: u8,
    messages: u64,
    /// Record number of its first HEARTBEAT from an autopilot (not INVALID, not a GCS).
    autopilot_heartbeat: Option<u64>,
    mav_type: Option<u8>,
    autopilot: Option<u8>,
    /// The first HEARTBEAT payload, for the enum names the crate's typed decode gives.
    heartbeat_payload: Option<Vec<u8>>,
    /// (time, custom_mode) each time custom_mode changed.
    modes: Vec<(f64, u32)>,
    /// PARAM_VALUE name -> (value as sent, `MAV_PARAM_TYPE`).
    params: BTreeMap<String, (f32, u8)>,
    /// The last AUTOPILOT_VERSION payload.
    autopilot_version: Option<Vec<u8>>,
    /// Group index + 1 by compiled message index, 0 for none yet; grown on demand, so a source
    /// costs memory for the message types it sent.
    groups: Vec<u32>,
}

struct Text {
    source: usize,
    time: f64,
    severity: u8,
    text: String,
    id: u16,
    chunk_seq: u8,
}

#[derive(Default, Clone, Copy)]
struct Count {
    n: u64,
    first: Option<u64>,
}

impl Count {
    fn add(&mut self, at: u64) {
        self.n += 1;
        self.first.get_or_insert(at);
    }
}

/// Multiplicative hashing of integer keys (the std SipHash costs more than the lookup).
#[derive(Default)]
struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_u32(&mut self, v: u32) {
        self.write_u64(u64::from(v));
    }
    fn write_u16(&mut self, v: u16) {
        self.write_u64(u64::from(v));
    }
}

type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

enum Class {
    /// Known message, CRC good: the compiled layout index.
    Good(usize),
    BadCrc,
    Unknown,
}

/// The compiled layouts of every message of the dialect, built once per process.
struct Dialect {
    compiled: Vec<Compiled>,
    /// Compiled index + 1 by message id below 2^16 (every id the dialect has today), 0 for none.
    by_id: Vec<u16>,
    /// Ids from 2^16 up.
    index: IdMap<u32, usize>,
}

fn dialect() -> &'static Dialect {
    static DIALECT: OnceLock<Dialect> = OnceLock::new();
    DIALECT.get_or_init(|| {
        let mut d = Dialect {
            compiled: Vec::new(),
            by_id: vec![0; 1 << 16],
            index: IdMap::default(),
        };
        for &id in MavMessage::all_ids() {
            if let Some(l) = Layout::of(id) {
                let i = d.compiled.len();
                match (usize::try_from(id), u16::try_from(i + 1)) {
                    (Ok(slot), Ok(v)) if slot < d.by_id.len() => d.by_id[slot] = v,
                    _ => {
                        d.index.insert(id, i);
                    }
                }
                d.compiled.push(Compiled::new(l));
            }
        }
        d
    })
}

/// The compiled layout of `msgid`, `None` for an id the dialect does not define.
#[inline]
pub(crate) fn compiled_index(msgid: u32) -> Option<usize> {
    let d = dialect();
    match d.by_id.get(msgid as usize) {
        Some(&v) => usize::from(v).checked_sub(1),
        None => d.index.get(&msgid).copied(),
    }
}

/// The CRC extra byte of `msgid`, `None` for an id the dialect does not define.
pub(crate) fn crc_extra(msgid: u32) -> Option<u8> {
    compiled_index(msgid).map(|c| dialect().compiled[c].layout.crc_extra)
}

struct State {
    compiled: &'static [Compiled],
    groups: Vec<Group>,
    sources: Vec<SourceState>,
    /// Source index + 1 by `sysid << 8 | compid`, 0 for none yet.
    source_of: Vec<u32>,
    texts: Vec<Text>,
    /// Good frames by compiled index.
    counts: Vec<u64>,
    unknown_counts: BTreeMap<u32, u64>,
    origin: Option<u64>,
    last_ts: Option<u64>,
    /// Latest record time (s): where the last mode segment ends.
    end_time: f64,
    records: u64,
    v1: u64,
    v2: u64,
    bad_crc: Count,
    unknown: Count,
    unknown_ids: BTreeSet<u32>,
    stretches: Count,
    skipped_bytes: u64,
    truncated: Option<(u64, usize, usize)>,
    buf: [u8; MAX_PAYLOAD],
}

impl State {
    fn new() -> Self {
        State {
            compiled: &dialect().compiled,
            groups: Vec::new(),
            sources: Vec::new(),
            source_of: vec![0; 1 << 16],
            texts: Vec::new(),
            counts: vec![0; dialect().compiled.len()],
            unknown_counts: BTreeMap::new(),
            origin: None,
            last_ts: None,
            end_time: f64::NEG_INFINITY,
            records: 0,
            v1: 0,
            v2: 0,
            bad_crc: Count::default(),
            unknown: Count::default(),
            unknown_ids: BTreeSet::new(),
            stretches: Count::default(),
            skipped_bytes: 0,
            truncated: None,
            buf: [0; MAX_PAYLOAD],
        }
    }

    fn classify(&self, f: &Frame, record: &[u8]) -> Class {
        match compiled_index(f.msgid) {
            Some(c) => {
                if f.crc_ok(record, self.compiled[c].layout.crc_extra) {
                    Class::Good(c)
                } else {
                    Class::BadCrc
                }
            }
            None => Class::Unknown,
        }
    }

    #[inline]
    fn source_index(&mut self, sysid: u8, compid: u8) -> usize {
        let key = usize::from(u16::from_be_bytes([sysid, compid]));
        if let Some(i) = (self.source_of[key] as usize).checked_sub(1) {
            return i;
        }
        self.sources.push(SourceState {
            sysid,
            compid,
            messages: 0,
            autopilot_heartbeat: None,
            mav_type: None,
            autopilot: None,
            heartbeat_payload: None,
            modes: Vec::new(),
            params: BTreeMap::new(),
            autopilot_version: None,
            groups: Vec::new(),
        });
        let i = self.sources.len() - 1;
        self.source_of[key] = (i + 1) as u32;
        i
    }

    /// Takes a good record of compiled message `c`.
    #[inline]
    fn take(&mut self, f: &Frame, record: &[u8], c: usize) {
        let origin = *self.origin.get_or_insert(f.ts);
        let time = (f.ts as i64 - origin as i64) as f64 / 1e6;
        self.end_time = self.end_time.max(time);
        self.last_ts = Some(f.ts);
        self.records += 1;
        if f.v2 {
            self.v2 += 1;
        } else {
            self.v1 += 1;
        }
        self.counts[c] += 1;

        let len = self.compiled[c].layout.len;
        let n = f.payload_len.min(len);
        self.buf[..n].copy_from_slice(&record[f.payload_at..f.payload_at + n]);
        self.buf[n..len].fill(0);

        let source = self.source_index(f.sysid, f.compid);
        self.sources[source].messages += 1;
        match f.msgid {
            HEARTBEAT => self.heartbeat(source, c, time),
            PARAM_VALUE => self.param_value(source, c),
            STATUSTEXT => self.statustext(source, c, time),
            AUTOPILOT_VERSION => {
                self.sources[source].autopilot_version = Some(self.buf[..len].to_vec());
            }
            _ => {}
        }
        let comp = &self.compiled[c];
        if comp.metadata_only || comp.columns.is_empty() {
            return;
        }
        let slots = &mut self.sources[source].groups;
        if slots.len() <= c {
            slots.resize(c + 1, 0);
        }
        let g = match (slots[c] as usize).checked_sub(1) {
            Some(g) => g,
            None => {
                self.groups.push(Group {
                    source,
                    compiled: c,
                    time: Vec::new(),
                    values: vec![Vec::new(); comp.columns.len()],
                    last_ts: 0,
                    not_increasing: 0,
                });
                let g = self.groups.len() - 1;
                self.sources[source].groups[c] = (g + 1) as u32;
                g
            }
        };
        let group = &mut self.groups[g];
        if !group.time.is_empty() && f.ts <= group.last_ts {
            group.not_increasing += 1;
        }
        group.last_ts = f.ts;
        group.time.push(time);
        let p = &self.buf[..len];
        for ((offset, prim, _), col) in comp.columns.iter().zip(group.values.iter_mut()) {
            col.push(prim.read(p, *offset));
        }
    }

    fn heartbeat(&mut self, source: usize, c: usize, time: f64) {
        let comp = &self.compiled[c];
        let p = &self.buf[..comp.layout.len];
        let num = |name: &str| comp.num(p, name).unwrap_or(0.0);
        let (mav_type, autopilot, custom) = (
            num("type") as u8,
            num("autopilot") as u8,
            num("custom_mode") as u32,
        );
        let records = self.records;
        let s = &mut self.sources[source];
        if s.heartbeat_payload.is_none() {
            s.heartbeat_payload = Some(p.to_vec());
        }
        if s.autopilot_heartbeat.is_none()
            && autopilot != meta::AUTOPILOT_INVALID
            && mav_type != meta::TYPE_GCS
        {
            s.autopilot_heartbeat = Some(records);
            s.mav_type = Some(mav_type);
            s.autopilot = Some(autopilot);
            s.heartbeat_payload = Some(p.to_vec());
        }
        if s.modes.last().is_none_or(|&(_, m)| m != custom) {
            s.modes.push((time, custom));
        }
    }

    fn param_value(&mut self, source: usize, c: usize) {
        let comp = &self.compiled[c];
        let p = &self.buf[..comp.layout.len];
        let name = comp.text(p, "param_id");
        let value = comp.num(p, "param_value").unwrap_or(f64::NAN) as f32;
        let ty = comp.num(p, "param_type").unwrap_or(0.0) as u8;
        if !name.is_empty() {
            self.sources[source].params.insert(name, (value, ty));
        }
    }

    fn statustext(&mut self, source: usize, c: usize, time: f64) {
        let comp = &self.compiled[c];
        let p = &self.buf[..comp.layout.len];
        self.texts.push(Text {
            source,
            time,
            severity: comp.num(p, "severity").unwrap_or(0.0) as u8,
            text: comp.text(p, "text"),
            id: comp.num(p, "id").unwrap_or(0.0) as u16,
            chunk_seq: comp.num(p, "chunk_seq").unwrap_or(0.0) as u8,
        });
    }
}

/// Decodes a whole tlog.
pub(crate) fn decode(reader: &mut dyn Read) -> Result<DecodedTlog> {
    let mut src = Source::new(reader);
    src.fill(MAX_RECORD)?;
    let first = src.window();
    if first.is_empty() {
        return Err(err(
            0,
            "empty input: a tlog holds records of an 8-byte timestamp and a MAVLink frame",
        ));
    }
    match frame::head(first) {
        Head::Bad(b) => {
            let shown: Vec<String> = first
                .iter()
                .take(TS_LEN + 1)
                .map(|b| format!("{b:02X}"))
                .collect();
            return Err(err(
                0,
                format!(
                    "not a tlog: {b}; the file starts {}. A tlog (Mission Planner, \
                     QGroundControl) starts with a timestamp and a MAVLink frame",
                    shown.join(" ")
                ),
            ));
        }
        Head::Short(need) => {
            return Err(err(
                0,
                format!(
                    "the input ends inside the first record: it needs {need} bytes, the input \
                     has {}",
                    first.len()
                ),
            ));
        }
        Head::Frame(_) => {}
    }

    let mut st = State::new();
    // Start of the stretch being skipped while looking for the next good record.
    let mut scanning: Option<u64> = None;
    loop {
        src.fill(MAX_RECORD)?;
        let at = src.offset();
        let w = src.window();
        if w.is_empty() {
            break;
        }
        match frame::head(w) {
            Head::Frame(f) => {
                let record = &w[..f.total];
                let class = st.classify(&f, record);
                if let Some(start) = scanning {
                    match class {
                        Class::Good(_) => {
                            st.skipped_bytes += at - start;
                            scanning = None;
                        }
                        Class::BadCrc => {
                            st.bad_crc.add(at);
                            src.consume(1);
                            continue;
                        }
                        Class::Unknown => {
                            src.consume(1);
                            continue;
                        }
                    }
                }
                match class {
                    Class::Good(c) => {
                        st.take(&f, record, c);
                        src.consume(f.total);
                    }
                    Class::BadCrc => {
                        st.bad_crc.add(at);
                        st.stretches.add(at);
                        scanning = Some(at);
                        src.consume(1);
                    }
                    Class::Unknown => {
                        if unknown_is_plausible(&f, w, st.last_ts) {
                            st.unknown.add(at);
                            st.unknown_ids.insert(f.msgid);
                            *st.unknown_counts.entry(f.msgid).or_insert(0) += 1;
                            src.consume(f.total);
                        } else {
                            st.stretches.add(at);
                            scanning = Some(at);
                            src.consume(1);
                        }
                    }
                }
            }
            Head::Short(need) => {
                // `fill` asked for a whole record, so the input ends here. A good record
                // further on means this one's length byte is damaged, not the file cut.
                if good_record_follows(&st, &w[1..]) {
                    if scanning.is_none() {
                        st.stretches.add(at);
                        scanning = Some(at);
                    }
                    src.consume(1);
                    continue;
                }
                if let Some(start) = scanning.take() {
                    st.skipped_bytes += at - start;
                }
                st.truncated = Some((at, need, w.len()));
                break;
            }
            Head::Bad(_) => {
                if scanning.is_none() {
                    st.stretches.add(at);
                    scanning = Some(at);
                }
                src.consume(1);
            }
        }
    }
    if let Some(start) = scanning {
        st.skipped_bytes += src.offset() - start;
    }
    finish(st)
}

/// True when a record of a known message with a good CRC starts somewhere in `w`.
fn good_record_follows(st: &State, w: &[u8]) -> bool {
    (0..w.len()).any(|i| match frame::head(&w[i..]) {
        Head::Frame(f) => matches!(st.classify(&f, &w[i..i + f.total]), Class::Good(_)),
        _ => false,
    })
}

/// An unknown message id can be stepped over by its length when its timestamp is near the last
/// good one and what follows is a record too (or the end of the input).
fn unknown_is_plausible(f: &Frame, w: &[u8], last_ts: Option<u64>) -> bool {
    if last_ts.is_some_and(|t| t.abs_diff(f.ts) > UNKNOWN_TS_WINDOW_US) {
        return false;
    }
    let rest = &w[f.total..];
    rest.is_empty() || !matches!(frame::head(rest), Head::Bad(_))
}

fn finish(st: State) -> Result<DecodedTlog> {
    if st.records == 0 {
        let mut why = Vec::new();
        if st.bad_crc.n > 0 {
            why.push(format!("{} frame(s) with a bad CRC", st.bad_crc.n));
        }
        if st.unknown.n > 0 {
            why.push(format!(
                "{} frame(s) of message ids the ardupilotmega dialect does not define",
                st.unknown.n
            ));
        }
        if st.skipped_bytes > 0 {
            why.push(format!("{} byte(s) that are not records", st.skipped_bytes));
        }
        if let Some((at, need, have)) = st.truncated {
            why.push(format!(
                "a record cut off at byte {at} ({need} bytes needed, {have} left)"
            ));
        }
        return Err(err(
            0,
            format!(
                "no record could be decoded; the input holds {}",
                if why.is_empty() {
                    "nothing usable".to_string()
                } else {
                    why.join(", ")
                }
            ),
        ));
    }
    let mut warnings = Vec::new();
    if st.bad_crc.n > 0 {
        warnings.push(format!(
            "skipped {} frame(s) whose CRC does not match (first at byte {}); decoding resumed at \
             the next record with a good CRC",
            st.bad_crc.n,
            st.bad_crc.first.unwrap_or(0)
        ));
    }
    if st.unknown.n > 0 {
        let ids: Vec<String> = st.unknown_ids.iter().take(10).map(u32::to_string).collect();
        let more = if st.unknown_ids.len() > 10 {
            ", ..."
        } else {
            ""
        };
        warnings.push(format!(
            "skipped {} frame(s) of {} message id(s) the ardupilotmega dialect does not define \
             ({}{more}; first at byte {})",
            st.unknown.n,
            st.unknown_ids.len(),
            ids.join(", "),
            st.unknown.first.unwrap_or(0)
        ));
    }
    if st.stretches.n > 0 {
        warnings.push(format!(
            "skipped {} byte(s) in {} damaged stretch(es) that are not valid records (first at \
             byte {}), bad-CRC frames included",
            st.skipped_bytes,
            st.stretches.n,
            st.stretches.first.unwrap_or(0)
        ));
    }
    if let Some((at, need, have)) = st.truncated {
        warnings.push(format!(
            "truncated record at the end (at byte {at}): it needs {need} bytes, only {have} \
             remain; the records before it are kept"
        ));
    }

    let vehicle = pick_vehicle(&st.sources);
    match vehicle {
        Some(v) if st.sources[v].autopilot_heartbeat.is_none() && st.sources.len() > 1 => {
            warnings.push(format!(
                "no HEARTBEAT from an autopilot: the source with the most messages (system {} \
                 component {}) is taken as the vehicle",
                st.sources[v].sysid, st.sources[v].compid
            ));
        }
        None => warnings.push(
            "no vehicle: every source's HEARTBEAT says it is a ground station or a component \
             that is not an autopilot, so every channel carries its [sysid:compid]"
                .to_string(),
        ),
        Some(_) => {}
    }

    let mut channels = Vec::new();
    let mut backwards = Vec::new();
    for g in st.groups {
        let comp = &st.compiled[g.compiled];
        let s = &st.sources[g.source];
        let head = if Some(g.source) == vehicle {
            comp.layout.name.to_string()
        } else {
            format!("{}[{}:{}]", comp.layout.name, s.sysid, s.compid)
        };
        if g.not_increasing > 0 {
            backwards.push(format!("{head} ({} times)", g.not_increasing));
        }
        let Group { time, values, .. } = g;
        // Every field of the message shares its time vector.
        let time = Times::from(time);
        for ((_, _, suffix), values) in comp.columns.iter().zip(values) {
            channels.push(Channel {
                name: format!("{head}/{suffix}"),
                unit: None,
                time: time.clone(),
                values,
            });
        }
    }
    if !backwards.is_empty() {
        let shown: Vec<&str> = backwards.iter().take(8).map(String::as_str).collect();
        let more = if backwards.len() > 8 { ", ..." } else { "" };
        warnings.push(format!(
            "time stamps that do not increase (the ground station's receive time, kept as \
             logged) in {} message type(s): {}{more}",
            backwards.len(),
            shown.join(", ")
        ));
    }

    let metadata = metadata(
        &st.sources,
        vehicle,
        &st.texts,
        st.origin,
        st.end_time,
        st.v1,
        st.v2,
    );
    let message_counts = st
        .counts
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(c, &n)| (st.compiled[c].layout.name.to_string(), n))
        .chain(
            st.unknown_counts
                .iter()
                .map(|(id, &n)| (format!("UNKNOWN_{id}"), n)),
        )
        .collect();
    let sources = st
        .sources
        .iter()
        .map(|s| SourceSummary {
            sysid: s.sysid,
            compid: s.compid,
            messages: s.messages,
            mav_type: s.mav_type,
            autopilot: s.autopilot,
        })
        .collect();
    Ok(DecodedTlog {
        log: FlightLog {
            format: ID.to_string(),
            metadata,
            channels,
            warnings,
        },
        message_counts,
        sources,
        vehicle: vehicle.map(|v| (st.sources[v].sysid, st.sources[v].compid)),
        damage: Damage {
            bad_crc: st.bad_crc.n,
            unknown_id: st.unknown.n,
            skipped_bytes: st.skipped_bytes,
            truncated_tail: st.truncated.is_some(),
        },
    })
}

/// The first source whose HEARTBEAT says it is an autopilot; failing that, the source with the
/// most messages among those that sent no HEARTBEAT saying they are not one (a ground station,
/// a gimbal); `None` when every source is such a component.
fn pick_vehicle(sources: &[SourceState]) -> Option<usize> {
    sources
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.autopilot_heartbeat.map(|r| (r, i)))
        .min()
        .map(|(_, i)| i)
        .or_else(|| {
            sources
                .iter()
                .enumerate()
                .filter(|(_, s)| s.heartbeat_payload.is_none())
                .max_by_key(|(i, s)| (s.messages, std::cmp::Reverse(*i)))
                .map(|(i, _)| i)
        })
}

fn metadata(
    sources: &[SourceState],
    vehicle: Option<usize>,
    texts: &[Text],
    origin: Option<u64>,
    end: f64,
    v1: u64,
    v2: u64,
) -> Metadata {
    let (origin_ns, origin_text) = match origin {
        Some(us) => {
            sysid_core::time::origin_of(i64::try_from(us).unwrap_or(i64::MAX).saturating_mul(1000))
        }
        None => (None, None),
    };
    let mut m = Metadata {
        start_time: origin.map(meta::rfc3339_us),
        origin_ns,
        origin: origin_text,
        ..Metadata::default()
    };
    m.info.insert(
        "mavlink".into(),
        match (v1 > 0, v2 > 0) {
            (true, true) => "1 and 2",
            (true, false) => "1",
            _ => "2",
        }
        .into(),
    );
    let list: Vec<String> = sources
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let role = if Some(i) == vehicle { " vehicle" } else { "" };
            format!("{}:{}{role} ({} messages)", s.sysid, s.compid, s.messages)
        })
        .collect();
    m.info.insert("sources".into(), list.join(", "));
    let Some(v) = vehicle else {
        return m;
    };
    let s = &sources[v];
    m.info.insert("sysid".into(), s.sysid.to_string());
    m.info.insert("compid".into(), s.compid.to_string());
    if let Some(p) = &s.heartbeat_payload {
        // The crate's typed decode names the enums; a value newer than its XML stays a number.
        let typed = MavMessage::parse(MavlinkVersion::V2, HEARTBEAT, p);
        let (ty, ap) = match typed {
            Ok(MavMessage::HEARTBEAT(h)) => {
                (format!("{:?}", h.mavtype), format!("{:?}", h.autopilot))
            }
            _ => (
                p.get(4).map_or_else(String::new, u8::to_string),
                p.get(5).map_or_else(String::new, u8::to_string),
            ),
        };
        m.info.insert("mav_type".into(), ty);
        m.info.insert("autopilot".into(), ap);
    }
    let mut vehicle_id = None;
    if let Some(p) = &s.autopilot_version
        && let Some(c) = compiled_index(AUTOPILOT_VERSION).map(|i| &dialect().compiled[i])
    {
        let num = |name: &str| c.num(p, name).unwrap_or(0.0);
        m.info.insert(
            "flight_sw_version".into(),
            meta::sw_version(num("flight_sw_version") as u32),
        );
        m.info.insert(
            "os_sw_version".into(),
            meta::sw_version(num("os_sw_version") as u32),
        );
        m.info.insert(
            "board_version".into(),
            (num("board_version") as u32).to_string(),
        );
        m.info
            .insert("vendor_id".into(), (num("vendor_id") as u16).to_string());
        m.info
            .insert("product_id".into(), (num("product_id") as u16).to_string());
        let custom = c.bytes(p, "flight_custom_version");
        if custom.iter().any(|&b| b != 0) {
            let hash: String = if custom.iter().all(|b| b.is_ascii_alphanumeric() || *b == 0) {
                custom
                    .iter()
                    .take_while(|&&b| b != 0)
                    .map(|&b| char::from(b))
                    .collect()
            } else {
                custom.iter().map(|b| format!("{b:02x}")).collect()
            };
            m.info.insert("flight_custom_version".into(), hash);
        }
        // `uid` is a little-endian uint64, shown as that number in hex.
        let mut a = [0u8; 8];
        if let Ok(b) = <[u8; 8]>::try_from(c.bytes(p, "uid")) {
            a = b;
        }
        let uid = u64::from_le_bytes(a);
        let uid = (uid != 0).then(|| format!("{uid:016X}"));
        let uid2 = meta::hex_id(c.bytes(p, "uid2"));
        if let Some(h) = &uid {
            m.info.insert("uid".into(), h.clone());
        }
        if let Some(h) = &uid2 {
            m.info.insert("uid2".into(), h.clone());
        }
        vehicle_id = uid2.or(uid);
    }
    m.vehicle = Some(vehicle_id.unwrap_or_else(|| format!("mavlink-sysid-{}", s.sysid)));

    let px4 = s.autopilot == Some(meta::AUTOPILOT_PX4);
    for (name, &(value, ty)) in &s.params {
        m.parameters
            .insert(name.clone(), param_value(value, ty, px4));
    }

    let copter = s.autopilot == Some(meta::AUTOPILOT_ARDUPILOT)
        && s.mav_type.is_some_and(meta::is_copter_type);
    for (k, &(start, mode)) in s.modes.iter().enumerate() {
        let name = if copter {
            meta::copter_mode_name(mode).map(str::to_string)
        } else {
            None
        };
        m.modes.push(ModeSegment {
            mode: name.unwrap_or_else(|| mode.to_string()),
            start,
            end: s.modes.get(k + 1).map_or(end, |n| n.0),
        });
    }

    m.messages = assemble_texts(texts.iter().filter(|t| sources[t.source].sysid == s.sysid));
    m
}

/// A PARAM_VALUE value: ArduPilot sends every type converted to float; PX4 sends integer types
/// as their bytes in the float's place.
fn param_value(value: f32, ty: u8, bytewise: bool) -> f64 {
    if !bytewise {
        return f64::from(value);
    }
    let bits = value.to_bits();
    match ty {
        1 => f64::from(bits as u8),
        2 => f64::from(bits as u8 as i8),
        3 => f64::from(bits as u16),
        4 => f64::from(bits as u16 as i16),
        5 => f64::from(bits),
        6 => f64::from(bits as i32),
        _ => f64::from(value),
    }
}

/// STATUSTEXT texts, MAVLink 2 chunks (same non-zero `id`, increasing `chunk_seq`) joined; a
/// text ends with a chunk shorter than 50 characters.
fn assemble_texts<'a>(texts: impl Iterator<Item = &'a Text>) -> Vec<LogMessage> {
    let mut out: Vec<LogMessage> = Vec::new();
    // (source, id) of the text still being assembled, and its index in `out`.
    let mut open: Option<((usize, u16), usize)> = None;
    for t in texts {
        let level = Some(meta::severity_name(t.severity));
        if t.id != 0 {
            if let Some((key, i)) = open
                && key == (t.source, t.id)
                && t.chunk_seq > 0
            {
                out[i].text.push_str(&t.text);
            } else {
                out.push(LogMessage {
                    time: t.time,
                    level,
                    text: t.text.clone(),
                });
                open = Some(((t.source, t.id), out.len() - 1));
            }
            if t.text.len() < 50 {
                open = None;
            }
        } else {
            out.push(LogMessage {
                time: t.time,
                level,
                text: t.text.clone(),
            });
        }
    }
    out
}

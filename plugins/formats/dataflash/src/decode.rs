//! The record loop: framing, resynchronisation, per-type decode plans, channels and metadata.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;

use sysid_core::log::{Channel, FlightLog, LogMessage, Metadata, ModeSegment, Times};
use sysid_core::{Error, Result};

use crate::format::{
    FMT_LEN, FMT_TYPE, Field, Format, HEAD1, HEAD2, Kind, cstr, parse_layout, read, text,
};
use crate::meta;
use crate::source::Source;
use crate::{DataflashOptions, DecodedLog, ID, MessageType};

/// At most this many distinct instance values per message type; real logs have a handful
/// (NVF names reach dozens). Protects memory and time against crafted files.
const MAX_INSTANCES: usize = 1024;
/// At most this many channels in all (a full modern log has a few thousand): with 1024
/// instances of many types a crafted file could otherwise ask for ~100 bytes of channel
/// bookkeeping per input byte.
const MAX_CHANNELS: usize = 100_000;
/// Damaged regions reported one by one; later ones are summed up in one warning.
const MAX_SKIP_WARNINGS: usize = 16;
/// Records collected per group before they move into the channels (see [`Group`]).
const BATCH: usize = 256;

/// A numeric column feeding one channel per instance.
#[derive(Debug, Clone)]
struct Op {
    offset: usize,
    kind: Kind,
    div: Option<f64>,
    /// Column index in the format (for FMTU units).
    col: usize,
    /// Channel name after `MSG/` or `MSG[i]/`: the column name, `x[3]` for array elements.
    label: String,
}

/// A field read by the metadata handlers.
#[derive(Debug, Clone, Copy)]
struct At {
    offset: usize,
    kind: Kind,
}

impl At {
    fn of(f: &Field) -> At {
        At {
            offset: f.offset,
            kind: f.kind,
        }
    }

    #[inline(always)]
    fn num(self, rec: &[u8]) -> f64 {
        read(rec, self.offset, self.kind)
    }

    fn bytes(self, rec: &[u8]) -> &[u8] {
        rec.get(self.offset..self.offset + self.kind.size())
            .unwrap_or(&[])
    }
}

/// What a message type means beyond its channels.
#[derive(Debug, Clone)]
enum Special {
    None,
    Fmtu {
        ty: At,
        units: At,
        mults: At,
    },
    Unit {
        id: At,
        label: At,
    },
    Mult {
        id: At,
        mult: At,
    },
    Parm {
        name: At,
        value: At,
    },
    Msg {
        text: At,
    },
    Mode {
        num: At,
    },
    Ver(Vec<(String, At)>),
    Gps {
        week: At,
        ms: At,
        status: Option<At>,
    },
}

/// One instance of a message type: one channel per op, the times of its records, and the values
/// not yet moved into the channels.
///
/// The channels of a group share one time vector while the group is active; each gets its copy
/// when the group is released (plan dropped, or the end of the log). Values are collected row by
/// row and moved into the channels every [`BATCH`] records: one sequential write stream per group
/// instead of two scattered ones per channel, which is what bounds the decoder's speed.
#[derive(Debug, Default)]
struct Group {
    chans: Vec<u32>,
    times: Vec<f64>,
    rows: Vec<f64>,
    /// Records in `rows`.
    pending: usize,
    /// A record's time was not after the previous one's (checked while the times are in cache).
    unordered: bool,
}

impl Group {
    fn new(chans: Vec<u32>) -> Group {
        Group {
            chans,
            ..Group::default()
        }
    }

    /// Moves the collected values into the channels.
    fn flush(&mut self, chans: &mut [ChanBuf]) {
        let width = self.chans.len();
        if self.pending == 0 || width == 0 {
            return;
        }
        for (j, &c) in self.chans.iter().enumerate() {
            if let Some(ch) = chans.get_mut(c as usize) {
                // `chunks_exact` has an exact length, so `extend` reserves once and writes
                // without a capacity check per value.
                ch.values
                    .extend(self.rows.chunks_exact(width).map(|row| row[j]));
            }
        }
        self.rows.clear();
        self.pending = 0;
    }

    /// Flushes and gives every channel its times; the channels are free for another group.
    ///
    /// Channels with no samples before this group (the usual case: a group is released at the
    /// end of the log) share the group's times as one [`Times`]; a channel that already has
    /// samples (its name came back after an FMTU) gets them appended to its own copy.
    fn release(&mut self, chans: &mut [ChanBuf]) {
        self.flush(chans);
        let fresh = self.chans.iter().all(|&c| {
            chans
                .get(c as usize)
                .is_none_or(|ch| ch.time.is_empty() && ch.shared.is_none())
        });
        if fresh {
            let times = Times::from(std::mem::take(&mut self.times));
            for &c in &self.chans {
                if let Some(ch) = chans.get_mut(c as usize) {
                    ch.unordered |= self.unordered;
                    ch.shared = Some(times.clone());
                    ch.owned = false;
                }
            }
            return;
        }
        for &c in &self.chans {
            if let Some(ch) = chans.get_mut(c as usize) {
                let joins_in_order = match (ch.last_time(), self.times.first()) {
                    (Some(a), Some(&b)) => b > a,
                    _ => true,
                };
                ch.unordered |= self.unordered || !joins_in_order;
                ch.times_mut().extend_from_slice(&self.times);
                ch.owned = false;
            }
        }
        self.times = Vec::new();
    }
}

/// How to decode records of one type, built at its first record after its FMT (or FMTU).
#[derive(Debug)]
struct Plan {
    time: Option<(At, f64)>,
    ops: Vec<Op>,
    /// Instance column index and where to read it.
    instance: Option<(usize, At)>,
    groups: Vec<Group>,
    /// Group by the raw bytes of the instance field, and by its label (distinct bytes can give
    /// one label, e.g. text after a NUL).
    index: HashMap<Box<[u8]>, usize>,
    by_label: HashMap<String, usize>,
    last: usize,
    last_key: Vec<u8>,
    dropped: u64,
    special: Special,
}

/// A channel being filled.
#[derive(Debug, Default)]
struct ChanBuf {
    name: String,
    /// Times of the samples so far, unless they are in `shared`.
    time: Vec<f64>,
    /// The times, shared with the other channels of a released group; `time` is then empty.
    shared: Option<Times>,
    values: Vec<f64>,
    unit_id: u8,
    mult_id: u8,
    ch: u8,
    alive: bool,
    /// True while an active group writes this channel (its times are then in the group).
    owned: bool,
    /// Some time stamp is not after the one before it.
    unordered: bool,
}

impl ChanBuf {
    fn last_time(&self) -> Option<f64> {
        match &self.shared {
            Some(t) => t.last().copied(),
            None => self.time.last().copied(),
        }
    }

    /// The times as this channel's own vector, copied out of `shared` if need be.
    fn times_mut(&mut self) -> &mut Vec<f64> {
        if let Some(t) = self.shared.take() {
            self.time = t.to_vec();
        }
        &mut self.time
    }

    fn take_times(&mut self) -> Vec<f64> {
        match self.shared.take() {
            Some(t) => t.to_vec(),
            None => std::mem::take(&mut self.time),
        }
    }
}

/// A contiguous run of bytes that were not part of a decoded record.
#[derive(Debug)]
struct Skip {
    start: u64,
    len: u64,
    reason: String,
}

struct State {
    options: DataflashOptions,
    formats: Vec<Option<Format>>,
    /// Record length of each decodable type, 0 for unknown or undecodable types.
    lens: [usize; 256],
    plans: Vec<Option<Box<Plan>>>,
    counts: [u64; 256],
    totals: BTreeMap<String, MessageType>,
    chans: Vec<ChanBuf>,
    by_name: HashMap<String, u32>,
    units: HashMap<u8, String>,
    mults: HashMap<u8, f64>,
    /// True once the log defines an FMTU type: instance fields then come from FMTU only.
    modern: bool,
    last_time: f64,
    max_time: f64,
    records: u64,
    params: BTreeMap<String, f64>,
    messages: Vec<LogMessage>,
    mode_events: Vec<(f64, i64)>,
    ver: BTreeMap<String, String>,
    vehicle_kind: Option<&'static str>,
    start_time: Option<String>,
    skip: Option<Skip>,
    skip_regions: usize,
    skip_bytes: u64,
    warnings: Vec<String>,
    /// Plan to drop once the current record is done (FMTU describing its own record's type).
    pending_drop: Option<u8>,
}

pub(crate) fn decode(reader: &mut dyn Read, options: &DataflashOptions) -> Result<DecodedLog> {
    let mut src = Source::new(reader);
    if !src.fill(3)? {
        let n = src.window().len();
        let reason = if n == 0 {
            "the file is empty; a DataFlash log starts with an FMT record (bytes A3 95 80)"
                .to_string()
        } else {
            format!(
                "the file has only {n} byte(s); a DataFlash log starts with an FMT record \
                 (bytes A3 95 80)"
            )
        };
        return Err(Error::decode(ID, Some(0), reason));
    }
    let w = src.window();
    if w[0] != HEAD1 || w[1] != HEAD2 {
        return Err(Error::decode(
            ID,
            Some(0),
            format!(
                "not a DataFlash log: records start with the bytes A3 95, found {:02X} {:02X}; \
                 pick the decoder for this file's format",
                w[0], w[1]
            ),
        ));
    }

    let mut st = State::new(options.clone());
    let mut truncated: Option<(u64, String)> = None;
    loop {
        if !src.fill(3)? {
            let rest = src.window().len();
            if rest > 0 {
                if st.skip.is_some() {
                    st.skip_run(src.offset(), rest as u64, String::new);
                } else {
                    truncated = Some((
                        src.offset(),
                        format!(
                            "truncated record at the end: {rest} byte(s) remain, a record header \
                             needs 3"
                        ),
                    ));
                }
            }
            break;
        }
        let w = src.window();
        if w[0] == HEAD1 && w[1] == HEAD2 {
            let ty = w[2];
            let len = st.lens[usize::from(ty)];
            if len == 0 {
                let reason = st.unknown_reason(ty);
                st.skip_run(src.offset(), 1, || reason);
                src.consume(1);
                continue;
            }
            if w.len() < len && !src.fill(len)? {
                let name = st.type_name(ty);
                truncated = Some((
                    src.offset(),
                    format!(
                        "truncated record at the end: `{name}` needs {len} bytes, only {} remain",
                        src.window().len()
                    ),
                ));
                break;
            }
            if st.skip.is_some() {
                st.end_skip();
            }
            let offset = src.offset();
            let rec = &src.window()[..len];
            st.record(ty, rec, offset);
            src.consume(len);
        } else {
            // Nothing can start before the next 0xA3.
            let n = w[1..]
                .iter()
                .position(|&b| b == HEAD1)
                .map_or(w.len(), |i| i + 1);
            st.skip_run(src.offset(), n as u64, || {
                "no record header (A3 95) where a record should start".to_string()
            });
            src.consume(n);
        }
    }
    st.end_skip();

    if st.records == 0 {
        let (offset, reason) = truncated.unwrap_or_else(|| {
            (
                0,
                format!(
                    "no record could be decoded ({} bytes skipped); the file is not a DataFlash \
                     log or is damaged from its start",
                    st.skip_bytes
                ),
            )
        });
        return Err(Error::decode(ID, Some(offset), reason));
    }
    if let Some((offset, reason)) = truncated {
        st.warnings.push(format!(
            "{reason} (at byte {offset}); everything before it was decoded"
        ));
    }
    Ok(st.finish())
}

impl State {
    fn new(options: DataflashOptions) -> State {
        let mut formats: Vec<Option<Format>> = (0..256).map(|_| None).collect();
        formats[usize::from(FMT_TYPE)] = Some(Format::fmt());
        let mut lens = [0usize; 256];
        lens[usize::from(FMT_TYPE)] = FMT_LEN;
        State {
            options,
            formats,
            lens,
            plans: (0..256).map(|_| None).collect(),
            counts: [0; 256],
            totals: BTreeMap::new(),
            chans: Vec::new(),
            by_name: HashMap::new(),
            units: HashMap::new(),
            mults: HashMap::new(),
            modern: false,
            last_time: 0.0,
            max_time: f64::NEG_INFINITY,
            records: 0,
            params: BTreeMap::new(),
            messages: Vec::new(),
            mode_events: Vec::new(),
            ver: BTreeMap::new(),
            vehicle_kind: None,
            start_time: None,
            skip: None,
            skip_regions: 0,
            skip_bytes: 0,
            warnings: Vec::new(),
            pending_drop: None,
        }
    }

    fn type_name(&self, ty: u8) -> String {
        self.formats[usize::from(ty)]
            .as_ref()
            .map_or_else(|| format!("type {ty}"), |f| f.name.clone())
    }

    fn unknown_reason(&self, ty: u8) -> String {
        match &self.formats[usize::from(ty)] {
            Some(f) => format!(
                "records of type {ty} `{}` cannot be decoded: {}",
                f.name,
                f.problem.as_deref().unwrap_or("bad format")
            ),
            None => format!("unknown message type {ty} (no FMT record defines it)"),
        }
    }

    /// Extends the current skipped region (or starts one at `start`).
    fn skip_run(&mut self, start: u64, n: u64, reason: impl FnOnce() -> String) {
        self.skip_bytes += n;
        match &mut self.skip {
            Some(s) => s.len += n,
            None => {
                self.skip = Some(Skip {
                    start,
                    len: n,
                    reason: reason(),
                })
            }
        }
    }

    fn end_skip(&mut self) {
        if let Some(s) = self.skip.take() {
            self.skip_regions += 1;
            if self.skip_regions <= MAX_SKIP_WARNINGS {
                self.warnings.push(format!(
                    "skipped {} byte(s) at byte {}: {}; decoding resumed at the next record header",
                    s.len, s.start, s.reason
                ));
            }
        }
    }

    fn record(&mut self, ty: u8, rec: &[u8], offset: u64) {
        self.records += 1;
        self.counts[usize::from(ty)] += 1;
        if ty == FMT_TYPE {
            self.on_fmt(rec, offset);
            return;
        }
        let mut plan = match self.plans[usize::from(ty)].take() {
            Some(p) => p,
            None => Box::new(self.build_plan(ty)),
        };
        self.apply(ty, &mut plan, rec);
        self.plans[usize::from(ty)] = Some(plan);
        if let Some(t) = self.pending_drop.take() {
            self.drop_plan(t);
        }
    }

    fn on_fmt(&mut self, rec: &[u8], offset: u64) {
        let ty = rec[3];
        let len = usize::from(rec[4]);
        let name = text(&rec[5..9]);
        let format = cstr(&rec[9..25]);
        let columns = text(&rec[25..89]);
        if ty == FMT_TYPE {
            // The FMT layout is fixed; a record redefining it is ignored rather than trusted.
            if len != FMT_LEN || format != b"BBnNZ" {
                self.warnings.push(format!(
                    "ignored an FMT record at byte {offset} that redefines FMT itself as \
                     `{}` with length {len}",
                    String::from_utf8_lossy(format)
                ));
            }
            return;
        }
        let mut layout = parse_layout(name, len, format, &columns);
        let i = usize::from(ty);
        self.flush_count(ty);
        if let Some(old) = &self.formats[i] {
            // pymavlink keeps FMTU information across a redefinition of the same type.
            if old.name == layout.name && old.has_fmtu {
                layout.unit_ids = old.unit_ids.clone();
                layout.mult_ids = old.mult_ids.clone();
                layout.has_fmtu = true;
            }
        }
        if let Some(p) = &layout.problem {
            self.warnings.push(format!(
                "message type {ty} `{}` (FMT at byte {offset}) cannot be decoded: {p}; its records \
                 are skipped",
                layout.name
            ));
        }
        if layout.name == "FMTU" {
            self.modern = true;
        }
        self.lens[i] = if layout.problem.is_none() {
            layout.len
        } else {
            0
        };
        self.formats[i] = Some(layout);
        self.drop_plan(ty);
    }

    /// Forgets the plan of `ty` after moving its collected records into the channels.
    fn drop_plan(&mut self, ty: u8) {
        if let Some(mut plan) = self.plans[usize::from(ty)].take() {
            for g in &mut plan.groups {
                g.release(&mut self.chans);
            }
        }
    }

    /// Moves the record count of type `ty` into the per-name totals (before `ty` changes).
    fn flush_count(&mut self, ty: u8) {
        let i = usize::from(ty);
        let n = std::mem::take(&mut self.counts[i]);
        if n == 0 {
            return;
        }
        let name = self.type_name(ty);
        let (time_field, instance_field) = match &self.formats[i] {
            Some(f) => (
                time_column(f).map(|(c, _)| f.fields[c].name.clone()),
                instance_column(f, self.modern).map(|c| f.fields[c].name.clone()),
            ),
            None => (None, None),
        };
        let e = self.totals.entry(name.clone()).or_insert(MessageType {
            name,
            count: 0,
            time_field: None,
            instance_field: None,
        });
        e.count += n;
        if e.time_field.is_none() {
            e.time_field = time_field;
        }
        if e.instance_field.is_none() {
            e.instance_field = instance_field;
        }
    }

    fn build_plan(&mut self, ty: u8) -> Plan {
        let i = usize::from(ty);
        let empty = Plan {
            time: None,
            ops: Vec::new(),
            instance: None,
            groups: Vec::new(),
            index: HashMap::new(),
            by_label: HashMap::new(),
            last: usize::MAX,
            last_key: Vec::new(),
            dropped: 0,
            special: Special::None,
        };
        let Some(fmt) = self.formats[i].as_ref() else {
            return empty;
        };
        let col = |n: &str| fmt.column(n).map(|c| &fmt.fields[c]);
        let num = |n: &str| col(n).filter(|f| !matches!(f.kind, Kind::Text(_) | Kind::I16x32));
        let txt = |n: &str| col(n).filter(|f| matches!(f.kind, Kind::Text(_)));

        let time = time_column(fmt).map(|(c, div)| (At::of(&fmt.fields[c]), div));
        let instance = instance_column(fmt, self.modern).map(|c| (c, At::of(&fmt.fields[c])));

        let special = match fmt.name.as_str() {
            "FMTU" => match (num("FmtType"), txt("UnitIds"), txt("MultIds")) {
                (Some(a), Some(b), Some(c)) => Special::Fmtu {
                    ty: At::of(a),
                    units: At::of(b),
                    mults: At::of(c),
                },
                _ => Special::None,
            },
            "UNIT" => match (num("Id"), txt("Label")) {
                (Some(a), Some(b)) => Special::Unit {
                    id: At::of(a),
                    label: At::of(b),
                },
                _ => Special::None,
            },
            "MULT" => match (num("Id"), num("Mult")) {
                (Some(a), Some(b)) => Special::Mult {
                    id: At::of(a),
                    mult: At::of(b),
                },
                _ => Special::None,
            },
            "PARM" => match (txt("Name"), num("Value")) {
                (Some(a), Some(b)) => Special::Parm {
                    name: At::of(a),
                    value: At::of(b),
                },
                _ => Special::None,
            },
            "MSG" => txt("Message").map_or(Special::None, |f| Special::Msg { text: At::of(f) }),
            "MODE" => num("ModeNum")
                .or_else(|| num("Mode"))
                .map_or(Special::None, |f| Special::Mode { num: At::of(f) }),
            "VER" => Special::Ver(
                fmt.fields
                    .iter()
                    .filter(|f| ["BT", "BST", "FWS", "GH", "APJ", "BU", "FWT"].contains(&&*f.name))
                    .map(|f| (f.name.clone(), At::of(f)))
                    .collect(),
            ),
            n if n.starts_with("GPS") => {
                let week = num("GWk").or_else(|| num("Week"));
                let ms = num("GMS").or_else(|| {
                    if col("T").is_some() {
                        num("TimeMS")
                    } else {
                        None
                    }
                });
                match (week, ms) {
                    (Some(w), Some(m)) if time.is_some() => Special::Gps {
                        week: At::of(w),
                        ms: At::of(m),
                        status: num("Status").map(At::of),
                    },
                    _ => Special::None,
                }
            }
            _ => Special::None,
        };

        // Description records are metadata, not signals.
        let channels = !matches!(fmt.name.as_str(), "FMT" | "FMTU" | "UNIT" | "MULT" | "PARM");
        let mut ops = Vec::new();
        if channels {
            for (c, f) in fmt.fields.iter().enumerate() {
                let is_time = time.is_some_and(|(at, _)| at.offset == f.offset);
                let is_instance = instance.is_some_and(|(ic, _)| ic == c);
                if is_time || is_instance {
                    continue;
                }
                match f.kind {
                    Kind::Text(_) => {}
                    Kind::I16x32 => {
                        for k in 0..32 {
                            ops.push(Op {
                                offset: f.offset + 2 * k,
                                kind: Kind::I16,
                                div: None,
                                col: c,
                                label: format!("{}[{k}]", f.name),
                            });
                        }
                    }
                    kind => ops.push(Op {
                        offset: f.offset,
                        kind,
                        div: f.div,
                        col: c,
                        label: f.name.clone(),
                    }),
                }
            }
        }
        let mut plan = Plan {
            time,
            ops,
            instance,
            special,
            ..empty
        };
        if plan.instance.is_none() && !plan.ops.is_empty() {
            let chans = make_group(
                &mut self.chans,
                &mut self.by_name,
                fmt,
                &plan.ops,
                None,
                Some(ty),
            );
            plan.groups.push(Group::new(chans));
            plan.last = 0;
        }
        plan
    }

    #[inline]
    fn apply(&mut self, ty: u8, plan: &mut Plan, rec: &[u8]) {
        let time = match plan.time {
            Some((at, div)) => {
                let t = at.num(rec) / div;
                self.last_time = t;
                if t > self.max_time {
                    self.max_time = t;
                }
                t
            }
            None => self.last_time,
        };
        if !plan.ops.is_empty() {
            let g = match plan.instance {
                None => 0,
                Some((_, at)) => {
                    let key = at.bytes(rec);
                    if plan.last != usize::MAX && plan.last_key.as_slice() == key {
                        plan.last
                    } else if let Some(&g) = plan.index.get(key) {
                        plan.last = g;
                        plan.last_key.clear();
                        plan.last_key.extend_from_slice(key);
                        g
                    } else {
                        let g = self.new_instance(ty, plan, at, rec);
                        if g != usize::MAX {
                            if plan.index.len() < 4 * MAX_INSTANCES {
                                plan.index.insert(key.into(), g);
                            }
                            plan.last = g;
                            plan.last_key.clear();
                            plan.last_key.extend_from_slice(key);
                        }
                        g
                    }
                }
            };
            if let Some(group) = plan.groups.get_mut(g) {
                if group
                    .times
                    .last()
                    .is_some_and(|&last| not_after(time, last))
                {
                    group.unordered = true;
                }
                group.times.push(time);
                group.rows.extend(plan.ops.iter().map(|op| {
                    let raw = read(rec, op.offset, op.kind);
                    match op.div {
                        Some(d) => raw / d,
                        None => raw,
                    }
                }));
                group.pending += 1;
                if group.pending >= BATCH {
                    group.flush(&mut self.chans);
                }
            } else {
                plan.dropped += 1;
            }
        }
        if !matches!(plan.special, Special::None) {
            self.special(&plan.special, rec, time);
        }
    }

    /// The group for an instance value not seen as these bytes before: by its label, or a new
    /// one; `usize::MAX` past [`MAX_INSTANCES`].
    #[inline(never)]
    fn new_instance(&mut self, ty: u8, plan: &mut Plan, at: At, rec: &[u8]) -> usize {
        let label = instance_label(at, rec);
        if let Some(&g) = plan.by_label.get(&label) {
            return g;
        }
        if plan.groups.len() >= MAX_INSTANCES || self.chans.len() + plan.ops.len() > MAX_CHANNELS {
            return usize::MAX;
        }
        let chans = match self.formats[usize::from(ty)].as_ref() {
            Some(f) => make_group(
                &mut self.chans,
                &mut self.by_name,
                f,
                &plan.ops,
                Some(&label),
                Some(ty),
            ),
            None => Vec::new(),
        };
        plan.groups.push(Group::new(chans));
        let g = plan.groups.len() - 1;
        plan.by_label.insert(label, g);
        g
    }

    #[inline(never)]
    fn special(&mut self, special: &Special, rec: &[u8], time: f64) {
        match special {
            Special::None => {}
            Special::Fmtu { ty, units, mults } => {
                let target = ty.num(rec);
                if (0.0..256.0).contains(&target) {
                    let units = cstr(units.bytes(rec)).to_vec();
                    let mults = cstr(mults.bytes(rec)).to_vec();
                    self.on_fmtu(target as u8, units, mults);
                }
            }
            Special::Unit { id, label } => {
                self.units
                    .insert(id.num(rec) as i64 as u8, text(label.bytes(rec)));
            }
            Special::Mult { id, mult } => {
                self.mults
                    .insert(id.num(rec) as i64 as u8, meta::round7(mult.num(rec)));
            }
            Special::Parm { name, value } => {
                let name = text(name.bytes(rec));
                if !name.is_empty() {
                    self.params.insert(name, value.num(rec));
                }
            }
            Special::Msg { text: at } => {
                let t = text(at.bytes(rec));
                if self.vehicle_kind.is_none() && meta::is_firmware_banner(&t) {
                    self.vehicle_kind = meta::vehicle_kind_from_text(&t);
                }
                self.messages.push(LogMessage {
                    time,
                    level: None,
                    text: t,
                });
            }
            Special::Mode { num } => self.mode_events.push((time, num.num(rec) as i64)),
            Special::Ver(fields) => {
                for (name, at) in fields {
                    let v = match at.kind {
                        Kind::Text(_) => text(at.bytes(rec)),
                        _ if name == "GH" => format!("{:08x}", at.num(rec) as u32),
                        _ => format!("{}", at.num(rec)),
                    };
                    self.ver.entry(format!("ver.{name}")).or_insert(v);
                }
                if let (None, Some((_, at))) =
                    (self.vehicle_kind, fields.iter().find(|(n, _)| n == "BU"))
                {
                    self.vehicle_kind = meta::vehicle_kind_from_build(at.num(rec) as i64);
                }
            }
            Special::Gps { week, ms, status } => {
                let week = week.num(rec);
                let fix = status.is_none_or(|s| s.num(rec) >= 3.0);
                if self.start_time.is_none() && fix && week > 0.0 {
                    let utc = meta::gps_to_unix(week, ms.num(rec));
                    self.start_time = meta::iso_utc(utc - time);
                }
            }
        }
    }

    fn on_fmtu(&mut self, ty: u8, units: Vec<u8>, mults: Vec<u8>) {
        let i = usize::from(ty);
        let Some(fmt) = self.formats[i].as_mut() else {
            return;
        };
        fmt.unit_ids = units;
        fmt.mult_ids = mults;
        fmt.has_fmtu = true;
        let new_instance = fmt.fmtu_instance().filter(|&c| c < fmt.fields.len());
        // Count what came so far under the plan that decoded it (its time and instance fields).
        self.flush_count(ty);
        let Some(mut plan) = self.plans[i].take() else {
            self.pending_drop = Some(ty);
            return;
        };
        for g in &mut plan.groups {
            g.release(&mut self.chans);
        }
        let old_instance = plan.instance.map(|(c, _)| c);
        if old_instance != new_instance {
            self.rekey(ty, &plan, new_instance);
        }
        // Channels that keep their name pick up the units; the plan is rebuilt on the next
        // record so that new instances do too.
        if let Some(fmt) = self.formats[i].as_ref() {
            for g in &plan.groups {
                for (op, &c) in plan.ops.iter().zip(&g.chans) {
                    if let Some(ch) = self.chans.get_mut(c as usize) {
                        set_units(ch, fmt, op.col);
                    }
                }
            }
        }
        self.pending_drop = Some(ty);
    }

    /// FMTU arrived after records of its type and names a different instance field than the
    /// plan used. ArduPilot writes FMTU lazily, so a modern log's first IMU records precede it:
    /// their `IMU/GyrX` samples move to `IMU[i]/GyrX` by the instance column they carry.
    fn rekey(&mut self, ty: u8, plan: &Plan, new_instance: Option<usize>) {
        let Some(fmt) = self.formats[usize::from(ty)].as_ref() else {
            return;
        };
        let (Some(inst_col), None, Some(group)) =
            (new_instance, plan.instance, plan.groups.first())
        else {
            self.warnings.push(format!(
                "FMTU for `{}` changed its instance field after records of it were decoded; \
                 earlier records keep their channel names",
                fmt.name
            ));
            return;
        };
        let Some(k) = plan.ops.iter().position(|op| op.col == inst_col) else {
            self.warnings.push(format!(
                "FMTU for `{}` names a text instance field after records of it were decoded; \
                 earlier records keep their channel names",
                fmt.name
            ));
            return;
        };
        let Some(&inst_chan) = group.chans.get(k) else {
            return;
        };
        let inst_values = std::mem::take(&mut self.chans[inst_chan as usize].values);
        kill(&mut self.chans, &mut self.by_name, inst_chan);
        let mut targets: HashMap<(usize, i64), u32> = HashMap::new();
        for (j, (op, &c)) in plan.ops.iter().zip(&group.chans).enumerate() {
            if j == k {
                continue;
            }
            let old = &mut self.chans[c as usize];
            let times = old.take_times();
            let values = std::mem::take(&mut old.values);
            kill(&mut self.chans, &mut self.by_name, c);
            for ((&t, &v), &inst) in times.iter().zip(&values).zip(&inst_values) {
                let inst = inst as i64;
                let target = *targets.entry((j, inst)).or_insert_with(|| {
                    let label = inst.to_string();
                    make_group(
                        &mut self.chans,
                        &mut self.by_name,
                        fmt,
                        std::slice::from_ref(op),
                        Some(&label),
                        None,
                    )[0]
                });
                let ch = &mut self.chans[target as usize];
                if ch.last_time().is_some_and(|last| not_after(t, last)) {
                    ch.unordered = true;
                }
                ch.times_mut().push(t);
                ch.values.push(v);
            }
        }
    }

    fn finish(mut self) -> DecodedLog {
        for ty in 0..=255u8 {
            self.flush_count(ty);
        }
        for plan in self.plans.iter_mut().flatten() {
            for g in &mut plan.groups {
                g.release(&mut self.chans);
            }
        }
        for (ty, plan) in self.plans.iter().enumerate() {
            if let Some(p) = plan.as_ref().filter(|p| p.dropped > 0) {
                let name = self.formats[ty].as_ref().map_or("?", |f| f.name.as_str());
                self.warnings.push(format!(
                    "dropped {} record(s) of `{name}`: more than {MAX_INSTANCES} distinct \
                     instance values (or {MAX_CHANNELS} channels in all)",
                    p.dropped
                ));
            }
        }
        if self.skip_regions > MAX_SKIP_WARNINGS {
            self.warnings.push(format!(
                "{} more damaged region(s) were skipped; {} byte(s) skipped in all",
                self.skip_regions - MAX_SKIP_WARNINGS,
                self.skip_bytes
            ));
        }

        let mut channels: Vec<Channel> = Vec::with_capacity(self.chans.len());
        let mut not_increasing = Vec::new();
        for c in std::mem::take(&mut self.chans) {
            if !c.alive {
                continue;
            }
            let mut values = c.values;
            let (unit, mult) = self.unit_of(c.unit_id, c.mult_id, c.ch);
            if let Some(m) = mult {
                for v in &mut values {
                    *v *= m;
                }
            }
            if c.unordered {
                not_increasing.push(c.name.clone());
            }
            // Channels whose times were appended to one by one (their group was released
            // more than once, e.g. around a late FMTU) still share when the times agree: the
            // fields of one message come one after another.
            let time = match c.shared {
                Some(t) => t,
                None => match channels.last() {
                    Some(prev) if same_bits(&prev.time, &c.time) => prev.time.clone(),
                    _ => Times::from(c.time),
                },
            };
            channels.push(Channel {
                name: c.name,
                unit,
                time,
                values,
            });
        }
        if !not_increasing.is_empty() {
            let shown: Vec<&str> = not_increasing.iter().take(8).map(|s| s.as_str()).collect();
            let more = if not_increasing.len() > 8 {
                ", ..."
            } else {
                ""
            };
            self.warnings.push(format!(
                "{} channel(s) have time stamps that do not strictly increase (repeated time \
                 stamps, or records without a time field, which take the last time seen): {}{more}",
                not_increasing.len(),
                shown.join(", ")
            ));
        }

        let metadata = self.metadata();
        DecodedLog {
            log: FlightLog {
                format: ID.to_string(),
                metadata,
                channels,
                warnings: self.warnings,
            },
            message_types: self.totals,
        }
    }

    /// Unit string, and the multiplier to apply when the options say so.
    fn unit_of(&self, unit_id: u8, mult_id: u8, ch: u8) -> (Option<String>, Option<f64>) {
        let unit = self
            .units
            .get(&unit_id)
            .filter(|u| !u.is_empty() && unit_id != 0)
            .cloned();
        let own_scale = matches!(ch, b'c' | b'C' | b'e' | b'E' | b'L');
        let mult = self
            .mults
            .get(&mult_id)
            .copied()
            .filter(|&m| mult_id != 0 && !own_scale && m != 0.0 && m != 1.0);
        match (unit, mult) {
            (u, Some(m)) if self.options.apply_multipliers => (u, Some(m)),
            (Some(u), Some(m)) => (Some(meta::unit_with_multiplier(&u, m)), None),
            (u, _) => (u, None),
        }
    }

    fn metadata(&mut self) -> Metadata {
        let mut info = std::mem::take(&mut self.ver);
        let mut board = None;
        for m in &self.messages {
            let t = m.text.as_str();
            if meta::is_firmware_banner(t) {
                info.entry("firmware".into())
                    .or_insert_with(|| t.to_string());
            } else if t.starts_with("ChibiOS:") || t.starts_with("PX4:") || t.starts_with("NuttX") {
                info.entry("os".into()).or_insert_with(|| t.to_string());
            } else if let Some(f) = t.strip_prefix("Frame: ") {
                info.entry("frame".into()).or_insert_with(|| f.to_string());
            } else if board.is_none() {
                board = meta::board_line(t);
            }
        }
        if let Some((name, uid)) = &board {
            info.insert("board".into(), name.clone());
            info.insert("board_uid".into(), uid.clone());
        }
        if let Some(k) = self.vehicle_kind {
            info.insert("vehicle_type".into(), k.to_string());
        }
        let sysid = self.params.get("SYSID_THISMAV").copied();
        if let Some(s) = sysid {
            info.insert("sysid_thismav".into(), format!("{s}"));
        }
        let vehicle = match (&board, sysid) {
            (Some((name, uid)), _) => Some(format!("{name} {uid}")),
            (None, Some(s)) => Some(format!("SYSID_THISMAV={s}")),
            _ => None,
        };

        let copter = self.vehicle_kind == Some("copter");
        let end = if self.max_time.is_finite() {
            self.max_time
        } else {
            self.last_time
        };
        let mut modes: Vec<ModeSegment> = Vec::new();
        for &(t, n) in &self.mode_events {
            let name = match meta::copter_mode_name(n) {
                Some(s) if copter => s.to_string(),
                _ => n.to_string(),
            };
            if modes.last().is_some_and(|m| m.mode == name) {
                continue;
            }
            if let Some(prev) = modes.last_mut() {
                prev.end = t;
            }
            modes.push(ModeSegment {
                mode: name,
                start: t,
                end: t,
            });
        }
        if let Some(last) = modes.last_mut() {
            last.end = end.max(last.start);
        }

        Metadata {
            vehicle,
            start_time: self.start_time.take(),
            info,
            parameters: std::mem::take(&mut self.params),
            modes,
            messages: std::mem::take(&mut self.messages),
            // Boot clock: channel times are TimeUS/TimeMS since boot, exact in f64.
            origin_ns: Some(0),
            origin: None,
        }
    }
}

/// The time column and its divisor to seconds: `TimeUS`, else old GPS's `T` (its `TimeMS` is
/// the GPS time of week), else `TimeMS`.
fn time_column(fmt: &Format) -> Option<(usize, f64)> {
    let numeric = |n: &str| {
        fmt.column(n)
            .filter(|&c| !matches!(fmt.fields[c].kind, Kind::Text(_) | Kind::I16x32))
    };
    if let Some(c) = numeric("TimeUS") {
        return Some((c, 1e6));
    }
    if let (true, Some(c)) = (
        fmt.name.starts_with("GPS") && fmt.column("Week").is_some(),
        numeric("T"),
    ) {
        return Some((c, 1e3));
    }
    numeric("TimeMS").map(|c| (c, 1e3))
}

/// The instance column: FMTU's `#`; in old logs without FMTU, an integer column named `I` or
/// `Instance`; none for a modern log's type whose FMTU has not arrived yet.
fn instance_column(fmt: &Format, modern: bool) -> Option<usize> {
    let c = if fmt.has_fmtu {
        fmt.fmtu_instance()
    } else if !modern {
        fmt.fields
            .iter()
            .position(|f| (f.name == "I" || f.name == "Instance") && f.kind.is_integer())
    } else {
        None
    };
    c.filter(|&c| c < fmt.fields.len())
}

/// True unless `t` is strictly after `last` (NaN stamps count as out of order).
#[inline(always)]
fn not_after(t: f64, last: f64) -> bool {
    t.partial_cmp(&last) != Some(std::cmp::Ordering::Greater)
}

/// Instance value as it appears in channel names: the integer, or the text for text fields.
fn instance_label(at: At, rec: &[u8]) -> String {
    match at.kind {
        Kind::Text(_) => text(at.bytes(rec)),
        k if k.is_integer() => format!("{}", at.num(rec) as i64),
        _ => format!("{}", at.num(rec)),
    }
}

/// Finds or creates the channels of one group (instance) of a message type. With `owner`, the
/// group of message type `owner` takes the channels for itself; a channel another active group
/// already writes (two message types of one name) is not shared: this type's channel is named
/// `MSG#<type>/Field` instead.
fn make_group(
    chans: &mut Vec<ChanBuf>,
    by_name: &mut HashMap<String, u32>,
    fmt: &Format,
    ops: &[Op],
    instance: Option<&str>,
    owner: Option<u8>,
) -> Vec<u32> {
    ops.iter()
        .map(|op| {
            let msg = match instance {
                Some(i) => format!("{}[{i}]", fmt.name),
                None => fmt.name.clone(),
            };
            let mut name = format!("{msg}/{}", op.label);
            let taken = by_name
                .get(&name)
                .is_some_and(|&i| chans.get(i as usize).is_some_and(|c| c.owned));
            if let (Some(ty), true) = (owner, taken) {
                let inst = instance.map(|i| format!("[{i}]")).unwrap_or_default();
                name = format!("{}#{ty}{inst}/{}", fmt.name, op.label);
            }
            let idx = match by_name.get(&name) {
                Some(&i) if chans.get(i as usize).is_some_and(|c| !c.owned) => i,
                _ => {
                    let i = u32::try_from(chans.len()).unwrap_or(u32::MAX);
                    by_name.insert(name.clone(), i);
                    chans.push(ChanBuf {
                        name,
                        ch: fmt.fields.get(op.col).map_or(0, |f| f.ch),
                        alive: true,
                        ..ChanBuf::default()
                    });
                    i
                }
            };
            if let Some(ch) = chans.get_mut(idx as usize) {
                set_units(ch, fmt, op.col);
                ch.owned = owner.is_some();
            }
            idx
        })
        .collect()
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn set_units(ch: &mut ChanBuf, fmt: &Format, col: usize) {
    if fmt.has_fmtu {
        ch.unit_id = fmt.unit_ids.get(col).copied().unwrap_or(0);
        ch.mult_id = fmt.mult_ids.get(col).copied().unwrap_or(0);
    }
}

fn kill(chans: &mut [ChanBuf], by_name: &mut HashMap<String, u32>, c: u32) {
    if let Some(ch) = chans.get_mut(c as usize) {
        by_name.remove(&ch.name);
        ch.alive = false;
        ch.time = Vec::new();
        ch.shared = None;
        ch.values = Vec::new();
    }
}

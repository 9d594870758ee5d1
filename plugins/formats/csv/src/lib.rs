//! `sysid-format-csv`: the decoder for delimited text logs, CSV and DaISy `.dat` files.
//!
//! What it is: a streaming [`Decoder`] (id `csv`) that turns a table of numbers into one
//! [`Channel`] per column, all sharing the time vector. It reads one line at a time from a
//! buffer of a few hundred KiB and never holds the whole file as text.
//!
//! Speed: data rows take a fast path that parses each number straight from the line's bytes
//! (no UTF-8 check, no field list) and gives up on the first byte it does not expect (a
//! quote, a decimal comma, an empty cell, text, a wrong field count); the row then takes the
//! general path, which reads it by the rules below and gives the error. A row the fast path
//! accepts is read exactly as the general path would read it. Plain decimals of up to 19
//! digits (most cells of a log) are read in one pass as `m / 10^k`, the correctly rounded
//! value `fast-float2` also gives them; other numbers go to `fast-float2`.
//!
//! What it is not: no general CSV library (no multi-line quoted fields, no dates, no string
//! columns), no resampling, no unit conversion other than of the time column.
//!
//! # The rules, in order
//!
//! | Topic | Rule |
//! |---|---|
//! | Comments, blank lines | Lines whose first non-blank character is `#` or `%`, and blank lines, are skipped anywhere. Line numbers in errors count them. |
//! | Separator | Chosen once per file from the first content line: `;` if it has one (then `1,5` also reads as 1.5), else `,`, else tab when splitting on tabs differs from splitting on blanks (names with single spaces, empty cells) and no field holds a run of spaces, else runs of blanks and tabs (DaISy). A separator at the end of the first line may end every line. |
//! | Header | The first content line is data when every field is a number, else it is the header. Names are trimmed and surrounding quotes stripped (`"a, b"` and `""` work as in RFC 4180). An empty name becomes `cK` (K the 1-based column) with a warning; duplicate names are an error. |
//! | Units | A trailing bracketed group after a blank is the unit: `gyr_x [rad/s]` and `gyr_x (rad/s)` give channel `gyr_x`, unit `rad/s`. `xyz[0]` or `f(x)` (no blank) stay whole names. In whitespace files a lone `[rad/s]` token joins the name before it. |
//! | Headerless files | Columns are named by [`DecodeOptions::columns`] (its length must match the file's), else `c1, c2, ...`; these names then act exactly as a header would. |
//! | Time | [`DecodeOptions::time_column`] when given (matched exactly, then ignoring ASCII case; an error listing the columns when absent), else the first column named `t`, `time` or `timestamp` (ignoring case). In seconds; a unit `ms`, `us` (`µs`) or `ns` on the time header is converted. Times must be finite and strictly increase. |
//! | No time column | Time is `k * Ts` from `k = 0` with `Ts` = [`DecodeOptions::sample_time`]; without it `Ts = 1 s` is assumed and a warning says to pass `--ts`. |
//! | Cells | Parsed with `fast-float2` (the syntax of `str::parse::<f64>`: `1.5e-3`, `.5`, `inf`, `nan`, any case) after trimming and stripping quotes. Empty cells and text are errors naming line, column and text; `nan` and `inf` are values, with one warning per column naming its first such line. |
//! | Limits | A line may hold [`MAX_LINE_BYTES`], a file [`MAX_COLUMNS`] columns. |
//!
//! Every failure is one [`Error::Decode`] with format `csv`, the byte offset of the line at
//! fault, and one sentence saying what is wrong and what to do.

mod lines;
mod split;

use std::collections::BTreeMap;
use std::io::Read;

use sysid_core::log::median_period;
use sysid_core::{Channel, DecodeOptions, Decoder, Error, FlightLog, Metadata, Result};

use crate::lines::{Line, LineReader, RawLine};
use crate::split::{Sep, has_trailing_sep, merge_unit_tokens, name_and_unit, split_quoted};

/// The longest line accepted, in bytes (1 MiB).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// The most columns a file may have.
pub const MAX_COLUMNS: usize = 10_000;

/// Header names taken as the time column when [`DecodeOptions::time_column`] is not given,
/// compared ignoring ASCII case.
pub const DEFAULT_TIME_COLUMNS: [&str; 3] = ["t", "time", "timestamp"];

/// How much of a bad cell an error message quotes.
const QUOTE_CHARS: usize = 40;

/// The CSV / DaISy `.dat` decoder; see the crate documentation for its rules.
#[derive(Debug, Clone, Copy, Default)]
pub struct CsvDecoder;

/// The CSV decoder, boxed for the registry (which tries it last: it accepts almost any text).
pub fn decoder() -> Box<dyn Decoder> {
    Box::new(CsvDecoder)
}

impl Decoder for CsvDecoder {
    fn id(&self) -> &'static str {
        "csv"
    }

    fn summary(&self) -> &'static str {
        "delimited text (comma, semicolon, tab or blanks) with a header or DaISy-style numeric columns"
    }

    fn sniff(&self, head: &[u8]) -> bool {
        sniff_text(head)
    }

    fn decode(&self, reader: &mut dyn Read, options: &DecodeOptions) -> Result<FlightLog> {
        decode(reader, options)
    }
}

pub(crate) fn fail(offset: Option<u64>, reason: impl std::fmt::Display) -> Error {
    Error::decode("csv", offset, reason)
}

/// Text-like: no NUL byte, at most 1% control bytes other than tab, CR and LF, and a
/// non-blank line. Bytes above 127 are accepted so that a Latin-1 file reaches `decode`,
/// which says clearly that it must be UTF-8.
fn sniff_text(head: &[u8]) -> bool {
    if head.is_empty() || head.contains(&0) {
        return false;
    }
    let control = head
        .iter()
        .filter(|&&b| (b < 0x20 && !matches!(b, b'\t' | b'\n' | b'\r')) || b == 0x7f)
        .count();
    if control * 100 > head.len() {
        return false;
    }
    // A non-blank line, content or comment, makes it ours: a comment-only file then gets the
    // decoder's clear "no data" error instead of "unknown format".
    head.split(|&b| b == b'\n')
        .any(|line| line.iter().any(|b| !b.is_ascii_whitespace()))
}

fn is_skipped(text: &str) -> bool {
    is_skipped_bytes(text.as_bytes())
}

fn is_skipped_bytes(bytes: &[u8]) -> bool {
    // Bytes, not `str::starts_with`: this runs on every line and must stay a few instructions.
    match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
        None => true,
        Some(&b) => b == b'#' || b == b'%',
    }
}

/// A line with control characters other than tab is binary data, not a table.
fn looks_binary(text: &str) -> bool {
    text.chars().any(|c| c.is_control() && c != '\t')
}

fn binary_error(line: &Line<'_>) -> Error {
    fail(
        Some(line.offset),
        format!(
            "line {} holds binary data (NUL or control bytes), so this is not a CSV file; \
             check the file or name its real format",
            line.no
        ),
    )
}

/// `text` shortened to [`QUOTE_CHARS`] characters, with control characters escaped.
fn quote(text: &str) -> String {
    let mut out: String = text.chars().take(QUOTE_CHARS).collect();
    if text.chars().count() > QUOTE_CHARS {
        out.push_str("...");
    }
    out.escape_debug().to_string()
}

fn parse_number(field: &str, decimal_comma: bool) -> Option<f64> {
    if let Ok(v) = fast_float2::parse::<f64, _>(field) {
        return Some(v);
    }
    if decimal_comma && !field.contains('.') && field.matches(',').count() == 1 {
        return fast_float2::parse::<f64, _>(field.replacen(',', ".", 1)).ok();
    }
    None
}

/// Lists names for messages: all of them up to 20, else the first 20 and the count.
fn list_names(names: &[String]) -> String {
    let shown: Vec<String> = names
        .iter()
        .take(20)
        .map(|n| format!("`{}`", quote(n)))
        .collect();
    if names.len() > 20 {
        format!("{}, ... ({} in all)", shown.join(", "), names.len())
    } else {
        shown.join(", ")
    }
}

/// What is wrong with one cell, turned into a message once the column name is at hand.
enum CellProblem {
    Empty,
    NotNumber,
}

/// The table being filled, one column vector per field.
struct Table {
    sep: Sep,
    trailing_sep: bool,
    /// Channel names (unit stripped), one per field, used in messages too.
    names: Vec<String>,
    units: Vec<Option<String>>,
    columns: Vec<Vec<f64>>,
    /// First line holding a non-finite value, per column.
    non_finite: Vec<Option<usize>>,
    time: Option<TimeColumn>,
    /// Time and line of the previous row, for the strictly-increasing check.
    prev: Option<(f64, usize)>,
    /// Reused per line: parsed values and field byte ranges.
    row: Vec<f64>,
    spans: Vec<(usize, usize)>,
    /// The time cell of the row being read as an exact decimal, when it is one.
    time_cell: Option<Decimal>,
    /// Every row's time cell as an exact decimal (see [`exact_relative_times`]); `None` from
    /// the first row whose time cell is not a plain decimal.
    time_exact: Option<Vec<Decimal>>,
}

/// A plain decimal cell `±m / 10^decimals`, exactly as written.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Decimal {
    negative: bool,
    m: u64,
    decimals: u8,
}

struct TimeColumn {
    index: usize,
    scale: f64,
}

impl Table {
    fn new(sep: Sep, trailing_sep: bool, names: Vec<String>, units: Vec<Option<String>>) -> Self {
        let n = names.len();
        Table {
            sep,
            trailing_sep,
            names,
            units,
            columns: vec![Vec::new(); n],
            non_finite: vec![None; n],
            time: None,
            prev: None,
            row: Vec::with_capacity(n),
            spans: Vec::with_capacity(n),
            time_cell: None,
            time_exact: Some(Vec::new()),
        }
    }

    /// The index of the time column, when one is known.
    fn time_index(&self) -> Option<usize> {
        self.time.as_ref().map(|t| t.index)
    }

    fn rows(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    fn push_line(&mut self, line: &Line<'_>) -> Result<()> {
        let text = if self.trailing_sep {
            split::strip_trailing_sep(line.text, self.sep)
        } else {
            line.text
        };
        let quoted = match self.sep {
            Sep::Whitespace => text.contains('"'),
            sep => !self.find_spans(text, sep),
        };
        if quoted {
            let fields = split_quoted(text, self.sep, false);
            self.push_fields(fields.iter().map(String::as_str), line)
        } else if self.sep == Sep::Whitespace {
            self.push_fields(text.split_ascii_whitespace(), line)
        } else {
            let spans = std::mem::take(&mut self.spans);
            let result =
                self.push_fields(spans.iter().map(|&(a, b)| text[a..b].trim_ascii()), line);
            self.spans = spans;
            result
        }
    }

    /// Fills `self.spans` with the byte ranges of the fields; false when the line holds a
    /// quote and needs [`split_quoted`]. One pass over the bytes: with fields of a few bytes
    /// this beats `str::split`, which calls `memchr` once per field.
    fn find_spans(&mut self, text: &str, sep: Sep) -> bool {
        let sep = match sep {
            Sep::Semicolon => b';',
            Sep::Comma => b',',
            Sep::Tab | Sep::Whitespace => b'\t',
        };
        self.spans.clear();
        let mut start = 0;
        for (i, &b) in text.as_bytes().iter().enumerate() {
            if b == sep {
                self.spans.push((start, i));
                start = i + 1;
            } else if b == b'"' {
                return false;
            }
        }
        self.spans.push((start, text.len()));
        true
    }

    fn push_fields<'s>(
        &mut self,
        fields: impl Iterator<Item = &'s str>,
        line: &Line<'_>,
    ) -> Result<()> {
        let n = self.names.len();
        let decimal_comma = self.sep == Sep::Semicolon;
        self.row.clear();
        // The first bad cell is kept while counting on, so a row of the wrong length is
        // reported as such even when one of its cells is also bad.
        let mut problem: Option<(usize, CellProblem, &'s str)> = None;
        let mut count = 0usize;
        for (i, field) in fields.enumerate() {
            count = i + 1;
            if i >= n || problem.is_some() {
                continue;
            }
            if field.is_empty() {
                problem = Some((i, CellProblem::Empty, field));
                continue;
            }
            if Some(i) == self.time_index() {
                self.time_cell = if decimal_comma && field.contains(',') {
                    None
                } else {
                    exact_decimal(field.as_bytes())
                };
            }
            match parse_number(field, decimal_comma) {
                Some(v) => self.row.push(v),
                None => problem = Some((i, CellProblem::NotNumber, field)),
            }
        }
        if count != n {
            if looks_binary(line.text) {
                return Err(binary_error(line));
            }
            return Err(fail(
                Some(line.offset),
                format!(
                    "line {} has {count} fields but the table has {n} columns ({}); every row \
                     needs one value per column, with no empty cells",
                    line.no,
                    list_names(&self.names)
                ),
            ));
        }
        if let Some((i, what, text)) = problem {
            if looks_binary(line.text) {
                return Err(binary_error(line));
            }
            let name = &self.names[i];
            return Err(fail(
                Some(line.offset),
                match what {
                    CellProblem::Empty => format!(
                        "line {}, column `{name}`: the cell is empty; every cell needs a number \
                         (write nan for a missing value)",
                        line.no
                    ),
                    CellProblem::NotNumber => format!(
                        "line {}, column `{name}`: `{}` is not a number; every cell after the \
                         header must be numeric",
                        line.no,
                        quote(text)
                    ),
                },
            ));
        }
        self.accept_row(line.no, line.offset)
    }

    /// The fast path for a data row (see the crate documentation): true when it read the row
    /// into `self.row`, false when the row must take [`Table::push_line`].
    fn parse_fast(&mut self, bytes: &[u8]) -> bool {
        let sep = match self.sep {
            Sep::Semicolon => Some(b';'),
            Sep::Comma => Some(b','),
            Sep::Tab => Some(b'\t'),
            Sep::Whitespace => None,
        };
        let bytes = match (self.trailing_sep, sep) {
            (true, Some(s)) => strip_trailing_sep_bytes(bytes, s),
            _ => bytes,
        };
        // The blanks `trim_ascii` (separated files) or `split_ascii_whitespace` would remove.
        let blank = |b: u8| b.is_ascii_whitespace() && Some(b) != sep;
        let n = self.names.len();
        self.row.clear();
        let mut pos = 0;
        for col in 0..n {
            while pos < bytes.len() && blank(bytes[pos]) {
                pos += 1;
            }
            let Some((v, used)) = parse_cell(&bytes[pos..]) else {
                return false;
            };
            if Some(col) == self.time_index() {
                self.time_cell = exact_decimal(&bytes[pos..pos + used]);
            }
            pos += used;
            self.row.push(v);
            let after = pos;
            while pos < bytes.len() && blank(bytes[pos]) {
                pos += 1;
            }
            if col + 1 == n {
                break;
            }
            match sep {
                Some(s) if bytes.get(pos) == Some(&s) => pos += 1,
                // Whitespace files: a run of blanks, then the next field.
                None if pos > after => {}
                _ => return false,
            }
        }
        pos == bytes.len()
    }

    /// Pushes the whole lines at the start of `buf` (the line reader's pending bytes; the
    /// first is line `line_no + 1` at byte `offset`) that [`Table::parse_fast`] reads, up to
    /// the first it does not or the end of the buffer's last whole line. Returns the bytes and
    /// lines taken, for [`LineReader::consume`]. Each line is cut as
    /// [`LineReader::next_raw`] cuts it (terminator and one `\r` removed, longer lines left to
    /// it), so a row goes in exactly as it would one call at a time, without a call and a
    /// returned line per row.
    fn push_fast_rows(
        &mut self,
        buf: &[u8],
        line_no: usize,
        offset: u64,
    ) -> Result<(usize, usize)> {
        let mut pos = 0;
        let mut rows = 0;
        for newline in memchr::memchr_iter(b'\n', buf) {
            if newline - pos > MAX_LINE_BYTES {
                break;
            }
            let mut line = &buf[pos..newline];
            if let Some((b'\r', rest)) = line.split_last() {
                line = rest;
            }
            if !self.parse_fast(line) {
                break;
            }
            self.accept_row(line_no + rows + 1, offset + pos as u64)?;
            rows += 1;
            pos = newline + 1;
        }
        Ok((pos, rows))
    }

    /// Pushes one data row: [`Table::parse_fast`] when it can, else [`Table::push_line`].
    fn push_raw(&mut self, raw: &RawLine<'_>) -> Result<()> {
        if self.parse_fast(raw.bytes) {
            self.accept_row(raw.no, raw.offset)
        } else {
            self.push_line(&raw.text()?)
        }
    }

    /// Checks the time of the row in `self.row` (line `no` at `offset`) and appends the row.
    fn accept_row(&mut self, no: usize, offset: u64) -> Result<()> {
        if let Some(tc) = &self.time {
            let t = self.row[tc.index] * tc.scale;
            let name = &self.names[tc.index];
            if !t.is_finite() {
                return Err(fail(
                    Some(offset),
                    format!("line {no}: time `{name}` is {t}; times must be finite numbers"),
                ));
            }
            if let Some((prev, prev_line)) = self.prev
                && t <= prev
            {
                return Err(fail(
                    Some(offset),
                    format!(
                        "line {no}: time `{name}` = {t} s is not after {prev} s on line \
                         {prev_line}; times must strictly increase (sort the rows or choose \
                         another time column)"
                    ),
                ));
            }
            self.prev = Some((t, no));
            self.row[tc.index] = t;
            match (self.time_cell.take(), &mut self.time_exact) {
                (Some(d), Some(all)) => all.push(d),
                _ => self.time_exact = None,
            }
        }
        for (i, &v) in self.row.iter().enumerate() {
            if !v.is_finite() && self.non_finite[i].is_none() {
                self.non_finite[i] = Some(no);
            }
            self.columns[i].push(v);
        }
        Ok(())
    }
}

/// The plain decimal at the whole of `bytes` exactly (what [`short_decimal`] reads), or
/// `None` for anything else (an exponent, more than 19 digits, trailing bytes).
fn exact_decimal(bytes: &[u8]) -> Option<Decimal> {
    decimal_prefix(bytes)
        .filter(|(_, used)| *used == bytes.len())
        .map(|(d, _)| d)
}

/// A decimal time cell in integer nanoseconds (after `scale` to seconds), when exact.
fn decimal_ns(c: &Decimal, scale: f64) -> Option<i64> {
    // The unit's nanoseconds per count: 1e9 (s), 1e6 (ms), 1e3 (us), 1 (ns).
    let per = (scale * 1e9).round() as i128;
    let p = 10i128.checked_pow(u32::from(c.decimals))?;
    let v = i128::from(c.m).checked_mul(per)? / p;
    i64::try_from(if c.negative { -v } else { v }).ok()
}

/// Seconds from 1970 past which a time column is read as Unix time.
const EPOCH_2000_S: f64 = 946_684_800.0;

/// Times relative to the first row, computed exactly from the decimals as written:
/// `((v_k - v_0) / 10^D) * scale` with `v = ±m * 10^(D - decimals)` in integers and `D` the most
/// decimals of any row, one rounding per time. Epoch seconds (1.7e9) are thus as exact as
/// times near zero, where f64 seconds would keep only ~0.2 us. `None` when a difference does
/// not fit the exact path (then the f64 times are used).
fn exact_relative_times(cells: &[Decimal], scale: f64) -> Option<Vec<f64>> {
    let d = cells.iter().map(|c| c.decimals).max()?;
    let value = |c: &Decimal| -> Option<i128> {
        let p = 10i128.checked_pow(u32::from(d - c.decimals))?;
        let v = i128::from(c.m).checked_mul(p)?;
        Some(if c.negative { -v } else { v })
    };
    let v0 = value(cells.first()?)?;
    let div = POW10[usize::from(d)];
    cells
        .iter()
        .map(|c| {
            let diff = value(c)?.checked_sub(v0)?;
            (diff.unsigned_abs() <= 1 << 53).then(|| diff as f64 / div * scale)
        })
        .collect()
}

/// `10^k` for the exponents [`short_decimal`] takes, each exact in `f64`.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The number at the start of `bytes` and the bytes it used, as `fast_float2::parse_partial`
/// reads it; `None` when there is none.
#[inline]
fn parse_cell(bytes: &[u8]) -> Option<(f64, usize)> {
    short_decimal(bytes).or_else(|| fast_float2::parse_partial::<f64, _>(bytes).ok())
}

/// The common cell, a plain decimal such as `-12.5` with at most 19 digits, read in one pass:
/// its digits as an integer `m <= 2^53` and `k <= 22` decimals give `m / 10^k`, one correctly
/// rounded division of two exact numbers, which is the value `fast_float2` computes on its
/// own fast path (and, being correctly rounded, the value of every correct parser). `None`
/// hands the cell to `fast_float2`: no digit, an exponent, more digits, or a larger `m`.
#[inline]
fn short_decimal(bytes: &[u8]) -> Option<(f64, usize)> {
    let (d, used) = decimal_prefix(bytes)?;
    let v = d.m as f64 / POW10[usize::from(d.decimals)];
    Some((if d.negative { -v } else { v }, used))
}

/// The plain decimal at the start of `bytes` exactly as written, and the bytes it used;
/// `None` for no digit, an exponent, more than 19 digits or a mantissa above 2^53 (what
/// [`short_decimal`] leaves to `fast_float2`).
#[inline(always)]
fn decimal_prefix(bytes: &[u8]) -> Option<(Decimal, usize)> {
    let (negative, int_start) = match bytes.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let (mut m, mut i) = append_digits(bytes, int_start, 0);
    let mut digits = i - int_start;
    let mut decimals = 0;
    if bytes.get(i) == Some(&b'.') {
        let frac_start = i + 1;
        (m, i) = append_digits(bytes, frac_start, m);
        decimals = i - frac_start;
        digits += decimals;
    }
    if digits == 0
        || digits > 19
        || decimals >= POW10.len()
        || m > 1 << 53
        || matches!(bytes.get(i), Some(b'e' | b'E'))
    {
        return None;
    }
    Some((
        Decimal {
            negative,
            m,
            decimals: decimals as u8,
        },
        i,
    ))
}

/// The ASCII digits of `bytes` from `i` on appended to `m` (`m * 10 + d` each), and the index
/// of the first byte that is not a digit. Inlined always: it is the inner loop of
/// [`short_decimal`], called twice (integer part, decimals), and must stay the plain loop it
/// was written out as.
#[inline(always)]
fn append_digits(bytes: &[u8], mut i: usize, mut m: u64) -> (u64, usize) {
    while let Some(&b) = bytes.get(i) {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        // Wrapping: more than 19 digits are refused by the caller, whatever `m` became.
        m = m.wrapping_mul(10).wrapping_add(u64::from(d));
        i += 1;
    }
    (m, i)
}

/// [`split::strip_trailing_sep`] on bytes: one trailing `sep` (and blanks after it) removed.
fn strip_trailing_sep_bytes(line: &[u8], sep: u8) -> &[u8] {
    let mut t = line;
    while let Some((b' ', rest)) = t.split_last() {
        t = rest;
    }
    t.strip_suffix(&[sep]).unwrap_or(line)
}

/// Scale from the time column's unit to seconds.
fn time_scale(name: &str, unit: Option<&str>, offset: u64) -> Result<f64> {
    match unit.map(str::trim) {
        None => Ok(1.0),
        Some(u) => match u.to_ascii_lowercase().as_str() {
            "s" | "sec" | "secs" | "second" | "seconds" => Ok(1.0),
            "ms" => Ok(1e-3),
            "us" | "µs" | "μs" => Ok(1e-6),
            "ns" => Ok(1e-9),
            _ => Err(fail(
                Some(offset),
                format!(
                    "time column `{name}` has unit `{}`; the time unit must be s, ms, us or ns",
                    quote(u)
                ),
            )),
        },
    }
}

fn check_options(options: &DecodeOptions) -> Result<()> {
    if let Some(ts) = options.sample_time
        && !(ts.is_finite() && ts > 0.0)
    {
        return Err(Error::arg(
            "sample_time",
            format!("the sample time must be a positive number of seconds (--ts), got {ts}"),
        ));
    }
    if let Some(cols) = &options.columns {
        if cols.is_empty() || cols.len() > MAX_COLUMNS {
            return Err(Error::arg(
                "columns",
                format!(
                    "give between 1 and {MAX_COLUMNS} column names, got {}",
                    cols.len()
                ),
            ));
        }
        if let Some(i) = cols.iter().position(|c| c.trim().is_empty()) {
            return Err(Error::arg(
                "columns",
                format!("column name {} is empty; give every column a name", i + 1),
            ));
        }
    }
    if let Some(tc) = &options.time_column
        && tc.trim().is_empty()
    {
        return Err(Error::arg(
            "time_column",
            "the time column name is empty; name a column or leave the option out",
        ));
    }
    Ok(())
}

/// Decodes CSV or DaISy text from `reader`; the rules are in the crate documentation.
fn decode(reader: &mut dyn Read, options: &DecodeOptions) -> Result<FlightLog> {
    check_options(options)?;
    let mut lines = LineReader::new(reader);
    let mut warnings = Vec::new();
    let mut info = BTreeMap::new();

    let (mut table, header_offset, first_line_no, headerless) = loop {
        let Some(line) = lines.next_line()? else {
            let reason = if lines.bytes_read() == 0 {
                "the file is empty; a CSV file needs a header line and data rows, or rows of numbers"
            } else {
                "the file has only blank or comment lines; a CSV file needs a header line and \
                 data rows, or rows of numbers"
            };
            return Err(fail(None, reason));
        };
        if is_skipped(line.text) {
            continue;
        }
        if looks_binary(line.text) {
            return Err(binary_error(&line));
        }
        let sep = Sep::detect(line.text);
        let trailing = has_trailing_sep(line.text, sep);
        let mut fields = split_quoted(line.text, sep, trailing);
        if fields.len() > MAX_COLUMNS {
            return Err(fail(
                Some(line.offset),
                format!(
                    "line {} has {} columns, more than the {MAX_COLUMNS} allowed",
                    line.no,
                    fields.len()
                ),
            ));
        }
        let numeric = fields
            .iter()
            .all(|f| parse_number(f, sep == Sep::Semicolon).is_some());
        info.insert("separator".to_string(), sep.name().to_string());
        if numeric {
            let names = match &options.columns {
                Some(cols) if cols.len() != fields.len() => {
                    return Err(fail(
                        Some(line.offset),
                        format!(
                            "{} column names were given but the file has {} columns (line {}); \
                             give one name per column",
                            cols.len(),
                            fields.len(),
                            line.no
                        ),
                    ));
                }
                Some(cols) => cols.clone(),
                None => (1..=fields.len()).map(|k| format!("c{k}")).collect(),
            };
            let mut table = make_table(sep, trailing, names, line.offset, &mut warnings)?;
            // The time column of a headerless file is only known after naming, so its first
            // row goes in unchecked and its time is checked and scaled below.
            table.push_line(&line)?;
            break (table, line.offset, line.no, true);
        }
        if sep == Sep::Whitespace {
            fields = merge_unit_tokens(fields);
        }
        if options.columns.is_some() {
            warnings.push(
                "the columns option was ignored because the file has a header line".to_string(),
            );
        }
        break (
            make_table(sep, trailing, fields, line.offset, &mut warnings)?,
            line.offset,
            line.no,
            false,
        );
    };
    info.insert(
        "header".to_string(),
        if headerless { "none" } else { "first line" }.to_string(),
    );

    // Choose the time column now that names are known.
    let time_index = find_time_column(&table, options, headerless, header_offset, &mut warnings)?;
    if let Some(index) = time_index {
        let scale = time_scale(
            &table.names[index],
            table.units[index].as_deref(),
            header_offset,
        )?;
        // A headerless file's first row went in before the time column was known.
        if let Some(&t0) = table.columns[index].first() {
            let t0 = t0 * scale;
            if !t0.is_finite() {
                return Err(fail(
                    Some(header_offset),
                    format!(
                        "time `{}` on the first row is {t0}; times must be finite numbers",
                        table.names[index]
                    ),
                ));
            }
            table.columns[index][0] = t0;
            table.prev = Some((t0, first_line_no));
        }
        table.time = Some(TimeColumn { index, scale });
    }
    if table.names.len() == 1 && time_index.is_some() {
        return Err(fail(
            Some(header_offset),
            format!(
                "the only column is the time column `{}`; a log needs signal columns besides time",
                table.names[0]
            ),
        ));
    }

    loop {
        // Plain rows straight from the buffer; the next line, when it is something else or
        // not yet whole in the buffer, takes the line-at-a-time path below.
        let (bytes, rows) =
            table.push_fast_rows(lines.pending(), lines.line_no(), lines.bytes_read())?;
        lines.consume(bytes, rows);
        let Some(raw) = lines.next_raw()? else {
            break;
        };
        if is_skipped_bytes(raw.bytes) {
            // A comment must be text too.
            raw.text()?;
            continue;
        }
        table.push_raw(&raw)?;
    }

    let rows = table.rows();
    if rows == 0 {
        return Err(fail(
            Some(lines.bytes_read()),
            format!(
                "the file has a header ({}) but no data rows; add rows of numbers below it",
                list_names(&table.names)
            ),
        ));
    }

    let mut origin_ns: Option<i64> = None;
    let time = match time_index {
        Some(index) => {
            let name = table.names[index].clone();
            info.insert("time".to_string(), format!("column `{name}`"));
            let mut t = std::mem::take(&mut table.columns[index]);
            // Unix-time columns count from their first row (exactly, from the decimals).
            if let Some(&t0) = t.first()
                && t0.abs() >= EPOCH_2000_S
            {
                let scale = table.time.as_ref().map_or(1.0, |tc| tc.scale);
                let exact = table
                    .time_exact
                    .as_deref()
                    .filter(|cells| cells.len() == t.len())
                    .and_then(|cells| exact_relative_times(cells, scale));
                t = match exact {
                    Some(rel) => rel,
                    None => t.iter().map(|v| v - t0).collect(),
                };
                origin_ns = Some((t0 * 1e9).round() as i64);
                if let Some(first) = table.time_exact.as_ref().and_then(|c| c.first())
                    && let Some(ns) = decimal_ns(first, scale)
                {
                    origin_ns = Some(ns);
                }
                info.insert(
                    "time_origin".to_string(),
                    format!("the first row, {t0} s since 1970"),
                );
            }
            // The median step is only needed for these warnings; finding it is a selection
            // over a copy of every step, so it is skipped when neither can be given.
            let seconds_like = table.units[index].is_some() || !median_step_at_least(&t, 100.0);
            let median = match (seconds_like, options.sample_time) {
                (true, None) => None,
                _ => median_period(&t),
            };
            if let Some(dt) = median {
                if table.units[index].is_none() && dt >= 100.0 {
                    warnings.push(format!(
                        "time column `{name}` steps by {dt} s (median); if it is in ms or us, \
                         name the header `{name} [ms]` or `{name} [us]`"
                    ));
                }
                if let Some(ts) = options.sample_time
                    && (dt - ts).abs() > 1e-3 * ts
                {
                    warnings.push(format!(
                        "the sample time {ts} s was not used: time comes from column `{name}`, \
                         whose median step is {dt} s"
                    ));
                }
            }
            t
        }
        None => {
            let ts = match options.sample_time {
                Some(ts) => {
                    info.insert("time".to_string(), format!("row index * {ts} s"));
                    ts
                }
                None => {
                    let why = if headerless {
                        "the file has no header".to_string()
                    } else {
                        format!(
                            "the header has no time column (looked for {})",
                            DEFAULT_TIME_COLUMNS.map(|n| format!("`{n}`")).join(", ")
                        )
                    };
                    warnings.push(format!(
                        "{why} and no sample time was given, so Ts = 1 s was assumed; pass \
                         --ts SECONDS to set the real sample time"
                    ));
                    info.insert("time".to_string(), "row index * 1 s (assumed)".to_string());
                    1.0
                }
            };
            (0..rows).map(|k| k as f64 * ts).collect()
        }
    };

    for (i, line) in table.non_finite.iter().enumerate() {
        if let Some(line) = line
            && Some(i) != time_index
        {
            warnings.push(format!(
                "column `{}` holds non-finite values (nan or inf), first on line {line}; keep \
                 them out of the fit window",
                table.names[i]
            ));
        }
    }

    let signals: Vec<(String, Option<String>, Vec<f64>)> = table
        .names
        .into_iter()
        .zip(table.units)
        .zip(table.columns)
        .enumerate()
        .filter(|(i, _)| Some(*i) != time_index)
        .map(|(_, ((n, u), c))| (n, u, c))
        .collect();
    // Every column shares the one time column.
    let time = sysid_core::Times::from(time);
    let channels: Vec<Channel> = signals
        .into_iter()
        .map(|(name, unit, values)| Channel {
            name,
            unit,
            time: time.clone(),
            values,
        })
        .collect();

    Ok(FlightLog {
        format: "csv".to_string(),
        metadata: {
            let (origin_ns, origin) = match origin_ns {
                Some(ns) => sysid_core::time::origin_of(ns),
                None => (None, None),
            };
            Metadata {
                info,
                origin_ns,
                origin,
                ..Metadata::default()
            }
        },
        channels,
        warnings,
    })
}

/// Whether [`median_period`] of `t` (finite, strictly increasing times) is at least
/// `threshold`, without finding it: the middle of the sorted steps is at least `threshold`
/// exactly when no more steps than the middle's index are below it. The steps are positive
/// (never NaN), so `<` orders them as `median_period`'s `total_cmp` does.
fn median_step_at_least(t: &[f64], threshold: f64) -> bool {
    if t.len() < 2 {
        return false;
    }
    let mid = (t.len() - 1) / 2;
    let below = t.windows(2).filter(|w| w[1] - w[0] < threshold).count();
    below <= mid
}

/// Builds the empty table from header names: units split off, empty names replaced,
/// duplicates refused.
fn make_table(
    sep: Sep,
    trailing_sep: bool,
    headers: Vec<String>,
    offset: u64,
    warnings: &mut Vec<String>,
) -> Result<Table> {
    let mut names = Vec::with_capacity(headers.len());
    let mut units = Vec::with_capacity(headers.len());
    for (i, h) in headers.iter().enumerate() {
        let (name, unit) = name_and_unit(h);
        if name.is_empty() {
            let generated = format!("c{}", i + 1);
            warnings.push(format!(
                "column {} has no header name and was named `{generated}`",
                i + 1
            ));
            names.push(generated);
        } else {
            names.push(name);
        }
        units.push(unit);
    }
    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
    for (i, name) in names.iter().enumerate() {
        if let Some(first) = seen.insert(name.as_str(), i) {
            return Err(fail(
                Some(offset),
                format!(
                    "columns {} and {} are both named `{}`; give every column its own name",
                    first + 1,
                    i + 1,
                    quote(name)
                ),
            ));
        }
    }
    Ok(Table::new(sep, trailing_sep, names, units))
}

/// The index of the time column, `None` when time comes from the sample time.
fn find_time_column(
    table: &Table,
    options: &DecodeOptions,
    headerless: bool,
    offset: u64,
    warnings: &mut Vec<String>,
) -> Result<Option<usize>> {
    let names = &table.names;
    if let Some(wanted) = &options.time_column {
        let wanted = wanted.trim();
        let full = |i: usize| match &table.units[i] {
            Some(u) => format!("{} [{u}]", names[i]),
            None => names[i].clone(),
        };
        let exact = (0..names.len()).find(|&i| names[i] == wanted || full(i) == wanted);
        let found = exact.or_else(|| {
            (0..names.len()).find(|&i| {
                names[i].eq_ignore_ascii_case(wanted) || full(i).eq_ignore_ascii_case(wanted)
            })
        });
        return match found {
            Some(i) => Ok(Some(i)),
            None => {
                let hint = if headerless {
                    " (the file has no header, so its columns are named by the columns option \
                     or c1, c2, ...)"
                } else {
                    ""
                };
                Err(fail(
                    Some(offset),
                    format!(
                        "time column `{}` is not in the file; its columns are {}{hint}",
                        quote(wanted),
                        list_names(names)
                    ),
                ))
            }
        };
    }
    let candidates: Vec<usize> = (0..names.len())
        .filter(|&i| {
            DEFAULT_TIME_COLUMNS
                .iter()
                .any(|d| names[i].eq_ignore_ascii_case(d))
        })
        .collect();
    if candidates.len() > 1 {
        let listed: Vec<String> = candidates.iter().map(|&i| names[i].clone()).collect();
        warnings.push(format!(
            "several columns could be time ({}); `{}` was used, pass the time column option to \
             choose another",
            list_names(&listed),
            names[candidates[0]]
        ));
    }
    Ok(candidates.first().copied())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// `parse_cell` against `fast_float2::parse_partial`: the same bits and the same length.
    fn same_as_fast_float(text: &str) {
        let want = fast_float2::parse_partial::<f64, _>(text).ok();
        let got = parse_cell(text.as_bytes());
        assert_eq!(
            got.map(|(v, n)| (v.to_bits(), n)),
            want.map(|(v, n)| (v.to_bits(), n)),
            "{text:?}"
        );
    }

    #[test]
    fn the_median_step_test_agrees_with_median_period_at_the_threshold() {
        for steps in [
            &[50.0, 150.0][..],
            &[50.0, 50.0, 150.0],
            &[50.0, 150.0, 150.0],
            &[99.99, 100.0],
            &[100.0, 99.99, 99.99],
            &[100.0, 100.0, 1.0, 1.0],
            &[100.0, 100.0, 100.0, 1.0, 1.0],
            &[1e-3; 7],
            &[250.0; 5],
            &[1.0],
            &[],
        ] {
            let mut t = vec![0.0];
            for s in steps {
                t.push(t[t.len() - 1] + s);
            }
            let want = median_period(&t).is_some_and(|m| m >= 100.0);
            assert_eq!(median_step_at_least(&t, 100.0), want, "{steps:?}");
        }
    }

    #[test]
    fn short_decimals_read_exactly_as_fast_float_reads_them() {
        for text in [
            "0",
            "-0",
            "+0",
            "-0.00",
            "5.",
            ".5",
            "-.5",
            "+.5",
            ".",
            "-",
            "+",
            "",
            "-x",
            "1.5.3",
            "12,5",
            "1e5",
            "1.5E-3",
            "2.5e",
            "7x",
            "inf",
            "-nan",
            "0.1",
            "0.3",
            "-1",
            "1",
            "9007199254740992",
            "9007199254740993",
            "9007199254740992.5",
            "1234567890123456789",
            "12345678901234567890",
            "0.0000000000000000000001",
            "0.00000000000000000000001",
            "1.0000000000000000000000",
            "0000000000000000000001",
            "00000000000000000001.5",
            "123456.789012",
            "-99999.999999",
            "1 2",
        ] {
            same_as_fast_float(text);
        }
        // Random decimals of every length up to 19 digits and up to 24 decimals.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut short = 0;
        for _ in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let digits = (state % 20) as usize + 1;
            let decimals = ((state >> 8) % 25) as usize;
            let mut s = String::new();
            if state & (1 << 40) != 0 {
                s.push('-');
            }
            let value = state >> 20;
            let body = format!(
                "{:0>width$}",
                value % 10u64.pow(digits.min(19) as u32),
                width = digits
            );
            let split = body.len().saturating_sub(decimals);
            s.push_str(&body[..split]);
            if decimals > 0 {
                s.push('.');
                s.push_str(&"0".repeat(decimals.saturating_sub(body.len())));
                s.push_str(&body[split..]);
            }
            same_as_fast_float(&s);
            short += usize::from(short_decimal(s.as_bytes()).is_some());
        }
        // Most of them take the short path, so the comparison above tests it.
        assert!(short > 150_000, "{short}");
    }
}

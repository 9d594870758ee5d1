//! ULog format definitions (`F` messages) and their flattening into byte layouts.
//!
//! A definition reads `name:type field;type field[3];nested_type field;...`. Nested types are
//! other definitions; they flatten to `outer.inner` paths and arrays to `field[i]`, exactly as
//! pyulog names them. Every size is checked against the largest possible data message before
//! anything is allocated, so a hostile definition (a huge array, a recursive or deeply nested
//! type) costs at most what one data message of that size would.

use std::collections::HashMap;
use std::rc::Rc;

/// Largest record a data message can carry: 65535 payload bytes less the 2-byte message id.
pub(crate) const MAX_RECORD: usize = u16::MAX as usize - 2;
/// Longest type, topic or flattened field name accepted (PX4 names are well under 100).
pub(crate) const MAX_NAME: usize = 255;
/// Deepest nesting accepted; PX4 uses two levels, so deeper means a broken or recursive file.
const MAX_DEPTH: usize = 16;

/// A basic ULog field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    Bool,
    Char,
}

impl Kind {
    pub(crate) fn parse_bytes(s: &[u8]) -> Option<Kind> {
        Some(match s {
            b"int8_t" => Kind::I8,
            b"uint8_t" => Kind::U8,
            b"int16_t" => Kind::I16,
            b"uint16_t" => Kind::U16,
            b"int32_t" => Kind::I32,
            b"uint32_t" => Kind::U32,
            b"int64_t" => Kind::I64,
            b"uint64_t" => Kind::U64,
            b"float" => Kind::F32,
            b"double" => Kind::F64,
            b"bool" => Kind::Bool,
            b"char" => Kind::Char,
            _ => return None,
        })
    }

    pub(crate) fn size(self) -> usize {
        match self {
            Kind::I8 | Kind::U8 | Kind::Bool | Kind::Char => 1,
            Kind::I16 | Kind::U16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 => 4,
            Kind::I64 | Kind::U64 | Kind::F64 => 8,
        }
    }

    /// Reads one value; `b` holds at least [`Kind::size`] bytes. `bool` reads as the raw
    /// signed byte, as pyulog does.
    pub(crate) fn read(self, b: &[u8]) -> f64 {
        match self {
            Kind::I8 | Kind::Bool | Kind::Char => f64::from(b[0] as i8),
            Kind::U8 => f64::from(b[0]),
            Kind::I16 => f64::from(i16::from_le_bytes(arr(b))),
            Kind::U16 => f64::from(u16::from_le_bytes(arr(b))),
            Kind::I32 => f64::from(i32::from_le_bytes(arr(b))),
            Kind::U32 => f64::from(u32::from_le_bytes(arr(b))),
            Kind::F32 => f64::from(f32::from_le_bytes(arr(b))),
            Kind::I64 => i64::from_le_bytes(arr(b)) as f64,
            Kind::U64 => u64::from_le_bytes(arr(b)) as f64,
            Kind::F64 => f64::from_le_bytes(arr(b)),
        }
    }
}

/// The first `N` bytes of `b` (at least `N` long) as an array, with one bounds check.
fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&b[..N]);
    a
}

/// `b` as text, invalid UTF-8 replaced as `String::from_utf8_lossy` does. Valid text (all of
/// a real log) takes `str::from_utf8`, which checks ASCII a word at a time, where the lossy
/// decoder walks byte by byte: names, definitions and parameters are a tenth of a small log's
/// decoding time.
pub(crate) fn lossy(b: &[u8]) -> std::borrow::Cow<'_, str> {
    match std::str::from_utf8(b) {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => String::from_utf8_lossy(b),
    }
}

/// Little-endian u64 from the first 8 bytes of `b` (at least 8 long).
pub(crate) fn le_u64(b: &[u8]) -> u64 {
    u64::from_le_bytes(arr(b))
}

/// A byte range of [`Format::text`]; field and type names are kept as ranges so a
/// definition costs two allocations however many fields it has.
type Span = (usize, usize);

#[derive(Debug, Clone, PartialEq)]
enum Ty {
    Basic(Kind),
    Nested(Span),
}

#[derive(Debug, Clone, PartialEq)]
struct FieldDef {
    ty: Ty,
    /// Element count; 1 for a scalar (pyulog reads `type[0]` as a scalar too).
    count: usize,
    is_array: bool,
    name: Span,
    /// The name starts with `_padding`.
    padding: bool,
    /// The name is `timestamp`.
    timestamp: bool,
}

/// One parsed `F` message.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Format {
    /// The definition as text; the spans of `fields` point into it.
    text: String,
    fields: Vec<FieldDef>,
}

impl Format {
    fn str(&self, (start, end): Span) -> &str {
        self.text.get(start..end).unwrap_or_default()
    }
}

/// Parses the payload of an `F` message into `(name, format)`.
///
/// The text is split on its ASCII delimiters as bytes (`:`, `;`, ` `, `[`, `]` never occur
/// inside a multi-byte UTF-8 sequence, so the pieces are exactly those of splitting the
/// string); `str::split` with a `char` pattern costs a `memchr` call per short piece, and
/// slice splits walk byte by byte, so the delimiters are found eight bytes at a time
/// ([`find`]).
pub(crate) fn parse_format(payload: &[u8]) -> Result<(String, Format), String> {
    let owned = lossy(payload).into_owned();
    let text = owned.as_bytes();
    // Where a piece cut from `text` starts in it.
    let at = |piece: &[u8]| piece.as_ptr() as usize - text.as_ptr() as usize;
    let span = |piece: &[u8]| (at(piece), at(piece) + piece.len());
    let colon = find(text, b':')
        .ok_or_else(|| "format definition without a `:` after the type name".to_string())?;
    let name = utf8(&text[..colon]);
    if name.is_empty() || name.len() > MAX_NAME {
        return Err(format!(
            "format definition with a type name of {} bytes (1..={MAX_NAME} allowed)",
            name.len()
        ));
    }
    // pyulog reads only the part up to a second `:`, if any.
    let body = &text[colon + 1..];
    let mut rest = &body[..find(body, b':').unwrap_or(body.len())];
    let mut fields = Vec::new();
    while !rest.is_empty() {
        // The pieces of splitting at `;`, empty ones left out.
        let end = find(rest, b';').unwrap_or(rest.len());
        let item = &rest[..end];
        rest = rest.get(end + 1..).unwrap_or_default();
        if item.is_empty() {
            continue;
        }
        // The first two pieces of splitting the item at ` `.
        let space = find(item, b' ')
            .ok_or_else(|| format!("field `{}` of `{name}` has no name", utf8(item)))?;
        let ty = &item[..space];
        let after = &item[space + 1..];
        let fname = &after[..find(after, b' ').unwrap_or(after.len())];
        if fname.is_empty() || fname.len() > MAX_NAME {
            return Err(format!(
                "field `{}` of `{name}` has a name of {} bytes (1..={MAX_NAME} allowed)",
                utf8(item),
                fname.len()
            ));
        }
        let (base, count, is_array) = match ty.iter().position(|&b| b == b'[') {
            None => (ty, 1, false),
            Some(open) => {
                let (base, rest) = (&ty[..open], &ty[open + 1..]);
                let digits = rest
                    .strip_suffix(b"]")
                    .ok_or_else(|| format!("field `{}` of `{name}`: unclosed `[`", utf8(item)))?;
                let n: usize = utf8(digits)
                    .parse()
                    .ok()
                    .filter(|n| *n <= usize::from(u16::MAX))
                    .ok_or_else(|| {
                        format!(
                            "field `{}` of `{name}`: array size `{}` is not a number up to \
                             65535",
                            utf8(item),
                            utf8(digits)
                        )
                    })?;
                (base, n.max(1), n > 0)
            }
        };
        if base.is_empty() {
            return Err(format!("field `{}` of `{name}` has no type", utf8(item)));
        }
        let ty = match Kind::parse_bytes(base) {
            Some(k) => Ty::Basic(k),
            None => Ty::Nested(span(base)),
        };
        fields.push(FieldDef {
            ty,
            count,
            is_array,
            name: span(fname),
            padding: fname.starts_with(b"_padding"),
            timestamp: fname == b"timestamp",
        });
    }
    let name = name.to_string();
    Ok((
        name,
        Format {
            text: owned,
            fields,
        },
    ))
}

/// Position of the first `needle` in `hay`, eight bytes at a time: definitions are split
/// into pieces of a few bytes each, where a byte loop's compare-and-branch per byte was a
/// tenth of a small log's decoding.
fn find(hay: &[u8], needle: u8) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let pattern = LO * u64::from(needle);
    // A zero byte of `w ^ pattern` is a `needle`; borrows of the subtraction can only mark
    // bytes above a zero byte, so the lowest marked byte is the first match.
    let first = |w: u64| {
        let x = w ^ pattern;
        let t = x.wrapping_sub(LO) & !x & HI;
        (t != 0).then(|| (t.trailing_zeros() / 8) as usize)
    };
    let mut chunks = hay.chunks_exact(8);
    let mut base = 0;
    for c in &mut chunks {
        if let Some(i) = first(u64::from_le_bytes(arr(c))) {
            return Some(base + i);
        }
        base += 8;
    }
    let tail = chunks.remainder();
    let mut w = [!needle; 8];
    w[..tail.len()].copy_from_slice(tail);
    first(u64::from_le_bytes(w)).map(|i| base + i)
}

/// A piece of valid UTF-8 cut at ASCII delimiters, as `str` (never empty by failure: the
/// pieces of a valid string split at ASCII bytes are valid).
fn utf8(b: &[u8]) -> &str {
    std::str::from_utf8(b).unwrap_or_default()
}

/// One numeric field of a flattened record that becomes a channel.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FlatField {
    /// pyulog's flattened name, e.g. `xyz[0]` or `previous.lat`.
    pub(crate) name: String,
    pub(crate) kind: Kind,
    /// Byte offset in the record (after the message id).
    pub(crate) offset: usize,
}

/// Where things are in the records of one top-level type.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Shape {
    /// Record size: the whole type less trailing top-level `_padding` fields, as logged.
    pub(crate) size: usize,
    /// Offset of the top-level `uint64_t timestamp`, if the type has one.
    pub(crate) timestamp: Option<usize>,
}

/// All definitions seen, with memoised sizes.
#[derive(Debug, Default)]
pub(crate) struct Formats {
    /// Shared so that walking a definition does not copy its fields.
    defs: HashMap<String, Rc<Format>>,
    sizes: HashMap<String, usize>,
    /// Shapes by top-level type, so repeated subscriptions cost a look-up.
    shapes: HashMap<String, Result<Shape, String>>,
}

impl Formats {
    /// Adds or replaces a definition (pyulog keeps the last one).
    pub(crate) fn insert(&mut self, name: String, format: Format) {
        self.defs.insert(name, Rc::new(format));
        self.sizes.clear();
        self.shapes.clear();
    }

    /// Full size in bytes of type `name`, nested types included.
    fn size_of(&mut self, name: &str, depth: usize) -> Result<usize, String> {
        if let Some(s) = self.sizes.get(name) {
            return Ok(*s);
        }
        if depth > MAX_DEPTH {
            return Err(format!(
                "type `{name}` is nested more than {MAX_DEPTH} levels deep (a recursive definition?)"
            ));
        }
        let fields = match self.defs.get(name) {
            Some(f) => Rc::clone(f),
            None => return Err(format!("type `{name}` has no format definition")),
        };
        let mut total = 0usize;
        for f in &fields.fields {
            let elem = match &f.ty {
                Ty::Basic(k) => k.size(),
                Ty::Nested(t) => self.size_of(fields.str(*t), depth + 1)?,
            };
            total = elem
                .checked_mul(f.count)
                .and_then(|s| s.checked_add(total))
                .filter(|s| *s <= MAX_RECORD)
                .ok_or_else(|| {
                    format!(
                        "type `{name}` is larger than the largest data message ({MAX_RECORD} bytes)"
                    )
                })?;
        }
        self.sizes.insert(name.to_string(), total);
        Ok(total)
    }

    /// Record size and timestamp offset of top-level type `name`.
    pub(crate) fn shape(&mut self, name: &str) -> Result<Shape, String> {
        if let Some(s) = self.shapes.get(name) {
            return s.clone();
        }
        let s = self.compute_shape(name);
        self.shapes.insert(name.to_string(), s.clone());
        s
    }

    fn compute_shape(&mut self, name: &str) -> Result<Shape, String> {
        self.size_of(name, 0)?;
        let fields = match self.defs.get(name) {
            Some(f) => Rc::clone(f),
            None => return Err(format!("type `{name}` has no format definition")),
        };
        let all = &fields.fields;
        let kept = all.len() - all.iter().rev().take_while(|f| f.padding).count();
        let mut offset = 0;
        let mut timestamp = None;
        for f in &all[..kept] {
            if f.timestamp && timestamp.is_none() && !f.is_array && f.ty == Ty::Basic(Kind::U64) {
                timestamp = Some(offset);
            }
            let elem = match &f.ty {
                Ty::Basic(k) => k.size(),
                Ty::Nested(t) => self.size_of(fields.str(*t), 1)?,
            };
            offset += elem * f.count;
        }
        Ok(Shape {
            size: offset,
            timestamp,
        })
    }

    /// The channel fields of top-level type `name`: numbers only (no `char`), no `_padding`
    /// paths and no top-level `timestamp`, which is the time axis. Each name is `prefix`
    /// followed by the field's path, so a channel name is built once, in place.
    pub(crate) fn flatten(&mut self, name: &str, prefix: &str) -> Result<Vec<FlatField>, String> {
        self.size_of(name, 0)?;
        let mut out = Vec::new();
        let mut path = String::with_capacity(prefix.len() + 64);
        path.push_str(prefix);
        self.walk(name, &mut path, prefix.len(), 0, true, &mut out)?;
        Ok(out)
    }

    /// Appends the fields of type `name` at `offset` to `out`; `path[base..]` is the field
    /// path so far.
    fn walk(
        &mut self,
        name: &str,
        path: &mut String,
        base: usize,
        mut offset: usize,
        top: bool,
        out: &mut Vec<FlatField>,
    ) -> Result<usize, String> {
        let fields = match self.defs.get(name) {
            Some(f) => Rc::clone(f),
            None => return Err(format!("type `{name}` has no format definition")),
        };
        for f in &fields.fields {
            let elem = match &f.ty {
                Ty::Basic(k) => k.size(),
                Ty::Nested(t) => self.size_of(fields.str(*t), 1)?,
            };
            let skip = f.padding
                || elem == 0
                || f.ty == Ty::Basic(Kind::Char)
                || (top && f.timestamp && !f.is_array);
            if skip {
                offset += elem * f.count;
                continue;
            }
            for i in 0..f.count {
                let keep = path.len();
                path.push_str(fields.str(f.name));
                if f.is_array {
                    path.push('[');
                    push_decimal(path, i);
                    path.push(']');
                }
                if path.len() - base > MAX_NAME {
                    return Err(format!(
                        "flattened field name `{}` is longer than {MAX_NAME} bytes",
                        &path[base..]
                    ));
                }
                match &f.ty {
                    Ty::Basic(kind) => out.push(FlatField {
                        name: path.clone(),
                        kind: *kind,
                        offset,
                    }),
                    Ty::Nested(t) => {
                        path.push('.');
                        self.walk(fields.str(*t), path, base, offset, false, out)?;
                    }
                }
                path.truncate(keep);
                offset += elem;
            }
        }
        Ok(offset)
    }
}

/// Appends `n` in decimal (what `n.to_string()` gives, without allocating).
fn push_decimal(s: &mut String, n: usize) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut n = n;
    loop {
        i -= 1;
        digits[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for &d in &digits[i..] {
        s.push(char::from(d));
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn formats(defs: &[&str]) -> Formats {
        let mut f = Formats::default();
        for d in defs {
            let (n, fmt) = parse_format(d.as_bytes()).unwrap();
            f.insert(n, fmt);
        }
        f
    }

    #[test]
    fn find_gives_the_first_match_as_a_byte_loop_does() {
        let hay: Vec<u8> = (0..40usize).map(|i| b"ab;c d:;"[i * 7 % 8]).collect();
        for len in 0..hay.len() {
            for start in 0..len {
                let h = &hay[start..len];
                for needle in [b';', b' ', b':', b'x', 0x80, 0xff, 0] {
                    assert_eq!(
                        find(h, needle),
                        h.iter().position(|&b| b == needle),
                        "{h:?} {needle}"
                    );
                }
            }
        }
        // Bytes just above and below the needle, which borrows could confuse.
        let h = [b';' + 1, b';' - 1, 0x01, b';', b';'];
        assert_eq!(find(&h, b';'), Some(3));
    }

    #[test]
    fn nested_types_and_arrays_flatten_to_pyulog_names() {
        let mut f = formats(&[
            "inner:uint64_t timestamp;float x;uint8_t[3] _padding0;",
            "outer:uint64_t timestamp;inner[2] arr;inner one;char[4] label;int16_t[2] v;uint8_t[2] _padding0;",
        ]);
        let names: Vec<(String, usize)> = f
            .flatten("outer", "")
            .unwrap()
            .into_iter()
            .map(|x| (x.name, x.offset))
            .collect();
        let expect = [
            ("arr[0].timestamp", 8),
            ("arr[0].x", 16),
            ("arr[1].timestamp", 23),
            ("arr[1].x", 31),
            ("one.timestamp", 38),
            ("one.x", 46),
            ("v[0]", 57),
            ("v[1]", 59),
        ];
        let expect: Vec<(String, usize)> =
            expect.iter().map(|(n, o)| (n.to_string(), *o)).collect();
        assert_eq!(names, expect);
        let shape = f.shape("outer").unwrap();
        assert_eq!(shape.size, 61, "trailing top-level padding is not logged");
        assert_eq!(shape.timestamp, Some(0));
    }

    #[test]
    fn recursive_types_are_refused_not_followed() {
        let mut f = formats(&["a:uint64_t timestamp;b x;", "b:a y;"]);
        let err = f.shape("a").unwrap_err();
        assert!(err.contains("nested more than"), "{err}");
    }

    #[test]
    fn types_larger_than_a_message_are_refused_before_allocating() {
        let mut f = formats(&["a:uint8_t[60000] x;", "b:a[60000] y;"]);
        assert!(f.shape("a").is_ok());
        let err = f.flatten("b", "").unwrap_err();
        assert!(
            err.contains("larger than the largest data message"),
            "{err}"
        );
        assert!(parse_format(b"c:uint8_t[99999999999999999999] x;").is_err());
    }

    #[test]
    fn zero_sized_nested_arrays_cost_nothing_to_walk() {
        let mut f = formats(&["e:", "m:e[65000] x;", "t:uint64_t timestamp;m[65000] y;"]);
        assert_eq!(f.flatten("t", "").unwrap(), vec![]);
        assert_eq!(f.shape("t").unwrap().size, 8);
    }
}

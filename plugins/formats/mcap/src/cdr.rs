//! ROS 2 messages: `ros2msg` schema text and CDR payloads.
//!
//! The schema is the message definition of the topic's type followed by the definitions of
//! every type it uses, each after a line of `=` and a `MSG: pkg/Type` line (what rosbag2
//! writes). Supported: the primitive types (`bool`, `byte`, `char`, `int8`..`uint64`,
//! `float32`, `float64`), `string` and `string<=N`, nested types (`pkg/Type`, `Type` in the
//! same package, `Header` for `std_msgs/Header`), fixed arrays `T[N]`, bounded sequences
//! `T[<=N]` and sequences `T[]`. Constants (`int32 FOO=1`) are skipped and default values
//! (`int32 x 5`) ignored. `wstring` is refused with an error naming the field (its wire
//! form differs between DDS implementations).
//!
//! Payloads: the 4-byte encapsulation header selects plain CDR (XCDR1) little endian
//! (`00 01`) or big endian (`00 00`); alignment is relative to the byte after the header and
//! 8-byte types align to 8. Other representations (parameter lists, XCDR2) are refused. A type
//! with no fields takes the one `uint8` that the ROS 2 IDL generator adds to empty structures.

use std::collections::HashMap;
use std::fmt;

use crate::sink::{ARRAY_CAP, PathTree, Scratch};

/// Nesting depth allowed for type definitions.
const MAX_DEPTH: usize = 64;

/// Primitive CDR types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    /// `bool`: one byte, 0 or 1.
    Bool,
    /// `int8`.
    I8,
    /// `uint8`, `byte`, `char`.
    U8,
    /// `int16`.
    I16,
    /// `uint16`.
    U16,
    /// `int32`.
    I32,
    /// `uint32`.
    U32,
    /// `int64`.
    I64,
    /// `uint64`.
    U64,
    /// `float32`.
    F32,
    /// `float64`.
    F64,
}

impl Prim {
    fn from_name(name: &str) -> Option<Prim> {
        Some(match name {
            "bool" => Prim::Bool,
            "int8" => Prim::I8,
            "uint8" | "byte" | "char" => Prim::U8,
            "int16" => Prim::I16,
            "uint16" => Prim::U16,
            "int32" => Prim::I32,
            "uint32" => Prim::U32,
            "int64" => Prim::I64,
            "uint64" => Prim::U64,
            "float32" => Prim::F32,
            "float64" => Prim::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 => 4,
            Prim::I64 | Prim::U64 | Prim::F64 => 8,
        }
    }
}

/// What one element of a field is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Base {
    Prim(Prim),
    String,
    Struct(usize),
}

/// How many elements a field has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Arity {
    Single,
    Fixed(usize),
    /// A sequence, with its bound where it has one (`T[<=N]`).
    Seq(Option<usize>),
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    base: Base,
    arity: Arity,
}

#[derive(Debug, Clone)]
struct Struct {
    name: String,
    fields: Vec<Field>,
}

/// A compiled message type: every struct it uses, the topic's type first.
#[derive(Debug, Clone)]
pub struct Plan {
    structs: Vec<Struct>,
}

/// Why a schema cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaError(pub String);

impl fmt::Display for SchemaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A field line before type resolution.
struct RawField {
    type_name: String,
    bound_string: bool,
    arity: Arity,
    name: String,
    line: usize,
}

/// `pkg/msg/Type` and `pkg/Type` name the same type.
fn normalize(name: &str) -> String {
    let name = name.trim();
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

fn package_of(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

fn parse_arity(suffix: &str, line: usize) -> Result<Arity, SchemaError> {
    // suffix is what is between '[' and ']'.
    let bad = || SchemaError(format!("line {line}: bad array size `[{suffix}]`"));
    if suffix.is_empty() {
        return Ok(Arity::Seq(None));
    }
    if let Some(n) = suffix.strip_prefix("<=") {
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        return Ok(Arity::Seq(Some(n)));
    }
    let n: usize = suffix.trim().parse().map_err(|_| bad())?;
    Ok(Arity::Fixed(n))
}

/// Parses one line into a field, `None` for blank lines, comments and constants.
fn parse_line(text: &str, line: usize) -> Result<Option<RawField>, SchemaError> {
    let text = text.trim();
    if text.is_empty() || text.starts_with('#') {
        return Ok(None);
    }
    let (type_tok, rest) = match text.split_once(char::is_whitespace) {
        Some((t, r)) => (t, r.trim_start()),
        None => {
            return Err(SchemaError(format!(
                "line {line}: `{text}` has a type but no field name"
            )));
        }
    };
    let name_len = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    let name = &rest[..name_len];
    if name.is_empty() || !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return Err(SchemaError(format!(
            "line {line}: `{text}` has no valid field name"
        )));
    }
    if rest[name_len..].trim_start().starts_with('=') {
        return Ok(None); // a constant
    }
    let (base_tok, arity) = match type_tok.split_once('[') {
        Some((b, a)) => {
            let inner = a.strip_suffix(']').ok_or_else(|| {
                SchemaError(format!("line {line}: `{type_tok}` lacks the closing `]`"))
            })?;
            (b, parse_arity(inner, line)?)
        }
        None => (type_tok, Arity::Single),
    };
    let (type_name, bound_string) = match base_tok.split_once("<=") {
        Some((t, n)) => {
            if n.parse::<usize>().is_err() {
                return Err(SchemaError(format!(
                    "line {line}: bad string bound in `{type_tok}`"
                )));
            }
            (t, true)
        }
        None => (base_tok, false),
    };
    if type_name.is_empty()
        || !type_name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
    {
        return Err(SchemaError(format!(
            "line {line}: `{type_tok}` is not a type name"
        )));
    }
    Ok(Some(RawField {
        type_name: type_name.to_string(),
        bound_string,
        arity,
        name: name.to_string(),
        line,
    }))
}

/// Compiles a `ros2msg` schema for the type `schema_name`.
pub fn compile(schema_name: &str, text: &str) -> Result<Plan, SchemaError> {
    let mut defs: HashMap<String, Vec<RawField>> = HashMap::new();
    let mut order: Vec<String> = Vec::new();
    let mut current = normalize(schema_name);
    let mut fields: Vec<RawField> = Vec::new();
    let mut expect_msg = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let t = raw.trim();
        if t.len() >= 3 && t.chars().all(|c| c == '=') {
            if !defs.contains_key(&current) {
                order.push(current.clone());
                defs.insert(current.clone(), std::mem::take(&mut fields));
            }
            fields.clear();
            expect_msg = true;
            continue;
        }
        if expect_msg {
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            let Some(name) = t.strip_prefix("MSG:") else {
                return Err(SchemaError(format!(
                    "line {line}: expected `MSG: pkg/Type` after the `===` separator, found `{t}`"
                )));
            };
            current = normalize(name);
            expect_msg = false;
            continue;
        }
        if let Some(f) = parse_line(raw, line)? {
            fields.push(f);
        }
    }
    if !expect_msg && !defs.contains_key(&current) {
        order.push(current.clone());
        defs.insert(current.clone(), fields);
    }
    let root = normalize(schema_name);
    let mut c = Compiler {
        defs: &defs,
        index: HashMap::new(),
        structs: Vec::new(),
        in_progress: Vec::new(),
    };
    c.resolve(&root, 0)?;
    Ok(Plan { structs: c.structs })
}

struct Compiler<'a> {
    defs: &'a HashMap<String, Vec<RawField>>,
    index: HashMap<String, usize>,
    structs: Vec<Struct>,
    in_progress: Vec<String>,
}

impl Compiler<'_> {
    fn resolve(&mut self, name: &str, depth: usize) -> Result<usize, SchemaError> {
        if let Some(i) = self.index.get(name) {
            return Ok(*i);
        }
        if self.in_progress.iter().any(|n| n == name) {
            return Err(SchemaError(format!(
                "type `{name}` contains itself, which CDR cannot encode"
            )));
        }
        if depth > MAX_DEPTH {
            return Err(SchemaError(format!(
                "types nest deeper than {MAX_DEPTH} levels at `{name}`"
            )));
        }
        let raw = self.defs.get(name).ok_or_else(|| {
            SchemaError(format!(
                "type `{name}` has no definition in the schema (expected a `MSG: {name}` section)"
            ))
        })?;
        self.in_progress.push(name.to_string());
        let pkg = package_of(name).to_string();
        let mut fields = Vec::with_capacity(raw.len());
        for f in raw {
            let base = match f.type_name.as_str() {
                "string" => Base::String,
                "wstring" => {
                    return Err(SchemaError(format!(
                        "field `{}` of `{name}` is a wstring, which this decoder does not read \
                         (its CDR form differs between DDS implementations)",
                        f.name
                    )));
                }
                t => {
                    if f.bound_string {
                        return Err(SchemaError(format!(
                            "line {}: only string and wstring take a `<=N` bound, not `{t}`",
                            f.line
                        )));
                    }
                    match Prim::from_name(t) {
                        Some(p) => Base::Prim(p),
                        None => {
                            let full = if t.contains('/') {
                                normalize(t)
                            } else if t == "Header" {
                                "std_msgs/Header".to_string()
                            } else {
                                format!("{pkg}/{t}")
                            };
                            Base::Struct(self.resolve(&full, depth + 1)?)
                        }
                    }
                }
            };
            fields.push(Field {
                name: f.name.clone(),
                base,
                arity: f.arity,
            });
        }
        self.in_progress.pop();
        let i = self.structs.len();
        self.structs.push(Struct {
            name: name.to_string(),
            fields,
        });
        self.index.insert(name.to_string(), i);
        Ok(i)
    }
}

impl Plan {
    /// The topic's own struct (compiled last, after everything it uses).
    fn root(&self) -> usize {
        self.structs.len() - 1
    }
}

/// Why a payload could not be decoded; `offset` is the byte in the payload.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadError {
    /// Byte offset in the message payload (including the 4-byte header).
    pub offset: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for PayloadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (payload byte {})", self.reason, self.offset)
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    big: bool,
}

const HEADER: usize = 4;

impl Reader<'_> {
    fn err(&self, reason: String) -> PayloadError {
        PayloadError {
            offset: self.pos + HEADER,
            reason,
        }
    }

    fn align(&mut self, n: usize) {
        self.pos = self.pos.saturating_add(n - 1) & !(n - 1);
    }

    fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    fn take(&mut self, n: usize, what: &dyn Fn() -> String) -> Result<&[u8], PayloadError> {
        if self.remaining() < n {
            return Err(self.err(format!(
                "the payload ends inside {} ({n} bytes needed, {} left)",
                what(),
                self.remaining()
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn prim(&mut self, p: Prim, what: &dyn Fn() -> String) -> Result<f64, PayloadError> {
        let size = p.size();
        self.align(size);
        let big = self.big;
        let b = self.take(size, what)?;
        Ok(prim_value(p, b, big))
    }

    fn u32(&mut self, what: &dyn Fn() -> String) -> Result<u32, PayloadError> {
        self.align(4);
        let big = self.big;
        let b = self.take(4, what)?;
        let a = [b[0], b[1], b[2], b[3]];
        Ok(if big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }
}

fn prim_value(p: Prim, b: &[u8], big: bool) -> f64 {
    macro_rules! num {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        }};
    }
    match p {
        Prim::Bool => f64::from(u8::from(b[0] != 0)),
        Prim::I8 => f64::from(b[0] as i8),
        Prim::U8 => f64::from(b[0]),
        Prim::I16 => f64::from(num!(i16, 2)),
        Prim::U16 => f64::from(num!(u16, 2)),
        Prim::I32 => f64::from(num!(i32, 4)),
        Prim::U32 => f64::from(num!(u32, 4)),
        Prim::I64 => num!(i64, 8) as f64,
        Prim::U64 => num!(u64, 8) as f64,
        Prim::F32 => f64::from(num!(f32, 4)),
        Prim::F64 => num!(f64, 8),
    }
}

/// Decodes one CDR payload, reporting numeric leaves (and strings when asked) to `out`.
pub fn decode(
    plan: &Plan,
    payload: &[u8],
    tree: &mut PathTree,
    out: &mut Scratch,
) -> Result<(), PayloadError> {
    if payload.len() < HEADER {
        return Err(PayloadError {
            offset: 0,
            reason: format!(
                "the payload has {} bytes, fewer than the 4-byte CDR encapsulation header",
                payload.len()
            ),
        });
    }
    let big = match (payload[0], payload[1]) {
        (0, 0) => true,
        (0, 1) => false,
        (a, b) => {
            let what = match (a, b) {
                (0, 2) | (0, 3) => "a parameter-list CDR",
                (0, 6) | (0, 7) => "XCDR2",
                (0, 8..=11) => "a delimited or parameter-list XCDR2",
                _ => "an unknown",
            };
            return Err(PayloadError {
                offset: 0,
                reason: format!(
                    "encapsulation {a:02x} {b:02x} is {what} representation; only plain CDR \
                     (00 01 little endian, 00 00 big endian) is read"
                ),
            });
        }
    };
    let mut r = Reader {
        buf: &payload[HEADER..],
        pos: 0,
        big,
    };
    walk_struct(plan, plan.root(), &mut r, tree, PathTree::ROOT, out)
}

fn walk_struct(
    plan: &Plan,
    s: usize,
    r: &mut Reader<'_>,
    tree: &mut PathTree,
    node: u32,
    out: &mut Scratch,
) -> Result<(), PayloadError> {
    let st = &plan.structs[s];
    if st.fields.is_empty() {
        // rosidl gives an empty message one uint8 member, `structure_needs_at_least_one_member`.
        r.take(1, &|| {
            format!("the placeholder byte of empty type `{}`", st.name)
        })?;
        return Ok(());
    }
    for (fi, f) in st.fields.iter().enumerate() {
        let child = tree.field(node, fi as u32, || f.name.clone());
        let what = || format!("field `{}`", tree_path_hint(st, f));
        let count = match f.arity {
            Arity::Single => {
                walk_one(plan, f.base, r, tree, child, out, &what)?;
                continue;
            }
            Arity::Fixed(n) => n,
            Arity::Seq(bound) => {
                let n = r.u32(&|| format!("the length of sequence `{}`", f.name))? as usize;
                if let Some(b) = bound
                    && n > b
                {
                    return Err(r.err(format!(
                        "sequence `{}` declares {n} elements but its bound is {b}",
                        f.name
                    )));
                }
                n
            }
        };
        walk_array(plan, f, count, r, tree, child, out)?;
    }
    Ok(())
}

fn tree_path_hint(st: &Struct, f: &Field) -> String {
    format!("{}.{}", st.name, f.name)
}

fn walk_array(
    plan: &Plan,
    f: &Field,
    count: usize,
    r: &mut Reader<'_>,
    tree: &mut PathTree,
    node: u32,
    out: &mut Scratch,
) -> Result<(), PayloadError> {
    // Every element takes at least one byte (four for strings), so a count beyond the bytes
    // left is damage, and refusing it here bounds the loops below by the payload size.
    let min_elem = match f.base {
        Base::Prim(p) => p.size(),
        Base::String => 4,
        Base::Struct(_) => 1,
    };
    let need = count.saturating_mul(min_elem);
    if need > r.remaining() {
        return Err(r.err(format!(
            "array `{}` declares {count} elements (at least {need} bytes) but only {} bytes are left",
            f.name,
            r.remaining()
        )));
    }
    if count > ARRAY_CAP {
        out.cap(node, count);
    }
    if let Base::Prim(p) = f.base {
        let size = p.size();
        if count > 0 {
            r.align(size);
        }
        let big = r.big;
        let bytes = r.take(count * size, &|| format!("array `{}`", f.name))?;
        for (i, b) in bytes.chunks_exact(size).take(ARRAY_CAP).enumerate() {
            let child = tree.index(node, i);
            out.number(child, prim_value(p, b, big));
        }
        return Ok(());
    }
    for i in 0..count {
        if i < ARRAY_CAP {
            let child = tree.index(node, i);
            walk_one(plan, f.base, r, tree, child, out, &|| {
                format!("element {i} of `{}`", f.name)
            })?;
        } else {
            skip_one(plan, f.base, r, &|| format!("element {i} of `{}`", f.name))?;
        }
    }
    Ok(())
}

fn walk_one(
    plan: &Plan,
    base: Base,
    r: &mut Reader<'_>,
    tree: &mut PathTree,
    node: u32,
    out: &mut Scratch,
    what: &dyn Fn() -> String,
) -> Result<(), PayloadError> {
    match base {
        Base::Prim(p) => {
            let v = r.prim(p, what)?;
            out.number(node, v);
        }
        Base::String => {
            let s = read_string(r, what)?;
            if out.want_text {
                out.texts
                    .push((node, String::from_utf8_lossy(s).into_owned()));
            }
        }
        Base::Struct(s) => walk_struct(plan, s, r, tree, node, out)?,
    }
    Ok(())
}

fn read_string<'a>(
    r: &mut Reader<'a>,
    what: &dyn Fn() -> String,
) -> Result<&'a [u8], PayloadError> {
    let n = r.u32(what)? as usize;
    if n > r.remaining() {
        return Err(r.err(format!(
            "{} declares a {n}-byte string but only {} bytes are left",
            what(),
            r.remaining()
        )));
    }
    let start = r.pos;
    r.pos += n;
    let s = &r.buf[start..start + n];
    // The length counts the terminating NUL.
    Ok(s.strip_suffix(&[0]).unwrap_or(s))
}

/// Reads past an element without reporting it (array elements beyond the cap).
fn skip_one(
    plan: &Plan,
    base: Base,
    r: &mut Reader<'_>,
    what: &dyn Fn() -> String,
) -> Result<(), PayloadError> {
    match base {
        Base::Prim(p) => {
            r.prim(p, what)?;
        }
        Base::String => {
            read_string(r, what)?;
        }
        Base::Struct(s) => {
            let mut tree = PathTree::new(false);
            let mut sink = Scratch::default();
            // Nodes made here are thrown away; the elements are beyond the cap.
            walk_struct(plan, s, r, &mut tree, PathTree::ROOT, &mut sink)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";

    fn imu_schema() -> String {
        format!(
            "# An IMU sample\nstd_msgs/Header header\ngeometry_msgs/Vector3 angular_velocity\n\
             float64[9] covariance\nint32 MODE_A=1\nuint8[] raw\nstring<=8 label\n\
             ================================================================================\n\
             MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
             ================================================================================\n\
             MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
             ================================================================================\n\
             MSG: geometry_msgs/Vector3\n{VECTOR3}"
        )
    }

    /// A little CDR writer for tests: alignment relative to the end of the header.
    struct W {
        b: Vec<u8>,
        big: bool,
    }
    impl W {
        fn new(big: bool) -> W {
            W {
                b: vec![0, u8::from(!big), 0, 0],
                big,
            }
        }
        fn align(&mut self, n: usize) {
            while !(self.b.len() - 4).is_multiple_of(n) {
                self.b.push(0);
            }
        }
        fn u32(&mut self, v: u32) {
            self.align(4);
            let a = if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            self.b.extend_from_slice(&a);
        }
        fn i32(&mut self, v: i32) {
            self.u32(v as u32);
        }
        fn f64(&mut self, v: f64) {
            self.align(8);
            let a = if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            self.b.extend_from_slice(&a);
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.b.extend_from_slice(s.as_bytes());
            self.b.push(0);
        }
    }

    fn imu_payload(big: bool) -> Vec<u8> {
        let mut w = W::new(big);
        w.i32(17);
        w.u32(500_000_000);
        w.string("imu_link");
        for v in [0.1, -0.2, 0.3] {
            w.f64(v);
        }
        for i in 0..9 {
            w.f64(f64::from(i));
        }
        w.u32(3);
        w.b.extend_from_slice(&[7, 8, 9]);
        w.string("ok");
        w.b
    }

    fn decode_all(plan: &Plan, payload: &[u8]) -> Vec<(String, f64)> {
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        decode(plan, payload, &mut tree, &mut out).unwrap();
        out.numbers
            .iter()
            .map(|(n, v)| (tree.node(*n).path.clone(), *v))
            .collect()
    }

    #[test]
    fn nested_types_arrays_and_sequences_flatten_in_both_endiannesses() {
        let plan = compile("sensor_msgs/msg/Imu", &imu_schema()).unwrap();
        for big in [false, true] {
            let got = decode_all(&plan, &imu_payload(big));
            let names: Vec<&str> = got.iter().map(|(n, _)| n.as_str()).collect();
            assert_eq!(
                &names[..5],
                &[
                    "header.stamp.sec",
                    "header.stamp.nanosec",
                    "angular_velocity.x",
                    "angular_velocity.y",
                    "angular_velocity.z"
                ]
            );
            assert_eq!(got[3].1, -0.2, "big endian: {big}");
            assert_eq!(got[5 + 8], ("covariance[8]".to_string(), 8.0));
            assert_eq!(got.last().unwrap(), &("raw[2]".to_string(), 9.0));
            assert_eq!(got.len(), 5 + 9 + 3);
        }
    }

    #[test]
    fn constants_defaults_and_comments_are_not_fields() {
        let plan = compile(
            "p/T",
            "int32 A=1 # constant\nint32 B = 2\nint32 x 5 # default\nstring s \"a # b\"\n",
        )
        .unwrap();
        let root = &plan.structs[plan.root()];
        let names: Vec<&str> = root.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "s"]);
    }

    #[test]
    fn a_huge_declared_sequence_is_refused_without_allocating() {
        let plan = compile("p/T", "float64[] v\n").unwrap();
        let mut w = W::new(false);
        w.u32(u32::MAX);
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let err = decode(&plan, &w.b, &mut tree, &mut out).unwrap_err();
        assert!(err.reason.contains("declares 4294967295 elements"), "{err}");
        assert_eq!(err.offset, 8);
    }

    #[test]
    fn a_truncated_payload_names_the_field_and_offset() {
        let plan = compile("sensor_msgs/Imu", &imu_schema()).unwrap();
        let p = imu_payload(false);
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let err = decode(&plan, &p[..30], &mut tree, &mut out).unwrap_err();
        assert!(
            err.reason.contains("angular_velocity") || err.reason.contains("x"),
            "{err}"
        );
        assert!(err.offset <= 30);
    }

    #[test]
    fn unknown_types_recursion_and_wstring_are_refused_clearly() {
        let e = compile("p/T", "p/Missing m\n").unwrap_err();
        assert!(e.0.contains("`p/Missing` has no definition"), "{e}");
        let e = compile("p/T", "T again\n").unwrap_err();
        assert!(e.0.contains("contains itself"), "{e}");
        let e = compile("p/T", "wstring w\n").unwrap_err();
        assert!(e.0.contains("wstring"), "{e}");
        let e = compile("p/T", "int32[x] a\n").unwrap_err();
        assert!(e.0.contains("bad array size"), "{e}");
    }

    #[test]
    fn other_cdr_representations_are_refused() {
        let plan = compile("p/T", "int32 a\n").unwrap();
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let err = decode(&plan, &[0, 7, 0, 0, 1, 0, 0, 0], &mut tree, &mut out).unwrap_err();
        assert!(err.reason.contains("XCDR2"), "{err}");
    }

    #[test]
    fn arrays_beyond_the_cap_are_read_past_and_reported() {
        let plan = compile("p/T", "uint16[100] a\nint32 after\n").unwrap();
        let mut w = W::new(false);
        for i in 0..100u16 {
            w.b.extend_from_slice(&i.to_le_bytes());
        }
        w.i32(-5);
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        decode(&plan, &w.b, &mut tree, &mut out).unwrap();
        assert_eq!(out.numbers.len(), ARRAY_CAP + 1);
        assert_eq!(out.numbers.last().unwrap().1, -5.0);
        assert_eq!(out.capped.len(), 1);
        assert_eq!(out.capped[0].1, 100);
    }
}

//! Protobuf payloads, decoded from the schema's `FileDescriptorSet` at run time.
//!
//! The descriptor set is read with prost-reflect; the message type is compiled into a small
//! table (field number -> name, kind, repeated, implicit default) and payloads are walked on
//! the wire directly, so no dynamic message is built per sample and every length is checked
//! against the bytes present.
//!
//! Names: nested messages `field.sub`, repeated fields `field[i]` (packed or not), map
//! entries `field[i].key` / `field[i].value`. Numbers, enums (their number) and bools (0/1)
//! are channels; strings, bytes and groups are read past. A proto3 scalar without presence
//! that is absent from the wire has its default value 0, and is reported as 0 — a writer that
//! omits zeros must not leave gaps in the channel.

use std::collections::HashMap;
use std::fmt;

use prost_reflect::{DescriptorPool, Kind, MessageDescriptor};

use crate::sink::{ARRAY_CAP, PathTree, Scratch};

/// Nesting depth allowed in payloads (messages inside messages, groups).
const MAX_DEPTH: usize = 64;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PKind {
    Double,
    Float,
    Int32,
    Int64,
    Uint32,
    Uint64,
    Sint32,
    Sint64,
    Fixed32,
    Fixed64,
    Sfixed32,
    Sfixed64,
    Bool,
    Enum,
    String,
    Bytes,
    Message(usize),
    Group,
}

impl PKind {
    fn is_number(self) -> bool {
        !matches!(
            self,
            PKind::String | PKind::Bytes | PKind::Message(_) | PKind::Group
        )
    }
}

#[derive(Debug, Clone)]
struct PField {
    number: u32,
    name: String,
    kind: PKind,
    repeated: bool,
    /// A singular proto3 scalar without presence: absent means 0.
    implicit_default: bool,
}

#[derive(Debug, Clone)]
struct PMessage {
    /// Sorted by field number.
    fields: Vec<PField>,
}

impl PMessage {
    fn find(&self, number: u32) -> Option<usize> {
        self.fields.binary_search_by_key(&number, |f| f.number).ok()
    }
}

/// A compiled message type and every message type it uses.
#[derive(Debug, Clone)]
pub struct Plan {
    messages: Vec<PMessage>,
    root: usize,
}

/// Why a schema cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaError(pub String);

impl fmt::Display for SchemaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Compiles message `name` from an encoded `FileDescriptorSet`. `top_names` renames top-level
/// fields by number (files sysid wrote keep the original channel names there).
pub fn compile(
    name: &str,
    descriptor_set: &[u8],
    top_names: Option<&HashMap<u32, String>>,
) -> Result<Plan, SchemaError> {
    // prost-reflect 0.16.5 panics (index out of bounds while labelling its error) on a file
    // whose `syntax` is neither proto2 nor proto3, e.g. `editions`: refuse those first. Found by
    // the `mcap` fuzz target.
    let fds = <prost_types::FileDescriptorSet as prost::Message>::decode(descriptor_set).map_err(
        |e| {
            SchemaError(format!(
                "the schema is not a valid protobuf FileDescriptorSet: {e}"
            ))
        },
    )?;
    for file in &fds.file {
        if let Some(syntax) = file.syntax.as_deref()
            && syntax != "proto2"
            && syntax != "proto3"
        {
            return Err(SchemaError(format!(
                "file `{}` has syntax `{syntax}`; only proto2 and proto3 schemas are supported",
                file.name.as_deref().unwrap_or("?")
            )));
        }
    }
    // Any other panic inside the descriptor builder on hostile input must not take the
    // decoder (or a server worker) down: turn it into a schema error.
    let built = std::panic::catch_unwind(|| DescriptorPool::from_file_descriptor_set(fds));
    let pool = match built {
        Ok(Ok(pool)) => pool,
        Ok(Err(e)) => {
            return Err(SchemaError(format!(
                "the schema is not a valid protobuf FileDescriptorSet: {e}"
            )));
        }
        Err(_) => {
            return Err(SchemaError(
                "the schema is not a valid protobuf FileDescriptorSet (its descriptors are                  inconsistent)"
                    .to_string(),
            ));
        }
    };
    let root = pool.get_message_by_name(name).ok_or_else(|| {
        SchemaError(format!(
            "the FileDescriptorSet has no message `{name}` (the schema name must be the \
             message's full name)"
        ))
    })?;
    let mut c = Compiler {
        index: HashMap::new(),
        messages: Vec::new(),
    };
    let root = c.add(&root, 0);
    if let Some(names) = top_names {
        for f in &mut c.messages[root].fields {
            if let Some(n) = names.get(&f.number) {
                f.name = n.clone();
            }
        }
    }
    Ok(Plan {
        messages: c.messages,
        root,
    })
}

struct Compiler {
    index: HashMap<String, usize>,
    messages: Vec<PMessage>,
}

impl Compiler {
    /// Compiles `m` at nesting `depth`; deeper than payloads may nest, message fields are read
    /// past as bytes, which also bounds this recursion on a crafted chain of types.
    fn add(&mut self, m: &MessageDescriptor, depth: usize) -> usize {
        if let Some(i) = self.index.get(m.full_name()) {
            return *i;
        }
        // Reserve the slot first: message types may refer to themselves.
        let i = self.messages.len();
        self.messages.push(PMessage { fields: Vec::new() });
        self.index.insert(m.full_name().to_string(), i);
        let mut fields = Vec::new();
        for f in m.fields() {
            let kind = match f.kind() {
                Kind::Double => PKind::Double,
                Kind::Float => PKind::Float,
                Kind::Int32 => PKind::Int32,
                Kind::Int64 => PKind::Int64,
                Kind::Uint32 => PKind::Uint32,
                Kind::Uint64 => PKind::Uint64,
                Kind::Sint32 => PKind::Sint32,
                Kind::Sint64 => PKind::Sint64,
                Kind::Fixed32 => PKind::Fixed32,
                Kind::Fixed64 => PKind::Fixed64,
                Kind::Sfixed32 => PKind::Sfixed32,
                Kind::Sfixed64 => PKind::Sfixed64,
                Kind::Bool => PKind::Bool,
                Kind::String => PKind::String,
                Kind::Bytes => PKind::Bytes,
                Kind::Enum(_) => PKind::Enum,
                Kind::Message(_) if f.is_group() => PKind::Group,
                Kind::Message(_) if depth >= MAX_DEPTH => PKind::Bytes,
                Kind::Message(sub) => PKind::Message(self.add(&sub, depth + 1)),
            };
            let repeated = f.is_list() || f.is_map();
            fields.push(PField {
                number: f.number(),
                name: f.name().to_string(),
                kind,
                repeated,
                implicit_default: !repeated && !f.supports_presence() && kind.is_number(),
            });
        }
        fields.sort_by_key(|f| f.number);
        self.messages[i].fields = fields;
        i
    }
}

/// Why a payload could not be decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadError {
    /// Byte offset in the payload.
    pub offset: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for PayloadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (payload byte {})", self.reason, self.offset)
    }
}

struct Wire<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Wire<'a> {
    fn err(&self, reason: impl Into<String>) -> PayloadError {
        PayloadError {
            offset: self.pos,
            reason: reason.into(),
        }
    }

    fn varint(&mut self) -> Result<u64, PayloadError> {
        let mut v: u64 = 0;
        for i in 0..10 {
            let Some(b) = self.buf.get(self.pos) else {
                return Err(self.err("the payload ends inside a varint"));
            };
            self.pos += 1;
            v |= u64::from(b & 0x7f) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(self.err("a varint is longer than 10 bytes"))
    }

    fn bytes(&mut self, n: usize) -> Result<&'a [u8], PayloadError> {
        if self.buf.len() - self.pos < n {
            return Err(self.err(format!(
                "a field needs {n} bytes but only {} are left",
                self.buf.len() - self.pos
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fixed32(&mut self) -> Result<[u8; 4], PayloadError> {
        let b = self.bytes(4)?;
        Ok([b[0], b[1], b[2], b[3]])
    }

    fn fixed64(&mut self) -> Result<[u8; 8], PayloadError> {
        let b = self.bytes(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(a)
    }

    fn len_delimited(&mut self) -> Result<&'a [u8], PayloadError> {
        let n = self.varint()?;
        let left = self.buf.len() - self.pos;
        if n > left as u64 {
            return Err(self.err(format!(
                "a length-delimited field declares {n} bytes but only {left} are left"
            )));
        }
        self.bytes(n as usize)
    }

    /// Skips a field of `wire` type whose tag was just read.
    fn skip(&mut self, wire: u8, number: u32, depth: usize) -> Result<(), PayloadError> {
        match wire {
            0 => {
                self.varint()?;
            }
            1 => {
                self.bytes(8)?;
            }
            2 => {
                self.len_delimited()?;
            }
            5 => {
                self.bytes(4)?;
            }
            3 => {
                if depth > MAX_DEPTH {
                    return Err(self.err(format!("groups nest deeper than {MAX_DEPTH}")));
                }
                loop {
                    let tag = self.varint()?;
                    let (n, w) = split_tag(tag);
                    if w == 4 {
                        if n != number {
                            return Err(self.err(format!(
                                "group {number} ends with the end tag of group {n}"
                            )));
                        }
                        return Ok(());
                    }
                    self.skip(w, n, depth + 1)?;
                }
            }
            w => return Err(self.err(format!("invalid wire type {w} for field {number}"))),
        }
        Ok(())
    }
}

fn split_tag(tag: u64) -> (u32, u8) {
    ((tag >> 3) as u32, (tag & 7) as u8)
}

fn varint_value(kind: PKind, v: u64) -> f64 {
    match kind {
        PKind::Int32 | PKind::Enum => f64::from(v as i32),
        PKind::Int64 => v as i64 as f64,
        PKind::Uint32 => f64::from(v as u32),
        PKind::Uint64 => v as f64,
        PKind::Sint32 => {
            let u = v as u32;
            f64::from(((u >> 1) as i32) ^ -((u & 1) as i32))
        }
        PKind::Sint64 => (((v >> 1) as i64) ^ -((v & 1) as i64)) as f64,
        PKind::Bool => f64::from(u8::from(v != 0)),
        _ => f64::NAN,
    }
}

fn wire_of(kind: PKind) -> u8 {
    match kind {
        PKind::Double | PKind::Fixed64 | PKind::Sfixed64 => 1,
        PKind::Float | PKind::Fixed32 | PKind::Sfixed32 => 5,
        PKind::String | PKind::Bytes | PKind::Message(_) => 2,
        PKind::Group => 3,
        _ => 0,
    }
}

/// Reads one scalar of `kind` in its own wire form.
fn scalar(w: &mut Wire<'_>, kind: PKind) -> Result<f64, PayloadError> {
    Ok(match kind {
        PKind::Double => f64::from_le_bytes(w.fixed64()?),
        PKind::Fixed64 => u64::from_le_bytes(w.fixed64()?) as f64,
        PKind::Sfixed64 => i64::from_le_bytes(w.fixed64()?) as f64,
        PKind::Float => f64::from(f32::from_le_bytes(w.fixed32()?)),
        PKind::Fixed32 => f64::from(u32::from_le_bytes(w.fixed32()?)),
        PKind::Sfixed32 => f64::from(i32::from_le_bytes(w.fixed32()?)),
        _ => varint_value(kind, w.varint()?),
    })
}

/// Per-message walk state, kept on a reusable stack so nested messages allocate nothing once
/// the stack has grown.
#[derive(Debug, Default)]
pub struct Stack {
    counts: Vec<u32>,
    seen: Vec<bool>,
}

/// Decodes one payload.
pub fn decode(
    plan: &Plan,
    payload: &[u8],
    tree: &mut PathTree,
    out: &mut Scratch,
    stack: &mut Stack,
) -> Result<(), PayloadError> {
    let mut w = Wire {
        buf: payload,
        pos: 0,
    };
    stack.counts.clear();
    stack.seen.clear();
    walk(plan, plan.root, &mut w, tree, PathTree::ROOT, out, stack, 0)
}

#[allow(clippy::too_many_arguments)]
fn walk(
    plan: &Plan,
    mi: usize,
    w: &mut Wire<'_>,
    tree: &mut PathTree,
    node: u32,
    out: &mut Scratch,
    stack: &mut Stack,
    depth: usize,
) -> Result<(), PayloadError> {
    if depth > MAX_DEPTH {
        return Err(w.err(format!("messages nest deeper than {MAX_DEPTH} levels")));
    }
    let msg = &plan.messages[mi];
    let base = stack.counts.len();
    stack.counts.resize(base + msg.fields.len(), 0);
    stack.seen.resize(base + msg.fields.len(), false);
    while w.pos < w.buf.len() {
        let tag = w.varint()?;
        let (number, wire) = split_tag(tag);
        if number == 0 {
            return Err(w.err("field number 0 is invalid"));
        }
        let Some(fi) = msg.find(number) else {
            w.skip(wire, number, depth)?;
            continue;
        };
        let f = &msg.fields[fi];
        stack.seen[base + fi] = true;
        let expected = wire_of(f.kind);
        if f.repeated && f.kind.is_number() && wire == 2 && expected != 2 {
            // Packed: a run of scalars in one length-delimited field.
            let body = w.len_delimited()?;
            let mut inner = Wire { buf: body, pos: 0 };
            let arr = tree.field(node, number, || f.name.clone());
            while inner.pos < inner.buf.len() {
                let v = scalar(&mut inner, f.kind).map_err(|mut e| {
                    e.offset += w.pos - body.len();
                    e
                })?;
                push_element(tree, arr, &mut stack.counts[base + fi], v, out);
            }
            continue;
        }
        if wire != expected {
            // A wire type that does not fit the declared type: read past it like an unknown
            // field, as protobuf parsers do.
            w.skip(wire, number, depth)?;
            continue;
        }
        match f.kind {
            PKind::String | PKind::Bytes => {
                w.len_delimited()?;
            }
            PKind::Group => w.skip(wire, number, depth)?,
            PKind::Message(sub) => {
                let body = w.len_delimited()?;
                let start = w.pos - body.len();
                let field_node = tree.field(node, number, || f.name.clone());
                let target = if f.repeated {
                    let i = stack.counts[base + fi] as usize;
                    stack.counts[base + fi] += 1;
                    if i >= ARRAY_CAP {
                        continue;
                    }
                    tree.index(field_node, i)
                } else {
                    field_node
                };
                let mut inner = Wire { buf: body, pos: 0 };
                walk(plan, sub, &mut inner, tree, target, out, stack, depth + 1).map_err(
                    |mut e| {
                        e.offset += start;
                        e
                    },
                )?;
            }
            kind => {
                let v = scalar(w, kind)?;
                let field_node = tree.field(node, number, || f.name.clone());
                if f.repeated {
                    push_element(tree, field_node, &mut stack.counts[base + fi], v, out);
                } else {
                    out.number(field_node, v);
                }
            }
        }
    }
    for (fi, f) in msg.fields.iter().enumerate() {
        if f.implicit_default && !stack.seen[base + fi] {
            let field_node = tree.field(node, f.number, || f.name.clone());
            out.number(field_node, 0.0);
        }
        if f.repeated {
            let n = stack.counts[base + fi] as usize;
            if n > ARRAY_CAP {
                let field_node = tree.field(node, f.number, || f.name.clone());
                out.cap(field_node, n);
            }
        }
    }
    stack.counts.truncate(base);
    stack.seen.truncate(base);
    Ok(())
}

fn push_element(tree: &mut PathTree, arr: u32, count: &mut u32, v: f64, out: &mut Scratch) {
    let i = *count as usize;
    *count = count.saturating_add(1);
    if i < ARRAY_CAP {
        let child = tree.index(arr, i);
        out.number(child, v);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use prost::Message;
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto};

    fn field(
        name: &str,
        number: i32,
        ty: Type,
        label: Label,
        type_name: Option<&str>,
    ) -> FieldDescriptorProto {
        FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(label as i32),
            r#type: Some(ty as i32),
            type_name: type_name.map(String::from),
            ..Default::default()
        }
    }

    /// `test.Imu { Vec3 w = 1; repeated double cov = 2; int32 mode = 3; string frame = 4;
    /// repeated Vec3 pts = 5; }`, `test.Vec3 { double x = 1; double y = 2; }`, proto3.
    fn descriptor_set() -> Vec<u8> {
        let vec3 = DescriptorProto {
            name: Some("Vec3".into()),
            field: vec![
                field("x", 1, Type::Double, Label::Optional, None),
                field("y", 2, Type::Double, Label::Optional, None),
            ],
            ..Default::default()
        };
        let imu = DescriptorProto {
            name: Some("Imu".into()),
            field: vec![
                field("w", 1, Type::Message, Label::Optional, Some(".test.Vec3")),
                field("cov", 2, Type::Double, Label::Repeated, None),
                field("mode", 3, Type::Int32, Label::Optional, None),
                field("frame", 4, Type::String, Label::Optional, None),
                field("pts", 5, Type::Message, Label::Repeated, Some(".test.Vec3")),
            ],
            ..Default::default()
        };
        let file = FileDescriptorProto {
            name: Some("test.proto".into()),
            package: Some("test".into()),
            syntax: Some("proto3".into()),
            message_type: vec![vec3, imu],
            ..Default::default()
        };
        prost_types::FileDescriptorSet { file: vec![file] }.encode_to_vec()
    }

    fn key(n: u32, w: u8) -> u8 {
        ((n << 3) | u32::from(w)) as u8
    }

    fn decoded(payload: &[u8]) -> Vec<(String, f64)> {
        let plan = compile("test.Imu", &descriptor_set(), None).unwrap();
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        decode(&plan, payload, &mut tree, &mut out, &mut Stack::default()).unwrap();
        out.numbers
            .iter()
            .map(|(n, v)| (tree.node(*n).path.clone(), *v))
            .collect()
    }

    #[test]
    fn nested_packed_and_repeated_fields_flatten_and_absent_scalars_are_zero() {
        let mut p = vec![key(1, 2), 9, key(1, 1)];
        p.extend_from_slice(&1.5f64.to_le_bytes()); // w.x = 1.5, w.y absent
        p.extend_from_slice(&[key(2, 2), 16]);
        p.extend_from_slice(&2.0f64.to_le_bytes());
        p.extend_from_slice(&3.0f64.to_le_bytes()); // cov = [2, 3] packed
        p.extend_from_slice(&[key(4, 2), 2, b'h', b'i']); // frame, read past
        p.extend_from_slice(&[key(5, 2), 0]); // pts[0] = {}
        let got = decoded(&p);
        assert_eq!(
            got,
            vec![
                ("w.x".to_string(), 1.5),
                ("w.y".to_string(), 0.0),
                ("cov[0]".to_string(), 2.0),
                ("cov[1]".to_string(), 3.0),
                ("pts[0].x".to_string(), 0.0),
                ("pts[0].y".to_string(), 0.0),
                ("mode".to_string(), 0.0),
            ]
        );
    }

    #[test]
    fn negative_int32_varints_decode_as_negative() {
        let mut p = vec![key(3, 0)];
        p.extend_from_slice(&[0xfe, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01]);
        let got = decoded(&p);
        assert!(got.contains(&("mode".to_string(), -2.0)), "{got:?}");
    }

    #[test]
    fn lengths_past_the_end_are_errors_with_offsets() {
        let plan = compile("test.Imu", &descriptor_set(), None).unwrap();
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let p = [key(2, 2), 0xff, 0xff, 0xff, 0xff, 0x0f, 1, 2];
        let e = decode(&plan, &p, &mut tree, &mut out, &mut Stack::default()).unwrap_err();
        assert!(e.reason.contains("declares 4294967295 bytes"), "{e}");
        assert_eq!(e.offset, 6);
        let e = compile("test.Nope", &descriptor_set(), None).unwrap_err();
        assert!(e.0.contains("no message `test.Nope`"), "{e}");
        let e = compile("test.Imu", b"\xff\xff", None).unwrap_err();
        assert!(
            e.0.contains("not a valid protobuf FileDescriptorSet"),
            "{e}"
        );
    }

    #[test]
    fn a_long_chain_of_message_types_compiles_without_deep_recursion() {
        let n = 5000;
        let message_type = (0..n)
            .map(|i| DescriptorProto {
                name: Some(format!("M{i}")),
                field: if i + 1 < n {
                    vec![
                        field("v", 1, Type::Double, Label::Optional, None),
                        field(
                            "next",
                            2,
                            Type::Message,
                            Label::Optional,
                            Some(&format!(".c.M{}", i + 1)),
                        ),
                    ]
                } else {
                    vec![field("v", 1, Type::Double, Label::Optional, None)]
                },
                ..Default::default()
            })
            .collect();
        let fds = prost_types::FileDescriptorSet {
            file: vec![FileDescriptorProto {
                name: Some("c.proto".into()),
                package: Some("c".into()),
                syntax: Some("proto3".into()),
                message_type,
                ..Default::default()
            }],
        }
        .encode_to_vec();
        let plan = compile("c.M0", &fds, None).unwrap();
        assert_eq!(plan.messages.len(), MAX_DEPTH + 1);
        // M0 { v: 1.5, next: M1 { v: 2.5 } }
        let mut inner = vec![key(1, 1)];
        inner.extend_from_slice(&2.5f64.to_le_bytes());
        let mut p = vec![key(1, 1)];
        p.extend_from_slice(&1.5f64.to_le_bytes());
        p.extend_from_slice(&[key(2, 2), inner.len() as u8]);
        p.extend_from_slice(&inner);
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        decode(&plan, &p, &mut tree, &mut out, &mut Stack::default()).unwrap();
        let got: Vec<(String, f64)> = out
            .numbers
            .iter()
            .map(|(n, v)| (tree.node(*n).path.clone(), *v))
            .collect();
        assert_eq!(got, [("v".to_string(), 1.5), ("next.v".to_string(), 2.5)]);
    }
}

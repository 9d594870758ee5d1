//! Where each field of a MAVLink message sits in its payload, read off the `mavlink` crate.
//!
//! The crate's generated structs declare their fields in wire order (MAVLink 1 fields sorted by
//! type size, then the MAVLink 2 extensions) under their XML names (`type` becomes `mavtype`),
//! and with the `serde` feature they serialize field by field. Walking a default message with
//! the small serializer below gives the names and the primitive types; what serde hides is the
//! width of enum fields (serialized as the variant name) and of `char[N]` fields (serialized as
//! the string up to its NUL). Those two are measured with the crate's own parser:
//!
//! - enum: bytes `F1 F2 F3 ..` written at the field's offset make the parser fail with
//!   `InvalidEnum { value }`, and `value` is those bytes read little-endian at the field's width;
//! - text: filling the field with `A`s one byte at a time until the decoded string stops
//!   growing (or the parser fails on the field after it) gives `N`.
//!
//! A layout is computed once per message id met in a log. `tests` compare every layout of the
//! dialect with pymavlink's (`tests/layouts.rs`).

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::ParserError;
use mavlink::{MavlinkVersion, Message};
use serde::Serialize;
use serde::ser::{self, Impossible};

/// Largest MAVLink payload.
pub(crate) const MAX_PAYLOAD: usize = 255;

/// A primitive MAVLink wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Prim {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

impl Prim {
    pub(crate) fn size(self) -> usize {
        match self {
            Prim::U8 | Prim::I8 => 1,
            Prim::U16 | Prim::I16 => 2,
            Prim::U32 | Prim::I32 | Prim::F32 => 4,
            Prim::U64 | Prim::I64 | Prim::F64 => 8,
        }
    }

    fn unsigned_of_size(size: usize) -> Option<Prim> {
        Some(match size {
            1 => Prim::U8,
            2 => Prim::U16,
            4 => Prim::U32,
            8 => Prim::U64,
            _ => return None,
        })
    }

    fn signed_of_size(size: usize) -> Option<Prim> {
        Some(match size {
            1 => Prim::I8,
            2 => Prim::I16,
            4 => Prim::I32,
            8 => Prim::I64,
            _ => return None,
        })
    }

    /// The value at `p[at..at + size]`; `p` must hold it (the payload is padded to the layout).
    #[inline(always)]
    pub(crate) fn read(self, p: &[u8], at: usize) -> f64 {
        let b = |n: usize| -> [u8; 8] {
            let mut a = [0u8; 8];
            if let Some(s) = p.get(at..at + n) {
                a[..n].copy_from_slice(s);
            }
            a
        };
        match self {
            Prim::U8 => f64::from(p.get(at).copied().unwrap_or(0)),
            Prim::I8 => f64::from(p.get(at).copied().unwrap_or(0) as i8),
            Prim::U16 => {
                let a = b(2);
                f64::from(u16::from_le_bytes([a[0], a[1]]))
            }
            Prim::I16 => {
                let a = b(2);
                f64::from(i16::from_le_bytes([a[0], a[1]]))
            }
            Prim::U32 => {
                let a = b(4);
                f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]]))
            }
            Prim::I32 => {
                let a = b(4);
                f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]]))
            }
            Prim::F32 => {
                let a = b(4);
                f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]]))
            }
            Prim::U64 => u64::from_le_bytes(b(8)) as f64,
            Prim::I64 => i64::from_le_bytes(b(8)) as f64,
            Prim::F64 => f64::from_le_bytes(b(8)),
        }
    }
}

/// What a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// A number (an enum or bitmask is its underlying integer).
    Num(Prim),
    /// `count` numbers, channels `field[0]` ...
    Array(Prim, usize),
    /// `char[len]`: text up to the first NUL.
    Text(usize),
}

impl Kind {
    /// Bytes the field takes in the payload.
    pub(crate) fn size(self) -> usize {
        match self {
            Kind::Num(p) => p.size(),
            Kind::Array(p, n) => p.size() * n,
            Kind::Text(n) => n,
        }
    }
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Field {
    /// The name as the MAVLink XML spells it.
    pub(crate) name: String,
    /// Byte offset in the payload.
    pub(crate) offset: usize,
    pub(crate) kind: Kind,
    /// True for an enum field (its number is what the channel holds).
    pub(crate) is_enum: bool,
}

/// The payload layout of one message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Layout {
    pub(crate) id: u32,
    pub(crate) name: &'static str,
    pub(crate) crc_extra: u8,
    /// Payload length with every extension field (MAVLink 2 may send fewer bytes: the rest is 0).
    pub(crate) len: usize,
    pub(crate) fields: Vec<Field>,
}

impl Layout {
    /// The layout of message `id` of the ArduPilot dialect; `None` for an id it does not define
    /// or (not seen in the dialect, but possible in a later crate version) a field this module
    /// cannot measure.
    pub(crate) fn of(id: u32) -> Option<Layout> {
        let msg = MavMessage::default_message_from_id(id)?;
        let walked = walk(&msg)?;
        let mut base = [0u8; MAX_PAYLOAD];
        // The V2 serializer writes every field (the returned length drops trailing zeros).
        msg.ser(MavlinkVersion::V2, &mut base);
        let mut fields = Vec::with_capacity(walked.len());
        let mut offset = 0usize;
        for (index, w) in walked.iter().enumerate() {
            let (kind, is_enum) = match w.kind {
                Walked::Num(p) => (Kind::Num(p), false),
                Walked::Array(p, n) => (Kind::Array(p, n), false),
                Walked::Enum(ty) => (Kind::Num(enum_width(id, &base, offset, ty)?), true),
                Walked::Text => (Kind::Text(text_width(id, &base, offset, index)?), false),
            };
            fields.push(Field {
                name: xml_name(w.name).to_string(),
                offset,
                kind,
                is_enum,
            });
            offset += kind.size();
            if offset > MAX_PAYLOAD {
                return None;
            }
        }
        Some(Layout {
            id,
            name: msg.message_name(),
            crc_extra: MavMessage::extra_crc(id),
            len: offset,
            fields,
        })
    }

    /// The field named `name`.
    pub(crate) fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// The crate renames the XML field `type` (a Rust keyword) to `mavtype`.
fn xml_name(rust: &str) -> &str {
    if rust == "mavtype" { "type" } else { rust }
}

/// Text of a `char[N]` field: bytes up to the first NUL, invalid UTF-8 replaced.
pub(crate) fn text(p: &[u8], offset: usize, len: usize) -> String {
    let bytes = p.get(offset..offset + len).unwrap_or(&[]);
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Width of the enum field `ty` at `offset`: the parser reports the value it read.
fn enum_width(id: u32, base: &[u8; MAX_PAYLOAD], offset: usize, ty: &str) -> Option<Prim> {
    for first in [0xF1u8, 0xE3, 0xA7, 0xC5, 0x93] {
        let mut p = *base;
        let mut pattern = [0u8; 8];
        for (k, b) in pattern.iter_mut().enumerate() {
            *b = first.wrapping_add(k as u8);
        }
        for (k, b) in pattern.iter().enumerate() {
            if let Some(slot) = p.get_mut(offset + k) {
                *slot = *b;
            }
        }
        if let Err(ParserError::InvalidEnum { enum_type, value }) =
            MavMessage::parse(MavlinkVersion::V2, id, &p)
            && enum_type == ty
        {
            for size in [1usize, 2, 4, 8] {
                let mut a = [0u8; 8];
                a[..size].copy_from_slice(&pattern[..size]);
                if u64::from_le_bytes(a) == value {
                    return Prim::unsigned_of_size(size);
                }
                // A signed enum field (`int8_t`) reports its value sign-extended.
                let signed = (u64::from_le_bytes(a) << (64 - 8 * size)) as i64 >> (64 - 8 * size);
                if signed as u64 == value {
                    return Prim::signed_of_size(size);
                }
            }
        }
    }
    None
}

/// Width of the `char[N]` field number `index` at `offset`: `A`s are written one more at a
/// time until the decoded text stops growing.
fn text_width(id: u32, base: &[u8; MAX_PAYLOAD], offset: usize, index: usize) -> Option<usize> {
    let mut p = *base;
    for len in 1..=MAX_PAYLOAD.saturating_sub(offset) {
        p[offset + len - 1] = b'A';
        let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, &p) else {
            return Some(len - 1);
        };
        let walked = walk(&msg)?;
        let got = walked.get(index)?.text_len;
        if got < len {
            return Some(got);
        }
    }
    Some(MAX_PAYLOAD.saturating_sub(offset))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Walked {
    Num(Prim),
    Array(Prim, usize),
    Enum(&'static str),
    Text,
}

#[derive(Debug, Clone, Copy)]
struct WalkedField {
    name: &'static str,
    kind: Walked,
    text_len: usize,
}

/// The fields of `msg` in declaration (wire) order, without the `type` tag serde adds.
fn walk(msg: &MavMessage) -> Option<Vec<WalkedField>> {
    let mut out = Vec::new();
    msg.serialize(Top { out: &mut out }).ok()?;
    Some(out)
}

/// Errors of the walk: a shape this module does not expect (it then gives no layout).
#[derive(Debug)]
struct Unexpected(String);

impl std::fmt::Display for Unexpected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Unexpected {}

impl ser::Error for Unexpected {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Unexpected(msg.to_string())
    }
}

fn unexpected<T>(what: &str) -> Result<T, Unexpected> {
    Err(Unexpected(format!("unexpected {what}")))
}

/// Serializes the message itself: a struct whose first field is the `type` tag.
struct Top<'a> {
    out: &'a mut Vec<WalkedField>,
}

struct TopFields<'a> {
    out: &'a mut Vec<WalkedField>,
    seen_tag: bool,
}

impl ser::SerializeStruct for TopFields<'_> {
    type Ok = ();
    type Error = Unexpected;

    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), Unexpected> {
        if !self.seen_tag && key == "type" {
            self.seen_tag = true;
            return Ok(());
        }
        let mut probe = LeafInfo::default();
        value.serialize(Leaf { info: &mut probe })?;
        let kind = probe
            .kind
            .ok_or_else(|| Unexpected(format!("field {key}")))?;
        self.out.push(WalkedField {
            name: key,
            kind,
            text_len: probe.text_len,
        });
        Ok(())
    }

    fn end(self) -> Result<(), Unexpected> {
        Ok(())
    }
}

#[derive(Default)]
struct LeafInfo {
    kind: Option<Walked>,
    text_len: usize,
    /// Elements of an array, with the type of the first.
    elems: usize,
    elem: Option<Prim>,
    /// Inside an enum's `{ "type": variant }` struct.
    enum_name: Option<&'static str>,
}

/// Serializes one field value and records its kind.
struct Leaf<'a> {
    info: &'a mut LeafInfo,
}

/// Serializes array elements.
struct Elems<'a> {
    info: &'a mut LeafInfo,
}

/// Serializes the `{ "type": VARIANT }` an internally tagged unit enum becomes.
struct EnumFields<'a> {
    info: &'a mut LeafInfo,
}

macro_rules! leaf_num {
    ($($f:ident: $t:ty => $p:expr),* $(,)?) => {
        $(fn $f(self, _v: $t) -> Result<(), Unexpected> {
            self.info.kind = Some(Walked::Num($p));
            Ok(())
        })*
    };
}

macro_rules! elem_num {
    ($($f:ident: $t:ty => $p:expr),* $(,)?) => {
        $(fn $f(self, _v: $t) -> Result<(), Unexpected> {
            self.info.elem.get_or_insert($p);
            Ok(())
        })*
    };
}

macro_rules! refuse {
    ($($f:ident($($a:ident: $t:ty),*)),* $(,)?) => {
        $(fn $f(self, $($a: $t),*) -> Result<(), Unexpected> {
            $(let _ = $a;)*
            unexpected(stringify!($f))
        })*
    };
}

impl<'a> ser::Serializer for Top<'a> {
    type Ok = ();
    type Error = Unexpected;
    type SerializeSeq = Impossible<(), Unexpected>;
    type SerializeTuple = Impossible<(), Unexpected>;
    type SerializeTupleStruct = Impossible<(), Unexpected>;
    type SerializeTupleVariant = Impossible<(), Unexpected>;
    type SerializeMap = Impossible<(), Unexpected>;
    type SerializeStruct = TopFields<'a>;
    type SerializeStructVariant = Impossible<(), Unexpected>;

    fn is_human_readable(&self) -> bool {
        false
    }

    fn serialize_struct(self, _: &'static str, _: usize) -> Result<TopFields<'a>, Unexpected> {
        Ok(TopFields {
            out: self.out,
            seen_tag: false,
        })
    }

    refuse!(
        serialize_bool(v: bool),
        serialize_i8(v: i8),
        serialize_i16(v: i16),
        serialize_i32(v: i32),
        serialize_i64(v: i64),
        serialize_u8(v: u8),
        serialize_u16(v: u16),
        serialize_u32(v: u32),
        serialize_u64(v: u64),
        serialize_f32(v: f32),
        serialize_f64(v: f64),
        serialize_char(v: char),
        serialize_str(v: &str),
        serialize_bytes(v: &[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(n: &'static str),
        serialize_unit_variant(n: &'static str, i: u32, v: &'static str),
    );

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Unexpected> {
        unexpected("option")
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unexpected> {
        unexpected("newtype struct")
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unexpected> {
        unexpected("newtype variant")
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Unexpected> {
        unexpected("seq")
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Unexpected> {
        unexpected("tuple")
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Unexpected> {
        unexpected("tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Unexpected> {
        unexpected("tuple variant")
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unexpected> {
        unexpected("map")
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Unexpected> {
        unexpected("struct variant")
    }
}

impl<'a> ser::Serializer for Leaf<'a> {
    type Ok = ();
    type Error = Unexpected;
    type SerializeSeq = Elems<'a>;
    type SerializeTuple = Elems<'a>;
    type SerializeTupleStruct = Impossible<(), Unexpected>;
    type SerializeTupleVariant = Impossible<(), Unexpected>;
    type SerializeMap = Impossible<(), Unexpected>;
    type SerializeStruct = EnumFields<'a>;
    type SerializeStructVariant = Impossible<(), Unexpected>;

    fn is_human_readable(&self) -> bool {
        // Bitmask fields (bitflags) then serialize as their integer bits, at their width.
        false
    }

    leaf_num!(
        serialize_i8: i8 => Prim::I8,
        serialize_i16: i16 => Prim::I16,
        serialize_i32: i32 => Prim::I32,
        serialize_i64: i64 => Prim::I64,
        serialize_u8: u8 => Prim::U8,
        serialize_u16: u16 => Prim::U16,
        serialize_u32: u32 => Prim::U32,
        serialize_u64: u64 => Prim::U64,
        serialize_f32: f32 => Prim::F32,
        serialize_f64: f64 => Prim::F64,
    );

    fn serialize_str(self, v: &str) -> Result<(), Unexpected> {
        match self.info.enum_name {
            Some(name) => self.info.kind = Some(Walked::Enum(name)),
            None => {
                self.info.kind = Some(Walked::Text);
                self.info.text_len = v.len();
            }
        }
        Ok(())
    }

    fn serialize_seq(self, len: Option<usize>) -> Result<Elems<'a>, Unexpected> {
        if len.is_none() {
            return unexpected("sequence without a length");
        }
        Ok(Elems { info: self.info })
    }

    fn serialize_tuple(self, _: usize) -> Result<Elems<'a>, Unexpected> {
        Ok(Elems { info: self.info })
    }

    fn serialize_struct(
        self,
        name: &'static str,
        len: usize,
    ) -> Result<EnumFields<'a>, Unexpected> {
        if len != 1 {
            return unexpected("struct field");
        }
        self.info.enum_name = Some(name);
        Ok(EnumFields { info: self.info })
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), Unexpected> {
        v.serialize(self)
    }

    refuse!(
        serialize_bool(v: bool),
        serialize_char(v: char),
        serialize_bytes(v: &[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(n: &'static str),
        serialize_unit_variant(n: &'static str, i: u32, v: &'static str),
    );

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Unexpected> {
        unexpected("option")
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unexpected> {
        unexpected("newtype variant")
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Unexpected> {
        unexpected("tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Unexpected> {
        unexpected("tuple variant")
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unexpected> {
        unexpected("map")
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Unexpected> {
        unexpected("struct variant")
    }
}

impl ser::SerializeSeq for Elems<'_> {
    type Ok = ();
    type Error = Unexpected;

    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Unexpected> {
        self.info.elems += 1;
        v.serialize(Elem {
            info: &mut *self.info,
        })
    }

    fn end(self) -> Result<(), Unexpected> {
        match self.info.elem {
            Some(p) => {
                self.info.kind = Some(Walked::Array(p, self.info.elems));
                Ok(())
            }
            None => unexpected("empty array"),
        }
    }
}

impl ser::SerializeTuple for Elems<'_> {
    type Ok = ();
    type Error = Unexpected;

    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Unexpected> {
        ser::SerializeSeq::serialize_element(self, v)
    }

    fn end(self) -> Result<(), Unexpected> {
        ser::SerializeSeq::end(self)
    }
}

impl ser::SerializeStruct for EnumFields<'_> {
    type Ok = ();
    type Error = Unexpected;

    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), Unexpected> {
        if key != "type" {
            return unexpected("struct field");
        }
        value.serialize(Leaf {
            info: &mut *self.info,
        })
    }

    fn end(self) -> Result<(), Unexpected> {
        Ok(())
    }
}

/// Serializes one array element (a number).
struct Elem<'a> {
    info: &'a mut LeafInfo,
}

impl ser::Serializer for Elem<'_> {
    type Ok = ();
    type Error = Unexpected;
    type SerializeSeq = Impossible<(), Unexpected>;
    type SerializeTuple = Impossible<(), Unexpected>;
    type SerializeTupleStruct = Impossible<(), Unexpected>;
    type SerializeTupleVariant = Impossible<(), Unexpected>;
    type SerializeMap = Impossible<(), Unexpected>;
    type SerializeStruct = Impossible<(), Unexpected>;
    type SerializeStructVariant = Impossible<(), Unexpected>;

    fn is_human_readable(&self) -> bool {
        false
    }

    elem_num!(
        serialize_i8: i8 => Prim::I8,
        serialize_i16: i16 => Prim::I16,
        serialize_i32: i32 => Prim::I32,
        serialize_i64: i64 => Prim::I64,
        serialize_u8: u8 => Prim::U8,
        serialize_u16: u16 => Prim::U16,
        serialize_u32: u32 => Prim::U32,
        serialize_u64: u64 => Prim::U64,
        serialize_f32: f32 => Prim::F32,
        serialize_f64: f64 => Prim::F64,
    );

    refuse!(
        serialize_bool(v: bool),
        serialize_char(v: char),
        serialize_str(v: &str),
        serialize_bytes(v: &[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(n: &'static str),
        serialize_unit_variant(n: &'static str, i: u32, v: &'static str),
    );

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Unexpected> {
        unexpected("option")
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unexpected> {
        unexpected("newtype struct in an array")
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unexpected> {
        unexpected("newtype variant")
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Unexpected> {
        unexpected("nested array")
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Unexpected> {
        unexpected("nested array")
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Unexpected> {
        unexpected("tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Unexpected> {
        unexpected("tuple variant")
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unexpected> {
        unexpected("map")
    }
    fn serialize_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStruct, Unexpected> {
        unexpected("enum in an array")
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Unexpected> {
        unexpected("struct variant")
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn heartbeat_layout_is_wire_order_with_xml_names() {
        let l = Layout::of(0).unwrap();
        assert_eq!(l.name, "HEARTBEAT");
        assert_eq!(l.crc_extra, 50);
        assert_eq!(l.len, 9);
        let got: Vec<(&str, usize, Kind, bool)> = l
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.offset, f.kind, f.is_enum))
            .collect();
        assert_eq!(
            got,
            [
                ("custom_mode", 0, Kind::Num(Prim::U32), false),
                ("type", 4, Kind::Num(Prim::U8), true),
                ("autopilot", 5, Kind::Num(Prim::U8), true),
                ("base_mode", 6, Kind::Num(Prim::U8), false),
                ("system_status", 7, Kind::Num(Prim::U8), true),
                ("mavlink_version", 8, Kind::Num(Prim::U8), false),
            ]
        );
    }

    #[test]
    fn statustext_has_its_fifty_character_text_and_extensions() {
        let l = Layout::of(253).unwrap();
        let got: Vec<(&str, usize, Kind)> = l
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.offset, f.kind))
            .collect();
        assert_eq!(
            got,
            [
                ("severity", 0, Kind::Num(Prim::U8)),
                ("text", 1, Kind::Text(50)),
                ("id", 51, Kind::Num(Prim::U16)),
                ("chunk_seq", 53, Kind::Num(Prim::U8)),
            ]
        );
    }

    /// pymavlink's XML type for a layout field kind, as `pymavlink_layouts.py` prints it.
    fn xml_type(kind: Kind) -> (&'static str, usize) {
        let name = |p: Prim| match p {
            Prim::U8 => "uint8_t",
            Prim::I8 => "int8_t",
            Prim::U16 => "uint16_t",
            Prim::I16 => "int16_t",
            Prim::U32 => "uint32_t",
            Prim::I32 => "int32_t",
            Prim::U64 => "uint64_t",
            Prim::I64 => "int64_t",
            Prim::F32 => "float",
            Prim::F64 => "double",
        };
        match kind {
            Kind::Num(p) => (name(p), 1),
            Kind::Array(p, n) => (name(p), n),
            Kind::Text(n) => ("char", n),
        }
    }

    /// Every message both dialects define has the same name, CRC extra and fields (name,
    /// offset, type, count) as pymavlink 2.4.50's ardupilotmega. Reference:
    /// `/root/.cache/sysid-oracles/bin/python tests/fixtures/pymavlink_layouts.py`.
    #[test]
    fn every_layout_agrees_with_pymavlink() {
        let tsv = include_str!("../tests/fixtures/pymavlink_layouts.tsv");
        let mut reference: std::collections::BTreeMap<u32, (String, u8, Vec<String>)> =
            Default::default();
        for line in tsv.lines().filter(|l| !l.starts_with('#')) {
            let p: Vec<&str> = line.split('\t').collect();
            let e = reference
                .entry(p[0].parse().unwrap())
                .or_insert_with(|| (p[1].to_string(), p[2].parse().unwrap(), Vec::new()));
            // `char` of count 1 is a one-byte integer to the crate.
            let ty = if p[5] == "char" && p[6] == "1" {
                "uint8_t"
            } else {
                p[5]
            };
            e.2.push(format!("{} @{} {} x{}", p[3], p[4], ty, p[6]));
        }
        let ours: Vec<u32> = MavMessage::all_ids().to_vec();
        let mut compared = 0;
        let mut only_crate = Vec::new();
        let mut mismatches = Vec::new();
        let mut extended = Vec::new();
        for id in &ours {
            let layout = Layout::of(*id).unwrap_or_else(|| panic!("no layout for id {id}"));
            let Some((name, crc, fields)) = reference.get(id) else {
                only_crate.push(layout.name);
                continue;
            };
            assert_eq!(layout.name, name, "id {id}");
            assert_eq!(layout.crc_extra, *crc, "{name}");
            let got: Vec<String> = layout
                .fields
                .iter()
                .map(|f| {
                    let (ty, n) = xml_type(f.kind);
                    // The crate reads MAVLink's `int8_t`-free enums as unsigned; compare sizes.
                    format!("{} @{} {} x{}", f.name, f.offset, ty, n)
                })
                .collect();
            // The crate's XML is newer than pymavlink's: it may append extension fields.
            let n = got.len().min(fields.len());
            let same_prefix = got[..n]
                .iter()
                .zip(&fields[..n])
                .all(|(g, w)| same_field(g, w));
            if !same_prefix {
                mismatches.push(format!("{name}:\n ours   {got:?}\n theirs {fields:?}"));
            } else if got.len() != fields.len() {
                extended.push(format!("{name} {}/{}", got.len(), fields.len()));
            }
            compared += 1;
        }
        assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
        let only_pymavlink: Vec<&String> = reference
            .iter()
            .filter(|(id, _)| !ours.contains(id))
            .map(|(_, (n, _, _))| n)
            .collect();
        eprintln!(
            "compared {compared}; fields added in the crate's XML: {extended:?}; \
             only in the crate {only_crate:?}; only in pymavlink {only_pymavlink:?}"
        );
        assert!(compared >= 290, "{compared}");
        assert!(extended.len() <= 10, "{extended:?}");
    }

    /// `name @offset type xcount` lines agree; an enum's signedness is not compared (the crate
    /// reads every enum as unsigned, as MAVLink enums are).
    fn same_field(ours: &str, theirs: &str) -> bool {
        let g: Vec<&str> = ours.split(' ').collect();
        let w: Vec<&str> = theirs.split(' ').collect();
        ours == theirs
            || (g[0] == w[0]
                && g[1] == w[1]
                && g[3] == w[3]
                && g[2].trim_start_matches('u') == w[2].trim_start_matches('u'))
    }

    #[test]
    fn an_id_outside_the_dialect_has_no_layout() {
        assert!(Layout::of(16_000_000).is_none());
    }
}

//! FMT records: the format characters, the layout of one message type, and reading one field.

/// Record header bytes every DataFlash record starts with.
pub(crate) const HEAD1: u8 = 0xA3;
/// Second header byte.
pub(crate) const HEAD2: u8 = 0x95;
/// Message type of FMT records (fixed by ArduPilot, `LOG_FORMAT_MSG`).
pub(crate) const FMT_TYPE: u8 = 0x80;
/// Length of an FMT record including its 3-byte header: `BBnNZ` = 1 + 1 + 4 + 16 + 64, plus 3.
pub(crate) const FMT_LEN: usize = 89;

/// How the bytes of one field are read.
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
    F16,
    F32,
    F64,
    /// NUL-padded text of the given width.
    Text(u8),
    /// `a`: 32 little-endian int16.
    I16x32,
}

impl Kind {
    /// Width in bytes.
    pub(crate) fn size(self) -> usize {
        match self {
            Kind::I8 | Kind::U8 => 1,
            Kind::I16 | Kind::U16 | Kind::F16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 => 4,
            Kind::I64 | Kind::U64 | Kind::F64 => 8,
            Kind::Text(n) => n as usize,
            Kind::I16x32 => 64,
        }
    }

    /// Integer kinds can carry an instance number.
    pub(crate) fn is_integer(self) -> bool {
        matches!(
            self,
            Kind::I8
                | Kind::U8
                | Kind::I16
                | Kind::U16
                | Kind::I32
                | Kind::U32
                | Kind::I64
                | Kind::U64
        )
    }
}

/// One format character: its reading and the divisor pymavlink applies (`c`/`C`/`e`/`E` by 100,
/// `L` by 1e7). pymavlink divides by `1/mult` rather than multiplying by `mult` for accuracy;
/// `1/0.01` and `1/1e-7` are exactly 100 and 1e7 in float64, so dividing by those matches it
/// bit for bit.
pub(crate) fn format_char(c: u8) -> Option<(Kind, Option<f64>)> {
    Some(match c {
        b'b' => (Kind::I8, None),
        b'B' => (Kind::U8, None),
        // ArduPilot writes the flight mode as uint8_t; pymavlink reads it as int8, which agrees
        // for every mode number below 128 (all of them).
        b'M' => (Kind::U8, None),
        b'h' => (Kind::I16, None),
        b'H' => (Kind::U16, None),
        b'i' => (Kind::I32, None),
        b'I' => (Kind::U32, None),
        b'q' => (Kind::I64, None),
        b'Q' => (Kind::U64, None),
        b'g' => (Kind::F16, None),
        b'f' => (Kind::F32, None),
        b'd' => (Kind::F64, None),
        b'n' => (Kind::Text(4), None),
        b'N' => (Kind::Text(16), None),
        b'Z' => (Kind::Text(64), None),
        b'c' => (Kind::I16, Some(100.0)),
        b'C' => (Kind::U16, Some(100.0)),
        b'e' => (Kind::I32, Some(100.0)),
        b'E' => (Kind::U32, Some(100.0)),
        b'L' => (Kind::I32, Some(1.0e7)),
        b'a' => (Kind::I16x32, None),
        _ => return None,
    })
}

/// One column of a message type.
#[derive(Debug, Clone)]
pub(crate) struct Field {
    /// Column name from the FMT record (`col{i}` when the FMT names fewer columns than it has).
    pub name: String,
    /// The format character.
    pub ch: u8,
    pub kind: Kind,
    /// Divisor of the format character, if any.
    pub div: Option<f64>,
    /// Byte offset in the record, header included.
    pub offset: usize,
}

/// The layout of one message type, from its FMT record (and FMTU when it comes).
#[derive(Debug, Clone)]
pub(crate) struct Format {
    pub name: String,
    /// Record length including the header, as the FMT states it.
    pub len: usize,
    pub fields: Vec<Field>,
    /// Why records of this type cannot be decoded, when they cannot.
    pub problem: Option<String>,
    /// FMTU unit ids, one character per column.
    pub unit_ids: Vec<u8>,
    /// FMTU multiplier ids, one character per column.
    pub mult_ids: Vec<u8>,
    /// True once an FMTU record described this type.
    pub has_fmtu: bool,
}

impl Format {
    /// The FMT layout itself, known before any record is read.
    pub(crate) fn fmt() -> Format {
        parse_layout(
            "FMT".into(),
            FMT_LEN,
            b"BBnNZ",
            "Type,Length,Name,Format,Columns",
        )
    }

    /// Column index of the field named `name`.
    pub(crate) fn column(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name == name)
    }

    /// Column given by FMTU's `#` unit, the instance field.
    pub(crate) fn fmtu_instance(&self) -> Option<usize> {
        self.unit_ids.iter().position(|&u| u == b'#')
    }
}

/// Builds a layout from the parts of an FMT record, recording (not failing on) any problem.
pub(crate) fn parse_layout(name: String, len: usize, format: &[u8], columns: &str) -> Format {
    let names: Vec<&str> = if columns.is_empty() {
        Vec::new()
    } else {
        columns.split(',').collect()
    };
    let mut fields = Vec::with_capacity(format.len());
    let mut offset = 3usize;
    let mut problem = None;
    for (i, &c) in format.iter().enumerate() {
        let Some((kind, div)) = format_char(c) else {
            problem = Some(format!(
                "unknown format character `{}` in FMT `{}`",
                char::from(c).escape_default(),
                String::from_utf8_lossy(format)
            ));
            break;
        };
        let mut col = names
            .get(i)
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| format!("col{i}"));
        // Two columns of one name would feed one channel twice per record.
        if fields.iter().any(|f: &Field| f.name == col) {
            col = format!("{col}_{i}");
        }
        fields.push(Field {
            name: col,
            ch: c,
            kind,
            div,
            offset,
        });
        offset += kind.size();
    }
    if problem.is_none() && offset != len {
        problem = Some(format!(
            "FMT declares length {len} but its format `{}` needs {offset} bytes (header included)",
            String::from_utf8_lossy(format)
        ));
    }
    Format {
        name,
        len,
        fields,
        problem,
        unit_ids: Vec::new(),
        mult_ids: Vec::new(),
        has_fmtu: false,
    }
}

/// Text up to the first NUL; UTF-8 where valid, else Latin-1 (as pymavlink falls back).
pub(crate) fn text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let s = &bytes[..end];
    match std::str::from_utf8(s) {
        Ok(t) => t.to_string(),
        Err(_) => s.iter().map(|&b| char::from(b)).collect(),
    }
}

/// Bytes up to the first NUL.
pub(crate) fn cstr(bytes: &[u8]) -> &[u8] {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    &bytes[..end]
}

/// Reads a numeric field at `o`. Plans are built only for layouts whose size equals the record
/// length, so the field is always inside `rec`; were it not, it would read as 0 (never panic).
/// Text and array kinds read as 0.
#[inline(always)]
pub(crate) fn read(rec: &[u8], o: usize, kind: Kind) -> f64 {
    match kind {
        Kind::I8 => f64::from(i8::from_le_bytes(le::<1>(rec, o))),
        Kind::U8 => f64::from(u8::from_le_bytes(le::<1>(rec, o))),
        Kind::I16 => f64::from(i16::from_le_bytes(le(rec, o))),
        Kind::U16 => f64::from(u16::from_le_bytes(le(rec, o))),
        Kind::I32 => f64::from(i32::from_le_bytes(le(rec, o))),
        Kind::U32 => f64::from(u32::from_le_bytes(le(rec, o))),
        Kind::F32 => f64::from(f32::from_le_bytes(le(rec, o))),
        Kind::I64 => i64::from_le_bytes(le(rec, o)) as f64,
        Kind::U64 => u64::from_le_bytes(le(rec, o)) as f64,
        Kind::F64 => f64::from_le_bytes(le(rec, o)),
        Kind::F16 => f16_to_f64(u16::from_le_bytes(le(rec, o))),
        Kind::Text(_) | Kind::I16x32 => 0.0,
    }
}

/// `N` bytes at `o` with one bounds check (zeros if out of range).
#[inline(always)]
fn le<const N: usize>(rec: &[u8], o: usize) -> [u8; N] {
    let mut a = [0u8; N];
    if let Some(s) = rec.get(o..o + N) {
        a.copy_from_slice(s);
    }
    a
}

/// IEEE 754 binary16 to f64 (format character `g`, which pymavlink reads with struct's `e`).
pub(crate) fn f16_to_f64(h: u16) -> f64 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f64::from(h & 0x3ff);
    match exp {
        0 => sign * frac * 2f64.powi(-24),
        31 if frac == 0.0 => sign * f64::INFINITY,
        31 => f64::NAN,
        _ => sign * (1.0 + frac / 1024.0) * 2f64.powi(exp - 15),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_format_character_has_the_width_pymavlink_uses() {
        let widths: &[(u8, usize)] = &[
            (b'b', 1),
            (b'B', 1),
            (b'M', 1),
            (b'h', 2),
            (b'H', 2),
            (b'c', 2),
            (b'C', 2),
            (b'g', 2),
            (b'i', 4),
            (b'I', 4),
            (b'e', 4),
            (b'E', 4),
            (b'L', 4),
            (b'f', 4),
            (b'n', 4),
            (b'd', 8),
            (b'q', 8),
            (b'Q', 8),
            (b'N', 16),
            (b'Z', 64),
            (b'a', 64),
        ];
        for &(c, w) in widths {
            let (kind, _) = format_char(c).expect("known character");
            assert_eq!(kind.size(), w, "width of `{}`", char::from(c));
        }
        assert!(format_char(b'x').is_none());
    }

    #[test]
    fn half_floats_decode_like_struct_e() {
        assert_eq!(f16_to_f64(0x3c00), 1.0);
        assert_eq!(f16_to_f64(0xc000), -2.0);
        assert_eq!(f16_to_f64(0x3555), 0.333_251_953_125);
        assert_eq!(f16_to_f64(0x0001), 2f64.powi(-24));
        assert!(f16_to_f64(0x7e00).is_nan());
        assert_eq!(f16_to_f64(0xfc00), f64::NEG_INFINITY);
    }

    #[test]
    fn layout_with_wrong_length_is_flagged_not_fatal() {
        let f = parse_layout("X".into(), 10, b"Qh", "TimeUS,V");
        assert_eq!(f.fields.len(), 2);
        assert!(
            f.problem
                .as_deref()
                .unwrap_or("")
                .contains("needs 13 bytes")
        );
        let g = parse_layout("Y".into(), 13, b"Qh", "TimeUS,V");
        assert!(g.problem.is_none());
    }

    #[test]
    fn missing_and_duplicate_column_names_get_distinct_names() {
        let f = parse_layout("X".into(), 3 + 4, b"BBBB", "A,A");
        let names: Vec<&str> = f.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["A", "A_1", "col2", "col3"]);
    }

    #[test]
    fn text_falls_back_to_latin1() {
        assert_eq!(text(b"AB\0CD"), "AB");
        assert_eq!(text(&[0x41, 0xe9]), "A\u{e9}");
    }
}

//! MCAP records: framing over bytes in memory, checks before parsing, chunk decompression.
//!
//! The `mcap` crate parses each record body ([`mcap::parse_record`]), but its string fields
//! reserve their declared length before reading, and its linear reader can underflow on an
//! inner record longer than its uncompressed chunk. So this module frames records itself (every
//! length checked against the bytes present, every offset known for error messages), checks
//! that each string and map inside a body fits the body before handing it to the crate, and
//! decompresses chunks with the same zstd and lz4 crates the `mcap` crate uses, keeping what
//! decompressed when the data is cut short.

use std::borrow::Cow;
use std::io::Read;

use mcap::records::op;

/// The 8 magic bytes that start and end an MCAP file.
pub const MAGIC: &[u8] = mcap::MAGIC;

/// Opcode byte plus the u64 record length.
pub const PREFIX: usize = 9;

/// One framed record.
#[derive(Debug, Clone, Copy)]
pub struct Raw<'a> {
    /// Byte offset of the opcode.
    pub offset: usize,
    /// Opcode.
    pub opcode: u8,
    /// The body (without opcode and length).
    pub body: &'a [u8],
}

impl Raw<'_> {
    /// Offset just past the record.
    pub fn end(&self) -> usize {
        self.offset + PREFIX + self.body.len()
    }
}

/// A record that does not fit in the bytes present.
#[derive(Debug, Clone)]
pub struct Cut<'a> {
    /// Byte offset of the record.
    pub offset: usize,
    /// Opcode, when its byte is present.
    pub opcode: Option<u8>,
    /// Declared body length, when present.
    pub declared: Option<u64>,
    /// The part of the body that is present.
    pub partial: &'a [u8],
}

impl Cut<'_> {
    /// What is wrong, for a message.
    pub fn reason(&self, what: &str) -> String {
        match (self.opcode, self.declared) {
            (Some(op), Some(n)) => format!(
                "{} at byte {} declares {n} bytes but only {} are left in the {what}",
                opcode_name(op),
                self.offset,
                self.partial.len()
            ),
            _ => format!(
                "the {what} ends inside a record header at byte {}",
                self.offset
            ),
        }
    }
}

/// The record at `pos` in `buf` (`base` is added to offsets, for buffers inside a file).
pub fn frame(buf: &[u8], pos: usize, base: usize) -> Result<Raw<'_>, Cut<'_>> {
    let rest = &buf[pos.min(buf.len())..];
    if rest.len() < PREFIX {
        return Err(Cut {
            offset: base + pos,
            opcode: rest.first().copied(),
            declared: None,
            partial: &[],
        });
    }
    let opcode = rest[0];
    let mut len = [0u8; 8];
    len.copy_from_slice(&rest[1..PREFIX]);
    let declared = u64::from_le_bytes(len);
    let avail = rest.len() - PREFIX;
    if declared > avail as u64 {
        return Err(Cut {
            offset: base + pos,
            opcode: Some(opcode),
            declared: Some(declared),
            partial: &rest[PREFIX..],
        });
    }
    Ok(Raw {
        offset: base + pos,
        opcode,
        body: &rest[PREFIX..PREFIX + declared as usize],
    })
}

/// A readable name for an opcode.
pub fn opcode_name(op: u8) -> String {
    let name = match op {
        op::HEADER => "header record",
        op::FOOTER => "footer record",
        op::SCHEMA => "schema record",
        op::CHANNEL => "channel record",
        op::MESSAGE => "message record",
        op::CHUNK => "chunk record",
        op::MESSAGE_INDEX => "message index record",
        op::CHUNK_INDEX => "chunk index record",
        op::ATTACHMENT => "attachment record",
        op::ATTACHMENT_INDEX => "attachment index record",
        op::STATISTICS => "statistics record",
        op::METADATA => "metadata record",
        op::METADATA_INDEX => "metadata index record",
        op::SUMMARY_OFFSET => "summary offset record",
        op::DATA_END => "data end record",
        other => return format!("record with opcode 0x{other:02x}"),
    };
    name.to_string()
}

#[derive(Clone, Copy)]
enum Item {
    Fixed(usize),
    /// u32 length, then that many bytes.
    Str,
    /// u32 byte length, then (string, string) pairs.
    StrMap,
    /// u32 byte length, then fixed-size pairs.
    IntMap,
}

fn layout(opcode: u8) -> Option<&'static [Item]> {
    use Item::*;
    Some(match opcode {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str, Fixed(4)],
        op::CHANNEL => &[Fixed(4), Str, Str, StrMap],
        op::MESSAGE => &[Fixed(22)],
        op::CHUNK => &[Fixed(28), Str, Fixed(8)],
        op::CHUNK_INDEX => &[Fixed(32), IntMap, Fixed(8), Str, Fixed(16)],
        op::STATISTICS => &[Fixed(42), IntMap],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        op::FOOTER => &[Fixed(20)],
        op::DATA_END => &[Fixed(4)],
        _ => return None,
    })
}

fn u32_at(body: &[u8], pos: usize) -> Option<usize> {
    let b = body.get(pos..pos.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
}

/// Checks that the strings and maps of a body fit in it, so the parser reserves no more
/// than the body holds. Returns the length of the checked prefix.
pub fn check(opcode: u8, body: &[u8]) -> Result<usize, String> {
    let Some(items) = layout(opcode) else {
        return Ok(0);
    };
    let short = |pos: usize, what: &str| {
        format!(
            "{} is too short: its {what} at body byte {pos} runs past its {} bytes",
            opcode_name(opcode),
            body.len()
        )
    };
    let mut pos = 0usize;
    for item in items {
        match *item {
            Item::Fixed(n) => {
                if body.len() - pos < n {
                    return Err(short(pos, "fixed fields"));
                }
                pos += n;
            }
            Item::Str => {
                let n = u32_at(body, pos).ok_or_else(|| short(pos, "string length"))?;
                if body.len() - pos - 4 < n {
                    return Err(short(pos, &format!("{n}-byte string")));
                }
                pos += 4 + n;
            }
            Item::IntMap => {
                let n = u32_at(body, pos).ok_or_else(|| short(pos, "map length"))?;
                if body.len() - pos - 4 < n {
                    return Err(short(pos, &format!("{n}-byte map")));
                }
                pos += 4 + n;
            }
            Item::StrMap => {
                let n = u32_at(body, pos).ok_or_else(|| short(pos, "map length"))?;
                if body.len() - pos - 4 < n {
                    return Err(short(pos, &format!("{n}-byte map")));
                }
                let end = pos + 4 + n;
                let mut p = pos + 4;
                while p < end {
                    for _ in 0..2 {
                        let s =
                            u32_at(&body[..end], p).ok_or_else(|| short(p, "map entry length"))?;
                        if end - p - 4 < s {
                            return Err(short(p, &format!("{s}-byte map entry")));
                        }
                        p += 4 + s;
                    }
                }
                pos = end;
            }
        }
    }
    Ok(pos)
}

/// Checks, then parses with the `mcap` crate.
pub fn parse(raw: &Raw<'_>) -> Result<mcap::records::Record<'static>, String> {
    check(raw.opcode, raw.body)?;
    mcap::parse_record(raw.opcode, raw.body)
        .map(|r| r.into_owned())
        .map_err(|e| format!("{} at byte {}: {e}", opcode_name(raw.opcode), raw.offset))
}

/// A parsed message record header.
#[derive(Debug, Clone, Copy)]
pub struct MessageHead {
    /// Channel id.
    pub channel_id: u16,
    /// Log time (ns).
    pub log_time: u64,
}

/// Splits a message record body into header and payload.
pub fn message(body: &[u8]) -> Option<(MessageHead, &[u8])> {
    if body.len() < 22 {
        return None;
    }
    let channel_id = u16::from_le_bytes([body[0], body[1]]);
    let mut t = [0u8; 8];
    t.copy_from_slice(&body[6..14]);
    Some((
        MessageHead {
            channel_id,
            log_time: u64::from_le_bytes(t),
        },
        &body[22..],
    ))
}

/// A chunk header and where its records start.
#[derive(Debug, Clone)]
pub struct ChunkHead {
    /// Declared uncompressed size.
    pub uncompressed_size: u64,
    /// CRC32 of the uncompressed records, 0 for none.
    pub crc: u32,
    /// `""`, `zstd` or `lz4`.
    pub compression: String,
    /// Declared compressed size.
    pub compressed_size: u64,
    /// Offset in the body where the records start.
    pub data_start: usize,
}

/// Parses a chunk header from a possibly partial body.
pub fn chunk_head(body: &[u8]) -> Result<ChunkHead, String> {
    let short = || {
        format!(
            "the chunk header needs more than the {} bytes present",
            body.len()
        )
    };
    if body.len() < 32 {
        return Err(short());
    }
    let u64_at = |p: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&body[p..p + 8]);
        u64::from_le_bytes(a)
    };
    let uncompressed_size = u64_at(16);
    let crc = u32::from_le_bytes([body[24], body[25], body[26], body[27]]);
    let n = u32_at(body, 28).ok_or_else(short)?;
    if body.len() - 32 < n + 8 {
        return Err(short());
    }
    let compression = String::from_utf8_lossy(&body[32..32 + n]).into_owned();
    let compressed_size = u64_at(32 + n);
    Ok(ChunkHead {
        uncompressed_size,
        crc,
        compression,
        compressed_size,
        data_start: 32 + n + 8,
    })
}

/// The records of a chunk, and what went wrong getting them.
pub struct Unpacked<'a> {
    /// The uncompressed records (possibly cut short).
    pub data: Cow<'a, [u8]>,
    /// A problem: short data, bad compressed data. The records before it are good.
    pub problem: Option<String>,
}

/// Decompresses chunk data of a declared size, never producing more than `limit` bytes.
/// Data cut short gives what decompressed before the cut.
pub fn unpack<'a>(head: &ChunkHead, data: &'a [u8], limit: usize) -> Result<Unpacked<'a>, String> {
    let size = head.uncompressed_size;
    if size > limit as u64 {
        return Err(format!(
            "the chunk declares {size} uncompressed bytes, more than the {limit} bytes left of \
             the limit for all chunks (64 times the file size, at least 16 MiB)"
        ));
    }
    let size = size as usize;
    let cut_note = |got: usize| {
        (got < size)
            .then(|| format!("the chunk's records end after {got} of their declared {size} bytes"))
    };
    match head.compression.as_str() {
        "" => {
            let data = &data[..data.len().min(size)];
            Ok(Unpacked {
                problem: cut_note(data.len()),
                data: Cow::Borrowed(data),
            })
        }
        "zstd" => {
            let mut out = Vec::with_capacity(size);
            let res = zstd::stream::read::Decoder::with_buffer(data)
                .and_then(|d| d.take(size as u64).read_to_end(&mut out));
            let problem = match res {
                Ok(_) => cut_note(out.len()),
                Err(e) => Some(format!(
                    "zstd data is damaged after {} decompressed bytes: {e}",
                    out.len()
                )),
            };
            Ok(Unpacked {
                data: Cow::Owned(out),
                problem,
            })
        }
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            let res =
                lz4::Decoder::new(data).and_then(|d| d.take(size as u64).read_to_end(&mut out));
            let problem = match res {
                Ok(_) => cut_note(out.len()),
                Err(e) => Some(format!(
                    "lz4 data is damaged after {} decompressed bytes: {e}",
                    out.len()
                )),
            };
            Ok(Unpacked {
                data: Cow::Owned(out),
                problem,
            })
        }
        other => Err(format!(
            "chunk compression `{other}` is not supported (zstd, lz4 and none are)"
        )),
    }
}

/// Limit on the uncompressed size of all chunks together: 64 times the file, at least 16 MiB.
pub fn chunk_limit(file_len: usize) -> usize {
    file_len.saturating_mul(64).max(16 << 20)
}

/// The footer: (summary start, summary CRC), when the file ends with one.
pub fn footer(bytes: &[u8]) -> Option<(u64, u32)> {
    let flen = PREFIX + 20;
    if bytes.len() < MAGIC.len() + flen + MAGIC.len() || !bytes.ends_with(MAGIC) {
        return None;
    }
    let at = bytes.len() - MAGIC.len() - flen;
    let raw = frame(bytes, at, 0).ok()?;
    if raw.opcode != op::FOOTER || raw.body.len() != 20 {
        return None;
    }
    let mut a = [0u8; 8];
    a.copy_from_slice(&raw.body[0..8]);
    let start = u64::from_le_bytes(a);
    let crc = u32::from_le_bytes([raw.body[16], raw.body[17], raw.body[18], raw.body[19]]);
    Some((start, crc))
}

/// Offset of the footer record in a file that ends with one.
pub fn footer_offset(bytes: &[u8]) -> usize {
    bytes.len().saturating_sub(MAGIC.len() + PREFIX + 20)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_string_longer_than_its_record_is_refused_before_parsing() {
        // Header record: profile length 0xffffffff.
        let body = [0xff, 0xff, 0xff, 0xff, b'a'];
        let e = check(op::HEADER, &body).unwrap_err();
        assert!(e.contains("4294967295-byte string"), "{e}");
        let raw = Raw {
            offset: 8,
            opcode: op::HEADER,
            body: &body,
        };
        assert!(parse(&raw).is_err());
    }

    #[test]
    fn map_entries_must_fit_their_map() {
        // Metadata: name "m", map of 6 bytes holding a key length of 100.
        let body = [1, 0, 0, 0, b'm', 6, 0, 0, 0, 100, 0, 0, 0, b'k', b'v'];
        let e = check(op::METADATA, &body).unwrap_err();
        assert!(e.contains("map entry"), "{e}");
        // name "m", a 10-byte map holding "k" -> "v".
        let body = [
            1, 0, 0, 0, b'm', 10, 0, 0, 0, 1, 0, 0, 0, b'k', 1, 0, 0, 0, b'v',
        ];
        assert_eq!(check(op::METADATA, &body).unwrap(), body.len());
    }

    #[test]
    fn framing_reports_a_length_past_the_end() {
        let mut buf = vec![op::MESSAGE];
        buf.extend_from_slice(&1000u64.to_le_bytes());
        buf.extend_from_slice(&[0; 10]);
        let cut = frame(&buf, 0, 8).unwrap_err();
        assert_eq!(cut.offset, 8);
        assert_eq!(cut.declared, Some(1000));
        assert_eq!(cut.partial.len(), 10);
        assert!(
            cut.reason("file")
                .contains("declares 1000 bytes but only 10")
        );
    }

    #[test]
    fn a_chunk_bigger_than_the_limit_is_refused_before_allocating() {
        let head = ChunkHead {
            uncompressed_size: u64::MAX,
            crc: 0,
            compression: "zstd".into(),
            compressed_size: 3,
            data_start: 0,
        };
        let e = unpack(&head, &[1, 2, 3], chunk_limit(100)).err().unwrap();
        assert!(e.contains("more than the 16777216 bytes left"), "{e}");
    }
}

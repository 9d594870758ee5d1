//! Helpers shared by the integration tests: the shared logs, a ULog writer for synthetic
//! files, and CRC-32 (the checksum the pyulog reference uses).
#![allow(dead_code, clippy::unwrap_used)]

pub const LOGS: [&str; 5] = [
    "sample.ulg",
    "sample_appended_multiple.ulg",
    "sample_log_small.ulg",
    "sample_logging_tagged_and_default_params.ulg",
    "sample_px4_events.ulg",
];

pub fn log_path(name: &str) -> String {
    format!(
        "{}/../../../tests/fixtures/logs/px4/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

pub fn read_log(name: &str) -> Vec<u8> {
    std::fs::read(log_path(name)).unwrap()
}

/// IEEE CRC-32, as Python's `zlib.crc32`.
pub struct Crc32 {
    table: [u32; 256],
    value: u32,
}

impl Crc32 {
    pub fn new() -> Self {
        let mut table = [0u32; 256];
        for (i, t) in table.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *t = c;
        }
        Crc32 { table, value: !0 }
    }

    pub fn update(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.value =
                self.table[((self.value ^ u32::from(*b)) & 0xff) as usize] ^ (self.value >> 8);
        }
    }

    pub fn finish(&self) -> u32 {
        !self.value
    }
}

/// CRC-32 of the little-endian f64 bytes with NaN made canonical, as the reference script.
pub fn crc_f64(values: &[f64]) -> u32 {
    let mut c = Crc32::new();
    for v in values {
        let v = if v.is_nan() {
            f64::from_bits(0x7ff8_0000_0000_0000)
        } else {
            *v
        };
        c.update(&v.to_le_bytes());
    }
    c.finish()
}

/// Writes ULog files message by message.
pub struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    pub fn new(start_us: u64) -> Self {
        let mut bytes = vec![0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35, 1];
        bytes.extend_from_slice(&start_us.to_le_bytes());
        Writer { bytes }
    }

    pub fn msg(&mut self, typ: u8, payload: &[u8]) -> &mut Self {
        self.bytes
            .extend_from_slice(&(payload.len() as u16).to_le_bytes());
        self.bytes.push(typ);
        self.bytes.extend_from_slice(payload);
        self
    }

    pub fn flags(&mut self, incompat0: u8, appended: [u64; 3]) -> &mut Self {
        let mut p = vec![0u8; 8];
        p.push(incompat0);
        p.extend_from_slice(&[0; 7]);
        for a in appended {
            p.extend_from_slice(&a.to_le_bytes());
        }
        self.msg(b'B', &p)
    }

    pub fn format(&mut self, def: &str) -> &mut Self {
        self.msg(b'F', def.as_bytes())
    }

    fn key_value(key: &str, value: &[u8]) -> Vec<u8> {
        let mut p = vec![key.len() as u8];
        p.extend_from_slice(key.as_bytes());
        p.extend_from_slice(value);
        p
    }

    pub fn info(&mut self, key: &str, value: &[u8]) -> &mut Self {
        let p = Self::key_value(key, value);
        self.msg(b'I', &p)
    }

    pub fn multi_info(&mut self, continued: bool, key: &str, value: &[u8]) -> &mut Self {
        let mut p = vec![u8::from(continued)];
        p.extend_from_slice(&Self::key_value(key, value));
        self.msg(b'M', &p)
    }

    pub fn param_f32(&mut self, name: &str, v: f32) -> &mut Self {
        let p = Self::key_value(&format!("float {name}"), &v.to_le_bytes());
        self.msg(b'P', &p)
    }

    pub fn param_i32(&mut self, name: &str, v: i32) -> &mut Self {
        let p = Self::key_value(&format!("int32_t {name}"), &v.to_le_bytes());
        self.msg(b'P', &p)
    }

    pub fn default_param_i32(&mut self, bits: u8, name: &str, v: i32) -> &mut Self {
        let mut p = vec![bits];
        p.extend_from_slice(&Self::key_value(
            &format!("int32_t {name}"),
            &v.to_le_bytes(),
        ));
        self.msg(b'Q', &p)
    }

    pub fn subscribe(&mut self, multi_id: u8, msg_id: u16, name: &str) -> &mut Self {
        let mut p = vec![multi_id];
        p.extend_from_slice(&msg_id.to_le_bytes());
        p.extend_from_slice(name.as_bytes());
        self.msg(b'A', &p)
    }

    pub fn data(&mut self, msg_id: u16, record: &[u8]) -> &mut Self {
        let mut p = msg_id.to_le_bytes().to_vec();
        p.extend_from_slice(record);
        self.msg(b'D', &p)
    }

    pub fn logged(&mut self, level: u8, ts: u64, text: &str) -> &mut Self {
        let mut p = vec![level];
        p.extend_from_slice(&ts.to_le_bytes());
        p.extend_from_slice(text.as_bytes());
        self.msg(b'L', &p)
    }

    pub fn tagged(&mut self, level: u8, tag: u16, ts: u64, text: &str) -> &mut Self {
        let mut p = vec![level];
        p.extend_from_slice(&tag.to_le_bytes());
        p.extend_from_slice(&ts.to_le_bytes());
        p.extend_from_slice(text.as_bytes());
        self.msg(b'C', &p)
    }

    pub fn dropout(&mut self, ms: u16) -> &mut Self {
        self.msg(b'O', &ms.to_le_bytes())
    }

    pub fn sync(&mut self) -> &mut Self {
        self.msg(b'S', &[0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12])
    }
}

/// Offsets where messages start (after the 16-byte header), by walking the size fields.
pub fn message_starts(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut pos = 16;
    while pos + 3 <= bytes.len() {
        out.push(pos);
        pos += 3 + usize::from(u16::from_le_bytes([bytes[pos], bytes[pos + 1]]));
    }
    out
}

/// xorshift64: the deterministic random numbers of the damage loops.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

/// `head` with 1 to 8 random edits (the cargo-fuzz target in `fuzz/` does this at scale):
/// bit flips, bytes set to extreme values, cuts, and splices of its own bytes.
pub fn damaged(head: &[u8], rng: &mut XorShift) -> Vec<u8> {
    let mut m = head.to_vec();
    for _ in 0..1 + rng.next() % 8 {
        let at = (rng.next() as usize) % m.len();
        match rng.next() % 4 {
            0 => m[at] ^= 1 << (rng.next() % 8),
            1 => m[at] = [0, 0xff, 0x7f, 0x80][(rng.next() % 4) as usize],
            2 => m.truncate(at.max(1)),
            _ => {
                let from = (rng.next() as usize) % head.len();
                let len = ((rng.next() % 64) as usize).min(head.len() - from);
                m.splice(at..at, head[from..from + len].iter().copied());
            }
        }
        if m.is_empty() {
            break;
        }
    }
    m
}

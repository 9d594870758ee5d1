//! One tlog record: an 8-byte big-endian timestamp (µs since the Unix epoch) and a MAVLink 1 or
//! 2 frame, checked for structure here and for its CRC against the dialect.

/// Bytes of the timestamp before each frame.
pub(crate) const TS_LEN: usize = 8;
/// MAVLink 1 start byte.
pub(crate) const STX_V1: u8 = 0xFE;
/// MAVLink 2 start byte.
pub(crate) const STX_V2: u8 = 0xFD;
/// 2000-01-01T00:00:00Z in µs: no ground station logged before.
pub(crate) const MIN_TS: u64 = 946_684_800_000_000;
/// 2100-01-01T00:00:00Z in µs.
pub(crate) const MAX_TS: u64 = 4_102_444_800_000_000;
/// Largest record: timestamp, MAVLink 2 header, 255-byte payload, CRC, signature.
pub(crate) const MAX_RECORD: usize = TS_LEN + V2_HEADER + 255 + 2 + SIGNATURE;
/// Smallest record: timestamp, MAVLink 1 header, empty payload, CRC.
pub(crate) const MIN_RECORD: usize = TS_LEN + V1_HEADER + 2;

/// Header bytes from the start byte to the payload.
const V1_HEADER: usize = 6;
const V2_HEADER: usize = 10;
const SIGNATURE: usize = 13;
/// The only MAVLink 2 incompatibility flag defined: the frame is signed.
const IFLAG_SIGNED: u8 = 0x01;

/// A structurally sound record (its CRC not yet checked).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Frame {
    /// µs since the Unix epoch.
    pub(crate) ts: u64,
    pub(crate) v2: bool,
    pub(crate) sysid: u8,
    pub(crate) compid: u8,
    pub(crate) msgid: u32,
    /// Payload position and length within the record.
    pub(crate) payload_at: usize,
    pub(crate) payload_len: usize,
    /// Whole record length, timestamp and signature included.
    pub(crate) total: usize,
}

impl Frame {
    /// True when the CRC over header and payload, seeded with the message's CRC extra byte,
    /// matches the one in `record` (which holds the whole record).
    pub(crate) fn crc_ok(&self, record: &[u8], crc_extra: u8) -> bool {
        let end = self.payload_at + self.payload_len;
        match (record.get(TS_LEN + 1..end), record.get(end..end + 2)) {
            (Some(covered), Some(&[lo, hi])) => {
                crate::crc::frame_crc(covered, crc_extra) == u16::from_le_bytes([lo, hi])
            }
            _ => false,
        }
    }
}

/// Why the bytes at a position are not a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Bad {
    /// The timestamp is outside 2000..2100.
    Timestamp(u64),
    /// The byte after the timestamp is not `FE` or `FD`.
    Magic(u8),
    /// A MAVLink 2 frame with incompatibility flags this decoder does not know.
    Flags(u8),
}

impl std::fmt::Display for Bad {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Bad::Timestamp(t) => write!(
                f,
                "the 8-byte big-endian timestamp reads {t} µs, not a time between 2000 and 2100"
            ),
            Bad::Magic(b) => write!(
                f,
                "the byte after the timestamp is {b:02X}, not a MAVLink start byte (FE for \
                 MAVLink 1, FD for MAVLink 2)"
            ),
            Bad::Flags(b) => write!(
                f,
                "the MAVLink 2 frame has incompatibility flags {b:02X} (only 01, signed, exists)"
            ),
        }
    }
}

/// What the bytes at the start of `w` are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Head {
    Frame(Frame),
    /// So far plausible, but `w` ends before the record does: it needs this many bytes.
    Short(usize),
    Bad(Bad),
}

/// Reads the record structure at the start of `w` (no CRC check).
#[inline]
pub(crate) fn head(w: &[u8]) -> Head {
    if w.len() < TS_LEN {
        return if ts_prefix_plausible(w) {
            Head::Short(MIN_RECORD)
        } else {
            Head::Bad(Bad::Timestamp(prefix_value(w)))
        };
    }
    let mut tsb = [0u8; TS_LEN];
    tsb.copy_from_slice(&w[..TS_LEN]);
    let ts = u64::from_be_bytes(tsb);
    if !(MIN_TS..MAX_TS).contains(&ts) {
        return Head::Bad(Bad::Timestamp(ts));
    }
    let Some(&stx) = w.get(TS_LEN) else {
        return Head::Short(MIN_RECORD);
    };
    let v2 = match stx {
        STX_V1 => false,
        STX_V2 => true,
        other => return Head::Bad(Bad::Magic(other)),
    };
    let header = if v2 { V2_HEADER } else { V1_HEADER };
    let Some(h) = w.get(TS_LEN..TS_LEN + header) else {
        return Head::Short(TS_LEN + header + 2);
    };
    let payload_len = usize::from(h[1]);
    let (sysid, compid, msgid, signed) = if v2 {
        let flags = h[2];
        if flags & !IFLAG_SIGNED != 0 {
            return Head::Bad(Bad::Flags(flags));
        }
        let msgid = u32::from_le_bytes([h[7], h[8], h[9], 0]);
        (h[5], h[6], msgid, flags & IFLAG_SIGNED != 0)
    } else {
        (h[3], h[4], u32::from(h[5]), false)
    };
    let payload_at = TS_LEN + header;
    let total = payload_at + payload_len + 2 + if signed { SIGNATURE } else { 0 };
    if w.len() < total {
        return Head::Short(total);
    }
    Head::Frame(Frame {
        ts,
        v2,
        sysid,
        compid,
        msgid,
        payload_at,
        payload_len,
        total,
    })
}

/// The leading bytes of a timestamp could still become a plausible one.
fn ts_prefix_plausible(w: &[u8]) -> bool {
    let k = w.len().min(TS_LEN);
    if k == 0 {
        return true;
    }
    let shift = 8 * (TS_LEN - k) as u32;
    let v = prefix_value(w);
    (MIN_TS >> shift..=(MAX_TS - 1) >> shift).contains(&v)
}

fn prefix_value(w: &[u8]) -> u64 {
    w.iter()
        .take(TS_LEN)
        .fold(0u64, |acc, &b| (acc << 8) | u64::from(b))
}

/// The record at the start of `w` when it is one of a known message whose CRC matches
/// (`true`), or of an unknown id (`false`: no CRC to check). Sniffing uses it.
pub(crate) fn check(w: &[u8]) -> Option<(Frame, bool)> {
    let Head::Frame(f) = head(w) else {
        return None;
    };
    match crate::decode::crc_extra(f.msgid) {
        Some(extra) => f.crc_ok(w, extra).then_some((f, true)),
        None => Some((f, false)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_sizes_follow_the_mavlink_frame_formats() {
        assert_eq!(MIN_RECORD, 16);
        assert_eq!(MAX_RECORD, 288);
    }

    #[test]
    fn a_timestamp_prefix_is_plausible_only_when_it_can_reach_the_range() {
        assert!(ts_prefix_plausible(&[]));
        assert!(ts_prefix_plausible(&[0x00, 0x05]));
        assert!(!ts_prefix_plausible(&[0x01]));
        assert!(!ts_prefix_plausible(b"ULog"));
        assert!(!ts_prefix_plausible(&[0x00, 0x00, 0x00]));
    }

    #[test]
    fn unknown_incompatibility_flags_are_not_a_frame() {
        let mut r = (1_700_000_000_000_000u64).to_be_bytes().to_vec();
        r.extend([STX_V2, 0, 0x02, 0, 0, 1, 1, 0, 0, 0, 0, 0]);
        assert_eq!(head(&r), Head::Bad(Bad::Flags(0x02)));
    }
}

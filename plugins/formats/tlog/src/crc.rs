//! The MAVLink frame checksum (CRC-16/MCRF4XX, "X.25" in the MAVLink docs), slicing by 8.
//!
//! `mavlink::calculate_crc` computes the same value (a test checks every length up to a whole
//! frame) but through the generic `crc-any` crate, which took a third of the decode time; this
//! one processes eight bytes per step with independent table look-ups.

/// Reflected polynomial 0x1021.
const POLY: u16 = 0x8408;

const fn tables() -> [[u16; 256]; 8] {
    let mut t = [[0u16; 256]; 8];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u16;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ POLY } else { c >> 1 };
            k += 1;
        }
        t[0][i] = c;
        i += 1;
    }
    let mut s = 1;
    while s < 8 {
        let mut i = 0;
        while i < 256 {
            let prev = t[s - 1][i];
            t[s][i] = (prev >> 8) ^ t[0][(prev & 0xFF) as usize];
            i += 1;
        }
        s += 1;
    }
    t
}

static TABLES: [[u16; 256]; 8] = tables();

/// CRC of `data` followed by the message's CRC extra byte, as MAVLink frames carry it.
#[inline]
pub(crate) fn frame_crc(data: &[u8], crc_extra: u8) -> u16 {
    let t = &TABLES;
    let mut crc: u16 = 0xFFFF;
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        let lo = crc ^ u16::from_le_bytes([c[0], c[1]]);
        crc = t[7][usize::from(lo & 0xFF)]
            ^ t[6][usize::from(lo >> 8)]
            ^ t[5][usize::from(c[2])]
            ^ t[4][usize::from(c[3])]
            ^ t[3][usize::from(c[4])]
            ^ t[2][usize::from(c[5])]
            ^ t[1][usize::from(c[6])]
            ^ t[0][usize::from(c[7])];
    }
    for &b in chunks.remainder().iter().chain(std::iter::once(&crc_extra)) {
        crc = (crc >> 8) ^ t[0][usize::from((crc ^ u16::from(b)) & 0xFF)];
    }
    crc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_mavlink_crate_for_every_frame_length() {
        let data: Vec<u8> = (0..300u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for len in 0..data.len() {
            for extra in [0u8, 50, 39, 255] {
                assert_eq!(
                    frame_crc(&data[..len], extra),
                    mavlink::calculate_crc(&data[..len], extra),
                    "length {len}, extra {extra}"
                );
            }
        }
    }

    #[test]
    fn check_value_of_crc16_mcrf4xx() {
        // The catalogue check value of CRC-16/MCRF4XX over "123456789" is 0x6F91; here the
        // last byte plays the CRC extra.
        assert_eq!(frame_crc(b"12345678", b'9'), 0x6F91);
    }
}

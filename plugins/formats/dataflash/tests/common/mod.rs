//! Builds small DataFlash logs byte by byte for the tests.

#![allow(dead_code)]

/// An FMT record defining `ty` as `name` with format `format` and `columns`.
pub fn fmt(ty: u8, name: &str, format: &str, columns: &str) -> Vec<u8> {
    fmt_with_len(ty, record_len(format), name, format, columns)
}

/// An FMT record that states `len` whatever the format needs.
pub fn fmt_with_len(ty: u8, len: u8, name: &str, format: &str, columns: &str) -> Vec<u8> {
    let mut r = vec![0xA3, 0x95, 0x80, ty, len];
    r.extend(padded(name.as_bytes(), 4));
    r.extend(padded(format.as_bytes(), 16));
    r.extend(padded(columns.as_bytes(), 64));
    assert_eq!(r.len(), 89);
    r
}

/// The record length (header included) a format string needs.
pub fn record_len(format: &str) -> u8 {
    let body: usize = format
        .bytes()
        .map(|c| match c {
            b'b' | b'B' | b'M' => 1,
            b'h' | b'H' | b'c' | b'C' | b'g' => 2,
            b'i' | b'I' | b'e' | b'E' | b'L' | b'f' | b'n' => 4,
            b'd' | b'q' | b'Q' => 8,
            b'N' => 16,
            b'Z' | b'a' => 64,
            other => panic!("no width for {}", char::from(other)),
        })
        .sum();
    u8::try_from(body + 3).unwrap()
}

/// A data record of type `ty` with the given body bytes.
pub fn rec(ty: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![0xA3, 0x95, ty];
    r.extend_from_slice(body);
    r
}

/// `bytes` NUL-padded (or cut) to `n`.
pub fn padded(bytes: &[u8], n: usize) -> Vec<u8> {
    let mut v = bytes.to_vec();
    v.resize(n, 0);
    v
}

/// The FMT record of FMT itself, as ArduPilot writes it first.
pub fn fmt_of_fmt() -> Vec<u8> {
    fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
}

//! A buffered byte source for streaming decoders that keeps a window of the stream in memory.
//!
//! This is `BufReader` with one addition record-oriented decoders (DataFlash, MAVLink tlog)
//! need: a guaranteed contiguous look-ahead of a whole record, which `BufReader::fill_buf` does
//! not promise across its buffer boundary. Memory is the fixed buffer, whatever the file size.
//! Written by hand because no std or well-kept crate type gives that guarantee.

use std::io::{self, Read};

/// Buffer size: large enough that refills are rare, small enough to stay in cache.
pub const CAPACITY: usize = 64 * 1024;

/// A reader with a guaranteed look-ahead window of up to [`CAPACITY`] bytes.
pub struct LookaheadReader<'a> {
    reader: &'a mut dyn Read,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
}

impl<'a> LookaheadReader<'a> {
    /// Wraps `reader`; nothing is read until the first [`LookaheadReader::fill`].
    pub fn new(reader: &'a mut dyn Read) -> Self {
        LookaheadReader {
            reader,
            buf: vec![0; CAPACITY],
            start: 0,
            end: 0,
            base: 0,
            eof: false,
        }
    }

    /// The buffered bytes not yet consumed.
    #[inline(always)]
    pub fn window(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }

    /// File offset of the first unconsumed byte.
    #[inline(always)]
    pub fn offset(&self) -> u64 {
        self.base + self.start as u64
    }

    /// Consumes `n` bytes (at most the window).
    #[inline(always)]
    pub fn consume(&mut self, n: usize) {
        self.start = (self.start + n).min(self.end);
    }

    /// Makes at least `need` bytes available unless the stream ends first; returns whether they
    /// are. A `need` above [`CAPACITY`] is treated as [`CAPACITY`].
    #[inline(always)]
    pub fn fill(&mut self, need: usize) -> io::Result<bool> {
        if self.end - self.start >= need {
            return Ok(true);
        }
        self.refill(need)
    }

    #[inline(never)]
    fn refill(&mut self, need: usize) -> io::Result<bool> {
        let need = need.min(self.buf.len());
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.base += self.start as u64;
            self.end -= self.start;
            self.start = 0;
        }
        while !self.eof && self.end < need {
            match self.reader.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.end += n.min(self.buf.len() - self.end),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        // Fill the rest of the buffer opportunistically so the next records need no read call.
        while !self.eof && self.end < self.buf.len() / 2 {
            match self.reader.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.end += n.min(self.buf.len() - self.end),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(self.end - self.start >= need)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A reader that hands out one byte per call, the worst case for look-ahead.
    struct Trickle<'a>(&'a [u8]);

    impl Read for Trickle<'_> {
        fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
            match (self.0.split_first(), out.first_mut()) {
                (Some((b, rest)), Some(o)) => {
                    *o = *b;
                    self.0 = rest;
                    Ok(1)
                }
                _ => Ok(0),
            }
        }
    }

    #[test]
    fn look_ahead_spans_reads_and_buffer_refills() {
        let data: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
        let mut r = Trickle(&data);
        let mut s = LookaheadReader::new(&mut r);
        let mut pos = 0usize;
        while s.fill(255).unwrap() {
            assert_eq!(s.offset(), pos as u64);
            assert_eq!(&s.window()[..255], &data[pos..pos + 255]);
            s.consume(97);
            pos += 97;
        }
        assert_eq!(s.window(), &data[pos..]);
    }
}

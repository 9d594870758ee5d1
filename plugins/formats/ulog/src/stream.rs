//! The input of the decoder: a forward-only byte window over `dyn Read`, or a slice already in
//! memory.
//!
//! [`Stream`] (a reader):
//! ULog messages are at most 3 + 65535 bytes, so a window of a few times that size always
//! holds one whole message: memory stays constant whatever the file size, and the hot loop
//! slices messages straight out of the window instead of copying each one. The window starts
//! small and grows only as far as the input needs (a tiny file costs a tiny buffer).
//!
//! [`Slice`] (bytes in memory, [`crate::decode_bytes`] and [`sysid_core::Decoder::decode_bytes`]):
//! no window, so messages are read where they lie.

use std::io::{ErrorKind, Read};

/// What the parser needs of its input; both implementations behave the same at every byte.
pub(crate) trait Source {
    /// Byte offset of the next unread byte in the input.
    fn offset(&self) -> u64;
    /// Makes at least `n` bytes (at most the window) available unless the input ends first;
    /// returns how many are available.
    fn fill(&mut self, n: usize) -> std::io::Result<usize>;
    /// The available bytes.
    fn available(&self) -> &[u8];
    /// Marks `n` available bytes as read.
    fn consume(&mut self, n: usize);
    /// Reads up to the absolute offset `target` (nothing if already past it); false when the
    /// input ends before it, having read everything.
    fn skip_to(&mut self, target: u64) -> std::io::Result<bool>;
    /// Reads past the next occurrence of `pattern`; false when there is none, having read
    /// everything.
    fn skip_past(&mut self, pattern: &[u8]) -> std::io::Result<bool>;
}

/// A slice in memory read from its start.
pub(crate) struct Slice<'a> {
    all: &'a [u8],
    pos: usize,
}

impl<'a> Slice<'a> {
    pub(crate) fn new(all: &'a [u8]) -> Self {
        Slice { all, pos: 0 }
    }
}

impl Source for Slice<'_> {
    #[inline]
    fn offset(&self) -> u64 {
        self.pos as u64
    }

    #[inline]
    fn fill(&mut self, _n: usize) -> std::io::Result<usize> {
        Ok(self.all.len() - self.pos)
    }

    #[inline]
    fn available(&self) -> &[u8] {
        &self.all[self.pos..]
    }

    #[inline]
    fn consume(&mut self, n: usize) {
        debug_assert!(self.pos + n <= self.all.len());
        self.pos += n;
    }

    fn skip_to(&mut self, target: u64) -> std::io::Result<bool> {
        match usize::try_from(target) {
            Ok(t) if t <= self.all.len() => {
                self.pos = self.pos.max(t);
                Ok(true)
            }
            _ => {
                self.pos = self.all.len();
                Ok(false)
            }
        }
    }

    fn skip_past(&mut self, pattern: &[u8]) -> std::io::Result<bool> {
        let rest = &self.all[self.pos..];
        match rest.windows(pattern.len()).position(|w| w == pattern) {
            Some(i) => {
                self.pos += i + pattern.len();
                Ok(true)
            }
            None => {
                self.pos = self.all.len();
                Ok(false)
            }
        }
    }
}

/// Largest window: four times the largest possible message, so refills are rare.
const WINDOW: usize = 256 * 1024;
/// First window size.
const START: usize = 8 * 1024;

pub(crate) struct Stream<'a> {
    src: &'a mut dyn Read,
    buf: Vec<u8>,
    /// Start of the unread bytes in `buf`.
    pos: usize,
    /// End of the valid bytes in `buf`.
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
}

impl<'a> Stream<'a> {
    pub(crate) fn new(src: &'a mut dyn Read) -> Self {
        Stream {
            src,
            buf: vec![0; START],
            pos: 0,
            end: 0,
            base: 0,
            eof: false,
        }
    }

    /// The slow half of [`Source::fill`], kept out of line so the per-message check inlines.
    #[cold]
    #[inline(never)]
    fn refill(&mut self, n: usize) -> std::io::Result<usize> {
        if self.pos > 0 {
            self.buf.copy_within(self.pos..self.end, 0);
            self.base += self.pos as u64;
            self.end -= self.pos;
            self.pos = 0;
        }
        if self.buf.len() < WINDOW {
            // Grow at each refill: a large file reaches the full window after three, a small
            // one never needs it.
            let len = (self.buf.len() * 4).max(n).min(WINDOW);
            self.buf.resize(len, 0);
        }
        while self.end < n {
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    break;
                }
                Ok(k) => self.end += k,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(self.end - self.pos)
    }
}

impl Source for Stream<'_> {
    /// File offset of the next unread byte.
    fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// The unread bytes currently in the window (may be fewer than the file has left).
    #[inline]
    fn available(&self) -> &[u8] {
        &self.buf[self.pos..self.end]
    }

    /// Makes at least `n` unread bytes available (`n <= WINDOW`); returns how many are, which
    /// is fewer than `n` only at the end of the input.
    #[inline]
    fn fill(&mut self, n: usize) -> std::io::Result<usize> {
        debug_assert!(n <= WINDOW);
        if self.end - self.pos >= n || self.eof {
            return Ok(self.end - self.pos);
        }
        self.refill(n)
    }

    /// Marks `n` available bytes as read.
    #[inline]
    fn consume(&mut self, n: usize) {
        debug_assert!(self.pos + n <= self.end);
        self.pos += n;
    }

    /// Skips forward to file offset `target` (at or after [`Source::offset`]); returns false
    /// when the input ends first.
    fn skip_to(&mut self, target: u64) -> std::io::Result<bool> {
        while self.offset() < target {
            let want = usize::try_from(target - self.offset())
                .unwrap_or(usize::MAX)
                .min(WINDOW);
            let have = self.fill(want)?;
            if have == 0 {
                return Ok(false);
            }
            self.consume(have.min(want));
        }
        Ok(true)
    }

    /// Advances to just after the next occurrence of `pattern` (at most 64 bytes long);
    /// returns false, with everything consumed, when the input ends without one.
    fn skip_past(&mut self, pattern: &[u8]) -> std::io::Result<bool> {
        loop {
            let have = self.fill(WINDOW)?;
            let window = self.available();
            if let Some(i) = window.windows(pattern.len()).position(|w| w == pattern) {
                self.consume(i + pattern.len());
                return Ok(true);
            }
            if have < WINDOW {
                // `fill(WINDOW)` returned short, so this is the end of the input.
                self.consume(have);
                return Ok(false);
            }
            // Keep a tail that may hold the start of the pattern.
            self.consume(have - (pattern.len() - 1));
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A reader that hands out at most 7 bytes per call, to exercise refills.
    struct Dribble<'a>(&'a [u8]);
    impl Read for Dribble<'_> {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            let n = self.0.len().min(out.len()).min(7);
            out[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    #[test]
    fn fill_gathers_bytes_across_short_reads() {
        let data: Vec<u8> = (0..100u8).collect();
        let mut r = Dribble(&data);
        let mut s = Stream::new(&mut r);
        assert!(s.fill(50).unwrap() >= 50);
        s.consume(40);
        assert_eq!(s.offset(), 40);
        assert!(s.fill(60).unwrap() >= 60);
        assert_eq!(s.available()[0], 40);
        assert_eq!(s.fill(100).unwrap(), 60);
    }

    #[test]
    fn skip_past_finds_a_pattern_split_across_windows() {
        let mut data = vec![0u8; WINDOW + 3];
        data.extend_from_slice(b"SYNCBYTE");
        data.push(42);
        let mut r = &data[..];
        let mut s = Stream::new(&mut r);
        assert!(s.skip_past(b"SYNCBYTE").unwrap());
        assert_eq!(s.offset(), WINDOW as u64 + 11);
        assert_eq!(s.fill(1).unwrap(), 1);
        assert_eq!(s.available()[0], 42);
        assert!(!s.skip_past(b"SYNCBYTE").unwrap());
    }

    #[test]
    fn skip_to_stops_at_the_end_of_the_input() {
        let data = vec![1u8; 1000];
        let mut r = &data[..];
        let mut s = Stream::new(&mut r);
        assert!(s.skip_to(600).unwrap());
        assert_eq!(s.offset(), 600);
        assert!(!s.skip_to(5000).unwrap());
    }
}

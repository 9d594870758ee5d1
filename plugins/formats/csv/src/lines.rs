//! Bounded line reading: one line at a time from a buffer refilled from the reader, never more
//! than [`MAX_LINE_BYTES`] per line held, with the 1-based line number and byte offset of each
//! line.
//!
//! Lines come out as bytes ([`RawLine`]) so that the data rows' fast path can parse numbers
//! without validating UTF-8 first (a row it accepts is ASCII); [`RawLine::text`] validates,
//! for the header and every row the fast path passes on.

use std::io::Read;

use sysid_core::Result;

use crate::{MAX_LINE_BYTES, fail};

/// Bytes read from the underlying reader at a time: large enough that `read` calls and the
/// buffer compaction between them cost little per line.
const READ_BYTES: usize = 1 << 18;

/// One physical line without its terminator (`\n` or `\r\n`).
pub(crate) struct Line<'b> {
    /// 1-based line number, counting comment and blank lines.
    pub no: usize,
    /// Byte offset of the line's first byte in the file.
    pub offset: u64,
    /// The line's text.
    pub text: &'b str,
}

/// One physical line as bytes (terminator and, on line 1, a UTF-8 byte order mark removed),
/// not yet checked to be UTF-8.
pub(crate) struct RawLine<'b> {
    /// 1-based line number, counting comment and blank lines.
    pub no: usize,
    /// Byte offset of the line's first byte in the file.
    pub offset: u64,
    /// The line's bytes.
    pub bytes: &'b [u8],
}

impl<'b> RawLine<'b> {
    /// The line as text; an error naming the line when it is not UTF-8.
    pub(crate) fn text(&self) -> Result<Line<'b>> {
        let text = std::str::from_utf8(self.bytes).map_err(|_| {
            fail(
                Some(self.offset),
                format!(
                    "line {} is not UTF-8 text; this is not a CSV file, or it must be saved as UTF-8",
                    self.no
                ),
            )
        })?;
        Ok(Line {
            no: self.no,
            offset: self.offset,
            text,
        })
    }
}

pub(crate) struct LineReader<'r> {
    inner: &'r mut dyn Read,
    /// Bytes read and not yet returned are `buf[start..end]`.
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    next_offset: u64,
    line_no: usize,
}

impl<'r> LineReader<'r> {
    pub(crate) fn new(reader: &'r mut dyn Read) -> Self {
        LineReader {
            inner: reader,
            buf: Vec::new(),
            start: 0,
            end: 0,
            eof: false,
            next_offset: 0,
            line_no: 0,
        }
    }

    /// Bytes consumed so far, which is the file size once `next_line` returned `None`.
    pub(crate) fn bytes_read(&self) -> u64 {
        self.next_offset
    }

    /// The bytes read and not yet returned as lines, for a caller that takes whole lines
    /// straight from the buffer (then [`LineReader::consume`]) instead of one
    /// [`LineReader::next_raw`] call per line.
    pub(crate) fn pending(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }

    /// The number of the last line returned or consumed (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line_no
    }

    /// Marks the first `bytes` pending bytes, `lines` whole lines each with its `\n`, as read.
    /// Taking lines this way is for lines after the first (whose byte order mark
    /// [`LineReader::next_raw`] removes), each at most [`MAX_LINE_BYTES`] before its `\n`.
    pub(crate) fn consume(&mut self, bytes: usize, lines: usize) {
        debug_assert!(self.line_no > 0 && bytes <= self.end - self.start);
        self.start += bytes;
        self.next_offset += bytes as u64;
        self.line_no += lines;
    }

    /// The next line as text, `None` at the end of the file.
    pub(crate) fn next_line(&mut self) -> Result<Option<Line<'_>>> {
        match self.next_raw()? {
            Some(raw) => raw.text().map(Some),
            None => Ok(None),
        }
    }

    /// The next line as bytes, `None` at the end of the file.
    pub(crate) fn next_raw(&mut self) -> Result<Option<RawLine<'_>>> {
        // `(content length, bytes consumed)` of the next line once it is whole in the buffer.
        let (len, consumed) = loop {
            let pending = &self.buf[self.start..self.end];
            let newline = memchr::memchr(b'\n', pending);
            if let Some(i) = newline
                && i <= MAX_LINE_BYTES
            {
                break (i, i + 1);
            }
            if newline.is_some() || pending.len() > MAX_LINE_BYTES {
                // Bounded: a file without newlines cannot exhaust memory.
                return Err(fail(
                    Some(self.next_offset),
                    format!(
                        "line {} is longer than {} bytes, the longest line a CSV file may have \
                         (is this a binary file?)",
                        self.line_no + 1,
                        MAX_LINE_BYTES
                    ),
                ));
            }
            if self.eof {
                if pending.is_empty() {
                    return Ok(None);
                }
                break (pending.len(), pending.len());
            }
            self.fill()?;
        };
        self.line_no += 1;
        let offset = self.next_offset;
        self.next_offset += consumed as u64;
        let mut bytes = &self.buf[self.start..self.start + len];
        self.start += consumed;
        if let Some((b'\r', rest)) = bytes.split_last() {
            bytes = rest;
        }
        if self.line_no == 1 {
            bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        }
        Ok(Some(RawLine {
            no: self.line_no,
            offset,
            bytes,
        }))
    }

    /// Reads more bytes after the pending ones, moving them to the front of the buffer and
    /// growing it when a line is longer than the buffer (up to one line of
    /// [`MAX_LINE_BYTES`] plus one read).
    fn fill(&mut self) -> Result<()> {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.buf.len() - self.end < READ_BYTES {
            self.buf.resize(self.end + READ_BYTES, 0);
        }
        loop {
            match self.inner.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(());
                }
                Ok(n) => {
                    self.end += n;
                    return Ok(());
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
}

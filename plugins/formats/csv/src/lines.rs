//! Bounded line reading: one line at a time from a `BufReader`, never more than
//! [`MAX_LINE_BYTES`] held, with the 1-based line number and byte offset of each line.

use std::io::{BufRead, BufReader, Read};

use sysid_core::Result;

use crate::{MAX_LINE_BYTES, fail};

/// One physical line without its terminator (`\n` or `\r\n`).
pub(crate) struct Line<'b> {
    /// 1-based line number, counting comment and blank lines.
    pub no: usize,
    /// Byte offset of the line's first byte in the file.
    pub offset: u64,
    /// The line's text.
    pub text: &'b str,
}

pub(crate) struct LineReader<'r> {
    inner: BufReader<&'r mut dyn Read>,
    buf: Vec<u8>,
    next_offset: u64,
    line_no: usize,
}

impl<'r> LineReader<'r> {
    pub(crate) fn new(reader: &'r mut dyn Read) -> Self {
        LineReader {
            // 64 KiB amortises the per-read cost of the underlying reader (files, sockets).
            inner: BufReader::with_capacity(1 << 16, reader),
            buf: Vec::new(),
            next_offset: 0,
            line_no: 0,
        }
    }

    /// Bytes consumed so far, which is the file size once `next_line` returned `None`.
    pub(crate) fn bytes_read(&self) -> u64 {
        self.next_offset
    }

    /// The next line, `None` at the end of the file.
    pub(crate) fn next_line(&mut self) -> Result<Option<Line<'_>>> {
        self.buf.clear();
        // `take` bounds what one line may hold, so a file without newlines cannot exhaust memory.
        let n = self
            .inner
            .by_ref()
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut self.buf)?;
        if n == 0 {
            return Ok(None);
        }
        self.line_no += 1;
        let offset = self.next_offset;
        self.next_offset += n as u64;
        let mut bytes = self.buf.as_slice();
        match bytes.split_last() {
            Some((b'\n', rest)) => bytes = rest,
            _ if bytes.len() > MAX_LINE_BYTES => {
                return Err(fail(
                    Some(offset),
                    format!(
                        "line {} is longer than {} bytes, the longest line a CSV file may have \
                         (is this a binary file?)",
                        self.line_no, MAX_LINE_BYTES
                    ),
                ));
            }
            _ => {}
        }
        if let Some((b'\r', rest)) = bytes.split_last() {
            bytes = rest;
        }
        if self.line_no == 1 {
            bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        }
        let text = std::str::from_utf8(bytes).map_err(|_| {
            fail(
                Some(offset),
                format!(
                    "line {} is not UTF-8 text; this is not a CSV file, or it must be saved as UTF-8",
                    self.line_no
                ),
            )
        })?;
        Ok(Some(Line {
            no: self.line_no,
            offset,
            text,
        }))
    }
}

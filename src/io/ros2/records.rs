//! The top-level records of an MCAP file, read one at a time from a stream.
//!
//! A bag is read record by record ([`TopRecords`]), never whole: memory is the largest
//! record (a chunk, bounded by `io.max_input_bytes`) plus the messages kept, not the
//! file. Each record is its opcode, its length (`u64`, little-endian) and that many
//! bytes; the data section ends at the data-end or footer record. What the reader
//! needs to tell damage from a cut file it learns before the first record: the file's
//! length and whether it ends whole (its footer and the end magic), both read from the
//! file's end when it can seek (a file); a pipe or a gzipped bag has neither.
//!
//! - A record whose length runs past the end of a file that ends whole is damage: an
//!   error naming the record's offset, the length it claims and the file's length.
//! - Else a record running past the end (or the stream ending inside a record) is the
//!   cut: [`Top::Cut`] with the bytes from the record's opcode to the end.
//! - A record longer than `io.max_input_bytes` is an [`Error::Limit`] naming it; its
//!   buffer is never made.

use std::io::Read;
use std::path::Path;

use super::{MAGIC, bag_error};
use crate::error::{Error, Result};

/// One step of [`TopRecords`].
pub(super) enum Top {
    /// A whole record: its offset, opcode, and its bytes (opcode and length included).
    Record(u64, u8, Vec<u8>),
    /// The file is cut short in the record at this offset: the bytes from its opcode to
    /// the end.
    Cut(u64, Vec<u8>),
}

/// The top-level records of an MCAP stream, in file order (see the module docs).
pub(super) struct TopRecords<'a, R: Read> {
    reader: R,
    path: &'a Path,
    /// Offset of the next record.
    pos: u64,
    /// The file's length, when known.
    len: Option<u64>,
    /// The file ends with its footer and the end magic (only known with `len`).
    whole: bool,
    /// `io.max_input_bytes`.
    max_bytes: u64,
    done: bool,
}

/// Bytes of a footer record (opcode, length, 20 bytes of fields).
const FOOTER_BYTES: usize = 1 + 8 + 20;

/// True when `tail` (the last bytes of a file, at least a footer and the end magic)
/// ends as a whole MCAP file does: a footer record (opcode 0x02, 20 bytes) and the end
/// magic. A file cut short does not (its last bytes are whatever record the cut fell
/// into).
pub(super) fn ends_whole(tail: &[u8]) -> bool {
    let n = tail.len();
    let m = MAGIC.len();
    n >= m + FOOTER_BYTES
        && tail[n - m..] == MAGIC[..]
        && tail[n - m - FOOTER_BYTES] == 0x02
        && tail[n - m - FOOTER_BYTES + 1..n - m - FOOTER_BYTES + 9] == 20u64.to_le_bytes()
}

/// The bytes a file must end with to be whole (see [`ends_whole`]).
pub(super) const TAIL_BYTES: usize = 8 + FOOTER_BYTES;

impl<'a, R: Read> TopRecords<'a, R> {
    /// The records of `reader`, which starts at the file's beginning. `len` is the
    /// file's length when known, `whole` whether it ends whole; `path` names it in
    /// errors.
    pub(super) fn new(
        mut reader: R,
        path: &'a Path,
        len: Option<u64>,
        whole: bool,
        max_bytes: u64,
    ) -> Result<Self> {
        let mut magic = [0u8; 8];
        let got = read_full(&mut reader, &mut magic).map_err(|e| io_error(path, e))?;
        if got < magic.len() || &magic != MAGIC {
            return Err(bag_error(
                path,
                "not a readable MCAP file: no MCAP magic".into(),
            ));
        }
        Ok(TopRecords {
            reader,
            path,
            pos: MAGIC.len() as u64,
            len,
            whole: whole && len.is_some(),
            max_bytes,
            done: false,
        })
    }

    /// The next record of the data section, the cut, or `None` at its end.
    pub(super) fn next_record(&mut self) -> Result<Option<Top>> {
        if self.done {
            return Ok(None);
        }
        let at = self.pos;
        let mut head = [0u8; 9];
        let got = read_full(&mut self.reader, &mut head).map_err(|e| io_error(self.path, e))?;
        if got < head.len() {
            self.done = true;
            // The end magic is 8 bytes; anything else this short is a cut record.
            return Ok((head[..got] != MAGIC[..got]).then(|| Top::Cut(at, head[..got].to_vec())));
        }
        let op = head[0];
        if op == mcap::records::op::DATA_END || op == mcap::records::op::FOOTER {
            self.done = true;
            return Ok(None);
        }
        let body = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        let end = (at + 9).saturating_add(body);
        if let Some(len) = self.len
            && end > len
        {
            if self.whole {
                return Err(bag_error(
                    self.path,
                    format!(
                        "record at byte {at} claims {body} bytes, past the end of the file \
                         ({len} bytes); the file ends with its footer and end magic, so the \
                         record (opcode {op:#04x}) is damaged, not truncated"
                    ),
                ));
            }
            self.done = true;
            let rest = self.read_body(&head, len - at - 9)?;
            return Ok(Some(Top::Cut(at, rest)));
        }
        let bytes = self.read_body(&head, body)?;
        if (bytes.len() as u64) < 9 + body {
            // A stream of unknown length ended inside the record.
            self.done = true;
            return Ok(Some(Top::Cut(at, bytes)));
        }
        self.pos = end;
        Ok(Some(Top::Record(at, op, bytes)))
    }

    /// The record's head and up to `body` bytes after it (fewer where the stream ends),
    /// within `io.max_input_bytes`.
    fn read_body(&mut self, head: &[u8; 9], body: u64) -> Result<Vec<u8>> {
        if body > self.max_bytes {
            return Err(Error::Limit {
                what: "bytes of one MCAP record (a chunk or a message)",
                got: body,
                limit: self.max_bytes,
                setting: "io.max_input_bytes",
            }
            .in_file(self.path));
        }
        let mut bytes = Vec::new();
        let want = usize::try_from(body)
            .unwrap_or(usize::MAX)
            .saturating_add(9);
        bytes.try_reserve_exact(want).map_err(|_| {
            Error::Limit {
                what: "bytes of one MCAP record (memory for it)",
                got: body,
                limit: self.max_bytes,
                setting: "io.max_input_bytes",
            }
            .in_file(self.path)
        })?;
        bytes.extend_from_slice(head);
        (&mut self.reader)
            .take(body)
            .read_to_end(&mut bytes)
            .map_err(|e| io_error(self.path, e))?;
        Ok(bytes)
    }
}

/// Reads into `buf` until it is full or the stream ends; the bytes read.
/// Reads until `buf` is full or the stream ends; the bytes read.
pub(crate) fn read_full(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io {
        action: "reading bag",
        source,
        path: path.to_path_buf(),
    }
}

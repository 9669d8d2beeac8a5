//! Text input read as a stream of line batches, never the whole (decompressed) file.
//!
//! A log of a campus can be gigabytes of text; its parsed scans take a fraction of that
//! (four bytes a reading against six to eight characters). [`open`] opens a file (or
//! pipe), gunzips it when it starts with the gzip magic `1f 8b`, and [`Batches`] hands out
//! runs of whole lines of about [`BATCH_BYTES`], which the readers parse in parallel
//! (`parse_lines_at` in `io`) and drop. Memory is one batch of text plus the records.
//!
//! `io.max_input_bytes` bounds one line: a line longer than that (a file with no line
//! breaks, `/dev/zero`, a gzip bomb of zeros) is an [`Error::Limit`] naming the line and
//! the setting, after reading at most the limit plus one batch. The file as a whole has
//! no bound.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use crate::error::{Error, Result};

/// Bytes of text read per batch (whole lines; a batch grows past this only to finish
/// its last line).
pub const BATCH_BYTES: usize = 8 << 20;

/// An open input: a buffered reader of its (decompressed) bytes.
pub struct Opened {
    /// The bytes, gunzipped when the file is gzip.
    pub reader: Box<dyn BufRead + Send>,
    /// Whether the file was gzip.
    pub gzip: bool,
}

/// Opens `path` for streaming (see the module docs); a folder is
/// [`Error::Unsupported`].
pub fn open(path: &Path) -> Result<Opened> {
    let io_error = |source| Error::Io {
        action: "reading input",
        source,
        path: path.to_path_buf(),
    };
    let file = std::fs::File::open(path).map_err(io_error)?;
    if file.metadata().map_err(io_error)?.is_dir() {
        return Err(Error::Unsupported {
            reason: "is a directory; expected a file".into(),
            path: path.to_path_buf(),
        });
    }
    // The first two bytes tell gzip from plain text.
    let mut file = file;
    let magic = read_head(&mut file, 2).map_err(io_error)?;
    let gzip = magic == [0x1f, 0x8b];
    let raw = std::io::Cursor::new(magic).chain(file);
    let reader: Box<dyn BufRead + Send> = if gzip {
        Box::new(BufReader::with_capacity(
            1 << 16,
            flate2::read::MultiGzDecoder::new(BufReader::with_capacity(1 << 16, raw)),
        ))
    } else {
        Box::new(BufReader::with_capacity(1 << 16, raw))
    };
    Ok(Opened { reader, gzip })
}

/// The first `n` bytes of `reader` (fewer at its end); a pipe may deliver them apart.
pub fn read_head(reader: &mut impl Read, n: usize) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::with_capacity(n);
    reader.take(n as u64).read_to_end(&mut head)?;
    Ok(head)
}

impl Opened {
    /// The first `n` decompressed bytes, left in place for the next read.
    pub fn peek(&mut self, n: usize) -> std::io::Result<Vec<u8>> {
        let head = read_head(&mut self.reader, n)?;
        let rest = std::mem::replace(&mut self.reader, Box::new(std::io::empty()));
        self.reader = Box::new(BufReader::new(
            std::io::Cursor::new(head.clone()).chain(rest),
        ));
        Ok(head)
    }
}

/// Whole lines of a reader in batches of about [`BATCH_BYTES`].
pub struct Batches<'a> {
    reader: Box<dyn BufRead + Send>,
    path: &'a Path,
    gzip: bool,
    max_line_bytes: u64,
    carry: Vec<u8>,
    /// Lines handed out so far.
    pub lines_before: usize,
    done: bool,
    pending: Option<Vec<u8>>,
    batch_bytes: usize,
}

impl<'a> Batches<'a> {
    /// Batches of `opened`, refusing lines longer than `max_line_bytes`.
    pub fn new(opened: Opened, path: &'a Path, max_line_bytes: u64) -> Batches<'a> {
        Batches {
            reader: opened.reader,
            path,
            gzip: opened.gzip,
            max_line_bytes,
            carry: Vec::new(),
            lines_before: 0,
            done: false,
            pending: None,
            batch_bytes: BATCH_BYTES,
        }
    }

    /// The same with batches of about `bytes` (tests: many batches from a small text).
    pub fn with_batch_bytes(mut self, bytes: usize) -> Batches<'a> {
        self.batch_bytes = bytes.max(1);
        self
    }

    /// The next batch of whole lines (the last one may lack its `\n`); `None` at the
    /// end. Call [`Self::consumed`] with the batch's line count before the next call.
    pub fn next_batch(&mut self) -> Result<Option<Vec<u8>>> {
        if let Some(b) = self.pending.take() {
            return Ok(Some(b));
        }
        if self.done {
            return Ok(None);
        }
        let mut buf = std::mem::take(&mut self.carry);
        loop {
            let start = buf.len();
            let want = self.batch_bytes.max(start / 2) as u64;
            let got = (&mut self.reader)
                .take(want)
                .read_to_end(&mut buf)
                .map_err(|source| Error::Io {
                    action: if self.gzip {
                        "decompressing gzip input (corrupt or truncated?)"
                    } else {
                        "reading input"
                    },
                    source,
                    path: self.path.to_path_buf(),
                })?;
            if got == 0 {
                // The bytes left hold no line break: one last line.
                if buf.len() as u64 > self.max_line_bytes {
                    return Err(self.too_long());
                }
                self.done = true;
                return Ok((!buf.is_empty()).then_some(buf));
            }
            // The last line break of the new bytes ends the batch.
            if let Some(pos) = buf[start..].iter().rposition(|&b| b == b'\n') {
                let cut = start + pos + 1;
                self.carry = buf[cut..].to_vec();
                buf.truncate(cut);
                return Ok(Some(buf));
            }
            // No line break since the batch's start: its first line is this long.
            if buf.len() as u64 > self.max_line_bytes {
                return Err(self.too_long());
            }
        }
    }

    /// Hands `batch` (just taken with [`Self::next_batch`], not yet counted) out again
    /// on the next call: for a look at the first batch before parsing starts.
    pub fn unread(&mut self, batch: Vec<u8>) {
        self.pending = Some(batch);
    }

    /// Counts the lines of the batch just parsed.
    pub fn consumed(&mut self, lines: usize) {
        self.lines_before += lines;
    }

    /// The error for the batch's first line, over the limit.
    fn too_long(&self) -> Error {
        Error::Parse {
            line: self.lines_before + 1,
            field: "line length".into(),
            reason: format!(
                "the line{} runs past {} bytes without a line break, over the limit of one                  line (raise io.max_input_bytes in the config)",
                if self.gzip {
                    " (after decompression)"
                } else {
                    ""
                },
                self.max_line_bytes
            ),
            path: self.path.to_path_buf(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opened(bytes: &[u8]) -> Opened {
        Opened {
            reader: Box::new(std::io::Cursor::new(bytes.to_vec())),
            gzip: false,
        }
    }

    fn all_batches(text: &[u8], batch: usize, max_line: u64) -> Result<Vec<Vec<u8>>> {
        let path = Path::new("t.log");
        let mut b = Batches::new(opened(text), path, max_line).with_batch_bytes(batch);
        let mut out = Vec::new();
        while let Some(x) = b.next_batch()? {
            b.consumed(x.iter().filter(|&&c| c == b'\n').count());
            out.push(x);
        }
        Ok(out)
    }

    #[test]
    fn batches_are_whole_lines_that_join_to_the_text() {
        let text: Vec<u8> = (0..1000)
            .flat_map(|i| format!("{i} {}\n", i * 3).into_bytes())
            .chain(*b"7 8")
            .collect();
        for batch in [1, 7, 64, 1 << 20] {
            let parts = all_batches(&text, batch, 100).expect("short lines");
            assert_eq!(parts.concat(), text, "batch {batch}");
            for p in &parts[..parts.len() - 1] {
                assert_eq!(p.last(), Some(&b'\n'), "batch {batch}");
            }
            if batch < 64 {
                assert!(parts.len() > 100, "batch {batch}: {}", parts.len());
            }
        }
    }

    #[test]
    fn a_line_over_the_limit_is_an_error_naming_it() {
        let mut text = b"1 2\n3 4\n".to_vec();
        text.extend(std::iter::repeat_n(b'5', 500));
        text.extend_from_slice(b"\n6 7\n");
        let e = all_batches(&text, 16, 100).expect_err("line 3 is 500 bytes");
        let m = e.to_string();
        assert!(
            m.contains("line 3") && m.contains("io.max_input_bytes") && m.contains("t.log"),
            "{m}"
        );
        // The same line as the last one, without its line break.
        let e = all_batches(&text[..text.len() - 5], 16, 100).expect_err("still too long");
        assert!(e.to_string().contains("line 3"), "{e}");
        // At the limit it is a line like any other.
        assert!(all_batches(&text, 16, 501).is_ok());
    }
}

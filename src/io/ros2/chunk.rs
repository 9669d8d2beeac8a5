//! The records of one MCAP chunk, read with every size bounded by the chunk itself.
//!
//! A chunk's compressed data is decompressed into a buffer no larger than the chunk's
//! declared uncompressed size (within `io.max_input_bytes`), the chunk's CRC (when its
//! writer stored one) is checked before any record is used, and a record whose length
//! runs past what the chunk holds is refused before a buffer of that length is made.
//! The records' lengths come from the decompressed bytes: in a chunk damaged inside its
//! compressed data they are garbage, and used to size a buffer of exabytes.
//!
//! In a whole chunk any failure makes the whole chunk damage, returned as the reader's
//! error: the caller skips the chunk and counts it, and no record of it is used. Of a
//! chunk the end of the file cuts, the records before the cut are read as they
//! decompress, as the `mcap` crate's stream reads them.

use mcap::McapError;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// The least bound on the reader's buffers, bytes: a chunk header and the
/// decompressor's first read fit in it even for a chunk that declares almost nothing.
const MIN_BOUND_BYTES: usize = 64 << 10;

/// What a chunk record's header declares.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct ChunkHead {
    /// Bytes of the records once decompressed.
    pub uncompressed_size: u64,
    /// `zstd`, `lz4`, or empty for none.
    pub compression: String,
}

impl ChunkHead {
    /// The header fields of a chunk record's body (after opcode and length); `None`
    /// when the body is too short for them.
    pub(super) fn parse(body: &[u8]) -> Option<ChunkHead> {
        let u64_at = |at: usize| Some(u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?));
        let uncompressed_size = u64_at(16)?;
        let name_len = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
        let name = body.get(32..32usize.checked_add(name_len)?)?;
        Some(ChunkHead {
            uncompressed_size,
            compression: String::from_utf8_lossy(name).into_owned(),
        })
    }

    /// "zstd" or "uncompressed", for messages.
    pub(super) fn compression_name(&self) -> &str {
        if self.compression.is_empty() {
            "uncompressed"
        } else {
            &self.compression
        }
    }
}

/// The records of the chunk record `record` (its opcode, length and body, whole),
/// decompressed and parsed, or why the chunk is damaged. `head` is what the record's
/// header declares; `max_bytes` is `io.max_input_bytes`.
pub(super) fn records(
    record: &[u8],
    head: &ChunkHead,
    max_bytes: u64,
) -> Result<Vec<Record<'static>>, McapError> {
    match read(record, head, max_bytes, true) {
        (records, None) => Ok(records),
        (_, Some(e)) => Err(e),
    }
}

/// The records of a chunk that the end of the file cuts (`record` runs from the chunk's
/// opcode to the end of the file) that are whole before the cut, read as they
/// decompress (the CRC cannot be checked), and the error that stopped the reading.
pub(super) fn records_before_cut(
    record: &[u8],
    head: &ChunkHead,
    max_bytes: u64,
) -> (Vec<Record<'static>>, Option<McapError>) {
    read(record, head, max_bytes, false)
}

/// The records read from `record` until the end or the first error, and that error.
/// With `whole`, the whole chunk is decompressed and its CRC checked first.
fn read(
    record: &[u8],
    head: &ChunkHead,
    max_bytes: u64,
    whole: bool,
) -> (Vec<Record<'static>>, Option<McapError>) {
    let bound = usize::try_from(head.uncompressed_size.min(max_bytes))
        .unwrap_or(usize::MAX)
        .max(MIN_BOUND_BYTES);
    // The chunk alone, as a file without magic: the reader sizes its buffers by the
    // bound (a record longer is refused).
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(whole)
            .with_record_length_limit(bound),
    );
    let mut rest = record;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(want)) => {
                // Never more than the chunk holds; 0 tells the reader the chunk ended.
                let n = want.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(r) => out.push(r.into_owned()),
                    Err(e) => return (out, Some(e)),
                }
            }
            Err(e) => return (out, Some(e)),
        }
    }
    (out, None)
}

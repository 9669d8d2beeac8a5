//! Reading a bag's records into the [`Collected`] messages: MCAP files held in memory or
//! streamed record by record, damaged chunks skipped and counted (see the module docs of
//! [`super`]).

use std::path::Path;

use mcap::records::Record;

use super::messages::{ChannelInfo, Collected};
use super::records::{self, Top, TopRecords};
use super::{bag_error, chunk, scans_from};
use crate::error::{Error, Result};
use crate::io::{IoConfig, LoadStats};
use crate::scan::Scan;

/// The records of the data section, read one at a time (`records.rs`), sorted into
/// what the reader needs; damaged chunks skipped and counted, the cut noted.
pub(super) fn collect<R: std::io::Read>(
    mut top: TopRecords<'_, R>,
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let mut channels = mcap::read::ChannelAccumulator::default();
    while let Some(next) = top.next_record()? {
        let (at, op, record) = match next {
            Top::Record(at, op, record) => (at, op, record),
            Top::Cut(at, rest) => {
                c.cut = Some((at as usize, at as usize + rest.len()));
                c.read_cut_chunk(&rest, cfg, &mut channels, stats, path)?;
                break;
            }
        };
        if op != mcap::records::op::CHUNK {
            let parsed = mcap::parse_record(op, &record[9..]).map_err(|e| {
                bag_error(
                    path,
                    format!("corrupt MCAP file: record at byte {at} (opcode {op:#04x}): {e}"),
                )
            })?;
            c.take(parsed, &mut channels, stats, path)?;
            continue;
        }
        if let Some(head) = chunk::ChunkHead::parse(&record[9..])
            && head.uncompressed_size > cfg.max_input_bytes
        {
            return Err(Error::Limit {
                what: "decompressed bytes one chunk declares",
                got: head.uncompressed_size,
                limit: cfg.max_input_bytes,
                setting: "io.max_input_bytes",
            }
            .in_file(path));
        }
        match read_chunk(&record, cfg) {
            Ok(records) => {
                for r in records {
                    c.take(r, &mut channels, stats, path)?;
                }
            }
            Err(why) => {
                c.damaged_chunks += 1;
                stats.damaged_chunks += 1;
                stats.warnings.push(format!(
                    "the chunk at byte {at} is damaged and was skipped with its messages: \
                     {why}"
                ));
            }
        }
    }
    if let Some(text) = c.cut_text() {
        stats.warnings.push(format!(
            "{text}; {} complete messages before the cut were read",
            c.messages
        ));
    }
    Ok(())
}

/// The records of a chunk (see [`chunk`]), or why it is damaged.
pub(super) fn read_chunk(
    record: &[u8],
    cfg: &IoConfig,
) -> std::result::Result<Vec<Record<'static>>, String> {
    let head = chunk::ChunkHead::parse(&record[9..])
        .ok_or_else(|| "its header is cut short by its own length".to_string())?;
    chunk::records(record, &head, cfg.max_input_bytes).map_err(|e| {
        format!(
            "{e} ({}, {} bytes compressed, {} bytes declared uncompressed)",
            head.compression_name(),
            record.len() - 9,
            head.uncompressed_size
        )
    })
}

impl Collected {
    /// Takes the records of the chunk that the end of the file cuts (`rest`, from its
    /// opcode to the end of the file), if it is one, up to the cut.
    fn read_cut_chunk(
        &mut self,
        rest: &[u8],
        cfg: &IoConfig,
        channels: &mut mcap::read::ChannelAccumulator<'static>,
        stats: &mut LoadStats,
        path: &Path,
    ) -> Result<()> {
        let head = rest.get(9..).and_then(chunk::ChunkHead::parse);
        let (Some(&mcap::records::op::CHUNK), Some(head)) = (rest.first(), head) else {
            return Ok(());
        };
        let (records, _) = chunk::records_before_cut(rest, &head, cfg.max_input_bytes);
        for r in records {
            self.take(r, channels, stats, path)?;
        }
        Ok(())
    }

    /// Takes one record of the data section: schemas and channels are linked (as the
    /// `mcap` crate's message stream does), messages sorted by schema.
    fn take(
        &mut self,
        record: Record<'_>,
        channels: &mut mcap::read::ChannelAccumulator<'static>,
        stats: &mut LoadStats,
        path: &Path,
    ) -> Result<()> {
        let corrupt = |e: mcap::McapError, n: usize| {
            bag_error(path, format!("corrupt MCAP file after message {n}: {e}"))
        };
        match record {
            Record::Schema { header, data } => channels
                .add_schema(header, std::borrow::Cow::Owned(data.into_owned()))
                .map_err(|e| corrupt(e, self.messages)),
            Record::Channel(ch) => channels
                .add_channel(ch)
                .map_err(|e| corrupt(e, self.messages)),
            Record::Message { header, data } => {
                let Some(ch) = channels.get(header.channel_id) else {
                    if stats.damaged_chunks > 0 {
                        // Its channel was defined in a chunk skipped as damaged.
                        *stats
                            .skipped_messages
                            .entry("messages of a channel in a damaged chunk".into())
                            .or_default() += 1;
                        return Ok(());
                    }
                    let e = mcap::McapError::UnknownChannel(header.sequence, header.channel_id);
                    return Err(corrupt(e, self.messages));
                };
                let id = u64::from(ch.id);
                if !self.has_channel(id) {
                    let schema = ch.schema.as_ref().map(|s| s.name.clone());
                    let info = ChannelInfo::new(
                        &ch.topic,
                        &schema.unwrap_or_default(),
                        &ch.message_encoding,
                    );
                    self.channel(id, info);
                }
                self.add(id, header.log_time, data.into_owned(), stats, path)
            }
            _ => Ok(()),
        }
    }
}

/// Reads the scans of a ROS 2 bag held in memory (see the module docs).
pub fn read(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let tail = &buf[buf.len().saturating_sub(records::TAIL_BYTES)..];
    let top = TopRecords::new(
        buf,
        path,
        Some(buf.len() as u64),
        records::ends_whole(tail),
        cfg.max_input_bytes,
    )?;
    read_from(top, path, cfg)
}

/// Reads the scans of the ROS 2 bag at `path`, a file, record by record (see the
/// module docs): memory is the largest record and the messages kept, not the file.
pub fn read_file(path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let (c, stats) = collect_alone(path, cfg)?;
    scans_from(&c, path, cfg, stats)
}

/// The messages of the MCAP file at `path` given alone.
pub(crate) fn collect_alone(path: &Path, cfg: &IoConfig) -> Result<(Collected, LoadStats)> {
    let mut stats = LoadStats {
        path: path.to_path_buf(),
        format: "mcap".into(),
        ..LoadStats::default()
    };
    let mut c = Collected::new(cfg.max_input_bytes);
    collect_file(path, cfg, &mut stats, &mut c)?;
    Ok((c, stats))
}

/// The MCAP file at `path` read record by record into `c`: its length and whether it
/// ends whole read from its end first (see `records.rs`).
pub(crate) fn collect_file(
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let io_error = |source| Error::Io {
        action: "reading bag",
        source,
        path: path.to_path_buf(),
    };
    let mut file = std::fs::File::open(path).map_err(io_error)?;
    let len = file.metadata().map_err(io_error)?.len();
    let mut tail = vec![0u8; (records::TAIL_BYTES as u64).min(len) as usize];
    file.seek(SeekFrom::Start(len - tail.len() as u64))
        .map_err(io_error)?;
    file.read_exact(&mut tail).map_err(io_error)?;
    file.seek(SeekFrom::Start(0)).map_err(io_error)?;
    let reader = std::io::BufReader::with_capacity(1 << 20, file);
    let whole = records::ends_whole(&tail);
    collect_stream(reader, Some(len), whole, path, cfg, stats, c)
}

pub(super) fn read_from<R: std::io::Read>(
    top: TopRecords<'_, R>,
    path: &Path,
    cfg: &IoConfig,
) -> Result<(Vec<Scan>, LoadStats)> {
    let mut stats = LoadStats {
        path: path.to_path_buf(),
        format: "mcap".into(),
        ..LoadStats::default()
    };
    let mut c = Collected::new(cfg.max_input_bytes);
    collect(top, path, cfg, &mut stats, &mut c)?;
    scans_from(&c, path, cfg, stats)
}

/// The MCAP file at `path` read into `c` (one file of a split bag, or a bag whose
/// messages are compressed); `reader` is the file's bytes from its start, `len` its
/// length when known (a stream decompressed on the fly has none).
pub(crate) fn collect_stream<R: std::io::Read>(
    reader: R,
    len: Option<u64>,
    whole: bool,
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let top = TopRecords::new(reader, path, len, whole, cfg.max_input_bytes)?;
    collect(top, path, cfg, stats, c)
}

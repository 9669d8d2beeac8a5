//! ROS 1 bags (format 2.0, `#ROSBAG V2.0`), read record by record into the message
//! stream the MCAP reader makes (`io/ros2/messages.rs`); the messages are ROS 1 serialised
//! ([`ros2::cdr::Wire::Ros1`]): `sensor_msgs/LaserScan`, `tf/tfMessage`,
//! `tf2_msgs/TFMessage`, `nav_msgs/Odometry`, `geometry_msgs/PoseStamped`.
//!
//! The format (the ROS wiki's "Bags/Format/2.0"): after the magic line, records of a
//! `u32` header length, the header (fields of a `u32` length and `name=value`, `op` the
//! record's kind), a `u32` data length and the data. Read here: the connection records
//! (`op` 7: `conn`, `topic` in the header, `type` in the data), the message records
//! (`op` 2: `conn`, `time`) and the chunks that hold them (`op` 5: `compression` `none`,
//! `bz2` or `lz4`, `size` uncompressed); the bag header, index and chunk-info records are
//! skipped (the file is read in order, so the index is not needed).
//!
//! **Bounds**: every length read from the file is checked before its buffer is made: a
//! header or data longer than `io.max_input_bytes`, or a chunk that declares more
//! uncompressed bytes, is an error naming the setting; buffers grow with the bytes
//! actually there, never to a length read from the file. A chunk decompressing to more
//! or fewer bytes than it declares, or failing to decompress, is skipped with its
//! messages and a warning (as a damaged MCAP chunk is).
//!
//! **A cut bag** (a record running past the end): every message before the cut is read,
//! those of the chunk the cut falls in too, as far as it decompresses into whole
//! records, and a warning names the byte of the cut and the messages read before it
//! (an error saying so when no scan came before it).

use std::io::Read;
use std::path::Path;

use super::ros2::messages::{ChannelInfo, Collected};
use super::ros2::{self, bag_error};
use super::{IoConfig, LoadStats};
use crate::error::{Error, Result};
use crate::scan::Scan;

/// The first line of a ROS 1 bag of format 2.0.
pub const MAGIC: &[u8; 13] = b"#ROSBAG V2.0\n";

/// True when `head` starts as a ROS 1 bag (format 2.0) does.
pub fn is_ros1(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}

/// A ROS 1 bag file as scans.
pub fn read_file(path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let (c, stats) = collect_alone(path, cfg)?;
    ros2::scans_from(&c, path, cfg, stats)
}

/// A ROS 1 bag in memory (gzipped or from a pipe) as scans.
pub fn read(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let mut stats = new_stats(path);
    let mut c = Collected::new(cfg.max_input_bytes);
    collect(buf, path, cfg, &mut stats, &mut c)?;
    ros2::scans_from(&c, path, cfg, stats)
}

fn new_stats(path: &Path) -> LoadStats {
    LoadStats {
        path: path.to_path_buf(),
        format: "ros1 bag".into(),
        ..LoadStats::default()
    }
}

/// The messages of the ROS 1 bag file at `path`.
pub(crate) fn collect_alone(path: &Path, cfg: &IoConfig) -> Result<(Collected, LoadStats)> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        action: "reading bag",
        source,
        path: path.to_path_buf(),
    })?;
    let mut stats = new_stats(path);
    let mut c = Collected::new(cfg.max_input_bytes);
    let reader = std::io::BufReader::with_capacity(1 << 20, file);
    collect(reader, path, cfg, &mut stats, &mut c)?;
    Ok((c, stats))
}

/// One record: its header fields and its data.
struct Rec {
    /// Offset of its header length.
    at: u64,
    header: Vec<u8>,
    data: Vec<u8>,
}

/// What the next record is.
enum Next {
    Whole(Rec),
    /// Cut short: the record's offset, its header and what of its data is there.
    Cut(Rec),
    End,
}

/// Reads `n` bytes (`n` checked against the bound first); fewer when the stream ends.
fn read_n(
    reader: &mut impl Read,
    n: u32,
    what: &'static str,
    max: u64,
    path: &Path,
) -> Result<Vec<u8>> {
    if u64::from(n) > max {
        return Err(Error::Limit {
            what,
            got: u64::from(n),
            limit: max,
            setting: "io.max_input_bytes",
        }
        .in_file(path));
    }
    let mut out = Vec::new();
    reader
        .take(u64::from(n))
        .read_to_end(&mut out)
        .map_err(|source| Error::Io {
            action: "reading bag",
            source,
            path: path.to_path_buf(),
        })?;
    Ok(out)
}

/// The next record of `reader` at offset `*pos`.
fn next_record(reader: &mut impl Read, pos: &mut u64, max: u64, path: &Path) -> Result<Next> {
    let at = *pos;
    let cut = |header, data| Ok(Next::Cut(Rec { at, header, data }));
    let len = read_n(reader, 4, "bytes", max, path)?;
    if len.is_empty() {
        return Ok(Next::End);
    }
    let Ok(len) = <[u8; 4]>::try_from(len.as_slice()) else {
        return cut(Vec::new(), Vec::new());
    };
    let header = read_n(
        reader,
        u32::from_le_bytes(len),
        "bytes of one record header",
        max,
        path,
    )?;
    if header.len() < u32::from_le_bytes(len) as usize {
        return cut(header, Vec::new());
    }
    let dlen = read_n(reader, 4, "bytes", max, path)?;
    let Ok(dlen) = <[u8; 4]>::try_from(dlen.as_slice()) else {
        return cut(header, Vec::new());
    };
    let dlen = u32::from_le_bytes(dlen);
    let data = read_n(reader, dlen, "bytes of one record's data", max, path)?;
    *pos += 8 + header.len() as u64 + data.len() as u64;
    if data.len() < dlen as usize {
        return cut(header, data);
    }
    Ok(Next::Whole(Rec { at, header, data }))
}

/// A record header's fields, `name=value`, or what is wrong with it.
fn fields(header: &[u8]) -> std::result::Result<Vec<(&str, &[u8])>, String> {
    let mut out = Vec::new();
    let mut rest = header;
    while !rest.is_empty() {
        let Some((len, tail)) = rest.split_first_chunk::<4>() else {
            return Err("a header field's length is cut short".into());
        };
        let n = u32::from_le_bytes(*len) as usize;
        if n > tail.len() {
            return Err(format!("a header field of {n} bytes runs past the header"));
        }
        let (field, tail) = tail.split_at(n);
        let eq = field.iter().position(|&b| b == b'=');
        let eq = eq.ok_or_else(|| "a header field without '='".to_string())?;
        let name =
            std::str::from_utf8(&field[..eq]).map_err(|_| "a field name that is not UTF-8")?;
        out.push((name, &field[eq + 1..]));
        rest = tail;
    }
    Ok(out)
}

fn field<'a>(fields: &[(&str, &'a [u8])], name: &str) -> Option<&'a [u8]> {
    fields.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

fn u32_field(fields: &[(&str, &[u8])], name: &str) -> Option<u32> {
    let v: [u8; 4] = field(fields, name)?.try_into().ok()?;
    Some(u32::from_le_bytes(v))
}

fn text_field(fields: &[(&str, &[u8])], name: &str) -> String {
    String::from_utf8_lossy(field(fields, name).unwrap_or_default()).into_owned()
}

const OP_MESSAGE: u8 = 0x02;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;

/// Reads the records of a bag into `c` (see the module docs).
fn collect<R: Read>(
    mut reader: R,
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let magic = read_n(
        &mut reader,
        MAGIC.len() as u32,
        "bytes",
        cfg.max_input_bytes,
        path,
    )?;
    if magic != MAGIC[..] {
        return Err(bag_error(
            path,
            "not a ROS 1 bag of format 2.0 (no #ROSBAG V2.0 line)".into(),
        ));
    }
    let mut pos = MAGIC.len() as u64;
    loop {
        match next_record(&mut reader, &mut pos, cfg.max_input_bytes, path)? {
            Next::End => break,
            Next::Whole(rec) => take(&rec, false, path, cfg, stats, c)?,
            Next::Cut(rec) => {
                c.cut = Some((rec.at as usize, pos as usize));
                take(&rec, true, path, cfg, stats, c)?;
                stats.warnings.push(format!(
                    "{}; {} complete messages before the cut were read",
                    c.cut_text().unwrap_or_default(),
                    c.messages
                ));
                break;
            }
        }
    }
    Ok(())
}

/// One top-level record (`cut`: its data is cut short).
fn take(
    rec: &Rec,
    cut: bool,
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let at = rec.at;
    let f = fields(&rec.header)
        .map_err(|e| bag_error(path, format!("ROS 1 bag: the record at byte {at}: {e}")))?;
    match field(&f, "op") {
        Some([OP_CHUNK]) => chunk(rec, &f, cut, path, cfg, stats, c),
        Some(_) if cut => Ok(()),
        Some(_) => inner(&f, &rec.data, at, path, stats, c),
        None => Err(bag_error(
            path,
            format!("ROS 1 bag: the record at byte {at} has no op field"),
        )),
    }
}

/// A connection or message record (top level or in a chunk).
fn inner(
    f: &[(&str, &[u8])],
    data: &[u8],
    at: u64,
    path: &Path,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let conn = || {
        u32_field(f, "conn").ok_or_else(|| {
            bag_error(
                path,
                format!("ROS 1 bag: the record at byte {at} has no 4-byte conn field"),
            )
        })
    };
    match field(f, "op") {
        Some([OP_CONNECTION]) => {
            let topic = text_field(f, "topic");
            let cf = fields(data).map_err(|e| {
                bag_error(path, format!("ROS 1 bag: the connection at byte {at}: {e}"))
            })?;
            c.channel(
                u64::from(conn()?),
                ChannelInfo::new(&topic, &text_field(&cf, "type"), "ros1"),
            );
            Ok(())
        }
        Some([OP_MESSAGE]) => {
            let time: Option<[u8; 8]> = field(f, "time").and_then(|t| t.try_into().ok());
            let t = time.map_or(0, |t| {
                let sec = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
                let nsec = u32::from_le_bytes([t[4], t[5], t[6], t[7]]);
                u64::from(sec) * 1_000_000_000 + u64::from(nsec)
            });
            c.add(u64::from(conn()?), t, data.to_vec(), stats, path)
        }
        _ => Ok(()),
    }
}

/// A chunk: decompressed (bounded by its declared size) and its records read.
fn chunk(
    rec: &Rec,
    f: &[(&str, &[u8])],
    cut: bool,
    path: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let at = rec.at;
    let size = u32_field(f, "size").unwrap_or(0);
    if u64::from(size) > cfg.max_input_bytes {
        return Err(Error::Limit {
            what: "decompressed bytes one chunk declares",
            got: u64::from(size),
            limit: cfg.max_input_bytes,
            setting: "io.max_input_bytes",
        }
        .in_file(path));
    }
    let compression = text_field(f, "compression");
    let (raw, err) = decompress(&compression, &rec.data, size);
    let damaged = |why: String, c: &mut Collected, stats: &mut LoadStats| {
        c.damaged_chunks += 1;
        stats.damaged_chunks += 1;
        stats.warnings.push(format!(
            "the chunk at byte {at} is damaged and was skipped with its messages: {why}"
        ));
        Ok(())
    };
    if !cut {
        if let Some(e) = err {
            return damaged(e, c, stats);
        }
        if raw.len() != size as usize {
            let why = format!(
                "{compression}: {} bytes decompressed, {size} declared",
                raw.len()
            );
            return damaged(why, c, stats);
        }
    }
    let mut rest = raw.as_slice();
    let mut pos = 0u64;
    while !rest.is_empty() {
        let Next::Whole(inner_rec) = next_record(&mut rest, &mut pos, cfg.max_input_bytes, path)?
        else {
            if !cut {
                return damaged("a record runs past the chunk's end".into(), c, stats);
            }
            break;
        };
        let inner_f = fields(&inner_rec.header).map_err(|e| {
            bag_error(
                path,
                format!("ROS 1 bag: a record in the chunk at byte {at}: {e}"),
            )
        })?;
        inner(&inner_f, &inner_rec.data, at, path, stats, c)?;
    }
    Ok(())
}

/// A chunk's records, decompressed: at most `size` bytes, and the error, if any (the
/// bytes before it are kept: a cut chunk gives what decompresses).
fn decompress(compression: &str, data: &[u8], size: u32) -> (Vec<u8>, Option<String>) {
    let mut out = Vec::new();
    let bound = u64::from(size) + 1;
    let got = match compression {
        "none" => {
            let n = data.len().min(bound as usize);
            out.extend_from_slice(&data[..n]);
            Ok(())
        }
        "bz2" => bzip2::read::BzDecoder::new(data)
            .take(bound)
            .read_to_end(&mut out)
            .map(|_| ()),
        "lz4" => {
            lz4::Decoder::new(data).and_then(|d| d.take(bound).read_to_end(&mut out).map(|_| ()))
        }
        other => {
            return (
                out,
                Some(format!("compression '{other}' is not none, bz2 or lz4")),
            );
        }
    };
    let err = got.err().map(|e| format!("{compression}: {e}"));
    (out, err)
}

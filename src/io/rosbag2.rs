//! rosbag2's own layouts: a bag folder with its `metadata.yaml`, and the SQLite3 storage
//! (`.db3`, ROS 2 Humble's default), read into the message stream the MCAP reader makes
//! (`io/ros2/messages.rs`), so the scans and poses come out as from an MCAP bag.
//!
//! **SQLite3** (rosbag2's `sqlite3` storage plugin): table `topics` (`id`, `name`,
//! `type`, `serialization_format`, ...) and table `messages` (`id`, `topic_id`,
//! `timestamp`, the log time in nanoseconds, and `data`, the serialised message), read
//! in log-time order (ties by row id, the order of recording). A file without either
//! table is an error naming the file and the tables it has. One message larger than
//! `io.max_input_bytes` is an error naming it, checked before its data is read.
//!
//! **A bag folder**: `metadata.yaml` (`rosbag2_bagfile_information`) names the files
//! (`relative_file_paths`, relative to the folder), the storage (`storage_identifier`)
//! and the compression (`compression_format`: empty or `zstd`, rosbag2's only one;
//! `compression_mode`: `FILE`, each file a zstd stream of a whole `.db3` or `.mcap`,
//! named `*.zstd`, or `MESSAGE`, each message's data compressed). A split bag (several
//! files) is one recording: the files are read in the order the yaml lists them into
//! one stream. Each file's storage is found by its content (SQLite's or MCAP's magic),
//! so a yaml whose storage id disagrees still reads. Files the yaml names but the
//! folder lacks are an error naming every one of them; an unknown compression format or
//! mode is an error naming the yaml and the value. The folder or the yaml itself may be
//! given as the input.
//!
//! A `FILE`-compressed SQLite3 file is decompressed into a temporary file (SQLite reads
//! files, not streams), bounded by `io.max_input_bytes`; a compressed MCAP file is read
//! as a stream (so a cut in it is found as in a pipe: by the stream ending inside a
//! record).

use std::path::{Path, PathBuf};

use super::ros2::messages::{ChannelInfo, Collected, ZSTD_MAGIC};
use super::ros2::{self, bag_error};
use super::{IoConfig, LoadStats};
use crate::error::{Error, Result};
use crate::scan::Scan;

/// The first 16 bytes of every SQLite 3 database.
pub const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// True when `head` starts as an SQLite 3 database does.
pub fn is_sqlite(head: &[u8]) -> bool {
    head.starts_with(SQLITE_MAGIC)
}

/// The `metadata.yaml` of a rosbag2 folder given as `path` (the folder, or the yaml
/// itself), if it is one.
pub fn bag_yaml(path: &Path) -> Option<PathBuf> {
    if path.is_dir() {
        let yaml = path.join("metadata.yaml");
        return yaml.is_file().then_some(yaml);
    }
    let yaml = path.extension().is_some_and(|e| e == "yaml" || e == "yml");
    let head = yaml.then(|| std::fs::read(path).ok()).flatten()?;
    let text = String::from_utf8_lossy(&head[..head.len().min(4096)]).into_owned();
    text.contains("rosbag2_bagfile_information")
        .then(|| path.to_path_buf())
}

/// What `metadata.yaml` says.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMeta {
    /// `storage_identifier`.
    pub storage: String,
    /// The files, as paths (folder joined).
    pub files: Vec<PathBuf>,
    /// `compression_format` (empty: none).
    pub compression_format: String,
    /// `compression_mode` (empty or `NONE`: none).
    pub compression_mode: String,
}

impl BagMeta {
    /// "mcap, 2 files, zstd FILE compression".
    pub fn describe(&self) -> String {
        let n = self.files.len();
        let files = if n == 1 {
            "1 file".to_string()
        } else {
            format!("{n} files (a split bag, read as one recording)")
        };
        let compression = if self.compressed() {
            format!(
                ", {} {} compression",
                self.compression_format, self.compression_mode
            )
        } else {
            String::new()
        };
        format!(
            "rosbag2 folder, storage {}, {files}{compression}",
            self.storage
        )
    }

    fn compressed(&self) -> bool {
        !self.compression_format.is_empty()
            && !matches!(self.compression_mode.as_str(), "" | "NONE")
    }
}

/// Reads and checks `metadata.yaml` (see the module docs).
pub fn read_meta(yaml: &Path, cfg: &IoConfig) -> Result<BagMeta> {
    use yaml_rust2::{Yaml, YamlLoader};
    let (bytes, _) = super::read_bounded(yaml, cfg.max_input_bytes, "reading bag metadata")?;
    let bad = |what: String| Error::Unsupported {
        reason: format!("rosbag2 metadata: {what}"),
        path: yaml.to_path_buf(),
    };
    let text = String::from_utf8(bytes).map_err(|e| bad(format!("not UTF-8 text: {e}")))?;
    let docs = YamlLoader::load_from_str(&text).map_err(|e| bad(format!("not YAML: {e}")))?;
    let info = &docs.first().unwrap_or(&Yaml::BadValue)["rosbag2_bagfile_information"];
    if info.is_badvalue() {
        return Err(bad("no rosbag2_bagfile_information".into()));
    }
    let text_of = |key: &str| info[key].as_str().unwrap_or_default().to_string();
    let folder = yaml.parent().unwrap_or(Path::new("."));
    let files: Vec<PathBuf> = match info["relative_file_paths"].as_vec() {
        Some(v) => v
            .iter()
            .map(|f| f.as_str().map(|f| folder.join(f)))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("relative_file_paths: expected a list of file names".into()))?,
        None => return Err(bad("no relative_file_paths".into())),
    };
    let meta = BagMeta {
        storage: text_of("storage_identifier"),
        files,
        compression_format: text_of("compression_format"),
        compression_mode: text_of("compression_mode").to_uppercase(),
    };
    if meta.files.is_empty() {
        return Err(bad("relative_file_paths lists no files".into()));
    }
    if !matches!(
        meta.compression_mode.as_str(),
        "" | "NONE" | "FILE" | "MESSAGE"
    ) {
        return Err(bad(format!(
            "compression_mode '{}' is not one rosbag2 writes (FILE, MESSAGE or none)",
            meta.compression_mode
        )));
    }
    if meta.compressed() && meta.compression_format != "zstd" {
        return Err(bad(format!(
            "compression_format '{}' is not supported (rosbag2 compresses with zstd)",
            meta.compression_format
        )));
    }
    let missing: Vec<String> = meta
        .files
        .iter()
        .filter(|f| !f.is_file())
        .map(|f| f.display().to_string())
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "{} of the {} files it names are not there: {}",
            missing.len(),
            meta.files.len(),
            missing.join(", ")
        )));
    }
    Ok(meta)
}

/// A rosbag2 folder's messages, every file of it, and the stats naming `shown` (the
/// input as given).
pub(crate) fn collect_folder(
    yaml: &Path,
    shown: &Path,
    cfg: &IoConfig,
) -> Result<(Collected, LoadStats, BagMeta)> {
    let meta = read_meta(yaml, cfg)?;
    let mut stats = LoadStats {
        path: shown.to_path_buf(),
        format: format!("rosbag2 ({})", meta.storage),
        ..LoadStats::default()
    };
    let mut c = Collected::new(cfg.max_input_bytes);
    c.message_zstd = meta.compressed() && meta.compression_mode == "MESSAGE";
    let file_zstd = meta.compressed() && meta.compression_mode == "FILE";
    for file in &meta.files {
        c.next_file();
        collect_file(file, file_zstd, cfg, &mut stats, &mut c)?;
    }
    Ok((c, stats, meta))
}

/// A rosbag2 folder (or its yaml) as scans.
pub fn read_folder(yaml: &Path, shown: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let (c, stats, _) = collect_folder(yaml, shown, cfg)?;
    ros2::scans_from(&c, shown, cfg, stats)
}

/// An SQLite3 bag file given alone, as scans.
pub fn read_db3(path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let (c, stats) = collect_db3_alone(path, cfg)?;
    ros2::scans_from(&c, path, cfg, stats)
}

/// An SQLite3 bag file given alone: its messages.
pub(crate) fn collect_db3_alone(path: &Path, cfg: &IoConfig) -> Result<(Collected, LoadStats)> {
    let mut stats = LoadStats {
        path: path.to_path_buf(),
        format: "rosbag2 (sqlite3)".into(),
        ..LoadStats::default()
    };
    let mut c = Collected::new(cfg.max_input_bytes);
    collect_sqlite(path, path, cfg, &mut stats, &mut c)?;
    Ok((c, stats))
}

/// One file of a folder, by its content (`zstd`: each file is a zstd stream).
fn collect_file(
    file: &Path,
    zstd: bool,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    let io_error = |source| Error::Io {
        action: "reading bag file",
        source,
        path: file.to_path_buf(),
    };
    let mut head = [0u8; 16];
    let got = {
        let mut f = std::fs::File::open(file).map_err(io_error)?;
        super::ros2::read_full(&mut f, &mut head).map_err(io_error)?
    };
    let head = &head[..got];
    if zstd || head.starts_with(&ZSTD_MAGIC) {
        return collect_zstd_file(file, cfg, stats, c);
    }
    if is_sqlite(head) {
        return collect_sqlite(file, file, cfg, stats, c);
    }
    if ros2::is_mcap(head) {
        return ros2::collect_file(file, cfg, stats, c);
    }
    Err(bag_error(
        file,
        format!("a file of the bag is neither SQLite3 nor MCAP (it starts {head:02x?})"),
    ))
}

/// A `FILE`-compressed file: MCAP streamed, SQLite3 through a temporary file.
fn collect_zstd_file(
    file: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    use std::io::{Read, Write};
    let io_error = |action: &'static str| {
        move |source| Error::Io {
            action,
            source,
            path: file.to_path_buf(),
        }
    };
    let f = std::fs::File::open(file).map_err(io_error("reading bag file"))?;
    let mut decoder = zstd::stream::read::Decoder::new(f).map_err(io_error("reading bag file"))?;
    let mut head = [0u8; 16];
    let got = ros2::read_full(&mut decoder, &mut head).map_err(io_error(
        "decompressing bag file (zstd; corrupt or not zstd?)",
    ))?;
    let head = &head[..got];
    let stream = head
        .chain(decoder)
        .take(cfg.max_input_bytes.saturating_add(1));
    if ros2::is_mcap(head) {
        return ros2::collect_stream(stream, None, false, file, cfg, stats, c);
    }
    if !is_sqlite(head) {
        return Err(bag_error(
            file,
            format!(
                "the zstd-compressed file holds neither SQLite3 nor MCAP (it starts {head:02x?})"
            ),
        ));
    }
    let mut tmp = tempfile::NamedTempFile::new().map_err(io_error("making a temporary file"))?;
    let copied = std::io::copy(&mut { stream }, tmp.as_file_mut())
        .map_err(io_error("decompressing bag file (zstd; corrupt?)"))?;
    if copied > cfg.max_input_bytes {
        return Err(Error::Limit {
            what: "decompressed bytes of one SQLite3 bag file",
            got: copied,
            limit: cfg.max_input_bytes,
            setting: "io.max_input_bytes",
        }
        .in_file(file));
    }
    tmp.as_file_mut()
        .flush()
        .map_err(io_error("writing a temporary file"))?;
    collect_sqlite(tmp.path(), file, cfg, stats, c)
}

/// The messages of the SQLite3 database at `db` (`shown` names it in errors).
fn collect_sqlite(
    db: &Path,
    shown: &Path,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    c: &mut Collected,
) -> Result<()> {
    use rusqlite::{Connection, OpenFlags};
    let bad = |what: String| bag_error(shown, format!("SQLite3 bag: {what}"));
    let sql = |e: rusqlite::Error| bad(e.to_string());
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let conn = Connection::open_with_flags(db, flags).map_err(sql)?;
    let tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
        .map_err(sql)?;
    for want in ["topics", "messages"] {
        if !tables.iter().any(|t| t == want) {
            return Err(bad(format!(
                "table '{want}' is missing, so this is not a rosbag2 file (tables there: {tables:?})"
            )));
        }
    }
    let mut topics = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics")
        .map_err(sql)?;
    let rows = topics
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
            ))
        })
        .map_err(sql)?;
    for row in rows {
        let (id, name, ty, format) = row.map_err(sql)?;
        c.channel(id as u64, ChannelInfo::new(&name, &ty, &format));
    }
    let mut messages = conn
        .prepare(
            "SELECT topic_id, timestamp, length(data), data FROM messages ORDER BY timestamp, id",
        )
        .map_err(sql)?;
    let mut rows = messages.query([]).map_err(sql)?;
    while let Some(row) = rows.next().map_err(sql)? {
        let (id, stamp, len): (i64, i64, i64) = (
            row.get(0).map_err(sql)?,
            row.get(1).map_err(sql)?,
            row.get(2).map_err(sql)?,
        );
        if len as u64 > cfg.max_input_bytes {
            return Err(Error::Limit {
                what: "bytes of one message",
                got: len as u64,
                limit: cfg.max_input_bytes,
                setting: "io.max_input_bytes",
            }
            .in_file(shown));
        }
        let data: Vec<u8> = row.get(3).map_err(sql)?;
        if !c.has_channel(id as u64) {
            return Err(bad(format!(
                "message {} names topic id {id}, which table 'topics' does not hold",
                c.messages
            )));
        }
        c.add(id as u64, stamp.max(0) as u64, data, stats, shown)?;
    }
    Ok(())
}

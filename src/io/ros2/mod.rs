//! ROS 2 bags in MCAP, ROS 2's default bag format: `sensor_msgs/msg/LaserScan` in CDR,
//! with each scan's pose from the transforms (`/tf`, `/tf_static`) or from a pose
//! topic (`nav_msgs/msg/Odometry`, `geometry_msgs/msg/PoseStamped` or
//! `PoseWithCovarianceStamped`). Read with the `mcap` crate (chunked or not, zstd, lz4
//! or uncompressed chunks, with or without the index); the messages are decoded by the
//! small CDR reader in [`cdr`], which checks each channel's schema name and message
//! encoding first.
//!
//! **Scan topic**: `io.scan_topic` (`--topic`), or else the only channel whose schema is
//! `sensor_msgs/msg/LaserScan`; with several the error lists them.
//!
//! **Poses**, `world_from_sensor` at the scan's header stamp, in the frame
//! `io.fixed_frame` (default `map`):
//! - with `io.pose_topic` (`--pose-topic`), the pose on that topic gives
//!   `fixed_from_base` (an Odometry's `child_frame_id`, or `io.base_frame`, default
//!   `base_link`, for PoseStamped), and the transforms give `base_from_sensor` (identity
//!   when the scan's frame is the base frame);
//! - else the transforms give the whole chain from the fixed frame to the scan's frame
//!   (through their common ancestor, so `map -> odom -> base_link -> laser` and a laser
//!   mounted on a static offset both work); when they never reach the scan's frame and
//!   the bag has exactly one Odometry topic, that topic is used as above.
//!
//! The map is in the frame the poses are in ([`LoadStats::frame`], named by every
//! output): the fixed frame with the transforms, the pose messages' `header.frame_id`
//! with a pose topic (an Odometry's `odom`: a map from odometry alone is an odometry
//! map, not a `map`-frame one).
//!
//! A cycle in the transforms (`/tf` holding both `map -> laser` and `laser -> map`)
//! above the fixed frame, a scan's frame or the pose topic's base frame is an error
//! naming the frames of the cycle and the topics of its transforms.
//!
//! Transforms on a topic named `/tf_static` (or ending in `tf_static`) hold for all time;
//! the others are time series per parent/child pair, looked up at the stamp: the sample
//! itself when the stamps are equal to the nanosecond, else translation and yaw
//! interpolated linearly (yaw the short way round) between the two nearest samples.
//! Scans outside an edge's time range are skipped and counted
//! (`skipped_messages["scans without a pose"]`). The maps are planar: of a 3-D transform
//! only x, y and the yaw are used. Every component of a transform's or pose's
//! translation and quaternion must be finite (tf2 refuses such input too): NaN or
//! infinity is an error naming the topic, the message index and the field, as a
//! non-finite pose is in a CARMEN log.
//!
//! **Ranges** (REP 117): finite values from `range_min` to `range_max` are returns,
//! `+inf` and values above `range_max` no-returns, NaN, `-inf` and values below
//! `range_min` say nothing; the readings dropped are counted by reason, and a bag
//! with no valid reading at all is an error that gives those counts (`+inf`, above
//! `range_max`, NaN, `-inf`, zero or negative, below `range_min`, scans with no ranges),
//! as a CARMEN log without one is. `angle_min` and `angle_max` must be finite and within
//! two turns (4 pi rad), `angle_increment` finite, non-zero and within one turn; else
//! the error names the topic, the message and the field. The beam count must match
//! `angle_min`, `angle_max` and `angle_increment` within one beam.
//!
//! **Damaged files**: a file cut short (a record running past the end) gives every
//! message before the cut and a warning in [`LoadStats::warnings`] with the byte offset
//! and the bytes lost (an error that says so when no scan came before the cut); any
//! other damage is an error naming the byte offset or the message. A file that ends
//! with its footer and the end magic is not cut short: there a record whose length runs
//! past the end is damage, an error naming the record's offset, the length it claims and
//! the file's length. The file is read record by record (`records.rs`): a record
//! longer than `io.max_input_bytes`, or a chunk that declares more uncompressed bytes,
//! is an error naming the setting, checked before anything is read into memory or
//! decompressed; the file as a whole has no bound. A chunk damaged inside (its decompression fails, its CRC does not
//! match, or a record in it claims more bytes than the chunk holds) is skipped with its
//! messages, counted in [`LoadStats::damaged_chunks`] and named in a warning with its
//! byte offset and what was wrong. The buffers for a chunk are bounded by its declared
//! uncompressed size (and `io.max_input_bytes`), never by a length read from inside it.
//!
//! **Writing** ([`write_bag`], `linemap convert`): a CARMEN log becomes a bag with the
//! scans on `/scan` (frame `laser`), `map -> base_link` on `/tf` at each scan's stamp and
//! `base_link -> laser` (identity) on `/tf_static`, with the ROS 2 schema texts, so any
//! ROS 2 tool reads it and linemap builds the same map from it as from the log. A scan
//! whose pose is not finite is an error, not written.

pub mod cdr;
mod chunk;
pub(crate) mod messages;
mod records;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use crate::error::{Error, Result};
use crate::io::{IoConfig, LoadStats};
use crate::scan::{NO_RETURN, Pose2, Scan};
use cdr::{LaserScan, Planar, StampedPose};
use mcap::records::Record;
use messages::{ChannelInfo, Collected, wire_of};
pub(crate) use records::read_full;
use records::{Top, TopRecords};

/// The MCAP magic bytes at the start of every file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Schema names read.
pub const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub const POSE_COV_STAMPED: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";

/// True when `buf` starts with the MCAP magic.
pub fn is_mcap(buf: &[u8]) -> bool {
    buf.starts_with(MAGIC)
}

pub(crate) fn bag_error(path: &Path, reason: String) -> Error {
    Error::Bag {
        reason,
        path: path.to_path_buf(),
    }
}

// ---------------------------------------------------------------------------------
// Planar transforms

fn compose(a: &Planar, b: &Planar) -> Planar {
    let (s, c) = a.yaw.sin_cos();
    Planar {
        x: a.x + c * b.x - s * b.y,
        y: a.y + s * b.x + c * b.y,
        yaw: a.yaw + b.yaw,
    }
}

fn inverse(a: &Planar) -> Planar {
    let (s, c) = a.yaw.sin_cos();
    Planar {
        x: -(c * a.x + s * a.y),
        y: -(-s * a.x + c * a.y),
        yaw: -a.yaw,
    }
}

const IDENTITY: Planar = Planar {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

/// A time series of planar poses, sorted by stamp (nanoseconds).
#[derive(Debug, Default, Clone)]
struct Series(Vec<(i64, Planar)>);

impl Series {
    fn sort(&mut self) {
        self.0.sort_by_key(|(t, _)| *t);
    }

    /// The pose at `t`: the sample with that stamp, or the interpolation between the
    /// two nearest; `None` outside the series' time range.
    fn at(&self, t: i64) -> Option<Planar> {
        let s = &self.0;
        let i = s.partition_point(|(ts, _)| *ts < t);
        if i < s.len() && s[i].0 == t {
            return Some(s[i].1);
        }
        if i == 0 || i == s.len() {
            return None;
        }
        let ((t0, a), (t1, b)) = (s[i - 1], s[i]);
        let f = (t - t0) as f64 / (t1 - t0) as f64;
        let dyaw = crate::geom::wrap_angle(b.yaw - a.yaw);
        Some(Planar {
            x: a.x + f * (b.x - a.x),
            y: a.y + f * (b.y - a.y),
            yaw: a.yaw + f * dyaw,
        })
    }
}

/// One parent/child edge of the transform tree.
#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    /// The topics the edge's transforms came from.
    topics: BTreeSet<String>,
    /// A static transform, or else the time series.
    fixed: Option<Planar>,
    series: Series,
}

/// The transform tree, child frame to its parent.
#[derive(Debug, Default)]
struct TfTree {
    edges: HashMap<String, Edge>,
}

/// Why a chain lookup failed.
enum Lookup {
    /// The frames are not connected.
    Unconnected,
    /// An edge has no sample around the stamp.
    OutOfRange,
}

fn trim(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

impl TfTree {
    fn add(
        &mut self,
        t: &cdr::TransformStamped,
        topic: &str,
        is_static: bool,
    ) -> std::result::Result<(), String> {
        let child = trim(&t.child_frame_id).to_string();
        let parent = trim(&t.header.frame_id).to_string();
        let e = self.edges.entry(child.clone()).or_insert_with(|| Edge {
            parent: parent.clone(),
            topics: BTreeSet::new(),
            fixed: None,
            series: Series::default(),
        });
        if e.parent != parent {
            return Err(format!(
                "frame '{child}' has two parents in the transforms: '{}' and '{parent}'",
                e.parent
            ));
        }
        if !e.topics.contains(topic) {
            e.topics.insert(topic.to_string());
        }
        if is_static {
            e.fixed = Some(t.transform);
        } else {
            e.series.0.push((t.header.stamp_ns, t.transform));
        }
        Ok(())
    }

    fn finish(&mut self) {
        for e in self.edges.values_mut() {
            e.series.sort();
        }
    }

    /// The frames from `frame` up to its root.
    fn up(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        while let Some(e) = self.edges.get(out.last().map_or("", |s| s.as_str())) {
            if out.contains(&e.parent) || out.len() > 1000 {
                break;
            }
            out.push(e.parent.clone());
        }
        out
    }

    /// The cycle above `frame`, if its parents lead back to a frame already passed: the
    /// frames of the cycle from parent to child, the first repeated at the end, and the
    /// topics of its transforms.
    fn cycle_above(&self, frame: &str) -> Option<(Vec<String>, BTreeSet<String>)> {
        let mut seen = vec![frame.to_string()];
        while let Some(e) = self.edges.get(seen.last().map_or("", |s| s.as_str())) {
            if let Some(k) = seen.iter().position(|f| f == &e.parent) {
                let mut cycle = seen[k..].to_vec();
                let topics = cycle
                    .iter()
                    .filter_map(|c| self.edges.get(c))
                    .flat_map(|e| e.topics.iter().cloned())
                    .collect();
                cycle.push(e.parent.clone());
                cycle.reverse();
                return Some((cycle, topics));
            }
            if seen.len() > 1000 {
                return None;
            }
            seen.push(e.parent.clone());
        }
        None
    }

    /// An error text for a cycle above any of `frames` (see [`TfTree::cycle_above`]).
    fn check_cycles(&self, frames: &[&str], fixed: &str) -> std::result::Result<(), String> {
        for frame in frames {
            let Some((cycle, topics)) = self.cycle_above(frame) else {
                continue;
            };
            let chain = cycle
                .iter()
                .map(|f| format!("'{f}'"))
                .collect::<Vec<_>>()
                .join(" -> ");
            let topics = topics.into_iter().collect::<Vec<_>>();
            let which = if topics.len() == 1 { "topic" } else { "topics" };
            return Err(format!(
                "{which} {}: the transforms form a cycle, {chain} (each frame the parent of \
                 the next), above the frame '{frame}', so the chain from the fixed frame \
                 '{fixed}' has no root; a transform tree has no cycles: drop one of these \
                 transforms",
                topics.join(", ")
            ));
        }
        Ok(())
    }

    /// `ancestor_from_frame` at `t` along the chain `up` (from `frame` to `ancestor`).
    fn down(&self, chain: &[String], t: i64) -> std::result::Result<Planar, Lookup> {
        let mut acc = IDENTITY;
        for child in chain.iter().rev().skip(1) {
            let e = &self.edges[child];
            let p = match e.fixed {
                Some(p) => p,
                None => e.series.at(t).ok_or(Lookup::OutOfRange)?,
            };
            acc = compose(&acc, &p);
        }
        Ok(acc)
    }

    /// `target_from_source` at `t`.
    fn lookup(&self, target: &str, source: &str, t: i64) -> std::result::Result<Planar, Lookup> {
        let (up_s, up_t) = (self.up(source), self.up(target));
        let Some(anc) = up_s.iter().find(|f| up_t.contains(f)) else {
            return Err(Lookup::Unconnected);
        };
        let cut = |v: &[String]| -> Vec<String> {
            let k = v.iter().position(|f| f == anc).unwrap_or(0);
            v[..=k].to_vec()
        };
        let anc_from_source = self.down(&cut(&up_s), t)?;
        let anc_from_target = self.down(&cut(&up_t), t)?;
        Ok(compose(&inverse(&anc_from_target), &anc_from_source))
    }

    fn connected(&self, a: &str, b: &str) -> bool {
        let up_a = self.up(a);
        self.up(b).iter().any(|f| up_a.contains(f))
    }

    fn frames(&self) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        for (c, e) in &self.edges {
            out.insert(c.clone());
            out.insert(e.parent.clone());
        }
        out
    }
}

// ---------------------------------------------------------------------------------
// Reading

/// The records of the data section, read one at a time (`records.rs`), sorted into
/// what the reader needs; damaged chunks skipped and counted, the cut noted.
fn collect<R: std::io::Read>(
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
fn read_chunk(record: &[u8], cfg: &IoConfig) -> std::result::Result<Vec<Record<'static>>, String> {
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

/// The scan topic `build` reads and why: `io.scan_topic` resolved as ROS resolves
/// names, else the only LaserScan topic.
pub(crate) fn scan_topic(c: &Collected, cfg: &IoConfig, path: &Path) -> Result<(String, String)> {
    let laser: Vec<&String> = c.scans.keys().collect();
    let (topic, why) = match &cfg.scan_topic {
        Some(t) => {
            let Some(info) = c.channel_of(t) else {
                let cut = c.cut_text().map(|t| format!("; {t}")).unwrap_or_default();
                return Err(bag_error(
                    path,
                    format!("no messages on topic {t} ({}){cut}", c.holdings()),
                ));
            };
            if info.schema != LASER_SCAN {
                return Err(bag_error(
                    path,
                    format!(
                        "topic {} has schema '{}', expected '{LASER_SCAN}' ({})",
                        info.topic,
                        info.type_name,
                        c.holdings()
                    ),
                ));
            }
            (info.topic.clone(), format!("named by --topic {t}"))
        }
        None => match laser.as_slice() {
            [one] => ((*one).clone(), format!("the only {LASER_SCAN} topic")),
            [] => {
                let reason = match c.cut_text() {
                    Some(cut) => format!(
                        "{cut}, before any complete {LASER_SCAN} message ({} messages read \
                         before the cut)",
                        c.messages
                    ),
                    None => format!(
                        "no {LASER_SCAN} messages in the bag ({} messages read{}; {})",
                        c.messages,
                        match c.damaged_chunks {
                            0 => String::new(),
                            n => format!(", {n} damaged chunks skipped"),
                        },
                        c.holdings()
                    ),
                };
                return Err(bag_error(path, reason));
            }
            many => {
                return Err(bag_error(
                    path,
                    format!("several {LASER_SCAN} topics: {many:?}; pick one with --topic"),
                ));
            }
        },
    };
    if let Some(info) = c.channel_of(&topic) {
        wire_of(info, path)?;
    }
    Ok((topic, why))
}

/// Where the poses come from.
enum Poses {
    Tf,
    Topic {
        topic: String,
        /// The frame the poses are in (the messages' `header.frame_id`).
        parent: String,
        base: String,
        series: Series,
    },
}

fn pose_series(
    c: &Collected,
    topic: &str,
    cfg: &IoConfig,
    path: &Path,
) -> Result<(String, String, Series)> {
    let info = c.channel_of(topic).ok_or_else(|| {
        bag_error(
            path,
            format!(
                "no pose messages on topic {topic} (pose topics: {:?}; {})",
                c.poses.keys().collect::<Vec<_>>(),
                c.holdings()
            ),
        )
    })?;
    let topic = info.topic.as_str();
    if ![ODOMETRY, POSE_STAMPED, POSE_COV_STAMPED].contains(&info.schema.as_str()) {
        return Err(bag_error(
            path,
            format!(
                "topic {topic} has schema '{}', expected {ODOMETRY}, {POSE_STAMPED} or {POSE_COV_STAMPED}",
                info.schema
            ),
        ));
    }
    let wire = wire_of(info, path)?;
    let mut series = Series::default();
    let mut frames: Option<(String, String)> = None;
    for (index, data) in c.poses.get(topic).map(Vec::as_slice).unwrap_or_default() {
        let decoded = if info.schema == ODOMETRY {
            cdr::decode_odometry_with(data, wire)
        } else {
            cdr::decode_pose_stamped_with(data, wire)
        };
        let p: StampedPose =
            decoded.map_err(|e| bag_error(path, format!("topic {topic}, message {index}: {e}")))?;
        let base = p
            .child_frame
            .as_deref()
            .map_or_else(|| cfg.base_frame.clone(), |f| trim(f).to_string());
        frames.get_or_insert((trim(&p.header.frame_id).to_string(), base));
        series.0.push((p.header.stamp_ns, p.pose));
    }
    series.sort();
    let (parent, base) =
        frames.ok_or_else(|| bag_error(path, format!("topic {topic} holds no poses")))?;
    Ok((parent, base, series))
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

fn read_from<R: std::io::Read>(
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

/// What a build reads from a recording, and why (`linemap info` prints it).
pub(crate) struct Plan {
    /// The scan topic.
    pub topic: String,
    /// Why that topic.
    pub topic_why: String,
    /// The transforms.
    tree: TfTree,
    /// The scans decoded, with their message index.
    decoded: Vec<(usize, LaserScan)>,
    /// The fixed frame.
    pub fixed: String,
    /// The first scan's frame.
    pub sensor_frame: String,
    /// Where the poses come from.
    poses: Poses,
    /// Frames already checked for cycles.
    checked: BTreeSet<String>,
}

impl Plan {
    /// Where the poses come from, in words.
    pub fn poses_text(&self, cfg: &IoConfig) -> String {
        match &self.poses {
            Poses::Tf => format!(
                "/tf and /tf_static: '{}' -> '{}' through the transform tree",
                self.fixed, self.sensor_frame
            ),
            Poses::Topic { topic, base, .. } => {
                let why = if cfg.pose_topic.is_some() {
                    "named by --pose-topic"
                } else {
                    "the only nav_msgs Odometry topic, as the transforms do not reach the scans' frame"
                };
                format!(
                    "pose topic {topic} ({why}) gives '{base}', the transforms '{base}' -> '{}'",
                    self.sensor_frame
                )
            }
        }
    }

    /// Every transform edge: parent, child, static, topics.
    pub fn edges(&self) -> Vec<(String, String, bool, Vec<String>)> {
        let mut out: Vec<_> = self
            .tree
            .edges
            .iter()
            .map(|(child, e)| {
                let topics = e.topics.iter().cloned().collect();
                (e.parent.clone(), child.clone(), e.fixed.is_some(), topics)
            })
            .collect();
        out.sort();
        out
    }

    fn no_cycle(&mut self, frame: &str, path: &Path) -> Result<()> {
        if self.checked.insert(frame.to_string()) {
            self.tree
                .check_cycles(&[frame], &self.fixed)
                .map_err(|e| bag_error(path, e))?;
        }
        Ok(())
    }
}

/// The transforms of a recording.
fn tf_tree(c: &Collected, path: &Path) -> Result<TfTree> {
    let mut tree = TfTree::default();
    for (t, index, data) in &c.tf {
        let info = c
            .channel_of(t)
            .ok_or_else(|| bag_error(path, format!("topic {t}")))?;
        let wire = wire_of(info, path)?;
        let is_static = t.trim_start_matches('/').ends_with("tf_static");
        let transforms = cdr::decode_tf_with(data, wire)
            .map_err(|e| bag_error(path, format!("topic {t}, message {index}: {e}")))?;
        for tr in &transforms {
            tree.add(tr, t, is_static)
                .map_err(|e| bag_error(path, format!("topic {t}, message {index}: {e}")))?;
        }
    }
    tree.finish();
    Ok(tree)
}

/// Picks the scan topic, decodes its scans and the transforms, and picks the poses
/// (see the module docs).
pub(crate) fn plan(c: &Collected, path: &Path, cfg: &IoConfig) -> Result<Plan> {
    let (topic, topic_why) = scan_topic(c, cfg, path)?;
    let tree = tf_tree(c, path)?;
    let wire = c
        .channel_of(&topic)
        .map_or(Ok(cdr::Wire::Cdr), |i| wire_of(i, path))?;
    let raw = c.scans.get(&topic).map(Vec::as_slice).unwrap_or_default();
    let mut decoded = Vec::with_capacity(raw.len());
    for (index, data) in raw {
        let s = LaserScan::decode_with(data, wire)
            .map_err(|e| bag_error(path, format!("topic {topic}, message {index}: {e}")))?;
        check_beams(&s, &topic, *index, cfg, path)?;
        decoded.push((*index, s));
    }
    let fixed = trim(&cfg.fixed_frame).to_string();
    let sensor_frame = decoded
        .first()
        .map(|(_, s)| trim(&s.header.frame_id).to_string())
        .unwrap_or_default();
    let mut plan = Plan {
        topic,
        topic_why,
        tree,
        decoded,
        fixed: fixed.clone(),
        sensor_frame: sensor_frame.clone(),
        poses: Poses::Tf,
        checked: BTreeSet::new(),
    };
    // A cycle makes the chains ambiguous (`up` stops where it closes): refused.
    plan.no_cycle(&fixed, path)?;
    plan.no_cycle(&sensor_frame, path)?;
    plan.poses = choose_poses(c, &plan.tree, &fixed, &sensor_frame, cfg, path)?;
    if let Poses::Topic { base, .. } = &plan.poses {
        let base = base.clone();
        plan.no_cycle(&base, path)?;
    }
    Ok(plan)
}

/// The poses' source: `io.pose_topic`, else the transforms when they reach the scans'
/// frame, else the only Odometry topic.
fn choose_poses(
    c: &Collected,
    tree: &TfTree,
    fixed: &str,
    sensor_frame: &str,
    cfg: &IoConfig,
    path: &Path,
) -> Result<Poses> {
    let poses = match &cfg.pose_topic {
        Some(t) => {
            let (parent, base, series) = pose_series(c, t, cfg, path)?;
            Poses::Topic {
                topic: t.clone(),
                parent,
                base,
                series,
            }
        }
        None if tree.connected(fixed, sensor_frame) => Poses::Tf,
        None => {
            let odom: Vec<&String> = c
                .poses
                .keys()
                .filter(|t| c.channel_of(t).is_some_and(|i| i.schema == ODOMETRY))
                .collect();
            match odom.as_slice() {
                [one] => {
                    let (parent, base, series) = pose_series(c, one, cfg, path)?;
                    Poses::Topic {
                        topic: (*one).clone(),
                        parent,
                        base,
                        series,
                    }
                }
                _ => {
                    return Err(bag_error(
                        path,
                        format!(
                            "the transforms never reach the scans' frame '{sensor_frame}' from the \
                             fixed frame '{fixed}' (frames in /tf and /tf_static: {:?}); set \
                             --fixed-frame, or name a pose topic with --pose-topic (pose topics: {:?})",
                            tree.frames(),
                            c.poses.keys().collect::<Vec<_>>()
                        ),
                    ));
                }
            }
        }
    };
    if let Poses::Topic {
        topic: pt, base, ..
    } = &poses
        && base != sensor_frame
        && !tree.connected(base, sensor_frame)
    {
        return Err(bag_error(
            path,
            format!(
                "pose topic {pt} gives the pose of '{base}', but no transform connects \
                 '{base}' to the scans' frame '{sensor_frame}' (frames in the transforms: {:?})",
                tree.frames()
            ),
        ));
    }
    Ok(poses)
}

/// A recording's messages as scans with their poses (see the module docs); `stats`
/// names the input and its format.
pub(crate) fn scans_from(
    c: &Collected,
    path: &Path,
    cfg: &IoConfig,
    mut stats: LoadStats,
) -> Result<(Vec<Scan>, LoadStats)> {
    let mut plan = plan(c, path, cfg)?;
    let decoded = std::mem::take(&mut plan.decoded);
    let (topic, fixed) = (plan.topic.clone(), plan.fixed.clone());
    stats.log_range_ns = c.log_range_ns;
    stats.frame = match &plan.poses {
        Poses::Tf => fixed.clone(),
        Poses::Topic { parent, .. } => parent.clone(),
    };
    let mut scans = Vec::with_capacity(decoded.len());
    let mut no_pose = 0u64;
    let mut why = Dropped::default();
    for (index, s) in decoded {
        let t = s.header.stamp_ns;
        let frame = trim(&s.header.frame_id);
        plan.no_cycle(frame, path)?;
        let pose = match &plan.poses {
            Poses::Tf => match plan.tree.lookup(&fixed, frame, t) {
                Ok(p) => Some(p),
                Err(Lookup::OutOfRange) => None,
                Err(Lookup::Unconnected) => {
                    return Err(bag_error(
                        path,
                        format!(
                            "topic {topic}: the transforms do not connect '{fixed}' to the frame '{frame}' of a scan"
                        ),
                    ));
                }
            },
            Poses::Topic { base, series, .. } => {
                let sensor = if base == frame {
                    Some(IDENTITY)
                } else {
                    plan.tree.lookup(base, frame, t).ok()
                };
                match (series.at(t), sensor) {
                    (Some(b), Some(o)) => Some(compose(&b, &o)),
                    _ => None,
                }
            }
        };
        let Some(pose) = pose else {
            no_pose += 1;
            continue;
        };
        // The transforms and poses read are finite (cdr checks each); composing or
        // interpolating huge ones can still overflow.
        if let Some((field, v)) = [("x", pose.x), ("y", pose.y), ("yaw", pose.yaw)]
            .into_iter()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(bag_error(
                path,
                format!(
                    "topic {topic}, message {index}: the scan's pose in '{fixed}' at stamp \
                     {t} ns has {field} = {v}, expected finite (the transforms or poses \
                     overflow)"
                ),
            ));
        }
        scans.push(to_scan(&s, pose, cfg, &mut stats, &mut why));
    }
    if no_pose > 0 {
        stats
            .skipped_messages
            .insert("scans without a pose".into(), no_pose);
        stats.warnings.push(format!(
            "{no_pose} scans on {topic} fall outside the poses' time range and were skipped"
        ));
    }
    if scans.is_empty() {
        return Err(Error::EmptyInput {
            reason: format!("no scan on {topic} has a pose ({no_pose} skipped)"),
            path: path.to_path_buf(),
        });
    }
    if stats.valid_points == 0 {
        return Err(Error::EmptyInput {
            reason: format!(
                "topic {topic}: no valid readings in {} scans ({} beams): {}",
                scans.len(),
                stats.beams,
                why.describe(cfg)
            ),
            path: path.to_path_buf(),
        });
    }
    stats.scans = scans.len() as u64;
    Ok((scans, stats))
}

use crate::io::{MAX_ANGLE_RAD, MAX_INCREMENT_RAD};

fn check_beams(
    s: &LaserScan,
    topic: &str,
    index: usize,
    cfg: &IoConfig,
    path: &Path,
) -> Result<()> {
    let n = s.ranges.len();
    let (lo, hi, inc) = (
        f64::from(s.angle_min),
        f64::from(s.angle_max),
        f64::from(s.angle_increment),
    );
    let fail = |what: String| bag_error(path, format!("topic {topic}, message {index}: {what}"));
    if n > cfg.max_beams_per_scan {
        return Err(fail(format!(
            "{n} ranges exceed io.max_beams_per_scan ({})",
            cfg.max_beams_per_scan
        )));
    }
    // Each angle by name: finite, within MAX_ANGLE_RAD, and the increment not zero and
    // at most a turn (REP 117 angles are in [-pi, pi]; some drivers use [0, 2 pi]).
    for (field, v, limit) in [
        ("angle_min", s.angle_min, MAX_ANGLE_RAD),
        ("angle_max", s.angle_max, MAX_ANGLE_RAD),
        ("angle_increment", s.angle_increment, MAX_INCREMENT_RAD),
    ] {
        if !v.is_finite() || f64::from(v).abs() > limit {
            return Err(fail(format!(
                "{field} = {v}: expected a finite angle within +-{limit:.3} rad"
            )));
        }
    }
    // One beam has no increment: a scan of one range from angle_min to angle_max =
    // angle_min may give 0 (linemap's own writer does, for FLASER's one-beam scans).
    if inc == 0.0 && !(n <= 1 && lo == hi) {
        return Err(fail(
            "angle_increment = 0: expected a non-zero increment".to_string(),
        ));
    }
    let expected = if inc == 0.0 {
        1.0
    } else {
        (hi - lo) / inc + 1.0
    };
    if n > 0 && (expected - n as f64).abs() > 1.5 {
        return Err(fail(format!(
            "{n} ranges, but angle_min {lo}, angle_max {hi} and angle_increment {inc} give {expected:.0} beams"
        )));
    }
    Ok(())
}

/// Readings of a bag dropped, by the REP 117 reason; summed into
/// [`LoadStats::dropped`] and named in the error when no reading is left.
#[derive(Debug, Default)]
struct Dropped {
    inf: u64,
    above_max: u64,
    above_user_max: u64,
    nan: u64,
    neg_inf: u64,
    non_positive: u64,
    below_min: u64,
    /// Scans with no ranges at all.
    empty_scans: u64,
}

impl Dropped {
    /// "30 +inf (no return), 2 NaN", the reasons that occur.
    fn describe(&self, cfg: &IoConfig) -> String {
        let user = cfg
            .max_range_m
            .map(|m| format!("at or above io.max_range_m ({m} m)"))
            .unwrap_or_default();
        let parts: Vec<String> = [
            (self.inf, "+inf (no return)"),
            (self.above_max, "above range_max (no return)"),
            (self.above_user_max, user.as_str()),
            (self.nan, "NaN"),
            (self.neg_inf, "-inf"),
            (self.non_positive, "zero or negative"),
            (self.below_min, "below range_min"),
            (self.empty_scans, "scans with no ranges"),
        ]
        .into_iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        if parts.is_empty() {
            "nothing dropped".into()
        } else {
            parts.join(", ")
        }
    }
}

fn to_scan(
    s: &LaserScan,
    pose: Planar,
    cfg: &IoConfig,
    stats: &mut LoadStats,
    why: &mut Dropped,
) -> Scan {
    let user_max = cfg.max_range_m.map(|m| m as f32);
    if s.ranges.is_empty() {
        why.empty_scans += 1;
    }
    let ranges_m: Vec<f32> = s
        .ranges
        .iter()
        .map(|&r| {
            if r.is_nan() || r == f32::NEG_INFINITY {
                stats.dropped.non_finite += 1;
                if r.is_nan() {
                    why.nan += 1;
                } else {
                    why.neg_inf += 1;
                }
                f32::NAN
            } else if r == f32::INFINITY || r > s.range_max || user_max.is_some_and(|m| r >= m) {
                stats.dropped.max_range += 1;
                if r == f32::INFINITY {
                    why.inf += 1;
                } else if r > s.range_max {
                    why.above_max += 1;
                } else {
                    why.above_user_max += 1;
                }
                NO_RETURN
            } else if r <= 0.0 || r < s.range_min {
                stats.dropped.non_positive += 1;
                if r <= 0.0 {
                    why.non_positive += 1;
                } else {
                    why.below_min += 1;
                }
                f32::NAN
            } else {
                stats.valid_points += 1;
                r
            }
        })
        .collect();
    stats.beams += ranges_m.len() as u64;
    Scan {
        stamp_s: s.header.stamp_s,
        world_from_sensor: Pose2 {
            x_m: pose.x,
            y_m: pose.y,
            theta_rad: pose.yaw,
        },
        angle_min_rad: f64::from(s.angle_min),
        angle_increment_rad: f64::from(s.angle_increment),
        ranges_m,
    }
}

// ---------------------------------------------------------------------------------
// Writing

/// Separator between the definitions of a `ros2msg` schema text.
const SEP: &str =
    "================================================================================\n";

const HEADER_DEF: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

/// The `ros2msg` schema text of `sensor_msgs/msg/LaserScan`.
pub fn laser_scan_schema() -> String {
    format!(
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
         float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
         float32[] ranges\nfloat32[] intensities\n{SEP}{HEADER_DEF}{SEP}{TIME_DEF}"
    )
}

/// The `ros2msg` schema text of `tf2_msgs/msg/TFMessage`.
pub fn tf_message_schema() -> String {
    format!(
        "geometry_msgs/TransformStamped[] transforms\n{SEP}MSG: geometry_msgs/TransformStamped\n\
         std_msgs/Header header\nstring child_frame_id\nTransform transform\n{SEP}\
         MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n{SEP}\
         MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n{SEP}\
         MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n\
         {SEP}{HEADER_DEF}{SEP}{TIME_DEF}"
    )
}

/// How [`write_bag`] writes.
#[derive(Debug, Clone)]
pub struct BagOptions {
    /// Chunk compression (`None`: uncompressed chunks).
    pub compression: Option<mcap::Compression>,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            compression: Some(mcap::Compression::Zstd),
        }
    }
}

/// An error of the `mcap` writer.
pub(crate) fn mcap_error(e: mcap::McapError) -> Error {
    Error::Bag {
        reason: format!("writing MCAP: {e}"),
        path: std::path::PathBuf::from("(in memory)"),
    }
}

/// A stamp in nanoseconds for MCAP's log time (0 for stamps before the epoch).
pub fn log_time_ns(t_s: f64) -> u64 {
    let (s, n) = cdr::to_stamp(t_s);
    (i64::from(s) * 1_000_000_000 + i64::from(n)).max(0) as u64
}

/// Writes `scans` as a ROS 2 bag (see the module docs): `/scan`, `/tf`, `/tf_static`.
/// Stamps that do not increase (logs without stamps, repeated stamps) are moved to one
/// nanosecond after the previous scan's, so each scan has its own transform.
pub fn write_bag(scans: &[Scan], opts: &BagOptions) -> Result<Vec<u8>> {
    let mut w = mcap::WriteOptions::new()
        .compression(opts.compression)
        .profile("ros2")
        .library(concat!("linemap ", env!("CARGO_PKG_VERSION")))
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(mcap_error)?;
    let scan_schema = w
        .add_schema(LASER_SCAN, "ros2msg", laser_scan_schema().as_bytes())
        .map_err(mcap_error)?;
    let tf_schema = w
        .add_schema(TF_MESSAGE, "ros2msg", tf_message_schema().as_bytes())
        .map_err(mcap_error)?;
    let none = BTreeMap::new();
    let scan_ch = w
        .add_channel(scan_schema, "/scan", "cdr", &none)
        .map_err(mcap_error)?;
    let tf_ch = w
        .add_channel(tf_schema, "/tf", "cdr", &none)
        .map_err(mcap_error)?;
    let static_ch = w
        .add_channel(tf_schema, "/tf_static", "cdr", &none)
        .map_err(mcap_error)?;
    let range_max = scans
        .iter()
        .flat_map(|s| s.ranges_m.iter())
        .filter(|r| r.is_finite())
        .fold(0f32, |a, &r| a.max(r))
        .max(1.0);
    let first_ns = scans.first().map_or(0, |s| log_time_ns(s.stamp_s));
    let mut last_ns: Option<u64> = None;
    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, t: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .map_err(mcap_error)
    };
    let header = |t_ns: u64, frame: &str| cdr::Header {
        stamp_s: t_ns as f64 * 1e-9,
        frame_id: frame.into(),
        stamp_ns: t_ns as i64,
    };
    let identity = cdr::TransformStamped {
        header: header(first_ns, "base_link"),
        child_frame_id: "laser".into(),
        transform: IDENTITY,
    };
    put(&mut w, static_ch, first_ns, &cdr::encode_tf(&[identity]))?;
    for (k, s) in scans.iter().enumerate() {
        let mut t = log_time_ns(s.stamp_s);
        if let Some(prev) = last_ns.filter(|&p| t <= p) {
            t = prev + 1;
        }
        last_ns = Some(t);
        let p = &s.world_from_sensor;
        if let Some((field, v)) = p.non_finite() {
            return Err(Error::Bag {
                reason: format!(
                    "writing MCAP: scan {k}: pose {field} = {v}, expected finite (not written)"
                ),
                path: std::path::PathBuf::from("(in memory)"),
            });
        }
        let tf = cdr::TransformStamped {
            header: header(t, "map"),
            child_frame_id: "base_link".into(),
            transform: Planar {
                x: p.x_m,
                y: p.y_m,
                yaw: p.theta_rad,
            },
        };
        put(&mut w, tf_ch, t, &cdr::encode_tf(&[tf]))?;
        let n = s.ranges_m.len();
        let msg = LaserScan {
            header: header(t, "laser"),
            angle_min: s.angle_min_rad as f32,
            angle_max: (s.angle_min_rad + n.saturating_sub(1) as f64 * s.angle_increment_rad)
                as f32,
            angle_increment: s.angle_increment_rad as f32,
            range_min: 0.0,
            range_max,
            ranges: s.ranges_m.clone(),
        };
        put(&mut w, scan_ch, t, &msg.encode())?;
    }
    w.finish().map_err(mcap_error)?;
    Ok(w.into_inner().into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_interpolates_and_refuses_outside() {
        let mut s = Series::default();
        s.0.push((
            10,
            Planar {
                x: 0.0,
                y: 0.0,
                yaw: 3.0,
            },
        ));
        s.0.push((
            20,
            Planar {
                x: 1.0,
                y: 2.0,
                yaw: -3.0,
            },
        ));
        s.sort();
        let m = s.at(15).unwrap();
        assert!((m.x - 0.5).abs() < 1e-12 && (m.y - 1.0).abs() < 1e-12);
        // Yaw the short way round: 3.0 -> -3.0 passes through pi.
        assert!(
            (crate::geom::wrap_angle(m.yaw) - std::f64::consts::PI).abs() < 1e-9
                || (crate::geom::wrap_angle(m.yaw) + std::f64::consts::PI).abs() < 1e-9
        );
        assert_eq!(s.at(10).unwrap().yaw, 3.0);
        assert!(s.at(9).is_none() && s.at(21).is_none());
    }

    #[test]
    fn chains_compose_through_the_common_ancestor() {
        let mut tree = TfTree::default();
        let tr = |parent: &str, child: &str, x: f64, yaw: f64| cdr::TransformStamped {
            header: cdr::Header {
                stamp_s: 0.0,
                frame_id: parent.into(),
                stamp_ns: 0,
            },
            child_frame_id: child.into(),
            transform: Planar { x, y: 0.0, yaw },
        };
        tree.add(
            &tr("map", "odom", 1.0, std::f64::consts::FRAC_PI_2),
            "/tf_static",
            true,
        )
        .unwrap();
        tree.add(&tr("odom", "base_link", 2.0, 0.0), "/tf_static", true)
            .unwrap();
        tree.add(&tr("base_link", "laser", 0.5, 0.0), "/tf_static", true)
            .unwrap();
        tree.finish();
        let p = tree.lookup("map", "laser", 0).ok().unwrap();
        assert!(
            (p.x - 1.0).abs() < 1e-12 && (p.y - 2.5).abs() < 1e-12,
            "{p:?}"
        );
        // The other way round is the inverse.
        let q = tree.lookup("laser", "map", 0).ok().unwrap();
        let id = compose(&p, &q);
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.yaw.abs() < 1e-12);
        assert!(
            tree.add(&tr("world", "odom", 0.0, 0.0), "/tf_static", true)
                .is_err()
        );
        assert!(!tree.connected("map", "camera"));
    }
}

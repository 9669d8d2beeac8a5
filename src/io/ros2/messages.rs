//! The messages of a bag, whatever its storage: what every reader (MCAP, rosbag2's
//! SQLite3, ROS 1 bags, split bags of several files) hands to the scan and pose
//! handling of [`super`]. Each reader registers its channels (a topic, its message type,
//! its serialisation) under an id of its own and adds the messages in file order with
//! their log time; only the messages linemap reads (LaserScan, transforms, poses) are
//! kept, the rest are counted per channel (for `linemap info` and the report).
//!
//! **Type names**: ROS 1 writes `sensor_msgs/LaserScan`, ROS 2 `sensor_msgs/msg/LaserScan`;
//! both are read as the ROS 2 name, and ROS 1's `tf/tfMessage` (the layout of
//! `tf2_msgs/TFMessage`) as `tf2_msgs/msg/TFMessage`. The type as the bag wrote it is
//! kept for display.
//!
//! **Topic names** resolve as ROS resolves a relative name in the root namespace: `scan`
//! names `/scan` (and `/scan` a bag's `scan`, as some writers store names without the
//! slash); an exact match wins.
//!
//! **Message compression** (rosbag2's `compression_mode: MESSAGE`): each message's data
//! is a zstd frame of the serialised message; it is decompressed here, bounded by
//! `io.max_input_bytes`, when the bag says so or, for a file given alone, when a message
//! of a type linemap reads starts with zstd's magic (no CDR or ROS 1 message does: CDR
//! starts `00 00` or `00 01`, and ROS 1's header `seq` would have to be 4,247,762,216).

use std::collections::BTreeMap;
use std::path::Path;

use super::cdr::Wire;
use super::{LASER_SCAN, ODOMETRY, POSE_COV_STAMPED, POSE_STAMPED, TF_MESSAGE, bag_error};
use crate::error::Result;
use crate::io::LoadStats;

/// zstd's frame magic, as the first bytes of a message or a file.
pub const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// One channel (MCAP), topic (SQLite3) or connection (ROS 1).
#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    /// The topic as the bag names it.
    pub topic: String,
    /// The message type as read (the ROS 2 name, see the module docs).
    pub schema: String,
    /// The message type as the bag wrote it.
    pub type_name: String,
    /// The serialisation as the bag names it (`cdr`, `ros1`).
    pub encoding: String,
}

impl ChannelInfo {
    /// A channel with its type name read as the ROS 2 name.
    pub fn new(topic: &str, type_name: &str, encoding: &str) -> ChannelInfo {
        ChannelInfo {
            topic: topic.to_string(),
            schema: ros2_type(type_name),
            type_name: type_name.to_string(),
            encoding: encoding.to_string(),
        }
    }
}

/// `pkg/Type` (ROS 1) as `pkg/msg/Type`; `tf/tfMessage` as `tf2_msgs/msg/TFMessage`.
pub fn ros2_type(name: &str) -> String {
    if name == "tf/tfMessage" || name == "tf2_msgs/TFMessage" {
        return TF_MESSAGE.to_string();
    }
    match name.split_once('/') {
        Some((pkg, ty)) if !ty.contains('/') => format!("{pkg}/msg/{ty}"),
        _ => name.to_string(),
    }
}

/// The messages of one recording (see the module docs).
#[derive(Default)]
pub(crate) struct Collected {
    /// Channels by the reader's id (see [`Collected::next_file`]).
    pub channels: BTreeMap<u64, ChannelInfo>,
    /// Messages per channel id, of every type.
    pub counts: BTreeMap<u64, u64>,
    /// LaserScan messages by topic: the message index and the data.
    pub scans: BTreeMap<String, Vec<(usize, Vec<u8>)>>,
    /// Pose messages by topic.
    pub poses: BTreeMap<String, Vec<(usize, Vec<u8>)>>,
    /// Transform messages: topic, message index, data.
    pub tf: Vec<(String, usize, Vec<u8>)>,
    /// Messages read.
    pub messages: usize,
    /// Where the file was cut short and its length.
    pub cut: Option<(usize, usize)>,
    /// Chunks skipped as damaged.
    pub damaged_chunks: u64,
    /// The earliest and latest log time, nanoseconds.
    pub log_range_ns: Option<(u64, u64)>,
    /// Each message's data is a zstd frame (rosbag2's MESSAGE compression).
    pub message_zstd: bool,
    /// Added to every channel id of the file being read, so the ids of the files of a
    /// split bag stay apart.
    pub id_base: u64,
    /// `io.max_input_bytes`, the bound on one decompressed message.
    pub max_bytes: u64,
}

impl Collected {
    /// An empty recording whose messages are bounded by `max_bytes`.
    pub fn new(max_bytes: u64) -> Collected {
        Collected {
            max_bytes,
            ..Collected::default()
        }
    }

    /// The next file of a split bag: its channel ids get their own range.
    pub fn next_file(&mut self) {
        let top = self.channels.keys().next_back().map_or(0, |k| k + 1);
        self.id_base = self.id_base.max(top).next_multiple_of(1 << 32);
    }

    /// "the file is cut short at byte N of M (K bytes lost)", when it was.
    pub fn cut_text(&self) -> Option<String> {
        self.cut.map(|(at, len)| {
            format!(
                "the file is cut short at byte {at} of {len} ({} bytes lost)",
                len - at
            )
        })
    }

    /// Registers channel `id` of the current file (a later registration of the same id
    /// is ignored, as MCAP repeats its channels in the summary).
    pub fn channel(&mut self, id: u64, info: ChannelInfo) {
        self.channels.entry(self.id_base + id).or_insert(info);
    }

    /// True when channel `id` of the current file is known.
    pub fn has_channel(&self, id: u64) -> bool {
        self.channels.contains_key(&(self.id_base + id))
    }

    /// Adds one message of channel `id` (registered before) of the current file, logged
    /// at `log_time_ns`. An error names the message when its compressed data cannot be
    /// decompressed within the bound.
    pub fn add(
        &mut self,
        id: u64,
        log_time_ns: u64,
        data: Vec<u8>,
        stats: &mut LoadStats,
        path: &Path,
    ) -> Result<()> {
        let index = self.messages;
        self.messages += 1;
        let key = self.id_base + id;
        *self.counts.entry(key).or_default() += 1;
        self.log_range_ns = Some(match self.log_range_ns {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        let Some(info) = self.channels.get(&key) else {
            return Err(bag_error(
                path,
                format!("message {index} is on channel {id}, which the file never defines"),
            ));
        };
        let kind = info.schema.as_str();
        let read = [
            LASER_SCAN,
            TF_MESSAGE,
            ODOMETRY,
            POSE_STAMPED,
            POSE_COV_STAMPED,
        ];
        if !read.contains(&kind) {
            *stats
                .skipped_messages
                .entry(info.topic.clone())
                .or_default() += 1;
            return Ok(());
        }
        let data = if self.message_zstd || data.starts_with(&ZSTD_MAGIC) {
            unzstd(&data, self.max_bytes).map_err(|e| {
                bag_error(
                    path,
                    format!(
                        "topic {}, message {index}: its zstd-compressed data (rosbag2's \
                         MESSAGE compression) {e}",
                        info.topic
                    ),
                )
            })?
        } else {
            data
        };
        let topic = info.topic.clone();
        match kind {
            LASER_SCAN => self.scans.entry(topic).or_default().push((index, data)),
            TF_MESSAGE => self.tf.push((topic, index, data)),
            _ => self.poses.entry(topic).or_default().push((index, data)),
        }
        Ok(())
    }

    /// The channel of `topic`, resolved as ROS resolves names (see the module docs).
    pub fn channel_of(&self, topic: &str) -> Option<&ChannelInfo> {
        let exact = self.channels.values().find(|i| i.topic == topic);
        exact.or_else(|| {
            let bare = topic.trim_start_matches('/');
            self.channels
                .values()
                .find(|i| i.topic.trim_start_matches('/') == bare)
        })
    }

    /// Messages per topic, with its type as written: `(topic, type, encoding, count)`,
    /// sorted by topic.
    pub fn topics(&self) -> Vec<(String, String, String, u64)> {
        let mut by: BTreeMap<(String, String, String), u64> = BTreeMap::new();
        for (id, info) in &self.channels {
            let key = (
                info.topic.clone(),
                info.type_name.clone(),
                info.encoding.clone(),
            );
            *by.entry(key).or_default() += self.counts.get(id).copied().unwrap_or(0);
        }
        by.into_iter()
            .map(|((t, ty, e), n)| (t, ty, e, n))
            .collect()
    }

    /// "the bag holds /scan (sensor_msgs/msg/LaserScan, 300 messages), ...", for errors.
    pub fn holdings(&self) -> String {
        let topics = self.topics();
        if topics.is_empty() {
            return "the bag holds no topics".into();
        }
        let list: Vec<String> = topics
            .iter()
            .map(|(t, ty, _, n)| format!("{t} ({ty}, {n} messages)"))
            .collect();
        format!("the bag holds {}", list.join(", "))
    }
}

/// The wire format of a channel's messages, or an error naming the topic.
pub(crate) fn wire_of(info: &ChannelInfo, path: &Path) -> Result<Wire> {
    match info.encoding.as_str() {
        "cdr" => Ok(Wire::Cdr),
        "ros1" => Ok(Wire::Ros1),
        other => Err(bag_error(
            path,
            format!(
                "topic {}: message encoding '{other}' is not supported (expected 'cdr', ROS \
                 2's, or 'ros1')",
                info.topic
            ),
        )),
    }
}

/// Decompresses one zstd stream, refusing more than `max_bytes` of output.
pub fn unzstd(data: &[u8], max_bytes: u64) -> std::result::Result<Vec<u8>, String> {
    use std::io::Read;
    let decoder = zstd::stream::read::Decoder::new(data).map_err(|e| format!("failed: {e}"))?;
    let mut out = Vec::new();
    decoder
        .take(max_bytes.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| format!("cannot be decompressed: {e}"))?;
    if out.len() as u64 > max_bytes {
        return Err(format!(
            "decompresses to more than io.max_input_bytes ({max_bytes} bytes)"
        ));
    }
    Ok(out)
}

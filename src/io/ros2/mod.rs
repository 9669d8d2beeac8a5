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
//! The map is in the frame the poses are in ([`LoadStats::frame`](crate::io::LoadStats::frame), named by every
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
//! message before the cut and a warning in [`LoadStats::warnings`](crate::io::LoadStats::warnings) with the byte offset
//! and the bytes lost (an error that says so when no scan came before the cut); any
//! other damage is an error naming the byte offset or the message. A file that ends
//! with its footer and the end magic is not cut short: there a record whose length runs
//! past the end is damage, an error naming the record's offset, the length it claims and
//! the file's length. The file is read record by record (`records.rs`): a record
//! longer than `io.max_input_bytes`, or a chunk that declares more uncompressed bytes,
//! is an error naming the setting, checked before anything is read into memory or
//! decompressed; the file as a whole has no bound. A chunk damaged inside (its decompression fails, its CRC does not
//! match, or a record in it claims more bytes than the chunk holds) is skipped with its
//! messages, counted in [`LoadStats::damaged_chunks`](crate::io::LoadStats::damaged_chunks) and named in a warning with its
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
mod plan;
mod read;
mod records;
mod tf;
mod write;

use std::path::Path;

use crate::error::Error;
pub(crate) use plan::{plan, scans_from};
pub(crate) use read::{collect_alone, collect_file, collect_stream};
pub use read::{read, read_file};
pub(crate) use records::read_full;
pub(crate) use write::mcap_error;
pub use write::{BagOptions, laser_scan_schema, log_time_ns, tf_message_schema, write_bag};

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

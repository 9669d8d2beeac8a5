//! Writing a bag ([`write_bag`], `linemap convert`): scans on `/scan`, their poses on
//! `/tf` and the laser's mount on `/tf_static`, with the ROS 2 schema texts (see the
//! module docs of [`super`]).

use std::collections::BTreeMap;

use super::cdr::{self, LaserScan, Planar};
use super::tf::IDENTITY;
use super::{LASER_SCAN, TF_MESSAGE};
use crate::error::{Error, Result};
use crate::scan::Scan;

/// Separator between the definitions of a `ros2msg` schema text.
pub(super) const SEP: &str =
    "================================================================================\n";

pub(super) const HEADER_DEF: &str =
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
pub(super) const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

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

//! A small CDR (OMG Common Data Representation, XCDR1) decoder and encoder for the few
//! ROS 2 messages linemap reads and writes. ROS 2's default middleware serialises a
//! message as a 4-byte encapsulation header (`00 01 00 00` little endian, `00 00 00 00`
//! big endian) followed by the fields in declaration order; every primitive is aligned
//! to its own size counted from the end of that header, strings are a `u32` length
//! (with the terminating NUL) and the bytes, sequences a `u32` count and the elements,
//! fixed arrays the elements only. The layouts below follow the ROS 2 message
//! definitions (`sensor_msgs/msg/LaserScan`, `tf2_msgs/msg/TFMessage`,
//! `nav_msgs/msg/Odometry`, `geometry_msgs/msg/PoseStamped` and
//! `PoseWithCovarianceStamped`).

/// A decoding failure: what was expected and at which byte of the message.
#[derive(Debug, Clone, PartialEq)]
pub struct CdrError {
    /// Byte offset in the message (the encapsulation header included).
    pub offset: usize,
    /// What was being read.
    pub what: String,
}

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "byte {}: {}", self.offset, self.what)
    }
}

type CdrResult<T> = std::result::Result<T, CdrError>;

/// Reads CDR fields from one message.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    little: bool,
    /// ROS 1 serialisation (see [`Wire::Ros1`]): no header, no alignment.
    ros1: bool,
}

/// How a message is serialised: ROS 2's CDR, or ROS 1's own format (the fields in
/// declaration order, little endian, packed without alignment or encapsulation header,
/// strings a `u32` length and the bytes without a NUL, `std_msgs/Header` with a `u32 seq`
/// before the stamp, and the stamp's seconds unsigned). The message layouts linemap
/// reads are otherwise the same in both (`tf/tfMessage` is `tf2_msgs/TFMessage`'s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    /// CDR (ROS 2, MCAP message encoding `cdr`).
    Cdr,
    /// ROS 1 (a ROS 1 bag, MCAP message encoding `ros1`).
    Ros1,
}

/// Offset of the first field: the 4-byte encapsulation header.
const ORIGIN: usize = 4;

impl<'a> Reader<'a> {
    /// Checks the encapsulation header (plain CDR, either byte order).
    pub fn new(buf: &'a [u8]) -> CdrResult<Self> {
        if buf.len() < ORIGIN {
            return Err(CdrError {
                offset: 0,
                what: format!("a 4-byte CDR encapsulation header, got {} bytes", buf.len()),
            });
        }
        let little = match (buf[0], buf[1]) {
            (0, 1) => true,
            (0, 0) => false,
            (a, b) => {
                return Err(CdrError {
                    offset: 0,
                    what: format!(
                        "encapsulation CDR_LE (00 01) or CDR_BE (00 00), got {a:02x} {b:02x}"
                    ),
                });
            }
        };
        Ok(Reader {
            buf,
            pos: ORIGIN,
            little,
            ros1: false,
        })
    }

    /// A reader of `buf` serialised as `wire` says (CDR checks its header).
    pub fn with(buf: &'a [u8], wire: Wire) -> CdrResult<Self> {
        match wire {
            Wire::Cdr => Self::new(buf),
            Wire::Ros1 => Ok(Reader {
                buf,
                pos: 0,
                little: true,
                ros1: true,
            }),
        }
    }

    fn take(&mut self, n: usize, what: &str) -> CdrResult<&'a [u8]> {
        let align = n.min(8);
        let pad = if self.ros1 {
            0
        } else {
            (align - (self.pos - ORIGIN) % align) % align
        };
        let start = self.pos + pad;
        let end = start.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                self.pos = end;
                Ok(&self.buf[start..end])
            }
            None => Err(CdrError {
                offset: self.pos,
                what: format!(
                    "{what} ({n} bytes), but the message ends at byte {}",
                    self.buf.len()
                ),
            }),
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> CdrResult<u32> {
        let b: [u8; 4] = self.take(4, what)?.try_into().unwrap_or([0; 4]);
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> CdrResult<i32> {
        Ok(self.u32(what)? as i32)
    }

    /// A `float32`.
    pub fn f32(&mut self, what: &str) -> CdrResult<f32> {
        Ok(f32::from_bits(self.u32(what)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> CdrResult<f64> {
        let b: [u8; 8] = self.take(8, what)?.try_into().unwrap_or([0; 8]);
        Ok(f64::from_bits(if self.little {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        }))
    }

    /// A `float64` that must be finite (a pose component): NaN or infinity is an error
    /// at the value's offset.
    pub fn finite_f64(&mut self, what: &str) -> CdrResult<f64> {
        let v = self.f64(what)?;
        if v.is_finite() {
            return Ok(v);
        }
        Err(CdrError {
            offset: self.pos - 8,
            what: format!("{what}: expected a finite number, got {v}"),
        })
    }

    /// A `string` (UTF-8, the terminating NUL dropped).
    pub fn string(&mut self, what: &str) -> CdrResult<String> {
        let at = self.pos;
        let n = self.u32(what)? as usize;
        let bytes = self.take_bytes(n, what)?;
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(bytes.to_vec()).map_err(|_| CdrError {
            offset: at,
            what: format!("{what}: a UTF-8 string"),
        })
    }

    fn take_bytes(&mut self, n: usize, what: &str) -> CdrResult<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(CdrError {
                offset: self.pos,
                what: format!(
                    "{what}: {n} bytes, but the message ends at byte {}",
                    self.buf.len()
                ),
            }),
        }
    }

    /// A `sequence<float32>`; its count is checked against the bytes left before
    /// anything is allocated.
    pub fn f32_seq(&mut self, what: &str) -> CdrResult<Vec<f32>> {
        let at = self.pos;
        let n = self.u32(what)? as usize;
        if n > (self.buf.len() - self.pos) / 4 {
            return Err(CdrError {
                offset: at,
                what: format!(
                    "{what}: {n} float32 values, but only {} bytes are left",
                    self.buf.len() - self.pos
                ),
            });
        }
        (0..n).map(|_| self.f32(what)).collect()
    }

    /// A sequence count, checked against the bytes left (each element takes at least
    /// `min_element_bytes`).
    pub fn count(&mut self, what: &str, min_element_bytes: usize) -> CdrResult<usize> {
        let at = self.pos;
        let n = self.u32(what)? as usize;
        if n > (self.buf.len() - self.pos) / min_element_bytes.max(1) {
            return Err(CdrError {
                offset: at,
                what: format!("{what}: {n} elements do not fit in the message"),
            });
        }
        Ok(n)
    }
}

/// Writes CDR fields (little endian) into one message.
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Self::new()
    }
}

impl Writer {
    /// A message with the CDR_LE encapsulation header.
    pub fn new() -> Self {
        Writer {
            buf: vec![0, 1, 0, 0],
        }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - ORIGIN).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `sequence<uint8>`.
    pub fn bytes(&mut self, v: &[u8]) {
        self.u32(v.len() as u32);
        self.buf.extend_from_slice(v);
    }

    /// Room for `n` more bytes.
    pub fn reserve(&mut self, n: usize) {
        self.buf.reserve(n);
    }

    /// A `sequence<float32>`.
    pub fn f32_seq(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f32(x);
        }
    }

    /// The message bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// `builtin_interfaces/msg/Time` as seconds.
pub fn stamp_s(sec: i32, nanosec: u32) -> f64 {
    f64::from(sec) + f64::from(nanosec) * 1e-9
}

/// Seconds as `builtin_interfaces/msg/Time` (`sec`, `nanosec`), rounded to the nearest
/// nanosecond.
pub fn to_stamp(t_s: f64) -> (i32, u32) {
    let ns = (t_s * 1e9).round();
    let sec = (ns / 1e9).floor();
    let nanosec = (ns - sec * 1e9).clamp(0.0, 999_999_999.0);
    (sec as i32, nanosec as u32)
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Stamp, seconds.
    pub stamp_s: f64,
    /// Frame id.
    pub frame_id: String,
    /// The stamp as sent, nanoseconds since the epoch (exact, for matching stamps).
    pub stamp_ns: i64,
}

fn header(r: &mut Reader) -> CdrResult<Header> {
    if r.ros1 {
        let _seq = r.u32("header.seq")?;
        let sec = r.u32("header.stamp.secs")?;
        let nanosec = r.u32("header.stamp.nsecs")?;
        let frame_id = r.string("header.frame_id")?;
        return Ok(Header {
            stamp_s: sec as f64 + f64::from(nanosec) * 1e-9,
            frame_id,
            stamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
        });
    }
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok(Header {
        stamp_s: stamp_s(sec, nanosec),
        frame_id,
        stamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
    })
}

/// Writes the header with its exact nanosecond stamp (`stamp_ns`; `stamp_s` is not
/// read, so stamps one nanosecond apart stay apart).
pub fn write_header(w: &mut Writer, h: &Header) {
    let sec = h.stamp_ns.div_euclid(1_000_000_000);
    let nanosec = h.stamp_ns.rem_euclid(1_000_000_000);
    w.i32(sec.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32);
    w.u32(nanosec as u32);
    w.string(&h.frame_id);
}

/// `sensor_msgs/msg/LaserScan`.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserScan {
    /// Stamp and sensor frame.
    pub header: Header,
    /// Angle of the first beam, radians.
    pub angle_min: f32,
    /// Angle of the last beam, radians.
    pub angle_max: f32,
    /// Angle between beams, radians.
    pub angle_increment: f32,
    /// Smallest valid range, metres.
    pub range_min: f32,
    /// Largest valid range, metres.
    pub range_max: f32,
    /// Ranges, metres.
    pub ranges: Vec<f32>,
}

impl LaserScan {
    /// Decodes one message.
    pub fn decode(buf: &[u8]) -> CdrResult<LaserScan> {
        Self::decode_with(buf, Wire::Cdr)
    }

    /// Decodes one message serialised as `wire` says.
    pub fn decode_with(buf: &[u8], wire: Wire) -> CdrResult<LaserScan> {
        let mut r = Reader::with(buf, wire)?;
        let header = header(&mut r)?;
        let angle_min = r.f32("angle_min")?;
        let angle_max = r.f32("angle_max")?;
        let angle_increment = r.f32("angle_increment")?;
        let _time_increment = r.f32("time_increment")?;
        let _scan_time = r.f32("scan_time")?;
        let range_min = r.f32("range_min")?;
        let range_max = r.f32("range_max")?;
        let ranges = r.f32_seq("ranges")?;
        let _intensities = r.f32_seq("intensities")?;
        Ok(LaserScan {
            header,
            angle_min,
            angle_max,
            angle_increment,
            range_min,
            range_max,
            ranges,
        })
    }

    /// Encodes the message (no intensities).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        write_header(&mut w, &self.header);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            0.0,
            0.0,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32_seq(&self.ranges);
        w.f32_seq(&[]);
        w.finish()
    }
}

/// A planar transform or pose: translation and yaw (the heading about z); the z
/// translation, roll and pitch of a 3-D transform are dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planar {
    /// Translation x, metres.
    pub x: f64,
    /// Translation y, metres.
    pub y: f64,
    /// Yaw, radians.
    pub yaw: f64,
}

/// Yaw of the quaternion `(x, y, z, w)`.
pub fn yaw_of(x: f64, y: f64, z: f64, w: f64) -> f64 {
    if x == 0.0 && y == 0.0 {
        // A rotation about z only (every planar robot's): the half angle directly, the
        // wrap into (-pi, pi] after.
        crate::geom::wrap_angle(2.0 * z.atan2(w))
    } else {
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// A `geometry_msgs/msg/Pose` or `Transform`: the translation (`position`) under
/// `translation`, the quaternion under `rotation`. Every component must be finite, as
/// tf2 itself requires of a transform (`TF_NAN_INPUT`): a NaN or infinite one is an
/// error naming the field, not a pose that silently loses its scan.
fn pose(r: &mut Reader, translation: &str, rotation: &str) -> CdrResult<Planar> {
    let x = r.finite_f64(&format!("{translation}.x"))?;
    let y = r.finite_f64(&format!("{translation}.y"))?;
    let _z = r.finite_f64(&format!("{translation}.z"))?;
    let qx = r.finite_f64(&format!("{rotation}.x"))?;
    let qy = r.finite_f64(&format!("{rotation}.y"))?;
    let qz = r.finite_f64(&format!("{rotation}.z"))?;
    let qw = r.finite_f64(&format!("{rotation}.w"))?;
    Ok(Planar {
        x,
        y,
        yaw: yaw_of(qx, qy, qz, qw),
    })
}

/// The quaternion `(0, 0, z, w)` of a yaw. Among the quaternions within a few units in
/// the last place of `(sin(yaw/2), cos(yaw/2))` it takes one whose [`yaw_of`] is `yaw`
/// bit for bit when there is one (for yaws in `(-pi, pi]` there nearly always is), so a
/// pose written and read back is the same pose and a log and its bag give the same map.
pub fn yaw_quaternion(yaw: f64) -> (f64, f64) {
    let (z, w) = (0.5 * yaw).sin_cos();
    let nudge = |v: f64, k: i64| {
        if v == 0.0 || !v.is_finite() {
            v
        } else {
            f64::from_bits((v.to_bits() as i64 + k) as u64)
        }
    };
    for dz in [0, -1, 1, -2, 2, -3, 3] {
        for dw in [0, -1, 1, -2, 2, -3, 3] {
            let (qz, qw) = (nudge(z, dz), nudge(w, dw));
            if yaw_of(0.0, 0.0, qz, qw) == yaw {
                return (qz, qw);
            }
        }
    }
    (z, w)
}

/// Writes `geometry_msgs/msg/Pose` (z = 0, a rotation about z by the yaw).
pub fn write_pose(w: &mut Writer, p: &Planar) {
    w.f64(p.x);
    w.f64(p.y);
    w.f64(0.0);
    let (qz, qw) = yaw_quaternion(p.yaw);
    for v in [0.0, 0.0, qz, qw] {
        w.f64(v);
    }
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Planar,
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
pub fn decode_tf(buf: &[u8]) -> CdrResult<Vec<TransformStamped>> {
    decode_tf_with(buf, Wire::Cdr)
}

/// Decodes a `tf2_msgs/msg/TFMessage` (or ROS 1's `tf/tfMessage`) serialised as `wire`
/// says.
pub fn decode_tf_with(buf: &[u8], wire: Wire) -> CdrResult<Vec<TransformStamped>> {
    let mut r = Reader::with(buf, wire)?;
    // Each transform takes at least 8 (stamp) + 4 + 4 (two strings) + 56 bytes.
    let n = r.count("transforms", 72)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = header(&mut r)?;
        let child_frame_id = r.string("child_frame_id")?;
        let transform = pose(&mut r, "transform.translation", "transform.rotation")?;
        out.push(TransformStamped {
            header,
            child_frame_id,
            transform,
        });
    }
    Ok(out)
}

/// Encodes a `tf2_msgs/msg/TFMessage`.
pub fn encode_tf(transforms: &[TransformStamped]) -> Vec<u8> {
    let mut w = Writer::new();
    w.u32(transforms.len() as u32);
    for t in transforms {
        write_header(&mut w, &t.header);
        w.string(&t.child_frame_id);
        write_pose(&mut w, &t.transform);
    }
    w.finish()
}

/// A stamped pose of `child_frame` in `header.frame_id`, from `nav_msgs/msg/Odometry`
/// (its `child_frame_id`), `geometry_msgs/msg/PoseStamped` or
/// `PoseWithCovarianceStamped` (no child frame: `None`).
#[derive(Debug, Clone, PartialEq)]
pub struct StampedPose {
    /// Stamp and parent frame.
    pub header: Header,
    /// The frame whose pose this is, when the message names it.
    pub child_frame: Option<String>,
    /// `parent_from_child`.
    pub pose: Planar,
}

/// Decodes `nav_msgs/msg/Odometry` (the twist is not read).
pub fn decode_odometry(buf: &[u8]) -> CdrResult<StampedPose> {
    decode_odometry_with(buf, Wire::Cdr)
}

/// Decodes `nav_msgs/msg/Odometry` serialised as `wire` says.
pub fn decode_odometry_with(buf: &[u8], wire: Wire) -> CdrResult<StampedPose> {
    let mut r = Reader::with(buf, wire)?;
    let header = header(&mut r)?;
    let child = r.string("child_frame_id")?;
    let pose = pose(&mut r, "pose.pose.position", "pose.pose.orientation")?;
    Ok(StampedPose {
        header,
        child_frame: Some(child),
        pose,
    })
}

/// Decodes `geometry_msgs/msg/PoseStamped` or, as the covariance follows the pose,
/// `PoseWithCovarianceStamped`.
pub fn decode_pose_stamped(buf: &[u8]) -> CdrResult<StampedPose> {
    decode_pose_stamped_with(buf, Wire::Cdr)
}

/// Decodes `PoseStamped` or `PoseWithCovarianceStamped` serialised as `wire` says.
pub fn decode_pose_stamped_with(buf: &[u8], wire: Wire) -> CdrResult<StampedPose> {
    let mut r = Reader::with(buf, wire)?;
    let header = header(&mut r)?;
    let pose = pose(&mut r, "pose.position", "pose.orientation")?;
    Ok(StampedPose {
        header,
        child_frame: None,
        pose,
    })
}

/// Encodes `nav_msgs/msg/Odometry` with zero covariances and twist.
pub fn encode_odometry(p: &StampedPose) -> Vec<u8> {
    let mut w = Writer::new();
    write_header(&mut w, &p.header);
    w.string(p.child_frame.as_deref().unwrap_or("base_link"));
    write_pose(&mut w, &p.pose);
    for _ in 0..36 {
        w.f64(0.0);
    }
    for _ in 0..(6 + 36) {
        w.f64(0.0);
    }
    w.finish()
}

/// Encodes `geometry_msgs/msg/PoseStamped`.
pub fn encode_pose_stamped(p: &StampedPose) -> Vec<u8> {
    let mut w = Writer::new();
    write_header(&mut w, &p.header);
    write_pose(&mut w, &p.pose);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laser_scan_round_trips_and_checks_lengths() {
        let scan = LaserScan {
            header: Header {
                stamp_s: 12.5,
                frame_id: "laser".into(),
                stamp_ns: 12_500_000_000,
            },
            angle_min: -1.5,
            angle_max: 1.5,
            angle_increment: 1.0,
            range_min: 0.1,
            range_max: 30.0,
            ranges: vec![1.0, f32::INFINITY, 2.5, 3.0],
        };
        let bytes = scan.encode();
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(LaserScan::decode(&bytes).unwrap(), scan);
        // Cut inside the ranges: an error naming the field and the offset.
        let e = LaserScan::decode(&bytes[..bytes.len() - 10]).unwrap_err();
        assert!(e.what.contains("ranges"), "{e}");
        // A count far beyond the message is refused before allocating.
        let mut huge = bytes.clone();
        let at = huge.len() - 4 - 16 - 4; // the ranges count
        huge[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(
            LaserScan::decode(&huge)
                .unwrap_err()
                .what
                .contains("ranges")
        );
    }

    #[test]
    fn transforms_round_trip_with_yaw() {
        let t = TransformStamped {
            header: Header {
                stamp_s: 3.0,
                frame_id: "map".into(),
                stamp_ns: 3_000_000_000,
            },
            child_frame_id: "base_link".into(),
            transform: Planar {
                x: 1.0,
                y: -2.0,
                yaw: 2.9,
            },
        };
        let back = decode_tf(&encode_tf(&[t.clone(), t.clone()])).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].child_frame_id, "base_link");
        assert!((back[0].transform.yaw - 2.9).abs() < 1e-12);
        let odom = StampedPose {
            header: t.header.clone(),
            child_frame: Some("base".into()),
            pose: t.transform,
        };
        let back = decode_odometry(&encode_odometry(&odom)).unwrap();
        assert_eq!(back.child_frame.as_deref(), Some("base"));
        assert!((back.pose.yaw - 2.9).abs() < 1e-12);
        let back = decode_pose_stamped(&encode_pose_stamped(&odom)).unwrap();
        assert!((back.pose.x - 1.0).abs() < 1e-15);
    }

    #[test]
    fn yaws_round_trip_bit_for_bit() {
        let mut state = 7u64;
        let mut misses = 0;
        for _ in 0..100_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let yaw =
                ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * std::f64::consts::PI;
            let (z, w) = yaw_quaternion(yaw);
            if yaw_of(0.0, 0.0, z, w) != yaw {
                misses += 1;
            }
        }
        assert_eq!(misses, 0);
    }

    #[test]
    fn stamps_round_trip_to_the_nanosecond() {
        for t in [0.0, 1.5, 1_132_012_345.123_456, 0.999_999_999_7] {
            let (s, n) = to_stamp(t);
            assert!(n < 1_000_000_000);
            assert!((stamp_s(s, n) - t).abs() < 1e-6, "{t}");
        }
    }
}

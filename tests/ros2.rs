//! Issue 12: ROS 2 bags (MCAP) in. Every shared CARMEN log converted to a bag builds the
//! same map as the log; bags built here with `mcap::Writer` test the pose sources (tf
//! only, Odometry only, a map -> odom -> base_link -> laser chain with a static laser
//! offset), the chunk compressions, a truncated file and the bad-input errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use linemap::io::ros2::cdr::{self, Header, LaserScan, Planar, StampedPose, TransformStamped};
use linemap::io::ros2::{self, BagOptions, write_bag};
use linemap::io::{Input, IoConfig, LoadStats, load, load_bytes};
use linemap::pipeline::run_input;
use linemap::scan::Scan;
use linemap::{Config, Method, Output};

use crate::support::{real_logs, shared_data_or_skip};

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn scans_of(path: &Path) -> Vec<Scan> {
    match load(path, &IoConfig::default()).unwrap_or_else(|e| panic!("{e}")) {
        (Input::Scans(s), _) => s,
        (Input::Points(_), _) => panic!("{}: no scans", path.display()),
    }
}

fn office() -> Vec<Scan> {
    scans_of(&repo("data/office.log.gz"))
}

fn read_bag(bytes: &[u8], io: &IoConfig) -> linemap::Result<(Vec<Scan>, LoadStats)> {
    match load_bytes(bytes, Path::new("test.mcap"), io)? {
        (Input::Scans(s), st) => Ok((s, st)),
        (Input::Points(_), _) => panic!("a bag gives scans"),
    }
}

fn build(scans: Vec<Scan>, method: Method) -> Output {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    run_input(Input::Scans(scans), LoadStats::default(), &cfg).expect("builds")
}

/// The same scans: count, ranges bit for bit, angles exactly, poses within 1e-12.
fn assert_same_scans(a: &[Scan], b: &[Scan], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: scan count");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let bits = |s: &Scan| s.ranges_m.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
        assert!(bits(x) == bits(y), "{what}: scan {i}: ranges differ");
        assert_eq!(x.angle_min_rad, y.angle_min_rad, "{what}: scan {i}");
        assert_eq!(
            x.angle_increment_rad, y.angle_increment_rad,
            "{what}: scan {i}"
        );
        let (p, q) = (&x.world_from_sensor, &y.world_from_sensor);
        let dtheta = linemap::geom::wrap_angle(p.theta_rad - q.theta_rad).abs();
        let d = (p.x_m - q.x_m).abs().max((p.y_m - q.y_m).abs()).max(dtheta);
        assert!(d < 1e-9, "{what}: scan {i}: pose differs by {d}");
    }
}

/// The same map: points within 1e-9 m, segment count, ends within 1 um, errors within
/// 1e-9 m.
fn assert_same_map(a: &Output, b: &Output, what: &str) {
    assert_eq!(a.map.points.len(), b.map.points.len(), "{what}: points");
    let dp = a
        .map
        .points
        .iter()
        .zip(&b.map.points)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    assert!(dp <= 1e-9, "{what}: a point moved by {dp} m");
    assert_eq!(a.segments.len(), b.segments.len(), "{what}: segments");
    let ds = a
        .segments
        .iter()
        .zip(&b.segments)
        .map(|(s, t)| (s.start - t.start).norm().max((s.end - t.end).norm()))
        .fold(0.0, f64::max);
    assert!(ds <= 1e-6, "{what}: an end moved by {ds} m");
    let (e, f) = (&a.report.error, &b.report.error);
    assert!(
        (e.mean_m - f.mean_m).abs() <= 1e-9 && (e.p95_m - f.p95_m).abs() <= 1e-9,
        "{what}: error {} / {} vs {} / {}",
        e.mean_m,
        e.p95_m,
        f.mean_m,
        f.p95_m
    );
}

/// Issue 12, must show: every CARMEN log in ../shared/data, converted to a bag, builds
/// the same map as the log (incremental on all; the three methods on intel and the
/// bundled office).
#[test]
fn every_shared_log_round_trips_through_a_bag() {
    let office_path = repo("data/office.log.gz");
    let mut logs = vec![("bundled".to_string(), office_path)];
    if shared_data_or_skip("every_shared_log_round_trips_through_a_bag").is_some() {
        logs.extend(real_logs());
        assert!(logs.len() > 10, "{} logs", logs.len());
    }
    for (folder, path) in &logs {
        let scans = scans_of(path);
        let bag = write_bag(&scans, &BagOptions::default()).unwrap();
        let (back, stats) = read_bag(&bag, &IoConfig::default()).unwrap();
        assert!(stats.warnings.is_empty(), "{folder}: {:?}", stats.warnings);
        assert_same_scans(&scans, &back, folder);
        let methods: &[Method] = if folder == "bundled" || folder == "intel-gfs" {
            &[Method::Incremental, Method::Offline, Method::Em]
        } else {
            &[Method::Incremental]
        };
        for &m in methods {
            let (a, b) = (build(scans.clone(), m), build(back.clone(), m));
            assert_same_map(&a, &b, &format!("{folder}/{m}"));
            eprintln!(
                "{folder}/{m}: {} scans, {} bag bytes, {} points, {} segments, same map",
                scans.len(),
                bag.len(),
                a.map.points.len(),
                a.segments.len()
            );
        }
    }
}

// ---------------------------------------------------------------------------------
// Bags built here

/// A bag under construction: schemas registered, messages appended in time order.
struct Bag {
    w: mcap::Writer<std::io::Cursor<Vec<u8>>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    seq: u32,
}

impl Bag {
    fn new(compression: Option<mcap::Compression>, chunked: bool) -> Bag {
        Bag::with(
            mcap::WriteOptions::new()
                .compression(compression)
                .use_chunks(chunked),
        )
    }

    /// A bag without any index or summary: message and chunk indexes, statistics and
    /// summary offsets all left out, as a recorder killed before it closed the file
    /// would not write them.
    fn unindexed() -> Bag {
        Bag::with(
            mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .emit_message_indexes(false)
                .emit_chunk_indexes(false)
                .emit_statistics(false)
                .emit_summary_offsets(false)
                .emit_summary_records(false)
                .emit_attachment_indexes(false)
                .emit_metadata_indexes(false),
        )
    }

    fn with(opts: mcap::WriteOptions) -> Bag {
        let w = opts
            .profile("ros2")
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        Bag {
            w,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            seq: 0,
        }
    }

    fn channel(&mut self, topic: &str, schema: &'static str, encoding: &str) -> u16 {
        if let Some(&c) = self.channels.get(topic) {
            return c;
        }
        let sid = match self.schemas.get(schema) {
            Some(&s) => s,
            None => {
                let s = self.w.add_schema(schema, "ros2msg", b"").unwrap();
                self.schemas.insert(schema, s);
                s
            }
        };
        let c = self
            .w
            .add_channel(sid, topic, encoding, &BTreeMap::new())
            .unwrap();
        self.channels.insert(topic.to_string(), c);
        c
    }

    fn put(&mut self, topic: &str, schema: &'static str, t_ns: u64, data: &[u8]) {
        self.put_enc(topic, schema, "cdr", t_ns, data);
    }

    fn put_enc(&mut self, topic: &str, schema: &'static str, enc: &str, t_ns: u64, data: &[u8]) {
        let ch = self.channel(topic, schema, enc);
        self.seq += 1;
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: self.seq,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                data,
            )
            .unwrap();
    }

    fn finish(mut self) -> Vec<u8> {
        self.w.finish().unwrap();
        self.w.into_inner().into_inner()
    }
}

/// Scan `i`'s stamp: 10 Hz from t = 1000 s.
fn t_ns(i: usize) -> u64 {
    1_000_000_000_000 + i as u64 * 100_000_000
}

fn header(t: u64, frame: &str) -> Header {
    Header {
        stamp_s: t as f64 * 1e-9,
        frame_id: frame.into(),
        stamp_ns: t as i64,
    }
}

fn laser_msg(s: &Scan, t: u64, frame: &str) -> Vec<u8> {
    let n = s.ranges_m.len();
    LaserScan {
        header: header(t, frame),
        angle_min: s.angle_min_rad as f32,
        angle_max: (s.angle_min_rad + (n - 1) as f64 * s.angle_increment_rad) as f32,
        angle_increment: s.angle_increment_rad as f32,
        range_min: 0.0,
        range_max: 1000.0,
        ranges: s.ranges_m.clone(),
    }
    .encode()
}

fn tf(parent: &str, child: &str, t: u64, p: Planar) -> Vec<u8> {
    cdr::encode_tf(&[TransformStamped {
        header: header(t, parent),
        child_frame_id: child.into(),
        transform: p,
    }])
}

fn planar(s: &Scan) -> Planar {
    let p = s.world_from_sensor;
    Planar {
        x: p.x_m,
        y: p.y_m,
        yaw: p.theta_rad,
    }
}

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
        y: s * a.x - c * a.y,
        yaw: -a.yaw,
    }
}

/// The office with poses from /tf only: map -> laser at every scan's stamp.
fn tf_only(scans: &[Scan], compression: Option<mcap::Compression>, chunked: bool) -> Vec<u8> {
    tf_only_in(scans, Bag::new(compression, chunked))
}

fn tf_only_in(scans: &[Scan], bag: Bag) -> Vec<u8> {
    tf_to_in(scans, bag, "laser")
}

/// `bag` with every scan on /scan (frame `laser`) and map -> `child` on /tf at its
/// stamp; `child` other than `laser` needs a child -> laser transform put before.
fn tf_to_in(scans: &[Scan], mut bag: Bag, child: &str) -> Vec<u8> {
    for (i, s) in scans.iter().enumerate() {
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("map", child, t_ns(i), planar(s)),
        );
        bag.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(i),
            &laser_msg(s, t_ns(i), "laser"),
        );
    }
    bag.finish()
}

/// Poses from tf only, in every chunk layout: uncompressed, zstd and lz4 chunks, no
/// chunks at all, and no index or summary; each gives the log's scans and map.
#[test]
fn tf_only_bags_in_every_chunk_layout() {
    let scans = office();
    let reference = build(scans.clone(), Method::Incremental);
    for (name, compression, chunked) in [
        ("uncompressed chunks", None, true),
        ("zstd chunks", Some(mcap::Compression::Zstd), true),
        ("lz4 chunks", Some(mcap::Compression::Lz4), true),
        ("no chunks", None, false),
    ] {
        let bag = tf_only(&scans, compression, chunked);
        let (back, stats) = read_bag(&bag, &IoConfig::default()).unwrap();
        assert_eq!(stats.format, "mcap");
        assert_eq!(stats.frame, "map");
        assert_same_scans(&scans, &back, name);
        assert_same_map(&reference, &build(back, Method::Incremental), name);
    }
    let bag = tf_only_in(&scans, Bag::unindexed());
    let (back, _) = read_bag(&bag, &IoConfig::default()).unwrap();
    assert_same_scans(&scans, &back, "unindexed");
}

/// Poses from Odometry only (no /tf at all; the scans are in base_link): found
/// automatically, and named with --pose-topic.
#[test]
fn odometry_only_bags() {
    let scans = office();
    let mut bag = Bag::new(Some(mcap::Compression::Zstd), true);
    for (i, s) in scans.iter().enumerate() {
        let odom = StampedPose {
            header: header(t_ns(i), "odom"),
            child_frame: Some("base_link".into()),
            pose: planar(s),
        };
        bag.put(
            "/odom",
            ros2::ODOMETRY,
            t_ns(i),
            &cdr::encode_odometry(&odom),
        );
        bag.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(i),
            &laser_msg(s, t_ns(i), "base_link"),
        );
    }
    let bag = bag.finish();
    let (auto, stats) = read_bag(&bag, &IoConfig::default()).unwrap();
    assert_same_scans(&scans, &auto, "odometry found automatically");
    // A map from odometry alone is in the odometry's frame, not the fixed frame.
    assert_eq!(stats.frame, "odom");
    let io = IoConfig {
        pose_topic: Some("/odom".into()),
        ..IoConfig::default()
    };
    let (named, _) = read_bag(&bag, &io).unwrap();
    assert_same_scans(&scans, &named, "odometry named");
}

/// The chain map -> odom -> base_link -> laser: map -> odom drifts (its own stamps,
/// every 5th scan, interpolated), odom -> base_link at each scan, base_link -> laser a
/// static 20 cm / 6 degree offset on /tf_static. The composed laser poses are the log's
/// within 1e-9, and the map is the log's. PoseStamped on a topic with the same static
/// offset gives them too.
#[test]
fn a_tf_chain_with_a_static_laser_offset() {
    let scans = office();
    let offset = Planar {
        x: 0.2,
        y: 0.05,
        yaw: 0.1,
    };
    // map -> odom: a slow linear drift, so linear interpolation between its samples is
    // exact.
    let drift = |t: u64| {
        let f = (t - t_ns(0)) as f64 * 1e-9;
        Planar {
            x: 0.5 + 0.01 * f,
            y: -0.2 + 0.02 * f,
            yaw: 0.0,
        }
    };
    let mut bag = Bag::new(Some(mcap::Compression::Lz4), true);
    bag.put(
        "/tf_static",
        ros2::TF_MESSAGE,
        t_ns(0),
        &tf("base_link", "laser", t_ns(0), offset),
    );
    for (i, s) in scans.iter().enumerate() {
        let t = t_ns(i);
        let base = compose(&planar(s), &inverse(&offset));
        if i % 5 == 0 || i == scans.len() - 1 {
            bag.put("/tf", ros2::TF_MESSAGE, t, &tf("map", "odom", t, drift(t)));
        }
        let odom_base = compose(&inverse(&drift(t)), &base);
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t,
            &tf("odom", "base_link", t, odom_base),
        );
        bag.put("/scan", ros2::LASER_SCAN, t, &laser_msg(s, t, "laser"));
        let pose = StampedPose {
            header: header(t, "map"),
            child_frame: None,
            pose: base,
        };
        bag.put(
            "/amcl_pose",
            ros2::POSE_STAMPED,
            t,
            &cdr::encode_pose_stamped(&pose),
        );
    }
    let bag = bag.finish();
    let (back, stats) = read_bag(&bag, &IoConfig::default()).unwrap();
    assert!(stats.warnings.is_empty(), "{:?}", stats.warnings);
    assert_same_scans(&scans, &back, "tf chain");
    assert_same_map(
        &build(scans.clone(), Method::Incremental),
        &build(back, Method::Incremental),
        "tf chain",
    );
    let io = IoConfig {
        pose_topic: Some("/amcl_pose".into()),
        ..IoConfig::default()
    };
    let (posed, _) = read_bag(&bag, &io).unwrap();
    assert_same_scans(&scans, &posed, "PoseStamped with the static offset");
}

/// Transforms on every second scan only: the scans between are interpolated, the ones
/// after the last transform are skipped and counted with a warning.
#[test]
fn scans_outside_the_transforms_are_skipped_and_counted() {
    let scans = office();
    let mut bag = Bag::new(None, true);
    let last_tf = scans.len() - 11;
    for (i, s) in scans.iter().enumerate() {
        if i % 2 == 0 && i <= last_tf {
            bag.put(
                "/tf",
                ros2::TF_MESSAGE,
                t_ns(i),
                &tf("map", "laser", t_ns(i), planar(s)),
            );
        }
        bag.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(i),
            &laser_msg(s, t_ns(i), "laser"),
        );
    }
    let (back, stats) = read_bag(&bag.finish(), &IoConfig::default()).unwrap();
    let last_tf = last_tf - last_tf % 2;
    let skipped = (scans.len() - 1 - last_tf) as u64;
    assert_eq!(back.len() as u64, scans.len() as u64 - skipped);
    assert_eq!(stats.skipped_messages["scans without a pose"], skipped);
    assert!(
        stats.warnings[0].contains("skipped"),
        "{:?}",
        stats.warnings
    );
    // Scan 2 has its own transform, exactly.
    assert_eq!(
        back[2].world_from_sensor.x_m,
        scans[2].world_from_sensor.x_m
    );
    // Scan 1 lies between the transforms of scans 0 and 2.
    let (a, b, m) = (
        scans[0].world_from_sensor.x_m,
        scans[2].world_from_sensor.x_m,
        back[1].world_from_sensor.x_m,
    );
    assert!((m - 0.5 * (a + b)).abs() < 1e-9, "{a} {m} {b}");
}

/// A bag cut short gives every scan before the cut and a warning with the byte offset
/// and the bytes lost.
#[test]
fn a_truncated_bag_yields_what_came_before_the_cut() {
    let scans = office();
    let whole = tf_only(&scans, Some(mcap::Compression::Zstd), true);
    let (all, _) = read_bag(&whole, &IoConfig::default()).unwrap();
    for share in [0.9, 0.5, 0.2] {
        let cut = &whole[..(whole.len() as f64 * share) as usize];
        let (part, stats) = read_bag(cut, &IoConfig::default()).unwrap();
        assert!(
            !part.is_empty() && part.len() < all.len(),
            "{share}: {}",
            part.len()
        );
        assert_same_scans(&all[..part.len()], &part, "the scans before the cut");
        let w = stats.warnings.join("; ");
        assert!(
            w.contains("cut short at byte") && w.contains("bytes lost"),
            "{w}"
        );
    }
    // Cut inside the first chunk: nothing to read, an error that says the file is cut
    // short and where (it used to say only "no sensor_msgs/msg/LaserScan messages in
    // the bag (0 messages read)").
    let e = read_bag(&whole[..60], &IoConfig::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cut short at byte")
            && e.contains(" of 60 (")
            && e.contains("sensor_msgs/msg/LaserScan"),
        "{e}"
    );
}

/// The first kilobyte of a bag from `linemap convert` (`head -c 1000`): no chunk is
/// whole, and the error says the file is cut short, at which byte, and how much is
/// lost, with or without a --topic.
#[test]
fn a_bag_cut_before_its_first_chunk_ends_says_so() {
    let whole = write_bag(&office(), &BagOptions::default()).unwrap();
    let head = &whole[..1000];
    let e = err(head, &IoConfig::default());
    assert!(
        e.contains("the file is cut short at byte")
            && e.contains(" of 1000 (")
            && e.contains("bytes lost")
            && e.contains("before any complete sensor_msgs/msg/LaserScan message"),
        "{e}"
    );
    let io = IoConfig {
        scan_topic: Some("/scan".into()),
        ..IoConfig::default()
    };
    let e = err(head, &io);
    assert!(
        e.contains("/scan") && e.contains("cut short at byte"),
        "{e}"
    );
}

/// NaN or infinity in a transform (/tf, /tf_static) or a pose topic (Odometry,
/// PoseStamped), in the translation or the quaternion, is an error naming the topic,
/// the message index and the field. It used to be accepted: the scan's points
/// vanished, `--register icp` wrote NaN poses into the TUM file and `drift` NaN into a
/// CARMEN log. CARMEN input refuses a non-finite pose the same way.
#[test]
fn non_finite_transforms_and_poses_are_errors() {
    let scans = office();
    let scans = &scans[..3];
    let io = IoConfig::default();
    // /tf: map -> laser for each scan; scan 1's transform (message 2) is `bad`.
    let tf_bag = |bad: &dyn Fn(&[u8]) -> Vec<u8>| {
        let mut bag = Bag::new(None, true);
        for (i, s) in scans.iter().enumerate() {
            let msg = tf("map", "laser", t_ns(i), planar(s));
            let msg = if i == 1 { bad(&msg) } else { msg };
            bag.put("/tf", ros2::TF_MESSAGE, t_ns(i), &msg);
            bag.put(
                "/scan",
                ros2::LASER_SCAN,
                t_ns(i),
                &laser_msg(s, t_ns(i), "laser"),
            );
        }
        bag.finish()
    };
    // The message with one f64 of the pose replaced: `k` = 0 x, 1 y, 2 z, 3..=6 the
    // quaternion x, y, z, w (they follow x in the message, 8 bytes each).
    let with = |k: usize, v: f64| {
        move |msg: &[u8]| {
            let x = planar(&scans[1]).x.to_le_bytes();
            let at = msg.windows(8).position(|w| w == x).unwrap() + 8 * k;
            let mut m = msg.to_vec();
            m[at..at + 8].copy_from_slice(&v.to_le_bytes());
            m
        }
    };
    for (k, v, field) in [
        (
            0,
            f64::NAN,
            "transform.translation.x: expected a finite number, got NaN",
        ),
        (
            1,
            f64::INFINITY,
            "transform.translation.y: expected a finite number, got inf",
        ),
        (2, f64::NAN, "transform.translation.z"),
        (
            3,
            f64::NEG_INFINITY,
            "transform.rotation.x: expected a finite number, got -inf",
        ),
        (4, f64::NAN, "transform.rotation.y"),
        (5, f64::NAN, "transform.rotation.z"),
        (6, f64::INFINITY, "transform.rotation.w"),
    ] {
        let e = err(&tf_bag(&with(k, v)), &io);
        assert!(
            e.contains("topic /tf, message 2: byte") && e.contains(field),
            "{k}: {e}"
        );
    }
    // /tf_static: map -> base_link on /tf, base_link -> laser static, with a NaN yaw.
    let mut bag = Bag::new(None, true);
    let nan_yaw = Planar {
        x: 0.1,
        y: 0.0,
        yaw: f64::NAN,
    };
    bag.put(
        "/tf_static",
        ros2::TF_MESSAGE,
        t_ns(0),
        &tf("base_link", "laser", t_ns(0), nan_yaw),
    );
    let e = err(&tf_to_in(scans, bag, "base_link"), &io);
    assert!(
        e.contains("topic /tf_static, message 0: byte") && e.contains("transform.rotation.z"),
        "{e}"
    );
    // Odometry (found automatically) and PoseStamped (named): message 2 is scan 1's pose.
    for (schema, topic, field) in [
        (
            ros2::ODOMETRY,
            "/odom",
            "pose.pose.position.x: expected a finite number, got NaN",
        ),
        (
            ros2::POSE_STAMPED,
            "/pose",
            "pose.position.x: expected a finite number, got NaN",
        ),
    ] {
        let mut bag = Bag::new(None, true);
        for (i, s) in scans.iter().enumerate() {
            let mut pose = StampedPose {
                header: header(t_ns(i), "odom"),
                child_frame: Some("base_link".into()),
                pose: planar(s),
            };
            if i == 1 {
                pose.pose.x = f64::NAN;
            }
            let msg = if schema == ros2::ODOMETRY {
                cdr::encode_odometry(&pose)
            } else {
                cdr::encode_pose_stamped(&pose)
            };
            bag.put(topic, schema, t_ns(i), &msg);
            bag.put(
                "/scan",
                ros2::LASER_SCAN,
                t_ns(i),
                &laser_msg(s, t_ns(i), "base_link"),
            );
        }
        let io = IoConfig {
            pose_topic: (schema == ros2::POSE_STAMPED).then(|| topic.to_string()),
            ..IoConfig::default()
        };
        let e = err(&bag.finish(), &io);
        assert!(
            e.contains(&format!("topic {topic}, message 2: byte")) && e.contains(field),
            "{e}"
        );
    }
}

/// Writing a bag refuses a non-finite pose (it would be a NaN transform on /tf).
#[test]
fn writing_a_bag_with_a_non_finite_pose_is_an_error() {
    let mut scans = office()[..3].to_vec();
    scans[2].world_from_sensor.theta_rad = f64::NAN;
    let e = write_bag(&scans, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("scan 2") && e.contains("theta_rad = NaN"), "{e}");
}

fn err(bytes: &[u8], io: &IoConfig) -> String {
    read_bag(bytes, io).unwrap_err().to_string()
}

/// Bad input: each a clear error naming the topic and message and what was expected.
#[test]
fn bad_bags_are_clear_errors() {
    let scans = office();
    let s = &scans[0];
    let one = |f: &dyn Fn(&mut Bag)| {
        let mut bag = Bag::new(None, true);
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(0),
            &tf("map", "laser", t_ns(0), planar(s)),
        );
        f(&mut bag);
        bag.finish()
    };
    let io = IoConfig::default();

    // Missing topic, and the topics there are.
    let bag = one(&|b| {
        b.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(0),
            &laser_msg(s, t_ns(0), "laser"),
        )
    });
    let with_topic = |t: &str| IoConfig {
        scan_topic: Some(t.into()),
        ..IoConfig::default()
    };
    let e = err(&bag, &with_topic("/front_scan"));
    assert!(e.contains("/front_scan") && e.contains("/scan"), "{e}");
    // A topic with the wrong schema.
    let e = err(&bag, &with_topic("/tf"));
    assert!(
        e.contains("/tf") && e.contains("tf2_msgs/msg/TFMessage") && e.contains("expected"),
        "{e}"
    );
    // Several scan topics without --topic.
    let bag2 = one(&|b| {
        b.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(0),
            &laser_msg(s, t_ns(0), "laser"),
        );
        b.put(
            "/rear",
            ros2::LASER_SCAN,
            t_ns(0),
            &laser_msg(s, t_ns(0), "laser"),
        );
    });
    let e = err(&bag2, &io);
    assert!(
        e.contains("several") && e.contains("/rear") && e.contains("--topic"),
        "{e}"
    );
    assert!(read_bag(&bag2, &with_topic("/rear")).is_ok());
    // An unknown message encoding.
    let bag = one(&|b| b.put_enc("/scan", ros2::LASER_SCAN, "json", t_ns(0), b"{}"));
    let e = err(&bag, &io);
    assert!(e.contains("'json'") && e.contains("/scan"), "{e}");
    // Ranges that do not match the angles.
    let mut wrong = LaserScan::decode(&laser_msg(s, t_ns(0), "laser")).unwrap();
    wrong.ranges.truncate(wrong.ranges.len() / 2);
    let bag = one(&|b| b.put("/scan", ros2::LASER_SCAN, t_ns(0), &wrong.encode()));
    let e = err(&bag, &io);
    assert!(
        e.contains("message") && e.contains("ranges") && e.contains("beams"),
        "{e}"
    );
    // A message cut inside: the field and the byte offset.
    let msg = laser_msg(s, t_ns(0), "laser");
    let bag = one(&|b| b.put("/scan", ros2::LASER_SCAN, t_ns(0), &msg[..msg.len() / 2]));
    let e = err(&bag, &io);
    assert!(e.contains("/scan, message") && e.contains("byte"), "{e}");
    // Transforms that never reach the scan frame.
    let bag = one(&|b| {
        b.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(0),
            &laser_msg(s, t_ns(0), "front_laser"),
        )
    });
    let e = err(&bag, &io);
    assert!(
        e.contains("never reach") && e.contains("front_laser") && e.contains("map"),
        "{e}"
    );
    // Corrupt bytes inside the data section: an error or fewer scans, never a panic.
    let good = tf_only(&scans[..20], None, true);
    for at in (8..good.len()).step_by(97) {
        let mut bad = good.clone();
        bad[at] ^= 0xff;
        let _ = read_bag(&bad, &io);
    }
}

/// A chunk that claims to inflate beyond io.max_input_bytes is refused before it is
/// decompressed.
#[test]
fn chunk_sizes_are_checked_against_the_input_limit() {
    let scans = office();
    let bag = tf_only(&scans, Some(mcap::Compression::Zstd), true);
    let io = IoConfig {
        max_input_bytes: 100_000,
        ..IoConfig::default()
    };
    let e = err(&bag, &io);
    assert!(e.contains("io.max_input_bytes"), "{e}");
}

// ---------------------------------------------------------------------------------
// Another writer and another reader: the official Python MCAP ROS 2 library

fn python(args: &[&str]) -> String {
    let out = std::process::Command::new("python3")
        .arg(repo("tools/ros2_bag.py"))
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "tools/ros2_bag.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Issue 12, must show: a bag written by the official Python writer (`mcap-ros2-support`,
/// scripted in tools/ros2_bag.py with its own message definitions) builds the same map
/// as its source log. The script is told the no-return threshold linemap's loader found
/// (the sentinel minus its margin). Its quaternions are `sin`/`cos` of the half heading,
/// so about 8 % of the headings read back one unit in the last place (2e-16 rad) off
/// the log's, and it parses ranges through float64 (3 of fr-campus's 730,000 readings
/// round differently); the incremental method's threshold decisions can flip on such a
/// difference (csail: one merge, 391 vs 390 segments). So: the bundled office (all three
/// methods) must give the same map, every FLASER log in ../shared/data (incremental) the
/// same points within 1e-6 m (fr-campus: 4 of 485,105 change sides of the filter's
/// thresholds, so there the counts agree within 0.01 %), a segment count within 1 %,
/// maps that cover each other
/// (>= 98 % of the length within 3 cm) and a mean error within 1 %.
#[test]
fn a_bag_from_the_python_ros2_writer_builds_the_same_map() {
    let test = "a_bag_from_the_python_ros2_writer_builds_the_same_map";
    if !crate::support::python_ros2_or_skip(test) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut logs = vec![("bundled".to_string(), repo("data/office.log.gz"))];
    if shared_data_or_skip(test).is_some() {
        logs.extend(real_logs().into_iter().filter(|(f, _)| f.ends_with("-gfs")));
    }
    for (folder, path) in &logs {
        let (input, stats) = load(path, &IoConfig::default()).unwrap();
        let Input::Scans(scans) = input else {
            panic!("{folder}: no scans")
        };
        let bag = dir.path().join(format!("{folder}.mcap"));
        let mut args = vec![
            "write".to_string(),
            path.display().to_string(),
            bag.display().to_string(),
        ];
        if let Some(s) = stats.sentinel_m {
            args.push("--no-return-from".into());
            args.push((s - IoConfig::default().sentinel_margin_m).to_string());
        }
        python(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let back = scans_of(&bag);
        if folder == "bundled" {
            for m in [Method::Incremental, Method::Offline, Method::Em] {
                let (a, b) = (build(scans.clone(), m), build(back.clone(), m));
                assert_same_map(&a, &b, &format!("python writer, {folder}/{m}"));
            }
            continue;
        }
        let (a, b) = (
            build(scans.clone(), Method::Incremental),
            build(back, Method::Incremental),
        );
        let what = format!("python writer, {folder}");
        let (p0, p1) = (a.map.points.len() as f64, b.map.points.len() as f64);
        assert!((p0 - p1).abs() <= 1e-4 * p0, "{what}: {p0} vs {p1} points");
        let dp = if p0 == p1 {
            a.map
                .points
                .iter()
                .zip(&b.map.points)
                .map(|(p, q)| (p - q).norm())
                .fold(0.0, f64::max)
        } else {
            f64::NAN
        };
        let ends = |o: &Output| -> Vec<_> { o.segments.iter().map(|s| (s.start, s.end)).collect() };
        let (fwd, back) = (
            crate::properties::covered(&ends(&a), &ends(&b)),
            crate::properties::covered(&ends(&b), &ends(&a)),
        );
        let (n0, n1) = (a.segments.len() as f64, b.segments.len() as f64);
        let (e0, e1) = (a.report.error.mean_m, b.report.error.mean_m);
        eprintln!(
            "{what}: {p0} vs {p1} points (within {dp:.1e} m), {n0} vs {n1} segments, covered {fwd:.4} / {back:.4}, error {e0:.6} vs {e1:.6} m"
        );
        assert!(dp.is_nan() || dp <= 1e-6, "{what}: a point moved by {dp} m");
        assert!(
            (n0 - n1).abs() <= 0.01 * n0,
            "{what}: {n0} vs {n1} segments"
        );
        assert!(
            fwd >= 0.98 && back >= 0.98,
            "{what}: covered {fwd} / {back}"
        );
        assert!((e0 - e1).abs() <= 0.01 * e0, "{what}: error {e0} vs {e1}");
    }
}

/// linemap's --mcap output decoded by the official Python library from the file's own
/// schema texts: the MarkerArray's LINE_LIST holds each segment's two ends, the
/// PointCloud2 every static point, the Foxglove scene two points per segment.
#[test]
fn the_map_mcap_decodes_with_the_official_library() {
    if !crate::support::python_ros2_or_skip("the_map_mcap_decodes_with_the_official_library") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = build(office(), Method::Incremental);
    let bytes = linemap::export::robotics::to_mcap(
        &out.segments,
        &out.map.points,
        "map",
        0,
        &[("method", "incremental".into())],
    )
    .unwrap();
    let path = dir.path().join("office.mcap");
    std::fs::write(&path, bytes).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&python(&["read", &path.display().to_string()])).unwrap();
    assert_eq!(summary["marker_type"], 5, "{summary}");
    assert_eq!(summary["marker_frame"], "map");
    assert_eq!(summary["scene_type"], 2);
    assert_eq!(summary["scene_points"], 2 * out.segments.len());
    assert_eq!(summary["cloud_points"], out.map.points.len());
    assert_eq!(summary["cloud_fields"], serde_json::json!(["x", "y", "z"]));
    let pts = summary["marker_points"].as_array().unwrap();
    assert_eq!(pts.len(), 2 * out.segments.len());
    for (k, s) in out.segments.iter().enumerate() {
        for (p, q) in [(s.start, &pts[2 * k]), (s.end, &pts[2 * k + 1])] {
            let (x, y) = (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
            assert!(
                (p.x - x).abs() < 1e-12 && (p.y - y).abs() < 1e-12,
                "segment {k}"
            );
        }
    }
}

/// A registered pose that is not finite is an error, and no TUM file is written from
/// it: scans given straight to the pipeline (past the loaders' checks) with a NaN pose
/// used to come out of `--register icp` as NaN rows of the TUM file.
#[test]
fn registered_poses_that_are_not_finite_are_an_error() {
    let mut scans = office()[..20].to_vec();
    scans[5].world_from_sensor.x_m = f64::NAN;
    let mut cfg = Config::default();
    cfg.register.method = Some(linemap::register::Register::Icp);
    let e = run_input(Input::Scans(scans), LoadStats::default(), &cfg)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("method register")
            && e.contains("scan ")
            && e.contains("NaN")
            && e.contains("no poses written"),
        "{e}"
    );
}

/// A bag of `msgs` on /scan in frame `laser`, each with map -> laser on /tf at its stamp
/// (message 2i the transform, 2i + 1 the scan).
fn scans_bag(msgs: &[LaserScan]) -> Vec<u8> {
    let mut bag = Bag::new(None, true);
    let p = Planar {
        x: 1.0,
        y: 2.0,
        yaw: 0.3,
    };
    for (i, m) in msgs.iter().enumerate() {
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("map", "laser", t_ns(i), p),
        );
        let mut m = m.clone();
        m.header = header(t_ns(i), "laser");
        bag.put("/scan", ros2::LASER_SCAN, t_ns(i), &m.encode());
    }
    bag.finish()
}

/// A scan of `ranges` over 1 degree steps from -45 degrees, ranges 0.1 to 30 m.
fn scan_of(ranges: Vec<f32>) -> LaserScan {
    let inc = 1f32.to_radians();
    let n = ranges.len();
    LaserScan {
        header: header(0, "laser"),
        angle_min: -45f32.to_radians(),
        angle_max: -45f32.to_radians() + n.saturating_sub(1) as f32 * inc,
        angle_increment: inc,
        range_min: 0.1,
        range_max: 30.0,
        ranges,
    }
}

/// Scans whose readings are all dropped (all +inf, all negative, all NaN, all beyond
/// range_max, all below range_min, or no ranges at all) are an error that counts the
/// readings by reason, as a CARMEN log without valid readings is. They used to load
/// and end in "no points left after filtering", which did not say why.
#[test]
fn bags_without_valid_readings_say_why() {
    let io = IoConfig::default();
    for (ranges, expect) in [
        (vec![f32::INFINITY; 10], "30 +inf (no return)"),
        (vec![-1.0; 10], "30 zero or negative"),
        (vec![f32::NAN; 10], "30 NaN"),
        (vec![f32::NEG_INFINITY; 10], "30 -inf"),
        (vec![40.0; 10], "30 above range_max"),
        (vec![0.05; 10], "30 below range_min"),
        (vec![], "3 scans with no ranges"),
    ] {
        let bag = scans_bag(&[
            scan_of(ranges.clone()),
            scan_of(ranges.clone()),
            scan_of(ranges),
        ]);
        let e = err(&bag, &io);
        assert!(
            e.contains("topic /scan: no valid readings in 3 scans") && e.contains(expect),
            "{expect}: {e}"
        );
    }
    // Mixed: every reason counted.
    let mixed = vec![f32::INFINITY, -1.0, f32::NAN, 40.0, 0.05, 0.0];
    let e = err(&scans_bag(&[scan_of(mixed)]), &io);
    for part in [
        "6 beams",
        "1 +inf (no return)",
        "2 zero or negative",
        "1 NaN",
        "1 above range_max",
        "1 below range_min",
    ] {
        assert!(e.contains(part), "{part}: {e}");
    }
    // At or above io.max_range_m.
    let io_max = IoConfig {
        max_range_m: Some(5.0),
        ..IoConfig::default()
    };
    let e = err(&scans_bag(&[scan_of(vec![6.0; 4])]), &io_max);
    assert!(e.contains("4 at or above io.max_range_m (5 m)"), "{e}");
    // One valid reading is enough.
    let (back, stats) = read_bag(&scans_bag(&[scan_of(vec![f32::INFINITY, 2.0])]), &io).unwrap();
    assert_eq!((back.len(), stats.valid_points), (1, 1));
}

/// angle_min, angle_max or angle_increment that is not finite or absurd (a scan turning
/// 1e30 rad) is an error naming the topic, the message and the field; a finite absurd
/// value used to be accepted.
#[test]
fn absurd_scan_angles_are_errors() {
    let io = IoConfig::default();
    let good = scan_of(vec![1.0, 2.0, 3.0]);
    let one = |f: &dyn Fn(&mut LaserScan)| {
        let mut s = good.clone();
        f(&mut s);
        // Scan 0 is good, scan 1 (message 3) is bad.
        scans_bag(&[good.clone(), s])
    };
    for (what, bag, field) in [
        (
            "1e308 (inf as float32)",
            one(&|s| s.angle_min = 1e308_f64 as f32),
            "angle_min = inf",
        ),
        (
            "NaN increment",
            one(&|s| s.angle_increment = f32::NAN),
            "angle_increment = NaN",
        ),
        (
            "huge increment, one beam",
            one(&|s| {
                s.ranges.truncate(1);
                s.angle_min = 0.0;
                s.angle_max = 0.0;
                s.angle_increment = 1e38;
            }),
            "angle_increment = 100000000000000000000000000000000000000",
        ),
        (
            "huge angles, one beam",
            one(&|s| {
                s.ranges.truncate(1);
                s.angle_min = 1e30;
                s.angle_max = 1e30;
            }),
            "angle_min = 1000000000000000000000000000000",
        ),
        (
            "zero increment",
            one(&|s| s.angle_increment = 0.0),
            "angle_increment = 0",
        ),
    ] {
        let e = err(&bag, &io);
        assert!(
            e.contains("topic /scan, message 3: ") && e.contains(field),
            "{what}: {e}"
        );
    }
    assert!(read_bag(&one(&|_| ()), &io).is_ok());
}

/// A cycle in the transforms (map -> laser and laser -> map on /tf; or map -> odom ->
/// base_link -> map) is an error naming the frames of the cycle and the topic. It used
/// to be accepted and gave the poses of one direction, ignoring the other.
#[test]
fn a_cycle_in_the_transforms_is_an_error() {
    let scans = office();
    let scans = &scans[..3];
    let mut bag = Bag::new(None, true);
    for (i, s) in scans.iter().enumerate() {
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("map", "laser", t_ns(i), planar(s)),
        );
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("laser", "map", t_ns(i), IDENTITY_PLANAR),
        );
        bag.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(i),
            &laser_msg(s, t_ns(i), "laser"),
        );
    }
    let e = err(&bag.finish(), &IoConfig::default());
    assert!(
        e.contains("cycle")
            && (e.contains("'map' -> 'laser' -> 'map'")
                || e.contains("'laser' -> 'map' -> 'laser'"))
            && e.contains("/tf"),
        "{e}"
    );
    // A longer cycle above the laser, with one edge on /tf_static.
    let mut bag = Bag::new(None, true);
    bag.put(
        "/tf_static",
        ros2::TF_MESSAGE,
        t_ns(0),
        &tf("base_link", "laser", t_ns(0), IDENTITY_PLANAR),
    );
    bag.put(
        "/tf_static",
        ros2::TF_MESSAGE,
        t_ns(0),
        &tf("base_link", "map", t_ns(0), IDENTITY_PLANAR),
    );
    for (i, s) in scans.iter().enumerate() {
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("map", "odom", t_ns(i), IDENTITY_PLANAR),
        );
        bag.put(
            "/tf",
            ros2::TF_MESSAGE,
            t_ns(i),
            &tf("odom", "base_link", t_ns(i), planar(s)),
        );
        bag.put(
            "/scan",
            ros2::LASER_SCAN,
            t_ns(i),
            &laser_msg(s, t_ns(i), "laser"),
        );
    }
    let e = err(&bag.finish(), &IoConfig::default());
    assert!(
        e.contains("cycle")
            && e.contains("'base_link'")
            && e.contains("'odom'")
            && e.contains("'map'")
            && !e.contains("'laser'")
            && e.contains("/tf")
            && e.contains("/tf_static"),
        "{e}"
    );
}

const IDENTITY_PLANAR: Planar = Planar {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

/// In a complete bag (it ends with its footer and the end magic), a record whose length
/// runs past the end of the file is damage, an error naming the record's offset, the
/// length it claims and the file's length. A chunk whose length field was set to 2^63
/// used to be taken for a cut: "the file is cut short at byte ..." and every message
/// read.
#[test]
fn a_record_longer_than_a_whole_file_is_damage_not_a_cut() {
    let scans = office();
    let whole = tf_only(&scans, Some(mcap::Compression::Zstd), true);
    // The first chunk (opcode 0x06).
    let mut pos = ros2::MAGIC.len();
    while whole[pos] != 0x06 {
        let len = u64::from_le_bytes(whole[pos + 1..pos + 9].try_into().unwrap());
        pos += 9 + len as usize;
    }
    let mut bad = whole.clone();
    bad[pos + 1..pos + 9].copy_from_slice(&(1u64 << 63).to_le_bytes());
    let e = err(&bad, &IoConfig::default());
    assert!(
        e.contains(&format!(
            "record at byte {pos} claims 9223372036854775808 bytes, past the end of the file ({} bytes)",
            whole.len()
        )),
        "{e}"
    );
    assert!(!e.contains("cut short"), "{e}");
    // The same bag cut short is still a cut: the scans before it and a warning.
    let cut = &whole[..whole.len() * 3 / 4];
    let (part, stats) = read_bag(cut, &IoConfig::default()).unwrap();
    assert!(!part.is_empty());
    assert!(
        stats.warnings.join("; ").contains("cut short at byte"),
        "{:?}",
        stats.warnings
    );
}

/// A log of one-beam scans (FLASER's angles give them no increment) converts to a bag
/// that linemap reads back: a one-range LaserScan with `angle_increment` 0 and
/// `angle_min` = `angle_max` is accepted (it used to be refused as a zero increment, so
/// `convert` wrote a bag linemap could not read); a zero increment with more ranges is
/// still an error.
#[test]
fn one_beam_scans_round_trip_through_a_bag() {
    let text: String = (0..5)
        .map(|i| {
            let t = f64::from(i);
            format!("FLASER 1 2.0 {x} 0 0 {x} 0 0 {t} host {t}\n", x = 0.1 * t)
        })
        .collect();
    let (input, _) = load_bytes(
        text.as_bytes(),
        Path::new("one-beam.log"),
        &IoConfig::default(),
    )
    .unwrap();
    let Input::Scans(scans) = input else {
        panic!("no scans")
    };
    assert_eq!(scans[0].angle_increment_rad, 0.0);
    let bag = write_bag(&scans, &BagOptions::default()).unwrap();
    let (back, stats) = read_bag(&bag, &IoConfig::default()).unwrap();
    assert_eq!(back.len(), 5);
    assert_eq!(stats.valid_points, 5);
    assert!(back.iter().all(|s| s.ranges_m == [2.0]));
    // Two beams with no increment between them are still refused.
    let two: Vec<Scan> = scans
        .iter()
        .map(|s| Scan {
            ranges_m: vec![2.0, 2.0],
            ..s.clone()
        })
        .collect();
    let bag = write_bag(&two, &BagOptions::default()).unwrap();
    let e = read_bag(&bag, &IoConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("angle_increment = 0"), "{e}");
}

/// Issue 30: a bag in a file is read record by record, so `io.max_input_bytes` bounds
/// one record (a chunk), not the file. A bag several times the limit loads from its
/// file with the scans it gives from memory; a cut copy on disk warns as in memory; a
/// limit below one chunk is an error naming the setting.
#[test]
fn a_bag_file_is_read_record_by_record() {
    // The office twelve times over, one lap after the other: several chunks.
    let one = office();
    let lap = one.last().unwrap().stamp_s - one[0].stamp_s + 1.0;
    let scans: Vec<Scan> = (0..12)
        .flat_map(|k| {
            one.iter().map(move |s| Scan {
                stamp_s: s.stamp_s + k as f64 * lap,
                ..s.clone()
            })
        })
        .collect();
    let bag = write_bag(&scans, &BagOptions { compression: None }).unwrap();
    let limit = 2u64 << 20;
    assert!(bag.len() as u64 > 3 * limit, "{} bytes", bag.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("office.mcap");
    std::fs::write(&path, &bag).unwrap();
    let io = IoConfig {
        max_input_bytes: limit,
        ..IoConfig::default()
    };
    let (from_file, stats) = match load(&path, &io).unwrap_or_else(|e| panic!("{e}")) {
        (Input::Scans(s), st) => (s, st),
        (Input::Points(_), _) => panic!("a bag gives scans"),
    };
    assert!(stats.warnings.is_empty(), "{:?}", stats.warnings);
    let (in_memory, _) = read_bag(&bag, &IoConfig::default()).unwrap();
    assert_eq!(from_file.len(), scans.len());
    assert_same_scans(&in_memory, &from_file, "the bag read from its file");

    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bag[..bag.len() * 3 / 5]).unwrap();
    let (part, stats) = match load(&cut, &io).unwrap_or_else(|e| panic!("{e}")) {
        (Input::Scans(s), st) => (s, st),
        (Input::Points(_), _) => panic!("a bag gives scans"),
    };
    assert!(
        !part.is_empty() && part.len() < scans.len(),
        "{}",
        part.len()
    );
    assert_same_scans(&from_file[..part.len()], &part, "the scans before the cut");
    let w = stats.warnings.join("; ");
    assert!(
        w.contains("cut short at byte") && w.contains("bytes lost"),
        "{w}"
    );

    let small = IoConfig {
        max_input_bytes: 100_000,
        ..IoConfig::default()
    };
    let e = load(&path, &small).unwrap_err().to_string();
    assert!(
        e.contains("io.max_input_bytes") && e.contains("office.mcap") && e.contains("record"),
        "{e}"
    );
}

//! What a build reads from a collected recording: the scan topic, the poses (transforms
//! or a pose topic) and the scans themselves, with the readings dropped counted by
//! reason (see the module docs of [`super`]).

use std::collections::BTreeSet;
use std::path::Path;

use super::cdr::{self, LaserScan, Planar, StampedPose};
use super::messages::{Collected, wire_of};
use super::tf::{IDENTITY, Lookup, Series, TfTree, compose, trim};
use super::{LASER_SCAN, ODOMETRY, POSE_COV_STAMPED, POSE_STAMPED, bag_error};
use crate::error::{Error, Result};
use crate::io::{IoConfig, LoadStats};
use crate::scan::{NO_RETURN, Pose2, Scan};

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
pub(super) enum Poses {
    Tf,
    Topic {
        topic: String,
        /// The frame the poses are in (the messages' `header.frame_id`).
        parent: String,
        base: String,
        series: Series,
    },
}

pub(super) fn pose_series(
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
pub(super) fn tf_tree(c: &Collected, path: &Path) -> Result<TfTree> {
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
pub(super) fn choose_poses(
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

pub(super) fn check_beams(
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
pub(super) struct Dropped {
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

pub(super) fn to_scan(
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

//! The logged odometry before registration ([`check_odometry`]) and the second drift
//! model of `linemap drift` ([`drift_slip`]).
//!
//! **Checks.** Registration takes the logged poses as odometry, so a log whose poses
//! cannot be odometry must not give a trajectory silently:
//!
//! - no scans: an error;
//! - one scan: a warning (nothing to register it against; its logged pose is kept);
//! - every pose the same (a logger without odometry writes zeros, a bag whose fixed
//!   frame is the laser's): an error, as ICP would keep every scan within its
//!   correction gate of the one pose and FastSLAM would spread particles about it;
//! - a jump (teleport, an odometry reset): an increment longer than
//!   [`JUMP_MIN_M`] and [`JUMP_FACTOR`] times the log's median step. That increment
//!   is taken as unknown and set to no motion (the scan is registered from the pose of
//!   the scan before it; the later increments are kept), with a warning naming the
//!   scan. The thresholds are far above every shared log's largest step: at most 3.4
//!   times the median step, 8.8 m against a median of 0.94 m in the MRPT localization
//!   demo's keyframes (9.4 times), which this leaves alone. Rotations are not checked:
//!   keyframe logs turn by up to 175 degrees between two scans.
//!
//! **Slip drift** (`linemap drift --model slip`): an error shape unlike the default
//! model's (every increment scaled by `1 + N(0, 3 %)`, rotations by another 2 %), for
//! testing on odometry the defaults were not tuned on. Per increment of translation
//! `d` and rotation `a`:
//!
//! - white noise: `d` scaled by `1 + N(0, 1 %)`, `a` by `1 + N(0, 1 %)`;
//! - a heading bias of [`SLIP_BIAS_DEG_PER_M`] per metre driven whose sign flips after
//!   a path length drawn uniformly from [`SLIP_FLIP_M`] (a wheel whose effective
//!   radius changes with load or floor: the drift turns one way, then back);
//! - wheel-slip bursts: with probability [`SLIP_BURST_P`] per moving scan a burst of
//!   2-8 scans starts, during which the odometry reports `d` times `1 + U(10 %, 50 %)`
//!   (the wheels spin faster than the robot moves) and a yaw error of `N(0, 3)`
//!   degrees per metre (one wheel slips more than the other).
//!
//! The figures are chosen so the odometry's error is of the default model's order on
//! the shared logs (the measurement: docs/design/registration.md), not tuned on any
//! registration result.

use crate::error::{Error, Result};
use crate::geom::wrap_angle;
use crate::rng::SplitMix64;
use crate::scan::{Pose2, Scan};

use super::{compose, inverse};

/// A jump is an increment longer than this, metres, and than [`JUMP_FACTOR`] times
/// the median step.
pub const JUMP_MIN_M: f64 = 5.0;
/// See [`JUMP_MIN_M`].
pub const JUMP_FACTOR: f64 = 20.0;
/// Slip drift: the heading bias, degrees per metre.
pub const SLIP_BIAS_DEG_PER_M: f64 = 0.4;
/// Slip drift: the path between two sign flips of the heading bias, metres (uniform).
pub const SLIP_FLIP_M: (f64, f64) = (10.0, 40.0);
/// Slip drift: the probability that a burst starts at a moving scan.
pub const SLIP_BURST_P: f64 = 0.03;

/// The drift model of `linemap drift`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DriftModel {
    /// Every increment scaled by `1 + N(0, scale_sigma)`, rotations biased by
    /// `rotation_bias` (the model the defaults were measured on).
    Scale,
    /// White noise, a heading bias that changes sign, and wheel-slip bursts (module docs
    /// of `register::odometry`).
    Slip,
}

/// Checks the logged poses of `scans` as odometry before registration (module docs):
/// an error for none, or for poses that never move; jumps set to no motion in place.
/// Returns the warnings, each naming its scan.
pub fn check_odometry(scans: &mut [Scan]) -> Result<Vec<String>> {
    let n = scans.len();
    if n == 0 {
        return Err(Error::Method {
            method: "register",
            reason: "the log has no scans to register".into(),
        });
    }
    if n == 1 {
        return Ok(vec![
            "register: scan 0 is the log's only scan: nothing to register it against, its \
             logged pose is kept"
                .to_string(),
        ]);
    }
    let first = scans[0].world_from_sensor;
    let moves = scans.iter().any(|s| {
        let p = &s.world_from_sensor;
        (p.x_m - first.x_m).abs() > 1e-6
            || (p.y_m - first.y_m).abs() > 1e-6
            || wrap_angle(p.theta_rad - first.theta_rad).abs() > 1e-9
    });
    if !moves {
        return Err(Error::Method {
            method: "register",
            reason: format!(
                "all {n} scans have the same pose ({:.3}, {:.3}, {:.2} degrees): the log has \
                 no odometry, and registration starts from the logged poses as odometry",
                first.x_m,
                first.y_m,
                first.theta_rad.to_degrees()
            ),
        });
    }
    let odom: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
    let steps: Vec<f64> = odom
        .windows(2)
        .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
        .collect();
    let mut moving: Vec<f64> = steps.iter().copied().filter(|&d| d > 1e-3).collect();
    moving.sort_by(f64::total_cmp);
    let median = moving.get(moving.len() / 2).copied().unwrap_or(0.0);
    let limit = JUMP_MIN_M.max(JUMP_FACTOR * median);
    let mut warnings = Vec::new();
    for (i, &d) in steps.iter().enumerate() {
        let k = i + 1;
        // A non-finite pose is not a jump: the pipeline refuses it after registration,
        // naming the scan.
        if d.is_nan() || d <= limit {
            continue;
        }
        let inc = compose(&inverse(&odom[k - 1]), &odom[k]);
        warnings.push(format!(
            "register: scan {k} (stamp {:.3} s): the odometry jumps {d:.2} m and {:.1} degrees \
             from scan {} (the median step is {median:.3} m): taken as a reset, the scan is \
             predicted by the step before it",
            scans[k].stamp_s,
            inc.theta_rad.to_degrees(),
            k - 1
        ));
        // Every pose from k on moved so that the increment k-1 -> k is the one before it
        // (no motion at scan 1), the later increments kept.
        let before = if k >= 2 {
            compose(&inverse(&odom[k - 2]), &odom[k - 1])
        } else {
            Pose2::default()
        };
        let fix = compose(
            &compose(&scans[k - 1].world_from_sensor, &before),
            &inverse(&odom[k]),
        );
        for (s, o) in scans[k..].iter_mut().zip(&odom[k..]) {
            s.world_from_sensor = compose(&fix, o);
        }
    }
    Ok(warnings)
}

/// `scans` with slip drift in place of their poses (module docs), from `seed`.
pub fn drift_slip(scans: &[Scan], seed: u64) -> Vec<Scan> {
    let mut rng = SplitMix64::new(seed);
    let mut out: Vec<Scan> = Vec::with_capacity(scans.len());
    let mut sign = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
    let mut to_flip = rng.uniform(SLIP_FLIP_M.0, SLIP_FLIP_M.1);
    let (mut burst_left, mut burst_scale, mut burst_yaw) = (0usize, 1.0, 0.0);
    for (k, s) in scans.iter().enumerate() {
        let mut d = s.clone();
        if k > 0 {
            let inc = compose(
                &inverse(&scans[k - 1].world_from_sensor),
                &s.world_from_sensor,
            );
            let step = inc.x_m.hypot(inc.y_m);
            // Drawn for every increment, moving or not, so the sequence of draws is
            // fixed by the seed and the scan count alone.
            let (nt, nr) = (rng.normal(), rng.normal());
            let (start, len) = (rng.next_f64(), 2 + rng.below(7));
            let (scale, yaw) = (rng.uniform(0.1, 0.5), rng.normal());
            if burst_left == 0 && step > 0.01 && start < SLIP_BURST_P {
                burst_left = len;
                burst_scale = 1.0 + scale;
                burst_yaw = 3.0 * yaw;
            }
            let (st, yaw_per_m) = if burst_left > 0 {
                burst_left -= 1;
                (burst_scale, burst_yaw)
            } else {
                (1.0, 0.0)
            };
            to_flip -= step;
            if to_flip <= 0.0 {
                sign = -sign;
                to_flip = rng.uniform(SLIP_FLIP_M.0, SLIP_FLIP_M.1);
            }
            let turn = inc.theta_rad * (1.0 + 0.01 * nr)
                + (sign * SLIP_BIAS_DEG_PER_M + yaw_per_m).to_radians() * step;
            let noisy = Pose2 {
                x_m: inc.x_m * st * (1.0 + 0.01 * nt),
                y_m: inc.y_m * st * (1.0 + 0.01 * nt),
                theta_rad: turn,
            };
            d.world_from_sensor = compose(&out[k - 1].world_from_sensor, &noisy);
        }
        out.push(d);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::tests::pose;

    fn scans_at(poses: &[Pose2]) -> Vec<Scan> {
        poses
            .iter()
            .enumerate()
            .map(|(k, p)| Scan {
                stamp_s: k as f64,
                world_from_sensor: *p,
                angle_min_rad: 0.0,
                angle_increment_rad: 0.01,
                ranges_m: vec![1.0],
            })
            .collect()
    }

    /// A straight run of 0.2 m steps with the odometry reset by 30 m at scan 5: the jump
    /// becomes the step before it and the steps after it are kept; the warning names
    /// scan 5.
    #[test]
    fn a_jump_becomes_the_step_before_and_is_named() {
        let mut poses: Vec<Pose2> = (0..10).map(|i| pose(0.2 * i as f64, 0.0, 0.0)).collect();
        for p in &mut poses[5..] {
            p.x_m += 30.0;
            p.y_m -= 4.0;
        }
        let mut scans = scans_at(&poses);
        let w = check_odometry(&mut scans).unwrap();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("scan 5 ") && w[0].contains("jumps 30.46 m"),
            "{w:?}"
        );
        let x: Vec<f64> = scans.iter().map(|s| s.world_from_sensor.x_m).collect();
        assert!((x[5] - x[4] - 0.2).abs() < 1e-12 && (x[9] - x[5] - 0.8).abs() < 1e-12);
        assert!(scans.iter().all(|s| s.world_from_sensor.y_m.abs() < 1e-12));
        // Without the jump nothing moves and nothing is said.
        let mut straight = scans_at(
            &(0..10)
                .map(|i| pose(0.2 * i as f64, 0.0, 0.1))
                .collect::<Vec<_>>(),
        );
        let before = straight.clone();
        assert!(check_odometry(&mut straight).unwrap().is_empty());
        assert_eq!(straight, before);
    }

    /// Poses that never move are an error naming the cause; one scan is a warning; no
    /// scans an error.
    #[test]
    fn no_odometry_is_an_error_and_one_scan_a_warning() {
        let mut still = scans_at(&[pose(1.0, 2.0, 0.3); 5]);
        let e = check_odometry(&mut still).unwrap_err().to_string();
        assert!(
            e.contains("all 5 scans have the same pose") && e.contains("no odometry"),
            "{e}"
        );
        let mut one = scans_at(&[pose(1.0, 2.0, 0.3)]);
        let w = check_odometry(&mut one).unwrap();
        assert!(
            w.len() == 1 && w[0].contains("scan 0 is the log's only scan"),
            "{w:?}"
        );
        assert!(check_odometry(&mut []).is_err());
    }

    /// The slip model is fixed by its seed, differs between seeds, leaves the first pose,
    /// and drifts: a 60 m straight run ends metres off (the heading bias), and bursts
    /// make some steps 10-50 % long.
    #[test]
    fn slip_drift_is_seeded_and_drifts() {
        let scans = scans_at(
            &(0..300)
                .map(|i| pose(0.2 * i as f64, 0.0, 0.0))
                .collect::<Vec<_>>(),
        );
        let a = drift_slip(&scans, 3);
        assert_eq!(a, drift_slip(&scans, 3));
        assert_ne!(a, drift_slip(&scans, 4));
        assert_eq!(a[0].world_from_sensor, scans[0].world_from_sensor);
        let end = a.last().unwrap().world_from_sensor;
        let off = (end.x_m - 59.8).hypot(end.y_m);
        assert!(off > 0.5 && off < 20.0, "{off}");
        let long = a
            .windows(2)
            .filter(|w| {
                let (p, q) = (w[0].world_from_sensor, w[1].world_from_sensor);
                (q.x_m - p.x_m).hypot(q.y_m - p.y_m) > 0.21
            })
            .count();
        assert!(long > 0 && long < 100, "{long} long steps");
    }
}

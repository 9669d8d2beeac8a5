//! The robot's motion along its waypoints and when it takes a scan.

use crate::geom::{Point2, wrap_angle};
use crate::scan::Pose2;

/// Driving speed, m/s (a slow indoor robot such as the Pioneers of the CARMEN logs).
pub(crate) const SPEED_MPS: f64 = 0.5;
/// Turning rate in place, rad/s (about 29 deg/s).
pub(crate) const TURN_RATE_RPS: f64 = 0.5;
/// A scan is taken after this much travel since the last one, metres.
pub(crate) const SCAN_EVERY_M: f64 = 0.25;
/// ... or after this much turning since the last one, radians (10 degrees).
pub(crate) const SCAN_EVERY_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// A pose at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Stamped {
    /// Seconds since the start.
    pub t_s: f64,
    /// The sensor pose.
    pub pose: Pose2,
}

/// The scan poses of a robot that starts at `waypoints[0]` with heading
/// `start_heading_rad`, and for each next waypoint turns in place to face it and drives
/// straight to it. A scan is taken at the start, then whenever the travel since the
/// last scan reaches [`SCAN_EVERY_M`] or the turning reaches [`SCAN_EVERY_RAD`], and at
/// the end if the robot moved since the last one.
pub(crate) fn scan_poses(waypoints: &[Point2], start_heading_rad: f64) -> Vec<Stamped> {
    let Some(&first) = waypoints.first() else {
        return Vec::new();
    };
    let mut pos = first;
    let mut heading = start_heading_rad;
    let mut t_s = 0.0;
    let pose = |p: Point2, h: f64| Pose2 {
        x_m: p.x,
        y_m: p.y,
        theta_rad: wrap_angle(h),
    };
    let mut out = vec![Stamped {
        t_s,
        pose: pose(pos, heading),
    }];
    // Travel and turning since the last scan.
    let (mut since_m, mut since_rad) = (0.0, 0.0);
    for &next in &waypoints[1..] {
        let leg = next - pos;
        let length = leg.norm();
        if length < 1e-9 {
            continue;
        }
        // Turn in place to face the next waypoint.
        let turn = wrap_angle(leg.y.atan2(leg.x) - heading);
        let sign = turn.signum();
        let mut left = turn.abs();
        while since_rad + left >= SCAN_EVERY_RAD - 1e-12 {
            let step = SCAN_EVERY_RAD - since_rad;
            heading += sign * step;
            t_s += step / TURN_RATE_RPS;
            left = (left - step).max(0.0);
            out.push(Stamped {
                t_s,
                pose: pose(pos, heading),
            });
            (since_m, since_rad) = (0.0, 0.0);
        }
        t_s += left / TURN_RATE_RPS;
        since_rad += left;
        // The rest of the turn, set to the exact heading of the leg (no drift from the
        // steps).
        heading = leg.y.atan2(leg.x);
        // Drive straight to it.
        let dir = leg / length;
        let mut done = 0.0;
        while since_m + (length - done) >= SCAN_EVERY_M - 1e-12 {
            let step = SCAN_EVERY_M - since_m;
            done += step;
            t_s += step / SPEED_MPS;
            out.push(Stamped {
                t_s,
                pose: pose(pos + dir * done, heading),
            });
            (since_m, since_rad) = (0.0, 0.0);
        }
        t_s += (length - done) / SPEED_MPS;
        since_m += length - done;
        pos = next;
    }
    if since_m > 1e-6 || since_rad > 1e-6 {
        out.push(Stamped {
            t_s,
            pose: pose(pos, heading),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_every_quarter_metre_and_ten_degrees() {
        // 1 m east, then a 90 degree left turn and 0.5 m north.
        let wp = [
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 0.5),
        ];
        let poses = scan_poses(&wp, 0.0);
        // Start + 4 on the first leg + 9 in the turn + 2 on the second leg.
        assert_eq!(poses.len(), 1 + 4 + 9 + 2);
        for w in poses.windows(2) {
            let (a, b) = (w[0].pose, w[1].pose);
            let d = ((b.x_m - a.x_m).powi(2) + (b.y_m - a.y_m).powi(2)).sqrt();
            let r = wrap_angle(b.theta_rad - a.theta_rad).abs();
            assert!(
                (d - SCAN_EVERY_M).abs() < 1e-9 || (r - SCAN_EVERY_RAD).abs() < 1e-9,
                "{d} {r}"
            );
            assert!(w[1].t_s > w[0].t_s);
        }
        let last = poses[poses.len() - 1];
        assert!((last.pose.x_m - 1.0).abs() < 1e-12 && (last.pose.y_m - 0.5).abs() < 1e-12);
        assert!((last.pose.theta_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // 1.5 m at 0.5 m/s plus 90 degrees at 0.5 rad/s.
        let want = 1.5 / SPEED_MPS + std::f64::consts::FRAC_PI_2 / TURN_RATE_RPS;
        assert!((last.t_s - want).abs() < 1e-9);
    }

    #[test]
    fn leftover_travel_carries_across_legs() {
        // Two 0.15 m legs in line: one scan at 0.25 m, one at the end (0.30 m).
        let wp = [
            Point2::new(0.0, 0.0),
            Point2::new(0.15, 0.0),
            Point2::new(0.3, 0.0),
        ];
        let poses = scan_poses(&wp, 0.0);
        let xs: Vec<f64> = poses.iter().map(|p| p.pose.x_m).collect();
        assert_eq!(xs.len(), 3);
        assert!((xs[1] - 0.25).abs() < 1e-12 && (xs[2] - 0.3).abs() < 1e-12);
    }
}

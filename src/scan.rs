//! One laser sweep in its sensor frame, with the registered pose that places it in the
//! world.

use crate::geom::Point2;

/// A rigid 2-D pose `world_from_sensor`: the sensor's position and heading in the world.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose2 {
    /// Position x, metres, world frame.
    pub x_m: f64,
    /// Position y, metres, world frame.
    pub y_m: f64,
    /// Heading, radians, counter-clockwise from the world x axis.
    pub theta_rad: f64,
}

impl Pose2 {
    /// The sensor origin in the world.
    pub fn origin(&self) -> Point2 {
        Point2::new(self.x_m, self.y_m)
    }

    /// The first component that is NaN or infinite, by field name (`x_m`, `y_m`,
    /// `theta_rad`) and value; `None` when the pose is finite.
    pub fn non_finite(&self) -> Option<(&'static str, f64)> {
        [
            ("x_m", self.x_m),
            ("y_m", self.y_m),
            ("theta_rad", self.theta_rad),
        ]
        .into_iter()
        .find(|(_, v)| !v.is_finite())
    }
}

/// One laser sweep.
///
/// `ranges_m[i]` is the reading of beam `i` at angle `angle_min_rad + i ·
/// angle_increment_rad` in the sensor frame. A finite positive value is a return;
/// [`NO_RETURN`] marks a no-return (max-range or sentinel) reading, whose beam still saw
/// free space; `NaN` marks a reading that says nothing (zero, negative, NaN in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Time stamp from the log, seconds (0 when the log has none).
    pub stamp_s: f64,
    /// Registered pose of the laser, `world_from_sensor`.
    pub world_from_sensor: Pose2,
    /// Angle of beam 0 in the sensor frame, radians.
    pub angle_min_rad: f64,
    /// Angle between consecutive beams, radians.
    pub angle_increment_rad: f64,
    /// Range readings, metres; see the type docs for the encoding of non-returns.
    pub ranges_m: Vec<f32>,
}

/// Marker stored in [`Scan::ranges_m`] for a no-return reading.
pub const NO_RETURN: f32 = f32::INFINITY;

impl Scan {
    /// Angle of beam `i` in the world frame, radians.
    pub fn beam_angle_in_world(&self, i: usize) -> f64 {
        self.world_from_sensor.theta_rad + self.angle_min_rad + i as f64 * self.angle_increment_rad
    }

    /// True when beam `i` returned a usable range.
    pub fn is_return(&self, i: usize) -> bool {
        self.ranges_m
            .get(i)
            .is_some_and(|r| r.is_finite() && *r > 0.0)
    }

    /// The end point of beam `i` in the world frame, `None` unless it is a return.
    pub fn endpoint_in_world(&self, i: usize) -> Option<Point2> {
        if !self.is_return(i) {
            return None;
        }
        let r = f64::from(self.ranges_m[i]);
        let a = self.beam_angle_in_world(i);
        Some(Point2::new(
            self.world_from_sensor.x_m + r * a.cos(),
            self.world_from_sensor.y_m + r * a.sin(),
        ))
    }

    /// Number of returns in this scan.
    pub fn return_count(&self) -> usize {
        (0..self.ranges_m.len())
            .filter(|&i| self.is_return(i))
            .count()
    }
}

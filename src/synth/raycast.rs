//! Exact ray casting against segments and circles: the nearest hit along a ray.

use crate::geom::{Point2, Vector2};

/// Hits closer than this to the ray origin are ignored, metres (so a ray starting on a
/// surface does not hit it again).
const MIN_HIT_M: f64 = 1e-9;

fn cross(a: &Vector2, b: &Vector2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Distance along the ray `origin + t·dir` (`dir` a unit vector) to the segment `a`-`b`,
/// `None` when the ray misses it or runs parallel to it.
pub(crate) fn ray_segment(origin: &Point2, dir: &Vector2, a: &Point2, b: &Point2) -> Option<f64> {
    // origin + t·dir = a + s·(b - a), solved with 2-D cross products.
    let e = b - a;
    let denom = cross(dir, &e);
    if denom.abs() < 1e-12 {
        return None;
    }
    let ao = a - origin;
    let t = cross(&ao, &e) / denom;
    let s = cross(&ao, dir) / denom;
    (t > MIN_HIT_M && (0.0..=1.0).contains(&s)).then_some(t)
}

/// Distance along the ray `origin + t·dir` (`dir` a unit vector) to the circle of
/// `radius` around `center`. From outside, the first crossing; from inside, the exit
/// crossing when `hit_from_inside` (a round room), else `None` (a person the sensor
/// stands in cannot be seen).
pub(crate) fn ray_circle(
    origin: &Point2,
    dir: &Vector2,
    center: &Point2,
    radius: f64,
    hit_from_inside: bool,
) -> Option<f64> {
    // |origin + t·dir - center|² = radius²  ⇔  t² + 2bt + c = 0.
    let f = origin - center;
    let b = f.dot(dir);
    let c = f.norm_squared() - radius * radius;
    if c < 0.0 && !hit_from_inside {
        return None;
    }
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let near = -b - sq;
    let far = -b + sq;
    if near > MIN_HIT_M {
        Some(near)
    } else if far > MIN_HIT_M && c < 0.0 {
        Some(far)
    } else {
        None
    }
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Hit {
    /// A static segment, by index.
    Segment(usize),
    /// A static circle (round room wall), by index.
    Circle(usize),
    /// A person, by index.
    Person(usize),
    /// A glass pane, by index (only when the beam returned from the glass).
    Glass(usize),
    /// An edge of the parked object, by index.
    Parked(usize),
}

/// A disc: a person, or a round room seen from inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre, world frame, metres.
    pub center: Point2,
    /// Radius, metres.
    pub radius_m: f64,
}

/// The static geometry of a world plus the people at one instant.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scene<'a> {
    /// Static segments (walls, furniture edges).
    pub segments: &'a [(Point2, Point2)],
    /// Static circles, hit from either side (the round room).
    pub circles: &'a [Disc],
    /// People, hit from outside only.
    pub people: &'a [Disc],
    /// Glass panes: a beam returns from one only when the caller says so, else passes.
    pub glass: &'a [(Point2, Point2)],
    /// Edges of an object parked at this instant (empty when it is not there).
    pub parked: &'a [(Point2, Point2)],
}

impl Scene<'_> {
    /// The nearest hit along `origin + t·dir` within `max_range_m`, exact; glass counts
    /// only when `glass_returns` (the beam is one of the share glass reflects).
    pub(crate) fn cast(
        &self,
        origin: &Point2,
        dir: &Vector2,
        max_range_m: f64,
        glass_returns: bool,
    ) -> Option<(f64, Hit)> {
        let mut best: Option<(f64, Hit)> = None;
        let mut consider = |t: Option<f64>, hit: Hit| {
            if let Some(t) = t
                && t <= max_range_m
                && best.is_none_or(|(bt, _)| t < bt)
            {
                best = Some((t, hit));
            }
        };
        for (i, (a, b)) in self.segments.iter().enumerate() {
            consider(ray_segment(origin, dir, a, b), Hit::Segment(i));
        }
        for (i, c) in self.circles.iter().enumerate() {
            consider(
                ray_circle(origin, dir, &c.center, c.radius_m, true),
                Hit::Circle(i),
            );
        }
        for (i, p) in self.people.iter().enumerate() {
            consider(
                ray_circle(origin, dir, &p.center, p.radius_m, false),
                Hit::Person(i),
            );
        }
        for (i, (a, b)) in self.parked.iter().enumerate() {
            consider(ray_segment(origin, dir, a, b), Hit::Parked(i));
        }
        if glass_returns {
            for (i, (a, b)) in self.glass.iter().enumerate() {
                consider(ray_segment(origin, dir, a, b), Hit::Glass(i));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(deg: f64) -> Vector2 {
        let a = deg.to_radians();
        Vector2::new(a.cos(), a.sin())
    }

    #[test]
    fn axis_aligned_wall_hit_is_exact() {
        let o = Point2::new(1.0, 2.0);
        let (a, b) = (Point2::new(4.0, -10.0), Point2::new(4.0, 10.0));
        assert_eq!(ray_segment(&o, &dir(0.0), &a, &b), Some(3.0));
        let t = ray_segment(&o, &dir(60.0), &a, &b).unwrap();
        assert!((t - 6.0).abs() < 1e-12, "{t}");
        // Behind the origin, and pointing away: no hit.
        assert_eq!(ray_segment(&o, &dir(180.0), &a, &b), None);
        // Parallel to the wall: no hit.
        assert_eq!(ray_segment(&o, &dir(90.0), &a, &b), None);
        // A short wall ending at y = 3: hit below its end, missed above it.
        let short = Point2::new(4.0, 3.0);
        let t = ray_segment(&o, &dir(-30.0), &a, &short).unwrap();
        assert!((t - 3.0 / 30f64.to_radians().cos()).abs() < 1e-12);
        assert_eq!(ray_segment(&o, &dir(45.0), &a, &short), None);
    }

    #[test]
    fn oblique_wall_hit_is_exact() {
        // The wall x + y = 4 from (0, 4) to (4, 0).
        let (a, b) = (Point2::new(0.0, 4.0), Point2::new(4.0, 0.0));
        let o = Point2::origin();
        let t = ray_segment(&o, &dir(0.0), &a, &b).unwrap();
        assert!((t - 4.0).abs() < 1e-12);
        let t = ray_segment(&o, &dir(45.0), &a, &b).unwrap();
        assert!((t - 8f64.sqrt()).abs() < 1e-12);
        // At 30 degrees: x = t cos30, y = t sin30, x + y = 4.
        let t = ray_segment(&o, &dir(30.0), &a, &b).unwrap();
        let want = 4.0 / (30f64.to_radians().cos() + 30f64.to_radians().sin());
        assert!((t - want).abs() < 1e-12);
        let p = o + dir(30.0) * t;
        assert!((p.x + p.y - 4.0).abs() < 1e-12);
    }

    #[test]
    fn circle_hits_from_outside_and_inside() {
        let c = Point2::new(5.0, 0.0);
        let o = Point2::origin();
        assert!((ray_circle(&o, &dir(0.0), &c, 1.0, false).unwrap() - 4.0).abs() < 1e-12);
        // sin(asin(0.5)) = 0.5: the tangent ray grazes; a steeper one misses.
        assert_eq!(ray_circle(&o, &dir(20.0), &c, 1.0, false), None);
        assert_eq!(ray_circle(&o, &dir(180.0), &c, 1.0, false), None);
        // From inside a round room every direction hits at the radius from its centre.
        for deg in [0.0, 33.0, 90.0, 200.0, -71.0] {
            let t = ray_circle(&Point2::origin(), &dir(deg), &Point2::origin(), 5.0, true).unwrap();
            assert!((t - 5.0).abs() < 1e-12);
        }
        // Off-centre inside: the exit point lies on the circle.
        let o2 = Point2::new(1.0, -2.0);
        let t = ray_circle(&o2, &dir(123.0), &Point2::origin(), 5.0, true).unwrap();
        assert!(((o2 + dir(123.0) * t).coords.norm() - 5.0).abs() < 1e-12);
        // A person the sensor stands in is not seen.
        assert_eq!(ray_circle(&c, &dir(0.0), &c, 1.0, false), None);
    }

    #[test]
    fn scene_takes_the_nearest_hit_within_range() {
        let segs = [
            (Point2::new(3.0, -1.0), Point2::new(3.0, 1.0)),
            (Point2::new(2.0, -1.0), Point2::new(2.0, 1.0)),
        ];
        let people = [Disc {
            center: Point2::new(1.5, 0.0),
            radius_m: 0.2,
        }];
        let scene = Scene {
            segments: &segs,
            circles: &[],
            people: &people,
            glass: &[],
            parked: &[],
        };
        let (t, hit) = scene
            .cast(&Point2::origin(), &dir(0.0), 30.0, true)
            .unwrap();
        assert!((t - 1.3).abs() < 1e-12);
        assert_eq!(hit, Hit::Person(0));
        let (t, hit) = scene
            .cast(&Point2::new(0.0, 0.5), &dir(0.0), 30.0, true)
            .unwrap();
        assert_eq!((t, hit), (2.0, Hit::Segment(1)));
        assert_eq!(scene.cast(&Point2::origin(), &dir(0.0), 1.0, true), None);
        assert_eq!(scene.cast(&Point2::origin(), &dir(180.0), 30.0, true), None);
    }
}

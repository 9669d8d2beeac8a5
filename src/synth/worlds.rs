//! The three world layouts: static geometry, the robot's waypoints and the people's
//! walking area. Everything here is fixed; only the people's lanes depend on the seed.

use crate::geom::{Point2, point_segment_distance};

use super::raycast::Disc;
use super::rng::SplitMix64;
use super::{TruthWall, World};

/// Chords of the truth polygon of a round wall (Sack & Burgard Fig. 7 compares curve fits).
pub(crate) const CIRCLE_CHORDS: usize = 180;
/// Radius of a person, metres.
pub(crate) const PERSON_RADIUS_M: f64 = 0.2;
/// People walking in the hall.
pub(crate) const HALL_PEOPLE: usize = 7;

/// The static part of a world and how the robot moves through it.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    /// Straight walls and furniture edges: ray-cast and truth.
    pub walls: Vec<TruthWall>,
    /// Round walls, ray-cast exactly from either side; truth gets their polygon.
    pub round_walls: Vec<Disc>,
    /// The robot's path; it turns in place at each waypoint.
    pub waypoints: Vec<Point2>,
    /// Heading at the first waypoint, radians.
    pub start_heading_rad: f64,
    /// People walking around.
    pub people: usize,
    /// Corners (min, max) of the box people walk in.
    pub people_area: (Point2, Point2),
    /// A glass pane, used when the run asks for glass (see
    /// [`super::SimOptions::glass_return_share`]); empty for worlds without one.
    pub glass: Vec<TruthWall>,
    /// The outline of an object parked for part of the run (see
    /// [`super::SimOptions::parked_share`]); empty for worlds without one.
    pub parked: Vec<TruthWall>,
}

impl Layout {
    /// The truth walls: the straight walls plus each round wall as a fine polygon.
    pub(crate) fn truth(&self) -> Vec<TruthWall> {
        let mut truth = self.walls.clone();
        for c in &self.round_walls {
            let vertex = |k: usize| {
                let a = std::f64::consts::TAU * k as f64 / CIRCLE_CHORDS as f64;
                Point2::new(
                    c.center.x + c.radius_m * a.cos(),
                    c.center.y + c.radius_m * a.sin(),
                )
            };
            truth.extend((0..CIRCLE_CHORDS).map(|k| TruthWall {
                start: vertex(k),
                end: vertex(k + 1),
            }));
        }
        truth
    }
}

/// The layout of `world`, with walls `thickness_m` thick (0: walls without thickness;
/// see [`super::SimOptions::wall_thickness_m`] for which walls).
pub(crate) fn layout(world: World, thickness_m: f64) -> Layout {
    match world {
        World::Office => office(thickness_m),
        World::Circle => circle(),
        World::Hall => hall(thickness_m),
        World::LongHall => long_hall(),
    }
}

/// Axis-aligned walls collected as intervals on lines, so pieces of one straight wall
/// (a corridor wall and a room wall in line) become one truth wall, and doors cut them.
#[derive(Debug, Default)]
struct AxisWalls {
    /// (horizontal, the fixed coordinate, lo, hi, is a door).
    pieces: Vec<(bool, f64, f64, f64, bool)>,
}

impl AxisWalls {
    /// A horizontal wall at `y` from `x0` to `x1`.
    fn h(&mut self, y: f64, x0: f64, x1: f64) {
        self.pieces.push((true, y, x0, x1, false));
    }
    /// A vertical wall at `x` from `y0` to `y1`.
    fn v(&mut self, x: f64, y0: f64, y1: f64) {
        self.pieces.push((false, x, y0, y1, false));
    }
    /// A door in the horizontal wall at `y`, centred at `x`, `width` wide.
    fn door_h(&mut self, y: f64, x: f64, width: f64) {
        self.pieces
            .push((true, y, x - width / 2.0, x + width / 2.0, true));
    }

    /// The wall pieces: per line, the union of its intervals minus its doors; with a
    /// thickness, each piece as a solid wall (see [`solid`]), grown by half the thickness
    /// at the ends that are not door edges so walls close their corners.
    fn finish(&self, thickness_m: f64) -> Vec<TruthWall> {
        let mut lines: Vec<(bool, f64)> = self.pieces.iter().map(|p| (p.0, p.1)).collect();
        lines.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        lines.dedup();
        let mut out = Vec::new();
        for (horizontal, c) in lines {
            let of = |door: bool| {
                let mut iv: Vec<(f64, f64)> = self
                    .pieces
                    .iter()
                    .filter(|p| p.0 == horizontal && p.1 == c && p.4 == door)
                    .map(|p| (p.2.min(p.3), p.2.max(p.3)))
                    .collect();
                iv.sort_by(|a, b| a.0.total_cmp(&b.0));
                iv
            };
            // Union of the wall intervals.
            let mut union: Vec<(f64, f64)> = Vec::new();
            for (lo, hi) in of(false) {
                match union.last_mut() {
                    Some(last) if lo <= last.1 + 1e-9 => last.1 = last.1.max(hi),
                    _ => union.push((lo, hi)),
                }
            }
            // Minus the doors. Each piece remembers whether its ends are door edges.
            let doors = of(true);
            for (lo, hi) in union {
                let mut from = (lo, false);
                for &(dlo, dhi) in &doors {
                    if dhi <= from.0 || dlo >= hi {
                        continue;
                    }
                    if dlo > from.0 {
                        out.push((horizontal, c, from, (dlo, true)));
                    }
                    from = (from.0.max(dhi), true);
                }
                if hi > from.0 {
                    out.push((horizontal, c, from, (hi, false)));
                }
            }
        }
        let half = 0.5 * thickness_m;
        let mut walls = Vec::new();
        for (horizontal, c, (lo, lo_door), (hi, hi_door)) in out {
            let point = |along: f64, across: f64| {
                if horizontal {
                    Point2::new(along, across)
                } else {
                    Point2::new(across, along)
                }
            };
            if thickness_m <= 0.0 {
                walls.push(TruthWall {
                    start: point(lo, c),
                    end: point(hi, c),
                });
                continue;
            }
            let lo = if lo_door { lo } else { lo - half };
            let hi = if hi_door { hi } else { hi + half };
            walls.extend(solid(point(lo, c), point(hi, c), thickness_m));
        }
        walls
    }
}

/// The four edges of the box `[x0, x1] × [y0, y1]` (a desk, cupboard or pillar).
fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<TruthWall> {
    let c = [
        Point2::new(x0, y0),
        Point2::new(x1, y0),
        Point2::new(x1, y1),
        Point2::new(x0, y1),
    ];
    (0..4)
        .map(|i| TruthWall {
            start: c[i],
            end: c[(i + 1) % 4],
        })
        .collect()
}

fn wall(x0: f64, y0: f64, x1: f64, y1: f64) -> TruthWall {
    TruthWall {
        start: Point2::new(x0, y0),
        end: Point2::new(x1, y1),
    }
}

/// A solid wall `thickness_m` thick along the centre line `a`-`b`: its two faces (at
/// half the thickness on either side) and the two end caps.
fn solid(a: Point2, b: Point2, thickness_m: f64) -> Vec<TruthWall> {
    let d = b - a;
    let n = crate::geom::Vector2::new(-d.y, d.x) / d.norm() * (0.5 * thickness_m);
    let c = [a + n, b + n, b - n, a - n];
    (0..4)
        .map(|i| TruthWall {
            start: c[i],
            end: c[(i + 1) % 4],
        })
        .collect()
}

/// A free-standing wall piece: one segment, or a solid wall when `thickness_m > 0`.
fn piece(x0: f64, y0: f64, x1: f64, y1: f64, thickness_m: f64) -> Vec<TruthWall> {
    if thickness_m > 0.0 {
        solid(Point2::new(x0, y0), Point2::new(x1, y1), thickness_m)
    } else {
        vec![wall(x0, y0, x1, y1)]
    }
}

/// An office floor: a 24 m corridor (y in [0, 2]) open at its east end, four rooms
/// north (y in [2, 6]) and four south (y in [-4, 0]) with 0.9-1.0 m doors, furniture
/// and two free-standing wall pieces. The robot drives east and into six rooms.
fn office(thickness_m: f64) -> Layout {
    let mut w = AxisWalls::default();
    // The corridor: walls along y = 0 and y = 2, closed at x = 0, open at x = 24.
    w.h(0.0, 0.0, 24.0);
    w.h(2.0, 0.0, 24.0);
    w.v(0.0, 0.0, 2.0);
    // North rooms [0, 4], [4, 8.5], [12, 16], [16, 20.5]; blank wall elsewhere.
    w.h(6.0, 0.0, 8.5);
    w.h(6.0, 12.0, 20.5);
    w.v(0.0, 2.0, 6.0);
    for x in [4.0, 8.5, 12.0, 16.0, 20.5] {
        w.v(x, 2.0, 6.0);
    }
    for (x, width) in [(2.95, 0.9), (5.5, 1.0), (13.5, 1.0), (18.0, 1.0)] {
        w.door_h(2.0, x, width);
    }
    // South rooms [2, 6.5], [6.5, 10], [10, 14.5], [17, 21].
    w.h(-4.0, 2.0, 14.5);
    w.h(-4.0, 17.0, 21.0);
    for x in [2.0, 6.5, 10.0, 14.5, 17.0, 21.0] {
        w.v(x, -4.0, 0.0);
    }
    for (x, width) in [(5.5, 1.0), (7.95, 0.9), (11.5, 1.0), (20.0, 1.0)] {
        w.door_h(0.0, x, width);
    }
    let mut walls = w.finish(thickness_m);
    // Furniture, free-standing (at least 0.3 m from the walls).
    for (x0, y0, x1, y1) in [
        (0.5, 4.2, 1.7, 5.0),     // desk, room N1
        (7.0, 3.0, 8.0, 3.5),     // cupboard, room N2
        (4.6, 5.0, 6.4, 5.6),     // table, room N2
        (14.5, 4.5, 15.5, 5.5),   // desk, room N3
        (16.4, 5.0, 17.2, 5.6),   // cupboard, room N4
        (2.6, -3.4, 4.0, -2.6),   // desk, room S1
        (8.8, -2.5, 9.6, -1.0),   // cupboard, room S2
        (12.5, -3.0, 14.0, -2.0), // table, room S3
        (17.5, -3.5, 18.7, -2.9), // desk, room S4
    ] {
        walls.extend(rect(x0, y0, x1, y1));
    }
    // Two short free-standing wall pieces.
    walls.extend(piece(19.0, 3.0, 19.0, 4.5, thickness_m));
    walls.extend(piece(7.0, -3.0, 8.2, -3.0, thickness_m));

    // East along the corridor, into rooms N1, N2, S1, S3, N3, N4 and back out.
    let mut waypoints = vec![Point2::new(0.8, 1.0)];
    for (x, y_in) in [
        (2.95, 4.2),
        (5.5, 4.2),
        (5.5, -2.5),
        (11.5, -2.5),
        (13.5, 4.2),
        (18.0, 4.2),
    ] {
        waypoints.push(Point2::new(x, 1.0));
        waypoints.push(Point2::new(x, y_in));
        waypoints.push(Point2::new(x, 1.0));
    }
    waypoints.dedup();
    waypoints.push(Point2::new(23.0, 1.0));
    Layout {
        walls,
        round_walls: Vec::new(),
        waypoints,
        start_heading_rad: 0.0,
        people: 0,
        people_area: (Point2::origin(), Point2::origin()),
        glass: Vec::new(),
        parked: Vec::new(),
    }
}

/// A round room of radius 5 m; the robot drives a lap at 2.5 m from the centre, then
/// one at 3.5 m.
fn circle() -> Layout {
    let lap = |r: f64| {
        (0..=72).map(move |k| {
            let a = (5.0 * k as f64).to_radians();
            Point2::new(r * a.cos(), r * a.sin())
        })
    };
    let waypoints = lap(2.5).chain(lap(3.5)).collect();
    Layout {
        walls: Vec::new(),
        round_walls: vec![Disc {
            center: Point2::origin(),
            radius_m: 5.0,
        }],
        waypoints,
        start_heading_rad: std::f64::consts::FRAC_PI_2,
        people: 0,
        people_area: (Point2::origin(), Point2::origin()),
        glass: Vec::new(),
        parked: Vec::new(),
    }
}

/// A 20 m × 15 m hall with six square pillars and two wall stubs; the robot drives a
/// serpentine between the pillar rows while people walk.
fn hall(thickness_m: f64) -> Layout {
    let mut walls = rect(0.0, 0.0, 20.0, 15.0);
    for y in [5.0, 10.0] {
        for x in [5.0, 10.0, 15.0] {
            walls.extend(rect(x - 0.3, y - 0.3, x + 0.3, y + 0.3));
        }
    }
    walls.extend(piece(0.0, 5.0, 1.5, 5.0, thickness_m));
    walls.extend(piece(18.5, 10.0, 20.0, 10.0, thickness_m));
    let waypoints = [
        (2.5, 2.5),
        (17.5, 2.5),
        (17.5, 7.5),
        (2.5, 7.5),
        (2.5, 12.5),
        (17.5, 12.5),
    ]
    .iter()
    .map(|&(x, y)| Point2::new(x, y))
    .collect();
    Layout {
        walls,
        round_walls: Vec::new(),
        waypoints,
        start_heading_rad: 0.0,
        people: HALL_PEOPLE,
        people_area: (Point2::new(1.0, 1.0), Point2::new(19.0, 14.0)),
        // A glass partition between the pillars at (5, 10) and (10, 10), seen from the
        // second and third rows of the serpentine.
        glass: vec![wall(5.3, 10.0, 9.7, 10.0)],
        // A 1 m x 0.6 m cart 0.9 m beside the middle row, seen from the first two legs
        // while it stands and from the last two after it left.
        parked: rect(11.5, 8.4, 12.5, 9.0),
    }
}

/// A 28 m × 12 m hall with two rows of three square pillars; the robot drives a
/// serpentine of three 23 m legs while people walk. From the ends of the legs the far
/// end wall is 25.5 m away, and the long walls are seen at grazing angles over 25 m, so
/// a heading error moves their far points by up to 13 cm (0.3 degree at 25 m).
fn long_hall() -> Layout {
    let mut walls = rect(0.0, 0.0, 28.0, 12.0);
    for y in [4.25, 7.75] {
        for x in [7.0, 14.0, 21.0] {
            walls.extend(rect(x - 0.3, y - 0.3, x + 0.3, y + 0.3));
        }
    }
    let waypoints = [
        (2.5, 2.2),
        (25.5, 2.2),
        (25.5, 6.0),
        (2.5, 6.0),
        (2.5, 9.8),
        (25.5, 9.8),
    ]
    .iter()
    .map(|&(x, y)| Point2::new(x, y))
    .collect();
    Layout {
        walls,
        round_walls: Vec::new(),
        waypoints,
        start_heading_rad: 0.0,
        people: HALL_PEOPLE,
        people_area: (Point2::new(1.0, 1.0), Point2::new(27.0, 11.0)),
        glass: Vec::new(),
        parked: Vec::new(),
    }
}

/// A person walking to and fro on a straight lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Walker {
    /// One end of the lane.
    pub a: Point2,
    /// The other end.
    pub b: Point2,
    /// Walking speed, m/s.
    pub speed_mps: f64,
    /// Distance walked at time 0 (along the lane and back), metres.
    pub phase_m: f64,
}

impl Walker {
    /// Where the person is at time `t_s`.
    pub(crate) fn at(&self, t_s: f64) -> Disc {
        let len = (self.b - self.a).norm();
        let s = (self.phase_m + self.speed_mps * t_s).rem_euclid(2.0 * len);
        let along = if s > len { 2.0 * len - s } else { s };
        Disc {
            center: self.a + (self.b - self.a) * (along / len),
            radius_m: PERSON_RADIUS_M,
        }
    }
}

/// Distance between segments `a`-`b` and `c`-`d` (0 when they cross).
pub(crate) fn segment_segment_distance(a: &Point2, b: &Point2, c: &Point2, d: &Point2) -> f64 {
    let orient = |p: &Point2, q: &Point2, r: &Point2| (q - p).perp(&(r - p));
    let (d1, d2) = (orient(a, b, c), orient(a, b, d));
    let (d3, d4) = (orient(c, d, a), orient(c, d, b));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// Least clearance between a lane and the static walls, metres.
const LANE_CLEARANCE_M: f64 = 0.5;
/// Shortest lane, metres.
const LANE_MIN_LENGTH_M: f64 = 5.0;

/// The seeded lanes of `layout.people` walkers: straight lanes at least 5 m long inside
/// the people's box, at least 0.5 m from every static wall, speeds 0.5-1.3 m/s.
pub(crate) fn walkers(layout: &Layout, rng: &mut SplitMix64) -> Vec<Walker> {
    let (lo, hi) = layout.people_area;
    let mut out = Vec::with_capacity(layout.people);
    for _ in 0..layout.people {
        // Rejection sampling; a layout leaves plenty of room, the bound only guards
        // against a layout that leaves none (then the person is left out).
        for _ in 0..10_000 {
            let a = Point2::new(rng.uniform(lo.x, hi.x), rng.uniform(lo.y, hi.y));
            let b = Point2::new(rng.uniform(lo.x, hi.x), rng.uniform(lo.y, hi.y));
            let len = (b - a).norm();
            if len < LANE_MIN_LENGTH_M {
                continue;
            }
            let clear = layout
                .walls
                .iter()
                .all(|w| segment_segment_distance(&a, &b, &w.start, &w.end) >= LANE_CLEARANCE_M);
            if clear {
                let speed_mps = rng.uniform(0.5, 1.3);
                let phase_m = rng.uniform(0.0, 2.0 * len);
                out.push(Walker {
                    a,
                    b,
                    speed_mps,
                    phase_m,
                });
                break;
            }
        }
    }
    out
}

//! Seeded simulated worlds with known truth: registered laser scans of an office floor,
//! a round room and a hall with people walking, plus the true walls and, per beam,
//! whether it hit a person.
//!
//! Parameters (all fixed; the seed picks only the noise and the people's lanes):
//!
//! - sensor: the FLASER convention, [`BEAMS`] = 360 beams [`ANGLE_INCREMENT_RAD`] =
//!   0.5 degrees apart from [`ANGLE_MIN_RAD`] = -90 degrees, so a loader that derives
//!   the angles from the beam count reproduces them; max range [`MAX_RANGE_M`] = 30 m;
//!   range noise Gaussian with [`RANGE_SIGMA_M`] = 1 cm, truncated at ±4σ;
//! - motion: turn in place at each waypoint (0.5 rad/s), drive straight (0.5 m/s); a
//!   scan every 0.25 m of travel or 10 degrees of turn; the paths keep at least 0.4 m
//!   from every wall;
//! - people (hall only): 7 discs of radius 0.2 m, each walking to and fro on a seeded
//!   straight lane (at least 5 m long, 0.5 m from every wall) at 0.5-1.3 m/s; a person
//!   who would come within [`PERSON_STEPS_ASIDE_M`] = 0.3 m of the sensor steps aside
//!   (is left out of that scan), so no range is shorter than that.
//!
//! Algorithm of [`simulate`]:
//!
//! 1. build the world's layout: walls and furniture edges as segments (axis-aligned
//!    pieces on one line merged, door openings cut out), round walls as exact circles;
//! 2. seed the people's lanes from `seed`;
//! 3. walk the robot along its waypoints, emitting a pose (and a time stamp) per scan;
//! 4. for each scan and beam, cast the ray exactly against every segment, round wall and
//!    person (placed at the scan's time) and take the nearest hit within 30 m; no hit is
//!    [`NO_RETURN`]; a hit gets noise `σ·z`, `z` a truncated standard normal from a
//!    SplitMix64 stream seeded with `seed`, drawn in scan and beam order;
//! 5. label the beam dynamic when the nearest hit was a person (or the parked cart, below).
//!
//! Changing scenes and glass ([`SimOptions::parked_share`], [`SimOptions::glass_return_share`],
//! hall only, off by default): a 1 m × 0.6 m cart stands beside the middle row for the first
//! share of the scans and is gone afterwards (its returns are labelled dynamic, it is not a
//! truth wall), and a 4.4 m glass pane between two pillars returns each beam with the given
//! probability (drawn from its own stream, one draw per beam of the run) and lets the rest
//! pass to whatever lies behind (it is a truth wall). The people's lanes keep 0.5 m from
//! both when they are on.
//!
//! Registration blur and thick walls ([`SimOptions`], off by default): real logs are
//! SLAM-corrected, and their poses carry an error of a few centimetres and a few tenths of
//! a degree that wanders slowly along the trajectory, so one wall seen from many poses is
//! a band, not a line. With `pose_noise_m` / `pose_noise_deg` set, each scan is still cast
//! from the true pose but the log records `true pose + e_k`, where `e = (ex, ey, eθ)` is a
//! stationary Gauss-Markov (Ornstein-Uhlenbeck) process along the path:
//! `e_k = ρ e_{k-1} + sqrt(1 - ρ²) σ z_k`, `ρ = exp(-Δs_k / L)`, with `Δs_k` the travel
//! since the last scan plus [`POSE_NOISE_TURN_M_PER_RAD`] × the turn, `L` =
//! [`POSE_NOISE_CORRELATION_M`] = 5 m, `σ` the given standard deviation per axis and `z` a
//! standard normal truncated at 4σ, from its own stream (so the range noise of a blurred
//! run is the same as the clean run's). With [`SimOptions::pose_noise_memory_scans`] set,
//! `ρ = exp(-1 / M)` per scan instead: the error's memory is `M` scans whatever the robot
//! travelled. Real SLAM-corrected logs keep one error over tens of scans (between two
//! loop closures or scan-matcher corrections); 50 scans of the hall are about 12 m of
//! travel, so whole stretches of the path see a wall 20 m away rotated by the same 0.3
//! degrees, 10 cm beside where the stretch near it sees it (Sack & Burgard's maps are
//! built from such logs; `SimOptions::FAR_BLUR`). [`SimOptions::max_range_m`] sets the
//! sensor's max range (30 m by default). With `wall_thickness_m` set, the office's walls and
//! the free-standing wall pieces of the office and hall become solid: two faces that far
//! apart and end caps at doors and free ends, each face a truth wall (faces run on through
//! the walls they meet by half the thickness, where they cannot be seen).
//!
//! Choices: the scan is instantaneous (no motion during a sweep), so every return lies
//! within 4σ of the truth along its beam (of the true pose; the logged pose differs by the
//! blur when it is on); walls have no thickness unless asked (both faces are one truth
//! segment); people step aside rather than touch the sensor (above); the round
//! wall's truth is a polygon of 180 inscribed chords (at most 0.8 mm
//! from the circle), while the data is cast against the exact circle, so it is truly
//! curved. The office corridor is open at its east end, so beams leaving through it are
//! no-returns.

mod motion;
mod raycast;
use crate::rng;
mod worlds;

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::{Point2, Vector2, point_segment_distance};
use crate::scan::{NO_RETURN, Scan};
use crate::segment::{LineMapJson, SegmentJson};

pub use raycast::Disc;

/// Beams per scan.
pub const BEAMS: usize = 360;
/// Angle of beam 0 in the sensor frame, radians (-90 degrees).
pub const ANGLE_MIN_RAD: f64 = -std::f64::consts::FRAC_PI_2;
/// Angle between beams, radians (0.5 degrees).
pub const ANGLE_INCREMENT_RAD: f64 = std::f64::consts::PI / 360.0;
/// Max range, metres: beams that hit nothing closer are no-returns.
pub const MAX_RANGE_M: f64 = 30.0;
/// Standard deviation of the range noise, metres.
pub const RANGE_SIGMA_M: f64 = 0.01;
/// The noise is truncated at this many standard deviations.
pub const NOISE_TRUNCATION_SIGMAS: f64 = 4.0;
/// The no-return value written to logs, metres (CARMEN's sentinel).
pub const NO_RETURN_SENTINEL_M: f32 = 81.91;

/// A simulated world.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum World {
    /// An office floor: corridor, rooms, doors, furniture.
    Office,
    /// A circular room.
    Circle,
    /// A large hall with people walking.
    Hall,
    /// A long hall (28 m × 12 m) with people walking, whose end walls are seen from up
    /// to 25 m and whose long walls at grazing angles over 25 m: far views under blur.
    LongHall,
}

impl World {
    /// All worlds.
    pub const ALL: [World; 4] = [World::Office, World::Circle, World::Hall, World::LongHall];

    /// Lower-case name, the stem of the world's files.
    pub fn name(self) -> &'static str {
        match self {
            World::Office => "office",
            World::Circle => "circle",
            World::Hall => "hall",
            World::LongHall => "long-hall",
        }
    }
}

impl std::fmt::Display for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Correlation length of the logged pose error along the path, metres.
pub const POSE_NOISE_CORRELATION_M: f64 = 5.0;
/// Turning counts as this much travel per radian for the pose error's wander, metres.
pub const POSE_NOISE_TURN_M_PER_RAD: f64 = 1.0;

/// How dirty a simulated run is: registration blur of the logged poses and wall
/// thickness. The default is clean (exact poses, walls without thickness).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SimOptions {
    /// Standard deviation of the logged position error per axis, metres.
    pub pose_noise_m: f64,
    /// Standard deviation of the logged heading error, degrees.
    pub pose_noise_deg: f64,
    /// Thickness of the office's walls and of free-standing wall pieces, metres (0: none).
    pub wall_thickness_m: f64,
    /// Share of the beams the hall's glass pane returns, the rest pass through it (0: no
    /// glass; worlds without a pane ignore it).
    #[serde(default)]
    pub glass_return_share: f64,
    /// Share of the run, from its first scan, during which the hall's cart stands in it;
    /// then it is gone (0: no cart; worlds without one ignore it).
    #[serde(default)]
    pub parked_share: f64,
    /// Memory of the logged pose error, in scans: the error's correlation falls to `1/e`
    /// over this many scans, whatever the robot travelled between them (0: the error
    /// wanders over [`POSE_NOISE_CORRELATION_M`] of travel, the default).
    #[serde(default)]
    pub pose_noise_memory_scans: f64,
    /// Max range of the simulated sensor, metres: beams that hit nothing closer are
    /// no-returns (0: [`MAX_RANGE_M`], the default).
    #[serde(default)]
    pub max_range_m: f64,
}

impl SimOptions {
    /// The blur at which the simulator's per-point error matches real SLAM-corrected
    /// logs (2 cm and 0.3 degrees), with 15 cm thick walls.
    pub const BLURRED: SimOptions = SimOptions {
        pose_noise_m: 0.02,
        pose_noise_deg: 0.3,
        wall_thickness_m: 0.15,
        glass_return_share: 0.0,
        parked_share: 0.0,
        pose_noise_memory_scans: 0.0,
        max_range_m: 0.0,
    };

    /// Far walls under blur ([`World::LongHall`]): the [`SimOptions::BLURRED`] blur
    /// without thick walls, but with an error that wanders over 50 scans (about 12 m of
    /// travel instead of 5 m) and a 25 m max range, so whole runs of scans see a far wall
    /// 5-13 cm beside where the near scans see it (`linemap synth --world long-hall
    /// --pose-noise 0.02 0.3 --pose-noise-memory 50 --max-range 25`).
    pub const FAR_BLUR: SimOptions = SimOptions {
        wall_thickness_m: 0.0,
        pose_noise_memory_scans: 50.0,
        max_range_m: 25.0,
        ..SimOptions::BLURRED
    };

    /// True when the logged poses carry an error.
    pub fn has_pose_noise(&self) -> bool {
        self.pose_noise_m > 0.0 || self.pose_noise_deg > 0.0
    }

    /// The sensor's max range, metres ([`SimOptions::max_range_m`], or [`MAX_RANGE_M`]).
    pub fn max_range(&self) -> f64 {
        if self.max_range_m > 0.0 {
            self.max_range_m
        } else {
            MAX_RANGE_M
        }
    }

    /// The correlation of the pose error between two scans `ds` metres of travel (with
    /// turns counted) apart: `exp(-1 / memory)` with a memory in scans, else
    /// `exp(-ds / L)`.
    fn pose_noise_rho(&self, ds: f64) -> f64 {
        if self.pose_noise_memory_scans > 0.0 {
            (-1.0 / self.pose_noise_memory_scans).exp()
        } else {
            (-ds / POSE_NOISE_CORRELATION_M).exp()
        }
    }
}

/// The runs bundled in `data/`, all with seed 1: file stem, world and options.
pub const BUNDLED: [(&str, World, SimOptions); 5] = [
    ("office", World::Office, CLEAN),
    ("circle", World::Circle, CLEAN),
    ("hall", World::Hall, CLEAN),
    ("office-blur", World::Office, SimOptions::BLURRED),
    ("hall-blur", World::Hall, SimOptions::BLURRED),
];

const CLEAN: SimOptions = SimOptions {
    pose_noise_m: 0.0,
    pose_noise_deg: 0.0,
    wall_thickness_m: 0.0,
    glass_return_share: 0.0,
    parked_share: 0.0,
    pose_noise_memory_scans: 0.0,
    max_range_m: 0.0,
};

/// A static wall or furniture edge of a simulated world, world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthWall {
    /// One end.
    pub start: Point2,
    /// The other end.
    pub end: Point2,
}

impl TruthWall {
    /// Distance from `p` to the wall, metres.
    pub fn distance(&self, p: &Point2) -> f64 {
        point_segment_distance(p, &self.start, &self.end)
    }

    /// Length, metres.
    pub fn length(&self) -> f64 {
        (self.end - self.start).norm()
    }
}

/// A simulated run.
#[derive(Debug, Clone, PartialEq)]
pub struct Sim {
    /// The world.
    pub world: World,
    /// The seed it was made with.
    pub seed: u64,
    /// Blur and wall thickness.
    pub options: SimOptions,
    /// Registered scans; `world_from_sensor` is the logged pose (the true pose unless
    /// the options add pose noise).
    pub scans: Vec<Scan>,
    /// The true pose of each scan.
    pub true_poses: Vec<crate::scan::Pose2>,
    /// The static walls and furniture edges, sorted (see [`crate::segment::sort_segments`]).
    pub truth: Vec<TruthWall>,
    /// Per scan, per beam: true when the beam hit a person.
    pub dynamic: Vec<Vec<bool>>,
}

/// Counts of a simulated run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimStats {
    /// Scans.
    pub scans: usize,
    /// Beams in all scans.
    pub beams: usize,
    /// Returns (beams that hit something within the max range).
    pub returns: usize,
    /// No-return beams.
    pub no_returns: usize,
    /// Returns from people.
    pub dynamic_returns: usize,
    /// Truth walls.
    pub truth_walls: usize,
    /// Total truth length, metres.
    pub truth_length_m: f64,
    /// Length of the robot's path, metres.
    pub path_length_m: f64,
    /// Time from the first to the last scan, seconds.
    pub duration_s: f64,
}

impl Sim {
    /// The counts of this run.
    pub fn stats(&self) -> SimStats {
        let beams = self.scans.iter().map(|s| s.ranges_m.len()).sum();
        let returns = self.scans.iter().map(Scan::return_count).sum();
        let path_length_m = self
            .true_poses
            .windows(2)
            .map(|w| (w[1].origin() - w[0].origin()).norm())
            .sum();
        SimStats {
            scans: self.scans.len(),
            beams,
            returns,
            no_returns: beams - returns,
            dynamic_returns: self.dynamic.iter().flatten().filter(|d| **d).count(),
            truth_walls: self.truth.len(),
            truth_length_m: self.truth.iter().map(TruthWall::length).sum(),
            path_length_m,
            duration_s: match (self.scans.first(), self.scans.last()) {
                (Some(a), Some(b)) => b.stamp_s - a.stamp_s,
                _ => 0.0,
            },
        }
    }
}

/// Seed of the people's lanes, derived from the run's seed so it is a stream apart from
/// the noise.
fn people_seed(seed: u64) -> u64 {
    seed ^ 0xA5A5_5A5A_C3C3_3C3C
}

/// Seed of the logged pose error, a stream apart from the range noise and the lanes.
fn pose_noise_seed(seed: u64) -> u64 {
    seed ^ 0x5EED_0FB1_0B0F_u64
}

/// Seed of the glass pane's return draws, a stream apart from all others.
fn glass_seed(seed: u64) -> u64 {
    seed ^ 0x06_1A55_CAFE_u64
}

/// The layout whose walls the people's lanes keep clear of: the thin static walls plus
/// the glass pane and the cart when the run has them (thickness does not move people).
fn lane_layout(world: World, opts: &SimOptions) -> worlds::Layout {
    let mut layout = worlds::layout(world, 0.0);
    if opts.glass_return_share > 0.0 {
        layout.walls.extend(layout.glass.iter().copied());
    }
    if opts.parked_share > 0.0 {
        layout.walls.extend(layout.parked.iter().copied());
    }
    layout
}

fn walkers_of(world: World, seed: u64, opts: &SimOptions) -> Vec<worlds::Walker> {
    worlds::walkers(
        &lane_layout(world, opts),
        &mut rng::SplitMix64::new(people_seed(seed)),
    )
}

/// The logged poses: `true pose + e_k` with `e` the Gauss-Markov process of the module
/// docs; the true poses when `opts` has no pose noise.
fn logged_poses(
    poses: &[crate::scan::Pose2],
    opts: &SimOptions,
    seed: u64,
) -> Vec<crate::scan::Pose2> {
    if !opts.has_pose_noise() {
        return poses.to_vec();
    }
    let mut rng = rng::SplitMix64::new(pose_noise_seed(seed));
    let sigma = [
        opts.pose_noise_m,
        opts.pose_noise_m,
        opts.pose_noise_deg.to_radians(),
    ];
    let mut draw = |e: &mut [f64; 3], rho: f64| {
        let k = (1.0 - rho * rho).max(0.0).sqrt();
        for (ei, si) in e.iter_mut().zip(sigma) {
            *ei = rho * *ei + k * si * rng.truncated_normal(NOISE_TRUNCATION_SIGMAS);
        }
    };
    let mut e = [0.0; 3];
    draw(&mut e, 0.0);
    let mut out = Vec::with_capacity(poses.len());
    for (k, p) in poses.iter().enumerate() {
        if k > 0 {
            let q = &poses[k - 1];
            let ds = (p.origin() - q.origin()).norm()
                + POSE_NOISE_TURN_M_PER_RAD
                    * crate::geom::wrap_angle(p.theta_rad - q.theta_rad).abs();
            draw(&mut e, opts.pose_noise_rho(ds));
        }
        out.push(crate::scan::Pose2 {
            x_m: p.x_m + e[0],
            y_m: p.y_m + e[1],
            theta_rad: crate::geom::wrap_angle(p.theta_rad + e[2]),
        });
    }
    out
}

/// Simulates `world` with `seed`; the same seed gives the same run, bit for bit.
///
/// ```
/// use linemap::synth::{World, simulate};
///
/// let sim = simulate(World::Circle, 1);
/// assert_eq!(sim, simulate(World::Circle, 1));
/// // Every beam of the round room returns, close to the 5 m wall.
/// let p = sim.scans[0].endpoint_in_world(180).expect("a return");
/// assert!((p.coords.norm() - 5.0).abs() < 0.05);
/// ```
pub fn simulate(world: World, seed: u64) -> Sim {
    simulate_with(world, seed, &SimOptions::default())
}

/// Simulates `world` with `seed` and the blur and wall thickness of `opts`.
///
/// ```
/// use linemap::synth::{SimOptions, World, simulate, simulate_with};
///
/// let clean = simulate(World::Office, 1);
/// let blurred = simulate_with(World::Office, 1, &SimOptions { wall_thickness_m: 0.0, ..SimOptions::BLURRED });
/// // Cast from the same true poses: the same ranges, other logged poses.
/// assert_eq!(clean.scans[5].ranges_m, blurred.scans[5].ranges_m);
/// assert_ne!(clean.scans[5].world_from_sensor, blurred.scans[5].world_from_sensor);
/// ```
pub fn simulate_with(world: World, seed: u64, opts: &SimOptions) -> Sim {
    // 1. The layout; 2. the people's lanes.
    let layout = worlds::layout(world, opts.wall_thickness_m);
    let walkers = walkers_of(world, seed, opts);
    let as_pairs = |walls: &[TruthWall]| -> Vec<(Point2, Point2)> {
        walls.iter().map(|w| (w.start, w.end)).collect()
    };
    let segments = as_pairs(&layout.walls);
    let glass = if opts.glass_return_share > 0.0 {
        as_pairs(&layout.glass)
    } else {
        Vec::new()
    };
    let parked = as_pairs(&layout.parked);
    let mut noise = rng::SplitMix64::new(seed);
    let mut glass_draws = rng::SplitMix64::new(glass_seed(seed));

    // 3. The robot's scan poses.
    let poses = motion::scan_poses(&layout.waypoints, layout.start_heading_rad);
    let true_poses: Vec<crate::scan::Pose2> = poses.iter().map(|p| p.pose).collect();
    let logged = logged_poses(&true_poses, opts, seed);
    let n_scans = poses.len();
    let mut scans = Vec::with_capacity(n_scans);
    let mut dynamic = Vec::with_capacity(n_scans);
    for (k, (stamped, logged_pose)) in poses.into_iter().zip(&logged).enumerate() {
        let people = people_near(&walkers, stamped.t_s, &stamped.pose.origin());
        let scene = raycast::Scene {
            segments: &segments,
            circles: &layout.round_walls,
            people: &people,
            glass: &glass,
            parked: if parked_at(k, n_scans, opts) {
                &parked
            } else {
                &[]
            },
        };
        let pose = stamped.pose;
        let origin = pose.origin();
        let mut ranges_m = Vec::with_capacity(BEAMS);
        let mut labels = Vec::with_capacity(BEAMS);
        for i in 0..BEAMS {
            // 4. Nearest exact hit, plus noise.
            let angle = pose.theta_rad + ANGLE_MIN_RAD + i as f64 * ANGLE_INCREMENT_RAD;
            let dir = Vector2::new(angle.cos(), angle.sin());
            // Drawn for every beam of a run with glass, so the draws follow scan and
            // beam order whatever the beam meets.
            let glass_returns =
                !glass.is_empty() && glass_draws.uniform(0.0, 1.0) < opts.glass_return_share;
            match scene.cast(&origin, &dir, opts.max_range(), glass_returns) {
                Some((t, hit)) => {
                    let z = noise.truncated_normal(NOISE_TRUNCATION_SIGMAS);
                    ranges_m.push((t + RANGE_SIGMA_M * z) as f32);
                    // 5. The label: people and the parked cart are not part of the map.
                    labels.push(matches!(
                        hit,
                        raycast::Hit::Person(_) | raycast::Hit::Parked(_)
                    ));
                }
                None => {
                    ranges_m.push(NO_RETURN);
                    labels.push(false);
                }
            }
        }
        scans.push(Scan {
            stamp_s: stamped.t_s,
            world_from_sensor: *logged_pose,
            angle_min_rad: ANGLE_MIN_RAD,
            angle_increment_rad: ANGLE_INCREMENT_RAD,
            ranges_m,
        });
        dynamic.push(labels);
    }

    let mut truth = layout.truth();
    truth.extend(glass.iter().map(|&(start, end)| TruthWall { start, end }));
    Sim {
        world,
        seed,
        options: *opts,
        scans,
        true_poses,
        truth: sorted_truth(truth),
        dynamic,
    }
}

/// True when the cart stands in scan `k` of `n`: during the first `parked_share` of the run.
fn parked_at(k: usize, n: usize, opts: &SimOptions) -> bool {
    opts.parked_share > 0.0 && (k as f64) < opts.parked_share * n as f64
}

/// The truth walls in the canonical map order: each wall's lexicographically smaller end
/// first, walls by start x, start y, then length.
fn sorted_truth(mut truth: Vec<TruthWall>) -> Vec<TruthWall> {
    for w in &mut truth {
        if (w.end.x, w.end.y) < (w.start.x, w.start.y) {
            std::mem::swap(&mut w.start, &mut w.end);
        }
    }
    truth.sort_by(|a, b| {
        a.start
            .x
            .total_cmp(&b.start.x)
            .then(a.start.y.total_cmp(&b.start.y))
            .then(a.length().total_cmp(&b.length()))
    });
    truth
}

/// A person whose outline would come closer to the sensor than this steps aside: they
/// are left out of that scan, metres.
pub const PERSON_STEPS_ASIDE_M: f64 = 0.3;

/// The people at time `t_s` seen by a sensor at `origin`: all but those who step aside.
fn people_near(walkers: &[worlds::Walker], t_s: f64, origin: &Point2) -> Vec<Disc> {
    walkers
        .iter()
        .map(|w| w.at(t_s))
        .filter(|d| (d.center - origin).norm() - d.radius_m >= PERSON_STEPS_ASIDE_M)
        .collect()
}

/// The people of scan `scan_index` of a run of `world` with `seed`, as the sensor saw
/// them (empty for worlds without people, and when the index is out of range).
pub fn people_in_scan(sim: &Sim, scan_index: usize) -> Vec<Disc> {
    let Some(scan) = sim.scans.get(scan_index) else {
        return Vec::new();
    };
    let walkers = walkers_of(sim.world, sim.seed, &sim.options);
    people_near(&walkers, scan.stamp_s, &sim.true_poses[scan_index].origin())
}

/// All people of `world` run with `seed` and `opts` at time `t_s`, wherever the robot is
/// (empty for worlds without people).
pub fn people_at(world: World, seed: u64, opts: &SimOptions, t_s: f64) -> Vec<Disc> {
    walkers_of(world, seed, opts)
        .iter()
        .map(|w| w.at(t_s))
        .collect()
}

/// The glass pane(s) of `world` (empty for worlds without glass), whether a run uses
/// them or not (see [`SimOptions::glass_return_share`]).
pub fn glass_walls(world: World) -> Vec<TruthWall> {
    worlds::layout(world, 0.0).glass
}

/// The edges of the object `world` parks for part of a run (empty for worlds without
/// one; see [`SimOptions::parked_share`]).
pub fn parked_walls(world: World) -> Vec<TruthWall> {
    worlds::layout(world, 0.0).parked
}

/// The truth walls as a line map (end points only).
pub fn truth_json(sim: &Sim) -> LineMapJson {
    LineMapJson {
        frame: "world".into(),
        units: "m".into(),
        method: Some("truth".into()),
        segments: sim
            .truth
            .iter()
            .map(|w| SegmentJson::from_ends(w.start, w.end))
            .collect(),
    }
}

/// The per-beam labels of a run, as written to `<world>.labels.json`.
///
/// A beam is dynamic when it returned from a person or the parked cart; every other beam
/// (a return from a wall or glass, or a no-return) is static.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelsJson {
    /// The world.
    pub world: World,
    /// The seed.
    pub seed: u64,
    /// Beams per scan.
    pub beams_per_scan: usize,
    /// Dynamic beams in all scans.
    pub dynamic_beams: usize,
    /// Per scan, in log order, the indices of its dynamic beams, ascending.
    pub dynamic: Vec<Vec<u32>>,
}

impl LabelsJson {
    /// The labels as per scan, per beam flags (true = dynamic), like [`Sim::dynamic`].
    pub fn to_mask(&self) -> Vec<Vec<bool>> {
        self.dynamic
            .iter()
            .map(|idx| {
                let mut m = vec![false; self.beams_per_scan];
                for &i in idx {
                    if let Some(f) = m.get_mut(i as usize) {
                        *f = true;
                    }
                }
                m
            })
            .collect()
    }
}

/// The labels of `sim`.
pub fn labels_json(sim: &Sim) -> LabelsJson {
    let dynamic: Vec<Vec<u32>> = sim
        .dynamic
        .iter()
        .map(|beams| {
            beams
                .iter()
                .enumerate()
                .filter(|(_, d)| **d)
                .map(|(i, _)| i as u32)
                .collect()
        })
        .collect();
    LabelsJson {
        world: sim.world,
        seed: sim.seed,
        beams_per_scan: BEAMS,
        dynamic_beams: dynamic.iter().map(Vec::len).sum(),
        dynamic,
    }
}

/// The gzipped FLASER log of `sim`, with a comment header naming world and seed.
pub fn log_gz(sim: &Sim) -> std::io::Result<Vec<u8>> {
    let mut text = Vec::new();
    writeln!(
        text,
        "# linemap synth: world {}, seed {}, {} scans, {BEAMS} beams 0.5 deg apart from -90 deg, \
         max range {MAX_RANGE_M} m, no-return {NO_RETURN_SENTINEL_M}, range noise sigma {RANGE_SIGMA_M} m",
        sim.world,
        sim.seed,
        sim.scans.len(),
    )?;
    let o = &sim.options;
    if o.has_pose_noise() && o.pose_noise_memory_scans > 0.0 {
        writeln!(
            text,
            "# logged poses blurred: sigma {} m, {} deg, wandering over {} scans",
            o.pose_noise_m, o.pose_noise_deg, o.pose_noise_memory_scans
        )?;
    } else if o.has_pose_noise() {
        writeln!(
            text,
            "# logged poses blurred: sigma {} m, {} deg, wandering over {POSE_NOISE_CORRELATION_M} m of travel",
            o.pose_noise_m, o.pose_noise_deg
        )?;
    }
    if o.max_range_m > 0.0 {
        writeln!(text, "# sensor max range {} m", o.max_range_m)?;
    }
    if o.wall_thickness_m > 0.0 {
        writeln!(text, "# walls {} m thick", o.wall_thickness_m)?;
    }
    if o.glass_return_share > 0.0 {
        writeln!(
            text,
            "# glass pane returns {} of the beams",
            o.glass_return_share
        )?;
    }
    if o.parked_share > 0.0 {
        writeln!(
            text,
            "# cart parked for the first {} of the scans",
            o.parked_share
        )?;
    }
    crate::io::carmen::write_flaser(&mut text, &sim.scans, NO_RETURN_SENTINEL_M)?;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    gz.write_all(&text)?;
    gz.finish()
}

/// Simulates `world` with `seed` and writes its files into `out_dir`; see [`write_sim`].
pub fn write_world(world: World, seed: u64, out_dir: &Path) -> Result<()> {
    write_sim(&simulate(world, seed), out_dir)
}

/// Writes, atomically, into `out_dir` (created if missing): `<world>.log.gz` (the
/// gzipped FLASER log, no-returns written as 81.91), `<world>.truth.json` (the truth
/// walls as a line map) and `<world>.labels.json` (the per-beam dynamic labels,
/// [`LabelsJson`], on one line).
pub fn write_sim(sim: &Sim, out_dir: &Path) -> Result<()> {
    write_sim_as(sim, sim.world.name(), out_dir)
}

/// [`write_sim`] with the file stem `stem` instead of the world's name
/// (`<stem>.log.gz`, `<stem>.truth.json`, `<stem>.labels.json`).
pub fn write_sim_as(sim: &Sim, stem: &str, out_dir: &Path) -> Result<()> {
    // One set, the log renamed last (`crate::output`).
    let mut set = crate::output::OutputSet::new(out_dir)?;
    let json = |r: serde_json::Result<Vec<u8>>| {
        let mut bytes = r.map_err(|e| Error::Config(format!("json: {e}")))?;
        bytes.push(b'\n');
        Ok::<_, Error>(bytes)
    };
    set.stage(
        &format!("{stem}.truth.json"),
        &json(serde_json::to_vec_pretty(&truth_json(sim)))?,
    )?;
    set.stage(
        &format!("{stem}.labels.json"),
        &json(serde_json::to_vec(&labels_json(sim)))?,
    )?;
    let log_name = format!("{stem}.log.gz");
    let log = log_gz(sim).map_err(|source| Error::Io {
        action: "compressing",
        source,
        path: set.path(&log_name),
    })?;
    set.stage(&log_name, &log)?;
    set.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The noise-free range of every beam of `sim` (None for no-returns), re-cast.
    fn true_ranges(sim: &Sim) -> Vec<Vec<Option<(f64, raycast::Hit)>>> {
        let layout = worlds::layout(sim.world, sim.options.wall_thickness_m);
        let segments: Vec<(Point2, Point2)> =
            layout.walls.iter().map(|w| (w.start, w.end)).collect();
        sim.scans
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let people = people_in_scan(sim, k);
                let scene = raycast::Scene {
                    segments: &segments,
                    circles: &layout.round_walls,
                    people: &people,
                    glass: &[],
                    parked: &[],
                };
                (0..s.ranges_m.len())
                    .map(|i| {
                        let a = s.beam_angle_in_world(i);
                        let true_pose = sim.true_poses[k];
                        let a = a - s.world_from_sensor.theta_rad + true_pose.theta_rad;
                        scene.cast(
                            &true_pose.origin(),
                            &Vector2::new(a.cos(), a.sin()),
                            MAX_RANGE_M,
                            false,
                        )
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn range_noise_is_one_centimetre_gaussian_and_truncated() {
        for world in World::ALL {
            let sim = simulate(world, 3);
            let truth = true_ranges(&sim);
            let (mut n, mut sum, mut sum_sq, mut max) = (0usize, 0.0, 0.0, 0.0f64);
            for (scan, tr) in sim.scans.iter().zip(&truth) {
                for (i, t) in tr.iter().enumerate() {
                    match t {
                        Some((t, _)) => {
                            let e = f64::from(scan.ranges_m[i]) - t;
                            n += 1;
                            sum += e;
                            sum_sq += e * e;
                            max = max.max(e.abs());
                        }
                        None => assert_eq!(scan.ranges_m[i], NO_RETURN),
                    }
                }
            }
            let mean = sum / n as f64;
            let std = (sum_sq / n as f64 - mean * mean).sqrt();
            assert!(mean.abs() < 2e-4, "{world}: mean {mean}");
            assert!(
                (std - RANGE_SIGMA_M).abs() < 0.02 * RANGE_SIGMA_M,
                "{world}: std {std}"
            );
            // Truncated at 4 sigma, plus f32 rounding.
            assert!(max <= 4.0 * RANGE_SIGMA_M + 1e-5, "{world}: max {max}");
        }
    }

    #[test]
    fn labels_match_what_the_beam_hit() {
        let sim = simulate(World::Hall, 1);
        let truth = true_ranges(&sim);
        let mut dynamic = 0;
        for (labels, tr) in sim.dynamic.iter().zip(&truth) {
            assert_eq!(labels.len(), BEAMS);
            for (label, t) in labels.iter().zip(tr) {
                let is_person = matches!(t, Some((_, raycast::Hit::Person(_))));
                assert_eq!(*label, is_person);
                dynamic += usize::from(*label);
            }
        }
        // People are seen, but most beams see the walls.
        let beams = sim.scans.len() * BEAMS;
        assert!(
            dynamic > beams / 100 && dynamic < beams / 4,
            "{dynamic} of {beams}"
        );
        assert!(
            simulate(World::Office, 1)
                .dynamic
                .iter()
                .flatten()
                .all(|d| !d)
        );
    }

    #[test]
    fn robot_keeps_clear_of_walls() {
        for world in World::ALL {
            let layout = worlds::layout(world, 0.0);
            let truth = layout.truth();
            let clearance = |p: &Point2| {
                let walls = layout.walls.iter().map(|w| w.distance(p));
                let round = layout
                    .round_walls
                    .iter()
                    .map(|c| (c.radius_m - (p - c.center).norm()).abs());
                walls.chain(round).fold(f64::INFINITY, f64::min)
            };
            for leg in layout.waypoints.windows(2) {
                for k in 0..=100 {
                    let p = leg[0] + (leg[1] - leg[0]) * (f64::from(k) / 100.0);
                    assert!(clearance(&p) >= 0.4, "{world}: {p}");
                    // The robot is inside the world: the round wall's polygon is close.
                    assert!(truth.iter().all(|w| w.distance(&p) >= 0.39));
                }
            }
        }
    }

    #[test]
    fn people_walk_their_lanes_and_keep_off_the_walls() {
        let layout = worlds::layout(World::Hall, 0.0);
        let sim = simulate(World::Hall, 5);
        let people: Vec<Vec<Disc>> = sim
            .scans
            .iter()
            .map(|s| people_at(World::Hall, 5, &SimOptions::default(), s.stamp_s))
            .collect();
        assert_eq!(people[0].len(), worlds::HALL_PEOPLE);
        for k in 0..worlds::HALL_PEOPLE {
            let xs: Vec<Point2> = people.iter().map(|p| p[k].center).collect();
            // Each person moves: over the run it covers several metres.
            let spread = xs.iter().map(|p| (p - xs[0]).norm()).fold(0.0, f64::max);
            assert!(spread > 3.0, "person {k} moved only {spread} m");
            for p in &xs {
                let d = layout
                    .walls
                    .iter()
                    .map(|w| w.distance(p))
                    .fold(f64::INFINITY, f64::min);
                assert!(d >= 0.5 - 1e-9, "person {k} at {p} is {d} m from a wall");
            }
        }
        // Different seeds, different lanes.
        assert_ne!(
            people_at(World::Hall, 5, &SimOptions::default(), 0.0),
            people_at(World::Hall, 6, &SimOptions::default(), 0.0)
        );
    }

    #[test]
    fn office_doors_split_the_corridor_walls() {
        let sim = simulate(World::Office, 1);
        let on = |y: f64| {
            let mut xs: Vec<(f64, f64)> = sim
                .truth
                .iter()
                .filter(|w| w.start.y == y && w.end.y == y && w.start.x >= 0.0 && w.end.x <= 24.0)
                .map(|w| (w.start.x, w.end.x))
                .collect();
            xs.sort_by(|a, b| a.0.total_cmp(&b.0));
            xs
        };
        // Corridor walls: four doors each, so five pieces from x = 0 to 24, minus doors.
        for y in [0.0, 2.0] {
            let pieces = on(y);
            let pieces: Vec<_> = pieces.iter().filter(|p| p.1 - p.0 > 0.0).collect();
            assert_eq!(pieces.len(), 5, "y = {y}: {pieces:?}");
            let open: f64 = 24.0 - pieces.iter().map(|p| p.1 - p.0).sum::<f64>();
            assert!((open - 3.9).abs() < 1e-9, "{open}");
            for w in pieces.windows(2) {
                let gap = w[1].0 - w[0].1;
                assert!((0.8..=1.0 + 1e-9).contains(&gap), "door {gap}");
            }
        }
        assert!(sim.truth.iter().all(|w| w.length() > 0.1));
        let stats = sim.stats();
        assert!((300..=500).contains(&stats.scans), "{}", stats.scans);
        assert!(
            stats.no_returns > 0,
            "the open corridor end gives no-returns"
        );
    }

    #[test]
    fn circle_world_is_curved_and_truth_is_close() {
        let sim = simulate(World::Circle, 1);
        assert_eq!(sim.truth.len(), worlds::CIRCLE_CHORDS);
        for s in &sim.scans {
            for i in 0..BEAMS {
                let p = s
                    .endpoint_in_world(i)
                    .expect("every beam hits the round wall");
                let r = p.coords.norm();
                assert!((r - 5.0).abs() < 0.041, "{r}");
            }
        }
    }

    #[test]
    fn labels_json_round_trips() {
        let sim = simulate(World::Hall, 2);
        let labels = labels_json(&sim);
        assert_eq!(labels.dynamic.len(), sim.scans.len());
        assert_eq!(labels.dynamic_beams, sim.stats().dynamic_returns);
        let text = serde_json::to_string(&labels).unwrap();
        let back: LabelsJson = serde_json::from_str(&text).unwrap();
        assert_eq!(back.to_mask(), sim.dynamic);
    }
}

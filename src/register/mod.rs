//! Registration of logs whose poses are only odometry: scan-to-map ICP, and the tools
//! to test it (drifting odometry, the absolute trajectory error, TUM trajectories).
//!
//! **ICP** ([`icp`], `build --register icp`), in log order: each scan's pose is
//! predicted from the previous corrected pose and the logged odometry increment, then
//! refined against the map of all scans registered so far by point-to-line ICP. The
//! map keeps, per 5 cm cell, the first point with a reliable normal (the TLS line of its
//! +-3 neighbouring beams within 0.3 m, rms below 3 cm); a scan uses every second beam
//! with a reliable normal. Each iteration pairs every scan point with the nearest map
//! point within `max_distance_m` (grid cells of that size), weights the pair by a
//! Huber kernel (`huber_m`) and solves the 3x3 Gauss-Newton system of the point-to-line
//! residuals `n . (R q + t - p)` with an odometry prior (`prior_weight` per point
//! pair, so a scan of a featureless corridor keeps its predicted motion along it), up to
//! `iterations` times or until the step is below 0.1 mm and 0.001 degrees. A result
//! farther from the prediction than odometry can be wrong (`max_correction_*`) is a
//! wrong minimum: the fine stage alone is tried, then the prediction kept. The
//! correspondence search runs in parallel; the sums are taken in point order, so the
//! trajectory does not depend on the number of threads.
//!
//! **Loop closure** (`register.loop_closure`, on by default): after the ICP pass, a
//! pose graph (the `graph` module) of each scan's match against the scans just before it and
//! against the scans of an earlier visit nearby (robust edges), solved by Gauss-Newton;
//! matches whose map normals do not spread over both directions (corridors) are left
//! out. It takes the drift of long loops out where the earlier visit is within
//! `loop_search_m` of the ICP estimate (drifted intel: 1.55 m -> 0.10 m ATE); where ICP
//! alone is already within centimetres, the chain of scan-to-scans matches is the
//! weaker constraint and costs a few centimetres (README, registration). With
//! `loop_wide_m`, a loop candidate whose match from the estimate fails is searched for
//! by correlative matching (Olson 2009) over metres, for loops that come back far off
//! (drifted aces 1.95 -> 0.19 m), in the first solve only and held to a 2 cm mean
//! residual instead of 3 cm: in the second solve too (seed 1: 0.56 m) or at 3 cm (seed
//! 2: 0.53 m), fr079's corridors gave false closures metres along themselves. An ICP
//! trajectory that already agrees with its loop closures (90 % of them within 0.25 m)
//! is kept. With `loop_verify` (off by default: it did not pay on the drifted logs)
//! each closure is verified before that rule and the graph
//! see it: another closure within 15 scans must close the same loop, and the solved
//! graph must meet it within 0.3 m (else it is dropped and the graph solved again);
//! the rejected closures are counted (issue 34; one match alone is not trusted, as in
//! Olson's grouping of loop hypotheses and the match chains of Cartographer and
//! slam_toolbox). The correlative score adds eight neighbouring offsets at once (each in its
//! own lane, in the same order as alone, so the same scores to the bit): a
//! registration of drifted fr079 with the wide search in both solves took 66 s instead
//! of 109 s.
//!
//! **Drift** ([`drift`], `linemap drift`): replaces every pose by drifting odometry:
//! each increment (in the previous pose's frame) has its translation and rotation scaled
//! by `1 + N(0, 3 %)` and its rotation by another 2 % (a biased gyro or wheel base),
//! from a seeded generator. The original poses stay the reference.
//!
//! **ATE** ([`ate_rmse`]): the RMSE of the position differences after the rigid (no
//! scale) alignment that minimises it (Horn / Umeyama in 2-D), as `evo_ape --align`
//! computes.

pub mod fastslam;
mod graph;
pub mod odometry;

pub use odometry::{DriftModel, check_odometry, drift_slip};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::{Moments, Point2, Vector2, wrap_angle};
use crate::rng::SplitMix64;
use crate::scan::{Pose2, Scan};

/// How poses are registered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Register {
    /// Scan-to-map point-to-line ICP with the logged poses as odometry.
    Icp,
    /// FastSLAM (2.0 by default, 1.0 on request) with line landmarks, as in "Discussion
    /// of the application of several landmark extraction and matching algorithms" (IST
    /// Lisbon).
    Fastslam,
}

/// The name a value enum has on the command line and in config files (`icp`, `nn`).
pub(crate) fn value_name(v: impl clap::ValueEnum) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_string())
        .unwrap_or_default()
}

/// Parameters of registration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterConfig {
    /// The registration to run; `None` = use the logged poses as they are. Default none.
    pub method: Option<Register>,
    /// Largest point-to-map distance of a pair in the first, coarse stage, metres (the
    /// odometry of sparse logs can be off by this much between two scans). Default 1.0.
    pub coarse_distance_m: f64,
    /// Largest point-to-map distance of a pair in the fine stage, metres. Default 0.3.
    pub max_distance_m: f64,
    /// Huber kernel width, metres. Default 0.05.
    pub huber_m: f64,
    /// Gauss-Newton iterations per scan at most. Default 30.
    pub iterations: usize,
    /// Weight of the odometry prior per point pair (dimensionless; 0 = none). Default
    /// 0.1. Measured on the drifted logs (drift seeds 1 and 2, ATE in metres): 0.01 gave
    /// intel 2.0 / 2.7, aces 5.4 / 4.2, csail 0.26 / 0.23; 0.1 gives 1.55 / 0.82,
    /// 1.47 / 0.78, 0.11 / 0.13, and office, fr079, fr101 stay at 1-6 cm; 0.3 and more
    /// help aces but break csail (0.5: 0.60 m). The point-to-line pairs of a scan are
    /// not independent (neighbouring beams, one wall), so ICP is more sure of itself
    /// than it should be and a weak prior lets it slide into wrong minima.
    pub prior_weight: f64,
    /// Map cell: one map point per cell, metres. Default 0.05.
    pub map_cell_m: f64,
    /// The most ICP may move a scan away from its odometry prediction: this fixed part,
    /// metres and degrees, plus `max_correction_share` of the odometry increment's length
    /// and rotation. A larger correction is a wrong minimum (a corridor, a symmetric
    /// room): the fine stage is tried alone, and if that too moves too far, the
    /// prediction is kept. Defaults 0.2 m and 3 degrees (measured on the drifted logs:
    /// without the gate intel's ICP turned single scans by 20 degrees; a tighter gate,
    /// 0.1 m / 1 degree / 10 %, kept 118 of fr079's scans at their prediction).
    pub max_correction_m: f64,
    /// See `max_correction_m`, degrees.
    pub max_correction_deg: f64,
    /// See `max_correction_m`: share of the increment. Default 0.3 (the drift's 3 %
    /// scale noise and 2 % bias are far below; real wheel slip can reach it).
    pub max_correction_share: f64,
    /// After the ICP pass, build a pose graph of local scan-to-scans matches and loop
    /// closures (a scan against the scans of an earlier visit nearby) and solve it
    /// (`graph`, see `close_loops`), unless the ICP trajectory already agrees with its
    /// loop closures. Default true: with the wide search below it meets issue 14's bound
    /// on every drifted log (README, registration); off, plain ICP is faster (the
    /// whole drifted fr079 build 4.1 s instead of 15.8 s in the README table's run of
    /// 2026-12-17) but leaves intel and aces metres off.
    pub loop_closure: bool,
    /// A loop closure is looked for between scans at most this far apart in the
    /// current estimate, metres. Default 8.
    pub loop_search_m: f64,
    /// Where a loop closure's match from the ICP estimate fails, search this far
    /// (metres, and ±10 degrees) for it by correlative matching over a likelihood grid
    /// of the earlier visit's scans (Olson 2009), accepted only when unique and when
    /// ICP from there pairs 75 % of the points with a mean residual of at most 2 cm;
    /// only in the first of the two solves (the second starts from a trajectory whose
    /// loops are closed); 0 = off. Default 5. In the second solve too, or with a 3 cm
    /// residual, it gave fr079 false closures along its corridors (0.53-0.56 m); as it
    /// is, drifted aces goes from 1.95 to 0.19 m.
    pub loop_wide_m: f64,
    /// Verify each loop closure before the pose graph trusts it (see `verify_closures`):
    /// a closure is kept only when another closure within [`LOOP_GROUP_SCANS`] scans of
    /// it closes the same loop (their cycle through the trajectory within
    /// [`LOOP_CYCLE_M`] and [`LOOP_CYCLE_DEG`]), and, after the graph is solved, only
    /// when the solution meets it within [`LOOP_RESIDUAL_M`] (else it is dropped and the
    /// graph solved again). The rejected closures are counted in the report
    /// (`loop_rejected`). Default false: on the drifted logs it did not pay (the
    /// figures: docs/design/registration.md).
    pub loop_verify: bool,
    /// FastSLAM's settings.
    pub fastslam: fastslam::FastSlamConfig,
}

impl Default for RegisterConfig {
    fn default() -> Self {
        RegisterConfig {
            method: None,
            coarse_distance_m: 1.0,
            max_distance_m: 0.3,
            huber_m: 0.05,
            iterations: 30,
            prior_weight: 0.1,
            map_cell_m: 0.05,
            max_correction_m: 0.2,
            max_correction_deg: 3.0,
            max_correction_share: 0.3,
            loop_closure: true,
            loop_search_m: 8.0,
            loop_wide_m: 5.0,
            loop_verify: false,
            fastslam: fastslam::FastSlamConfig::default(),
        }
    }
}

impl RegisterConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("coarse_distance_m", self.coarse_distance_m),
            ("max_distance_m", self.max_distance_m),
            ("huber_m", self.huber_m),
            ("map_cell_m", self.map_cell_m),
            ("max_correction_m", self.max_correction_m),
            ("max_correction_deg", self.max_correction_deg),
            ("max_correction_share", self.max_correction_share),
            ("loop_search_m", self.loop_search_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!(
                    "register.{key} must be > 0 (m), got {v}"
                )));
            }
        }
        for (key, v) in [
            ("prior_weight", self.prior_weight),
            ("loop_wide_m", self.loop_wide_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "register.{key} must be >= 0, got {v}"
                )));
            }
        }
        if self.loop_wide_m > 50.0 {
            return Err(Error::Config(format!(
                "register.loop_wide_m must be at most 50 m, got {}",
                self.loop_wide_m
            )));
        }
        let f = &self.fastslam;
        for (key, v) in [
            ("motion_share", f.motion_share),
            ("motion_floor_m", f.motion_floor_m),
            ("motion_floor_deg", f.motion_floor_deg),
            ("gate", f.gate),
            ("nn_max_m", f.nn_max_m),
            ("new_likelihood", f.new_likelihood),
            ("sigma_r_m", f.sigma_r_m),
            ("sigma_alpha_deg", f.sigma_alpha_deg),
            ("scan_point_weight", f.scan_point_weight),
            ("scan_huber_m", f.scan_huber_m),
            ("scan_coarse_m", f.scan_coarse_m),
            ("scan_fine_m", f.scan_fine_m),
            ("icp_motion_share", f.icp_motion_share),
            ("icp_motion_floor_m", f.icp_motion_floor_m),
            ("icp_motion_floor_deg", f.icp_motion_floor_deg),
            ("polish_prior_m", f.polish_prior_m),
            ("polish_prior_deg", f.polish_prior_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!(
                    "register.fastslam.{key} must be > 0, got {v}"
                )));
            }
        }
        if f.scan_coarse_m > 10.0 || f.scan_fine_m > f.scan_coarse_m {
            return Err(Error::Config(format!(
                "register.fastslam.scan_fine_m ({}) must be at most scan_coarse_m ({}), and that at most 10 m",
                f.scan_fine_m, f.scan_coarse_m
            )));
        }
        if !(1..=1000).contains(&f.scan_iterations) {
            return Err(Error::Config(format!(
                "register.fastslam.scan_iterations must be from 1 to 1000, got {}",
                f.scan_iterations
            )));
        }
        for (key, v) in [
            ("update_m", f.update_m),
            ("update_deg", f.update_deg),
            ("scan_weight", f.scan_weight),
            ("icp_disagreement", f.icp_disagreement),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "register.fastslam.{key} must be >= 0, got {v}"
                )));
            }
        }
        if !(f.weight_exponent.is_finite() && f.weight_exponent > 0.0 && f.weight_exponent <= 1.0) {
            return Err(Error::Config(format!(
                "register.fastslam.weight_exponent must be in (0, 1], got {}",
                f.weight_exponent
            )));
        }
        if !(f.extent_margin_m.is_finite() && f.extent_margin_m >= 0.0) {
            return Err(Error::Config(format!(
                "register.fastslam.extent_margin_m must be >= 0, got {}",
                f.extent_margin_m
            )));
        }
        if !(1..=100).contains(&f.restarts) {
            return Err(Error::Config(format!(
                "register.fastslam.restarts must be from 1 to 100, got {}",
                f.restarts
            )));
        }
        if !(1..=10_000).contains(&f.particles) {
            return Err(Error::Config(format!(
                "register.fastslam.particles must be from 1 to 10000, got {}",
                f.particles
            )));
        }
        if crate::scan_lines::by_name(&f.landmarks).is_none() {
            return Err(Error::Config(format!(
                "register.fastslam.landmarks must be one of {}, got '{}'",
                crate::scan_lines::names().join(", "),
                f.landmarks
            )));
        }
        if !(1..=1000).contains(&self.iterations) {
            return Err(Error::Config(format!(
                "register.iterations must be from 1 to 1000, got {}",
                self.iterations
            )));
        }
        Ok(())
    }
}

/// What registration did, for the report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RegisterStats {
    /// The method.
    pub method: String,
    /// Scans registered.
    pub scans: usize,
    /// ICP: share of the used scan points that found a map point; FastSLAM: share of
    /// the observed lines matched to a landmark, over all particles.
    pub matched_share: f64,
    /// ICP: mean absolute point-to-line residual of the matched points at the end,
    /// metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_residual_m: Option<f64>,
    /// ICP: Gauss-Newton iterations in all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<u64>,
    /// ICP: scans whose coarse-and-fine result moved too far from the prediction and
    /// were matched by the fine stage alone.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fine_only: Option<u64>,
    /// ICP: scans left at their odometry prediction (no match, or every result too far).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kept_prediction: Option<u64>,
    /// ICP with loop closure: loop-closure edges kept in the pose graph.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_closures: Option<usize>,
    /// ICP with loop closure: whether the graph's poses replaced ICP's (false when the
    /// ICP trajectory already agreed with its loop closures and was kept).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_graph_solved: Option<bool>,
    /// ICP with loop closure: loop closures that matched but failed verification (no
    /// consistent neighbour, or too far from the solved graph), over both solves.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_rejected: Option<usize>,
    /// FastSLAM: landmarks of the best particle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub landmarks: Option<usize>,
    /// FastSLAM: resamplings.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resamplings: Option<usize>,
    /// FastSLAM: the last scans on which the final particles' paths differ; the poses
    /// before them all particles share, so no weighting could have corrected them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diverse_scans: Option<usize>,
    /// FastSLAM with `polish`: the mean distance the final refit moved a pose, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polish_shift_m: Option<f64>,
    /// Seconds.
    pub time_s: f64,
}

/// `a * b` for planar poses.
pub(crate) fn compose(a: &Pose2, b: &Pose2) -> Pose2 {
    let (s, c) = a.theta_rad.sin_cos();
    Pose2 {
        x_m: a.x_m + c * b.x_m - s * b.y_m,
        y_m: a.y_m + s * b.x_m + c * b.y_m,
        theta_rad: wrap_angle(a.theta_rad + b.theta_rad),
    }
}

/// The inverse of a planar pose.
pub(crate) fn inverse(a: &Pose2) -> Pose2 {
    let (s, c) = a.theta_rad.sin_cos();
    Pose2 {
        x_m: -(c * a.x_m + s * a.y_m),
        y_m: s * a.x_m - c * a.y_m,
        theta_rad: -a.theta_rad,
    }
}

/// The Huber kernel's weight of residual `r` for kernel width `width`.
pub(crate) fn huber_weight(r: f64, width: f64) -> f64 {
    if r.abs() <= width {
        1.0
    } else {
        width / r.abs()
    }
}

pub(crate) fn apply(p: &Pose2, q: &Point2) -> Point2 {
    let (s, c) = p.theta_rad.sin_cos();
    Point2::new(p.x_m + c * q.x - s * q.y, p.y_m + s * q.x + c * q.y)
}

/// `scans` with drifting odometry in place of their poses (see the module docs).
pub fn drift(scans: &[Scan], seed: u64, scale_sigma: f64, rotation_bias: f64) -> Vec<Scan> {
    let mut rng = SplitMix64::new(seed);
    let mut out: Vec<Scan> = Vec::with_capacity(scans.len());
    for (k, s) in scans.iter().enumerate() {
        let mut d = s.clone();
        if k > 0 {
            let inc = compose(
                &inverse(&scans[k - 1].world_from_sensor),
                &s.world_from_sensor,
            );
            let st = 1.0 + scale_sigma * rng.normal();
            let sr = (1.0 + scale_sigma * rng.normal()) * (1.0 + rotation_bias);
            let noisy = Pose2 {
                x_m: inc.x_m * st,
                y_m: inc.y_m * st,
                theta_rad: inc.theta_rad * sr,
            };
            d.world_from_sensor = compose(&out[k - 1].world_from_sensor, &noisy);
        }
        out.push(d);
    }
    out
}

/// The absolute trajectory error: RMSE of the positions of `est` against `reference`
/// after the best rigid alignment (no scale), metres.
pub fn ate_rmse(est: &[Pose2], reference: &[Pose2]) -> f64 {
    let n = est.len().min(reference.len());
    if n == 0 {
        return 0.0;
    }
    let mean = |v: &[Pose2]| {
        v[..n]
            .iter()
            .fold(Vector2::zeros(), |a, p| a + Vector2::new(p.x_m, p.y_m))
            / n as f64
    };
    let (me, mr) = (mean(est), mean(reference));
    // The rotation maximising sum r . R e: angle atan2(sum e x r, sum e . r).
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (e, r) in est[..n].iter().zip(&reference[..n]) {
        let (a, b) = (
            Vector2::new(e.x_m, e.y_m) - me,
            Vector2::new(r.x_m, r.y_m) - mr,
        );
        sxx += a.dot(&b);
        sxy += a.x * b.y - a.y * b.x;
    }
    let th = sxy.atan2(sxx);
    let (s, c) = th.sin_cos();
    let mut sum = 0.0;
    for (e, r) in est[..n].iter().zip(&reference[..n]) {
        let a = Vector2::new(e.x_m, e.y_m) - me;
        let aligned = Vector2::new(c * a.x - s * a.y, s * a.x + c * a.y) + mr;
        sum += (aligned - Vector2::new(r.x_m, r.y_m)).norm_squared();
    }
    (sum / n as f64).sqrt()
}

/// Poses as a TUM trajectory: `t x y z qx qy qz qw` per line.
pub fn to_tum(scans: &[Scan]) -> String {
    let mut s = String::from("# timestamp x y z qx qy qz qw\n");
    for (k, scan) in scans.iter().enumerate() {
        let p = &scan.world_from_sensor;
        let t = if scan.stamp_s != 0.0 {
            scan.stamp_s
        } else {
            k as f64
        };
        let (qz, qw) = (0.5 * p.theta_rad).sin_cos();
        s.push_str(&format!(
            "{t:.6} {:.6} {:.6} 0 0 0 {qz:.9} {qw:.9}\n",
            p.x_m, p.y_m
        ));
    }
    s
}

/// A scan's points (sensor frame) with reliable normals: every `step`-th beam.
fn points_with_normals(scan: &Scan, step: usize) -> Vec<(Point2, Vector2)> {
    let pts = crate::scan_lines::scan_points(scan);
    let mut out = Vec::new();
    for i in (0..pts.len()).step_by(step.max(1)) {
        let p = pts[i];
        let mut m = Moments::default();
        for q in &pts[i.saturating_sub(3)..(i + 4).min(pts.len())] {
            if (q - p).norm_squared() <= 0.09 {
                m.push(q, 1.0);
            }
        }
        if m.weight < 4.0 {
            continue;
        }
        if let Some(f) = m.fit(0.0)
            && f.rms_residual_m <= 0.03
        {
            out.push((p, f.line.normal()));
        }
    }
    out
}

/// The map: one point with its normal per cell, and a coarser grid for the search.
struct MapGrid {
    cell: f64,
    search: f64,
    occupied: std::collections::HashSet<(i64, i64)>,
    buckets: std::collections::HashMap<(i64, i64), Vec<u32>>,
    points: Vec<(Point2, Vector2)>,
}

impl MapGrid {
    fn new(cell: f64, search: f64) -> MapGrid {
        MapGrid {
            cell,
            search,
            occupied: Default::default(),
            buckets: Default::default(),
            points: Vec::new(),
        }
    }

    fn key(p: &Point2, size: f64) -> (i64, i64) {
        ((p.x / size).floor() as i64, (p.y / size).floor() as i64)
    }

    fn insert(&mut self, p: Point2, n: Vector2) {
        if self.occupied.insert(Self::key(&p, self.cell)) {
            self.buckets
                .entry(Self::key(&p, self.search))
                .or_default()
                .push(self.points.len() as u32);
            self.points.push((p, n));
        }
    }

    fn nearest(&self, p: &Point2, radius: f64) -> Option<(usize, f64)> {
        let (i, j) = Self::key(p, self.search);
        let mut best: Option<(usize, f64)> = None;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(b) = self.buckets.get(&(i + di, j + dj)) {
                    for &k in b {
                        let d = (self.points[k as usize].0 - p).norm_squared();
                        if best.is_none_or(|(_, bd)| d < bd) {
                            best = Some((k as usize, d));
                        }
                    }
                }
            }
        }
        best.filter(|(_, d)| *d <= radius * radius)
            .map(|(k, d)| (k, d.sqrt()))
    }
}

/// Registers `scans` in place by FastSLAM as `--register fastslam` runs it: on the
/// logged poses as odometry, or with `fastslam.motion: icp` (the IST paper's fifth
/// model) on plain scan-to-map ICP's poses from them (no loop closure), with the
/// motion noise `fastslam.icp_motion_*`, widened where the logged poses disagree
/// (`fastslam.icp_disagreement`; [`fastslam::fastslam_on_icp`]).
pub fn fastslam_registration(scans: &mut [Scan], cfg: &RegisterConfig) -> fastslam::FastSlamStats {
    let f = &cfg.fastslam;
    match f.motion {
        fastslam::Motion::Odometry => fastslam::fastslam(scans, f),
        fastslam::Motion::Icp => {
            let plain = RegisterConfig {
                loop_closure: false,
                ..cfg.clone()
            };
            let odometry: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
            icp(scans, &plain);
            fastslam::fastslam_on_icp(scans, f, &odometry)
        }
    }
}

/// Registers `scans` in place by scan-to-map ICP (see the module docs); their logged
/// poses are the odometry.
pub fn icp(scans: &mut [Scan], cfg: &RegisterConfig) -> RegisterStats {
    let t0 = std::time::Instant::now();
    let odom: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
    let coarse = cfg.coarse_distance_m.max(cfg.max_distance_m);
    let mut maps = [
        MapGrid::new(cfg.map_cell_m, coarse),
        MapGrid::new(cfg.map_cell_m, cfg.max_distance_m),
    ];
    let (mut matched, mut used, mut resid_sum, mut iters) = (0u64, 0u64, 0.0, 0u64);
    let (mut fine_only, mut kept) = (0u64, 0u64);
    crate::progress::start("scans matched", Some(scans.len() as u64));
    for k in 0..scans.len() {
        if k % 64 == 63 {
            crate::progress::advance(64);
        }
        let local = points_with_normals(&scans[k], 2);
        let pred = if k == 0 {
            odom[0]
        } else {
            compose(
                &scans[k - 1].world_from_sensor,
                &compose(&inverse(&odom[k - 1]), &odom[k]),
            )
        };
        let inc = compose(&inverse(&odom[k.saturating_sub(1)]), &odom[k]);
        let ok = |p: &Pose2| {
            let d = compose(&inverse(&pred), p);
            let step = inc.x_m.hypot(inc.y_m);
            d.x_m.hypot(d.y_m) <= cfg.max_correction_m + cfg.max_correction_share * step
                && wrap_angle(d.theta_rad).abs().to_degrees()
                    <= cfg.max_correction_deg
                        + cfg.max_correction_share * inc.theta_rad.abs().to_degrees()
        };
        let mut pose = pred;
        let mut last: Option<(u64, f64)> = None;
        if k > 0 && !maps[1].points.is_empty() && local.len() >= 10 {
            let both = refine(&maps, &[0, 1], &local, pred, coarse, cfg, &mut iters);
            match both {
                Some((p, cnt, rs)) if ok(&p) => {
                    pose = p;
                    last = Some((cnt, rs));
                }
                _ => match refine(&maps, &[1], &local, pred, coarse, cfg, &mut iters) {
                    Some((p, cnt, rs)) if ok(&p) => {
                        fine_only += 1;
                        pose = p;
                        last = Some((cnt, rs));
                    }
                    _ => kept += 1,
                },
            }
        }
        if let Some((cnt, rs)) = last {
            matched += cnt;
            resid_sum += rs;
        }
        used += local.len() as u64;
        scans[k].world_from_sensor = pose;
        for (q, n) in &local {
            let (s, c) = pose.theta_rad.sin_cos();
            let nw = Vector2::new(c * n.x - s * n.y, s * n.x + c * n.y);
            for map in &mut maps {
                map.insert(apply(&pose, q), nw);
            }
        }
    }
    crate::progress::advance(scans.len() as u64 % 64);
    let loops = if cfg.loop_closure {
        close_loops(scans, cfg, &mut iters)
    } else {
        LoopStats::default()
    };
    RegisterStats {
        method: "icp".into(),
        scans: scans.len(),
        loop_closures: cfg.loop_closure.then_some(loops.closures),
        loop_graph_solved: cfg.loop_closure.then_some(loops.solved),
        loop_rejected: (cfg.loop_closure && cfg.loop_verify).then_some(loops.rejected),
        matched_share: matched as f64 / used.max(1) as f64,
        mean_residual_m: Some(resid_sum / matched.max(1) as f64),
        iterations: Some(iters),
        fine_only: Some(fine_only),
        kept_prediction: Some(kept),
        landmarks: None,
        resamplings: None,
        diverse_scans: None,
        polish_shift_m: None,
        time_s: t0.elapsed().as_secs_f64(),
    }
}

/// What loop closure did.
#[derive(Debug, Default)]
struct LoopStats {
    closures: usize,
    /// Closures rejected by `verify_closures` or the residual check.
    rejected: usize,
    /// The graph's solution replaced the ICP trajectory.
    solved: bool,
}

/// Scans on each side of an earlier visit's scan that make the map a loop closure
/// matches against (and scans before a scan for its local edge).
const SUBMAP_REACH: usize = 2;
/// Scans (in log order) between a loop closure's two ends at least.
const LOOP_MIN_SCANS: usize = 30;
/// Path length between a loop closure's two ends at least, metres.
const LOOP_MIN_PATH_M: f64 = 5.0;
/// An ICP trajectory within this of 90 % of its first loop closures is kept, metres.
/// Measured at the ICP trajectories of the drifted logs (seeds 1 and 2), the 90th
/// percentile of the closures' disagreement: office 0.02-0.03 m, fr101 0.04-0.05 m,
/// csail 0.07-0.08 m, fr079 0.04 m; intel 1.2-2.3 m, aces 1.8-4.2 m.
const LOOP_AGREE_M: f64 = 0.25;
/// Standard deviations of a scan-to-scans match: translation (m), rotation (rad).
const MATCH_SIGMA: (f64, f64) = (0.03, 0.005);
/// Wide loop search (`loop_wide_m`): the rotation window, degrees.
const WIDE_TURN_DEG: f64 = 10.0;
/// Wide loop search: the best pose must beat every pose 0.5 m or more from it by this
/// factor (its score times this is above theirs).
const WIDE_UNIQUE: f32 = 0.8;
/// Wide loop search: the share of the scan's points the ICP after it must pair.
const WIDE_MIN_SHARE: f64 = 0.75;
/// A scan-to-scans match counts only when its pairs' mean absolute residual is at most
/// this, metres.
const MATCH_MAX_RESIDUAL_M: f64 = 0.03;
/// The same for a match from the wide search, metres: stricter, as a closure metres off
/// the estimate must be sure. On drifted fr079 (seed 2) the false closures along its
/// corridors had 2.2-3.0 cm, the true ones of aces, intel and csail mostly 0.6-2.7 cm;
/// with this at 2 cm fr079 goes from 0.53 m to 0.12 m and the other logs stay within
/// issue 14's bound on seeds 1 and 2.
const WIDE_MAX_RESIDUAL_M: f64 = 0.02;
/// A match is kept only when the normals of its map points spread over both
/// directions: the smaller eigenvalue of their scatter at least this share of the
/// larger (a corridor, whose scatter has one direction, fixes the pose across it only).
const MIN_NORMAL_SPREAD: f64 = 0.1;

/// The map grids (coarse and fine search) of the scans `range` at the poses `x`.
fn submap(
    locals: &[Vec<(Point2, Vector2)>],
    x: &[Pose2],
    range: std::ops::Range<usize>,
    cfg: &RegisterConfig,
) -> [MapGrid; 2] {
    let coarse = cfg.coarse_distance_m.max(cfg.max_distance_m);
    let mut maps = [
        MapGrid::new(cfg.map_cell_m, coarse),
        MapGrid::new(cfg.map_cell_m, cfg.max_distance_m),
    ];
    for j in range {
        let pose = &x[j];
        let (s, c) = pose.theta_rad.sin_cos();
        for (q, n) in &locals[j] {
            let nw = Vector2::new(c * n.x - s * n.y, s * n.x + c * n.y);
            for map in &mut maps {
                map.insert(apply(pose, q), nw);
            }
        }
    }
    maps
}

/// When a scan-to-scans match counts (see [`match_to`]).
#[derive(Debug, Clone, Copy)]
struct MatchRule {
    /// The most the match may move the scan: metres, radians.
    max_move: (f64, f64),
    /// The least share of the scan's points that must pair.
    min_share: f64,
    /// The largest mean absolute residual of the pairs, metres.
    max_residual_m: f64,
    /// A correlative search first over this window (metres, degrees).
    wide: Option<(f64, f64)>,
}

/// Scan `k` matched (fine stage, no prior) against the scans `range` from its pose in
/// `x` by the first of `rules` that accepts it (the map of those scans is built once):
/// the relative pose `X_anchor^-1 X_k`, or `None` when no rule accepts.
fn match_to(
    locals: &[Vec<(Point2, Vector2)>],
    x: &[Pose2],
    (k, anchor): (usize, usize),
    range: std::ops::Range<usize>,
    cfg: &RegisterConfig,
    rules: &[MatchRule],
) -> Option<Pose2> {
    let local = &locals[k];
    if local.len() < 10 {
        return None;
    }
    let maps = submap(locals, x, range, cfg);
    let no_prior = RegisterConfig {
        prior_weight: 0.0,
        ..cfg.clone()
    };
    let p = rules
        .iter()
        .find_map(|rule| match_with(&maps, local, &x[k], &no_prior, rule))?;
    Some(graph::between(&x[anchor], &p))
}

/// `local` matched against `maps` from `from` under `rule`: the world pose, or `None`
/// when fewer than `min_share` of its points match, the mean residual exceeds `max_residual_m`, the
/// normals do not spread ([`MIN_NORMAL_SPREAD`]) or the match moves the scan more than
/// `max_move` (metres, radians).
fn match_with(
    maps: &[MapGrid; 2],
    local: &[(Point2, Vector2)],
    from: &Pose2,
    cfg: &RegisterConfig,
    rule: &MatchRule,
) -> Option<Pose2> {
    let start = match rule.wide {
        Some((win_m, win_deg)) => correlative_start(&maps[1], local, from, win_m, win_deg)?,
        None => *from,
    };
    let mut iters = 0;
    let (p, cnt, rs) = refine(
        maps,
        &[1],
        local,
        start,
        cfg.max_distance_m,
        cfg,
        &mut iters,
    )?;
    let d = compose(&inverse(from), &p);
    let mut scatter = nalgebra::Matrix2::<f64>::zeros();
    for (q, _) in local {
        if let Some((m, _)) = maps[1].nearest(&apply(&p, q), cfg.max_distance_m) {
            let nm = maps[1].points[m].1;
            scatter += nm * nm.transpose();
        }
    }
    let eig = scatter.symmetric_eigenvalues();
    let good = cnt as f64 >= rule.min_share * local.len() as f64
        && rs / cnt as f64 <= rule.max_residual_m
        && eig.min() >= MIN_NORMAL_SPREAD * eig.max()
        && d.x_m.hypot(d.y_m) <= rule.max_move.0
        && wrap_angle(d.theta_rad).abs() <= rule.max_move.1;
    good.then_some(p)
}

/// Offsets scored at once by [`correlative_start`].
const LANES: usize = 8;

/// The best pose within `±win_m`, `±win_deg` of `pred` for the scan points `local`
/// against the map points of `map`, by exhaustive correlative search over a likelihood
/// grid (10 cm cells, σ = 10 cm, 1 degree steps; Olson 2009); `None` when the best pose
/// scores below half of the points.
fn correlative_start(
    map: &MapGrid,
    local: &[(Point2, Vector2)],
    pred: &Pose2,
    win_m: f64,
    win_deg: f64,
) -> Option<Pose2> {
    const CELL: f64 = 0.1;
    const SIGMA: f64 = 0.1;
    let (mut lo, mut hi) = (
        Point2::new(f64::INFINITY, f64::INFINITY),
        Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for (p, _) in &map.points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    if !lo.x.is_finite() {
        return None;
    }
    let pad = 3.0 * SIGMA;
    let origin = Point2::new(lo.x - pad, lo.y - pad);
    let nx = ((hi.x - lo.x + 2.0 * pad) / CELL) as usize + 1;
    let ny = ((hi.y - lo.y + 2.0 * pad) / CELL) as usize + 1;
    if nx.saturating_mul(ny) > 16_000_000 {
        return None;
    }
    let mut field = vec![0f32; nx * ny];
    let reach = (3.0 * SIGMA / CELL).ceil() as i64;
    for (p, _) in &map.points {
        let (cx, cy) = (
            ((p.x - origin.x) / CELL) as i64,
            ((p.y - origin.y) / CELL) as i64,
        );
        for iy in (cy - reach).max(0)..(cy + reach + 1).min(ny as i64) {
            for ix in (cx - reach).max(0)..(cx + reach + 1).min(nx as i64) {
                let c = Point2::new(
                    origin.x + (ix as f64 + 0.5) * CELL,
                    origin.y + (iy as f64 + 0.5) * CELL,
                );
                let v = (-(c - p).norm_squared() / (2.0 * SIGMA * SIGMA)).exp() as f32;
                let f = &mut field[iy as usize * nx + ix as usize];
                *f = f.max(v);
            }
        }
    }
    let steps = (win_m / CELL).round() as i64;
    let turns = win_deg.round() as i64;
    // The field padded by twice the window on every side: a point whose cell lies within
    // one window of the field stays inside the padded one at every offset (no bounds
    // test in the inner loop; the padding is zero, as outside the field), and a point
    // farther out never meets the field.
    let pad_cells = 2 * steps;
    let wide_nx = nx + 2 * pad_cells as usize;
    let wide_ny = ny + 2 * pad_cells as usize;
    // LANES more at the end: the last group of offsets below may read past the last row.
    let mut padded = vec![0f32; wide_nx * wide_ny + LANES];
    for (iy, row) in field.chunks(nx).enumerate() {
        let at = (iy + pad_cells as usize) * wide_nx + pad_cells as usize;
        padded[at..at + nx].copy_from_slice(row);
    }
    let mut best = (f32::NEG_INFINITY, *pred);
    // The best score at least `apart` cells away from the best pose found so far, for
    // the ratio test below (kept per offset so a second pass is not needed).
    let side = (2 * steps + 1) as usize;
    let mut per_offset = vec![f32::NEG_INFINITY; side * side];
    let mut cells: Vec<usize> = Vec::with_capacity(local.len());
    for r in -turns..=turns {
        let th = pred.theta_rad + (r as f64).to_radians();
        let pose = Pose2 {
            theta_rad: th,
            ..*pred
        };
        cells.clear();
        for (q, _) in local {
            let w = apply(&pose, q);
            let cx = ((w.x - origin.x) / CELL).floor() as i64;
            let cy = ((w.y - origin.y) / CELL).floor() as i64;
            if (-steps..nx as i64 + steps).contains(&cx)
                && (-steps..ny as i64 + steps).contains(&cy)
            {
                cells.push((cy + pad_cells) as usize * wide_nx + (cx + pad_cells) as usize);
            }
        }
        for dy in -steps..=steps {
            // LANES neighbouring x offsets at once: each lane sums its points in the same
            // order as one offset alone would (the same score to the bit), but the lanes'
            // additions do not wait for each other.
            for dx0 in (-steps..=steps).step_by(LANES) {
                let shift = dy * wide_nx as i64 + dx0;
                let mut sums = [0f32; LANES];
                for &c in &cells {
                    let at = (c as i64 + shift) as usize;
                    for (sum, v) in sums.iter_mut().zip(&padded[at..at + LANES]) {
                        *sum += v;
                    }
                }
                for (lane, &s) in sums.iter().enumerate() {
                    let dx = dx0 + lane as i64;
                    if dx > steps {
                        break;
                    }
                    let o = &mut per_offset[(dy + steps) as usize * side + (dx + steps) as usize];
                    *o = o.max(s);
                    if s > best.0 {
                        best = (
                            s,
                            Pose2 {
                                x_m: pred.x_m + dx as f64 * CELL,
                                y_m: pred.y_m + dy as f64 * CELL,
                                theta_rad: wrap_angle(th),
                            },
                        );
                    }
                }
            }
        }
    }
    // Unique: no pose 0.5 m or more away scores nearly as well (a repeated room, a
    // corridor).
    let apart = (0.5 / CELL).round() as i64;
    let (bx, by) = (
        ((best.1.x_m - pred.x_m) / CELL).round() as i64,
        ((best.1.y_m - pred.y_m) / CELL).round() as i64,
    );
    let mut second = f32::NEG_INFINITY;
    for dy in -steps..=steps {
        for dx in -steps..=steps {
            if (dx - bx).abs().max((dy - by).abs()) >= apart {
                second =
                    second.max(per_offset[(dy + steps) as usize * side + (dx + steps) as usize]);
            }
        }
    }
    (f64::from(best.0) >= 0.5 * local.len() as f64 && second < WIDE_UNIQUE * best.0)
        .then_some(best.1)
}

/// Loop closure after the ICP pass (see [`RegisterConfig::loop_closure`]). The pose
/// graph holds, per scan, its match against the scans just before it (where that match
/// is poor or degenerate, the ICP pass's own increment, less certain), and per scan one
/// loop closure: its match against the scans around the nearest scan of an earlier
/// visit within `loop_search_m` (at least [`LOOP_MIN_SCANS`] scans and
/// [`LOOP_MIN_PATH_M`] of path before), robust. It is solved twice, the second search
/// starting from the first solution (the wide search only in the first); the scans get
/// its poses.
fn close_loops(scans: &mut [Scan], cfg: &RegisterConfig, iters: &mut u64) -> LoopStats {
    let n = scans.len();
    if n < LOOP_MIN_SCANS {
        return LoopStats::default();
    }
    let locals: Vec<Vec<(Point2, Vector2)>> = scans
        .par_iter()
        .map(|s| points_with_normals(s, 2))
        .collect();
    let mut x: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
    let match_info = information(MATCH_SIGMA.0, MATCH_SIGMA.1);
    let mut local_edges = Vec::new();
    let mut path = vec![0.0; n];
    for k in 1..n {
        path[k] = path[k - 1] + (x[k].x_m - x[k - 1].x_m).hypot(x[k].y_m - x[k - 1].y_m);
    }
    let mut closures = Vec::new();
    let mut rejected = 0;
    for round in 0..2 {
        let cell = cfg.loop_search_m;
        let key = |p: &Pose2| ((p.x_m / cell).floor() as i64, (p.y_m / cell).floor() as i64);
        let mut buckets: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
        for (j, p) in x.iter().enumerate() {
            buckets.entry(key(p)).or_default().push(j);
        }
        // Per scan, the nearest scan of an earlier visit (ties to the earlier scan).
        let candidates: Vec<(usize, usize)> = (0..n)
            .filter_map(|k| {
                let (kx, ky) = key(&x[k]);
                let mut best: Option<(usize, f64)> = None;
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for &j in buckets.get(&(kx + dx, ky + dy)).into_iter().flatten() {
                            if j + LOOP_MIN_SCANS > k || path[k] - path[j] < LOOP_MIN_PATH_M {
                                continue;
                            }
                            let d = (x[k].x_m - x[j].x_m).hypot(x[k].y_m - x[j].y_m);
                            if d <= cfg.loop_search_m
                                && best.is_none_or(|(bj, bd)| d < bd || (d == bd && j < bj))
                            {
                                best = Some((j, d));
                            }
                        }
                    }
                }
                best.map(|(j, _)| (j, k))
            })
            .collect();
        crate::progress::start(
            if round == 0 {
                "loop closures checked"
            } else {
                "loop closures checked again"
            },
            Some(candidates.len() as u64),
        );
        closures = candidates
            .par_iter()
            .filter_map(|&(j, k)| {
                crate::progress::advance(1);
                let range = j.saturating_sub(SUBMAP_REACH)..(j + SUBMAP_REACH + 1).min(n);
                let wide_m = cfg.loop_wide_m;
                let wide = (wide_m > 0.0 && round == 0).then_some((wide_m, WIDE_TURN_DEG));
                let near = MatchRule {
                    max_move: (1.5, 15f64.to_radians()),
                    min_share: 0.6,
                    max_residual_m: MATCH_MAX_RESIDUAL_M,
                    wide: None,
                };
                let far = MatchRule {
                    max_move: (1.5 + wide_m, 15f64.to_radians()),
                    min_share: WIDE_MIN_SHARE,
                    max_residual_m: WIDE_MAX_RESIDUAL_M,
                    wide,
                };
                let rules = if wide.is_some() {
                    &[near, far][..]
                } else {
                    &[near][..]
                };
                let z = match_to(&locals, &x, (k, j), range, cfg, rules)?;
                Some(graph::Edge {
                    from: j,
                    to: k,
                    z,
                    info: match_info,
                    robust: true,
                })
            })
            .collect();
        if cfg.loop_verify {
            let (kept, dropped) = verify_closures(closures, &x);
            closures = kept;
            rejected += dropped;
        }
        // An ICP trajectory that already agrees with its loop closures is kept: where
        // no loop is open, scan-to-map ICP is locally better than the graph's
        // scan-to-scans chain.
        if round == 0 {
            if agrees(&closures, &x) {
                return LoopStats {
                    closures: closures.len(),
                    rejected,
                    solved: false,
                };
            }
            local_edges = scan_to_scans_edges(&locals, &x, cfg);
        }
        let before = x.clone();
        let edges: Vec<graph::Edge> = local_edges.iter().chain(&closures).cloned().collect();
        *iters += graph::optimise(&mut x, &edges, 30).iterations as u64;
        if cfg.loop_verify {
            // The solved graph must meet every closure it keeps: one it pulled against is
            // dropped and the graph solved again from the trajectory before.
            let (kept, far) = off_solution(closures, &x);
            closures = kept;
            rejected += far;
            if far > 0 {
                x = before;
                let edges: Vec<graph::Edge> =
                    local_edges.iter().chain(&closures).cloned().collect();
                *iters += graph::optimise(&mut x, &edges, 30).iterations as u64;
            }
        }
    }
    for (s, p) in scans.iter_mut().zip(&x) {
        s.world_from_sensor = *p;
    }
    LoopStats {
        closures: closures.len(),
        rejected,
        solved: true,
    }
}

/// Scans either side of a loop closure (by its later end) within which another closure
/// must confirm it (`RegisterConfig::loop_verify`).
pub const LOOP_GROUP_SCANS: usize = 15;
/// Two closures confirm each other when the cycle of the one closure, the trajectory
/// between their later ends, the other closure backwards and the trajectory between
/// their earlier ends comes back within this, metres (and [`LOOP_CYCLE_DEG`]). The
/// trajectory between two scans 15 apart drifts by millimetres to centimetres; a false
/// closure along a corridor or in a repeated room is off by a metre or more from a true
/// neighbour, and two false ones rarely agree.
pub const LOOP_CYCLE_M: f64 = 0.15;
/// See [`LOOP_CYCLE_M`], degrees.
pub const LOOP_CYCLE_DEG: f64 = 2.0;
/// After the pose graph is solved, a kept closure must be within this of the relative
/// pose the solution gives its ends, metres (the Cauchy kernel has already pulled the
/// solution away from closures that disagree with the rest).
pub const LOOP_RESIDUAL_M: f64 = 0.3;

/// The closures (in the order of their later end) each confirmed by another within
/// [`LOOP_GROUP_SCANS`] scans whose cycle through the trajectory `x` closes (see
/// [`LOOP_CYCLE_M`]), and the number rejected. Consistency of pairs, as Olson's
/// single-cluster grouping of loop hypotheses (2009) and Cartographer's and
/// slam_toolbox's requirement of a chain of matches, in its simplest form: one match,
/// however good its score, is not trusted alone.
fn verify_closures(closures: Vec<graph::Edge>, x: &[Pose2]) -> (Vec<graph::Edge>, usize) {
    let n = closures.len();
    // The closures come in the order of their later end (one per scan at most), so the
    // neighbours of each lie in a window of at most 2 LOOP_GROUP_SCANS + 1.
    debug_assert!(closures.windows(2).all(|w| w[0].to < w[1].to));
    let confirmed: Vec<bool> = (0..n)
        .map(|a| {
            let e = &closures[a];
            let lo = closures.partition_point(|f| f.to + LOOP_GROUP_SCANS < e.to);
            let hi = closures.partition_point(|f| f.to <= e.to + LOOP_GROUP_SCANS);
            (lo..hi).any(|b| b != a && cycle_closes(e, &closures[b], x))
        })
        .collect();
    let kept: Vec<graph::Edge> = closures
        .into_iter()
        .zip(&confirmed)
        .filter_map(|(e, &ok)| ok.then_some(e))
        .collect();
    let rejected = n - kept.len();
    (kept, rejected)
}

/// Whether the cycle `e.z^-1 * X(e.from -> f.from) * f.z * X(f.to -> e.to)` through the
/// trajectory `x` is within [`LOOP_CYCLE_M`] and [`LOOP_CYCLE_DEG`] of no motion.
fn cycle_closes(e: &graph::Edge, f: &graph::Edge, x: &[Pose2]) -> bool {
    let rel = |a: usize, b: usize| graph::between(&x[a], &x[b]);
    let c = compose(
        &compose(&inverse(&e.z), &rel(e.from, f.from)),
        &compose(&f.z, &rel(f.to, e.to)),
    );
    c.x_m.hypot(c.y_m) <= LOOP_CYCLE_M && c.theta_rad.abs().to_degrees() <= LOOP_CYCLE_DEG
}

/// The closures within [`LOOP_RESIDUAL_M`] of the relative pose the solved trajectory
/// `x` gives their ends, and the number of the others.
fn off_solution(closures: Vec<graph::Edge>, x: &[Pose2]) -> (Vec<graph::Edge>, usize) {
    let n = closures.len();
    let kept: Vec<graph::Edge> = closures
        .into_iter()
        .filter(|e| {
            let d = graph::between(&e.z, &graph::between(&x[e.from], &x[e.to]));
            d.x_m.hypot(d.y_m) <= LOOP_RESIDUAL_M
        })
        .collect();
    let far = n - kept.len();
    (kept, far)
}

/// Information matrix of independent x, y (`sigma_t`, metres) and θ (`sigma_r`, radians).
fn information(sigma_t: f64, sigma_r: f64) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / (sigma_t * sigma_t),
        1.0 / (sigma_t * sigma_t),
        1.0 / (sigma_r * sigma_r),
    ))
}

/// The pose graph's local edges at the ICP trajectory `x`: each scan matched against the
/// scans just before it, or where that match fails, the trajectory's own increment with
/// a looser information.
fn scan_to_scans_edges(
    locals: &[Vec<(Point2, Vector2)>],
    x: &[Pose2],
    cfg: &RegisterConfig,
) -> Vec<graph::Edge> {
    let match_info = information(MATCH_SIGMA.0, MATCH_SIGMA.1);
    (1..x.len())
        .into_par_iter()
        .map(|k| {
            let from = k - 1;
            let range = k.saturating_sub(SUBMAP_REACH + 1)..k;
            let rule = MatchRule {
                max_move: (0.3, 5f64.to_radians()),
                min_share: 0.5,
                max_residual_m: MATCH_MAX_RESIDUAL_M,
                wide: None,
            };
            match match_to(locals, x, (k, from), range, cfg, &[rule]) {
                Some(z) => graph::Edge {
                    from,
                    to: k,
                    z,
                    info: match_info,
                    robust: false,
                },
                None => {
                    let z = graph::between(&x[from], &x[k]);
                    let step = z.x_m.hypot(z.y_m);
                    let turn = z.theta_rad.abs();
                    graph::Edge {
                        from,
                        to: k,
                        z,
                        info: information(0.02 + 0.05 * step, 0.5f64.to_radians() + 0.05 * turn),
                        robust: false,
                    }
                }
            }
        })
        .collect()
}

/// Whether the trajectory `x` agrees with the loop closures `closures`: 90 % of them
/// within [`LOOP_AGREE_M`] of the relative pose `x` gives their ends.
fn agrees(closures: &[graph::Edge], x: &[Pose2]) -> bool {
    let mut off: Vec<f64> = closures
        .iter()
        .map(|e| {
            let d = graph::between(&e.z, &graph::between(&x[e.from], &x[e.to]));
            d.x_m.hypot(d.y_m)
        })
        .collect();
    if off.is_empty() {
        return true;
    }
    off.sort_by(f64::total_cmp);
    off[off.len() * 9 / 10] <= LOOP_AGREE_M
}

/// Gauss-Newton point-to-line ICP of `local` (sensor frame, with normals) against the
/// maps `stages` in turn (0: coarse radius, 1: fine), from `pred`. Returns the pose, the
/// matched pairs and the sum of their absolute residuals in the last iteration; `None`
/// when too few points matched.
fn refine(
    maps: &[MapGrid; 2],
    stages: &[usize],
    local: &[(Point2, Vector2)],
    pred: Pose2,
    coarse: f64,
    cfg: &RegisterConfig,
    iters: &mut u64,
) -> Option<(Pose2, u64, f64)> {
    let mut pose = pred;
    let mut last = None;
    for &stage in stages {
        let map = &maps[stage];
        let radius = if stage == 0 {
            coarse
        } else {
            cfg.max_distance_m
        };
        let huber = if stage == 0 {
            cfg.huber_m.max(0.25 * coarse)
        } else {
            cfg.huber_m
        };
        for _ in 0..cfg.iterations {
            *iters += 1;
            // Pairs in point order: (J row, residual, weight).
            let terms: Vec<Option<([f64; 3], f64, f64)>> = local
                .par_iter()
                .map(|(q, _)| {
                    let w = apply(&pose, q);
                    let (m, _) = map.nearest(&w, radius)?;
                    let (p, n) = map.points[m];
                    let r = n.dot(&(w - p));
                    let (s, c) = pose.theta_rad.sin_cos();
                    // d(R q)/d theta = (-s qx - c qy, c qx - s qy).
                    let dth = n.x * (-s * q.x - c * q.y) + n.y * (c * q.x - s * q.y);
                    let wt = huber_weight(r, huber);
                    Some(([n.x, n.y, dth], r, wt))
                })
                .collect();
            let mut h = nalgebra::Matrix3::<f64>::zeros();
            let mut g = nalgebra::Vector3::<f64>::zeros();
            let (mut cnt, mut rs) = (0u64, 0.0);
            for &(j, r, w) in terms.iter().flatten() {
                let jv = nalgebra::Vector3::new(j[0], j[1], j[2]);
                h += w * jv * jv.transpose();
                g += w * r * jv;
                cnt += 1;
                rs += r.abs();
            }
            if cnt < 10 {
                return None;
            }
            last = Some((cnt, rs));
            // The odometry prior pulls towards the prediction.
            let lam = cfg.prior_weight * cnt as f64;
            let dp = nalgebra::Vector3::new(
                pose.x_m - pred.x_m,
                pose.y_m - pred.y_m,
                wrap_angle(pose.theta_rad - pred.theta_rad),
            );
            h += nalgebra::Matrix3::identity() * lam;
            g += dp * lam;
            let Some(step) = h.lu().solve(&(-g)) else {
                break;
            };
            pose.x_m += step[0];
            pose.y_m += step[1];
            pose.theta_rad = wrap_angle(pose.theta_rad + step[2]);
            if step[0].abs().max(step[1].abs()) < 1e-4 && step[2].abs() < 1e-3f64.to_radians() {
                break;
            }
        }
    }
    last.map(|(cnt, rs)| (pose, cnt, rs))
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn pose(x: f64, y: f64, t: f64) -> Pose2 {
        Pose2 {
            x_m: x,
            y_m: y,
            theta_rad: t,
        }
    }

    #[test]
    fn ate_is_zero_for_a_moved_copy_and_positive_for_a_bent_one() {
        let reference: Vec<Pose2> = (0..50)
            .map(|i| pose(i as f64 * 0.1, (i as f64 * 0.2).sin(), 0.0))
            .collect();
        let moved: Vec<Pose2> = reference
            .iter()
            .map(|p| compose(&pose(5.0, -3.0, 0.7), p))
            .collect();
        assert!(ate_rmse(&moved, &reference) < 1e-9);
        let mut bent = reference.clone();
        bent[49].y_m += 1.0;
        let e = ate_rmse(&bent, &reference);
        assert!(e > 0.05 && e < 0.2, "{e}");
    }

    /// A scan from `at` (world) of the walls `y = -1`, `y = 1` and, when `ends`, `x = -4`
    /// and `x = 4`: 720 beams over 360 degrees, returns beyond 6 m left out.
    fn walls_scan(at: Pose2, ends: bool) -> Scan {
        let ranges_m = (0..720)
            .map(|i| {
                let a = at.theta_rad - std::f64::consts::PI + f64::from(i) * 0.5f64.to_radians();
                let (c, s) = (a.cos(), a.sin());
                let mut t = f64::INFINITY;
                for (dir, at_w, wall) in [(s, at.y_m, -1.0), (s, at.y_m, 1.0)].into_iter().chain(
                    ends.then_some([(c, at.x_m, -4.0), (c, at.x_m, 4.0)])
                        .into_iter()
                        .flatten(),
                ) {
                    let d = (wall - at_w) / dir;
                    if dir != 0.0 && d > 0.0 {
                        t = t.min(d);
                    }
                }
                if t <= 6.0 { t as f32 } else { 0.0 }
            })
            .collect();
        Scan {
            stamp_s: 0.0,
            world_from_sensor: at,
            angle_min_rad: -std::f64::consts::PI,
            angle_increment_rad: 0.5f64.to_radians(),
            ranges_m,
        }
    }

    /// A loop-closure match is verified before it counts: in a corridor (walls `y = ±1`
    /// only) ICP slides the scan along it without a residual, and the spread of the map
    /// normals refuses it; with end walls the same match is accepted and lands on the
    /// true relative pose. Fails if the match's checks accept everything.
    #[test]
    fn a_corridor_match_is_refused_and_a_room_s_accepted() {
        let truth = [pose(0.0, 0.0, 0.0), pose(1.0, 0.2, 0.05)];
        let estimate = [truth[0], pose(1.2, 0.23, 0.05)];
        let rule = MatchRule {
            max_move: (1.5, 15f64.to_radians()),
            min_share: 0.6,
            max_residual_m: MATCH_MAX_RESIDUAL_M,
            wide: None,
        };
        let cfg = RegisterConfig::default();
        for ends in [false, true] {
            let locals: Vec<_> = truth
                .iter()
                .map(|p| points_with_normals(&walls_scan(*p, ends), 2))
                .collect();
            let z = match_to(&locals, &estimate, (1, 0), 0..1, &cfg, &[rule]);
            if ends {
                let z = z.expect("the room's match refused");
                let d = graph::between(&z, &graph::between(&truth[0], &truth[1]));
                assert!(
                    d.x_m.hypot(d.y_m) < 0.02 && d.theta_rad.abs() < 0.005,
                    "{d:?}"
                );
            } else {
                assert!(z.is_none(), "a corridor match accepted: {z:?}");
            }
        }
    }

    /// The loop closure `j -> k` of a straight trajectory (0.1 m steps) reporting the loop
    /// off by `off`.
    fn closure(x: &[Pose2], j: usize, k: usize, off: Pose2) -> graph::Edge {
        graph::Edge {
            from: j,
            to: k,
            z: compose(&graph::between(&x[j], &x[k]), &off),
            info: information(MATCH_SIGMA.0, MATCH_SIGMA.1),
            robust: true,
        }
    }

    /// Per-closure verification: two neighbouring closures that report the same loop
    /// error confirm each other; one beside them reporting another (a false match), and
    /// one alone 40 scans on, are rejected. After a solve, a closure the solution misses
    /// by more than 0.3 m is dropped. Fails if verification keeps everything.
    #[test]
    fn closures_are_kept_only_when_confirmed() {
        let x: Vec<Pose2> = (0..100)
            .map(|i| pose(0.1 * f64::from(i), 0.0, 0.0))
            .collect();
        let (o, other) = (pose(0.8, -0.5, 0.0), pose(-0.4, 0.6, 0.0));
        let closures = vec![
            closure(&x, 0, 50, o),
            closure(&x, 1, 51, o),
            closure(&x, 2, 53, other),
            closure(&x, 10, 90, o),
        ];
        let (kept, rejected) = verify_closures(closures.clone(), &x);
        assert_eq!(kept.iter().map(|e| e.to).collect::<Vec<_>>(), [50, 51]);
        assert_eq!(rejected, 2);
        // The cycle tolerance: the same loop error 10 cm apart still confirms, 30 cm not.
        for (dy, ok) in [(0.1, true), (0.3, false)] {
            let near = vec![
                closure(&x, 0, 50, o),
                closure(&x, 1, 51, pose(0.8, -0.5 + dy, 0.0)),
            ];
            assert_eq!(verify_closures(near, &x).1 == 0, ok, "{dy}");
        }
        let fits = vec![
            closure(&x, 0, 50, pose(0.1, 0.0, 0.0)),
            closure(&x, 1, 51, o),
        ];
        let (kept, far) = off_solution(fits, &x);
        assert_eq!((kept.len(), far), (1, 1));
        assert_eq!(kept[0].to, 50);
    }

    #[test]
    fn tum_lines_have_eight_fields() {
        let s = Scan {
            stamp_s: 12.5,
            world_from_sensor: pose(1.0, 2.0, 0.5),
            angle_min_rad: 0.0,
            angle_increment_rad: 0.01,
            ranges_m: vec![1.0],
        };
        let t = to_tum(&[s]);
        let line = t.lines().nth(1).unwrap();
        assert_eq!(line.split_whitespace().count(), 8);
        assert!(line.starts_with("12.500000 1.000000 2.000000 0 0 0"));
    }
}

//! FastSLAM 1.0 with line landmarks, as in the IST Lisbon landmark paper (*Discussion of
//! the application of several landmark extraction and matching algorithms*).
//!
//! Each particle carries a pose and a map of line landmarks `(r, alpha)` in the world
//! frame, each with its own 2x2 EKF. Per scan:
//! 1. **Motion**: the logged odometry increment, with Gaussian noise of `motion_share`
//!    of its length and rotation (plus 1 cm and 0.5 degrees), is applied to every
//!    particle.
//! 2. **Lines**: the scan's lines from a per-scan extractor ([`crate::scan_lines`]:
//!    `ransac` or `hough`, clustered), each with its `(r, alpha)` covariance.
//! 3. **Association**, per particle and observed line: the predicted observation of a
//!    landmark is `alpha_s = alpha - theta`, `r_s = r - (x cos alpha + y sin alpha)`
//!    (flipped to `r_s >= 0`); with innovation covariance `S = H P H^T + R`.
//!    *NN*: the landmark of smallest Mahalanobis distance, if below the chi-square gate
//!    (9.21, 99 %); *ML*: the landmark of largest likelihood, if above `new_likelihood`
//!    (the paper's p0). Otherwise the line is a new landmark.
//! 4. **Update**: the matched landmark's EKF, and the particle's weight times the
//!    likelihood of each match (a new landmark contributes p0).
//! 5. **Resampling** (low variance, seeded) when the effective sample size falls below
//!    half the particles.
//!
//! The trajectory is the best particle's at the end (paths are kept in a shared arena, so
//! resampling copies indices). Particles are updated in parallel, each from its own
//! seeded stream, so the result does not depend on the number of threads.

use rayon::prelude::*;

use super::{compose, inverse};
use crate::geom::wrap_angle;
use crate::rng::SplitMix64;
use crate::scan::{Pose2, Scan};

/// Landmark association.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Association {
    /// Nearest neighbour by Mahalanobis distance within the gate.
    Nn,
    /// Maximum likelihood, a new landmark below p0.
    Ml,
}

/// FastSLAM settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastSlamConfig {
    /// Per-scan line extractor: `ransac` or `hough` (any of [`crate::scan_lines`]).
    pub landmarks: String,
    /// Association rule.
    pub association: Association,
    /// Particles. Default 100.
    pub particles: usize,
    /// Seed. Default 1.
    pub seed: u64,
    /// Motion noise, share of the increment. Default 0.05.
    pub motion_share: f64,
    /// Chi-square gate of NN association. Default 9.21.
    pub gate: f64,
    /// p0: the likelihood of a new landmark (ML threshold and weight). Default 0.01.
    pub new_likelihood: f64,
    /// Floor of the observation covariance: sigma r, metres. Default 0.03.
    pub sigma_r_m: f64,
    /// Floor of the observation covariance: sigma alpha, degrees. Default 2.
    pub sigma_alpha_deg: f64,
}

impl Default for FastSlamConfig {
    fn default() -> Self {
        FastSlamConfig {
            landmarks: "ransac".into(),
            association: Association::Ml,
            particles: 100,
            seed: 1,
            motion_share: 0.05,
            gate: 9.21,
            new_likelihood: 0.01,
            sigma_r_m: 0.03,
            sigma_alpha_deg: 2.0,
        }
    }
}

type M2 = nalgebra::Matrix2<f64>;

#[derive(Debug, Clone, Copy)]
struct Landmark {
    r: f64,
    a: f64,
    /// Covariance of `(r, a)`.
    p: M2,
}

#[derive(Debug, Clone)]
struct Particle {
    pose: Pose2,
    node: u32,
    landmarks: Vec<Landmark>,
    log_w: f64,
}

/// The landmark `(r, a)` seen from `pose`: `(r_s, a_s, flipped)`.
fn predict(pose: &Pose2, r: f64, a: f64) -> (f64, f64, bool) {
    let rs = r - (pose.x_m * a.cos() + pose.y_m * a.sin());
    let as_ = wrap_angle(a - pose.theta_rad);
    if rs < 0.0 {
        (-rs, wrap_angle(as_ + std::f64::consts::PI), true)
    } else {
        (rs, as_, false)
    }
}

/// A line `(r_s, a_s)` seen from `pose` in the world frame.
fn to_world(pose: &Pose2, rs: f64, as_: f64) -> (f64, f64) {
    let a = wrap_angle(as_ + pose.theta_rad);
    let r = rs + pose.x_m * a.cos() + pose.y_m * a.sin();
    if r < 0.0 {
        (-r, wrap_angle(a + std::f64::consts::PI))
    } else {
        (r, a)
    }
}

/// The predicted observation of landmark `l` from `pose`, its Jacobian `H` with respect
/// to `(r, a)`, and the innovation of the observed `(rs, as_)`.
fn innovation(pose: &Pose2, l: &Landmark, rs: f64, as_: f64) -> (M2, nalgebra::Vector2<f64>) {
    let (pr, pa, flip) = predict(pose, l.r, l.a);
    let sgn = if flip { -1.0 } else { 1.0 };
    // d r_s / d a = x sin a - y cos a; d a_s / d a = 1.
    let h = pose.x_m * l.a.sin() - pose.y_m * l.a.cos();
    let jac = M2::new(sgn, sgn * h, 0.0, 1.0);
    (jac, nalgebra::Vector2::new(rs - pr, wrap_angle(as_ - pa)))
}

/// Steps 3 and 4 for one observed line `(rs, as_)` with covariance `rcov`: associate,
/// then update the landmark's EKF and the particle's weight, or add a landmark.
fn observe(p: &mut Particle, rs: f64, as_: f64, rcov: &M2, cfg: &FastSlamConfig, ln_p0: f64) {
    let mut best: Option<(usize, f64, f64)> = None; // (index, d2, log-likelihood)
    for (i, l) in p.landmarks.iter().enumerate() {
        let (jac, nu) = innovation(&p.pose, l, rs, as_);
        if nu[0].abs() > 1.0 || nu[1].abs() > 0.5 {
            continue;
        }
        let s = jac * l.p * jac.transpose() + rcov;
        let Some(si) = s.try_inverse() else { continue };
        let d2 = (nu.transpose() * si * nu)[0];
        let ll =
            -0.5 * d2 - 0.5 * s.determinant().max(1e-300).ln() - (2.0 * std::f64::consts::PI).ln();
        let better = match cfg.association {
            Association::Nn => best.is_none_or(|(_, bd, _)| d2 < bd),
            Association::Ml => best.is_none_or(|(_, _, bl)| ll > bl),
        };
        if better {
            best = Some((i, d2, ll));
        }
    }
    let matched = best.filter(|&(_, d2, ll)| match cfg.association {
        Association::Nn => d2 < cfg.gate,
        Association::Ml => ll > ln_p0,
    });
    let Some((i, _, ll)) = matched else {
        p.log_w += ln_p0;
        let (r, a) = to_world(&p.pose, rs, as_);
        // The observation's covariance, widened for the pose's own uncertainty.
        p.landmarks.push(Landmark {
            r,
            a,
            p: rcov * 4.0,
        });
        return;
    };
    p.log_w += ll;
    let pose = p.pose;
    let l = &mut p.landmarks[i];
    let (jac, nu) = innovation(&pose, l, rs, as_);
    let s = jac * l.p * jac.transpose() + rcov;
    let Some(si) = s.try_inverse() else { return };
    let gain = l.p * jac.transpose() * si;
    let dx = gain * nu;
    l.r += dx[0];
    l.a = wrap_angle(l.a + dx[1]);
    l.p = (M2::identity() - gain * jac) * l.p;
    if l.r < 0.0 {
        l.r = -l.r;
        l.a = wrap_angle(l.a + std::f64::consts::PI);
    }
}

/// What FastSLAM did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FastSlamStats {
    /// Landmarks of the best particle.
    pub landmarks: usize,
    /// Resamplings.
    pub resamplings: usize,
    /// Lines observed over all scans.
    pub observed_lines: usize,
}

/// Registers `scans` in place by FastSLAM with line landmarks; their logged poses are the
/// odometry.
pub fn fastslam(scans: &mut [Scan], cfg: &FastSlamConfig) -> FastSlamStats {
    let Some(extractor) = crate::scan_lines::by_name(&cfg.landmarks) else {
        return FastSlamStats::default();
    };
    let common = crate::scan_lines::Common::default();
    let odom: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
    let n = cfg.particles.max(1);
    let mut arena: Vec<(u32, Pose2)> = vec![(u32::MAX, odom.first().copied().unwrap_or_default())];
    let mut parts: Vec<Particle> = (0..n)
        .map(|_| Particle {
            pose: odom.first().copied().unwrap_or_default(),
            node: 0,
            landmarks: Vec::new(),
            log_w: 0.0,
        })
        .collect();
    let mut master = SplitMix64::new(cfg.seed);
    let mut stats = FastSlamStats::default();
    let (sr2, sa2) = (
        cfg.sigma_r_m.powi(2),
        cfg.sigma_alpha_deg.to_radians().powi(2),
    );
    let ln_p0 = cfg.new_likelihood.max(1e-300).ln();
    for k in 0..scans.len() {
        // Lines of this scan, sensor frame.
        let pts = crate::scan_lines::scan_points(&scans[k]);
        let mut rng =
            crate::scan_lines::Rng::new(cfg.seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let lines: Vec<(f64, f64, [[f64; 2]; 2])> =
            crate::scan_lines::extract_scan(extractor.as_ref(), &pts, true, &common, &mut rng)
                .iter()
                .map(|l| {
                    let c = l.cov;
                    (
                        l.line.r_m,
                        l.line.alpha_rad,
                        [[c[0][0].max(sr2), c[0][1]], [c[1][0], c[1][1].max(sa2)]],
                    )
                })
                .collect();
        stats.observed_lines += lines.len();
        let inc = if k == 0 {
            Pose2::default()
        } else {
            compose(&inverse(&odom[k - 1]), &odom[k])
        };
        let seeds: Vec<u64> = (0..n).map(|_| master.next_u64()).collect();
        parts.par_iter_mut().zip(seeds).for_each(|(p, seed)| {
            let mut rng = SplitMix64::new(seed);
            if k > 0 {
                let len = inc.x_m.hypot(inc.y_m);
                let st = cfg.motion_share * len + 0.01;
                let sa = cfg.motion_share * inc.theta_rad.abs() + 0.5f64.to_radians();
                let noisy = Pose2 {
                    x_m: inc.x_m + st * rng.normal(),
                    y_m: inc.y_m + st * rng.normal(),
                    theta_rad: inc.theta_rad + sa * rng.normal(),
                };
                p.pose = compose(&p.pose, &noisy);
            }
            for &(rs, as_, rcov) in &lines {
                observe(p, rs, as_, &M2::from(rcov).transpose(), cfg, ln_p0);
            }
        });
        // Paths.
        for p in &mut parts {
            arena.push((p.node, p.pose));
            p.node = (arena.len() - 1) as u32;
        }
        // Resample on the effective sample size.
        let max = parts
            .iter()
            .map(|p| p.log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = parts.iter().map(|p| (p.log_w - max).exp()).collect();
        let sum: f64 = w.iter().sum();
        let neff = sum * sum / w.iter().map(|x| x * x).sum::<f64>().max(1e-300);
        if neff < 0.5 * n as f64 {
            stats.resamplings += 1;
            let step = sum / n as f64;
            let mut u = master.next_f64() * step;
            let (mut i, mut acc) = (0usize, w[0]);
            let mut next = Vec::with_capacity(n);
            for _ in 0..n {
                while u > acc && i + 1 < n {
                    i += 1;
                    acc += w[i];
                }
                let mut q = parts[i].clone();
                q.log_w = 0.0;
                next.push(q);
                u += step;
            }
            parts = next;
        }
    }
    // The best particle's path.
    let best = parts
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.log_w.total_cmp(&b.1.log_w).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i)
        .unwrap_or(0);
    stats.landmarks = parts[best].landmarks.len();
    let mut node = parts[best].node;
    let mut path = Vec::with_capacity(scans.len());
    while node != u32::MAX && path.len() < scans.len() {
        let (parent, pose) = arena[node as usize];
        path.push(pose);
        node = parent;
    }
    path.reverse();
    for (s, p) in scans.iter_mut().zip(path) {
        s.world_from_sensor = p;
    }
    stats
}

//! Fuzzy-k-means EM over lines (Sack & Burgard s2.3), with an outlier component, model-size control
//! by a BIC penalty, and an optional segment-distance variant.
//!
//! Parameters ([`EmConfig`], defaults in parentheses):
//! - `distance` (`segment`): `line` measures a point's distance to the component's
//!   infinite line (Sack & Burgard's model), with the line's influence truncated to its extent grown
//!   by `line_margin_m` along it; `segment` measures the distance to the segment (Sack & Burgard's
//!   closing question), so points beyond an end pull less the farther they are.
//! - `sigma_m` (0.03): the fixed point noise of eq. 3. Registered real logs carry ~1 cm of
//!   range noise (SICK LMS) plus 1-3 cm of registration error between passes, so walls
//!   are 4-6 cm thick bands; 3 cm models that band as one line.
//! - `cutoff_sigmas` (4): a point only takes responsibilities from components within this
//!   many sigmas (density e^-8 of the peak beyond); farther ones count zero.
//! - `line_margin_m` (0.3): `line` variant only, see above.
//! - `max_iterations` (30), `tolerance` (1e-3): EM per round stops when the mean
//!   log-likelihood per point changes by less than `tolerance` nats. The rounds that
//!   follow re-fit every line anyway, so a tighter convergence inside a round buys
//!   nothing (measured on fr079: docs/design/em.md).
//! - `max_rounds` (12), `patience_rounds` (2): add/remove rounds; stop early after
//!   `patience_rounds` rounds without a penalised score better by 2e-4 of its magnitude.
//! - `penalty_scale` (1): multiplies the per-line BIC penalty.
//! - `min_points` (10), `min_length_m` (0.3), `split_gap_m` (0.3): final segments.
//! - `seed_cell_m` (1.0), `ransac_trials` (64): proposing new lines.
//! - `grid_cell_m` (0.5): the cell of the component look-up grid (doubled until the grid
//!   has at most 4 M cells, as the other grids are capped).
//! - `sigma_floor_m` (0.01): the noise floor of the final segments' (r, α) covariance, the
//!   same 1 cm as every other method (with `sigma_m`'s 3 cm the chi-square match of
//!   Nguyen et al.'s TruePos accepted EM's lines more readily than the others').
//! - `group_cell_sigmas` (0.5): point groups, below.
//! - `init` (`auto`), `seed` (0).
//!
//! # Point groups
//!
//! Steps 2-6 see the map's points in groups (the `groups` module of `extract`): the points in
//! one square of side `group_cell_sigmas · sigma_m` (1.5 cm) are one point at their
//! centroid, weighted by their count, carrying their exact moments. The E-step takes
//! every point of a group at its centroid (at most 1.1 cm off at the default, against
//! `sigma_m` = 3 cm), so each component's moments are the responsibility-weighted sums
//! of whole groups' moments; the log-likelihood, the outlier weight, the utilities, the
//! proposals' RANSAC scores and gains count every point. Step 7 assigns the map's own
//! points, so segments' supports, moments and end points are those of their points.
//! The report's `point_groups` gives the number of groups. Measurements of the square's
//! size: docs/design/em.md.
//!
//! # The model
//!
//! A point `z` has density `p(z) = π₀ u + Σⱼ πⱼ qⱼ(z)`, with `u = 1 / A` uniform over
//! the points' bounding box, each side at least 1 m (the outlier component: clutter and
//! people do not drag lines; with a floor on the area alone, the points of one straight
//! wall, whose box is a sliver, had an outlier density above any line's once the wall
//! was longer than about 13 m at σ = 3 cm, and EM kept no component) and
//!
//! ```text
//! qⱼ(z) = N(d(z, θⱼ); σ) / Lⱼ'       N the 1-D Gaussian of Sack & Burgard eq. 3
//! ```
//!
//! i.e. a point is drawn uniformly along component `j` and displaced across it by eq. 3.
//! `Lⱼ'` normalises `qⱼ` over the plane: `Lⱼ + 2 margin` for the truncated line,
//! `Lⱼ + √(2π) σ` for the segment distance (the two half-discs at the ends). Sack & Burgard uses
//! equal priors (eq. 6); we learn the mixing weights `π`, because only a normalised
//! mixture makes the log-likelihood comparable across model sizes (with equal priors two
//! copies of a line would double every density and always win).
//!
//! # Algorithm
//!
//! 1. Initialise (`init = auto`): with scans, the incremental method's segments after
//!    merge-and-extend, built with the run's own incremental and merge settings
//!    ([`EmExtractor`]), each segment one component; without scans (plain point files),
//!    no components, so every point is unsupported and step 5 seeds the model.
//! 2. EM to convergence:
//!    - E-step (Sack & Burgard eq. 4-6 with priors): `E[cᵢⱼ] = πⱼ qⱼ(zᵢ) / p(zᵢ)`, and
//!      `π₀ u / p(zᵢ)` for the outlier component. Components near a point come from a
//!      uniform grid (each component's influence region rasterised into the cells it
//!      meets); beyond `cutoff_sigmas` a responsibility is zero.
//!    - M-step (Sack & Burgard eq. 8-10): each component's weighted moments `Σ E[cᵢⱼ]` over the
//!      points give its weighted total-least-squares line ([`Moments::fit_line`]); its
//!      extent is the span of the points it holds with responsibility >= 1/2; `πⱼ` is its
//!      responsibility sum over N.
//!
//!    Points are processed in fixed chunks of 65,536 in parallel; each chunk accumulates
//!    per-component moments sequentially, and the chunk results are combined in chunk
//!    order, so the result is bit-identical for any number of threads.
//! 3. Score: `L = Σᵢ ln p(zᵢ)`, penalised `L - K · penalty` with the BIC penalty
//!    `penalty = penalty_scale · 5/2 · ln N` per component (5 parameters: r, α, two ends,
//!    π). The best penalised model over all rounds is the result (Sack & Burgard: "the model that
//!    yields the maximum likelihood").
//! 4. Remove (Bennewitz et al. 2002, "low utility"), merge and split. All three use the
//!    same yardstick, the penalty, so one never undoes another:
//!    - merge two components within 5 degrees, end points within 3σ of the other's line
//!      and at most `split_gap_m` apart, when one line fits their joint points at a
//!      log-likelihood loss `(λ₂(A∪B) - λ₂(A) - λ₂(B)) / 2σ²` below the penalty (λ₂ the
//!      weighted residual sum of squares, from the moments);
//!    - remove a component whose utility, the log-likelihood lost when it is removed,
//!      `Σᵢ ln p(zᵢ) - ln(p(zᵢ) - πⱼ qⱼ(zᵢ))`, is below the penalty;
//!    - split a component in two at the middle of its extent when the two halves' lines
//!      gain more than the penalty by the same formula (this is what lets a polygon
//!      refine on a curved wall, where no point is ever unsupported).
//! 5. Add ("points of low support"), on the densities of the model as step 4 left it (an
//!    E-step runs again when step 4 changed anything): points whose outlier responsibility is at least 1/2
//!    are binned into `seed_cell_m` cells; in each cell with `min_points` of them a seeded
//!    RANSAC (`ransac_trials` pairs, inliers within 2σ) proposes one line, refitted by TLS.
//!    It is added when its estimated gain `Σ ln(1 + π q / p)` over its inliers exceeds
//!    the penalty, so clutter that the outlier component explains adds nothing.
//! 6. Repeat 2-5 until a round merges, removes, splits and adds nothing, or
//!    `patience_rounds` rounds bring no better penalised score (merge and split can trade
//!    components back and forth on thick real walls), or `max_rounds`.
//! 7. Segments: one last E-step on the best model; each point goes to its most
//!    responsible component if that component's density exceeds the outlier's; each component's points
//!    are sorted along its line and split at gaps wider than `split_gap_m`; each piece
//!    with `min_points` points and `min_length_m` length becomes a segment, fitted by the
//!    piece's weighted moments with end points at its extreme projections.
//!
//! The method statistics record, per round: EM iterations, log-likelihood, penalised
//! score, components merged, removed and added, and seconds.
//!
//! # Which variant
//!
//! On straight walls both variants give the same map. On curved walls the `line`
//! variant approximates better, but its margins let neighbouring lines overlap, so at
//! the same penalty it ends with far more segments, and its look-up regions are larger,
//! so it is slower on large logs. `segment` stays the default for that reason; `line` is
//! the better choice on curved structures. Without the dynamic-beam filter both add
//! lines on people's tracks. Measurements: docs/design/em.md.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::groups::Groups;
use super::incremental::IncrementalConfig;
use super::{LineExtractor, MethodStats};
use crate::cells::CellIndex;
use crate::error::{Error, Result};
use crate::geom::{Line, Moments, Point2, line_angle_between};
use crate::merge::{MergeConfig, merge_and_extend};
use crate::point_map::PointMap;
use crate::rng::SplitMix64;
use crate::segment::Segment;
use crate::segment_index::{SegmentIndex, overlap_along};

/// How a point's distance to a component is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmDistance {
    /// Distance to the infinite line (Sack & Burgard), within the extent grown by `line_margin_m`.
    Line,
    /// Distance to the segment.
    Segment,
}

/// Where the first model comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmInit {
    /// `incremental` when the map has scans, else `seeded`.
    Auto,
    /// The incremental method's merged segments (needs scans).
    Incremental,
    /// No components: seeded RANSAC proposals from all points.
    Seeded,
}

/// Parameters of the EM method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmConfig {
    /// Distance model. Default `segment` (bounded influence, faster; see the module docs
    /// for the comparison).
    pub distance: EmDistance,
    /// Initial model. Default `auto`.
    pub init: EmInit,
    /// Point noise sigma of Sack & Burgard eq. 3, metres. Default 0.03 (range noise plus
    /// registration error of real logs).
    pub sigma_m: f64,
    /// Responsibilities are cut off beyond this many sigmas. Default 4.
    pub cutoff_sigmas: f64,
    /// `line` variant: influence beyond each end along the line, metres. Default 0.3.
    pub line_margin_m: f64,
    /// Most EM iterations per round. Default 30.
    pub max_iterations: usize,
    /// Convergence: change of the mean log-likelihood per point, nats. Default 1e-3
    /// (measured on fr079: docs/design/em.md).
    pub tolerance: f64,
    /// Most add/remove rounds. Default 12.
    pub max_rounds: usize,
    /// Stop after this many rounds without a penalised score better by 2e-4 of its
    /// magnitude. Default 2.
    pub patience_rounds: usize,
    /// Multiplier of the per-line BIC penalty 5/2 ln N. Default 1.
    pub penalty_scale: f64,
    /// Fewest points of a final segment (and of a proposal). Default 10.
    pub min_points: usize,
    /// Shortest final segment, metres. Default 0.3.
    pub min_length_m: f64,
    /// A gap this wide along a line splits it into segments, metres. Default 0.3.
    pub split_gap_m: f64,
    /// Cell of the proposal bins, metres. Default 1.0.
    pub seed_cell_m: f64,
    /// Points in one square of this side, in units of `sigma_m`, are one weighted point
    /// in the EM steps (at their centroid, with their exact moments); 0: every point
    /// alone; at most 1. Default 0.5 (1.5 cm at the default `sigma_m`).
    pub group_cell_sigmas: f64,
    /// RANSAC pairs per proposal. Default 64.
    pub ransac_trials: usize,
    /// Cell of the component look-up grid, metres. Default 0.5 (grown when the grid
    /// would have more than 4 M cells).
    pub grid_cell_m: f64,
    /// Noise floor of the final segments' (r, α) covariance, metres: the 1 cm of every
    /// other method (Nguyen et al.'s σ_sensor), not `sigma_m`, so TruePos compares alike.
    /// Default 0.01.
    pub sigma_floor_m: f64,
    /// Seed of every random choice. Default 0.
    pub seed: u64,
}

impl Default for EmConfig {
    fn default() -> Self {
        EmConfig {
            distance: EmDistance::Segment,
            init: EmInit::Auto,
            sigma_m: 0.03,
            cutoff_sigmas: 4.0,
            line_margin_m: 0.3,
            max_iterations: 30,
            tolerance: 1e-3,
            max_rounds: 12,
            patience_rounds: 2,
            penalty_scale: 1.0,
            min_points: 10,
            min_length_m: 0.3,
            split_gap_m: 0.3,
            seed_cell_m: 1.0,
            group_cell_sigmas: 0.5,
            ransac_trials: 64,
            grid_cell_m: 0.5,
            sigma_floor_m: 0.01,
            seed: 0,
        }
    }
}

/// Points per parallel chunk; fixed so results do not depend on the thread count.
const CHUNK: usize = 1 << 16;
/// Smallest outlier weight π₀.
const MIN_OUTLIER_WEIGHT: f64 = 1e-4;
/// A component with less responsibility than this is dropped.
const MIN_COMPONENT_WEIGHT: f64 = 2.0;

/// The area `A` of the outlier component's uniform density: the bounding box `lo..hi`,
/// each side at least 1 m.
fn outlier_area(lo: Point2, hi: Point2) -> f64 {
    (hi.x - lo.x).max(1.0) * (hi.y - lo.y).max(1.0)
}

/// One line component.
#[derive(Debug, Clone)]
struct Comp {
    line: Line,
    /// Extent along `line.direction()`.
    lo: f64,
    hi: f64,
    /// Mixing weight π.
    weight: f64,
    /// Weighted moments of its points (for merging).
    moments: Moments,
}

#[derive(Debug, Clone)]
struct Model {
    comps: Vec<Comp>,
    outlier: f64,
}

/// A component prepared for the E-step.
#[derive(Debug, Clone, Copy)]
struct Prep {
    nx: f64,
    ny: f64,
    r: f64,
    dx: f64,
    dy: f64,
    lo: f64,
    hi: f64,
    /// ln πⱼ - ln Lⱼ' - ln(√(2π) σ).
    log_w: f64,
}

/// Constants of one E-step.
struct Ctx {
    segment: bool,
    margin: f64,
    cutoff2: f64,
    inv_2s2: f64,
    /// π₀ u.
    p0: f64,
}

impl Prep {
    /// Squared distance and along-line coordinate of `p`, `None` beyond the cutoff.
    #[inline]
    fn dist2(&self, p: &Point2, ctx: &Ctx) -> Option<(f64, f64)> {
        let t = self.dx * p.x + self.dy * p.y;
        let s = self.nx * p.x + self.ny * p.y - self.r;
        let d2 = if ctx.segment {
            let e = if t < self.lo {
                self.lo - t
            } else if t > self.hi {
                t - self.hi
            } else {
                0.0
            };
            s * s + e * e
        } else {
            if t < self.lo - ctx.margin || t > self.hi + ctx.margin {
                return None;
            }
            s * s
        };
        (d2 <= ctx.cutoff2).then_some((d2, t))
    }
}

/// Uniform grid from cells to the components whose influence region meets them.
struct Grid {
    cells: CellIndex,
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// Most cells; the cell grows to stay below it.
    const MAX_CELLS: f64 = 4.0e6;

    fn build(preps: &[Prep], lo: Point2, hi: Point2, cell: f64, along: f64, perp: f64) -> Grid {
        // At least `cell`, doubled until at most MAX_CELLS cells (an infinite extent
        // gives one cell rather than an overflow).
        let cells = CellIndex::new(lo, hi, cell, Self::MAX_CELLS);
        let (cell, nx, ny) = (cells.cell_m, cells.nx, cells.ny);
        let half_diag = cell * std::f64::consts::FRAC_1_SQRT_2;
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (j, pr) in preps.iter().enumerate() {
            let (a0, a1) = (pr.lo - along, pr.hi + along);
            let corners = [(a0, -perp), (a0, perp), (a1, -perp), (a1, perp)];
            let (mut bx0, mut by0, mut bx1, mut by1) = (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            );
            for (t, s) in corners {
                let x = pr.nx * (pr.r + s) + pr.dx * t;
                let y = pr.ny * (pr.r + s) + pr.dy * t;
                bx0 = bx0.min(x);
                by0 = by0.min(y);
                bx1 = bx1.max(x);
                by1 = by1.max(y);
            }
            let (cx0, cy0) = cells.clamped_cell_of(&Point2::new(bx0, by0));
            let (cx1, cy1) = cells.clamped_cell_of(&Point2::new(bx1, by1));
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    let c = cells.centre(cx, cy);
                    let (x, y) = (c.x, c.y);
                    let t = pr.dx * x + pr.dy * y;
                    let s = (pr.nx * x + pr.ny * y - pr.r).abs();
                    let dt = (a0 - t).max(t - a1).max(0.0);
                    let ds = (s - perp).max(0.0);
                    if dt * dt + ds * ds <= half_diag * half_diag {
                        pairs.push((cells.index(cx, cy) as u32, j as u32));
                    }
                }
            }
        }
        pairs.sort_unstable();
        let mut offsets = vec![0u32; nx * ny + 1];
        for &(c, _) in &pairs {
            offsets[c as usize + 1] += 1;
        }
        for i in 0..nx * ny {
            offsets[i + 1] += offsets[i];
        }
        Grid {
            cells,
            offsets,
            items: pairs.into_iter().map(|(_, j)| j).collect(),
        }
    }

    #[inline]
    fn at(&self, p: &Point2) -> &[u32] {
        let (cx, cy) = self.cells.clamped_cell_of(p);
        let c = self.cells.index(cx, cy);
        &self.items[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }
}

/// Per-component sums of one E-step.
#[derive(Debug, Clone, Copy)]
struct Acc {
    /// All the component's weighted points.
    m: Moments,
    /// The same, split at the middle of the component's extent (for the split move).
    half: [Moments; 2],
    lo: f64,
    hi: f64,
    utility: f64,
}

impl Acc {
    const ZERO: Moments = Moments {
        weight: 0.0,
        mean_x: 0.0,
        mean_y: 0.0,
        sxx: 0.0,
        sxy: 0.0,
        syy: 0.0,
    };
    const EMPTY: Acc = Acc {
        m: Acc::ZERO,
        half: [Acc::ZERO; 2],
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
        utility: 0.0,
    };
}

/// Result of one E-step.
struct EOut {
    acc: Vec<Acc>,
    ll: f64,
    outlier_weight: f64,
}

/// One row of the per-round report.
#[derive(Debug, Clone, Serialize)]
struct RoundStats {
    round: usize,
    lines_in: usize,
    iterations: usize,
    log_likelihood: f64,
    penalized: f64,
    merged: usize,
    removed: usize,
    split: usize,
    dropped: usize,
    added: usize,
    lines_out: usize,
    secs: f64,
}

/// The working state of one extraction.
struct Run<'a> {
    cfg: &'a EmConfig,
    /// The points the EM steps see: each a group of map points at its centroid.
    pts: &'a [Point2],
    /// Each group's exact moments (weight: its point count).
    moms: &'a [Moments],
    /// The number of map points (the groups' total weight).
    n_points: f64,
    lo: Point2,
    hi: Point2,
    /// ln u, the outlier density's log.
    log_u: f64,
    /// Per-line penalty, nats.
    penalty: f64,
    /// Per-point total density of the last E-step.
    dens: Vec<f64>,
}

impl Run<'_> {
    fn n(&self) -> f64 {
        self.n_points
    }

    fn ctx(&self, model: &Model) -> Ctx {
        let s = self.cfg.sigma_m;
        let c = self.cfg.cutoff_sigmas * s;
        Ctx {
            segment: self.cfg.distance == EmDistance::Segment,
            margin: self.cfg.line_margin_m,
            cutoff2: c * c,
            inv_2s2: 1.0 / (2.0 * s * s),
            p0: (model.outlier.ln() + self.log_u).exp(),
        }
    }

    /// The normalising length `L'` of a component.
    fn norm_len(&self, lo: f64, hi: f64) -> f64 {
        let len = (hi - lo).max(0.0);
        match self.cfg.distance {
            EmDistance::Segment => len + (2.0 * std::f64::consts::PI).sqrt() * self.cfg.sigma_m,
            EmDistance::Line => len + 2.0 * self.cfg.line_margin_m,
        }
    }

    fn log_gauss_norm(&self) -> f64 {
        ((2.0 * std::f64::consts::PI).sqrt() * self.cfg.sigma_m).ln()
    }

    fn prep(&self, model: &Model) -> Vec<Prep> {
        let lg = self.log_gauss_norm();
        model
            .comps
            .iter()
            .map(|c| {
                let n = c.line.normal();
                let d = c.line.direction();
                Prep {
                    nx: n.x,
                    ny: n.y,
                    r: c.line.r_m,
                    dx: d.x,
                    dy: d.y,
                    lo: c.lo,
                    hi: c.hi,
                    log_w: c.weight.ln() - self.norm_len(c.lo, c.hi).ln() - lg,
                }
            })
            .collect()
    }

    fn grid(&self, preps: &[Prep]) -> Grid {
        let perp = self.cfg.cutoff_sigmas * self.cfg.sigma_m;
        let along = match self.cfg.distance {
            EmDistance::Segment => perp,
            EmDistance::Line => self.cfg.line_margin_m,
        };
        Grid::build(
            preps,
            self.lo,
            self.hi,
            self.cfg.grid_cell_m.max(0.05),
            along,
            perp,
        )
    }

    /// E-step (Sack & Burgard eq. 4-6): responsibilities, folded into per-component sums.
    fn e_step(&mut self, model: &Model, utility: bool) -> EOut {
        let preps = self.prep(model);
        let grid = self.grid(&preps);
        let ctx = self.ctx(model);
        let k = preps.len();
        let parts: Vec<(Vec<Acc>, f64, f64)> = self
            .pts
            .par_chunks(CHUNK)
            .zip(self.moms.par_chunks(CHUNK))
            .zip(self.dens.par_chunks_mut(CHUNK))
            .map(|((chunk, moms), dens)| {
                let mut acc = vec![Acc::EMPTY; k];
                let mut cand: Vec<(u32, f64, f64)> = Vec::with_capacity(16);
                let (mut ll, mut w0) = (0.0, 0.0);
                for ((p, mg), d_out) in chunk.iter().zip(moms).zip(dens.iter_mut()) {
                    cand.clear();
                    let mut total = ctx.p0;
                    for &j in grid.at(p) {
                        let pr = &preps[j as usize];
                        if let Some((d2, t)) = pr.dist2(p, &ctx) {
                            let c = (pr.log_w - d2 * ctx.inv_2s2).exp();
                            total += c;
                            cand.push((j, c, t));
                        }
                    }
                    *d_out = total;
                    // Every point of the group is taken at its centroid.
                    let count = mg.weight;
                    let ln_total = total.ln();
                    ll += count * ln_total;
                    w0 += count * ctx.p0 / total;
                    for &(j, c, t) in &cand {
                        let w = c / total;
                        let a = &mut acc[j as usize];
                        let pr = &preps[j as usize];
                        let h = usize::from(2.0 * t >= pr.lo + pr.hi);
                        a.half[h] = a.half[h].combine(&mg.scaled(w));
                        if w >= 0.5 {
                            a.lo = a.lo.min(t);
                            a.hi = a.hi.max(t);
                        }
                        if utility {
                            let rest = (total - c).max(ctx.p0);
                            a.utility += count * (ln_total - rest.ln());
                        }
                    }
                }
                (acc, ll, w0)
            })
            .collect();
        let mut acc = vec![Acc::EMPTY; k];
        let (mut ll, mut w0) = (0.0, 0.0);
        for (part, l, w) in parts {
            ll += l;
            w0 += w;
            for (a, b) in acc.iter_mut().zip(part) {
                a.half[0] = a.half[0].combine(&b.half[0]);
                a.half[1] = a.half[1].combine(&b.half[1]);
                a.lo = a.lo.min(b.lo);
                a.hi = a.hi.max(b.hi);
                a.utility += b.utility;
            }
        }
        for a in &mut acc {
            a.m = a.half[0].combine(&a.half[1]);
        }
        EOut {
            acc,
            ll,
            outlier_weight: w0,
        }
    }

    /// M-step (Sack & Burgard eq. 8-10): weighted TLS per component. Returns components dropped.
    fn m_step(&self, model: &mut Model, e: &EOut) -> usize {
        let n = self.n();
        let mut out = Vec::with_capacity(model.comps.len());
        for (c, a) in model.comps.iter().zip(&e.acc) {
            if a.m.weight < MIN_COMPONENT_WEIGHT || a.lo > a.hi || a.lo.is_nan() {
                continue;
            }
            let Some(line) = a.m.fit_line() else { continue };
            let pa = c.line.point_at(a.lo);
            let pb = c.line.point_at(a.hi);
            let (ta, tb) = (line.along(&pa), line.along(&pb));
            out.push(Comp {
                line,
                lo: ta.min(tb),
                hi: ta.max(tb),
                weight: a.m.weight / n,
                moments: a.m,
            });
        }
        let dropped = model.comps.len() - out.len();
        model.comps = out;
        model.outlier = (e.outlier_weight / n).max(MIN_OUTLIER_WEIGHT);
        normalise(model);
        dropped
    }

    /// EM to convergence. Returns (iterations, components dropped).
    fn converge(&mut self, model: &mut Model) -> (usize, usize) {
        let mut prev = f64::NEG_INFINITY;
        let mut dropped = 0;
        let mut it = 0;
        while it < self.cfg.max_iterations && !model.comps.is_empty() {
            let e = self.e_step(model, false);
            dropped += self.m_step(model, &e);
            it += 1;
            if ((e.ll - prev) / self.n()).abs() < self.cfg.tolerance {
                break;
            }
            prev = e.ll;
        }
        (it, dropped)
    }

    /// Step 4, first half: merges pairs of nearly collinear components (within 5
    /// degrees, end points within 3σ of the other's line, at most `split_gap_m` apart)
    /// when one line fits their joint points at a log-likelihood loss below the penalty.
    fn merge_duplicates(&self, model: &mut Model) -> usize {
        if model.comps.len() < 2 {
            return 0;
        }
        let inv = 1.0 / (2.0 * self.cfg.sigma_m * self.cfg.sigma_m);
        let near = 3.0 * self.cfg.sigma_m;
        let max_angle = 5f64.to_radians();
        let to_seg = |c: &Comp| Segment {
            start: c.line.point_at(c.lo),
            end: c.line.point_at(c.hi),
            line: c.line,
            support: c.moments.weight.round().max(0.0) as u32,
            cov: [[0.0; 2]; 2],
            moments: c.moments,
            view: crate::geom::Vector2::zeros(),
            band_m: 0.0,
            wmoments: Moments::default(),
            wpoints: 0.0,
            expected_m: 0.0,
        };
        // Heaviest first; ties by index, so the order is canonical.
        let mut order: Vec<usize> = (0..model.comps.len()).collect();
        order.sort_by(|&a, &b| {
            model.comps[b]
                .weight
                .total_cmp(&model.comps[a].weight)
                .then(a.cmp(&b))
        });
        let mut index = SegmentIndex::new();
        let mut comps: Vec<Option<Comp>> = Vec::with_capacity(order.len());
        for &i in &order {
            index.insert(to_seg(&model.comps[i]));
            comps.push(Some(model.comps[i].clone()));
        }
        let mut merged = 0;
        for slot in 0..comps.len() {
            while let Some(me) = comps[slot].clone() {
                let me_seg = to_seg(&me);
                let partner = index
                    .candidates(&me_seg, self.cfg.split_gap_m + near)
                    .into_iter()
                    .filter(|&o| o != slot)
                    .find_map(|o| {
                        let other = comps[o].as_ref()?;
                        let os = to_seg(other);
                        if line_angle_between(me.line.alpha_rad, other.line.alpha_rad) > max_angle
                            || me.line.distance(&os.start) > near
                            || me.line.distance(&os.end) > near
                            || overlap_along(&me_seg, &os) < -self.cfg.split_gap_m
                        {
                            return None;
                        }
                        let m = me.moments.combine(&other.moments);
                        let loss = (m.eigenvalues().1
                            - me.moments.eigenvalues().1
                            - other.moments.eigenvalues().1)
                            * inv;
                        (loss < self.penalty).then_some((o, m))
                    });
                let Some((o, m)) = partner else { break };
                let Some(line) = m.fit_line() else { break };
                let other = comps[o].take().expect("partner is live");
                index.remove(o);
                let ends = [
                    me.line.point_at(me.lo),
                    me.line.point_at(me.hi),
                    other.line.point_at(other.lo),
                    other.line.point_at(other.hi),
                ];
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for e in &ends {
                    let t = line.along(e);
                    lo = lo.min(t);
                    hi = hi.max(t);
                }
                let new = Comp {
                    line,
                    lo,
                    hi,
                    weight: me.weight + other.weight,
                    moments: m,
                };
                index.replace(slot, to_seg(&new));
                comps[slot] = Some(new);
                merged += 1;
            }
        }
        if merged > 0 {
            model.comps = comps.into_iter().flatten().collect();
            normalise(model);
        }
        merged
    }

    /// Step 4, second half: removes components whose utility is below the penalty, and
    /// splits those whose two halves fit two lines better by more than the penalty.
    /// Returns (removed, split).
    fn prune_and_split(&self, model: &mut Model, e: &EOut) -> (usize, usize) {
        let (mut removed, mut split) = (0, 0);
        let inv = 1.0 / (2.0 * self.cfg.sigma_m * self.cfg.sigma_m);
        let mut out = Vec::with_capacity(model.comps.len());
        for (c, a) in model.comps.iter().zip(&e.acc) {
            if a.utility < self.penalty {
                removed += 1;
                continue;
            }
            // Weighted squared residuals of one line and of two: λ₂ of each scatter.
            let gain =
                (a.m.eigenvalues().1 - a.half[0].eigenvalues().1 - a.half[1].eigenvalues().1) * inv;
            let min_w = self.cfg.min_points as f64;
            let halves = (a.half[0].fit_line(), a.half[1].fit_line());
            if let (Some(la), Some(lb)) = halves
                && gain > self.penalty
                && c.hi - c.lo >= 2.0 * self.cfg.min_length_m
                && a.half[0].weight >= min_w
                && a.half[1].weight >= min_w
            {
                let mid = 0.5 * (c.lo + c.hi);
                for (line, m, t0, t1) in [(la, a.half[0], c.lo, mid), (lb, a.half[1], mid, c.hi)] {
                    let (u0, u1) = (
                        line.along(&c.line.point_at(t0)),
                        line.along(&c.line.point_at(t1)),
                    );
                    out.push(Comp {
                        line,
                        lo: u0.min(u1),
                        hi: u0.max(u1),
                        weight: c.weight * m.weight / a.m.weight.max(1e-12),
                        moments: m,
                    });
                }
                split += 1;
                continue;
            }
            out.push(c.clone());
        }
        model.comps = out;
        normalise(model);
        (removed, split)
    }

    /// Step 5: proposes lines for points of low support (uses `self.dens`).
    fn add_lines(&self, model: &mut Model, round: usize) -> usize {
        let p0 = self.ctx(model).p0;
        let cell = self.cfg.seed_cell_m.max(0.05);
        // Cell keys in u128: a far-flung point makes the grid's span exceed u64 cells.
        let ncx = (((self.hi.x - self.lo.x) / cell).floor() as u128)
            .saturating_add(1)
            .max(1);
        let mut binned: Vec<(u128, u32)> = self
            .pts
            .par_iter()
            .zip(self.dens.par_iter())
            .enumerate()
            .filter(|(_, (_, d))| p0 >= 0.5 * **d)
            .map(|(i, (p, _))| {
                let cx = ((p.x - self.lo.x) / cell).floor().max(0.0) as u64 as u128;
                let cy = ((p.y - self.lo.y) / cell).floor().max(0.0) as u64 as u128;
                (cy.saturating_mul(ncx).saturating_add(cx), i as u32)
            })
            .collect();
        binned.par_sort_unstable();
        let mut groups: Vec<(u128, &[(u128, u32)])> = Vec::new();
        let mut s = 0;
        while s < binned.len() {
            let c = binned[s].0;
            let mut e = s;
            while e < binned.len() && binned[e].0 == c {
                e += 1;
            }
            let weight: f64 = binned[s..e]
                .iter()
                .map(|&(_, i)| self.moms[i as usize].weight)
                .sum();
            if weight >= self.cfg.min_points as f64 {
                groups.push((c, &binned[s..e]));
            }
            s = e;
        }
        let seed = self.cfg.seed ^ (round as u64).wrapping_mul(0xA076_1D64_78BD_642F);
        let props: Vec<Option<(Comp, f64)>> = groups
            .par_iter()
            .map(|&(c, g)| {
                // The low 64 bits of the key, as the key itself on any ordinary map.
                let mut rng =
                    SplitMix64::new(seed ^ (c as u64).wrapping_mul(0xE703_7ED1_A0B4_28DB));
                rng.next_u64();
                self.propose(g, &mut rng, p0)
            })
            .collect();
        let mut added = 0;
        for (comp, gain) in props.into_iter().flatten() {
            if gain > self.penalty {
                model.comps.push(comp);
                added += 1;
            }
        }
        normalise(model);
        added
    }

    /// One seeded RANSAC proposal from the unsupported points of a cell, with its gain.
    fn propose(&self, g: &[(u128, u32)], rng: &mut SplitMix64, p0: f64) -> Option<(Comp, f64)> {
        let pts: Vec<Point2> = g.iter().map(|&(_, i)| self.pts[i as usize]).collect();
        let counts: Vec<f64> = g
            .iter()
            .map(|&(_, i)| self.moms[i as usize].weight)
            .collect();
        let n = pts.len();
        let tol = 2.0 * self.cfg.sigma_m;
        // Score on at most 256 points, evenly strided.
        let stride = n.div_ceil(256).max(1);
        let mut best: Option<(f64, Line)> = None;
        for _ in 0..self.cfg.ransac_trials {
            let a = rng.below(n);
            let b = rng.below(n);
            let d = pts[b] - pts[a];
            if a == b || d.norm() < tol {
                continue;
            }
            let line = Line::through(pts[a], d.y.atan2(d.x));
            let score: f64 = pts
                .iter()
                .zip(&counts)
                .step_by(stride)
                .filter(|(p, _)| line.distance(p) <= tol)
                .map(|(_, w)| w)
                .sum();
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, line));
            }
        }
        let (_, mut line) = best?;
        let inliers = |line: &Line| {
            let mut m = Moments::default();
            for (k, p) in pts.iter().enumerate() {
                if line.distance(p) <= tol {
                    m = m.combine(&self.moms[g[k].1 as usize]);
                }
            }
            m
        };
        for _ in 0..2 {
            line = inliers(&line).fit_line()?;
        }
        let inl: Vec<(usize, &Point2)> = pts
            .iter()
            .enumerate()
            .filter(|(_, p)| line.distance(p) <= tol)
            .collect();
        let m = inl.iter().fold(Moments::default(), |m, &(k, _)| {
            m.combine(&self.moms[g[k].1 as usize])
        });
        if m.weight < self.cfg.min_points as f64 {
            return None;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, p) in &inl {
            let t = line.along(p);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if hi - lo < 2.0 * tol {
            return None;
        }
        let weight = m.weight / self.n();
        let log_q = weight.ln() - self.norm_len(lo, hi).ln() - self.log_gauss_norm();
        let inv = 1.0 / (2.0 * self.cfg.sigma_m * self.cfg.sigma_m);
        let gain: f64 = inl
            .iter()
            .map(|&(k, p)| {
                let d = line.distance(p);
                let q = (log_q - d * d * inv).exp();
                let dens = self.dens[g[k].1 as usize].max(p0);
                counts[k] * (q / dens).ln_1p()
            })
            .sum();
        Some((
            Comp {
                line,
                lo,
                hi,
                weight,
                moments: m,
            },
            gain,
        ))
    }

    /// Step 7: segments of the model, from the map's own `points` (not the groups).
    fn segments(&self, model: &Model, points: &[Point2]) -> Vec<Segment> {
        let preps = self.prep(model);
        let grid = self.grid(&preps);
        let ctx = self.ctx(model);
        // Most responsible component per point when it explains the point better than the
        // outlier component does, or u32::MAX.
        let assign: Vec<(u32, f64)> = points
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let mut total = ctx.p0;
                let mut best = (u32::MAX, 0.0);
                for &j in grid.at(p) {
                    let pr = &preps[j as usize];
                    if let Some((d2, _)) = pr.dist2(p, &ctx) {
                        let c = (pr.log_w - d2 * ctx.inv_2s2).exp();
                        total += c;
                        if c > best.1 {
                            best = (j, c);
                        }
                    }
                }
                if best.0 != u32::MAX && best.1 >= ctx.p0 {
                    (best.0, best.1 / total)
                } else {
                    (u32::MAX, 0.0)
                }
            })
            .collect();
        // Counting sort of the points by component.
        let k = preps.len();
        let mut offsets = vec![0usize; k + 1];
        for &(j, _) in &assign {
            if j != u32::MAX {
                offsets[j as usize + 1] += 1;
            }
        }
        for j in 0..k {
            offsets[j + 1] += offsets[j];
        }
        let mut fill = offsets.clone();
        let mut members = vec![0u32; offsets[k]];
        for (i, &(j, _)) in assign.iter().enumerate() {
            if j != u32::MAX {
                members[fill[j as usize]] = i as u32;
                fill[j as usize] += 1;
            }
        }
        let per_comp: Vec<Vec<Segment>> = (0..k)
            .into_par_iter()
            .map(|j| {
                let pr = &preps[j];
                let mut list: Vec<(f64, u32)> = members[offsets[j]..offsets[j + 1]]
                    .iter()
                    .map(|&i| {
                        let p = &points[i as usize];
                        (pr.dx * p.x + pr.dy * p.y, i)
                    })
                    .collect();
                list.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut out = Vec::new();
                let mut s = 0;
                while s < list.len() {
                    let mut e = s + 1;
                    while e < list.len() && list[e].0 - list[e - 1].0 <= self.cfg.split_gap_m {
                        e += 1;
                    }
                    let piece = &list[s..e];
                    if piece.len() >= self.cfg.min_points
                        && piece[piece.len() - 1].0 - piece[0].0 >= self.cfg.min_length_m
                    {
                        let mut m = Moments::default();
                        for &(_, i) in piece {
                            m.push(&points[i as usize], assign[i as usize].1);
                        }
                        let ext = piece.iter().map(|&(_, i)| &points[i as usize]);
                        if let Some(seg) = Segment::fit(m, ext, self.cfg.sigma_floor_m)
                            && seg.length() >= self.cfg.min_length_m
                        {
                            out.push(seg);
                        }
                    }
                    s = e;
                }
                out
            })
            .collect();
        per_comp.into_iter().flatten().collect()
    }
}

/// Rescales the mixing weights to sum to one.
fn normalise(model: &mut Model) {
    let total: f64 = model.outlier + model.comps.iter().map(|c| c.weight).sum::<f64>();
    if total > 0.0 {
        model.outlier /= total;
        for c in &mut model.comps {
            c.weight /= total;
        }
    }
    model.outlier = model.outlier.max(MIN_OUTLIER_WEIGHT);
}

impl EmConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        let pos = [
            ("sigma_m", self.sigma_m),
            ("cutoff_sigmas", self.cutoff_sigmas),
            ("seed_cell_m", self.seed_cell_m),
            ("grid_cell_m", self.grid_cell_m),
            ("split_gap_m", self.split_gap_m),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!(
                    "extract.em.{name} must be a positive number, got {v}"
                )));
            }
        }
        if self.group_cell_sigmas > 1.0 {
            return Err(Error::Config(format!(
                "extract.em.group_cell_sigmas must be at most 1 (a group's points are taken \
                 at its centroid), got {}",
                self.group_cell_sigmas
            )));
        }
        for (name, v) in [
            ("line_margin_m", self.line_margin_m),
            ("penalty_scale", self.penalty_scale),
            ("tolerance", self.tolerance),
            ("min_length_m", self.min_length_m),
            ("sigma_floor_m", self.sigma_floor_m),
            ("group_cell_sigmas", self.group_cell_sigmas),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "extract.em.{name} must be a non-negative number, got {v}"
                )));
            }
        }
        if self.min_points < 2 {
            return Err(Error::Config(format!(
                "extract.em.min_points must be at least 2, got {}",
                self.min_points
            )));
        }
        for (name, v, max) in [
            ("max_iterations", self.max_iterations, 100_000),
            ("max_rounds", self.max_rounds, 10_000),
            ("patience_rounds", self.patience_rounds, 10_000),
            ("ransac_trials", self.ransac_trials, 100_000),
        ] {
            if !(1..=max).contains(&v) {
                return Err(Error::Config(format!(
                    "extract.em.{name} must be from 1 to {max}, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// Step 1: the initial model.
    fn initial(
        &self,
        map: &PointMap,
        incremental: &IncrementalConfig,
        merge: &MergeConfig,
        stats: &mut MethodStats,
    ) -> Result<Model> {
        let use_incremental = match self.init {
            EmInit::Auto => map.has_scans(),
            EmInit::Incremental => true,
            EmInit::Seeded => false,
        };
        let n = map.points.len() as f64;
        let mut model = Model {
            comps: Vec::new(),
            outlier: 1.0,
        };
        if use_incremental {
            let mut inc_stats = MethodStats::new();
            let mut raw = incremental.extract(map, &mut inc_stats)?;
            crate::merge::observe(&mut raw, map, merge);
            let (segs, _) = merge_and_extend(raw, merge);
            stats.insert("init".into(), "incremental".into());
            stats.insert("init_lines".into(), segs.len().into());
            model.outlier = 0.05;
            model.comps = segs
                .into_iter()
                .map(|s| {
                    let (lo, hi) = s.interval();
                    Comp {
                        line: s.line,
                        lo,
                        hi,
                        weight: (s.moments.weight / n).max(1e-9),
                        moments: s.moments,
                    }
                })
                .collect();
            normalise(&mut model);
        } else {
            stats.insert("init".into(), "seeded".into());
            stats.insert("init_lines".into(), 0.into());
        }
        Ok(model)
    }
}

/// EM whose initial map (`init = auto` with scans, or `incremental`) is built with the
/// run's own incremental and merge settings. [`EmConfig`] on its own uses their defaults.
pub struct EmExtractor<'a> {
    /// The EM parameters.
    pub em: &'a EmConfig,
    /// The incremental method's parameters, for the initial map.
    pub incremental: &'a IncrementalConfig,
    /// The merge parameters, for the initial map.
    pub merge: &'a MergeConfig,
}

impl LineExtractor for EmExtractor<'_> {
    fn name(&self) -> &'static str {
        "em"
    }

    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>> {
        self.em
            .extract_from(map, self.incremental, self.merge, stats)
    }
}

impl LineExtractor for EmConfig {
    fn name(&self) -> &'static str {
        "em"
    }

    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>> {
        self.extract_from(
            map,
            &IncrementalConfig::default(),
            &MergeConfig::default(),
            stats,
        )
    }
}

impl EmConfig {
    /// Runs EM with the initial map built by `incremental` and `merge`.
    pub fn extract_from(
        &self,
        map: &PointMap,
        incremental: &IncrementalConfig,
        merge: &MergeConfig,
        stats: &mut MethodStats,
    ) -> Result<Vec<Segment>> {
        self.validate()?;
        let Some((lo, hi)) = map.bounds() else {
            return Ok(Vec::new());
        };
        if map.points.len() >= u32::MAX as usize {
            return Err(Error::Limit {
                what: "EM points",
                got: map.points.len() as u64,
                limit: u32::MAX as u64 - 1,
                setting: "(none: subsample the input)",
            });
        }
        let t_all = Instant::now();
        let mut model = self.initial(map, incremental, merge, stats)?;
        let n = map.points.len() as f64;
        let area = outlier_area(lo, hi);
        let groups = Groups::new(
            &map.points,
            &vec![None; map.points.len()],
            (lo, hi),
            self.group_cell_sigmas * self.sigma_m,
            std::f64::consts::PI,
            "extract.em.group_cell_sigmas",
        )?;
        let moms: Vec<Moments> = (0..groups.len())
            .into_par_iter()
            .map(|g| Moments::of_points(groups.members(g).iter().map(|&i| &map.points[i as usize])))
            .collect();
        let mut run = Run {
            cfg: self,
            pts: &groups.points,
            moms: &moms,
            n_points: n,
            lo,
            hi,
            log_u: -area.ln(),
            penalty: self.penalty_scale * 2.5 * n.max(2.0).ln(),
            dens: vec![0.0; groups.len()],
        };
        let init_secs = t_all.elapsed().as_secs_f64();

        let mut rounds: Vec<RoundStats> = Vec::new();
        let mut best: Option<(f64, Model)> = None;
        let mut since_best = 0;
        crate::progress::start("EM rounds", Some(self.max_rounds.max(1) as u64));
        for round in 0..self.max_rounds.max(1) {
            let t = Instant::now();
            let lines_in = model.comps.len();
            // Step 2.
            let (iterations, dropped) = run.converge(&mut model);
            // Step 3.
            let e = run.e_step(&model, true);
            let penalized = e.ll - run.penalty * model.comps.len() as f64;
            // A new best counts as progress only when it gains 2e-4 of the score.
            let progress = best
                .as_ref()
                .is_none_or(|(b, _)| penalized > *b + 2e-4 * b.abs());
            if best.as_ref().is_none_or(|(b, _)| penalized > *b) {
                best = Some((penalized, model.clone()));
            }
            if progress {
                since_best = 0;
            } else {
                since_best += 1;
            }
            // Step 4.
            let merged = run.merge_duplicates(&mut model);
            let e = if merged > 0 {
                run.e_step(&model, true)
            } else {
                e
            };
            let (removed, split) = run.prune_and_split(&mut model, &e);
            // Step 5, on the densities of the model as it is now: an E-step after any
            // merge, removal or split, so the points those left unsupported are seen.
            if merged + removed + split > 0 {
                run.e_step(&model, false);
            }
            let added = run.add_lines(&mut model, round);
            rounds.push(RoundStats {
                round,
                lines_in,
                iterations,
                log_likelihood: e.ll,
                penalized,
                merged,
                removed,
                split,
                dropped,
                added,
                lines_out: model.comps.len(),
                secs: t.elapsed().as_secs_f64(),
            });
            crate::progress::advance(1);
            // Step 6.
            if merged + removed + split + added == 0 || since_best >= self.patience_rounds {
                break;
            }
        }
        let (best_score, best_model) = best.expect("at least one round ran");
        let best_round = rounds
            .iter()
            .position(|r| r.penalized == best_score)
            .unwrap_or(0);
        // Step 7.
        let t = Instant::now();
        let segments = run.segments(&best_model, &map.points);
        stats.insert("variant".into(), serde_json::json!(self.distance));
        stats.insert("init_secs".into(), init_secs.into());
        stats.insert("penalty_per_line".into(), run.penalty.into());
        stats.insert("best_round".into(), best_round.into());
        stats.insert("lines".into(), best_model.comps.len().into());
        stats.insert("outlier_weight".into(), best_model.outlier.into());
        stats.insert(
            "iterations".into(),
            rounds.iter().map(|r| r.iterations).sum::<usize>().into(),
        );
        stats.insert("segments_secs".into(), t.elapsed().as_secs_f64().into());
        stats.insert("point_groups".into(), run.pts.len().into());
        stats.insert("rounds".into(), serde_json::json!(rounds));
        Ok(segments)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(
        a: (f64, f64),
        b: (f64, f64),
        n: usize,
        noise: f64,
        rng: &mut SplitMix64,
    ) -> Vec<Point2> {
        let pa = Point2::new(a.0, a.1);
        let pb = Point2::new(b.0, b.1);
        let d = (pb - pa).normalize();
        let nrm = crate::geom::Vector2::new(-d.y, d.x);
        (0..n)
            .map(|i| {
                let u = rng.next_f64();
                let v = rng.next_f64();
                let f = i as f64 / (n - 1) as f64;
                pa + (pb - pa) * f + nrm * ((u + v - 1.0) * noise * 2.45)
            })
            .collect()
    }

    #[test]
    fn single_wall_is_one_segment() {
        let mut rng = SplitMix64::new(3);
        let pts = wall((0.0, 0.0), (5.0, 0.5), 2000, 0.01, &mut rng);
        let map = PointMap {
            points: pts,
            scans: Vec::new(),
        };
        let mut st = MethodStats::new();
        let segs = EmConfig::default().extract(&map, &mut st).unwrap();
        assert_eq!(segs.len(), 1, "{segs:?} {st:?}");
        assert!((segs[0].length() - 5.0f64.hypot(0.5)).abs() < 0.05);
    }

    /// A plain point file of one long straight wall is one segment. Its bounding box is
    /// a sliver; with the outlier area floored as a whole (1 m²) instead of per side,
    /// the uniform density beat every line longer than about 13 m and EM kept nothing.
    #[test]
    fn long_lone_wall_is_one_segment() {
        let mut rng = SplitMix64::new(4);
        let map = PointMap {
            points: wall((0.0, 0.0), (60.0, 0.0), 6000, 0.005, &mut rng),
            scans: Vec::new(),
        };
        let mut st = MethodStats::new();
        let segs = EmConfig::default().extract(&map, &mut st).unwrap();
        assert_eq!(segs.len(), 1, "{segs:?} {st:?}");
        assert!((segs[0].length() - 60.0).abs() < 0.1, "{segs:?}");
    }

    /// Point groups change the EM steps' points, not the result's: two crossing walls
    /// sampled densely (most 1.5 cm squares hold several points) give the same segments
    /// with and without groups, each with the support of its own points.
    #[test]
    fn groups_give_the_segments_of_the_points() {
        let mut rng = SplitMix64::new(5);
        let mut pts = wall((0.0, 0.0), (4.0, 0.0), 3000, 0.01, &mut rng);
        pts.extend(wall((2.0, 0.5), (2.0, 3.5), 2500, 0.01, &mut rng));
        let map = PointMap {
            points: pts,
            scans: Vec::new(),
        };
        let run = |g: f64| {
            let cfg = EmConfig {
                group_cell_sigmas: g,
                ..EmConfig::default()
            };
            let mut st = MethodStats::new();
            let mut segs = cfg.extract(&map, &mut st).unwrap();
            segs.sort_by_key(|s| std::cmp::Reverse(s.support));
            segs
        };
        let (grouped, alone) = (run(0.5), run(0.0));
        assert_eq!(grouped.len(), 2, "{grouped:?}");
        assert_eq!(alone.len(), 2, "{alone:?}");
        for (g, a) in grouped.iter().zip(&alone) {
            assert!(g.support.abs_diff(a.support) <= 30, "{g:?} {a:?}");
            assert!((g.line.r_m - a.line.r_m).abs() < 2e-3, "{g:?} {a:?}");
            assert!(line_angle_between(g.line.alpha_rad, a.line.alpha_rad) < 2e-3);
            assert!((g.length() - a.length()).abs() < 0.05, "{g:?} {a:?}");
        }
    }

    /// Issue 10: the M-step is what moves a line onto its points. A component started
    /// 4 cm off a wall and 1 degree askew ends within 3 mm and 0.1 degree of it after EM
    /// converges; with the M-step made a no-op it would stay where it started.
    #[test]
    fn m_step_pulls_a_line_onto_its_wall() {
        let mut rng = SplitMix64::new(5);
        let pts = wall((0.0, 0.0), (6.0, 0.0), 3000, 0.01, &mut rng);
        let cfg = EmConfig::default();
        let start = Line::through(Point2::new(0.0, 0.04), 1f64.to_radians());
        let (lo, hi) = (Point2::new(-0.1, -0.5), Point2::new(6.1, 0.5));
        let (ta, tb) = (
            start.along(&Point2::new(0.0, 0.04)),
            start.along(&Point2::new(6.0, 0.14)),
        );
        let mut model = Model {
            comps: vec![Comp {
                line: start,
                lo: ta.min(tb),
                hi: ta.max(tb),
                weight: 0.9,
                moments: Moments::default(),
            }],
            outlier: 0.1,
        };
        let moms: Vec<Moments> = pts.iter().map(|p| Moments::of_point(p, 1.0)).collect();
        let mut run = Run {
            cfg: &cfg,
            pts: &pts,
            moms: &moms,
            n_points: pts.len() as f64,
            lo,
            hi,
            log_u: -outlier_area(lo, hi).ln(),
            penalty: 2.5 * (pts.len() as f64).ln(),
            dens: vec![0.0; pts.len()],
        };
        let (iterations, dropped) = run.converge(&mut model);
        assert!(
            dropped == 0 && model.comps.len() == 1,
            "{iterations} iterations, {dropped} dropped: {:?}",
            model
                .comps
                .iter()
                .map(|c| (c.line, c.lo, c.hi, c.weight))
                .collect::<Vec<_>>()
        );
        let line = model.comps[0].line;
        let truth = Line::through(Point2::origin(), 0.0);
        let angle = crate::geom::line_angle_between(line.alpha_rad, truth.alpha_rad);
        let offset = truth.distance(&line.point_at(line.along(&Point2::new(3.0, 0.0))));
        assert!(
            angle < 0.1f64.to_radians(),
            "angle {} deg",
            angle.to_degrees()
        );
        assert!(offset < 0.003, "offset {offset} m");
    }

    #[test]
    fn grid_finds_a_diagonal_line() {
        let c = Comp {
            line: Line::through(Point2::new(0.0, 0.0), 0.7),
            lo: 0.0,
            hi: 10.0,
            weight: 1.0,
            moments: Moments::default(),
        };
        let n = c.line.normal();
        let d = c.line.direction();
        let pr = Prep {
            nx: n.x,
            ny: n.y,
            r: c.line.r_m,
            dx: d.x,
            dy: d.y,
            lo: 0.0,
            hi: 10.0,
            log_w: 0.0,
        };
        let g = Grid::build(
            &[pr],
            Point2::new(-1.0, -1.0),
            Point2::new(10.0, 10.0),
            0.7,
            0.1,
            0.1,
        );
        for i in 0..100 {
            let p = c.line.point_at(i as f64 * 0.1) + n * 0.09;
            assert_eq!(g.at(&p), &[0], "{p:?}");
        }
        assert!(g.at(&Point2::new(9.0, 0.0)).is_empty());
    }
}

//! The Hough accumulator over `(α, r)`: `α ∈ [0, π)` in rows, signed `r` in columns,
//! relative to the centre of the points' bounding box (which keeps `|r|` at most half
//! the diagonal).
//!
//! Each point votes, in each angle row of its window, into the `2k + 1` r-bins centred
//! on its own `r = x cos α + y sin α`: the accumulator holds box-filtered counts, so a
//! wall whose noise spreads its points over a few centimetres still peaks in one cell.
//! The window of a point is recomputed from the point whenever it is needed, so removing
//! a point's votes subtracts exactly what it added, at the cost of its votes alone.
//!
//! Voting runs in parallel over blocks of angle rows; every block sees all points (bucketed
//! by their window's centre row) and adds integers, so the counts do not depend on the
//! number of threads.

use rayon::prelude::*;

use crate::geom::{Line, Point2};

/// The angle rows a point votes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Window {
    /// Rows `c - w ..= c + w` (mod the row count) around the normal's row `c`.
    Around(u16),
    /// Every row.
    All,
    /// No row: the point takes part in segments but casts no vote.
    None,
}

/// The cells one [`Accumulator::zero_around_saved`] overwrote.
pub(crate) struct Saved {
    first: usize,
    counts: Vec<u32>,
}

/// The accumulator and its geometry.
pub(crate) struct Accumulator {
    /// Counts, row-major: `cells[a * n_r + b]`.
    pub cells: Vec<u32>,
    /// Angle rows.
    pub n_a: usize,
    /// r columns.
    pub n_r: usize,
    /// Row half-width of an `Around` window.
    pub w: usize,
    /// r half-width of a vote, bins.
    pub k: usize,
    /// r bin size, metres.
    pub dr: f64,
    /// Largest `|r|` covered, metres.
    pub r_max: f64,
    /// Centre of the points' bounding box, world frame.
    pub centre: Point2,
    cos: Vec<f64>,
    sin: Vec<f64>,
    /// Per row, the largest count and the lowest r-bin holding it; valid unless dirty.
    row_max: Vec<(u32, u32)>,
    /// Rows whose counts changed since their maximum was computed.
    row_dirty: Vec<bool>,
    /// Per block of [`BLOCK`] r-bins of a row (`a * n_blocks + j`), the largest count.
    block_max: Vec<u32>,
    /// Blocks changed since their maximum was computed (listed once each).
    dirty_blocks: Vec<u32>,
    block_dirty: Vec<bool>,
    n_blocks: usize,
}

/// r-bins per block of the two-level maxima.
const BLOCK: usize = 64;

impl Accumulator {
    /// An empty accumulator. `dr`, `da` the bin sizes (metres, radians), `k` the r
    /// half-width of a vote in bins, `w` the row half-width of a windowed vote.
    pub fn new(centre: Point2, radius: f64, dr: f64, n_a: usize, k: usize, w: usize) -> Self {
        let r_max = radius + (k as f64 + 1.0) * dr;
        let n_r = (2.0 * r_max / dr).ceil() as usize + 1;
        let da = std::f64::consts::PI / n_a as f64;
        let (cos, sin) = (0..n_a)
            .map(|a| {
                let t = (a as f64 + 0.5) * da;
                (t.cos(), t.sin())
            })
            .unzip();
        Accumulator {
            cells: vec![0; n_a * n_r],
            n_a,
            n_r,
            w: w.min(n_a.saturating_sub(1) / 2),
            k,
            dr,
            r_max,
            centre,
            cos,
            sin,
            row_max: vec![(0, 0); n_a],
            row_dirty: vec![true; n_a],
            block_max: Vec::new(),
            dirty_blocks: Vec::new(),
            block_dirty: Vec::new(),
            n_blocks: n_r.div_ceil(BLOCK),
        }
    }

    /// Recomputes every maximum from scratch (after voting).
    fn init_maxima(&mut self) {
        let nb = self.n_blocks;
        self.block_max = vec![0; self.n_a * nb];
        self.block_dirty = vec![false; self.n_a * nb];
        self.dirty_blocks.clear();
        for a in 0..self.n_a {
            let row = &self.cells[a * self.n_r..(a + 1) * self.n_r];
            for (j, chunk) in row.chunks(BLOCK).enumerate() {
                self.block_max[a * nb + j] = chunk.iter().copied().max().unwrap_or(0);
            }
            self.row_dirty[a] = true;
        }
    }

    /// Marks r-bins `lo..hi` of row `a` changed.
    #[inline]
    fn touch(&mut self, a: usize, lo: usize, hi: usize) {
        // Before the first `max` nothing is cached yet.
        if lo >= hi || self.block_max.is_empty() {
            return;
        }
        let nb = self.n_blocks;
        for j in lo / BLOCK..=(hi - 1) / BLOCK {
            let id = a * nb + j;
            if !self.block_dirty[id] {
                self.block_dirty[id] = true;
                self.dirty_blocks.push(id as u32);
            }
        }
    }

    /// Cells the accumulator would need, for the memory limit, before allocating.
    pub fn cells_needed(radius: f64, dr: f64, n_a: usize, k: usize) -> u64 {
        // In floating point, so a far-flung point gives a huge count rather than a
        // wrapped one; not finite or beyond u64 saturates.
        let r_max = radius + (k as f64 + 1.0) * dr;
        let cells = ((2.0 * r_max / dr).ceil() + 1.0) * n_a as f64;
        if cells.is_finite() && cells < u64::MAX as f64 {
            cells as u64
        } else {
            u64::MAX
        }
    }

    /// The row holding normal angle `alpha_rad` (any value; taken modulo π).
    pub fn row_of(&self, alpha_rad: f64) -> u16 {
        let a = crate::geom::mod_pi(alpha_rad);
        let da = std::f64::consts::PI / self.n_a as f64;
        ((a / da).floor() as usize).min(self.n_a - 1) as u16
    }

    /// The r-bin range `lo..hi` point `q` (centred) votes in, in row `a`.
    #[inline]
    fn bins(&self, a: usize, q: &Point2) -> (usize, usize) {
        let r = q.x * self.cos[a] + q.y * self.sin[a];
        // |r| <= r_max - (k + 1) dr for every point, so the quotient is positive and the
        // cast truncates like floor.
        let b = ((r + self.r_max) / self.dr) as isize;
        let lo = (b - self.k as isize).max(0) as usize;
        let hi = ((b + self.k as isize + 1).max(0) as usize).min(self.n_r);
        (lo, hi)
    }

    /// Casts every point's votes. `points` in the world frame; `windows[i]` is point
    /// `i`'s window and `weights[i]` what each of its votes adds (the points it stands
    /// for). Returns the sum of what was added.
    pub fn vote_all(&mut self, points: &[Point2], weights: &[u32], windows: &[Window]) -> u64 {
        // Bucket the windowed points by centre row (stable counting sort); `All` points
        // go to every block.
        let mut start = vec![0u32; self.n_a + 1];
        for win in windows {
            if let Window::Around(c) = win {
                start[*c as usize + 1] += 1;
            }
        }
        for a in 0..self.n_a {
            start[a + 1] += start[a];
        }
        let mut fill = start.clone();
        let mut bucketed = vec![0u32; start[self.n_a] as usize];
        let mut all = Vec::new();
        for (i, win) in windows.iter().enumerate() {
            match win {
                Window::Around(c) => {
                    let slot = &mut fill[*c as usize];
                    bucketed[*slot as usize] = i as u32;
                    *slot += 1;
                }
                Window::All => all.push(i as u32),
                Window::None => {}
            }
        }
        let centred: Vec<Point2> = points
            .iter()
            .map(|p| Point2::from(p - self.centre))
            .collect();
        const BLOCK: usize = 8;
        let n_r = self.n_r;
        let mut cells = std::mem::take(&mut self.cells);
        let this = &*self;
        let votes: u64 = cells
            .par_chunks_mut(BLOCK * n_r)
            .enumerate()
            .map(|(blk, chunk)| {
                let a0 = blk * BLOCK;
                let a1 = (a0 + BLOCK).min(this.n_a);
                let mut votes = 0u64;
                let mut vote_row = |a: usize, q: &Point2, weight: u32| {
                    let (lo, hi) = this.bins(a, q);
                    let row = &mut chunk[(a - a0) * n_r..(a - a0 + 1) * n_r];
                    for c in &mut row[lo..hi] {
                        *c += weight;
                    }
                    votes += (hi - lo) as u64 * u64::from(weight);
                };
                // Windowed points whose centre row lies within w of the block.
                let n = this.n_a as isize;
                let w = this.w as isize;
                let span = (a1 - a0) as isize + 2 * w;
                let centre_rows: Vec<usize> = if span >= n {
                    (0..this.n_a).collect()
                } else {
                    (a0 as isize - w..a1 as isize + w)
                        .map(|c| c.rem_euclid(n) as usize)
                        .collect()
                };
                for c in centre_rows {
                    // The rows of window c (taken mod n) that fall in this block: the
                    // window and its copies shifted by ±n, each clipped to [a0, a1).
                    let mut ranges = [(0usize, 0usize); 3];
                    for (slot, shift) in [-n, 0, n].into_iter().enumerate() {
                        let lo = (c as isize - w + shift).max(a0 as isize);
                        let hi = (c as isize + w + 1 + shift).min(a1 as isize);
                        if lo < hi {
                            ranges[slot] = (lo as usize, hi as usize);
                        }
                    }
                    for &i in &bucketed[start[c] as usize..start[c + 1] as usize] {
                        let (q, weight) = (&centred[i as usize], weights[i as usize]);
                        for &(lo, hi) in &ranges {
                            for a in lo..hi {
                                vote_row(a, q, weight);
                            }
                        }
                    }
                }
                for &i in &all {
                    let (q, weight) = (&centred[i as usize], weights[i as usize]);
                    for a in a0..a1 {
                        vote_row(a, q, weight);
                    }
                }
                votes
            })
            .sum();
        self.cells = cells;
        votes
    }

    /// Removes the votes of world point `p` with window `win` and weight `weight`. Cells
    /// already zeroed (rejected peaks) stay at zero.
    pub fn unvote(&mut self, p: &Point2, win: Window, weight: u32) {
        let q = Point2::from(p - self.centre);
        let n_r = self.n_r;
        let (n, w) = (self.n_a as isize, self.w as isize);
        let (first, count) = match win {
            Window::None => return,
            Window::All => (0, n),
            Window::Around(c) => (c as isize - w, 2 * w + 1),
        };
        for d in 0..count {
            // first + d lies in (-n, 2n): wrap without a division.
            let mut a = first + d;
            if a < 0 {
                a += n;
            } else if a >= n {
                a -= n;
            }
            let a = a as usize;
            let (lo, hi) = self.bins(a, &q);
            for c in &mut self.cells[a * n_r + lo..a * n_r + hi] {
                *c = c.saturating_sub(weight);
            }
            self.touch(a, lo, hi);
        }
    }

    /// Sets the cells within `k` r-bins of `cell` in its row to zero when they hold at
    /// most `count` votes (a rejected peak and its r-neighbours, whose bands hold nearly
    /// the same points).
    pub fn zero_around(&mut self, cell: usize, k: usize, count: u32) {
        let (a, b) = (cell / self.n_r, cell % self.n_r);
        let lo = b.saturating_sub(k);
        let hi = (b + k + 1).min(self.n_r);
        for c in &mut self.cells[a * self.n_r + lo..a * self.n_r + hi] {
            if *c <= count {
                *c = 0;
            }
        }
        self.touch(a, lo, hi);
    }

    /// [`Accumulator::zero_around`], returning what it overwrote for [`Accumulator::restore`]
    /// (a tentative rejection, to look ahead at the peaks that would follow).
    pub fn zero_around_saved(&mut self, cell: usize, k: usize, count: u32) -> Saved {
        let (a, b) = (cell / self.n_r, cell % self.n_r);
        let lo = a * self.n_r + b.saturating_sub(k);
        let hi = a * self.n_r + (b + k + 1).min(self.n_r);
        let saved = Saved {
            first: lo,
            counts: self.cells[lo..hi].to_vec(),
        };
        self.zero_around(cell, k, count);
        saved
    }

    /// Puts back the cells a [`Accumulator::zero_around_saved`] overwrote; undoing several,
    /// the last one first restores the accumulator exactly.
    pub fn restore(&mut self, saved: Saved) {
        let (a, lo) = (saved.first / self.n_r, saved.first % self.n_r);
        let hi = lo + saved.counts.len();
        self.cells[saved.first..saved.first + saved.counts.len()].copy_from_slice(&saved.counts);
        self.touch(a, lo, hi);
    }

    /// Sets cell `cell` to zero (a rejected peak).
    pub fn zero(&mut self, cell: usize) {
        self.cells[cell] = 0;
        let (a, b) = (cell / self.n_r, cell % self.n_r);
        self.touch(a, b, b + 1);
    }

    /// The accumulator maximum `(count, cell)`, ties to the lowest cell index, or `None`
    /// when it is below `min`. Only rows changed since the last call are rescanned, so
    /// a call costs the rows one segment's removal touched, not the whole accumulator.
    pub fn max(&mut self, min: u32) -> Option<(u32, usize)> {
        let (n_r, nb) = (self.n_r, self.n_blocks);
        if self.block_max.is_empty() {
            self.init_maxima();
        }
        for id in std::mem::take(&mut self.dirty_blocks) {
            let id = id as usize;
            let (a, j) = (id / nb, id % nb);
            let lo = a * n_r + j * BLOCK;
            let hi = a * n_r + ((j + 1) * BLOCK).min(n_r);
            self.block_max[id] = self.cells[lo..hi].iter().copied().max().unwrap_or(0);
            self.block_dirty[id] = false;
            self.row_dirty[a] = true;
        }
        for a in 0..self.n_a {
            if self.row_dirty[a] {
                let blocks = &self.block_max[a * nb..(a + 1) * nb];
                let mut best = (0u32, 0u32);
                // The first block holding the row's maximum, then its first bin.
                let (mut bj, mut bc) = (0usize, 0u32);
                for (j, &c) in blocks.iter().enumerate() {
                    if c > bc {
                        (bj, bc) = (j, c);
                    }
                }
                if bc > 0 {
                    let lo = bj * BLOCK;
                    let row = &self.cells[a * n_r..(a + 1) * n_r];
                    let hi = (lo + BLOCK).min(n_r);
                    if let Some(off) = row[lo..hi].iter().position(|&c| c == bc) {
                        best = (bc, (lo + off) as u32);
                    }
                }
                self.row_max[a] = best;
                self.row_dirty[a] = false;
            }
        }
        let mut best: Option<(u32, usize)> = None;
        for (a, &(c, b)) in self.row_max.iter().enumerate() {
            if c >= min && best.is_none_or(|(bc, _)| c > bc) {
                best = Some((c, a * n_r + b as usize));
            }
        }
        best
    }

    /// The line of cell `cell`, world frame.
    pub fn line_of(&self, cell: usize) -> Line {
        let a = cell / self.n_r;
        let b = cell % self.n_r;
        let r = (b as f64 + 0.5) * self.dr - self.r_max;
        let theta = (a as f64 + 0.5) * std::f64::consts::PI / self.n_a as f64;
        let (c, s) = (self.cos[a], self.sin[a]);
        Line::new(r + self.centre.x * c + self.centre.y * s, theta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acc_for(points: &[Point2], w: usize) -> Accumulator {
        Accumulator::new(Point2::new(0.0, 0.0), 10.0, 0.01, 360, 2, w)
            .tap_vote(points, &vec![Window::All; points.len()])
    }

    impl Accumulator {
        fn tap_vote(mut self, points: &[Point2], windows: &[Window]) -> Self {
            self.vote_all(points, &vec![1; points.len()], windows);
            self
        }
    }

    #[test]
    fn peak_of_a_line_is_its_cell() {
        // y = 2: α = 90°, r = 2.
        let pts: Vec<Point2> = (0..100)
            .map(|i| Point2::new(-2.0 + i as f64 * 0.04, 2.0))
            .collect();
        let mut acc = acc_for(&pts, 0);
        let (count, cell) = acc.max(1).unwrap();
        assert_eq!(count, 100);
        let line = acc.line_of(cell);
        assert!((line.r_m - 2.0).abs() <= 0.02, "{line:?}");
        assert!(
            (line.alpha_rad - std::f64::consts::FRAC_PI_2).abs() <= 0.01,
            "{line:?}"
        );
    }

    #[test]
    fn unvote_restores_zero_and_windows_agree() {
        let pts: Vec<Point2> = (0..50)
            .map(|i| Point2::new(1.0 + i as f64 * 0.03, -3.0 + i as f64 * 0.01))
            .collect();
        let mut acc = Accumulator::new(Point2::new(0.5, -2.0), 8.0, 0.01, 360, 2, 6);
        let windows: Vec<Window> = (0..pts.len())
            .map(|i| match i % 3 {
                0 => Window::All,
                1 => Window::Around((i * 7 % 360) as u16),
                _ => Window::Around(358),
            })
            .collect();
        let weights: Vec<u32> = (0..pts.len() as u32).map(|i| 1 + i % 4).collect();
        let votes = acc.vote_all(&pts, &weights, &windows);
        assert_eq!(votes, acc.cells.iter().map(|&c| c as u64).sum::<u64>());
        for ((p, w), &weight) in pts.iter().zip(&windows).zip(&weights) {
            acc.unvote(p, *w, weight);
        }
        assert!(acc.cells.iter().all(|&c| c == 0));
    }

    #[test]
    fn restoring_tentative_rejections_gives_the_same_maxima() {
        let pts: Vec<Point2> = (0..200)
            .map(|i| Point2::new((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.37))
            .collect();
        let mut acc = acc_for(&pts, 0);
        let before = acc.cells.clone();
        let first = acc.max(1).unwrap();
        let mut chain = vec![first];
        let mut undo = vec![acc.zero_around_saved(first.1, 2, first.0)];
        for _ in 0..5 {
            let next = acc.max(1).unwrap();
            assert!(next.0 <= chain.last().unwrap().0);
            chain.push(next);
            undo.push(acc.zero_around_saved(next.1, 2, next.0));
        }
        for saved in undo.into_iter().rev() {
            acc.restore(saved);
        }
        assert_eq!(acc.cells, before);
        // The cached maxima follow: the same chain again.
        for &(count, cell) in &chain {
            assert_eq!(acc.max(1), Some((count, cell)));
            acc.zero_around(cell, 2, count);
        }
    }

    #[test]
    fn row_maxima_track_falling_counts() {
        let mut acc = Accumulator::new(Point2::new(0.0, 0.0), 0.05, 0.01, 4, 0, 0);
        let n_r = acc.n_r;
        acc.cells.fill(0);
        acc.cells[2] = 5;
        acc.cells[n_r + 1] = 9;
        acc.cells[3 * n_r + 4] = 9;
        acc.cells[2 * n_r] = 7;
        assert_eq!(acc.max(4), Some((9, n_r + 1)));
        acc.zero(n_r + 1);
        assert_eq!(acc.max(4), Some((9, 3 * n_r + 4)));
        acc.zero(3 * n_r + 4);
        assert_eq!(acc.max(4), Some((7, 2 * n_r)));
        acc.zero(2 * n_r);
        assert_eq!(acc.max(4), Some((5, 2)));
        assert_eq!(acc.max(6), None);
        acc.zero(2);
        assert_eq!(acc.max(1), None);
    }
}

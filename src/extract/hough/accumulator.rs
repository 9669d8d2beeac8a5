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
//!
//! *Storage follows the votes.* Each row is cut into blocks of [`BLOCK`] r-bins, and a
//! block's counts are allocated when a vote first falls in it; a block no vote reached
//! reads as zero. A row's directory costs 4 bytes a block (1/64 of the dense row), so the
//! memory is the cells the points vote into (each point's few rows and 3 bins, rounded up
//! to whole blocks) rather than the whole `(α, r)` range of the map's bounding box. Why:
//! with the normal window a row holds votes only where walls of its orientation lie, and
//! on the Freiburg campus (a 300 m box, 42,706 r-bins a row) the dense accumulator was
//! 61.5 MB of mostly zeros. The counts, the maxima and their tie-breaking (lowest cell
//! index) are those of the dense array, cell for cell (unit test
//! `sparse_counts_and_peaks_are_the_dense_ones`).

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

/// Marks a block of a [`Row`] that holds no counts (all zero).
const ABSENT: u32 = u32::MAX;

/// One angle row's counts, block by block.
#[derive(Default)]
struct Row {
    /// Per block of [`BLOCK`] r-bins, its index in `blocks`, or [`ABSENT`].
    slot: Vec<u32>,
    /// The allocated blocks' counts, `BLOCK` each, in the order they were first voted in.
    blocks: Vec<u32>,
}

impl Row {
    fn new(n_blocks: usize) -> Row {
        Row {
            slot: vec![ABSENT; n_blocks],
            blocks: Vec::new(),
        }
    }

    /// The counts of block `j`, `None` when no vote reached it.
    #[inline]
    fn block(&self, j: usize) -> Option<&[u32]> {
        match self.slot[j] {
            ABSENT => None,
            s => Some(&self.blocks[s as usize * BLOCK..(s as usize + 1) * BLOCK]),
        }
    }

    /// The counts of block `j`, allocated (zero) when absent.
    #[inline]
    fn block_or_new(&mut self, j: usize) -> &mut [u32] {
        if self.slot[j] == ABSENT {
            self.slot[j] = (self.blocks.len() / BLOCK) as u32;
            self.blocks.resize(self.blocks.len() + BLOCK, 0);
        }
        let s = self.slot[j] as usize;
        &mut self.blocks[s * BLOCK..(s + 1) * BLOCK]
    }

    /// The count of r-bin `b`.
    #[inline]
    fn get(&self, b: usize) -> u32 {
        self.block(b / BLOCK).map_or(0, |blk| blk[b % BLOCK])
    }

    /// Applies `f` to the counts of r-bins `lo..hi` held in allocated blocks (the
    /// others are zero); with `alloc`, absent blocks are allocated first.
    #[inline]
    fn update(&mut self, lo: usize, hi: usize, alloc: bool, mut f: impl FnMut(&mut u32)) {
        let mut b = lo;
        while b < hi {
            let j = b / BLOCK;
            let end = ((j + 1) * BLOCK).min(hi);
            let blk = if alloc {
                Some(self.block_or_new(j))
            } else {
                match self.slot[j] {
                    ABSENT => None,
                    s => Some(&mut self.blocks[s as usize * BLOCK..(s as usize + 1) * BLOCK]),
                }
            };
            if let Some(blk) = blk {
                blk[b - j * BLOCK..end - j * BLOCK]
                    .iter_mut()
                    .for_each(&mut f);
            }
            b = end;
        }
    }
}

/// The accumulator and its geometry.
pub(crate) struct Accumulator {
    /// Counts, row by row; cell `a * n_r + b` is r-bin `b` of row `a`.
    rows: Vec<Row>,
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
            rows: (0..n_a).map(|_| Row::new(n_r.div_ceil(BLOCK))).collect(),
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

    /// The count of cell `cell` (`a * n_r + b`).
    pub fn get(&self, cell: usize) -> u32 {
        self.rows[cell / self.n_r].get(cell % self.n_r)
    }

    /// Cells allocated: the blocks votes reached, [`BLOCK`] cells each.
    pub fn allocated_cells(&self) -> usize {
        self.rows.iter().map(|r| r.blocks.len()).sum()
    }

    /// Recomputes every maximum from scratch (after voting).
    fn init_maxima(&mut self) {
        let nb = self.n_blocks;
        self.block_max = vec![0; self.n_a * nb];
        self.block_dirty = vec![false; self.n_a * nb];
        self.dirty_blocks.clear();
        for (a, row) in self.rows.iter().enumerate() {
            for j in 0..nb {
                if let Some(blk) = row.block(j) {
                    self.block_max[a * nb + j] = blk.iter().copied().max().unwrap_or(0);
                }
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
        const ROWS: usize = 8;
        let mut rows = std::mem::take(&mut self.rows);
        let this = &*self;
        let votes: u64 = rows
            .par_chunks_mut(ROWS)
            .enumerate()
            .map(|(blk, chunk)| {
                let a0 = blk * ROWS;
                let a1 = (a0 + ROWS).min(this.n_a);
                let mut votes = 0u64;
                let mut vote_row = |a: usize, q: &Point2, weight: u32| {
                    let (lo, hi) = this.bins(a, q);
                    chunk[a - a0].update(lo, hi, true, |c| *c += weight);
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
        self.rows = rows;
        votes
    }

    /// Removes the votes of world point `p` with window `win` and weight `weight`. Cells
    /// already zeroed (rejected peaks) stay at zero.
    pub fn unvote(&mut self, p: &Point2, win: Window, weight: u32) {
        let q = Point2::from(p - self.centre);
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
            self.rows[a].update(lo, hi, false, |c| *c = c.saturating_sub(weight));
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
        self.rows[a].update(lo, hi, false, |c| {
            if *c <= count {
                *c = 0;
            }
        });
        self.touch(a, lo, hi);
    }

    /// [`Accumulator::zero_around`], returning what it overwrote for [`Accumulator::restore`]
    /// (a tentative rejection, to look ahead at the peaks that would follow).
    pub fn zero_around_saved(&mut self, cell: usize, k: usize, count: u32) -> Saved {
        let (a, b) = (cell / self.n_r, cell % self.n_r);
        let (lo, hi) = (b.saturating_sub(k), (b + k + 1).min(self.n_r));
        let saved = Saved {
            first: a * self.n_r + lo,
            counts: (lo..hi).map(|b| self.rows[a].get(b)).collect(),
        };
        self.zero_around(cell, k, count);
        saved
    }

    /// Puts back the cells a [`Accumulator::zero_around_saved`] overwrote; undoing several,
    /// the last one first restores the accumulator exactly.
    pub fn restore(&mut self, saved: Saved) {
        let (a, lo) = (saved.first / self.n_r, saved.first % self.n_r);
        let hi = lo + saved.counts.len();
        // The saved bins of absent blocks were zero and still are (only voting
        // allocates).
        for (b, &c) in (lo..hi).zip(&saved.counts) {
            self.rows[a].update(b, b + 1, false, |x| *x = c);
        }
        self.touch(a, lo, hi);
    }

    /// Sets cell `cell` to zero (a rejected peak).
    pub fn zero(&mut self, cell: usize) {
        let (a, b) = (cell / self.n_r, cell % self.n_r);
        self.rows[a].update(b, b + 1, false, |c| *c = 0);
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
            // A block no vote reached is absent and reads as zero.
            self.block_max[id] = self.rows[a]
                .block(j)
                .map_or(0, |blk| blk.iter().copied().max().unwrap_or(0));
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
                if bc > 0
                    && let Some(blk) = self.rows[a].block(bj)
                    && let Some(off) = blk.iter().position(|&c| c == bc)
                {
                    best = (bc, (bj * BLOCK + off) as u32);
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

        /// Every cell's count, row-major, as the dense array held them.
        fn dense(&self) -> Vec<u32> {
            (0..self.n_a * self.n_r).map(|c| self.get(c)).collect()
        }

        /// Sets cell `cell` to `v`, allocating its block.
        fn set(&mut self, cell: usize, v: u32) {
            let (a, b) = (cell / self.n_r, cell % self.n_r);
            self.rows[a].update(b, b + 1, true, |c| *c = v);
        }
    }

    /// The rows of window `win` in an accumulator of `n` rows with half-width `w`.
    fn window_rows(win: Window, n: usize, w: usize) -> Vec<usize> {
        match win {
            Window::None => Vec::new(),
            Window::All => (0..n).collect(),
            Window::Around(c) => (0..2 * w + 1)
                .map(|d| (c as usize + n + d - w) % n)
                .collect(),
        }
    }

    /// The dense array's maximum: the largest count at least `min`, ties to the lowest
    /// cell.
    fn dense_max(cells: &[u32], min: u32) -> Option<(u32, usize)> {
        let mut best: Option<(u32, usize)> = None;
        for (i, &c) in cells.iter().enumerate() {
            if c >= min && best.is_none_or(|(bc, _)| c > bc) {
                best = Some((c, i));
            }
        }
        best
    }

    #[test]
    fn sparse_counts_and_peaks_are_the_dense_ones() {
        // Random walls and clutter over a 30 m box, seeded: a dense reference array
        // voted by the same rule must hold the same counts and give the same chain of
        // maxima while peaks are zeroed and points unvoted.
        let mut rng = crate::rng::SplitMix64::new(30);
        let (n_a, k, w) = (360, 1, 6);
        let mut pts = Vec::new();
        let mut windows = Vec::new();
        for _ in 0..40 {
            let (x0, y0) = (rng.next_f64() * 30.0, rng.next_f64() * 30.0);
            let t = rng.next_f64() * std::f64::consts::PI;
            let row = (rng.below(n_a)) as u16;
            for i in 0..rng.below(300) + 10 {
                let f = i as f64 * 0.02;
                pts.push(Point2::new(x0 + f * t.cos(), y0 + f * t.sin()));
                windows.push(Window::Around(row));
            }
        }
        for i in 0..500 {
            pts.push(Point2::new(rng.next_f64() * 30.0, rng.next_f64() * 30.0));
            windows.push(match i % 25 {
                0 => Window::All,
                1..5 => Window::None,
                5..10 => Window::Around(359),
                _ => Window::Around(rng.below(n_a) as u16),
            });
        }
        let weights: Vec<u32> = (0..pts.len()).map(|_| 1 + rng.below(3) as u32).collect();
        let centre = Point2::new(15.0, 15.0);
        let mut acc = Accumulator::new(centre, 21.5, 0.01, n_a, k, w);
        let votes = acc.vote_all(&pts, &weights, &windows);
        let mut dense = vec![0u32; acc.n_a * acc.n_r];
        for ((p, &win), &weight) in pts.iter().zip(&windows).zip(&weights) {
            let q = Point2::from(p - centre);
            for a in window_rows(win, acc.n_a, acc.w) {
                let (lo, hi) = acc.bins(a, &q);
                for c in &mut dense[a * acc.n_r + lo..a * acc.n_r + hi] {
                    *c += weight;
                }
            }
        }
        assert_eq!(votes, dense.iter().map(|&c| u64::from(c)).sum::<u64>());
        assert_eq!(acc.dense(), dense);
        // Only the blocks votes reached are held.
        let held = acc.allocated_cells();
        assert!(held < dense.len() / 2, "{held} of {} cells", dense.len());
        let mut peaks = 0;
        for round in 0..150 {
            let want = dense_max(&dense, 9);
            assert_eq!(acc.max(9), want, "round {round}");
            let Some((count, cell)) = want else { break };
            peaks += 1;
            if round % 2 == 0 {
                // Rejected: zero the peak and its r-neighbours holding no more.
                acc.zero_around(cell, 2, count);
                let (a, b) = (cell / acc.n_r, cell % acc.n_r);
                let row = &mut dense[a * acc.n_r..(a + 1) * acc.n_r];
                for c in &mut row[b.saturating_sub(2)..(b + 3).min(acc.n_r)] {
                    if *c <= count {
                        *c = 0;
                    }
                }
            } else {
                // Taken: unvote a few points, then zero the cell.
                for _ in 0..20 {
                    let i = rng.below(pts.len());
                    acc.unvote(&pts[i], windows[i], weights[i]);
                    let q = Point2::from(pts[i] - centre);
                    for a in window_rows(windows[i], acc.n_a, acc.w) {
                        let (lo, hi) = acc.bins(a, &q);
                        for c in &mut dense[a * acc.n_r + lo..a * acc.n_r + hi] {
                            *c = c.saturating_sub(weights[i]);
                        }
                    }
                }
                acc.zero(cell);
                dense[cell] = 0;
            }
        }
        assert!(peaks > 100, "{peaks}");
        assert_eq!(acc.dense(), dense);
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
        assert_eq!(votes, acc.dense().iter().map(|&c| c as u64).sum::<u64>());
        for ((p, w), &weight) in pts.iter().zip(&windows).zip(&weights) {
            acc.unvote(p, *w, weight);
        }
        assert!(acc.dense().iter().all(|&c| c == 0));
    }

    #[test]
    fn restoring_tentative_rejections_gives_the_same_maxima() {
        let pts: Vec<Point2> = (0..200)
            .map(|i| Point2::new((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.37))
            .collect();
        let mut acc = acc_for(&pts, 0);
        let before = acc.dense();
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
        assert_eq!(acc.dense(), before);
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
        acc.set(2, 5);
        acc.set(n_r + 1, 9);
        acc.set(3 * n_r + 4, 9);
        acc.set(2 * n_r, 7);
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

//! Exact cell traversal along a ray segment (Amanatides & Woo, "A fast voxel traversal
//! algorithm for ray tracing", 1987), in grid units (one unit = one cell).
//!
//! Algorithm, for a segment from `a` to `b` (both in cell units, cell `(i, j)` covers
//! `[i, i+1) x [j, j+1)`):
//!
//! 1. Start cell `floor(a)`, end cell `floor(b)`; step signs `sx, sy` from the direction.
//! 2. `t_max_x` / `t_max_y`: ray parameter (0 at `a`, 1 at `b`) where the ray first crosses
//!    a vertical / horizontal cell boundary; `t_delta_x = 1/|dx|`, `t_delta_y = 1/|dy|`:
//!    the parameter step between boundaries.
//! 3. Visit the start cell; then exactly `|Δi| + |Δj|` times step along the axis whose
//!    boundary comes first (ties: y first, so a ray through a cell corner visits one of
//!    the two side cells, as in Amanatides-Woo) and visit the new cell.
//!
//! Choice beyond the paper: once the column (row) of the end cell is reached, only the
//! other axis is stepped. Rounding in the accumulated `t_max` can then never carry the walk
//! past the end cell or out of the bounding box of the two end cells, so a caller whose
//! grid contains both end cells needs no further bounds checks, and the walk always ends
//! in `floor(b)`.

/// Visits every cell the segment `a -> b` passes through, in order from `floor(a)` to
/// `floor(b)` (both included), as `visit(i, j)`. Coordinates are in cell units and must be
/// finite.
///
/// ```
/// let mut cells = Vec::new();
/// linemap::grid::raycast::traverse([0.5, 0.5], [2.5, 1.5], |i, j| cells.push((i, j)));
/// assert_eq!(cells, vec![(0, 0), (1, 0), (1, 1), (2, 1)]);
/// ```
#[inline]
pub fn traverse(a: [f64; 2], b: [f64; 2], mut visit: impl FnMut(i64, i64)) {
    let (mut i, mut j) = (a[0].floor() as i64, a[1].floor() as i64);
    let (ei, ej) = (b[0].floor() as i64, b[1].floor() as i64);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (sx, t_delta_x, mut t_max_x) = axis(a[0], dx, i);
    let (sy, t_delta_y, mut t_max_y) = axis(a[1], dy, j);
    visit(i, j);
    let steps = (ei - i).unsigned_abs() + (ej - j).unsigned_abs();
    for _ in 0..steps {
        let step_x = if i == ei {
            false
        } else if j == ej {
            true
        } else {
            t_max_x < t_max_y
        };
        if step_x {
            i += sx;
            t_max_x += t_delta_x;
        } else {
            j += sy;
            t_max_y += t_delta_y;
        }
        visit(i, j);
    }
}

/// [`traverse`] for a row-major grid of `width` columns: adds one to
/// `counts[j * width + i]` for every visited cell, visiting exactly the cells `traverse`
/// visits, and returns how many it visited. Both end points must lie in the grid
/// (non-negative cell coordinates, inside `width` columns and `counts.len() / width`
/// rows); a cell outside panics through the slice index, which callers rule out by
/// construction.
///
/// The cell moves as a flat index by `±1` or `±width` (no multiply per cell). The walk
/// goes along the *major* axis (the one with more steps) in runs: an inner loop takes
/// major steps while the major boundary comes first, then one minor step; once one axis
/// has no steps left the rest is a straight run. The decisions are `traverse`'s own
/// (the same `t_max` sums, compared the same way, ties to y), so the cells are the same;
/// the inner loop's exit is the only data-dependent branch left. It was a little faster
/// than one loop choosing the axis at every cell; a branch-free select was slower (it
/// turns the `t_max` comparison into a serial dependency chain), and so was an integer
/// (fixed-point) walk, which also changes the cells at corners (the measurements:
/// docs/design/filter.md).
#[inline]
pub fn count_cells(counts: &mut [u32], width: usize, a: [f64; 2], b: [f64; 2]) -> u64 {
    // Non-negative coordinates: truncation is floor.
    let (i, j) = (a[0] as i64, a[1] as i64);
    let (ei, ej) = (b[0] as i64, b[1] as i64);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (sx, t_delta_x, t_max_x) = axis(a[0], dx, i);
    let (sy, t_delta_y, t_max_y) = axis(a[1], dy, j);
    let idx = j as usize * width + i as usize;
    counts[idx] += 1;
    let nx = (ei - i).unsigned_abs();
    let ny = (ej - j).unsigned_abs();
    let step_i = sx as isize;
    let step_j = sy as isize * width as isize;
    let x = Axis {
        step: step_i,
        t_max: t_max_x,
        t_delta: t_delta_x,
        left: nx,
    };
    let y = Axis {
        step: step_j,
        t_max: t_max_y,
        t_delta: t_delta_y,
        left: ny,
    };
    if nx >= ny {
        major_runs::<true>(counts, idx, x, y);
    } else {
        major_runs::<false>(counts, idx, y, x);
    }
    nx + ny + 1
}

/// One axis of a [`count_cells`] walk: the flat-index step, the parameter of the next
/// boundary and between boundaries, and the steps left.
#[derive(Clone, Copy)]
struct Axis {
    step: isize,
    t_max: f64,
    t_delta: f64,
    left: u64,
}

/// The walk of [`count_cells`] after its first cell at flat index `idx`, along the
/// `major` axis in runs. `MAJOR_IS_X`: the major axis is x, which steps when its boundary
/// comes strictly first (`traverse`'s `t_max_x < t_max_y`); else it is y, which steps
/// on ties too.
#[inline]
fn major_runs<const MAJOR_IS_X: bool>(
    counts: &mut [u32],
    mut idx: usize,
    mut major: Axis,
    mut minor: Axis,
) {
    let major_first = |major: &Axis, minor: &Axis| {
        if MAJOR_IS_X {
            major.t_max < minor.t_max
        } else {
            // `traverse` steps y unless `t_max_x < t_max_y`; neither is NaN (finite
            // or infinite for an axis without steps), so that is `<=` here.
            major.t_max <= minor.t_max
        }
    };
    while minor.left != 0 {
        while major.left != 0 && major_first(&major, &minor) {
            idx = idx.wrapping_add_signed(major.step);
            counts[idx] += 1;
            major.t_max += major.t_delta;
            major.left -= 1;
        }
        if major.left == 0 {
            break;
        }
        idx = idx.wrapping_add_signed(minor.step);
        counts[idx] += 1;
        minor.t_max += minor.t_delta;
        minor.left -= 1;
    }
    // One axis is done: the rest is a straight run along the other.
    for axis in [major, minor] {
        for _ in 0..axis.left {
            idx = idx.wrapping_add_signed(axis.step);
            counts[idx] += 1;
        }
    }
}

/// Step sign, parameter step between boundaries and parameter of the first boundary for
/// one axis starting at `p` in cell `c` and moving by `d` over the whole segment.
#[inline]
pub(crate) fn axis(p: f64, d: f64, c: i64) -> (i64, f64, f64) {
    if d > 0.0 {
        (1, 1.0 / d, ((c + 1) as f64 - p) / d)
    } else if d < 0.0 {
        (-1, -1.0 / d, (p - c as f64) / -d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: [f64; 2], b: [f64; 2]) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        traverse(a, b, |i, j| v.push((i, j)));
        v
    }

    /// Brute force: the cells a densely sampled segment touches.
    fn sampled(a: [f64; 2], b: [f64; 2]) -> std::collections::BTreeSet<(i64, i64)> {
        let n = 20_000;
        (0..=n)
            .map(|k| {
                let t = k as f64 / n as f64;
                (
                    (a[0] + t * (b[0] - a[0])).floor() as i64,
                    (a[1] + t * (b[1] - a[1])).floor() as i64,
                )
            })
            .collect()
    }

    #[test]
    fn single_cell_and_axis_aligned() {
        assert_eq!(cells([0.2, 0.3], [0.7, 0.9]), vec![(0, 0)]);
        assert_eq!(
            cells([0.5, 0.5], [3.5, 0.5]),
            vec![(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        assert_eq!(
            cells([0.5, 0.5], [0.5, -2.5]),
            vec![(0, 0), (0, -1), (0, -2), (0, -3)]
        );
    }

    #[test]
    fn consecutive_cells_are_4_neighbours_and_ends_match() {
        let mut s = 0x1234_5678_u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 40.0 - 20.0
        };
        for _ in 0..2000 {
            let a = [rnd(), rnd()];
            let b = [rnd(), rnd()];
            let c = cells(a, b);
            assert_eq!(c[0], (a[0].floor() as i64, a[1].floor() as i64));
            assert_eq!(
                *c.last().unwrap(),
                (b[0].floor() as i64, b[1].floor() as i64)
            );
            for w in c.windows(2) {
                let d = (w[1].0 - w[0].0).abs() + (w[1].1 - w[0].1).abs();
                assert_eq!(d, 1, "{a:?} -> {b:?}: {w:?}");
            }
        }
    }

    #[test]
    fn matches_dense_sampling() {
        // Segments whose end points avoid cell boundaries: the exact traversal equals the
        // set of cells a dense sampling touches (up to cells clipped by a corner within
        // the sampling step, which these generic segments avoid).
        let cases = [
            ([0.3, 0.2], [7.7, 3.1]),
            ([-3.3, 5.6], [4.2, -7.9]),
            ([10.1, -0.45], [-6.8, 2.3]),
            ([0.6, 0.6], [0.9, 12.3]),
        ];
        for (a, b) in cases {
            let c = cells(a, b);
            let set: std::collections::BTreeSet<_> = c.iter().copied().collect();
            assert_eq!(set.len(), c.len(), "no cell visited twice");
            assert_eq!(set, sampled(a, b), "{a:?} -> {b:?}");
        }
    }

    #[test]
    fn count_cells_matches_traverse() {
        let mut s = 0x9876_5432_u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 60.0
        };
        let w = 61;
        for k in 0..3000 {
            // Every fourth segment starts on a cell boundary or runs along an axis.
            let mut a = [rnd(), rnd()];
            let mut b = [rnd(), rnd()];
            match k % 4 {
                1 => a[0] = a[0].floor(),
                2 => b[1] = a[1],
                3 => b[0] = a[0].floor() + 0.5,
                _ => {}
            }
            if k % 8 == 7 {
                a = [a[0].floor(), a[1].floor()];
                b = [b[0].floor(), b[1].floor()];
            }
            let mut want = vec![0u32; w * w];
            traverse(a, b, |i, j| want[j as usize * w + i as usize] += 1);
            let mut got = vec![0u32; w * w];
            let visits = count_cells(&mut got, w, a, b);
            assert_eq!(got, want, "{a:?} -> {b:?}");
            assert_eq!(visits, cells(a, b).len() as u64, "{a:?} -> {b:?}");
        }
    }

    #[test]
    fn reversed_segment_visits_same_cells() {
        let (a, b) = ([1.37, -2.71], [-8.11, 6.93]);
        let mut fwd = cells(a, b);
        let back = cells(b, a);
        fwd.reverse();
        assert_eq!(fwd, back);
    }

    #[test]
    fn starting_on_a_boundary_moving_negative() {
        // a on the vertical line x = 2: cell 2 (zero length inside), then 1, 0.
        assert_eq!(cells([2.0, 0.5], [0.5, 0.5]), vec![(2, 0), (1, 0), (0, 0)]);
    }
}

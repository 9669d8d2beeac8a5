//! Sparse cell storage for the occupancy grid: a two-level grid of 16 x 16-cell blocks.
//!
//! A grid over a building's bounding box is mostly cells no beam ever reaches (the space
//! between the wings of a campus, the dark side of every wall). A dense grid pays for
//! them all: zeroing, summing and classifying every cell of the box. Here the box is cut
//! into blocks of [`BLOCK`] x [`BLOCK`] cells; a *directory* (one `u32` per block, 1/256
//! of the dense size) names each block's slot, and only blocks that a beam touched have
//! storage. So time and memory follow the traversed cells, not the box.
//!
//! - **Layout.** Slot 0 is a shared block of zeros that is never written: every block of
//!   the directory that holds no data points there, so a read of any cell in the box is
//!   an index into one array with no branch ([`BlockLayout::index`]); cells of empty
//!   blocks read as never seen. Cell `(i, j)` of the block in slot `s` has flat index
//!   `s * 256 + (j % 16) * 16 + i % 16`.
//! - **Counting** ([`BlockCounts`]). Each worker counts into its own grid, allocating a
//!   block the first time one of its cells is counted.
//! - **Canonical order.** The grids of the workers are summed into one
//!   ([`BlockCounts::sum`]) whose slots follow the blocks in row-major order, whatever
//!   block each worker touched first: the layout, and with it every flat index, is the
//!   same for any number of threads.

/// log2 of the block side.
const SHIFT: usize = 4;
/// Block side, cells.
pub const BLOCK: usize = 1 << SHIFT;
/// Cells in one block.
pub const BLOCK_CELLS: usize = BLOCK * BLOCK;
/// Mask of a cell's position within its block along one axis.
const MASK: usize = BLOCK - 1;

/// Most blocks a directory may hold: 2^28, a directory of 1 GiB (4 bytes a block), a box
/// of 6.9e10 cells (13 km square at 5 cm). Whatever `grid.max_cells` allows, a larger box
/// is refused before its directory is made: the directory is walked whole (its union,
/// its layouts), so its size is memory and time however few blocks hold data. Tiles
/// ([`crate::tiles`]) have a box each.
pub const MAX_DIRECTORY_BLOCKS: usize = 1 << 28;

/// Which blocks of a `width` x `height`-cell grid hold storage, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockLayout {
    /// Columns of cells.
    pub width: usize,
    /// Rows of cells.
    pub height: usize,
    /// Columns of blocks.
    blocks_x: usize,
    /// Per block (row-major), its slot; 0 = the shared block of zeros.
    dir: Vec<u32>,
    /// Per slot, its block's row-major number (slot 0: none, `u32::MAX`).
    block_of: Vec<u32>,
}

impl BlockLayout {
    /// A layout with no storage but the block of zeros. `None` when the directory
    /// would need more than [`MAX_DIRECTORY_BLOCKS`] blocks.
    pub fn empty(width: usize, height: usize) -> Option<BlockLayout> {
        let blocks_x = width.div_ceil(BLOCK).max(1);
        let blocks_y = height.div_ceil(BLOCK).max(1);
        let n = blocks_x.checked_mul(blocks_y)?;
        if n > MAX_DIRECTORY_BLOCKS {
            return None;
        }
        Some(BlockLayout {
            width,
            height,
            blocks_x,
            dir: vec![0; n],
            block_of: vec![u32::MAX],
        })
    }

    /// Blocks in the directory (allocated or not).
    pub fn directory_blocks(&self) -> usize {
        self.dir.len()
    }

    /// Slots, the block of zeros included.
    pub fn slots(&self) -> usize {
        self.block_of.len()
    }

    /// Cells of storage: `slots() * 256` (the block of zeros included).
    pub fn len(&self) -> usize {
        self.slots() * BLOCK_CELLS
    }

    /// True when only the block of zeros exists.
    pub fn is_empty(&self) -> bool {
        self.slots() == 1
    }

    #[inline]
    fn block(&self, i: usize, j: usize) -> usize {
        (j >> SHIFT) * self.blocks_x + (i >> SHIFT)
    }

    /// Flat index of cell `(i, j)` (inside the grid); a cell of a block without storage
    /// gets an index in the block of zeros.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        let s = self.dir[self.block(i, j)] as usize;
        (s << (2 * SHIFT)) | ((j & MASK) << SHIFT) | (i & MASK)
    }

    /// True when cell `(i, j)` lies in a block with storage.
    #[inline]
    pub fn is_stored(&self, i: usize, j: usize) -> bool {
        self.dir[self.block(i, j)] != 0
    }

    /// The cell `(i, j)` of flat index `idx` (not in the block of zeros).
    #[inline]
    pub fn cell(&self, idx: usize) -> (usize, usize) {
        let b = self.block_of[idx >> (2 * SHIFT)] as usize;
        let (bx, by) = (b % self.blocks_x, b / self.blocks_x);
        (
            (bx << SHIFT) | (idx & MASK),
            (by << SHIFT) | ((idx >> SHIFT) & MASK),
        )
    }

    /// The slot of block `b`, allocating it (as the next slot) when it has none.
    #[inline]
    fn slot_or_insert(&mut self, b: usize) -> usize {
        let s = self.dir[b];
        if s != 0 {
            return s as usize;
        }
        let s = self.block_of.len();
        self.dir[b] = s as u32;
        self.block_of.push(b as u32);
        s
    }
}

/// Counts per cell in blocks allocated as they are first counted.
#[derive(Debug, Clone)]
pub struct BlockCounts {
    /// Where each block's counts are.
    pub layout: BlockLayout,
    /// Counts, [`BlockLayout::len`] of them.
    pub counts: Vec<u32>,
}

impl BlockCounts {
    /// Zero counts over `layout`'s blocks (its storage, not its counts, is kept).
    pub fn zeros(layout: BlockLayout) -> BlockCounts {
        let counts = vec![0; layout.len()];
        BlockCounts { layout, counts }
    }

    /// No counts over a `width` x `height`-cell grid (see [`BlockLayout::empty`]).
    pub fn empty(width: usize, height: usize) -> Option<BlockCounts> {
        BlockLayout::empty(width, height).map(BlockCounts::zeros)
    }

    /// Cells of storage allocated (the block of zeros included).
    pub fn stored_cells(&self) -> usize {
        self.counts.len()
    }

    /// The count of cell `(i, j)`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> u32 {
        self.counts[self.layout.index(i, j)]
    }

    /// Adds one to cell `(i, j)` (inside the grid), allocating its block if needed.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize) {
        let b = self.layout.block(i, j);
        let mut s = self.layout.dir[b] as usize;
        if s == 0 {
            s = self.layout.slot_or_insert(b);
            self.counts.resize((s + 1) * BLOCK_CELLS, 0);
        }
        self.counts[(s << (2 * SHIFT)) | ((j & MASK) << SHIFT) | (i & MASK)] += 1;
    }

    /// The union of the blocks of `layouts` (all over one grid), slots in row-major block
    /// order: the canonical layout, whatever the order the blocks were first touched in.
    pub fn union(layouts: &[&BlockLayout]) -> Option<BlockLayout> {
        let first = layouts.first()?;
        let mut out = BlockLayout::empty(first.width, first.height)?;
        for b in 0..out.dir.len() {
            if layouts.iter().any(|l| l.dir[b] != 0) {
                out.slot_or_insert(b);
            }
        }
        Some(out)
    }

    /// The cell-wise sum of `parts` over `layout`, which must hold every block the parts
    /// hold (e.g. their [`Self::union`]). Integer sums: exact and order-free.
    pub fn sum(layout: BlockLayout, parts: &[BlockCounts]) -> BlockCounts {
        let mut out = BlockCounts::zeros(layout);
        for p in parts {
            for (s, &b) in p.layout.block_of.iter().enumerate().skip(1) {
                let d = out.layout.dir[b as usize] as usize;
                debug_assert!(d != 0, "the layout lacks a block of a part");
                let src = &p.counts[s * BLOCK_CELLS..(s + 1) * BLOCK_CELLS];
                let dst = &mut out.counts[d * BLOCK_CELLS..(d + 1) * BLOCK_CELLS];
                for (a, b) in dst.iter_mut().zip(src) {
                    *a += b;
                }
            }
        }
        out
    }
}

/// Marks in `marks` (one flag per block of `layout`'s directory) every block the segment
/// `a -> b` (cell units, both ends inside the grid) passes through: the same walk as
/// [`super::raycast::traverse`] at block scale (coordinates divided by 16, which is
/// exact). A fine walk can leave this set only where the segment passes within rounding
/// of a block corner; [`count_ray`] catches those cells.
#[inline]
pub fn mark_ray(layout: &BlockLayout, marks: &mut [bool], a: [f64; 2], b: [f64; 2]) {
    let k = 1.0 / BLOCK as f64;
    super::raycast::traverse([a[0] * k, a[1] * k], [b[0] * k, b[1] * k], |bi, bj| {
        marks[bj as usize * layout.blocks_x + bi as usize] = true;
    });
}

/// The layout holding `base`'s blocks and every block marked in `marks`, slots in
/// row-major block order.
pub fn layout_with(base: &BlockLayout, marks: &[bool]) -> BlockLayout {
    let mut out = base.clone();
    out.dir.fill(0);
    out.block_of.truncate(1);
    for (b, &m) in marks.iter().enumerate() {
        if m || base.dir[b] != 0 {
            out.slot_or_insert(b);
        }
    }
    out
}

/// Adds one to every cell the segment `a -> b` (cell units, both ends inside the grid)
/// passes through, exactly the cells [`super::raycast::traverse`] visits, into `counts`
/// over `layout` (whose blocks the caller chose with [`mark_ray`]). `counts` holds one
/// block more than the layout, a sink: the cells of a block without storage (the rare
/// corner case of `mark_ray`) are counted there, and the function returns false; the
/// caller then adds those cells with [`count_unstored`].
///
/// The flat index moves by `±1` or `±16` within a block; the directory is read only
/// when the walk enters another block, so the sparse layout costs little more per cell
/// than a dense grid's flat index. Not inlined: on its own the walk keeps its state in
/// registers; inlined into the pass, it kept it on the stack (docs/tiles.md).
#[inline(never)]
pub fn count_ray(layout: &BlockLayout, counts: &mut [u32], a: [f64; 2], b: [f64; 2]) -> bool {
    let sink = layout.slots();
    let mut complete = true;
    let mut slot_index = |i: usize, j: usize| {
        let mut s = layout.dir[layout.block(i, j)] as usize;
        if s == 0 {
            s = sink;
            complete = false;
        }
        (s << (2 * SHIFT)) | ((j & MASK) << SHIFT) | (i & MASK)
    };
    // Non-negative coordinates: truncation is floor.
    let (mut i, mut j) = (a[0] as usize, a[1] as usize);
    let (ei, ej) = (b[0] as usize, b[1] as usize);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (sx, t_delta_x, mut t_max_x) = super::raycast::axis(a[0], dx, i as i64);
    let (sy, t_delta_y, mut t_max_y) = super::raycast::axis(a[1], dy, j as i64);
    let mut nx = ei.abs_diff(i);
    let mut ny = ej.abs_diff(j);
    // Steps left before the walk leaves the current block along each axis.
    let left = |c: usize, s: i64| if s > 0 { MASK - (c & MASK) } else { c & MASK };
    let (mut left_x, mut left_y) = (left(i, sx), left(j, sy));
    let (step_i, step_j) = (sx as isize, sy as isize * BLOCK as isize);
    let mut idx = slot_index(i, j);
    counts[idx] += 1;
    for _ in 0..nx + ny {
        if nx != 0 && (ny == 0 || t_max_x < t_max_y) {
            i = i.wrapping_add_signed(step_i);
            if left_x == 0 {
                idx = slot_index(i, j);
                left_x = MASK;
            } else {
                idx = idx.wrapping_add_signed(step_i);
                left_x -= 1;
            }
            t_max_x += t_delta_x;
            nx -= 1;
        } else {
            j = j.wrapping_add_signed(sy as isize);
            if left_y == 0 {
                idx = slot_index(i, j);
                left_y = MASK;
            } else {
                idx = idx.wrapping_add_signed(step_j);
                left_y -= 1;
            }
            t_max_y += t_delta_y;
            ny -= 1;
        }
        counts[idx] += 1;
    }
    complete
}

/// The cells of the segment `a -> b` that lie in blocks `layout` does not store, added
/// to `extra` (see [`count_ray`]).
pub fn count_unstored(layout: &BlockLayout, extra: &mut BlockCounts, a: [f64; 2], b: [f64; 2]) {
    super::raycast::traverse(a, b, |i, j| {
        let (i, j) = (i as usize, j as usize);
        if !layout.is_stored(i, j) {
            extra.add(i, j);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_round_trip_and_empty_blocks_read_zero() {
        let mut c = BlockCounts::empty(100, 40).expect("small grid");
        assert_eq!(c.layout.directory_blocks(), 7 * 3);
        c.add(99, 39);
        c.add(0, 0);
        c.add(99, 39);
        assert_eq!(c.get(99, 39), 2);
        assert_eq!(c.get(0, 0), 1);
        assert_eq!(c.get(50, 20), 0);
        assert_eq!(c.layout.slots(), 3);
        for (i, j) in [(99, 39), (0, 0), (17, 33)] {
            if c.layout.is_stored(i, j) {
                assert_eq!(c.layout.cell(c.layout.index(i, j)), (i, j));
            }
        }
        assert!(!c.layout.is_stored(50, 20));
        // The block of zeros was never written.
        assert!(c.counts[..BLOCK_CELLS].iter().all(|v| *v == 0));
    }

    #[test]
    fn the_sum_is_canonical_whatever_the_order_of_first_touch() {
        let mut a = BlockCounts::empty(64, 64).expect("small grid");
        let mut b = BlockCounts::empty(64, 64).expect("small grid");
        a.add(60, 60);
        a.add(1, 1);
        b.add(1, 1);
        b.add(33, 2);
        let mut c = BlockCounts::empty(64, 64).expect("small grid");
        c.add(1, 1);
        c.add(1, 1);
        c.add(33, 2);
        c.add(60, 60);
        let union = BlockCounts::union(&[&a.layout, &b.layout]).expect("same grid");
        let s = BlockCounts::sum(union, &[a, b]);
        let union = BlockCounts::union(&[&c.layout]).expect("same grid");
        let t = BlockCounts::sum(union, &[c]);
        assert_eq!(s.layout, t.layout);
        assert_eq!(s.counts, t.counts);
        assert_eq!(s.get(1, 1), 2);
    }

    #[test]
    fn a_ray_counts_what_traverse_visits() {
        let (a, b) = ([0.5, 0.5], [70.2, 40.7]);
        let empty = BlockLayout::empty(80, 80).expect("small grid");
        let mut marks = vec![false; empty.directory_blocks()];
        mark_ray(&empty, &mut marks, a, b);
        let layout = layout_with(&empty, &marks);
        let mut c = BlockCounts::zeros(layout);
        c.counts.resize(c.counts.len() + BLOCK_CELLS, 0);
        assert!(count_ray(&c.layout.clone(), &mut c.counts, a, b));
        c.counts.truncate(c.layout.len());
        let mut cells = Vec::new();
        super::super::raycast::traverse(a, b, |i, j| cells.push((i, j)));
        assert_eq!(c.counts.iter().sum::<u32>() as usize, cells.len());
        for (i, j) in cells {
            assert_eq!(c.get(i as usize, j as usize), 1);
        }
        // A layout without the ray's blocks: every cell goes to the sink and to the
        // cells added afterwards, none is lost and the block of zeros stays zero.
        let mut z = vec![0; empty.len() + BLOCK_CELLS];
        assert!(!count_ray(&empty, &mut z, a, b));
        assert!(z[..BLOCK_CELLS].iter().all(|v| *v == 0));
        let mut extra = BlockCounts::zeros(empty.clone());
        count_unstored(&empty, &mut extra, a, b);
        assert_eq!(extra.counts.iter().sum::<u32>(), 111);
    }
}

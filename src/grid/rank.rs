//! The slot of a hit cell: its rank among the hit cells, by flat index.
//!
//! The occupancy grid keeps its evidence over time per *hit cell* (a cell at least one
//! return ended in), in the order of their flat indices; a cell's slot is the number of
//! hit cells before it. Held as a `u32` per stored cell, that slot would cost as much as
//! the counts themselves, and most stored cells are never hit. Here it is a bit per cell
//! (hit or not) and, per 64 cells, the hit cells before them (a `u32`): 1.5 bits a cell.
//! A slot is one look-up and a population count. What it saves: docs/design/filter.md.

/// Which stored cells are hit, and each hit cell's slot ([`HitRank::rank`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HitRank {
    /// Bit `c % 64` of word `c / 64`: cell `c` is hit.
    bits: Vec<u64>,
    /// Per word, the hit cells in the words before it.
    before: Vec<u32>,
}

impl HitRank {
    /// The ranks of the cells `hit` (flat indices, ascending, each below `len`) among
    /// `len` cells. Slots are `u32`: callers have fewer hit cells than beams, and
    /// fewer beams than `u32::MAX`.
    pub fn new(len: usize, hit: impl IntoIterator<Item = usize>) -> HitRank {
        let mut bits = vec![0u64; len.div_ceil(64)];
        for c in hit {
            bits[c / 64] |= 1 << (c % 64);
        }
        let mut before = Vec::with_capacity(bits.len());
        let mut n = 0u32;
        for w in &bits {
            before.push(n);
            n += w.count_ones();
        }
        HitRank { bits, before }
    }

    /// The slot of cell `c` (the hit cells before it), `None` when it is not hit or
    /// lies beyond the cells.
    #[inline]
    pub fn rank(&self, c: usize) -> Option<usize> {
        let w = *self.bits.get(c / 64)?;
        ((w >> (c % 64)) & 1 == 1).then(|| self.rank_of_hit(c))
    }

    /// The slot of cell `c`, which must be a hit cell (else the slot of the next one).
    #[inline]
    pub fn rank_of_hit(&self, c: usize) -> usize {
        let (k, b) = (c / 64, c % 64);
        let below = self.bits[k] & ((1u64 << b) - 1);
        self.before[k] as usize + below.count_ones() as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_the_counts_of_hit_cells_before() {
        // Cells hit at random (a fixed seed), across word boundaries, first and last.
        let len = 1000;
        let mut s = 0x2545_f491_u64;
        let mut hit: Vec<usize> = (0..len)
            .filter(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                s >> 61 == 0
            })
            .collect();
        hit.extend([0, 63, 64, 127, len - 1]);
        hit.sort_unstable();
        hit.dedup();
        let r = HitRank::new(len, hit.iter().copied());
        let mut slot = vec![None; len];
        for (k, &c) in hit.iter().enumerate() {
            slot[c] = Some(k);
        }
        for (c, want) in slot.iter().enumerate() {
            assert_eq!(r.rank(c), *want, "cell {c}");
            if let Some(k) = want {
                assert_eq!(r.rank_of_hit(c), *k);
            }
        }
        assert_eq!(r.rank(len + 64), None);
        assert_eq!(HitRank::new(0, []).rank(0), None);
    }
}

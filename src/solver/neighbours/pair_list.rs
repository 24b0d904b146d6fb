//! Compact neighbour lists: one chunk's list of one kind (fluid or
//! boundary neighbours), CSR, stored as 16-bit offsets from a base index
//! whenever the chunk's indices span at most 2¹⁶ records (the usual case:
//! particles are in cell order, so a chunk's neighbours lie within a few
//! layers of cells), else as 32-bit indices.
//!
//! Rows are not padded. The kernels read a row eight entries at a time;
//! in the last block, the lanes past the row's end read whatever entries
//! follow (the next row's, or the LANES entries of slack at the end, which
//! are offset 0), and their values are replaced by the phantom's
//! (`Lanes::load8` with `live` < LANES). That is what a row padded with
//! the phantom gave, so the kernels compute the same bits.

use crate::solver::records::LANES;

/// Makes room for `need` entries in a list cleared for a rebuild. A list
/// that must grow gets a quarter more than it needs: lists grow as the
/// fluid settles against the walls and compresses (by about a quarter over
/// a dam break at 100k particles), and growing each chunk's buffer a
/// little at every rebuild left the freed smaller buffers as holes in the
/// heap (peak RSS 621 B/particle after 200 steps where the heap held 448).
/// The room beyond `need` is never written, so until it is used it costs
/// address space, not resident memory.
fn reserve_rebuilt<T>(v: &mut Vec<T>, need: usize) {
    debug_assert!(v.is_empty());
    if v.capacity() < need {
        v.reserve_exact(need + need / 4);
    }
}

/// One particle's entries, as the kernels read them: `e` holds the row's
/// `len` entries followed by at least LANES − 1 more that may be read but
/// are not neighbours.
#[derive(Debug, Clone, Copy)]
pub(in crate::solver) enum Row<'a> {
    /// 32-bit indices.
    Wide { e: &'a [u32], len: usize },
    /// Offsets from `base`.
    Narrow { e: &'a [u16], base: u32, len: usize },
}

impl PairList {
    /// Entries (pairs) the list holds.
    pub(in crate::solver) fn entries(&self) -> usize {
        self.off.last().copied().unwrap_or(0) as usize
    }
}

impl Row<'_> {
    pub(in crate::solver) fn len(&self) -> usize {
        match *self {
            Row::Wide { len, .. } | Row::Narrow { len, .. } => len,
        }
    }
}

/// A chunk's list of one kind.
#[derive(Debug, Clone, Default)]
pub(in crate::solver) struct PairList {
    /// Entries of the chunk's particle li: `off[li]..off[li + 1]`.
    off: Vec<u32>,
    narrow: Vec<u16>,
    wide: Vec<u32>,
    /// Index of offset 0 in the narrow form.
    base: u32,
    /// 1 + the largest index any entry (slack included) decodes to.
    bound: u32,
}

impl PairList {
    /// Replaces the list by `idx` (indices) with the particles' ends
    /// `ends` (entry counts from the start of `idx`), narrow if the span
    /// allows and `narrow_ok`. Buffers are reused (`reserve_rebuilt`).
    pub(in crate::solver) fn set(&mut self, idx: &[u32], ends: &[u32], narrow_ok: bool) {
        assert_eq!(ends.last().copied().unwrap_or(0) as usize, idx.len());
        self.off.clear();
        self.off.reserve_exact(ends.len() + 1);
        self.off.push(0);
        self.off.extend_from_slice(ends);
        let (lo, hi) = idx
            .iter()
            .fold((u32::MAX, 0u32), |(lo, hi), &j| (lo.min(j), hi.max(j)));
        let need = idx.len() + LANES;
        if narrow_ok && (idx.is_empty() || hi - lo <= u16::MAX as u32) {
            let base = if idx.is_empty() { 0 } else { lo };
            self.base = base;
            self.bound = if idx.is_empty() { 1 } else { hi + 1 };
            if self.wide.capacity() > 0 {
                self.wide = Vec::new();
            }
            self.narrow.clear();
            reserve_rebuilt(&mut self.narrow, need);
            self.narrow.extend(idx.iter().map(|&j| (j - base) as u16));
            self.narrow.resize(need, 0);
        } else {
            self.base = 0;
            self.bound = hi + 1;
            if self.narrow.capacity() > 0 {
                self.narrow = Vec::new();
            }
            self.wide.clear();
            reserve_rebuilt(&mut self.wide, need);
            self.wide.extend_from_slice(idx);
            self.wide.resize(need, 0);
        }
    }

    /// Number of particles.
    pub(in crate::solver) fn particles(&self) -> usize {
        self.off.len().saturating_sub(1)
    }

    /// 1 + the largest index an entry, slack included, decodes to: the
    /// kernels' records must be at least this many.
    pub(in crate::solver) fn bound(&self) -> u32 {
        self.bound
    }

    /// True if stored as 16-bit offsets.
    #[cfg(test)]
    pub(in crate::solver) fn is_narrow(&self) -> bool {
        self.wide.is_empty()
    }

    /// The entries of particle li.
    #[inline(always)]
    pub(in crate::solver) fn row(&self, li: usize) -> Row<'_> {
        let (a, b) = (self.off[li] as usize, self.off[li + 1] as usize);
        // The slack at the end guarantees b + LANES − 1 entries.
        if self.wide.is_empty() {
            Row::Narrow {
                e: &self.narrow[a..b + LANES - 1],
                base: self.base,
                len: b - a,
            }
        } else {
            Row::Wide {
                e: &self.wide[a..b + LANES - 1],
                len: b - a,
            }
        }
    }

    /// Calls `f` with each index of particle li (neighbours only).
    #[inline]
    pub(in crate::solver) fn for_each(&self, li: usize, mut f: impl FnMut(u32)) {
        match self.row(li) {
            Row::Wide { e, len } => e[..len].iter().for_each(|&j| f(j)),
            Row::Narrow { e, base, len } => e[..len].iter().for_each(|&o| f(base + o as u32)),
        }
    }

    /// Heap held [bytes] (capacities).
    pub(in crate::solver) fn heap_bytes(&self) -> usize {
        4 * (self.off.capacity() + self.wide.capacity()) + 2 * self.narrow.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decoded(l: &PairList) -> Vec<Vec<u32>> {
        (0..l.particles())
            .map(|li| {
                let mut v = Vec::new();
                l.for_each(li, |j| v.push(j));
                v
            })
            .collect()
    }

    /// A list whose indices span at most 2¹⁶ is stored narrow and decodes
    /// to what was set; every row can be read LANES − 1 entries past its end.
    #[test]
    fn narrow_lists_decode_to_the_indices_set() {
        let idx: Vec<u32> = vec![70_000, 70_001, 135_535, 90_000];
        let mut l = PairList::default();
        l.set(&idx, &[3, 3, 4], true);
        assert!(l.is_narrow());
        assert_eq!(
            decoded(&l),
            vec![idx[..3].to_vec(), vec![], idx[3..].to_vec()]
        );
        assert_eq!(l.bound(), 135_536);
        for li in 0..3 {
            match l.row(li) {
                Row::Narrow { e, base, len } => {
                    assert_eq!(base, 70_000);
                    assert!(e.len() >= len + LANES - 1);
                }
                Row::Wide { .. } => panic!("narrow expected"),
            }
        }
    }

    /// A span of 2¹⁶ + 1 falls back to 32-bit indices, and back to narrow
    /// at the next set.
    #[test]
    fn wide_span_falls_back_to_32_bit_and_back() {
        let mut l = PairList::default();
        let wide: Vec<u32> = vec![10, 10 + 65_536];
        l.set(&wide, &[2], true);
        assert!(!l.is_narrow());
        assert_eq!(decoded(&l), vec![wide.clone()]);
        assert_eq!(l.row(0).len(), 2);
        let narrow: Vec<u32> = vec![10, 10 + 65_535];
        l.set(&narrow, &[2], true);
        assert!(l.is_narrow());
        assert_eq!(decoded(&l), vec![narrow.clone()]);
        l.set(&narrow, &[2], false);
        assert!(!l.is_narrow());
        assert_eq!(decoded(&l), vec![narrow]);
    }

    /// An empty list (no particles, or none with neighbours) is valid, and
    /// its slack decodes to index 0.
    #[test]
    fn empty_lists() {
        let mut l = PairList::default();
        assert_eq!(l.particles(), 0);
        l.set(&[], &[0, 0], true);
        assert_eq!(l.particles(), 2);
        assert_eq!(l.row(1).len(), 0);
        assert_eq!(l.bound(), 1);
    }
}

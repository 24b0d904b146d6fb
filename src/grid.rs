//! Uniform-grid neighbour search with cell size ≥ h over a bounded domain:
//! points are counting-sorted by cell, so each cell's points are one
//! contiguous range. Points outside the domain are clamped into its border
//! cells (correct, only slower), so no input can index out of range.

use nalgebra::Vector3;

/// A uniform grid built over a set of points.
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    lo: Vector3<f64>,
    inv_cell: f64,
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c+1]` indexes `sorted` for cell c.
    cell_start: Vec<u32>,
    /// Point indices in cell order.
    sorted: Vec<u32>,
    cell: f64,
    /// Cells scanned on each side of a point's cell (≥ 1).
    reach: usize,
}

impl CellGrid {
    /// Bytes of heap memory held (capacities).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.cell_start.capacity() + self.sorted.capacity())
    }

    /// Creates an empty grid over the box [lo, hi] with cells of size `cell`.
    pub fn new(lo: Vector3<f64>, hi: Vector3<f64>, cell: f64) -> Self {
        let mut g = CellGrid::default();
        g.reshape(lo, hi, cell);
        g
    }

    /// Changes the domain or the cell size; keeps allocations.
    pub fn reshape(&mut self, lo: Vector3<f64>, hi: Vector3<f64>, cell: f64) {
        self.reshape_with_reach(lo, hi, cell, 1);
    }

    /// Like `reshape`, with cells of `radius / reach`: a scan then visits
    /// (2·reach + 1)³ cells, a tighter superset of the ball of `radius`
    /// than 27 cells of size `radius` (for reach 2: 15.6 r³ instead of 27 r³).
    pub fn reshape_for_radius(
        &mut self,
        lo: Vector3<f64>,
        hi: Vector3<f64>,
        radius: f64,
        reach: usize,
    ) {
        let reach = reach.max(1);
        self.reshape_with_reach(lo, hi, radius / reach as f64, reach);
    }

    fn reshape_with_reach(&mut self, lo: Vector3<f64>, hi: Vector3<f64>, cell: f64, reach: usize) {
        assert!(cell > 0.0 && cell.is_finite(), "cell size must be positive");
        self.reach = reach;
        let ext = hi - lo;
        let dim = |e: f64| ((e / cell).floor().max(0.0) as usize + 1).min(1 << 10);
        // Cells cover at least [lo, hi]; capped at 1024 per axis (beyond, cells
        // grow: the grid stays correct, just coarser).
        let dims = [dim(ext.x), dim(ext.y), dim(ext.z)];
        let cell = cell
            .max(ext.x / dims[0] as f64)
            .max(ext.y / dims[1] as f64)
            .max(ext.z / dims[2] as f64);
        self.lo = lo;
        self.cell = cell;
        self.inv_cell = 1.0 / cell;
        self.dims = dims;
        self.cell_start.clear();
        self.cell_start.resize(dims[0] * dims[1] * dims[2] + 1, 0);
    }

    /// Cell size actually used (≥ the requested one).
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// Radius within which the scans find every point: reach × cell size.
    pub fn scan_radius(&self) -> f64 {
        self.cell * self.reach as f64
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    #[inline]
    fn coord(&self, v: f64, axis: usize) -> usize {
        let c = (v - self.lo[axis]) * self.inv_cell;
        // NaN and negatives go to 0, large values (∞ included: `as`
        // saturates) to the last cell. For c ≥ 0 the cast truncates, which
        // is the floor: no call to libm's `floor` (without SSE4.1's
        // `roundsd`, `f64::floor` is one), 6 per particle in a grid build.
        if c >= 0.0 {
            (c as usize).min(self.dims[axis] - 1)
        } else {
            0
        }
    }

    /// Integer cell coordinates of a point (clamped into the grid).
    #[inline]
    pub fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        [self.coord(p.x, 0), self.coord(p.y, 1), self.coord(p.z, 2)]
    }

    /// Linear cell index of a point.
    #[inline]
    pub fn key_of(&self, p: &Vector3<f64>) -> u32 {
        let c = self.cell_of(p);
        (c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])) as u32
    }

    /// Counting sort of the points by cell. Afterwards `sorted()` lists point
    /// indices cell by cell, in increasing index order inside each cell
    /// (stable, so deterministic).
    ///
    /// No memory beyond the cell starts and the sorted list: the keys are
    /// computed twice (counting, then placing), and the placing pass uses
    /// `cell_start[c + 1]` as cell c's write cursor, which leaves it at
    /// cell c's end; one shift then restores the starts.
    pub fn build(&mut self, points: &[Vector3<f64>]) {
        let ncell = self.cell_start.len() - 1;
        self.cell_start.iter_mut().for_each(|c| *c = 0);
        // cell_start[c + 2] = count of cell c, then prefix sums: cell_start[c + 1]
        // = start of cell c (cell_start[ncell + 1] does not exist: the last
        // cell's count is not needed for its start).
        for p in points {
            let k = self.key_of(p) as usize;
            if k + 2 <= ncell {
                self.cell_start[k + 2] += 1;
            }
        }
        // The running sum stays in a register (summing in place made each
        // cell wait for the store of the one before).
        let mut run = 0;
        for c in self.cell_start.iter_mut().take(ncell + 1).skip(2) {
            run += *c;
            *c = run;
        }
        self.sorted.clear();
        self.sorted.resize(points.len(), 0);
        for (i, p) in points.iter().enumerate() {
            let k = self.key_of(p) as usize;
            let slot = &mut self.cell_start[k + 1];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
        // Now cell_start[c + 1] = end of cell c = start of cell c + 1, and
        // cell_start[0] = 0: the starts, with the end of the last cell.
    }

    /// Declares that the points were permuted into `sorted()` order, so the
    /// sorted list becomes the identity (the cell ranges stay valid).
    pub fn assume_sorted(&mut self) {
        for (i, s) in self.sorted.iter_mut().enumerate() {
            *s = i as u32;
        }
    }

    /// Hands the cell order (`sorted()`) to `apply`, which permutes the
    /// points into it and may overwrite the slice as it goes; then the
    /// sorted list becomes the identity, as after `assume_sorted`.
    pub fn apply_order(&mut self, apply: impl FnOnce(&mut [u32])) {
        apply(&mut self.sorted);
        self.assume_sorted();
    }

    /// Point indices in cell order (valid after `build`).
    pub fn sorted(&self) -> &[u32] {
        &self.sorted
    }

    /// Calls `f(a, b)` for each run `sorted()[a..b]` of points in the cells
    /// within `reach` cells of `p`'s: one run per (z, y) row of cells, in the
    /// order of `for_each_candidate`.
    #[inline]
    pub fn for_each_row(&self, p: &Vector3<f64>, mut f: impl FnMut(usize, usize)) {
        if self.sorted.is_empty() {
            return;
        }
        let c = self.cell_of(p);
        let r = self.reach.max(1);
        let lo = |a: usize| c[a].saturating_sub(r);
        let hi = |a: usize| (c[a] + r).min(self.dims[a] - 1);
        for z in lo(2)..=hi(2) {
            for y in lo(1)..=hi(1) {
                let row = self.dims[0] * (y + self.dims[1] * z);
                let a = self.cell_start[row + lo(0)] as usize;
                let b = self.cell_start[row + hi(0) + 1] as usize;
                if a < b {
                    f(a, b);
                }
            }
        }
    }

    /// Calls `f(j)` for every point j of the last `build` whose cell is
    /// within `reach` cells of `p`'s (a superset of the points within
    /// `scan_radius`).
    /// Cells are visited in a fixed order (z, then y, then x), points in
    /// `sorted()` order: the visiting order is deterministic.
    #[inline]
    pub fn for_each_candidate(&self, p: &Vector3<f64>, mut f: impl FnMut(u32)) {
        if self.sorted.is_empty() {
            return;
        }
        let c = self.cell_of(p);
        let r = self.reach.max(1);
        let lo = |a: usize| c[a].saturating_sub(r);
        let hi = |a: usize| (c[a] + r).min(self.dims[a] - 1);
        for z in lo(2)..=hi(2) {
            for y in lo(1)..=hi(1) {
                let row = self.dims[0] * (y + self.dims[1] * z);
                let a = self.cell_start[row + lo(0)] as usize;
                let b = self.cell_start[row + hi(0) + 1] as usize;
                for &j in &self.sorted[a..b] {
                    f(j);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Seeded points scattered over (and a little beyond) the test domain.
    fn random_points(seed: u64, n: usize) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.gen_range(-0.1..1.1),
                    rng.gen_range(0.0..0.5),
                    rng.gen_range(0.0..0.7),
                )
            })
            .collect()
    }

    /// Brute force: indices of the points within `r` of `p`, ascending.
    fn within(pts: &[Vector3<f64>], p: &Vector3<f64>, r: f64) -> Vec<usize> {
        (0..pts.len())
            .filter(|&j| (pts[j] - p).norm() < r)
            .collect()
    }

    /// The grid finds exactly the pairs a brute-force search finds.
    #[test]
    fn grid_matches_brute_force() {
        let pts = random_points(7, 600);
        let h = 0.11;
        let mut g = CellGrid::new(Vector3::zeros(), Vector3::new(1.0, 0.5, 0.7), h);
        g.build(&pts);
        for (i, p) in pts.iter().enumerate() {
            let mut found = Vec::new();
            g.for_each_candidate(p, |j| {
                if (pts[j as usize] - p).norm() < h {
                    found.push(j as usize);
                }
            });
            found.sort();
            assert_eq!(found, within(&pts, p, h), "point {i}");
        }
    }

    /// With cells of r/2 (reach 2) the rows still cover every pair within r.
    #[test]
    fn reach_two_rows_match_brute_force() {
        let pts = random_points(9, 800);
        let r = 0.13;
        let mut g = CellGrid::default();
        g.reshape_for_radius(Vector3::zeros(), Vector3::new(1.0, 0.5, 0.7), r, 2);
        assert!(g.scan_radius() >= r);
        g.build(&pts);
        for (i, p) in pts.iter().enumerate() {
            let mut found = Vec::new();
            g.for_each_row(p, |a, b| {
                for &j in &g.sorted()[a..b] {
                    if (pts[j as usize] - p).norm() < r {
                        found.push(j as usize);
                    }
                }
            });
            found.sort();
            assert_eq!(found, within(&pts, p, r), "point {i}");
        }
    }

    #[test]
    fn non_finite_points_do_not_panic() {
        let pts = vec![
            Vector3::new(f64::NAN, 0.0, f64::INFINITY),
            Vector3::new(-1e300, 1e300, 0.0),
        ];
        let mut g = CellGrid::new(Vector3::zeros(), Vector3::repeat(1.0), 0.1);
        g.build(&pts);
        let mut n = 0;
        g.for_each_candidate(&Vector3::zeros(), |_| n += 1);
        assert!(n <= 2);
    }
}

//! Summed-area table of the blocked cells, so the obstacle count B of the dynamic
//! weighted heuristic (paper section 2.4.2, equations 4-6) costs O(1) per node.

/// Prefix sums of a boolean grid: `count(x0, y0, x1, y1)` is the number of set cells in
/// an inclusive rectangle, in four lookups. Building it is O(width x height).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SummedAreaTable {
    width: usize,
    height: usize,
    /// (width + 1) x (height + 1) sums; entry (x, y) counts the cells with column < x and row < y.
    sums: Vec<u32>,
}

impl SummedAreaTable {
    /// Builds the table of a row-major grid (`width` cells per row); `is_set(i)` tells
    /// whether flat cell `i` counts.
    ///
    /// ```
    /// use fusion_nav::plan::SummedAreaTable;
    /// let cells = [true, false, false, true];
    /// let table = SummedAreaTable::new(2, 2, |i| cells[i]);
    /// assert_eq!(table.count(0, 0, 1, 1), 2);
    /// assert_eq!(table.count(1, 0, 1, 0), 0);
    /// ```
    pub fn new(width: usize, height: usize, is_set: impl Fn(usize) -> bool) -> Self {
        let stride = width + 1;
        let mut sums = vec![0u32; stride * (height + 1)];
        for y in 0..height {
            let mut row = 0u32;
            for x in 0..width {
                row += u32::from(is_set(y * width + x));
                sums[(y + 1) * stride + x + 1] = sums[y * stride + x + 1] + row;
            }
        }
        Self { width, height, sums }
    }

    /// Columns of the counted grid.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows of the counted grid.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Set cells in the inclusive rectangle spanned by columns `x0..=x1` and rows `y0..=y1`
    /// (the corners may come in either order). Coordinates must lie on the grid. O(1).
    #[inline]
    pub fn count(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> u32 {
        let (xa, xb) = if x0 <= x1 { (x0, x1 + 1) } else { (x1, x0 + 1) };
        let (ya, yb) = if y0 <= y1 { (y0, y1 + 1) } else { (y1, y0 + 1) };
        let stride = self.width + 1;
        // The sums are monotone in both directions, so the wrapping terms cancel exactly.
        self.sums[yb * stride + xb]
            .wrapping_sub(self.sums[ya * stride + xb])
            .wrapping_sub(self.sums[yb * stride + xa])
            .wrapping_add(self.sums[ya * stride + xa])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn count_matches_brute_force_on_random_grids() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let (w, h) = (rng.random_range(1..12), rng.random_range(1..12));
            let cells: Vec<bool> = (0..w * h).map(|_| rng.random_bool(0.3)).collect();
            let table = SummedAreaTable::new(w, h, |i| cells[i]);
            for _ in 0..50 {
                let (x0, x1) = (rng.random_range(0..w), rng.random_range(0..w));
                let (y0, y1) = (rng.random_range(0..h), rng.random_range(0..h));
                let mut brute = 0;
                for y in y0.min(y1)..=y0.max(y1) {
                    for x in x0.min(x1)..=x0.max(x1) {
                        brute += u32::from(cells[y * w + x]);
                    }
                }
                assert_eq!(table.count(x0, y0, x1, y1), brute, "{w}x{h} ({x0},{y0})-({x1},{y1})");
            }
        }
    }

    #[test]
    fn whole_grid_counts_every_set_cell() {
        let table = SummedAreaTable::new(3, 2, |i| i % 2 == 0);
        assert_eq!(table.count(0, 0, 2, 1), 3);
        assert_eq!(table.count(2, 1, 0, 0), 3);
    }
}

//! Clearance: an exact Euclidean distance transform of the obstacle grid.
//!
//! Inflation by a robot radius is then one lookup per cell: a cell is traversable for a
//! robot of radius r when `clearance >= r`. The transform is the linear-time separable
//! algorithm of Felzenszwalb and Huttenlocher ("Distance Transforms of Sampled
//! Functions", Theory of Computing 8, 2012), run over columns and then rows.
//!
//! Clearance of a cell is the distance from its centre to the nearest obstacle cell's
//! centre, less half a cell: roughly the distance to the obstacle's surface. Obstacle
//! cells get `-resolution / 2`, so they fail `clearance >= r` for every r >= 0, and free
//! cells next to an obstacle get `resolution / 2`. Space off the grid counts as obstacle:
//! the values are kept with a border of one obstacle cell on every side, so a lookup
//! clamped into the padded grid needs no branch for positions off the map.

use super::grid::{Cell, OccupancyGrid};
use crate::geom::{Point2, Real};

/// How far, in cells, a per-cell value ([`ClearanceMap::clearance_at`]) can read *over* the
/// exact distance from a point in that cell to the nearest obstacle surface: the value is
/// the centre's distance less half a cell, and the point may be half a cell's diagonal
/// (0.71) nearer the obstacle, so at most sqrt 2 - 1/2 = 0.914, rounded up.
pub const CLEARANCE_OVER_CELLS: Real = 0.92;
/// How far, in cells, a per-cell value can read *under* the exact point distance: half a
/// cell's diagonal, rounded up.
pub const CLEARANCE_UNDER_CELLS: Real = 0.71;
/// The whole band between the two errors above (0.92 + 0.71 = 1.63 cells), rounded up: a
/// per-cell value more than this over a threshold proves the point clear of it.
pub const CLEARANCE_BAND_CELLS: Real = 1.7;

/// Per-cell clearance in metres.
#[derive(Clone, Debug)]
pub struct ClearanceMap {
    width: usize,
    height: usize,
    resolution_m: Real,
    origin: Point2,
    /// Row-major over the grid padded by one obstacle cell on every side: `width + 2` per
    /// row, cell (x, y) at `(y + 1) * (width + 2) + x + 1`.
    padded_m: Vec<f32>,
}

impl ClearanceMap {
    /// Computes the clearance of every cell of `grid`; unknown cells are obstacles unless
    /// `unknown_is_free`. O(width x height).
    ///
    /// ```
    /// use fusion_nav::map::{ClearanceMap, OccupancyGrid, Cell};
    /// let grid = OccupancyGrid::from_ascii(&["#....."], 1.0);
    /// let clearance = ClearanceMap::new(&grid, false);
    /// assert!((clearance.clearance_m(Cell::new(3, 0)) - 0.5).abs() < 1e-6); // the map edge
    /// assert!(clearance.clearance_m(Cell::new(0, 0)) < 0.0);
    /// ```
    pub fn new(grid: &OccupancyGrid, unknown_is_free: bool) -> Self {
        // Work on a grid padded by one obstacle cell on every side.
        let (w, h) = (grid.width() + 2, grid.height() + 2);
        const INF: f64 = 1e20;
        let mut d2 = vec![INF; w * h];
        for y in 0..h {
            for x in 0..w {
                let inside = x >= 1 && y >= 1 && x <= grid.width() && y <= grid.height();
                let blocked =
                    !inside || grid.is_blocked(Cell::new(x as i32 - 1, y as i32 - 1), unknown_is_free);
                if blocked {
                    d2[y * w + x] = 0.0;
                }
            }
        }
        let n = w.max(h);
        let mut f = vec![0.0; n];
        let mut out = vec![0.0; n];
        let mut v = vec![0usize; n];
        let mut z = vec![0.0; n + 1];
        for x in 0..w {
            for y in 0..h {
                f[y] = d2[y * w + x];
            }
            edt_1d(&f[..h], &mut out[..h], &mut v, &mut z);
            for y in 0..h {
                d2[y * w + x] = out[y];
            }
        }
        for y in 0..h {
            f[..w].copy_from_slice(&d2[y * w..(y + 1) * w]);
            edt_1d(&f[..w], &mut out[..w], &mut v, &mut z);
            d2[y * w..(y + 1) * w].copy_from_slice(&out[..w]);
        }
        let res = grid.resolution_m();
        let padded_m = d2.iter().map(|&d| ((d.sqrt() - 0.5) * res) as f32).collect();
        Self {
            width: grid.width(),
            height: grid.height(),
            resolution_m: res,
            origin: grid.origin(),
            padded_m,
        }
    }

    /// Clearance of a cell in metres; cells off the grid have `-resolution / 2`.
    pub fn clearance_m(&self, cell: Cell) -> Real {
        if cell.x < 0 || cell.y < 0 || cell.x as usize >= self.width || cell.y as usize >= self.height {
            return -0.5 * self.resolution_m;
        }
        self.padded_m[self.padded_index(cell.x as usize, cell.y as usize)] as Real
    }

    /// Clearance of the cell containing a world point, metres.
    pub fn clearance_at(&self, p: Point2) -> Real {
        let x = (p.x - self.origin.x) / self.resolution_m;
        let y = (p.y - self.origin.y) / self.resolution_m;
        if !(x >= 0.0 && y >= 0.0 && x < self.width as Real && y < self.height as Real) {
            return -0.5 * self.resolution_m;
        }
        // Truncation is the floor of these non-negative values (and, unlike `floor`, not a
        // libm call on the baseline x86-64 target).
        self.padded_m[self.padded_index(x as usize, y as usize)] as Real
    }

    fn padded_index(&self, x: usize, y: usize) -> usize {
        (y + 1) * (self.width + 2) + x + 1
    }

    /// All clearances, row-major like the grid, metres.
    pub fn values(&self) -> impl Iterator<Item = f32> + '_ {
        let stride = self.width + 2;
        self.padded_m
            .chunks_exact(stride)
            .skip(1)
            .take(self.height)
            .flat_map(|row| row[1..=self.width].iter().copied())
    }

    /// All clearances with the border of one obstacle cell on every side (its value is
    /// that of an obstacle cell, `-resolution / 2`), row-major, `width + 2` per row.
    pub fn padded_values(&self) -> &[f32] {
        &self.padded_m
    }

    /// Whether a robot of `radius_m` centred in the cell touches no obstacle.
    pub fn is_traversable(&self, cell: Cell, radius_m: Real) -> bool {
        self.clearance_m(cell) >= radius_m
    }

    /// The traversability mask for a robot radius, row-major like the grid.
    pub fn traversable_mask(&self, radius_m: Real) -> Vec<bool> {
        self.values().map(|c| c as Real >= radius_m).collect()
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    pub fn resolution_m(&self) -> Real {
        self.resolution_m
    }
    /// World position of the lower-left corner of cell (0, 0), as in the grid.
    pub fn origin(&self) -> Point2 {
        self.origin
    }
}

/// One-dimensional squared distance transform of `f` (0 at obstacles, huge elsewhere)
/// into `d`; `v` and `z` are scratch of length >= n and n + 1.
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dx = q as f64 - p as f64;
        *dq = dx * dx + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: nearest blocked cell centre (padding included), less half a cell.
    fn brute(grid: &OccupancyGrid, cell: Cell) -> f64 {
        let mut best = f64::INFINITY;
        for y in -1..=grid.height() as i32 {
            for x in -1..=grid.width() as i32 {
                if grid.is_blocked(Cell::new(x, y), false) {
                    let d = (((x - cell.x).pow(2) + (y - cell.y).pow(2)) as f64).sqrt();
                    best = best.min(d);
                }
            }
        }
        (best - 0.5) * grid.resolution_m()
    }

    #[test]
    fn matches_brute_force() {
        let grid = OccupancyGrid::from_ascii(
            &["..........", "...#......", "..........", "......##..", ".?........", ".........#"],
            0.1,
        );
        let clearance = ClearanceMap::new(&grid, false);
        for y in 0..grid.height() as i32 {
            for x in 0..grid.width() as i32 {
                let c = Cell::new(x, y);
                assert!((clearance.clearance_m(c) - brute(&grid, c)).abs() < 1e-5, "{c:?}");
            }
        }
    }

    #[test]
    fn unknown_counts_as_obstacle_only_when_asked() {
        let grid = OccupancyGrid::from_ascii(&["...", ".?.", "..."], 1.0);
        assert!(ClearanceMap::new(&grid, false).clearance_m(Cell::new(1, 1)) < 0.0);
        assert!(ClearanceMap::new(&grid, true).clearance_m(Cell::new(1, 1)) > 0.0);
    }
}

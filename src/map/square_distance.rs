//! Exact distance from any point to the nearest blocked cell, cells taken as squares.
//!
//! The clearance map answers per cell (centre to centre); a controller checking robot
//! poses needs the distance from the pose itself to the obstacles' surfaces, which can be
//! up to 1.6 cells off the per-cell value. [`SquareDistance`] answers that exactly in a few
//! dozen operations: for each free cell it keeps the short list of blocked cells that can be
//! nearest to some point of the cell, and takes the minimum over them.
//!
//! Why the list is short and complete: let `D` be the cell's centre-to-centre distance to
//! the nearest blocked cell (the exact EDT behind [`ClearanceMap`]), in cells. A point `q`
//! of the cell is within `sqrt(2)/2` of the cell's centre, so its distance to that nearest
//! blocked square is at most `D + sqrt(2)/2`; and any square whose centre is `e` from the
//! cell's centre is at least `e - sqrt(2)` from `q`. So the nearest square has its centre
//! within `D + 2.13` of the cell's centre and no nearer than `D`: an annulus about two cells
//! wide. Of the blocked cells there only those with a free 4-neighbour can be nearest (the
//! nearest point lies on the obstacles' boundary).
//!
//! The lists are built per 16 x 16 tile on first use (`OnceLock`), so memory follows where
//! robots drive, not the size of the map; answers do not depend on the order tiles were
//! built in. Space off the grid counts as blocked, as everywhere else.

use std::sync::OnceLock;

use super::{Cell, ClearanceMap, OccupancyGrid};

use crate::geom::{Point2, Real};

/// Tile side, cells.
const TILE: usize = 16;
/// The annulus's width beyond `D`, cells: `sqrt(2) + sqrt(2) / 2` and a little for rounding.
const ANNULUS_CELLS: Real = 2.15;

/// Exact point-to-obstacle distances over a grid (cells as squares, off the grid blocked).
#[derive(Debug)]
pub struct SquareDistance {
    width: usize,
    height: usize,
    resolution_m: Real,
    origin: Point2,
    /// Centre-to-centre distance to the nearest blocked cell, in cells (0 when blocked).
    centre_cells: Vec<f32>,
    /// Over the grid padded by one cell: blocked with a free 4-neighbour.
    boundary: Vec<bool>,
    tiles_x: usize,
    tiles: Vec<OnceLock<Tile>>,
}

/// The candidate lists of one tile: cell `i` of the tile (row-major) has the squares
/// `squares[start[i]..start[i + 1]]`, nearest first by their distance to the cell.
#[derive(Debug, Default)]
struct Tile {
    start: Vec<u32>,
    squares: Vec<Candidate>,
}

/// A blocked square that can be nearest to some point of a cell.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// Lower-left corner, world metres.
    corner: [Real; 2],
    /// Squared distance between the square and the cell (a lower bound for every point of
    /// the cell), square metres, a hair low so that rounding cannot make it exceed the
    /// computed distance of a point.
    floor2: Real,
}

impl SquareDistance {
    /// Prepares the lookups for `grid` with the clearance computed under the same
    /// `unknown_is_free` rule. O(width x height); the candidate lists come later, per tile.
    pub fn new(grid: &OccupancyGrid, clearance: &ClearanceMap, unknown_is_free: bool) -> Self {
        let (w, h) = (grid.width(), grid.height());
        let res = grid.resolution_m();
        let centre_cells = clearance.values().map(|c| (c as Real / res + 0.5).max(0.0) as f32).collect();
        let (pw, ph) = (w + 2, h + 2);
        let blocked = |x: i64, y: i64| {
            x < 0
                || y < 0
                || x as usize >= pw
                || y as usize >= ph
                || grid.is_blocked(Cell::new(x as i32 - 1, y as i32 - 1), unknown_is_free)
        };
        let mut boundary = vec![false; pw * ph];
        for y in 0..ph as i64 {
            for x in 0..pw as i64 {
                boundary[y as usize * pw + x as usize] = blocked(x, y)
                    && [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dy)| !blocked(x + dx, y + dy));
            }
        }
        let tiles_x = w.div_ceil(TILE);
        let tiles = (0..tiles_x * h.div_ceil(TILE)).map(|_| OnceLock::new()).collect();
        Self {
            width: w,
            height: h,
            resolution_m: res,
            origin: grid.origin(),
            centre_cells,
            boundary,
            tiles_x,
            tiles,
        }
    }

    /// Distance from `q` to the nearest blocked cell's square, metres, or `within_m` when
    /// none is nearer; 0 inside a blocked cell (or off the grid).
    ///
    /// ```
    /// use fusion_nav::geom::Point2;
    /// use fusion_nav::map::{ClearanceMap, OccupancyGrid, SquareDistance};
    /// let mut rows = vec!["......."; 7];
    /// rows[3] = ".....#."; // cell (5, 3) blocked: the square [5, 6] x [3, 4]
    /// let grid = OccupancyGrid::from_ascii(&rows, 1.0);
    /// let exact = SquareDistance::new(&grid, &ClearanceMap::new(&grid, false), false);
    /// let d = exact.distance_m(Point2::new(3.5, 2.5), 10.0); // to its corner (5, 3)
    /// assert!((d - (1.5f64 * 1.5 + 0.5 * 0.5).sqrt()).abs() < 1e-12);
    /// assert_eq!(exact.distance_m(Point2::new(3.5, 2.5), 1.0), 1.0); // capped
    /// assert_eq!(exact.distance_m(Point2::new(5.5, 3.5), 10.0), 0.0); // inside
    /// ```
    pub fn distance_m(&self, q: Point2, within_m: Real) -> Real {
        let fx = (q.x - self.origin.x) / self.resolution_m;
        let fy = (q.y - self.origin.y) / self.resolution_m;
        // Truncation is the floor here: both are non-negative (`floor` is a libm call on
        // the baseline x86-64 target).
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.width as Real && fy < self.height as Real) {
            let cell = [fx.floor().clamp(-1e9, 1e9) as i32, fy.floor().clamp(-1e9, 1e9) as i32];
            return self.square_distance2(q, self.corner(cell)).sqrt().min(within_m);
        }
        let (x, y) = (fx as usize, fy as usize);
        if self.centre_cells[y * self.width + x] < 0.5 {
            return self.square_distance2(q, self.corner([x as i32, y as i32])).sqrt().min(within_m);
        }
        let tile = self.tiles[(y / TILE) * self.tiles_x + x / TILE]
            .get_or_init(|| self.build_tile(x / TILE, y / TILE));
        let i = (y % TILE) * TILE + x % TILE;
        let squares = &tile.squares[tile.start[i] as usize..tile.start[i + 1] as usize];
        // Nearest to the cell first: once a square's distance to the whole cell exceeds
        // the best found, so do all that follow. The square root is monotone, so one at the
        // end gives the same minimum.
        let within2 = within_m * within_m;
        let mut best2 = Real::INFINITY;
        for c in squares {
            if c.floor2 > best2 || c.floor2 > within2 {
                break;
            }
            let d2 = self.square_distance2(q, c.corner);
            if d2 < best2 {
                best2 = d2;
            }
        }
        best2.sqrt().min(within_m)
    }

    /// World position of the lower-left corner of cell `b`.
    #[inline]
    fn corner(&self, b: [i32; 2]) -> [Real; 2] {
        let res = self.resolution_m;
        [self.origin.x + b[0] as Real * res, self.origin.y + b[1] as Real * res]
    }

    /// Squared distance from `q` to the square with lower-left corner `lo`, square metres.
    #[inline]
    fn square_distance2(&self, q: Point2, lo: [Real; 2]) -> Real {
        // Plain comparisons (one `maxsd` each): `f64::max` also orders NaNs, which cannot
        // occur here and costs three more instructions per call on the hot path.
        let max = |a: Real, b: Real| if a > b { a } else { b };
        let res = self.resolution_m;
        let ex = max(max(lo[0] - q.x, q.x - lo[0] - res), 0.0);
        let ey = max(max(lo[1] - q.y, q.y - lo[1] - res), 0.0);
        ex * ex + ey * ey
    }

    /// The candidate lists of the free cells of one tile (blocked cells get none).
    fn build_tile(&self, tx: usize, ty: usize) -> Tile {
        let pw = self.width + 2;
        let mut tile = Tile { start: Vec::with_capacity(TILE * TILE + 1), squares: Vec::new() };
        let res2 = self.resolution_m * self.resolution_m;
        let mut cell_squares = Vec::new();
        for j in 0..TILE {
            for i in 0..TILE {
                tile.start.push(tile.squares.len() as u32);
                let (x, y) = (tx * TILE + i, ty * TILE + j);
                if x >= self.width || y >= self.height {
                    continue;
                }
                let d = self.centre_cells[y * self.width + x] as Real;
                if d < 0.5 {
                    continue;
                }
                let outer = d + ANNULUS_CELLS;
                let inner2 = (d - 0.01).max(0.0).powi(2);
                let reach = outer.ceil() as i64;
                for dy in -reach..=reach {
                    let rem = outer * outer - (dy * dy) as Real;
                    if rem < 0.0 {
                        continue;
                    }
                    let x_out = rem.sqrt().floor() as i64;
                    // Cells nearer than `d` are free (that is what `d` means): skip them.
                    let x_in = (inner2 - (dy * dy) as Real).max(0.0).sqrt().ceil() as i64;
                    let mut visit = |dx: i64| {
                        let (bx, by) = (x as i64 + dx, y as i64 + dy);
                        if bx < -1 || by < -1 || bx > self.width as i64 || by > self.height as i64 {
                            return;
                        }
                        if self.boundary[(by + 1) as usize * pw + (bx + 1) as usize] {
                            let gap = |d: i64| (d.abs() - 1).max(0) as Real;
                            let floor2 = (gap(dx).powi(2) + gap(dy).powi(2)) * res2 * (1.0 - 1e-9);
                            cell_squares
                                .push(Candidate { corner: self.corner([bx as i32, by as i32]), floor2 });
                        }
                    };
                    if x_in == 0 {
                        (-x_out..=x_out).for_each(&mut visit);
                    } else {
                        (-x_out..=-x_in).for_each(&mut visit);
                        (x_in..=x_out).for_each(&mut visit);
                    }
                }
                cell_squares.sort_by(|a: &Candidate, b| a.floor2.total_cmp(&b.floor2));
                tile.squares.append(&mut cell_squares);
            }
        }
        tile.start.push(tile.squares.len() as u32);
        tile
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Brute force over every blocked cell of the grid padded by one.
    fn brute(grid: &OccupancyGrid, q: Point2) -> Real {
        let res = grid.resolution_m();
        let mut best = Real::INFINITY;
        for y in -1..=grid.height() as i32 {
            for x in -1..=grid.width() as i32 {
                if grid.is_blocked(Cell::new(x, y), false) {
                    let lo =
                        Point2::new(grid.origin().x + x as Real * res, grid.origin().y + y as Real * res);
                    let ex = (lo.x - q.x).max(q.x - lo.x - res).max(0.0);
                    let ey = (lo.y - q.y).max(q.y - lo.y - res).max(0.0);
                    best = best.min((ex * ex + ey * ey).sqrt());
                }
            }
        }
        best
    }

    #[test]
    fn matches_brute_force_on_random_grids() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for round in 0..6 {
            let (w, h) = (rng.random_range(5..40), rng.random_range(5..40));
            let density = [0.02, 0.1, 0.3][round % 3];
            let rows: Vec<String> = (0..h)
                .map(|_| (0..w).map(|_| if rng.random_bool(density) { '#' } else { '.' }).collect())
                .collect();
            let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
            let res = [1.0, 0.05, 0.1][round % 3];
            let grid = OccupancyGrid::from_ascii(&rows, res);
            let exact = SquareDistance::new(&grid, &ClearanceMap::new(&grid, false), false);
            let (lo, hi) = grid.bounds();
            for _ in 0..3000 {
                let q = Point2::new(
                    rng.random_range(lo.x - res..hi.x + res),
                    rng.random_range(lo.y - res..hi.y + res),
                );
                let want = brute(&grid, q);
                assert_eq!(exact.distance_m(q, Real::INFINITY), want, "{q:?} on {w}x{h}");
                assert_eq!(exact.distance_m(q, 0.3 * res), want.min(0.3 * res), "{q:?} capped");
            }
        }
    }
}

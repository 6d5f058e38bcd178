//! Obstacles sensed off the map, remembered by cell: the memory a navigator replans around,
//! and the layer the robots of one map share ([`crate::fleet::Fleet`]).
//!
//! Cells are marked where sensed points land, and cleared by line of sight: a sensed ray
//! that passes through a remembered cell on its way to its hit frees it, as the obstacle
//! layer of Nav2's costmap clears by raytracing ([`seen_through`]). A cell not seen again
//! for a time to live is forgotten ([`ObstacleLayer::decay`]). The layer holds at most a
//! stated number of cells, and drops the longest unseen first.
//!
//! Pure and deterministic: time is an argument, and iteration is in cell order.

use std::collections::{BTreeMap, BTreeSet};

use super::{Cell, OccupancyGrid};
use crate::geom::{Point2, Real};

/// The most cells an [`ObstacleLayer::default`] remembers (a 64 m x 64 m pallet yard's worth
/// of 1 m pallets' rims at 5 cm; a layer this full costs a replan overlay copy of 4096 cells).
pub const MAX_OBSTACLE_CELLS: usize = 4096;

/// How long a remembered cell lasts unseen by default, seconds.
pub const DEFAULT_OBSTACLE_TTL_S: Real = 30.0;

/// What one robot's sensing did to the layer in one step, for the fleet to do the same.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SensedCells {
    /// Cells where sensed points off the map landed, sorted, no repeats.
    pub marked: Vec<Cell>,
    /// Remembered cells a sensed ray passed through, sorted, no repeats.
    pub cleared: Vec<Cell>,
}

impl SensedCells {
    /// Whether the step marked and cleared nothing.
    pub fn is_empty(&self) -> bool {
        self.marked.is_empty() && self.cleared.is_empty()
    }
}

/// Remembered obstacle cells, each with the time it was last seen, seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleLayer {
    cells: BTreeMap<Cell, Real>,
    cap: usize,
}

impl Default for ObstacleLayer {
    /// An empty layer of at most [`MAX_OBSTACLE_CELLS`] cells.
    fn default() -> Self {
        Self::new(MAX_OBSTACLE_CELLS)
    }
}

impl ObstacleLayer {
    /// An empty layer that remembers at most `cap` cells.
    pub fn new(cap: usize) -> Self {
        Self { cells: BTreeMap::new(), cap }
    }

    /// Marks `cells` as seen at `now_s`, then drops the longest unseen cells (on a tie, the
    /// greatest) beyond the cap. O(k log n) for k cells, O(n log n) when over the cap.
    ///
    /// ```
    /// use fusion_nav::map::{Cell, ObstacleLayer};
    ///
    /// let mut layer = ObstacleLayer::new(2);
    /// layer.mark([Cell::new(1, 1)], 0.0);
    /// layer.mark([Cell::new(2, 2), Cell::new(3, 3)], 1.0);
    /// assert_eq!(layer.cells().collect::<Vec<_>>(), [Cell::new(2, 2), Cell::new(3, 3)]);
    /// ```
    pub fn mark(&mut self, cells: impl IntoIterator<Item = Cell>, now_s: Real) {
        for cell in cells {
            self.cells.insert(cell, now_s);
        }
        if self.cells.len() > self.cap {
            let mut by_age: Vec<(Real, Cell)> = self.cells.iter().map(|(c, t)| (*t, *c)).collect();
            by_age.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| b.1.cmp(&a.1)));
            let excess = self.cells.len() - self.cap;
            for (_, cell) in by_age.into_iter().take(excess) {
                self.cells.remove(&cell);
            }
        }
    }

    /// Forgets `cells` (a ray saw through them).
    pub fn clear(&mut self, cells: &[Cell]) {
        for cell in cells {
            self.cells.remove(cell);
        }
    }

    /// Does what a robot's step did ([`SensedCells`]): clears, then marks at `now_s`.
    pub fn apply(&mut self, sensed: &SensedCells, now_s: Real) {
        self.clear(&sensed.cleared);
        self.mark(sensed.marked.iter().copied(), now_s);
    }

    /// Forgets the cells unseen for longer than `ttl_s` at `now_s`: a cell seen at `t` is
    /// remembered up to `t + ttl_s` inclusive. O(n).
    pub fn decay(&mut self, now_s: Real, ttl_s: Real) {
        self.cells.retain(|_, seen| now_s - *seen <= ttl_s);
    }

    /// Whether `cell` is remembered.
    pub fn contains(&self, cell: Cell) -> bool {
        self.cells.contains_key(&cell)
    }

    /// The remembered cells, in cell order.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.cells.keys().copied()
    }

    /// The remembered cells within `range` cells of `near` along both axes last seen at
    /// `seen_since_s` or later, in cell order. O(log n + the cells in the band of columns).
    pub fn near(&self, near: Cell, range: i32, seen_since_s: Real) -> Vec<Cell> {
        let (x0, x1) = (near.x.saturating_sub(range), near.x.saturating_add(range));
        let (y0, y1) = (near.y.saturating_sub(range), near.y.saturating_add(range));
        self.cells
            .range(Cell::new(x0, i32::MIN)..=Cell::new(x1, i32::MAX))
            .filter(|(c, seen)| (y0..=y1).contains(&c.y) && **seen >= seen_since_s)
            .map(|(c, _)| *c)
            .collect()
    }

    /// How many cells are remembered.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// The cells of `candidates` that the rays from `origin` to `points` pass through: for each
/// point, the cells strictly between the origin's cell and the point's own cell (the hit),
/// sorted, no repeats. A ray is walked only when the candidates' bounding box meets its
/// own; each walk is O(cells crossed).
pub fn seen_through(
    grid: &OccupancyGrid,
    origin: Point2,
    points: &[Point2],
    candidates: &BTreeSet<Cell>,
) -> Vec<Cell> {
    let (Some(first), Some(last)) = (candidates.first(), candidates.last()) else { return Vec::new() };
    let (min_y, max_y) =
        candidates.iter().fold((i32::MAX, i32::MIN), |(lo, hi), c| (lo.min(c.y), hi.max(c.y)));
    let (min_x, max_x) = (first.x, last.x);
    let from = grid.world_to_cell(origin);
    let mut seen = BTreeSet::new();
    for p in points {
        let to = grid.world_to_cell(*p);
        let misses = from.x.max(to.x) < min_x
            || from.x.min(to.x) > max_x
            || from.y.max(to.y) < min_y
            || from.y.min(to.y) > max_y;
        if misses {
            continue;
        }
        walk_between(grid, origin, *p, |cell| {
            if candidates.contains(&cell) {
                seen.insert(cell);
            }
        });
    }
    seen.into_iter().collect()
}

/// Calls `visit` on each cell the segment from `a` to `b` crosses, strictly between the cell
/// of `a` and the cell of `b`, in order (the grid traversal of Amanatides and Woo, as
/// [`super::cast_ray`]). Exactly |dx| + |dy| - 1 cells for cells dx, dy apart, so the walk
/// ends at `b`'s cell whatever the rounding.
fn walk_between(grid: &OccupancyGrid, a: Point2, b: Point2, mut visit: impl FnMut(Cell)) {
    let res = grid.resolution_m();
    let o = grid.origin();
    let (start, end) = (grid.world_to_cell(a), grid.world_to_cell(b));
    let d = b - a;
    let (sx, sy) = ((end.x - start.x).signum(), (end.y - start.y).signum());
    let boundary = |c: i32, s: i32| (c + if s > 0 { 1 } else { 0 }) as Real * res;
    let crossing = |from: Real, c: i32, s: i32, o: Real, d: Real| {
        if s == 0 || d.abs() < 1e-12 { Real::INFINITY } else { (o + boundary(c, s) - from) / d }
    };
    let mut t_x = crossing(a.x, start.x, sx, o.x, d.x);
    let mut t_y = crossing(a.y, start.y, sy, o.y, d.y);
    let t_dx = if sx == 0 { Real::INFINITY } else { res / d.x.abs().max(1e-12) };
    let t_dy = if sy == 0 { Real::INFINITY } else { res / d.y.abs().max(1e-12) };
    let mut cell = start;
    let steps = (end.x - start.x).unsigned_abs() + (end.y - start.y).unsigned_abs();
    for _ in 1..steps {
        // Step along x when it crosses first, unless x is done (then y must be the one left).
        let along_x = cell.y == end.y || (cell.x != end.x && t_x < t_y);
        if along_x {
            cell = Cell::new(cell.x + sx, cell.y);
            t_x += t_dx;
        } else {
            cell = Cell::new(cell.x, cell.y + sy);
            t_y += t_dy;
        }
        visit(cell);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> OccupancyGrid {
        OccupancyGrid::free(20, 20, 1.0, Point2::origin())
    }

    #[test]
    fn marked_cells_are_remembered_in_cell_order_and_marking_again_refreshes() {
        let mut layer = ObstacleLayer::default();
        layer.mark([Cell::new(5, 1), Cell::new(2, 3)], 1.0);
        layer.mark([Cell::new(5, 1)], 4.0);
        assert_eq!(layer.cells().collect::<Vec<_>>(), [Cell::new(2, 3), Cell::new(5, 1)]);
        layer.decay(32.0, 30.0);
        assert_eq!(layer.cells().collect::<Vec<_>>(), [Cell::new(5, 1)], "refreshed at 4 s");
    }

    #[test]
    fn a_cell_decays_exactly_after_its_time_to_live() {
        let mut layer = ObstacleLayer::default();
        layer.mark([Cell::new(1, 1)], 2.0);
        layer.decay(2.0 + 30.0, 30.0);
        assert!(layer.contains(Cell::new(1, 1)), "still remembered at exactly the time to live");
        layer.decay(2.0 + 30.0 + 1e-6, 30.0);
        assert!(layer.is_empty(), "gone just after");
    }

    #[test]
    fn beyond_the_cap_the_longest_unseen_go_first() {
        let mut layer = ObstacleLayer::new(3);
        for (i, t) in [(0, 5.0), (1, 1.0), (2, 3.0)] {
            layer.mark([Cell::new(i, 0)], t);
        }
        layer.mark([Cell::new(7, 7), Cell::new(8, 8)], 6.0);
        assert_eq!(layer.len(), 3);
        assert_eq!(layer.cells().collect::<Vec<_>>(), [Cell::new(0, 0), Cell::new(7, 7), Cell::new(8, 8)]);
    }

    #[test]
    fn a_ray_through_a_remembered_cell_clears_it_but_not_its_hit_nor_cells_beside_it() {
        let grid = grid();
        let candidates: BTreeSet<Cell> = [Cell::new(5, 2), Cell::new(9, 2), Cell::new(5, 4)].into();
        // From (0.5, 2.5) to a hit at (9.5, 2.5): through (5, 2), ending in (9, 2).
        let seen = seen_through(&grid, Point2::new(0.5, 2.5), &[Point2::new(9.5, 2.5)], &candidates);
        assert_eq!(seen, [Cell::new(5, 2)]);
        // A ray that stops short of the cell does not clear it.
        let short = seen_through(&grid, Point2::new(0.5, 2.5), &[Point2::new(4.5, 2.5)], &candidates);
        assert!(short.is_empty());
        let mut layer = ObstacleLayer::default();
        layer.mark(candidates.iter().copied(), 0.0);
        layer.apply(&SensedCells { marked: vec![Cell::new(9, 2)], cleared: seen }, 1.0);
        assert_eq!(layer.cells().collect::<Vec<_>>(), [Cell::new(5, 4), Cell::new(9, 2)]);
    }

    #[test]
    fn a_diagonal_walk_crosses_each_cell_between_once_and_ends_at_the_hit() {
        let grid = grid();
        let mut cells = Vec::new();
        walk_between(&grid, Point2::new(0.5, 0.2), Point2::new(3.5, 2.9), |c| cells.push(c));
        assert_eq!(cells.len(), 3 + 2 - 1);
        let mut at = Cell::new(0, 0);
        for c in cells.iter().chain([&Cell::new(3, 2)]) {
            assert_eq!((c.x - at.x).abs() + (c.y - at.y).abs(), 1, "{cells:?}");
            at = *c;
        }
        let mut none = Vec::new();
        walk_between(&grid, Point2::new(0.5, 0.5), Point2::new(0.9, 0.9), |c| none.push(c));
        assert!(none.is_empty(), "same cell");
    }

    #[test]
    fn near_takes_the_cells_of_the_square_around_a_cell() {
        let mut layer = ObstacleLayer::default();
        layer.mark([Cell::new(0, 0), Cell::new(3, 3), Cell::new(3, 9), Cell::new(9, 3)], 0.0);
        layer.mark([Cell::new(1, 1)], 5.0);
        let near = [Cell::new(0, 0), Cell::new(1, 1), Cell::new(3, 3)];
        assert_eq!(layer.near(Cell::new(2, 2), 2, Real::NEG_INFINITY), near);
        assert_eq!(layer.near(Cell::new(2, 2), 2, 1.0), [Cell::new(1, 1)], "seen since 1 s");
    }
}

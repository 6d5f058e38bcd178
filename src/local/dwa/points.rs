//! Sensed obstacle points: an `rstar` R-tree plus a robot-centred distance grid for O(1)
//! lower-bound lookups, refined by the tree near the contact threshold.

use rstar::RTree;

use crate::geom::{Point2, Real};
use crate::map::{CLEARANCE_OVER_CELLS, CellState, ClearanceMap, OccupancyGrid};

/// Sensed obstacle points: an `rstar` R-tree of the points near the robot, and a
/// robot-centred distance grid over the same points for O(1) lower-bound lookups; lookups
/// close to collision are refined with an exact nearest-neighbour query.
#[derive(Debug, Default)]
pub struct PointIndex {
    tree: Option<RTree<[Real; 2]>>,
    grid: Option<ClearanceMap>,
    origin: Point2,
    side: usize,
    inv_resolution: Real,
    resolution_m: Real,
    cap_m: Real,
    refine_below_m: Real,
}

impl PointIndex {
    /// Indexes the points within `reach_m + cap_m` of `centre` (farther points cannot
    /// matter: clearances are only needed up to `cap_m` on poses within `reach_m`).
    /// Lookups whose answer could fall on either side of `refine_below_m` are refined by an
    /// exact R-tree query, so comparisons with it are exact. O(n log n + (reach / resolution)^2).
    pub fn new(
        points: &[Point2],
        centre: Point2,
        reach_m: Real,
        cap_m: Real,
        resolution_m: Real,
        refine_below_m: Real,
    ) -> Self {
        let res = resolution_m.max(0.01);
        let half = reach_m.max(0.0) + cap_m.max(0.0) + 3.0 * res;
        let near: Vec<[Real; 2]> = points
            .iter()
            .filter(|p| (p.x - centre.x).abs() <= half && (p.y - centre.y).abs() <= half)
            .map(|p| [p.x, p.y])
            .collect();
        if near.is_empty() {
            return Self { cap_m, refine_below_m, resolution_m: res, ..Self::default() };
        }
        let n = (2.0 * half / res).ceil() as usize + 1;
        let origin = Point2::new(centre.x - half, centre.y - half);
        let mut grid = OccupancyGrid::free(n, n, res, origin);
        for p in &near {
            grid.set(grid.world_to_cell(Point2::new(p[0], p[1])), CellState::Occupied);
        }
        let clearance = ClearanceMap::new(&grid, true);
        Self {
            tree: Some(RTree::bulk_load(near)),
            grid: Some(clearance),
            origin,
            side: n,
            inv_resolution: 1.0 / res,
            resolution_m: res,
            cap_m,
            refine_below_m,
        }
    }

    /// Whether no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.tree.is_none()
    }

    /// Distance from `p` to the nearest indexed point, metres, capped at the index's cap
    /// (a lower bound, at most 2.9 grid cells low; exact on which side of the refinement
    /// threshold it lies).
    pub fn distance_m(&self, p: Point2) -> Real {
        self.lower_bound_m(p).min(self.cap_m)
    }

    /// Like [`Self::distance_m`] but not capped: a lower bound on the distance to the
    /// nearest point, at most 2.9 cells low, exact where it decides which side of the
    /// refinement threshold the point lies (far from every point: the grid edge's distance). Within a
    /// cell and a half it is 1-Lipschitz, so callers may skip lookups along a trajectory.
    pub fn lower_bound_m(&self, p: Point2) -> Real {
        let Some(grid) = &self.grid else { return Real::INFINITY };
        let fx = (p.x - self.origin.x) * self.inv_resolution;
        let fy = (p.y - self.origin.y) * self.inv_resolution;
        // Off the grid counts as far: poses beyond the indexed reach are not asked about.
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.side as Real && fy < self.side as Real) {
            return self.cap_m;
        }
        let cell = grid.padded_values()[(fy as usize + 1) * (self.side + 2) + fx as usize + 1] as Real;
        // Cell-centre distance minus half a cell, so the point-to-point distance is at
        // least this minus (sqrt 2 - 1/2) cells.
        let lower = cell - CLEARANCE_OVER_CELLS * self.resolution_m;
        // The true distance is in [lower, lower + 2.9 cells]: refine only when that band
        // straddles the threshold.
        if lower < self.refine_below_m && lower + 2.9 * self.resolution_m >= self.refine_below_m {
            self.exact_distance_m(p)
        } else {
            lower
        }
    }

    /// Exact distance from `p` to the nearest indexed point (infinite when empty).
    pub fn exact_distance_m(&self, p: Point2) -> Real {
        self.tree
            .as_ref()
            .and_then(|t| t.nearest_neighbor(&[p.x, p.y]))
            .map_or(Real::INFINITY, |q| ((q[0] - p.x).powi(2) + (q[1] - p.y).powi(2)).sqrt())
    }
}

//! Keep-out zones in planning: a [`PlanningMap`] derived from a base map with zones
//! rasterised as occupied cells ([`PlanningMap::with_keep_out`]) remembers its base and
//! which cells are keep-out, so an endpoint in a zone is told apart from one in a wall,
//! and a start inside a zone leaves it by the shortest way ([`escape`]).
//!
//! The base map is never changed: the derived map owns a copy of its grid.

use std::collections::BinaryHeap;
use std::sync::Arc;

use super::postprocess::{path_headings, remove_collinear};
use super::{Endpoint, PathReport, Plan, PlanError, PlanRequest, PlanningMap};
use crate::geom::{Point2, Real};
use crate::map::{Cell, CellState, OccupancyGrid, Polygon};

/// Cost of an orthogonal step of the escape search; a diagonal costs [`DIAGONAL`].
const ORTHOGONAL: u64 = 1000;
/// sqrt 2 x [`ORTHOGONAL`], rounded.
const DIAGONAL: u64 = 1414;

/// What a derived map knows of its zones: the map without them and the keep-out cells.
#[derive(Debug, Clone)]
pub(super) struct KeepOut {
    /// The map without its zones (nor any overlay).
    base: Arc<PlanningMap>,
    /// Per grid index, whether a zone takes the cell.
    cells: Arc<Vec<bool>>,
}

impl PlanningMap {
    /// The map `base` with every cell a zone meets ([`Polygon::cells`]) occupied: what a
    /// planner sees while the zones are in force. `base` is not changed (its grid is
    /// copied). Zones off the map take nothing. O(cells of the map + cells of the zones).
    ///
    /// ```
    /// use std::sync::Arc;
    /// use fusion_nav::geom::Point2;
    /// use fusion_nav::map::{Cell, OccupancyGrid, Polygon};
    /// use fusion_nav::plan::PlanningMap;
    /// let base = Arc::new(PlanningMap::new(OccupancyGrid::free(10, 10, 1.0, Point2::origin())));
    /// let zone = Polygon::try_new(vec![Point2::new(2.0, 2.0), Point2::new(4.0, 2.0), Point2::new(3.0, 4.0)], 8).unwrap();
    /// let map = PlanningMap::with_keep_out(base.clone(), &[zone]);
    /// assert!(map.in_keep_out(Cell::new(3, 3)) && !map.in_keep_out(Cell::new(6, 6)));
    /// assert!(!base.grid().is_blocked(Cell::new(3, 3), false));
    /// ```
    pub fn with_keep_out(base: Arc<PlanningMap>, zones: &[Polygon]) -> Self {
        let mut grid = base.grid().clone();
        let mut cells = vec![false; grid.len()];
        for zone in zones {
            let _ = zone.for_each_cell(base.grid(), |cell| {
                if let Some(i) = grid.index(cell) {
                    cells[i] = true;
                }
                grid.set(cell, CellState::Occupied);
            });
        }
        let mut map = Self::new(grid);
        map.keep_out = Some(KeepOut { base, cells: Arc::new(cells) });
        map
    }

    /// This map with `overlay`'s cells occupied too (sensed obstacles), keeping its
    /// keep-out layer, so a start inside a zone can still leave it.
    pub fn with_overlay(&self, overlay: &[Cell]) -> Self {
        let mut grid = self.grid.clone();
        for cell in overlay {
            grid.set(*cell, CellState::Occupied);
        }
        let mut map = Self::new(grid);
        map.keep_out = self.keep_out.clone();
        map
    }

    /// Whether a keep-out zone takes `cell` (false off the grid and on maps without zones).
    pub fn in_keep_out(&self, cell: Cell) -> bool {
        match (&self.keep_out, self.grid.index(cell)) {
            (Some(keep_out), Some(i)) => keep_out.cells[i],
            _ => false,
        }
    }

    /// The map without its zones, when it has a keep-out layer.
    pub fn keep_out_base(&self) -> Option<&Arc<PlanningMap>> {
        self.keep_out.as_ref().map(|k| &k.base)
    }
}

/// When the request's start stands where only keep-out zones stop a robot of its radius
/// (in a zone, or nearer one than its radius, but clear on the base map): the shortest
/// 8-connected way, without corner cutting, over cells the base map lets the robot
/// occupy, to the nearest cell the zones leave free. Its points are the start, then cell
/// centres, the last being the exit. `None` when the start is not held by a zone.
/// O(cells searched x log) and at most the request's `max_expansions` cells.
pub(super) fn escape(map: &PlanningMap, request: &PlanRequest) -> Result<Option<Vec<Point2>>, PlanError> {
    let Some(base) = map.keep_out_base() else { return Ok(None) };
    let grid = map.grid();
    let start = grid.world_to_cell(request.start);
    let (radius, unknown) = (request.robot_radius_m, request.unknown_is_free);
    let held = grid.contains(start)
        && !map.clearance(unknown).is_traversable(start, radius)
        && base.clearance(unknown).is_traversable(start, radius);
    if !held {
        return Ok(None);
    }
    let walkable = base.passable(radius, unknown);
    let free = map.passable(radius, unknown);
    let width = grid.width();
    let index = |c: Cell| c.y as usize * width + c.x as usize;
    let mut cost = vec![u64::MAX; grid.len()];
    let mut parent = vec![usize::MAX; grid.len()];
    let mut queue = BinaryHeap::new();
    cost[index(start)] = 0;
    queue.push(std::cmp::Reverse((0, index(start))));
    let budget = request.limits.max_expansions.unwrap_or(usize::MAX);
    let mut expanded = 0;
    while let Some(std::cmp::Reverse((g, i))) = queue.pop() {
        if g > cost[i] {
            continue;
        }
        let cell = grid.cell_of(i);
        if free.is_passable(cell) {
            return Ok(Some(trace(grid, &parent, i, request.start)));
        }
        expanded += 1;
        if expanded > budget {
            return Err(PlanError::ExpansionLimit(budget));
        }
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let next = Cell::new(cell.x + dx, cell.y + dy);
            if !walkable.can_step(cell, next) {
                continue;
            }
            let step = if dx != 0 && dy != 0 { DIAGONAL } else { ORTHOGONAL };
            let j = index(next);
            if g + step < cost[j] {
                cost[j] = g + step;
                parent[j] = i;
                queue.push(std::cmp::Reverse((g + step, j)));
            }
        }
    }
    Err(PlanError::InKeepOut(Endpoint::Start, request.start.x, request.start.y))
}

/// The escape's points: `start`, then the centres of the cells from the start's to `exit`.
fn trace(grid: &OccupancyGrid, parent: &[usize], exit: usize, start: Point2) -> Vec<Point2> {
    let mut cells = vec![exit];
    while let Some(&p) = parent.get(*cells.last().expect("not empty")).filter(|&&p| p != usize::MAX) {
        cells.push(p);
    }
    cells.reverse();
    let mut points = vec![start];
    // The first cell is the start's own: its centre is skipped, the start stands for it.
    points.extend(cells.iter().skip(1).map(|&i| grid.cell_center(grid.cell_of(i))));
    if points.len() == 1 {
        points.push(grid.cell_center(grid.cell_of(exit)));
    }
    points
}

/// Puts the escape `way` (from [`escape`]) before `plan`, which starts at the way's exit:
/// every path of the plan starts at the request's start, goes the way out (sampled at the
/// smoothing's spacing on the smoothed path) and goes on as planned; headings are measured
/// anew and [`Plan::keep_out_exit`] is the exit.
pub(super) fn prepend_escape(plan: &mut Plan, way: &[Point2], request: &PlanRequest, grid: &OccupancyGrid) {
    let exit = *way.last().expect("an escape has two points or more");
    let join = |head: Vec<Point2>, tail: &[Point2]| -> Vec<Point2> {
        head.into_iter().chain(tail.iter().skip(1).copied()).collect()
    };
    let mut raw_cells: Vec<Cell> = way.iter().map(|p| grid.world_to_cell(*p)).collect();
    raw_cells.extend(plan.raw_cells.iter().skip(1).copied());
    plan.raw_cells = raw_cells;
    plan.raw = PathReport::from_points(join(way.to_vec(), &plan.raw.points));
    let corners = remove_collinear(way);
    plan.simplified = PathReport::from_points(join(corners.clone(), &plan.simplified.points));
    let spacing = request.smooth.sample_spacing_m.max(1e-3);
    let mut sampled = Vec::new();
    for pair in corners.windows(2) {
        let steps = ((pair[1] - pair[0]).norm() / spacing).ceil().max(1.0) as usize;
        sampled.extend((0..steps).map(|k| pair[0] + (pair[1] - pair[0]) * (k as Real / steps as Real)));
    }
    sampled.push(exit);
    let turning_points = plan.simplified.turning_points;
    plan.smoothed = PathReport::from_points(join(sampled, &plan.smoothed.points));
    plan.smoothed.turning_points = turning_points;
    plan.headings = path_headings(&plan.smoothed.points, request.goal_theta);
    plan.keep_out_exit = Some(exit);
}

/// Whether an endpoint at `p` is held by a zone: not traversable for `request`'s robot
/// on `map`, but traversable on its base map.
pub(super) fn held_by_zone(map: &PlanningMap, request: &PlanRequest, p: Point2) -> bool {
    let Some(base) = map.keep_out_base() else { return false };
    let cell = map.grid().world_to_cell(p);
    let (radius, unknown) = (request.robot_radius_m, request.unknown_is_free);
    map.grid().contains(cell)
        && !map.clearance(unknown).is_traversable(cell, radius)
        && base.clearance(unknown).is_traversable(cell, radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
        let points = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| Point2::new(x, y));
        Polygon::try_new(points.to_vec(), 8).unwrap()
    }

    fn room() -> Arc<PlanningMap> {
        Arc::new(PlanningMap::new(OccupancyGrid::free(40, 20, 0.25, Point2::origin())))
    }

    #[test]
    fn zones_block_cells_of_a_copy_and_the_base_stays_as_it_was() {
        let base = room();
        let map = PlanningMap::with_keep_out(base.clone(), &[square(2.0, 0.0, 3.0, 4.0)]);
        let inside = Cell::new(10, 5);
        assert!(map.grid().is_blocked(inside, false) && map.in_keep_out(inside));
        assert!(!base.grid().is_blocked(inside, false) && !base.in_keep_out(inside));
        let overlaid = map.with_overlay(&[Cell::new(0, 0)]);
        assert!(overlaid.in_keep_out(inside) && !overlaid.in_keep_out(Cell::new(0, 0)));
        assert!(overlaid.grid().is_blocked(Cell::new(0, 0), false));
    }

    #[test]
    fn a_start_in_a_zone_leaves_it_by_the_nearest_side() {
        let map = PlanningMap::with_keep_out(room(), &[square(2.0, 0.0, 6.0, 5.0)]);
        let mut request = PlanRequest::new(Point2::new(2.6, 2.5), Point2::new(9.0, 2.5));
        request.robot_radius_m = 0.2;
        let way = escape(&map, &request).unwrap().expect("held by the zone");
        let exit = *way.last().unwrap();
        // The nearest free cell is left of the zone, the robot's radius off its side.
        assert!(exit.x < 2.0 - 0.2 && (exit.y - 2.5).abs() < 0.3, "{exit:?}");
        assert!(way.len() <= 6, "{way:?}");
        // A start the zone does not hold has no escape, and a goal in the zone is told apart.
        request.start = Point2::new(1.0, 1.0);
        assert_eq!(escape(&map, &request).unwrap(), None);
        assert!(!held_by_zone(&map, &request, request.goal));
        assert!(held_by_zone(&map, &request, Point2::new(4.0, 2.0)));
    }

    #[test]
    fn a_plan_from_inside_a_zone_goes_out_first_and_never_back_in() {
        let zone = square(2.0, 0.0, 6.0, 4.0);
        let map = PlanningMap::with_keep_out(room(), std::slice::from_ref(&zone));
        let mut request = PlanRequest::new(Point2::new(2.6, 2.5), Point2::new(9.0, 2.5));
        request.robot_radius_m = 0.2;
        let plan = super::super::plan(&map, &request).unwrap();
        let exit = plan.keep_out_exit.expect("an exit");
        for path in [&plan.raw, &plan.simplified, &plan.smoothed] {
            assert_eq!(path.points[0], request.start);
            assert_eq!(*path.points.last().unwrap(), request.goal);
            let out = path.points.iter().position(|p| !zone.contains(*p)).unwrap();
            assert!(path.points[out..].iter().all(|p| !zone.contains(*p)), "{:?}", path.points);
        }
        assert_eq!(plan.headings.len(), plan.smoothed.points.len());
        assert!(plan.smoothed.points.contains(&exit));
        // The goal side is open above the zone (y > 4), not through it.
        assert!(plan.smoothed.points.iter().any(|p| p.y > 4.0));
        let mut into = request.clone();
        into.start = Point2::new(1.0, 1.0);
        into.goal = Point2::new(4.0, 2.0);
        assert_eq!(super::super::plan(&map, &into), Err(PlanError::InKeepOut(Endpoint::Goal, 4.0, 2.0)));
    }

    #[test]
    fn a_zone_covering_everything_the_start_can_reach_is_an_error() {
        let map = PlanningMap::with_keep_out(room(), &[square(-1.0, -1.0, 20.0, 20.0)]);
        let request = PlanRequest::new(Point2::new(2.6, 2.5), Point2::new(9.0, 2.5));
        assert_eq!(escape(&map, &request), Err(PlanError::InKeepOut(Endpoint::Start, 2.6, 2.5)));
    }
}

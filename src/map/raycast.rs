//! Ray casting through an occupancy grid: the distance along a ray to the first blocked
//! cell, by the grid traversal of Amanatides and Woo ("A Fast Voxel Traversal Algorithm for
//! Ray Tracing", Eurographics 1987). The simulator's lidar and the load test's scans both
//! cast their beams with [`cast_ray`].

use super::{Cell, OccupancyGrid};
use crate::geom::{Point2, Real, Vector2};

/// Distance along the ray `origin + s * dir` (`dir` a unit vector) to the first blocked
/// cell of the grid (unknown cells and the space off the grid block), metres; `None` when
/// there is none within `max_m`. A ray starting in a blocked cell hits at 0.
///
/// The traversal visits each cell the ray crosses once, in order, and stops at the first
/// blocked one or once the next cell boundary lies beyond `max_m`: O(`max_m` /
/// resolution) cell steps at most, one bounds-checked lookup each.
///
/// ```
/// use fusion_nav::geom::{Point2, Vector2};
/// use fusion_nav::map::{OccupancyGrid, cast_ray};
///
/// let grid = OccupancyGrid::from_ascii(&["......#..."], 1.0);
/// let hit = cast_ray(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 20.0);
/// assert!((hit.unwrap() - 5.5).abs() < 1e-9);
/// assert_eq!(cast_ray(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 5.0), None);
/// ```
pub fn cast_ray(grid: &OccupancyGrid, origin: Point2, dir: Vector2, max_m: Real) -> Option<Real> {
    let res = grid.resolution_m();
    let o = grid.origin();
    let mut cell = grid.world_to_cell(origin);
    if grid.is_blocked(cell, false) {
        return Some(0.0);
    }
    let step = |d: Real| if d > 0.0 { 1 } else { -1 };
    let (sx, sy) = (step(dir.x), step(dir.y));
    let boundary = |c: i32, s: i32| (c + if s > 0 { 1 } else { 0 }) as Real * res;
    let mut t_max_x =
        if dir.x.abs() < 1e-12 { Real::INFINITY } else { (o.x + boundary(cell.x, sx) - origin.x) / dir.x };
    let mut t_max_y =
        if dir.y.abs() < 1e-12 { Real::INFINITY } else { (o.y + boundary(cell.y, sy) - origin.y) / dir.y };
    let t_dx = if dir.x.abs() < 1e-12 { Real::INFINITY } else { res / dir.x.abs() };
    let t_dy = if dir.y.abs() < 1e-12 { Real::INFINITY } else { res / dir.y.abs() };
    loop {
        let t = if t_max_x < t_max_y {
            cell = Cell::new(cell.x + sx, cell.y);
            let t = t_max_x;
            t_max_x += t_dx;
            t
        } else {
            cell = Cell::new(cell.x, cell.y + sy);
            let t = t_max_y;
            t_max_y += t_dy;
            t
        };
        if t > max_m {
            return None;
        }
        if grid.is_blocked(cell, false) {
            return Some(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn ray_stops_at_first_wall_cell() {
        let grid = OccupancyGrid::from_ascii(&["......#..."], 1.0);
        let t = cast_ray(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 20.0).unwrap();
        assert_abs_diff_eq!(t, 5.5, epsilon = 1e-9);
        assert!(cast_ray(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 5.0).is_none());
        // Leftwards the ray leaves the grid after half a cell.
        let t = cast_ray(&grid, Point2::new(0.5, 0.5), Vector2::new(-1.0, 0.0), 20.0).unwrap();
        assert_abs_diff_eq!(t, 0.5, epsilon = 1e-9);
    }

    #[test]
    fn a_ray_from_a_blocked_cell_hits_at_once_and_diagonals_step_both_ways() {
        let wall = OccupancyGrid::from_ascii(&["#."], 1.0);
        assert_eq!(cast_ray(&wall, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 5.0), Some(0.0));
        // From (0.5, 0.5) up and to the right at 45 degrees, the ray meets (3, 3) at its
        // corner, stepping through the cells beside the diagonal at each corner it passes.
        let grid = OccupancyGrid::from_ascii(&["...#", "....", "....", "...."], 1.0);
        let dir = Vector2::new(1.0, 1.0).normalize();
        let t = cast_ray(&grid, Point2::new(0.5, 0.5), dir, 10.0).unwrap();
        assert_abs_diff_eq!(t, 2.5 * std::f64::consts::SQRT_2, epsilon = 1e-9);
    }
}

//! The simulated sensor: a lidar that reveals the static obstacles missing from the
//! planner's map, and a tracker that reports the moving obstacles in range.

use super::world::World;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::TrackObservation;
use crate::map::{Cell, OccupancyGrid};

/// The sensed points at time `t_s` from `pose`: one per lidar ray whose first hit within
/// range is an unknown static obstacle (or, when the sensor reports them, a wall of the
/// map). Walls of the map block the rays, so the sensor has line of sight; moving
/// obstacles do not block them (the tracker separates them out).
pub fn scan(world: &World, pose: &Pose) -> Vec<Point2> {
    let sensor = &world.sensor;
    let origin = pose.position();
    let range = sensor.range_m;
    // Only shapes that can be within range are cast against.
    let candidates: Vec<_> =
        world.unknown_static.iter().filter(|s| s.signed_distance(origin) <= range).collect();
    if candidates.is_empty() && !sensor.report_map_hits {
        return Vec::new();
    }
    let mut points = Vec::new();
    let rays = sensor.rays.max(1);
    for i in 0..rays {
        let a = pose.theta + std::f64::consts::TAU * i as Real / rays as Real;
        let dir = Vector2::new(a.cos(), a.sin());
        let wall = ray_to_wall(world.map.grid(), origin, dir, range);
        let limit = wall.unwrap_or(range);
        let shape = candidates.iter().filter_map(|s| s.ray_hit(origin, dir, limit)).fold(None, |acc, s| {
            Some(match acc {
                Some(a) if a <= s => a,
                _ => s,
            })
        });
        match (shape, wall) {
            (Some(s), _) => points.push(origin + dir * s),
            (None, Some(w)) if sensor.report_map_hits => points.push(origin + dir * w),
            _ => {}
        }
    }
    points
}

/// The moving obstacles whose surface is within range at time `t_s`, with their true
/// velocity when the sensor knows it.
pub fn tracks(world: &World, pose: &Pose, t_s: Real) -> Vec<TrackObservation> {
    let origin = pose.position();
    world
        .dynamic
        .iter()
        .filter_map(|o| {
            let position = o.position(t_s);
            ((position - origin).norm() - o.radius_m <= world.sensor.range_m).then(|| TrackObservation {
                id: o.id.clone(),
                position,
                radius_m: o.radius_m,
                velocity: world.sensor.velocity_known.then(|| o.velocity(t_s)),
            })
        })
        .collect()
}

/// Distance along a ray to the first blocked cell of the grid (the space off the grid
/// blocks), by a grid traversal (Amanatides and Woo); `None` beyond `max_m`.
fn ray_to_wall(grid: &OccupancyGrid, origin: Point2, dir: Vector2, max_m: Real) -> Option<Real> {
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
        let t = ray_to_wall(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 20.0).unwrap();
        assert_abs_diff_eq!(t, 5.5, epsilon = 1e-9);
        assert!(ray_to_wall(&grid, Point2::new(0.5, 0.5), Vector2::new(1.0, 0.0), 5.0).is_none());
        // Leftwards the ray leaves the grid after half a cell.
        let t = ray_to_wall(&grid, Point2::new(0.5, 0.5), Vector2::new(-1.0, 0.0), 20.0).unwrap();
        assert_abs_diff_eq!(t, 0.5, epsilon = 1e-9);
    }
}

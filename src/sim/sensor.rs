//! The simulated sensor: a lidar that reveals the static obstacles missing from the
//! planner's map, and a tracker that reports the moving obstacles in range. Rays are cast
//! through the map by [`crate::map::cast_ray`], as the load test's scans are.

use super::world::World;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::TrackObservation;
use crate::map::cast_ray;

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
        let wall = cast_ray(world.map.grid(), origin, dir, range);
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

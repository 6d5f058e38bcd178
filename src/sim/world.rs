//! What a simulated world is made of: the map the planner is given, the static obstacles it
//! is not told about, the moving obstacles, the robot and its sensor.

use std::sync::Arc;

use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::{Goal, RobotLimits};
use crate::map::Cell;
use crate::plan::PlanningMap;

/// The shape of a static obstacle the planner's map does not contain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A disc.
    Circle {
        /// Centre, world metres.
        center: Point2,
        /// Radius, metres.
        radius_m: Real,
    },
    /// A rectangle, rotated by `angle_rad` about its centre.
    Rect {
        /// Centre, world metres.
        center: Point2,
        /// Half the side lengths along the rectangle's own x and y axes, metres.
        half_extents_m: Vector2,
        /// Rotation, radians counter-clockwise.
        angle_rad: Real,
    },
}

impl Shape {
    /// A disc.
    pub fn circle(x: Real, y: Real, radius_m: Real) -> Self {
        Self::Circle { center: Point2::new(x, y), radius_m }
    }

    /// An axis-aligned rectangle from its centre and full side lengths.
    pub fn rect(x: Real, y: Real, width_m: Real, height_m: Real) -> Self {
        Self::Rect {
            center: Point2::new(x, y),
            half_extents_m: Vector2::new(width_m / 2.0, height_m / 2.0),
            angle_rad: 0.0,
        }
    }

    /// Signed distance from `p` to the surface, metres: negative inside.
    pub fn signed_distance(&self, p: Point2) -> Real {
        match *self {
            Self::Circle { center, radius_m } => (p - center).norm() - radius_m,
            Self::Rect { center, half_extents_m, angle_rad } => {
                let q = to_local(p - center, angle_rad);
                let d = Vector2::new(q.x.abs() - half_extents_m.x, q.y.abs() - half_extents_m.y);
                let outside = Vector2::new(d.x.max(0.0), d.y.max(0.0)).norm();
                outside + d.x.max(d.y).min(0.0)
            }
        }
    }

    /// Distance along the ray `origin + s * dir` (`dir` a unit vector) to where it first
    /// enters the shape, for `s` in `[0, max_m]`; `None` when it misses. A ray starting
    /// inside hits at 0.
    pub fn ray_hit(&self, origin: Point2, dir: Vector2, max_m: Real) -> Option<Real> {
        match *self {
            Self::Circle { center, radius_m } => {
                let m = origin - center;
                let b = m.dot(&dir);
                let c = m.norm_squared() - radius_m * radius_m;
                if c <= 0.0 {
                    return Some(0.0);
                }
                let disc = b * b - c;
                if b > 0.0 || disc < 0.0 {
                    return None;
                }
                let s = -b - disc.sqrt();
                (s <= max_m).then_some(s.max(0.0))
            }
            Self::Rect { center, half_extents_m, angle_rad } => {
                let o = to_local(origin - center, angle_rad);
                let d = to_local(dir, angle_rad);
                let (mut t0, mut t1) = (0.0, max_m);
                for (oi, di, hi) in [(o.x, d.x, half_extents_m.x), (o.y, d.y, half_extents_m.y)] {
                    if di.abs() < 1e-12 {
                        if oi.abs() > hi {
                            return None;
                        }
                    } else {
                        let (a, b) = ((-hi - oi) / di, (hi - oi) / di);
                        let (a, b) = if a < b { (a, b) } else { (b, a) };
                        t0 = Real::max(t0, a);
                        t1 = Real::min(t1, b);
                        if t0 > t1 {
                            return None;
                        }
                    }
                }
                Some(t0)
            }
        }
    }

    /// The corners of a rectangle (counter-clockwise), or `None` for a circle.
    pub fn corners(&self) -> Option<[Point2; 4]> {
        match *self {
            Self::Circle { .. } => None,
            Self::Rect { center, half_extents_m: h, angle_rad } => {
                let (s, c) = angle_rad.sin_cos();
                let rot = |x: Real, y: Real| center + Vector2::new(c * x - s * y, s * x + c * y);
                Some([rot(-h.x, -h.y), rot(h.x, -h.y), rot(h.x, h.y), rot(-h.x, h.y)])
            }
        }
    }
}

/// Rotates a vector by `-angle_rad` (world frame to the shape's frame).
fn to_local(v: Vector2, angle_rad: Real) -> Vector2 {
    let (s, c) = angle_rad.sin_cos();
    Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y)
}

/// What a waypoint-following obstacle does at the end of its polyline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PathEnd {
    /// Stands still at the last waypoint.
    #[default]
    Stop,
    /// Jumps back to the first waypoint and goes round again (close the polyline by repeating
    /// the first point to make it walk back).
    Loop,
    /// Walks the polyline back and forth.
    Reverse,
}

/// How a dynamic obstacle moves. Positions are a pure function of time.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// Straight on at a constant velocity from `start` (at t = 0), forever.
    Constant {
        /// Position at t = 0, world metres.
        start: Point2,
        /// Velocity, m/s.
        velocity: Vector2,
    },
    /// Along a polyline at a constant speed, starting at the first point at `delay_s`
    /// (standing there before).
    Waypoints {
        /// The polyline, world metres (at least one point).
        points: Vec<Point2>,
        /// Walking speed, m/s.
        speed_mps: Real,
        /// Seconds standing at the first point before setting off.
        delay_s: Real,
        /// What happens at the end.
        end: PathEnd,
    },
}

/// A moving obstacle (a pedestrian, a cart): a disc that does not yield to the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicObstacle {
    /// Stable id, reported in the observation's tracks.
    pub id: String,
    /// Radius, metres.
    pub radius_m: Real,
    /// How it moves.
    pub motion: Motion,
}

impl DynamicObstacle {
    /// Centre at time `t_s`, world metres.
    pub fn position(&self, t_s: Real) -> Point2 {
        match &self.motion {
            Motion::Constant { start, velocity } => start + velocity * t_s,
            Motion::Waypoints { points, speed_mps, delay_s, end } => {
                polyline_position(points, *speed_mps, (t_s - delay_s).max(0.0), *end)
            }
        }
    }

    /// Velocity at time `t_s`, m/s (the derivative of [`Self::position`]; at a waypoint, the
    /// velocity of the segment about to start).
    pub fn velocity(&self, t_s: Real) -> Vector2 {
        match &self.motion {
            Motion::Constant { velocity, .. } => *velocity,
            Motion::Waypoints { .. } => {
                let h = 1e-3;
                (self.position(t_s + h) - self.position(t_s)) / h
            }
        }
    }
}

/// Position after walking `s_m = speed * t` along the polyline.
fn polyline_position(points: &[Point2], speed_mps: Real, t_s: Real, end: PathEnd) -> Point2 {
    let Some(&first) = points.first() else {
        return Point2::origin();
    };
    let total: Real = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    if total <= 1e-12 || speed_mps <= 0.0 {
        return first;
    }
    let mut s = speed_mps * t_s;
    match end {
        PathEnd::Stop => s = s.min(total),
        PathEnd::Loop => s = s.rem_euclid(total),
        PathEnd::Reverse => {
            s = s.rem_euclid(2.0 * total);
            if s > total {
                s = 2.0 * total - s;
            }
        }
    }
    for w in points.windows(2) {
        let len = (w[1] - w[0]).norm();
        if s <= len {
            return if len > 0.0 { w[0] + (w[1] - w[0]) * (s / len) } else { w[0] };
        }
        s -= len;
    }
    *points.last().unwrap_or(&first)
}

/// The simulated range sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorConfig {
    /// Range, metres: nothing farther is reported.
    pub range_m: Real,
    /// Number of lidar rays over the full circle; each ray that hits an unknown static
    /// obstacle first (before a map wall) within range reports one point.
    pub rays: usize,
    /// Whether tracks carry their true velocity; when not, the controller must estimate it.
    pub velocity_known: bool,
    /// Whether rays that hit a wall of the planner's map report it too.
    pub report_map_hits: bool,
}

impl Default for SensorConfig {
    /// A 5 m, 360-ray lidar; tracks without velocities.
    fn default() -> Self {
        Self { range_m: 5.0, rays: 360, velocity_known: false, report_map_hits: false }
    }
}

/// A simulated world: everything [`super::run`] needs besides the controller.
#[derive(Clone, Debug)]
pub struct World {
    /// Scenario name.
    pub name: String,
    /// The map the global planner is given (and the true static walls).
    pub map: Arc<PlanningMap>,
    /// Static obstacles that are not in `map`: only the sensor reveals them.
    pub unknown_static: Vec<Shape>,
    /// Moving obstacles.
    pub dynamic: Vec<DynamicObstacle>,
    /// Where the robot starts.
    pub start: Pose,
    /// Where it must go.
    pub goal: Goal,
    /// The robot; the simulator clips every command to these limits.
    pub robot: RobotLimits,
    /// The sensor.
    pub sensor: SensorConfig,
    /// Control period, seconds.
    pub dt_s: Real,
    /// The run stops, not reached, after this long, seconds.
    pub max_time_s: Real,
    /// A controller's `Arrived` counts as reaching the goal within this distance, metres.
    pub goal_tolerance_m: Real,
}

impl World {
    /// Surface distance from a robot of radius `radius_m` centred at `p` to the nearest
    /// static obstacle: the walls of `map` (occupied and unknown cells, and the space off
    /// the grid, as squares) and the unknown shapes. Negative means contact.
    pub fn static_distance(&self, p: Point2, radius_m: Real) -> Real {
        let shapes = self.unknown_static.iter().map(|s| s.signed_distance(p)).fold(Real::INFINITY, Real::min);
        shapes.min(self.map_distance(p)) - radius_m
    }

    /// Distance from `p` to the nearest blocked cell of `map` (treated as a square; the space
    /// off the grid is blocked), metres; 0 inside one. Exact within 1 m of a wall, within one
    /// cell beyond.
    pub fn map_distance(&self, p: Point2) -> Real {
        let grid = self.map.grid();
        let res = grid.resolution_m();
        let coarse = self.map.clearance(false).clearance_at(p);
        let near = 1.0_f64.max(3.0 * res);
        if coarse > near {
            return coarse;
        }
        let reach = ((near + res) / res).ceil() as i32;
        let c = grid.world_to_cell(p);
        let origin = grid.origin();
        let mut best = Real::INFINITY;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let cell = Cell::new(c.x + dx, c.y + dy);
                if !grid.is_blocked(cell, false) {
                    continue;
                }
                let lo = Point2::new(origin.x + cell.x as Real * res, origin.y + cell.y as Real * res);
                let ex = (lo.x - p.x).max(p.x - (lo.x + res)).max(0.0);
                let ey = (lo.y - p.y).max(p.y - (lo.y + res)).max(0.0);
                best = best.min((ex * ex + ey * ey).sqrt());
            }
        }
        best.min(coarse.max(near))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn rect_signed_distance_and_rays() {
        let r = Shape::rect(0.0, 0.0, 2.0, 1.0);
        assert_abs_diff_eq!(r.signed_distance(Point2::new(3.0, 0.0)), 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(r.signed_distance(Point2::new(0.0, 0.0)), -0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(r.signed_distance(Point2::new(4.0, 4.5)), 5.0, epsilon = 1e-12);
        let hit = r.ray_hit(Point2::new(-5.0, 0.2), Vector2::new(1.0, 0.0), 10.0);
        assert_abs_diff_eq!(hit.unwrap(), 4.0, epsilon = 1e-12);
        assert!(r.ray_hit(Point2::new(-5.0, 0.6), Vector2::new(1.0, 0.0), 10.0).is_none());
        assert!(r.ray_hit(Point2::new(-5.0, 0.2), Vector2::new(1.0, 0.0), 3.0).is_none());
        let turned = Shape::Rect {
            center: Point2::origin(),
            half_extents_m: Vector2::new(1.0, 0.5),
            angle_rad: std::f64::consts::FRAC_PI_2,
        };
        assert_abs_diff_eq!(turned.signed_distance(Point2::new(0.0, 3.0)), 2.0, epsilon = 1e-12);
    }

    #[test]
    fn circle_rays() {
        let c = Shape::circle(5.0, 0.0, 1.0);
        let hit = c.ray_hit(Point2::origin(), Vector2::new(1.0, 0.0), 10.0).unwrap();
        assert_abs_diff_eq!(hit, 4.0, epsilon = 1e-12);
        assert!(c.ray_hit(Point2::origin(), Vector2::new(-1.0, 0.0), 10.0).is_none());
        assert_eq!(c.ray_hit(Point2::new(5.0, 0.5), Vector2::new(1.0, 0.0), 10.0), Some(0.0));
    }

    #[test]
    fn waypoint_motion_reverses_and_stops() {
        let mk = |end| DynamicObstacle {
            id: "a".into(),
            radius_m: 0.3,
            motion: Motion::Waypoints {
                points: vec![Point2::new(0.0, 0.0), Point2::new(2.0, 0.0)],
                speed_mps: 1.0,
                delay_s: 1.0,
                end,
            },
        };
        let rev = mk(PathEnd::Reverse);
        assert_abs_diff_eq!(rev.position(0.5).x, 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(rev.position(2.0).x, 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(rev.position(4.5).x, 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(rev.velocity(4.5).x, -1.0, epsilon = 1e-6);
        let stop = mk(PathEnd::Stop);
        assert_abs_diff_eq!(stop.position(10.0).x, 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(stop.velocity(10.0).norm(), 0.0, epsilon = 1e-9);
        let lp = mk(PathEnd::Loop);
        assert_abs_diff_eq!(lp.position(3.5).x, 0.5, epsilon = 1e-12);
    }
}

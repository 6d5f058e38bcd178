//! Moving obstacles: those that can come near the robot within the horizon, sorted from
//! those at rest (which join the static ones and follow the stopping rule), and each
//! trajectory's smallest predicted gap to them, predicted at constant velocity (or along a
//! robot's announced arc) and compared pose by pose at the matching time.

use super::super::RobotLimits;
use super::rollout::PosesByStep;
use super::{DwaParams, DwaQuery};
use crate::geom::{Point2, Real, Vector2};

/// A moving (or tracked) obstacle, predicted at constant velocity, or along the arc of a
/// constant turn (another robot of the fleet, which announced its command).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingObstacle {
    /// Centre now, world metres.
    pub position: Point2,
    /// Velocity now, m/s (zero treats the obstacle as static).
    pub velocity: Vector2,
    /// Radius, metres.
    pub radius_m: Real,
    /// The rate its velocity turns at, rad/s (0: a straight line).
    pub yaw_rate_radps: Real,
}

impl MovingObstacle {
    /// An obstacle moving in a straight line.
    pub fn straight(position: Point2, velocity: Vector2, radius_m: Real) -> Self {
        Self { position, velocity, radius_m, yaw_rate_radps: 0.0 }
    }

    /// Predicted centre after `t_s` seconds: on the line, or on the arc of its turn.
    pub fn position_at(&self, t_s: Real) -> Point2 {
        let w = self.yaw_rate_radps;
        if w.abs() < 1e-9 {
            return self.position + self.velocity * t_s;
        }
        let (speed, h0) = (self.velocity.norm(), self.velocity.y.atan2(self.velocity.x));
        let h = h0 + w * t_s;
        self.position + Vector2::new(h.sin() - h0.sin(), h0.cos() - h.cos()) * (speed / w)
    }
}

/// Sorts the obstacles of `all` that can come within the clearance cap plus the required
/// gap of any trajectory within the horizon into `moving` and (at rest) `resting` (centre,
/// radius in metres).
pub(super) fn sort_out(
    params: &DwaParams,
    limits: &RobotLimits,
    query: &DwaQuery<'_>,
    all: &[MovingObstacle],
    moving: &mut Vec<MovingObstacle>,
    resting: &mut Vec<(Point2, Real)>,
) {
    let (radius, cap, reach) = (limits.radius_m, params.clearance_cap_m, params.reach_m(limits));
    moving.clear();
    resting.clear();
    let here = query.pose.position();
    for o in all {
        let speed = o.velocity.norm();
        let travel = speed * params.horizon_s;
        if (o.position - here).norm() - o.radius_m - radius - travel - reach > cap + query.dynamic_gap_m {
            continue;
        }
        if speed < 1e-6 {
            resting.push((o.position, o.radius_m));
        } else {
            moving.push(*o);
        }
    }
}

/// Each trajectory's smallest predicted surface gap to the moving obstacles, with its
/// working buffer (reused from step to step).
#[derive(Clone, Debug, Default)]
pub(super) struct DynamicGaps {
    /// Smallest predicted surface gap of each trajectory, metres (capped).
    pub(super) gap_m: Vec<f32>,
    /// Smallest squared centre distance of each trajectory to one obstacle, m^2.
    min_d2: Vec<f32>,
}

/// The moving obstacles at their predicted positions at matching times: the smallest squared
/// distance per (obstacle, trajectory), over all trajectories at once (vectorisable), into
/// `gaps`; steps at which an obstacle cannot come within the cap of any trajectory (at the
/// fastest of the speeds `vs`) are skipped.
pub(super) fn predict_gaps(
    params: &DwaParams,
    limits: &RobotLimits,
    here: Point2,
    vs: &[Real],
    moving: &[MovingObstacle],
    poses: &PosesByStep,
    gaps: &mut DynamicGaps,
) {
    let (steps, dt, cap, n) = (params.steps(), params.sim_step_s, params.clearance_cap_m, poses.len());
    let v_reach = vs.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
    gaps.gap_m.clear();
    gaps.gap_m.resize(n, cap as f32);
    gaps.min_d2.resize(n, 0.0);
    for o in moving {
        let r = o.radius_m + limits.radius_m;
        gaps.min_d2.fill(f32::INFINITY);
        let mut touched = false;
        for k in 0..steps {
            let t = (k + 1) as Real * dt;
            let rel = o.position_at(t) - here;
            if rel.norm() - r - v_reach * t >= cap {
                continue;
            }
            touched = true;
            let (ox, oy) = (rel.x as f32, rel.y as f32);
            let (xs, ys) = poses.step(k);
            for ((m, &x), &y) in gaps.min_d2.iter_mut().zip(xs).zip(ys) {
                let d2 = (x - ox) * (x - ox) + (y - oy) * (y - oy);
                *m = m.min(d2);
            }
        }
        if touched {
            for (g, &m) in gaps.gap_m.iter_mut().zip(&gaps.min_d2) {
                *g = g.min(m.sqrt() - r as f32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_obstacle_turning_follows_its_arc_and_one_not_turning_its_line() {
        // Heading +y at 1 m/s from (1, 0), turning left at 1 rad/s: the circle of radius 1
        // about the origin, a quarter of it in pi/2 s.
        let turning = MovingObstacle {
            yaw_rate_radps: 1.0,
            ..MovingObstacle::straight(Point2::new(1.0, 0.0), Vector2::new(0.0, 1.0), 0.2)
        };
        let p = turning.position_at(std::f64::consts::FRAC_PI_2);
        assert!((p - Point2::new(0.0, 1.0)).norm() < 1e-12, "{p:?}");
        for t in [0.3, 1.0, 2.5] {
            assert!((turning.position_at(t).coords.norm() - 1.0).abs() < 1e-12);
        }
        let straight = MovingObstacle::straight(Point2::new(1.0, 0.0), Vector2::new(0.0, 1.0), 0.2);
        assert_eq!(straight.position_at(2.0), Point2::new(1.0, 2.0));
    }
}

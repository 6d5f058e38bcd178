//! Getting out of a walker's way: backing off before waiting, and stepping aside.

use super::*;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::VelocityCommand;
use crate::local::dwa::{DynamicWindow, PointIndex};

impl Navigator {
    /// Whether waiting keeps the safety distance to every moving track, if need be after
    /// backing off straight first: the smallest back-off, seconds at the lowest (negative)
    /// speed, for which the robot (braking now, reversing that long, then braking to a
    /// stand) keeps d plus [`BehaviourParams::back_off_margin_m`] from every track's
    /// constant-velocity prediction over the clear horizon, with room for its body behind
    /// it; 0 when standing still is enough, `None` when no back-off up to
    /// [`BehaviourParams::max_back_off_s`] is (or the robot cannot reverse).
    ///
    /// Cost: (tried back-offs) x (horizon steps) x (moving tracks), only for a track that
    /// would otherwise be evaded or avoided.
    pub(super) fn back_off_s(&self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Option<Real> {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let dt = b.rollout_step_s;
        let steps = (b.clear_horizon_s / dt).ceil() as usize;
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let need = b.safety_distance_m + b.back_off_margin_m;
        let moving: Vec<&TrackState> =
            self.tracks.values().filter(|t| t.velocity.norm() >= b.min_track_speed_mps).collect();
        let room = |q: Point2| self.has_room(q, self.body_m(), points);
        let reverse = robot.min_speed_mps.min(0.0);
        let mut tries = vec![0.0];
        if reverse < 0.0 {
            let mut t = b.back_off_step_s.max(dt);
            while t <= b.max_back_off_s + 1e-9 {
                tries.push(t);
                t += b.back_off_step_s.max(dt);
            }
        }
        'tries: for &back_s in &tries {
            let (mut p, mut v, mut reversed, mut checked) = (pose.position(), speed_mps, 0.0, 0.0);
            for k in 1..=steps {
                let target = if reversed < back_s - 1e-9 { reverse } else { 0.0 };
                // Towards zero is braking, away from it accelerating.
                let braking = (target < v && v > 0.0) || (target > v && v < 0.0);
                let rate = if braking { robot.max_brake_mps2 } else { robot.max_accel_mps2 };
                v = if target < v { (v - rate * dt).max(target) } else { (v + rate * dt).min(target) };
                if v < 0.0 {
                    reversed += dt;
                }
                p += heading * (v * dt);
                if v < 0.0 {
                    checked += v.abs() * dt;
                    if checked >= b.back_off_room_step_m || reversed >= back_s - 1e-9 {
                        checked = 0.0;
                        if !room(p) {
                            continue 'tries;
                        }
                    }
                }
                let t = k as Real * dt;
                for o in &moving {
                    let q = o.position + o.velocity * t;
                    if (q - p).norm() - o.radius_m - robot.radius_m < need {
                        continue 'tries;
                    }
                }
            }
            return Some(back_s);
        }
        None
    }

    /// Where to step aside to from a track that the DWA's arcs cannot pass in time: the
    /// point across the path from the robot nearest to it (shifts of 0 to 1.5 m in 0.1 m
    /// steps, `side` first at each; 0 is standing still) such that braking, turning on the
    /// spot towards it, driving straight to it and standing there
    /// ([`step_aside_command`]) keeps d + [`BehaviourParams::back_off_margin_m`] from every
    /// moving track's constant-velocity prediction over the clear horizon, with room for
    /// the body on the way; `None` when no shift does. The sampled arcs of the DWA cannot
    /// turn first and then go, which is what getting out of the way of a walker that comes
    /// at the robot from close by takes.
    ///
    /// Cost: up to 32 shifts x (horizon steps) x (moving tracks), only while a step aside
    /// is due or under way.
    pub(super) fn step_aside_target(
        &self,
        pose: Pose,
        speed_mps: Real,
        side: Real,
        points: &PointIndex,
    ) -> Option<Point2> {
        let here = pose.position();
        let tangent = self.path.tangent_at(self.robot_s);
        let normal = Vector2::new(-tangent.y, tangent.x);
        if normal.norm() < 0.5 {
            return None;
        }
        let room = |q: Point2| self.has_room(q, self.body_m(), points);
        // Whether each side is still free out to the shift tried (checked every 0.05 m).
        let mut open = [room(here); 2];
        let b = self.config.behaviours;
        for step in 0..=b.step_aside_steps {
            let shift = b.step_aside_step_m * step as Real;
            for (i, side) in [side, -side].into_iter().enumerate() {
                let target = here + normal * (side * shift);
                open[i] = open[i] && room(here + normal * (side * (shift - 0.05).max(0.0))) && room(target);
                if open[i] && self.step_aside_keeps_d(pose, speed_mps, target) {
                    return Some(target);
                }
            }
        }
        None
    }

    /// Whether stepping aside to `target` (the commands of [`step_aside_command`], rolled
    /// out every [`BehaviourParams::rollout_step_s`]) keeps d + [`BehaviourParams::back_off_margin_m`] from every moving
    /// track's constant-velocity prediction over the clear horizon.
    pub(super) fn step_aside_keeps_d(&self, pose: Pose, speed_mps: Real, target: Point2) -> bool {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let dt = b.rollout_step_s;
        let need = b.safety_distance_m + b.back_off_margin_m;
        let moving: Vec<&TrackState> =
            self.tracks.values().filter(|t| t.velocity.norm() >= b.min_track_speed_mps).collect();
        let (mut pose, mut velocity) = (pose, VelocityCommand { v_mps: speed_mps, w_radps: 0.0 });
        for k in 1..=(b.clear_horizon_s / dt).ceil() as usize {
            let window = DynamicWindow::new(&robot, velocity, dt);
            velocity = step_aside_command(pose, target, b.step_aside_arrived_m, &window, &robot).0;
            pose.theta += velocity.w_radps * dt;
            pose.x += velocity.v_mps * pose.theta.cos() * dt;
            pose.y += velocity.v_mps * pose.theta.sin() * dt;
            let t = k as Real * dt;
            for o in &moving {
                let q = o.position + o.velocity * t;
                if (q - pose.position()).norm() - o.radius_m - robot.radius_m < need {
                    return false;
                }
            }
        }
        true
    }
}

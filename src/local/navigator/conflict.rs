//! How a track's predicted motion meets the path.

use super::*;
use crate::geom::{Pose, Real, Vector2};

/// How a track's predicted motion meets the path.
#[derive(Clone, Copy, Debug)]
pub(super) struct TrackConflict {
    /// Arc length of its projection on the path, metres.
    pub(super) s_m: Real,
    /// Angle between its motion and the path direction where it is, degrees.
    pub(super) beta_deg: Real,
    /// Signed lateral offset from the path (left positive), metres.
    pub(super) offset_m: Real,
    /// Left normal of the path there.
    pub(super) normal: Vector2,
    /// Whether it is ahead of the robot.
    pub(super) ahead: bool,
    /// Whether its predicted track enters the corridor ahead or reaches the robot.
    pub(super) conflict: bool,
    /// Whether it leaves the corridor sideways without coming within d of the robot.
    pub(super) clears: bool,
    /// Whether its predicted track comes within d of where the robot stops.
    pub(super) reaches: bool,
    /// Whether it would conflict but for the robot going on past its way
    /// ([`Navigator::passes_behind`]): standing still would put the robot in it.
    pub(super) going_on: bool,
}

impl Navigator {
    /// How a track's predicted motion meets the path ahead of the robot, braking to
    /// `stop_m` from `speed_mps`: a conflict, unless the track passes behind the robot as it
    /// goes on ([`Navigator::passes_behind`]).
    pub(super) fn analyse(&self, t: &TrackState, pose: Pose, speed_mps: Real, stop_m: Real) -> TrackConflict {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let here = pose.position();
        let d = b.safety_distance_m;
        let look = self.config.dwa.reach_m(&robot) + self.config.lookahead_m;
        let (s_lo, s_hi) = (self.robot_s - robot.radius_m - t.radius_m, self.robot_s + look);
        let corridor = t.radius_m + robot.radius_m + d;
        let (s_o, _) = self.path.project(t.position, s_lo - 1.0, s_hi + 1.0);
        let tangent = self.path.tangent_at(s_o);
        let normal = Vector2::new(-tangent.y, tangent.x);
        let offset_m = (t.position - self.path.point_at(s_o)).dot(&normal);
        let speed = t.velocity.norm();
        let beta_deg = if tangent.norm() > 0.5 && speed > 1e-9 {
            (t.velocity.dot(&tangent) / speed).clamp(-1.0, 1.0).acos().to_degrees()
        } else {
            90.0
        };
        // Where the robot will stand once it has braked.
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let stand = here + heading * stop_m;
        let (mut entered, mut conflict, mut clears, mut reaches) = (false, false, false, false);
        let steps = (b.conflict_horizon_s / b.conflict_step_s).ceil() as usize;
        let clear_steps = (b.clear_horizon_s.max(b.conflict_horizon_s) / b.conflict_step_s).ceil() as usize;
        for k in 0..=clear_steps {
            let p = t.position + t.velocity * (k as Real * b.conflict_step_s);
            if (p - stand).norm() - t.radius_m - robot.radius_m < d {
                reaches = true;
                conflict = true;
                break;
            }
            let (s, off) = self.path.project(p, s_lo - 1.0, s_hi + 1.0);
            let ahead = s >= s_lo && s <= s_hi;
            if off < corridor && ahead {
                // A conflict only if it happens soon; later ones still decide clearing.
                if k <= steps || entered {
                    entered = true;
                    conflict = true;
                }
            } else if entered && off >= corridor {
                // Left the corridor sideways before reaching the robot.
                clears = true;
                break;
            }
        }
        let going_on = conflict && self.passes_behind(t, speed_mps);
        if going_on {
            (conflict, reaches) = (false, false);
        }
        let ahead = (t.position - here).dot(&heading) > 0.0 || s_o > self.robot_s;
        TrackConflict {
            s_m: s_o,
            beta_deg,
            offset_m,
            normal,
            ahead,
            conflict,
            clears: clears && !reaches,
            reaches,
            going_on,
        }
    }

    /// Whether a track passes behind the robot as the robot goes on: the robot is already
    /// over the track's way (it crosses the path's tangent no farther ahead than the robot's
    /// front), and going on along the path from `speed_mps`, speeding up to its top speed,
    /// keeps d from it until it is behind and drawing away. Then the robot clears the way
    /// instead of stopping in it or stepping aside (the DWA still keeps d from the
    /// prediction). A robot at rest is not going on: it waits as before, and one short of
    /// the track's way never races it across.
    ///
    /// Cost: one check every [`BehaviourParams::rollout_step_s`] over the conflict horizon,
    /// only for a track in conflict.
    pub(super) fn passes_behind(&self, t: &TrackState, speed_mps: Real) -> bool {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        if speed_mps < b.min_track_speed_mps {
            return false;
        }
        // Where the track's way crosses the path's tangent at the robot, ahead of it: the
        // robot must already be over it (its front past it), never race it across.
        let tangent = self.path.tangent_at(self.robot_s);
        let cross = tangent.perp(&t.velocity);
        if cross.abs() < 1e-9 {
            return false;
        }
        let ahead_m = (t.position - self.path.point_at(self.robot_s)).perp(&t.velocity) / cross;
        if ahead_m > robot.radius_m {
            return false;
        }
        let need = b.safety_distance_m + t.radius_m + robot.radius_m;
        let (v0, a) = (speed_mps, robot.max_accel_mps2.max(1e-6));
        let accelerating_s = (robot.max_speed_mps - v0).max(0.0) / a;
        let dt = b.rollout_step_s;
        for k in 0..=(b.conflict_horizon_s / dt).ceil() as usize {
            let time = k as Real * dt;
            let ta = time.min(accelerating_s);
            let s = self.robot_s + v0 * time + a * ta * (0.5 * ta + (time - ta));
            let (p, tangent) = (self.path.point_at(s), self.path.tangent_at(s));
            let rel = t.position + t.velocity * time - p;
            if rel.norm() < need {
                return false;
            }
            // Behind the robot and drawing away from it.
            if rel.dot(&tangent) < 0.0 && (t.velocity - tangent * (v0 + a * ta)).dot(&rel) > 0.0 {
                return true;
            }
        }
        false
    }
}

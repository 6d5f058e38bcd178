//! The safety-distance behaviours: classify each track and arbitrate a decision.

use super::*;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::Mode;
use crate::local::dwa::PointIndex;

/// What the behaviours decide for one step.
#[derive(Clone, Copy, Debug)]
pub(super) struct Decision {
    pub(super) mode: Mode,
    pub(super) speed_cap_mps: Option<Real>,
    pub(super) path_weight_scale: Real,
    /// A local goal that replaces the look-ahead point (passing an oncoming obstacle).
    pub(super) local_goal: Option<Point2>,
    /// Waiting needs room first: back off straight at the lowest (negative) speed.
    pub(super) back_off: bool,
    /// Step aside to this point beside the path and stand there
    /// ([`Navigator::step_aside_target`]).
    pub(super) step_aside: Option<Point2>,
}

impl Navigator {
    /// The safety-distance behaviours: classifies each nearby moving track and merges the
    /// classes into a mode, a speed cap, a weight on the path terms and, when evading, a
    /// local goal beside the obstacle.
    pub(super) fn decide(&mut self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Decision {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let here = pose.position();
        let d = b.safety_distance_m;
        let stop = speed_mps.max(0.0).powi(2) / (2.0 * robot.max_brake_mps2.max(1e-6));
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let mut decision = Decision {
            mode: Mode::Track,
            speed_cap_mps: None,
            path_weight_scale: 1.0,
            local_goal: None,
            back_off: false,
            step_aside: None,
        };
        let (mut any_wait, mut any_avoid, mut any_follow) = (false, false, false);
        let mut any_back_off = false;
        // Whether some track passes behind the robot only as long as it goes on.
        let mut any_going_on = false;
        let mut back_off: Option<Option<Real>> = None;
        // The nearest track evaded: its gap, the point beside it, the side passed on, and
        // whether it is a leader the robot trailed that has turned back towards it.
        let mut evade: Option<(Real, Point2, Real, bool)> = None;
        let ids: Vec<String> = self.tracks.keys().cloned().collect();
        for id in ids {
            let t = self.tracks[&id].clone();
            let speed = t.velocity.norm();
            let rel = t.position - here;
            let gap = rel.norm() - t.radius_m - robot.radius_m;
            // How fast the gap closes, for an engage distance that grows with it.
            let closing = if rel.norm() > 1e-9 {
                -(t.velocity - heading * speed_mps).dot(&(rel / rel.norm()))
            } else {
                0.0
            };
            let mut engage = d + stop + b.engage_margin_m + closing.max(0.0) * b.lead_time_s;
            if t.class.is_some() {
                engage += b.release_margin_m;
            }
            let mut trail = false;
            let class = if speed < b.min_track_speed_mps || gap > engage {
                None
            } else {
                let c = self.analyse(&t, pose, speed_mps, stop);
                any_going_on |= c.going_on;
                let h = b.angle_hysteresis_deg;
                let follow_limit = if t.class == Some(TrackClass::Follow) {
                    b.follow_angle_deg + h
                } else {
                    b.follow_angle_deg
                };
                let wait_limit = match t.class {
                    Some(TrackClass::Wait | TrackClass::Evade) => b.wait_angle_deg - h,
                    _ => b.wait_angle_deg,
                };
                let head_on_limit = if t.class == Some(TrackClass::Evade) {
                    180.0 - b.wait_angle_deg - h
                } else {
                    180.0 - b.wait_angle_deg
                };
                let corridor = t.radius_m + robot.radius_m + d;
                // Whether waiting (after a short straight back-off) keeps d from one that
                // would reach the robot where it stops.
                let back = if c.conflict && c.reaches && c.beta_deg > wait_limit {
                    // The same for every track (it checks them all): once per step.
                    *back_off.get_or_insert_with(|| self.back_off_s(pose, speed_mps, points))
                } else {
                    None
                };
                if c.beta_deg < follow_limit {
                    (c.ahead && c.offset_m.abs() < corridor).then_some(TrackClass::Follow)
                } else if c.beta_deg > wait_limit {
                    match (c.conflict, c.clears) {
                        (false, _) => None,
                        (true, true) if t.class != Some(TrackClass::Evade) => Some(TrackClass::Wait),
                        // One that would reach the robot where it stops, but passes it
                        // once the robot has backed off a little, is waited for too:
                        // backing off and waiting turn the robot by nothing, stepping
                        // aside and back (or the DWA's swerve) by the detour's angle four
                        // times.
                        (true, _) if back.is_some() => {
                            any_back_off |= back.is_some_and(|s| s > 0.0);
                            Some(TrackClass::Wait)
                        }
                        // Only an obstacle coming along the path is passed beside; one
                        // crossing it is waited for (the paper's rule), or avoided by
                        // the plain DWA when it would reach the robot.
                        (true, _) if c.beta_deg <= head_on_limit => {
                            if c.reaches {
                                Some(TrackClass::Avoid)
                            } else {
                                Some(TrackClass::Wait)
                            }
                        }
                        (true, _) => {
                            // Pass on the side with more room (keeping the side once chosen).
                            let pass = t.radius_m + robot.radius_m + d + b.evade_extra_m;
                            // Where it will be, sideways, when the robot meets it: an
                            // obstacle drifting across the path must not draw the robot
                            // along with it.
                            let tangent = Vector2::new(c.normal.y, -c.normal.x);
                            let closing = (speed_mps - t.velocity.dot(&tangent)).max(0.2);
                            let t_meet =
                                ((c.s_m - self.robot_s).max(0.0) / closing).min(b.conflict_horizon_s);
                            let lateral = t.velocity.dot(&c.normal);
                            let offset = c.offset_m + lateral * t_meet;
                            // The robot passes it beside the path where they meet, never
                            // behind the robot (an obstacle walking back along the path
                            // must not draw the robot back with it), and no farther off
                            // the path than passing it needs.
                            let s_pass = c.s_m.max(self.robot_s + self.config.lookahead_m.min(1.0));
                            let base = self.path.point_at(s_pass);
                            let need = |side: Real| (pass + side * offset).max(0.0);
                            // How far the robot's body can step off the path there (the map
                            // and the sensed points), up to what passing needs: the
                            // step-aside point stays in free space (a point inside a shelf
                            // would pull the robot against it, out of the aisle).
                            let free = |side: Real| {
                                let limit = need(side);
                                let mut shift: Real = 0.0;
                                let mut budget = MAX_PATH_SAMPLES;
                                while shift + 0.05 <= limit && budget > 0 {
                                    let q = base + c.normal * (side * (shift + 0.05));
                                    if !self.has_room(q, self.body_m(), points) {
                                        break;
                                    }
                                    shift += 0.05;
                                    budget -= 1;
                                }
                                shift
                            };
                            // Room at the obstacle's side now (up to 0.5 m counts), and a
                            // preference for the side away from where it will be once the
                            // robot has passed it (so behind one that crosses); ties go right.
                            let room = |side: Real| {
                                let q = t.position + c.normal * (side * pass);
                                let clearance = self.map.clearance(self.config.unknown_is_free);
                                points.distance_m(q).min(clearance.clearance_at(q)) - robot.radius_m
                            };
                            let passed = c.offset_m + lateral * (t_meet + pass / closing);
                            let lean = -passed.clamp(-0.5, 0.5);
                            let score = |side: Real| room(side).min(0.5) + side * lean;
                            let side = match t.evade_side {
                                Some(s) if room(s) > 0.05 => s,
                                _ if score(1.0) > score(-1.0) + 0.05 => 1.0,
                                _ => -1.0,
                            };
                            let target = base + c.normal * (side * free(side));
                            if let Some(state) = self.tracks.get_mut(&id) {
                                state.evade_side = Some(side);
                            }
                            if evade.is_none_or(|(g, ..)| gap < g) {
                                evade = Some((gap, target, side, t.trailed));
                            }
                            Some(TrackClass::Evade)
                        }
                    }
                } else {
                    // One ahead in the corridor that moves the same way (within the wait
                    // angle) is also trailed at the follow gap while the DWA goes round it,
                    // so a leader that stops or turns back leaves room to react.
                    trail = c.ahead && c.offset_m.abs() < corridor;
                    c.conflict.then_some(TrackClass::Avoid)
                }
            };
            if let Some(state) = self.tracks.get_mut(&id) {
                state.trailed = class == Some(TrackClass::Follow)
                    || (class == Some(TrackClass::Avoid) && trail)
                    || (state.trailed && class.is_some());
                state.class = class;
                if class != Some(TrackClass::Evade) {
                    state.evade_side = None;
                }
            }
            match class {
                Some(TrackClass::Wait) => any_wait = true,
                Some(TrackClass::Avoid) | Some(TrackClass::Follow) => {
                    if class == Some(TrackClass::Avoid) {
                        any_avoid = true;
                        if !trail {
                            continue;
                        }
                    } else {
                        any_follow = true;
                    }
                    let tangent = self.path.tangent_at(self.robot_s);
                    let along = t.velocity.dot(&tangent).max(0.0);
                    let err = gap - d - b.follow_extra_gap_m.max(b.follow_headway_s * speed);
                    let extra = if err >= 0.0 {
                        (b.follow_gain_per_s * err).min((2.0 * robot.max_brake_mps2 * err).sqrt())
                    } else {
                        b.follow_gain_per_s * err
                    };
                    let cap = (along + extra).max(0.0);
                    decision.speed_cap_mps = Some(decision.speed_cap_mps.map_or(cap, |c: Real| c.min(cap)));
                }
                Some(TrackClass::Evade) | None => {}
            }
        }
        let waited_too_long = self.wait_started_s.is_some_and(|t0| self.time_s - t0 > b.max_wait_s);
        // Once a pass is over, the robot returns to the path along a reference that comes
        // back from where it is on a long cosine ramp, where all of that is free, rather than
        // straight for the look-ahead point.
        if evade.is_some() {
            self.back = None;
        } else if self.evading {
            let (s, _) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
            let t = self.path.tangent_at(s);
            let offset = (here - self.path.point_at(s)).dot(&Vector2::new(-t.y, t.x));
            self.back = self.free_return(offset, s, points);
        } else if self.back.is_some_and(|r| self.robot_s > r.end_s()) {
            self.back = None;
        }
        self.evading = evade.is_some();
        // A leader that turns back and walks at the robot trailing it comes within d sooner
        // than the DWA's arcs can pass it (they cannot turn first and then go): step aside
        // to a spot checked to keep d and stand there while it passes, when there is one.
        // The same when the DWA's best way past an oncoming obstacle was to back away from
        // it: reversing at the lowest speed from a walker that comes faster loses d.
        let reversed = std::mem::take(&mut self.evade_reversed);
        self.step_aside = match evade {
            Some((_, _, side, turned_back)) if turned_back || reversed || self.step_aside.is_some() => {
                self.step_aside_target(pose, speed_mps, side, points)
            }
            _ => None,
        };
        decision.step_aside = self.step_aside;
        if let Some((_, target, ..)) = evade {
            decision.mode = Mode::Evade;
            decision.path_weight_scale = 0.0;
            decision.local_goal = Some(target);
        } else if any_avoid || (any_wait && (waited_too_long || any_going_on)) {
            // Waiting for one track must not stop the robot in the way of another that passes
            // behind it only while it goes on (world 5239: braking for a walker ahead, it stood
            // in the way of a fast one crossing behind it): the DWA, keeping d, decides.
            decision.mode = Mode::Avoid;
            decision.path_weight_scale = 0.3;
        } else if any_wait {
            decision.mode = Mode::Wait;
            decision.speed_cap_mps = Some(0.0);
            decision.back_off = any_back_off;
        } else if any_follow {
            decision.mode = Mode::Follow;
            decision.path_weight_scale = 2.0;
        } else if matches!(self.mode, Mode::Wait | Mode::Follow)
            && self.time_s - self.mode_since_s < b.min_dwell_s
        {
            // Hold a behaviour a little before going back to tracking.
            decision.mode = self.mode;
            if self.mode == Mode::Wait {
                decision.speed_cap_mps = Some(0.0);
            }
        }
        if decision.mode == Mode::Wait {
            self.wait_started_s.get_or_insert(self.time_s);
        } else {
            self.wait_started_s = None;
        }
        decision
    }
}

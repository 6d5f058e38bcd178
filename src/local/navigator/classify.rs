//! One track's verdict for a step: whether it engages the behaviours, and then which
//! (follow, wait, avoid, evade), with hysteresis on the angles (section 3.5.1).
//!
//! [`classify`] is the table, a pure function of the track's conflict with the path
//! ([`TrackConflict`]), its class last step and the angle limits; [`Navigator::judge`]
//! runs the geometry it needs.

use super::conflict::TrackConflict;
use super::params::BehaviourParams;
use super::tracks::{TrackClass, TrackState};
use super::{MAX_PATH_SAMPLES, Navigator};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::RobotLimits;
use crate::local::dwa::PointIndex;

/// What one track makes the robot do this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Verdict {
    /// Nothing: not engaged, or no conflict.
    Ignore,
    /// Follow it: ahead in the corridor, moving the same way.
    Follow,
    /// Wait for it to clear (`back_off`: after backing off straight first).
    Wait {
        /// Whether waiting needs a straight back-off first.
        back_off: bool,
    },
    /// Leave it to the DWA (`trail`: keeping the follow gap behind it meanwhile).
    Avoid {
        /// Whether it is ahead in the corridor moving the same way, so trailed.
        trail: bool,
    },
    /// Pass beside it: it comes head-on along the path and will not clear it.
    Evade,
}

/// The angle limits of the classes for a track, with hysteresis: a track keeps its class
/// until the angle passes the threshold by [`BehaviourParams::angle_hysteresis_deg`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct AngleLimits {
    /// Below this angle between its motion and the path the robot follows, degrees.
    pub(super) follow_deg: Real,
    /// Above this the robot waits (or evades), degrees.
    pub(super) wait_deg: Real,
    /// Above this a track comes head-on along the path (evaded, not waited for), degrees.
    pub(super) head_on_deg: Real,
}

impl AngleLimits {
    /// The limits for a track whose class was `prior`.
    pub(super) fn new(prior: Option<TrackClass>, b: &BehaviourParams) -> Self {
        let h = b.angle_hysteresis_deg;
        let follow_deg =
            if prior == Some(TrackClass::Follow) { b.follow_angle_deg + h } else { b.follow_angle_deg };
        let wait_deg = match prior {
            Some(TrackClass::Wait | TrackClass::Evade { .. }) => b.wait_angle_deg - h,
            _ => b.wait_angle_deg,
        };
        let head_on_deg = if matches!(prior, Some(TrackClass::Evade { .. })) {
            180.0 - b.wait_angle_deg - h
        } else {
            180.0 - b.wait_angle_deg
        };
        Self { follow_deg, wait_deg, head_on_deg }
    }
}

/// The verdict on an engaged track: `c` its conflict with the path, `prior` its class last
/// step, `corridor_m` the half-width within which it is on the path, `back_off_s` the
/// back-off that makes waiting keep d when it would reach the robot where it stops
/// ([`Navigator::back_off_s`], asked only then).
pub(super) fn classify(
    c: &TrackConflict,
    prior: Option<TrackClass>,
    limits: &AngleLimits,
    corridor_m: Real,
    back_off_s: Option<Real>,
) -> Verdict {
    let in_corridor_ahead = c.ahead && c.offset_m.abs() < corridor_m;
    if c.beta_deg < limits.follow_deg {
        return if in_corridor_ahead { Verdict::Follow } else { Verdict::Ignore };
    }
    if c.beta_deg > limits.wait_deg {
        return across(c, prior, limits, back_off_s);
    }
    // One ahead in the corridor that moves the same way (within the wait angle) is also
    // trailed at the follow gap while the DWA goes round it, so a leader that stops or
    // turns back leaves room to react.
    if c.conflict { Verdict::Avoid { trail: in_corridor_ahead } } else { Verdict::Ignore }
}

/// The verdict on an engaged track beyond the wait angle (crossing, or coming at the
/// robot): [`classify`]'s second half.
fn across(
    c: &TrackConflict,
    prior: Option<TrackClass>,
    limits: &AngleLimits,
    back_off_s: Option<Real>,
) -> Verdict {
    if !c.conflict {
        return Verdict::Ignore;
    }
    if c.clears && !matches!(prior, Some(TrackClass::Evade { .. })) {
        return Verdict::Wait { back_off: false };
    }
    // One that would reach the robot where it stops, but passes it once the robot has
    // backed off a little, is waited for too: backing off and waiting turn the robot by
    // nothing, stepping aside and back (or the DWA's swerve) by the detour's angle four
    // times.
    if let Some(back_s) = back_off_s {
        return Verdict::Wait { back_off: back_s > 0.0 };
    }
    // Only an obstacle coming along the path is passed beside; one crossing it is waited
    // for (the paper's rule), or avoided by the plain DWA when it would reach the robot.
    if c.beta_deg <= limits.head_on_deg {
        return if c.reaches { Verdict::Avoid { trail: false } } else { Verdict::Wait { back_off: false } };
    }
    Verdict::Evade
}

/// The side to pass an evaded obstacle on (left +1, right -1): the side kept from the last
/// step while it has room, else the one with more room (up to a cap) plus `lean`, the
/// preference for the side away from where the obstacle will be once passed; ties go right.
pub(super) fn pass_side(
    prior: Option<Real>,
    room_left_m: Real,
    room_right_m: Real,
    lean: Real,
    b: &BehaviourParams,
) -> Real {
    let room = |side: Real| if side > 0.0 { room_left_m } else { room_right_m };
    let score = |side: Real| room(side).min(b.evade_room_cap_m) + side * lean;
    match prior {
        Some(s) if room(s) > b.evade_keep_side_room_m => s,
        _ if score(1.0) > score(-1.0) + b.evade_side_margin_m => 1.0,
        _ => -1.0,
    }
}

/// The speed cap behind a leader at `gap_m` moving at `leader_speed_mps` (`along_mps` of
/// it along the path): its speed plus a term that closes the error to the follow gap
/// (d plus the larger of the extra gap and the headway), never faster than braking allows.
pub(super) fn follow_speed_cap(
    along_mps: Real,
    gap_m: Real,
    leader_speed_mps: Real,
    b: &BehaviourParams,
    robot: &RobotLimits,
) -> Real {
    let err = gap_m - b.safety_distance_m - b.follow_extra_gap_m.max(b.follow_headway_s * leader_speed_mps);
    let extra = if err >= 0.0 {
        (b.follow_gain_per_s * err).min((2.0 * robot.max_brake_mps2 * err).sqrt())
    } else {
        b.follow_gain_per_s * err
    };
    (along_mps + extra).max(0.0)
}

/// The robot as one step's behaviours see it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Perception {
    /// The robot's pose.
    pub(super) pose: Pose,
    /// Its forward speed, m/s.
    pub(super) speed_mps: Real,
    /// Its braking distance from that speed, metres.
    pub(super) stop_m: Real,
    /// Its unit heading.
    pub(super) heading: Vector2,
}

impl Perception {
    /// The robot at `pose` moving at `speed_mps`.
    pub(super) fn new(pose: Pose, speed_mps: Real, robot: &RobotLimits) -> Self {
        let stop_m = speed_mps.max(0.0).powi(2) / (2.0 * robot.max_brake_mps2.max(1e-6));
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        Self { pose, speed_mps, stop_m, heading }
    }
}

/// One track's verdict and what arbitration needs of it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Judged {
    /// Its surface gap to the robot, metres.
    pub(super) gap_m: Real,
    /// The verdict.
    pub(super) verdict: Verdict,
    /// Whether it passes behind the robot only as long as the robot goes on.
    pub(super) going_on: bool,
    /// When evaded: the point beside it to pass by, and the side.
    pub(super) pass: Option<(Point2, Real)>,
}

impl Navigator {
    /// The surface gap to a track when it engages the behaviours: moving, and nearer than
    /// d + the stopping distance + the engage margin + its closing speed times the lead
    /// time (+ the release margin while it has a class).
    pub(super) fn engaged_gap(&self, t: &TrackState, seen: &Perception) -> Option<Real> {
        let b = self.config.behaviours;
        let rel = t.position - seen.pose.position();
        let gap = rel.norm() - t.radius_m - self.config.robot.radius_m;
        // How fast the gap closes, for an engage distance that grows with it.
        let closing = if rel.norm() > 1e-9 {
            -(t.velocity - seen.heading * seen.speed_mps).dot(&(rel / rel.norm()))
        } else {
            0.0
        };
        let mut engage =
            b.safety_distance_m + seen.stop_m + b.engage_margin_m + closing.max(0.0) * b.lead_time_s;
        if t.class.is_some() {
            engage += b.release_margin_m;
        }
        if t.velocity.norm() < b.min_track_speed_mps || gap > engage { None } else { Some(gap) }
    }

    /// One track's verdict: engagement, conflict, the class table, and for an evaded one
    /// where to pass it. `back_off` caches [`Navigator::back_off_s`], the same for every
    /// track in a step.
    pub(super) fn judge(
        &self,
        t: &TrackState,
        seen: &Perception,
        points: &PointIndex,
        back_off: &mut Option<Option<Real>>,
    ) -> Option<Judged> {
        let gap_m = self.engaged_gap(t, seen)?;
        let (pose, speed_mps) = (seen.pose, seen.speed_mps);
        let c = self.analyse(t, pose, speed_mps, seen.stop_m);
        let limits = AngleLimits::new(t.class, &self.config.behaviours);
        let corridor = t.radius_m + self.config.robot.radius_m + self.config.behaviours.safety_distance_m;
        // Whether waiting (after a short straight back-off) keeps d from one that would
        // reach the robot where it stops.
        let back = if c.conflict && c.reaches && c.beta_deg > limits.wait_deg {
            *back_off.get_or_insert_with(|| self.back_off_s(pose, speed_mps, points))
        } else {
            None
        };
        let verdict = classify(&c, t.class, &limits, corridor, back);
        let pass = (verdict == Verdict::Evade).then(|| self.pass_point(t, &c, speed_mps, points));
        Some(Judged { gap_m, verdict, going_on: c.going_on, pass })
    }

    /// Where to pass an oncoming obstacle, and on which side: beside the path where they
    /// meet, on the side with more room (kept once chosen), no farther off the path than
    /// passing needs and the body can step.
    fn pass_point(
        &self,
        t: &TrackState,
        c: &TrackConflict,
        speed_mps: Real,
        points: &PointIndex,
    ) -> (Point2, Real) {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let pass = t.radius_m + robot.radius_m + b.safety_distance_m + b.evade_extra_m;
        // Where it will be, sideways, when the robot meets it: an obstacle drifting across
        // the path must not draw the robot along with it.
        let tangent = Vector2::new(c.normal.y, -c.normal.x);
        let closing = (speed_mps - t.velocity.dot(&tangent)).max(b.evade_min_closing_mps);
        let t_meet = ((c.s_m - self.robot_s).max(0.0) / closing).min(b.conflict_horizon_s);
        let lateral = t.velocity.dot(&c.normal);
        let offset = c.offset_m + lateral * t_meet;
        // The robot passes it beside the path where they meet, never behind the robot (an
        // obstacle walking back along the path must not draw the robot back with it), and
        // no farther off the path than passing it needs.
        let s_pass = c.s_m.max(self.robot_s + self.config.lookahead_m.min(b.evade_pass_ahead_m));
        let base = self.path.point_at(s_pass);
        // Room at the obstacle's side now, and a preference for the side away from where
        // it will be once the robot has passed it (so behind one that crosses).
        let room = |side: Real| {
            let q = t.position + c.normal * (side * pass);
            let clearance = self.map.clearance(self.config.unknown_is_free);
            points.distance_m(q).min(clearance.clearance_at(q)) - robot.radius_m
        };
        let passed = c.offset_m + lateral * (t_meet + pass / closing);
        let lean = -passed.clamp(-b.evade_lean_cap_m, b.evade_lean_cap_m);
        let prior = match t.class {
            Some(TrackClass::Evade { side }) => Some(side),
            _ => None,
        };
        let side = pass_side(prior, room(1.0), room(-1.0), lean, &b);
        let limit = (pass + side * offset).max(0.0);
        (base + c.normal * (side * self.free_shift(base, c.normal * side, limit, points)), side)
    }

    /// How far the robot's body can step from `base` along the unit `direction` (the map
    /// and the sensed points), in [`BehaviourParams::step_aside_shift_step_m`] steps up to `limit_m`: the step-aside point stays
    /// in free space (a point inside a shelf would pull the robot against it, out of the
    /// aisle), metres.
    fn free_shift(&self, base: Point2, direction: Vector2, limit_m: Real, points: &PointIndex) -> Real {
        let mut shift: Real = 0.0;
        let mut budget = MAX_PATH_SAMPLES;
        let step = self.config.behaviours.step_aside_shift_step_m;
        while shift + step <= limit_m && budget > 0 {
            let q = base + direction * (shift + step);
            if !self.has_room(q, self.body_m(), points) {
                break;
            }
            shift += step;
            budget -= 1;
        }
        shift
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    /// A track ahead on the path moving at `beta_deg` to it, conflicting with it (neither
    /// clearing it nor reaching the robot).
    fn conflict(beta_deg: Real) -> TrackConflict {
        TrackConflict {
            s_m: 3.0,
            beta_deg,
            offset_m: 0.0,
            normal: Vector2::new(0.0, 1.0),
            ahead: true,
            conflict: true,
            clears: false,
            reaches: false,
            going_on: false,
        }
    }

    fn verdict(c: TrackConflict, prior: Option<TrackClass>, back_off_s: Option<Real>) -> Verdict {
        let b = BehaviourParams::default();
        classify(&c, prior, &AngleLimits::new(prior, &b), 0.7, back_off_s)
    }

    #[test]
    fn the_class_table_on_hand_made_situations() {
        let evaded = Some(TrackClass::Evade { side: 1.0 });
        let cases = [
            (
                "a same-way walker ahead in the corridor is followed",
                conflict(5.0),
                None,
                None,
                Verdict::Follow,
            ),
            (
                "a same-way walker beside the corridor is not",
                TrackConflict { offset_m: 1.0, ..conflict(5.0) },
                None,
                None,
                Verdict::Ignore,
            ),
            (
                "nor one behind the robot",
                TrackConflict { ahead: false, ..conflict(5.0) },
                None,
                None,
                Verdict::Ignore,
            ),
            (
                "a walker angling across ahead is left to the DWA and trailed",
                conflict(30.0),
                None,
                None,
                Verdict::Avoid { trail: true },
            ),
            (
                "one angling across beside the corridor is left to the DWA untrailed",
                TrackConflict { offset_m: 1.0, ..conflict(30.0) },
                None,
                None,
                Verdict::Avoid { trail: false },
            ),
            (
                "one angling away without conflict is ignored",
                TrackConflict { conflict: false, ..conflict(30.0) },
                None,
                None,
                Verdict::Ignore,
            ),
            (
                "a crossing walker that will clear the corridor is waited for",
                TrackConflict { clears: true, ..conflict(90.0) },
                None,
                None,
                Verdict::Wait { back_off: false },
            ),
            (
                "a crossing walker that reaches where the robot stops is avoided",
                TrackConflict { reaches: true, ..conflict(90.0) },
                None,
                None,
                Verdict::Avoid { trail: false },
            ),
            (
                "a crossing walker that stays in the corridor is waited for",
                conflict(90.0),
                None,
                None,
                Verdict::Wait { back_off: false },
            ),
            ("a head-on walker that will not clear is evaded", conflict(170.0), None, None, Verdict::Evade),
            (
                "a head-on walker that will clear is waited for",
                TrackConflict { clears: true, ..conflict(170.0) },
                None,
                None,
                Verdict::Wait { back_off: false },
            ),
            (
                "but one already being evaded stays evaded though it would clear",
                TrackConflict { clears: true, ..conflict(170.0) },
                evaded,
                None,
                Verdict::Evade,
            ),
            (
                "one that reaches the robot but passes after a back-off is waited for after it",
                TrackConflict { reaches: true, ..conflict(170.0) },
                None,
                Some(1.5),
                Verdict::Wait { back_off: true },
            ),
            (
                "and one for which standing still is enough is waited for in place",
                TrackConflict { reaches: true, ..conflict(170.0) },
                None,
                Some(0.0),
                Verdict::Wait { back_off: false },
            ),
            (
                "a walker that passes behind the robot as it goes on is no conflict",
                TrackConflict { conflict: false, going_on: true, ..conflict(100.0) },
                None,
                None,
                Verdict::Ignore,
            ),
        ];
        for (situation, c, prior, back, expected) in cases {
            assert_eq!(verdict(c, prior, back), expected, "{situation}");
        }
    }

    #[test]
    fn classes_hold_until_the_angle_passes_the_threshold_by_the_hysteresis() {
        // Follow below 15 deg, kept to 20 deg.
        assert_eq!(verdict(conflict(18.0), None, None), Verdict::Avoid { trail: true });
        assert_eq!(verdict(conflict(18.0), Some(TrackClass::Follow), None), Verdict::Follow);
        // Wait above 45 deg, kept down to 40 deg.
        assert_eq!(verdict(conflict(42.0), None, None), Verdict::Avoid { trail: true });
        assert_eq!(verdict(conflict(42.0), Some(TrackClass::Wait), None), Verdict::Wait { back_off: false });
        // Head-on above 135 deg, kept down to 130 deg.
        assert_eq!(verdict(conflict(133.0), None, None), Verdict::Wait { back_off: false });
        assert_eq!(verdict(conflict(133.0), Some(TrackClass::Evade { side: -1.0 }), None), Verdict::Evade);
    }

    #[test]
    fn the_pass_side_is_kept_while_it_has_room_else_the_roomier_wins_and_ties_go_right() {
        let b = BehaviourParams::default();
        let cases = [
            ("kept with room", Some(1.0), 0.2, 2.0, 0.0, 1.0),
            ("dropped without room", Some(1.0), 0.01, 2.0, 0.0, -1.0),
            ("more room on the left", None, 0.5, 0.2, 0.0, 1.0),
            ("room beyond the cap counts as the cap: a tie", None, 3.0, 0.5, 0.0, -1.0),
            ("a tie goes right", None, 0.4, 0.4, 0.0, -1.0),
            ("the lean decides a tie", None, 0.4, 0.4, 0.2, 1.0),
            ("a lean within the margin does not", None, 0.4, 0.4, 0.02, -1.0),
        ];
        for (situation, prior, left, right, lean, expected) in cases {
            assert_eq!(pass_side(prior, left, right, lean, &b), expected, "{situation}");
        }
    }

    #[test]
    fn the_follow_cap_holds_the_follow_gap() {
        let b = BehaviourParams::default();
        let robot = RobotLimits::default();
        // At 0.5 m/s the gap aimed at is d + 3 s x 0.5 m/s = 1.8 m: there, the leader's speed.
        assert_abs_diff_eq!(follow_speed_cap(0.5, 1.8, 0.5, &b, &robot), 0.5, epsilon = 1e-12);
        // Nearer, slower (never backwards); farther, faster, within what braking allows.
        assert_abs_diff_eq!(follow_speed_cap(0.5, 1.0, 0.5, &b, &robot), 0.0, epsilon = 1e-12);
        assert!(follow_speed_cap(0.5, 1.6, 0.5, &b, &robot) < 0.5);
        assert_abs_diff_eq!(follow_speed_cap(0.5, 3.8, 0.5, &b, &robot), 0.5 + 1.6, epsilon = 1e-12);
        assert_abs_diff_eq!(
            follow_speed_cap(0.0, 1.2, 0.0, &b, &robot),
            0.08_f64.sqrt().min(0.08),
            epsilon = 1e-12
        );
    }
}

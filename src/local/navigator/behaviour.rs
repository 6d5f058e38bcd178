//! The safety-distance behaviours of section 3.5.1 as a pipeline: perceive the robot
//! ([`Perception`]), judge each track ([`Navigator::judge`], `classify.rs`), sum the
//! verdicts up ([`Verdicts`]), arbitrate them by one priority table ([`arbitrate`]) and,
//! after the DWA, settle the mode reported ([`reported_mode`]).

use super::Navigator;
use super::classify::{Judged, Perception, Verdict, follow_speed_cap};
use super::params::BehaviourParams;
use super::tracks::TrackClass;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::Mode;
use crate::local::dwa::PointIndex;

/// What the behaviours decide for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Decision {
    /// The mode chosen (before [`reported_mode`]).
    pub(super) mode: Mode,
    /// The DWA's speed cap, m/s.
    pub(super) speed_cap_mps: Option<Real>,
    /// The weight on the DWA's path terms (1 is tracking's).
    pub(super) path_weight_scale: Real,
    /// A local goal that replaces the look-ahead point (passing an oncoming obstacle).
    pub(super) local_goal: Option<Point2>,
    /// Waiting needs room first: back off straight at the lowest (negative) speed.
    pub(super) back_off: bool,
    /// Step aside to this point beside the path and stand there
    /// ([`Navigator::step_aside_target`]).
    pub(super) step_aside: Option<Point2>,
}

impl Decision {
    /// Tracking: no cap, the path terms at their weight (the classic controller's every step).
    pub(super) fn track() -> Self {
        Self {
            mode: Mode::Track,
            speed_cap_mps: None,
            path_weight_scale: 1.0,
            local_goal: None,
            back_off: false,
            step_aside: None,
        }
    }
}

/// The nearest track evaded this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pass {
    /// Its surface gap, metres.
    pub(super) gap_m: Real,
    /// The point beside it to pass by.
    pub(super) target: Point2,
    /// The side passed on (left +1, right -1).
    pub(super) side: Real,
    /// Whether it is a leader the robot trailed that has turned back towards it.
    pub(super) turned_back: bool,
}

/// The verdicts of one step's tracks, summed up for [`arbitrate`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Verdicts {
    /// Some track is waited for.
    pub(super) wait: bool,
    /// Waiting needs a straight back-off first.
    pub(super) back_off: bool,
    /// Some track is left to the DWA.
    pub(super) avoid: bool,
    /// Some track is followed.
    pub(super) follow: bool,
    /// Some track passes behind the robot only as long as it goes on.
    pub(super) going_on: bool,
    /// The smallest speed cap of the tracks followed or trailed, m/s.
    pub(super) speed_cap_mps: Option<Real>,
    /// The nearest track evaded.
    pub(super) pass: Option<Pass>,
}

impl Verdicts {
    /// Adds one track's verdict (`turned_back`: it was trailed; `cap`: its follow speed cap).
    pub(super) fn add(&mut self, judged: &Judged, turned_back: bool, cap: impl FnOnce() -> Real) {
        self.going_on |= judged.going_on;
        let capped = match judged.verdict {
            Verdict::Wait { back_off } => {
                self.wait = true;
                self.back_off |= back_off;
                false
            }
            Verdict::Avoid { trail } => {
                self.avoid = true;
                trail
            }
            Verdict::Follow => {
                self.follow = true;
                true
            }
            Verdict::Evade => {
                if let Some((target, side)) = judged.pass
                    && self.pass.is_none_or(|p| judged.gap_m < p.gap_m)
                {
                    self.pass = Some(Pass { gap_m: judged.gap_m, target, side, turned_back });
                }
                false
            }
            Verdict::Ignore => false,
        };
        if capped {
            let cap = cap();
            self.speed_cap_mps = Some(self.speed_cap_mps.map_or(cap, |c: Real| c.min(cap)));
        }
    }
}

/// The priority table: evade the nearest oncoming track; else avoid (a track left to the
/// DWA, or a wait that has lasted too long, or one that would stop the robot in the way
/// of a track passing behind it only while it goes on); else wait; else follow; else hold
/// a `wait` or `follow` reported less than the dwell ago (`held`); else track.
pub(super) fn arbitrate(
    verdicts: &Verdicts,
    waited_too_long: bool,
    held: Option<Mode>,
    step_aside: Option<Point2>,
    b: &BehaviourParams,
) -> Decision {
    let mut decision = Decision { speed_cap_mps: verdicts.speed_cap_mps, step_aside, ..Decision::track() };
    if let Some(pass) = verdicts.pass {
        decision.mode = Mode::Evade;
        decision.path_weight_scale = b.evade_path_weight_scale;
        decision.local_goal = Some(pass.target);
    } else if verdicts.avoid || (verdicts.wait && (waited_too_long || verdicts.going_on)) {
        // Waiting for one track must not stop the robot in the way of another that passes
        // behind it only while it goes on (braking for a walker ahead, it would stand in
        // the way of a fast one crossing behind it): the DWA, keeping d, decides.
        decision.mode = Mode::Avoid;
        decision.path_weight_scale = b.avoid_path_weight_scale;
    } else if verdicts.wait {
        decision.mode = Mode::Wait;
        decision.speed_cap_mps = Some(0.0);
        decision.back_off = verdicts.back_off;
    } else if verdicts.follow {
        decision.mode = Mode::Follow;
        decision.path_weight_scale = b.follow_path_weight_scale;
    } else if let Some(mode) = held {
        // Hold a behaviour a little before going back to tracking.
        decision.mode = mode;
        if mode == Mode::Wait {
            decision.speed_cap_mps = Some(0.0);
        }
    }
    decision
}

/// What the DWA's step tells [`reported_mode`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct AfterDwa {
    /// The robot's distance from its path, metres.
    pub(super) off_path_m: Real,
    /// Whether the chosen trajectory comes near an obstacle
    /// ([`BehaviourParams::near_clearance_fraction`]).
    pub(super) near: bool,
    /// When stepping aside: whether the robot stands at the spot.
    pub(super) standing: Option<bool>,
}

/// The mode a step reports for the decision `mode`, once the DWA has run: stepping aside
/// is `evade` on the way and `wait` at the spot; tracking off the path (or a little off it
/// near an obstacle) is `avoid`; else the mode chosen.
pub(super) fn reported_mode(mode: Mode, after: &AfterDwa, b: &BehaviourParams) -> Mode {
    match after.standing {
        Some(true) => Mode::Wait,
        Some(false) => Mode::Evade,
        None if mode == Mode::Track
            && (after.off_path_m > b.off_path_avoid_m
                || (after.near && after.off_path_m > b.off_path_near_avoid_m)) =>
        {
            Mode::Avoid
        }
        None => mode,
    }
}

impl Navigator {
    /// The safety-distance behaviours: judges each nearby moving track, arbitrates the
    /// verdicts into a decision (a mode, a speed cap, a weight on the path terms and, when
    /// evading, a local goal beside the obstacle) and remembers what it chose.
    pub(super) fn decide(&mut self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Decision {
        let b = self.config.behaviours;
        let seen = Perception::new(pose, speed_mps, &self.config.robot);
        let prior = self.behaviour.chosen;
        let verdicts = self.judge_tracks(&seen, points);
        let waited_too_long = prior.waited_longer_than(b.max_wait_s, self.time_s);
        self.update_way_back(verdicts.pass.is_some(), prior.evading(), pose.position(), points);
        // A leader that turns back and walks at the robot trailing it comes within d sooner
        // than the DWA's arcs can pass it (they cannot turn first and then go): step aside
        // to a spot checked to keep d and stand there while it passes, when there is one.
        // The same when the DWA's best way past an oncoming obstacle was to back away from
        // it: reversing at the lowest speed from a walker that comes faster loses d.
        let step_aside = match verdicts.pass {
            Some(pass) if pass.turned_back || prior.reversed() || prior.step_aside().is_some() => {
                self.step_aside_target(pose, speed_mps, pass.side, points)
            }
            _ => None,
        };
        let held = self.behaviour.held(b.min_dwell_s, self.time_s);
        let decision = arbitrate(&verdicts, waited_too_long, held, step_aside, &b);
        self.behaviour.chosen = prior.chosen(decision.mode, step_aside, self.time_s);
        decision
    }

    /// Judges every track and remembers each one's class (and whether it is trailed).
    fn judge_tracks(&mut self, seen: &Perception, points: &PointIndex) -> Verdicts {
        let mut verdicts = Verdicts::default();
        let mut back_off: Option<Option<Real>> = None;
        let ids: Vec<String> = self.tracks.keys().cloned().collect();
        for id in ids {
            let t = self.tracks[&id].clone();
            let judged = self.judge(&t, seen, points, &mut back_off);
            let class = judged.and_then(|j| match j.verdict {
                Verdict::Ignore => None,
                Verdict::Follow => Some(TrackClass::Follow),
                Verdict::Wait { .. } => Some(TrackClass::Wait),
                Verdict::Avoid { .. } => Some(TrackClass::Avoid),
                Verdict::Evade => j.pass.map(|(_, side)| TrackClass::Evade { side }),
            });
            let trail = matches!(judged.map(|j| j.verdict), Some(Verdict::Avoid { trail: true }));
            if let Some(state) = self.tracks.get_mut(&id) {
                state.trailed = class == Some(TrackClass::Follow)
                    || (class == Some(TrackClass::Avoid) && trail)
                    || (state.trailed && class.is_some());
                state.class = class;
            }
            if let Some(judged) = judged {
                let cap = || {
                    let along = t.velocity.dot(&self.path.tangent_at(self.robot_s)).max(0.0);
                    follow_speed_cap(
                        along,
                        judged.gap_m,
                        t.velocity.norm(),
                        &self.config.behaviours,
                        &self.config.robot,
                    )
                };
                verdicts.add(&judged, t.trailed, cap);
            }
        }
        verdicts
    }

    /// Once a pass is over, the robot returns to the path along a reference that comes
    /// back from where it is on a long cosine ramp, where all of that is free, rather than
    /// straight for the look-ahead point; the way back ends where the ramp does, or at the
    /// next pass.
    fn update_way_back(&mut self, evading: bool, was_evading: bool, here: Point2, points: &PointIndex) {
        if evading {
            self.behaviour.way_back = None;
        } else if was_evading {
            let (s, _) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
            let t = self.path.tangent_at(s);
            let offset = (here - self.path.point_at(s)).dot(&Vector2::new(-t.y, t.x));
            self.behaviour.way_back = self.free_return(offset, s, points);
        } else if self.behaviour.way_back.is_some_and(|r| self.robot_s > r.end_s()) {
            self.behaviour.way_back = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pass(gap_m: Real) -> Pass {
        Pass { gap_m, target: Point2::new(2.0, 0.5), side: 1.0, turned_back: false }
    }

    fn decide(verdicts: Verdicts, waited_too_long: bool, held: Option<Mode>) -> Decision {
        arbitrate(&verdicts, waited_too_long, held, None, &BehaviourParams::default())
    }

    #[test]
    fn the_priority_table() {
        let all =
            Verdicts { wait: true, avoid: true, follow: true, pass: Some(pass(1.0)), ..Verdicts::default() };
        let cases = [
            ("an evaded walker beats every other verdict", all, false, None, Mode::Evade),
            (
                "avoiding beats waiting and following",
                Verdicts { pass: None, ..all },
                false,
                None,
                Mode::Avoid,
            ),
            (
                "waiting beats following",
                Verdicts { wait: true, follow: true, ..Verdicts::default() },
                false,
                None,
                Mode::Wait,
            ),
            (
                "a wait that lasted too long gives way to the DWA",
                Verdicts { wait: true, ..Verdicts::default() },
                true,
                None,
                Mode::Avoid,
            ),
            ("following", Verdicts { follow: true, ..Verdicts::default() }, false, None, Mode::Follow),
            ("a wait is held for the dwell", Verdicts::default(), false, Some(Mode::Wait), Mode::Wait),
            ("so is following", Verdicts::default(), false, Some(Mode::Follow), Mode::Follow),
            ("nothing is tracking", Verdicts::default(), false, None, Mode::Track),
        ];
        for (situation, verdicts, waited_too_long, held, expected) in cases {
            assert_eq!(decide(verdicts, waited_too_long, held).mode, expected, "{situation}");
        }
    }

    #[test]
    fn waiting_for_one_walker_never_stops_the_robot_in_the_way_of_one_passing_behind_it() {
        // Braking for a walker ahead, the robot would stand in the way of a fast one
        // crossing behind it that passes only while the robot goes on: the DWA decides.
        let verdicts = Verdicts { wait: true, going_on: true, ..Verdicts::default() };
        let decision = decide(verdicts, false, None);
        assert_eq!(decision.mode, Mode::Avoid);
        assert_eq!(decision.speed_cap_mps, None, "not held still");
    }

    #[test]
    fn each_behaviour_sets_its_cap_weight_and_goal() {
        let b = BehaviourParams::default();
        let evade = decide(
            Verdicts { pass: Some(pass(1.0)), speed_cap_mps: Some(0.4), ..Verdicts::default() },
            false,
            None,
        );
        assert_eq!(evade.local_goal, Some(Point2::new(2.0, 0.5)));
        assert_eq!((evade.path_weight_scale, evade.speed_cap_mps), (b.evade_path_weight_scale, Some(0.4)));
        let wait = decide(
            Verdicts { wait: true, back_off: true, speed_cap_mps: Some(0.4), ..Verdicts::default() },
            false,
            None,
        );
        assert_eq!((wait.speed_cap_mps, wait.back_off, wait.local_goal), (Some(0.0), true, None));
        let follow =
            decide(Verdicts { follow: true, speed_cap_mps: Some(0.4), ..Verdicts::default() }, false, None);
        assert_eq!((follow.path_weight_scale, follow.speed_cap_mps), (b.follow_path_weight_scale, Some(0.4)));
        let avoid = decide(Verdicts { avoid: true, ..Verdicts::default() }, false, None);
        assert_eq!(avoid.path_weight_scale, b.avoid_path_weight_scale);
        let held = decide(Verdicts::default(), false, Some(Mode::Follow));
        assert_eq!(held.path_weight_scale, 1.0, "a held follow drives at tracking's weight");
        let held = decide(Verdicts::default(), false, Some(Mode::Wait));
        assert_eq!(held.speed_cap_mps, Some(0.0), "a held wait stands");
    }

    #[test]
    fn verdicts_add_up_to_the_nearest_pass_and_the_smallest_cap() {
        let judged = |gap_m: Real, verdict: Verdict| Judged {
            gap_m,
            verdict,
            going_on: false,
            pass: Some((Point2::new(gap_m, 0.0), -1.0)),
        };
        let mut verdicts = Verdicts::default();
        verdicts.add(&judged(2.0, Verdict::Evade), false, || unreachable!("no cap for a pass"));
        verdicts.add(&judged(1.0, Verdict::Evade), true, || unreachable!("no cap for a pass"));
        verdicts.add(&judged(3.0, Verdict::Evade), false, || unreachable!("no cap for a pass"));
        verdicts.add(&judged(1.0, Verdict::Follow), false, || 0.6);
        verdicts.add(&judged(1.0, Verdict::Avoid { trail: true }), false, || 0.3);
        verdicts
            .add(&judged(1.0, Verdict::Avoid { trail: false }), false, || unreachable!("untrailed: no cap"));
        verdicts.add(&Judged { going_on: true, ..judged(1.0, Verdict::Ignore) }, false, || unreachable!());
        let nearest = verdicts.pass.unwrap();
        assert_eq!((nearest.gap_m, nearest.turned_back, nearest.side), (1.0, true, -1.0));
        assert_eq!(verdicts.speed_cap_mps, Some(0.3));
        assert!(verdicts.follow && verdicts.avoid && verdicts.going_on && !verdicts.wait);
    }

    #[test]
    fn the_reported_mode_comes_from_the_decision_and_what_the_dwa_found() {
        let b = BehaviourParams::default();
        let after =
            |off_path_m: Real, near: bool, standing: Option<bool>| AfterDwa { off_path_m, near, standing };
        let cases = [
            ("stepping aside, on the way", Mode::Evade, after(0.0, false, Some(false)), Mode::Evade),
            ("stepping aside, at the spot", Mode::Evade, after(0.0, false, Some(true)), Mode::Wait),
            ("tracking far off the path", Mode::Track, after(0.4, false, None), Mode::Avoid),
            (
                "tracking a little off the path near an obstacle",
                Mode::Track,
                after(0.2, true, None),
                Mode::Avoid,
            ),
            ("tracking a little off the path in the open", Mode::Track, after(0.2, false, None), Mode::Track),
            ("tracking on the path near an obstacle", Mode::Track, after(0.05, true, None), Mode::Track),
            ("following off the path is following", Mode::Follow, after(0.5, true, None), Mode::Follow),
            ("waiting", Mode::Wait, after(0.0, true, None), Mode::Wait),
        ];
        for (situation, mode, after, expected) in cases {
            assert_eq!(reported_mode(mode, &after, &b), expected, "{situation}");
        }
    }
}

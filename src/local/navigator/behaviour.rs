//! The safety-distance behaviours of section 3.5.1 as a pipeline: perceive the robot
//! ([`Perception`]), judge each track ([`Navigator::judge`], `classify.rs`), sum the
//! verdicts up ([`Verdicts`]), arbitrate them by one priority table ([`arbitrate`]) and,
//! after the DWA, settle the behaviour reported ([`reported`]).

use super::Navigator;
use super::classify::{Judged, Perception, Verdict, follow_speed_cap};
use super::cooperate::cooperate;
use super::params::BehaviourParams;
use super::state::Choice;
use super::tracks::TrackClass;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::dwa::PointIndex;
use crate::local::{Behaviour, Mode, Side};

/// What the behaviours decide for one step.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Decision {
    /// The behaviour chosen, with whom (its mode is refined by [`reported`]).
    pub(super) choice: Choice,
    /// The DWA's speed cap, m/s.
    pub(super) speed_cap_mps: Option<Real>,
    /// The weight on the DWA's path terms (1 is tracking's).
    pub(super) path_weight_scale: Real,
    /// A local goal that replaces the look-ahead point (passing an oncoming obstacle).
    pub(super) local_goal: Option<Point2>,
    /// Back off straight at the lowest (negative) speed: waiting that needs room first, or
    /// giving way to a robot with no spot to step aside to.
    pub(super) back_off: bool,
}

impl Decision {
    /// Tracking: no cap, the path terms at their weight (the classic controller's every step).
    pub(super) fn track() -> Self {
        Self {
            choice: Choice::Tracking,
            speed_cap_mps: None,
            path_weight_scale: 1.0,
            local_goal: None,
            back_off: false,
        }
    }

    /// The mode chosen (before [`reported`]).
    pub(super) fn mode(&self) -> Mode {
        self.choice.mode()
    }

    /// Step aside to this point beside the path and stand there
    /// ([`Navigator::step_aside_target`]).
    pub(super) fn step_aside(&self) -> Option<Point2> {
        self.choice.step_aside()
    }
}

/// The nearest track evaded this step.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Pass {
    /// The track's id.
    pub(super) track: String,
    /// Its surface gap, metres.
    pub(super) gap_m: Real,
    /// The point beside it to pass by.
    pub(super) target: Point2,
    /// The side passed on (left +1, right -1).
    pub(super) side: Real,
    /// Whether it is a leader the robot trailed that has turned back towards it.
    pub(super) turned_back: bool,
    /// Whether it is a robot of the fleet with the right of way over this one: this one
    /// gives way (steps aside, or backs off straight until it can).
    pub(super) gives_way: bool,
}

/// The nearest track of one verdict.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Nearest {
    /// The track's id.
    pub(super) track: String,
    /// Its surface gap, metres.
    pub(super) gap_m: Real,
}

impl Nearest {
    /// Keeps the nearer of `slot` and the track `track` at `gap_m` (the smaller id on a tie).
    fn keep(slot: &mut Option<Self>, track: &str, gap_m: Real) {
        if slot.as_ref().is_none_or(|n| (gap_m, track) < (n.gap_m, n.track.as_str())) {
            *slot = Some(Self { track: track.to_string(), gap_m });
        }
    }
}

/// The verdicts of one step's tracks, summed up for [`arbitrate`].
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Verdicts {
    /// The nearest track waited for.
    pub(super) wait: Option<Nearest>,
    /// Waiting needs a straight back-off first.
    pub(super) back_off: bool,
    /// Some track is left to the DWA.
    pub(super) avoid: bool,
    /// The nearest track followed.
    pub(super) follow: Option<Nearest>,
    /// Some track passes behind the robot only as long as it goes on.
    pub(super) going_on: bool,
    /// The smallest speed cap of the tracks followed or trailed, m/s.
    pub(super) speed_cap_mps: Option<Real>,
    /// The nearest track evaded.
    pub(super) pass: Option<Pass>,
}

impl Verdicts {
    /// Adds the verdict of track `track` (`turned_back`: it was trailed; `gives_way`: it is a
    /// peer with the right of way; `cap`: its follow speed cap).
    pub(super) fn add(
        &mut self,
        track: &str,
        judged: &Judged,
        (turned_back, gives_way): (bool, bool),
        cap: impl FnOnce() -> Real,
    ) {
        self.going_on |= judged.going_on;
        let capped = match judged.verdict {
            Verdict::Wait { back_off } => {
                Nearest::keep(&mut self.wait, track, judged.gap_m);
                self.back_off |= back_off;
                false
            }
            Verdict::Avoid { trail } => {
                self.avoid = true;
                trail
            }
            Verdict::Follow => {
                Nearest::keep(&mut self.follow, track, judged.gap_m);
                true
            }
            Verdict::Evade => {
                if let Some((target, side)) = judged.pass
                    && self.pass.as_ref().is_none_or(|p| judged.gap_m < p.gap_m)
                {
                    let track = track.to_string();
                    self.pass =
                        Some(Pass { track, gap_m: judged.gap_m, target, side, turned_back, gives_way });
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

/// What [`arbitrate`] weighs beside the verdicts.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Context {
    /// What the last step chose.
    pub(super) prior: Choice,
    /// Whether the wait under way has lasted longer than the limit.
    pub(super) waited_too_long: bool,
    /// A `wait` or `follow` reported less than the dwell ago.
    pub(super) held: Option<Mode>,
    /// Where to step aside to, when passing needs it.
    pub(super) step_aside: Option<Point2>,
    /// Whether the robot gives way to a close robot with the right of way (it steps aside,
    /// or backs off when it has nowhere to).
    pub(super) giving_way: bool,
    /// The controller's time, seconds.
    pub(super) now_s: Real,
}

/// The priority table: evade the nearest oncoming track; else avoid (a track left to the
/// DWA, or a wait that has lasted too long, or one that would stop the robot in the way
/// of a track passing behind it only while it goes on); else wait; else follow; else hold
/// a `wait` or `follow` reported less than the dwell ago (`held`); else track. A wait
/// keeps its start, and a held behaviour the track it was for.
pub(super) fn arbitrate(verdicts: &Verdicts, cx: &Context, b: &BehaviourParams) -> Decision {
    let mut decision = Decision { speed_cap_mps: verdicts.speed_cap_mps, ..Decision::track() };
    let since_s = cx.prior.waiting_since_s().unwrap_or(cx.now_s);
    if let Some(pass) = &verdicts.pass {
        // Giving way with no spot to step aside to: back off straight until there is one.
        let backing = cx.giving_way && cx.step_aside.is_none();
        decision.choice = Choice::Evading {
            track: pass.track.clone(),
            side: pass.side,
            reversed: false,
            step_aside: cx.step_aside,
            backing,
        };
        decision.path_weight_scale = b.evade_path_weight_scale;
        decision.local_goal = Some(pass.target);
        decision.back_off = backing;
    } else if verdicts.avoid || (verdicts.wait.is_some() && (cx.waited_too_long || verdicts.going_on)) {
        // Waiting for one track must not stop the robot in the way of another that passes
        // behind it only while it goes on (braking for a walker ahead, it would stand in
        // the way of a fast one crossing behind it): the DWA, keeping d, decides.
        decision.choice = Choice::Avoiding;
        decision.path_weight_scale = b.avoid_path_weight_scale;
    } else if let Some(nearest) = &verdicts.wait {
        decision.choice = Choice::Waiting { track: Some(nearest.track.clone()), since_s };
        decision.speed_cap_mps = Some(0.0);
        decision.back_off = verdicts.back_off;
    } else if let Some(nearest) = &verdicts.follow {
        decision.choice = Choice::Following { leader: Some(nearest.track.clone()) };
        decision.path_weight_scale = b.follow_path_weight_scale;
    } else if cx.held == Some(Mode::Wait) {
        // Hold a behaviour a little before going back to tracking.
        let track = match &cx.prior {
            Choice::Waiting { track, .. } => track.clone(),
            _ => None,
        };
        decision.choice = Choice::Waiting { track, since_s };
        decision.speed_cap_mps = Some(0.0);
    } else if cx.held == Some(Mode::Follow) {
        let leader = match &cx.prior {
            Choice::Following { leader } => leader.clone(),
            _ => None,
        };
        decision.choice = Choice::Following { leader };
    }
    decision
}

/// What the DWA's step tells [`reported`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct AfterDwa {
    /// The robot's distance from its path, metres.
    pub(super) off_path_m: Real,
    /// Whether the chosen trajectory comes near an obstacle
    /// ([`BehaviourParams::near_clearance_fraction`]).
    pub(super) near: bool,
    /// When stepping aside: whether the robot stands at the spot.
    pub(super) standing: bool,
    /// Whether the reference is on its way back to the path after a pass.
    pub(super) returning: bool,
}

/// The behaviour a step reports for the choice `choice`, once the DWA has run: stepping
/// aside (`evade` on the way, `wait` at the spot) when the pass steps aside; tracking off
/// the path (or a little off it near an obstacle) is avoiding; tracking on the way back
/// after a pass is returning; else the choice, with whom.
pub(super) fn reported(choice: &Choice, after: &AfterDwa, b: &BehaviourParams) -> Behaviour {
    match choice {
        Choice::Evading { track, step_aside: Some(to), .. } => {
            Behaviour::SteppingAside { track: track.clone(), to: *to, standing: after.standing }
        }
        Choice::Evading { track, side, .. } => {
            Behaviour::Evading { track: track.clone(), side: Side::of(*side) }
        }
        Choice::Waiting { track, since_s } => Behaviour::Waiting { track: track.clone(), since_s: *since_s },
        Choice::Following { leader } => Behaviour::Following { leader: leader.clone() },
        Choice::Avoiding => Behaviour::Avoiding,
        Choice::Tracking
            if after.off_path_m > b.off_path_avoid_m
                || (after.near && after.off_path_m > b.off_path_near_avoid_m) =>
        {
            Behaviour::Avoiding
        }
        Choice::Tracking if after.returning => Behaviour::Returning,
        Choice::Tracking => Behaviour::Tracking,
    }
}

impl Navigator {
    /// The safety-distance behaviours: judges each nearby moving track, arbitrates the
    /// verdicts into a decision (a mode, a speed cap, a weight on the path terms and, when
    /// evading, a local goal beside the obstacle) and remembers what it chose.
    pub(super) fn decide(&mut self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Decision {
        let b = self.config.behaviours;
        let seen = Perception::new(pose, speed_mps, &self.config.robot);
        let prior = self.behaviour.chosen.clone();
        let verdicts = self.judge_tracks(&seen, points);
        let waited_too_long = prior.waited_longer_than(b.max_wait_s, self.time_s);
        self.update_way_back(verdicts.pass.is_some(), prior.evading(), pose.position(), points);
        // A leader that turns back and walks at the robot trailing it comes within d sooner
        // than the DWA's arcs can pass it (they cannot turn first and then go): step aside
        // to a spot checked to keep d and stand there while it passes, when there is one.
        // The same when the DWA's best way past an oncoming obstacle was to back away from
        // it: reversing at the lowest speed from a walker that comes faster loses d.
        // Giving way to a robot with the right of way once the two stand face to face at d
        // (the DWA's arcs cannot pass it from there): step aside, or back off until there is
        // a spot to.
        let giving_way = verdicts.pass.as_ref().is_some_and(|p| {
            p.gives_way
                && p.gap_m < b.safety_distance_m + b.release_margin_m
                && speed_mps < b.min_track_speed_mps
        });
        let step_aside = match &verdicts.pass {
            Some(pass)
                if pass.turned_back || giving_way || prior.reversed() || prior.step_aside().is_some() =>
            {
                self.step_aside_target(pose, speed_mps, pass.side, points)
            }
            _ => None,
        };
        let held = self.behaviour.held(b.min_dwell_s, self.time_s);
        let cx = Context { prior, waited_too_long, held, step_aside, giving_way, now_s: self.time_s };
        let decision = arbitrate(&verdicts, &cx, &b);
        self.behaviour.chosen = decision.choice.clone();
        decision
    }

    /// Judges every track and remembers each one's class (and whether it is trailed).
    fn judge_tracks(&mut self, seen: &Perception, points: &PointIndex) -> Verdicts {
        let mut verdicts = Verdicts::default();
        let mut back_off: Option<Option<Real>> = None;
        let ids: Vec<String> = self.tracks.keys().cloned().collect();
        for id in ids {
            let t = self.tracks[&id].clone();
            let judged = self
                .judge(&t, seen, points, &mut back_off)
                .map(|j| cooperate(&t, seen, j, &self.config.behaviours));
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
                let gives_way = t.peer.is_some_and(|p| !p.right_of_way);
                verdicts.add(&id, &judged, (t.trailed, gives_way), cap);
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
        Pass {
            track: "w".into(),
            gap_m,
            target: Point2::new(2.0, 0.5),
            side: 1.0,
            turned_back: false,
            gives_way: false,
        }
    }

    fn near(track: &str) -> Option<Nearest> {
        Some(Nearest { track: track.into(), gap_m: 1.0 })
    }

    fn cx(prior: Choice, waited_too_long: bool, held: Option<Mode>) -> Context {
        Context { prior, waited_too_long, held, step_aside: None, giving_way: false, now_s: 5.0 }
    }

    fn decide(verdicts: Verdicts, waited_too_long: bool, held: Option<Mode>) -> Decision {
        arbitrate(&verdicts, &cx(Choice::Tracking, waited_too_long, held), &BehaviourParams::default())
    }

    #[test]
    fn the_priority_table() {
        let all = Verdicts {
            wait: near("a"),
            avoid: true,
            follow: near("b"),
            pass: Some(pass(1.0)),
            ..Verdicts::default()
        };
        let cases = [
            ("an evaded walker beats every other verdict", all.clone(), false, None, Mode::Evade),
            (
                "avoiding beats waiting and following",
                Verdicts { pass: None, ..all },
                false,
                None,
                Mode::Avoid,
            ),
            (
                "waiting beats following",
                Verdicts { wait: near("a"), follow: near("b"), ..Verdicts::default() },
                false,
                None,
                Mode::Wait,
            ),
            (
                "a wait that lasted too long gives way to the DWA",
                Verdicts { wait: near("a"), ..Verdicts::default() },
                true,
                None,
                Mode::Avoid,
            ),
            ("following", Verdicts { follow: near("b"), ..Verdicts::default() }, false, None, Mode::Follow),
            ("a wait is held for the dwell", Verdicts::default(), false, Some(Mode::Wait), Mode::Wait),
            ("so is following", Verdicts::default(), false, Some(Mode::Follow), Mode::Follow),
            ("nothing is tracking", Verdicts::default(), false, None, Mode::Track),
        ];
        for (situation, verdicts, waited_too_long, held, expected) in cases {
            assert_eq!(decide(verdicts, waited_too_long, held).mode(), expected, "{situation}");
        }
    }

    #[test]
    fn each_choice_names_whom_and_a_wait_keeps_its_start() {
        let b = BehaviourParams::default();
        let waiting = Choice::Waiting { track: Some("a".into()), since_s: 1.0 };
        let wait_for = |track: &str, prior: Choice| {
            let verdicts = Verdicts { wait: near(track), ..Verdicts::default() };
            arbitrate(&verdicts, &cx(prior, false, None), &b).choice
        };
        assert_eq!(
            wait_for("a", Choice::Tracking),
            Choice::Waiting { track: Some("a".into()), since_s: 5.0 }
        );
        assert_eq!(
            wait_for("c", waiting.clone()),
            Choice::Waiting { track: Some("c".into()), since_s: 1.0 },
            "a wait for another track goes on from when the robot stopped"
        );
        let held = arbitrate(&Verdicts::default(), &cx(waiting, false, Some(Mode::Wait)), &b);
        assert_eq!(held.choice, Choice::Waiting { track: Some("a".into()), since_s: 1.0 });
        let leader = Choice::Following { leader: Some("b".into()) };
        let held = arbitrate(&Verdicts::default(), &cx(leader.clone(), false, Some(Mode::Follow)), &b);
        assert_eq!(held.choice, leader, "a held follow keeps its leader");
        let held = arbitrate(&Verdicts::default(), &cx(Choice::Avoiding, false, Some(Mode::Follow)), &b);
        assert_eq!(held.choice, Choice::Following { leader: None });
        let step_aside = Some(Point2::new(1.0, 2.0));
        let prior = Choice::Evading {
            track: "w".into(),
            side: 1.0,
            reversed: true,
            step_aside: None,
            backing: false,
        };
        let evading = arbitrate(
            &Verdicts { pass: Some(Pass { side: -1.0, ..pass(1.0) }), ..Verdicts::default() },
            &Context { step_aside, ..cx(prior, false, None) },
            &b,
        );
        assert_eq!(
            evading.choice,
            Choice::Evading { track: "w".into(), side: -1.0, reversed: false, step_aside, backing: false },
            "a new pass starts unreversed, on its side, with its step aside"
        );
        assert_eq!(evading.step_aside(), step_aside);
    }

    #[test]
    fn waiting_for_one_walker_never_stops_the_robot_in_the_way_of_one_passing_behind_it() {
        // Braking for a walker ahead, the robot would stand in the way of a fast one
        // crossing behind it that passes only while the robot goes on: the DWA decides.
        let verdicts = Verdicts { wait: near("a"), going_on: true, ..Verdicts::default() };
        let decision = decide(verdicts, false, None);
        assert_eq!(decision.mode(), Mode::Avoid);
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
            Verdicts { wait: near("a"), back_off: true, speed_cap_mps: Some(0.4), ..Verdicts::default() },
            false,
            None,
        );
        assert_eq!((wait.speed_cap_mps, wait.back_off, wait.local_goal), (Some(0.0), true, None));
        let follow = decide(
            Verdicts { follow: near("b"), speed_cap_mps: Some(0.4), ..Verdicts::default() },
            false,
            None,
        );
        assert_eq!((follow.path_weight_scale, follow.speed_cap_mps), (b.follow_path_weight_scale, Some(0.4)));
        let avoid = decide(Verdicts { avoid: true, ..Verdicts::default() }, false, None);
        assert_eq!(avoid.path_weight_scale, b.avoid_path_weight_scale);
        let held = decide(Verdicts::default(), false, Some(Mode::Follow));
        assert_eq!(held.path_weight_scale, 1.0, "a held follow drives at tracking's weight");
        let held = decide(Verdicts::default(), false, Some(Mode::Wait));
        assert_eq!(held.speed_cap_mps, Some(0.0), "a held wait stands");
    }

    #[test]
    fn verdicts_add_up_to_the_nearest_pass_wait_and_leader_and_the_smallest_cap() {
        let judged = |gap_m: Real, verdict: Verdict| Judged {
            gap_m,
            verdict,
            going_on: false,
            pass: Some((Point2::new(gap_m, 0.0), -1.0)),
        };
        let mut verdicts = Verdicts::default();
        verdicts
            .add("e2", &judged(2.0, Verdict::Evade), (false, false), || unreachable!("no cap for a pass"));
        verdicts.add("e1", &judged(1.0, Verdict::Evade), (true, false), || unreachable!("no cap for a pass"));
        verdicts
            .add("e3", &judged(3.0, Verdict::Evade), (false, false), || unreachable!("no cap for a pass"));
        verdicts.add("f2", &judged(2.0, Verdict::Follow), (false, false), || 0.6);
        verdicts.add("f1", &judged(1.5, Verdict::Follow), (false, false), || 0.7);
        verdicts.add(
            "w2",
            &judged(0.8, Verdict::Wait { back_off: false }),
            (false, false),
            || unreachable!(),
        );
        verdicts.add("w1", &judged(0.8, Verdict::Wait { back_off: true }), (false, false), || unreachable!());
        verdicts.add("t", &judged(1.0, Verdict::Avoid { trail: true }), (false, false), || 0.3);
        verdicts.add("a", &judged(1.0, Verdict::Avoid { trail: false }), (false, false), || {
            unreachable!("untrailed")
        });
        verdicts.add(
            "i",
            &Judged { going_on: true, ..judged(1.0, Verdict::Ignore) },
            (false, false),
            || unreachable!(),
        );
        let nearest = verdicts.pass.clone().unwrap();
        assert_eq!(
            (nearest.track.as_str(), nearest.gap_m, nearest.turned_back, nearest.side),
            ("e1", 1.0, true, -1.0)
        );
        assert_eq!(verdicts.follow, Some(Nearest { track: "f1".into(), gap_m: 1.5 }));
        assert_eq!(
            verdicts.wait,
            Some(Nearest { track: "w1".into(), gap_m: 0.8 }),
            "a tie goes to the smaller id"
        );
        assert_eq!(verdicts.speed_cap_mps, Some(0.3));
        assert!(verdicts.avoid && verdicts.going_on && verdicts.back_off);
    }

    #[test]
    fn the_reported_behaviour_comes_from_the_choice_and_what_the_dwa_found() {
        let b = BehaviourParams::default();
        let after = |off_path_m: Real, near: bool, standing: bool, returning: bool| AfterDwa {
            off_path_m,
            near,
            standing,
            returning,
        };
        let to = Point2::new(1.0, 2.0);
        let aside = Choice::Evading {
            track: "w".into(),
            side: 1.0,
            reversed: false,
            step_aside: Some(to),
            backing: false,
        };
        let passing = Choice::Evading {
            track: "w".into(),
            side: -1.0,
            reversed: true,
            step_aside: None,
            backing: false,
        };
        let stepping = |standing| Behaviour::SteppingAside { track: "w".into(), to, standing };
        let cases = [
            ("stepping aside, on the way", aside.clone(), after(0.0, false, false, false), stepping(false)),
            ("stepping aside, at the spot", aside, after(0.0, false, true, false), stepping(true)),
            (
                "passing, on its side",
                passing,
                after(0.4, true, false, false),
                Behaviour::Evading { track: "w".into(), side: Side::Right },
            ),
            (
                "tracking far off the path",
                Choice::Tracking,
                after(0.4, false, false, false),
                Behaviour::Avoiding,
            ),
            (
                "tracking a little off the path near an obstacle",
                Choice::Tracking,
                after(0.2, true, false, false),
                Behaviour::Avoiding,
            ),
            (
                "tracking a little off the path in the open",
                Choice::Tracking,
                after(0.2, false, false, false),
                Behaviour::Tracking,
            ),
            (
                "tracking on the path near an obstacle",
                Choice::Tracking,
                after(0.05, true, false, false),
                Behaviour::Tracking,
            ),
            (
                "tracking on the way back",
                Choice::Tracking,
                after(0.05, false, false, true),
                Behaviour::Returning,
            ),
            (
                "following off the path is following",
                Choice::Following { leader: Some("b".into()) },
                after(0.5, true, false, false),
                Behaviour::Following { leader: Some("b".into()) },
            ),
            (
                "waiting",
                Choice::Waiting { track: None, since_s: 2.0 },
                after(0.0, true, false, false),
                Behaviour::Waiting { track: None, since_s: 2.0 },
            ),
        ];
        for (situation, choice, after, expected) in cases {
            assert_eq!(reported(&choice, &after, &b), expected, "{situation}");
        }
    }
}

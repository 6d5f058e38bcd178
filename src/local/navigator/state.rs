//! What the robot is doing, carried from one step to the next: the behaviour the last
//! arbitration chose, with whom ([`Choice`]), the phases that run across arbitrations (a
//! turn onto a new path, a recovery, the way back after a pass) and the behaviour last
//! reported ([`BehaviourState`]). Each step reports one [`Behaviour`].
//!
//! The machine, step by step (`step.rs` runs it):
//!
//! - `Failed` is final; within the arrival tolerance the robot turns to the goal heading
//!   and reports `arrived` once it stands.
//! - Otherwise arbitration ([`super::behaviour::arbitrate`]) picks one behaviour from the
//!   tracks' verdicts by one priority table: evading, avoiding, waiting, following, the
//!   last `wait`/`follow` held for the dwell, tracking.
//! - A robot without progress outside waiting and following starts a recovery (rotate,
//!   back off, replan) unless a moving obstacle is close; too many recoveries without
//!   progress is `failed`.
//! - A turn on the spot onto a new path runs while the chosen behaviour is tracking and
//!   nothing is close; it outlasts a recovery.
//! - After a pass the reference returns to the path on a ramp (the way back), whatever
//!   behaviour runs meanwhile.
//! - The behaviour reported is the choice's, refined once after the DWA (stepping aside,
//!   avoiding off the path, returning: [`super::behaviour::reported`]), or the recovery's
//!   phase, the turn, arriving, arrived or failed.

use super::path::Return;
use super::recovery::RecoveryPhase;
use crate::geom::{Point2, Real};
use crate::local::{Behaviour, Mode};

/// What the last arbitration chose, with whom, and what it carries to the next step.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) enum Choice {
    /// Following the path.
    #[default]
    Tracking,
    /// Behind a leader, at the follow gap.
    Following {
        /// The nearest track followed (`None` while a follow is held for its dwell).
        leader: Option<String>,
    },
    /// Plain DWA avoidance.
    Avoiding,
    /// Standing still for a track that clears, since `since_s`, seconds.
    Waiting {
        /// The nearest track waited for (`None` while a wait is held for its dwell).
        track: Option<String>,
        /// When the wait began, seconds.
        since_s: Real,
    },
    /// Passing an oncoming obstacle beside the path.
    Evading {
        /// The nearest track evaded.
        track: String,
        /// The side it is passed on (left +1, right -1).
        side: Real,
        /// Whether the DWA's command of that step reversed (then the next step steps aside).
        reversed: bool,
        /// Where the robot steps aside to, when it does.
        step_aside: Option<Point2>,
        /// Giving way to a robot with nowhere to step aside to: backing off straight.
        backing: bool,
    },
}

impl Choice {
    /// The mode a step of this choice reports before the DWA has run
    /// ([`super::behaviour::reported`] refines it).
    pub(super) fn mode(&self) -> Mode {
        match self {
            Self::Tracking => Mode::Track,
            Self::Following { .. } => Mode::Follow,
            Self::Avoiding => Mode::Avoid,
            Self::Waiting { .. } => Mode::Wait,
            Self::Evading { .. } => Mode::Evade,
        }
    }

    /// Whether the robot waited since before `now_s - max_s`.
    pub(super) fn waited_longer_than(&self, max_s: Real, now_s: Real) -> bool {
        matches!(self, Self::Waiting { since_s, .. } if now_s - since_s > max_s)
    }

    /// When the wait under way began, if one is.
    pub(super) fn waiting_since_s(&self) -> Option<Real> {
        match self {
            Self::Waiting { since_s, .. } => Some(*since_s),
            _ => None,
        }
    }

    /// Whether the robot was passing an oncoming obstacle.
    pub(super) fn evading(&self) -> bool {
        matches!(self, Self::Evading { .. })
    }

    /// Whether the last pass's DWA command reversed.
    pub(super) fn reversed(&self) -> bool {
        matches!(self, Self::Evading { reversed: true, .. })
    }

    /// Where the robot was stepping aside to.
    pub(super) fn step_aside(&self) -> Option<Point2> {
        match self {
            Self::Evading { step_aside, .. } => *step_aside,
            _ => None,
        }
    }
}

/// What the robot is doing: the chosen behaviour, the phases that run across
/// arbitrations, and the behaviour last reported.
#[derive(Clone, Debug, Default)]
pub(super) struct BehaviourState {
    /// What the last arbitration chose.
    pub(super) chosen: Choice,
    /// What the last step reported.
    pub(super) reported: Behaviour,
    /// Since when its mode has been reported, seconds.
    pub(super) mode_since_s: Real,
    /// Turning on the spot onto a new path, since when (seconds); it outlasts a recovery.
    pub(super) aligning_since_s: Option<Real>,
    /// Recovering, in which phase.
    pub(super) recovery: Option<RecoveryPhase>,
    /// Returning to the path after a pass, on this way back.
    pub(super) way_back: Option<Return>,
}

impl BehaviourState {
    /// The mode last reported.
    pub(super) fn mode(&self) -> Mode {
        self.reported.mode()
    }

    /// Reports `behaviour` at `now_s`.
    pub(super) fn report(&mut self, behaviour: Behaviour, now_s: Real) {
        if behaviour.mode() != self.mode() {
            self.mode_since_s = now_s;
        }
        self.reported = behaviour;
    }

    /// The last mode reported, when it is `wait` or `follow` and reported for less than
    /// `dwell_s` at `now_s`: arbitration holds it a little before going back to tracking.
    pub(super) fn held(&self, dwell_s: Real, now_s: Real) -> Option<Mode> {
        let mode = self.mode();
        (matches!(mode, Mode::Wait | Mode::Follow) && now_s - self.mode_since_s < dwell_s).then_some(mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_choice_tells_its_mode_its_wait_and_its_pass() {
        let waiting = Choice::Waiting { track: None, since_s: 1.0 };
        assert_eq!((waiting.mode(), waiting.waiting_since_s()), (Mode::Wait, Some(1.0)));
        assert!(waiting.waited_longer_than(1.5, 3.0));
        assert!(!waiting.waited_longer_than(2.5, 3.0));
        assert!(!Choice::Following { leader: None }.waited_longer_than(0.0, 99.0));
        let target = Point2::new(1.0, 2.0);
        let evading = Choice::Evading {
            track: "w".into(),
            side: 1.0,
            reversed: true,
            step_aside: Some(target),
            backing: false,
        };
        assert!(evading.evading() && evading.reversed());
        assert_eq!((evading.mode(), evading.step_aside()), (Mode::Evade, Some(target)));
        assert_eq!(Choice::Avoiding.step_aside(), None);
        assert_eq!(Choice::Tracking.waiting_since_s(), None);
    }

    #[test]
    fn wait_and_follow_are_held_for_the_dwell_from_when_they_were_first_reported() {
        let mut state = BehaviourState::default();
        let follow = |leader: &str| Behaviour::Following { leader: Some(leader.into()) };
        state.report(follow("a"), 1.0);
        state.report(follow("b"), 1.3);
        assert_eq!(state.held(0.5, 1.4), Some(Mode::Follow));
        assert_eq!(state.held(0.5, 1.6), None, "a new leader is the same mode");
        state.report(Behaviour::Avoiding, 2.0);
        assert_eq!(state.held(0.5, 2.1), None, "only wait and follow are held");
    }
}

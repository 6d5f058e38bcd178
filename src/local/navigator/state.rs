//! What the robot is doing, carried from one step to the next: the behaviour the last
//! arbitration chose ([`Behaviour`]), with the phases that run across arbitrations (a turn
//! onto a new path, a recovery, the way back after a pass) and the mode last reported
//! ([`BehaviourState`]).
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
//! - The mode reported is the chosen behaviour's, refined once after the DWA
//!   ([`super::behaviour::reported_mode`]), or the recovery's or the turn's.

use super::path::Return;
use super::recovery::RecoveryPhase;
use crate::geom::{Point2, Real};
use crate::local::Mode;

/// What the last arbitration chose, with what it carries to the next step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) enum Behaviour {
    /// Following the path.
    #[default]
    Tracking,
    /// Behind a leader, at the follow gap.
    Following,
    /// Plain DWA avoidance.
    Avoiding,
    /// Standing still for a track that clears, since `since_s`, seconds.
    Waiting {
        /// When the wait began, seconds.
        since_s: Real,
    },
    /// Passing an oncoming obstacle beside the path.
    Evading {
        /// Whether the DWA's command of that step reversed (then the next step steps aside).
        reversed: bool,
        /// Where the robot steps aside to, when it does.
        step_aside: Option<Point2>,
    },
}

impl Behaviour {
    /// The behaviour after a decision of mode `mode` (stepping aside to `step_aside`) at
    /// `now_s`: a wait keeps its start.
    pub(super) fn chosen(self, mode: Mode, step_aside: Option<Point2>, now_s: Real) -> Self {
        match mode {
            Mode::Wait => match self {
                Self::Waiting { since_s } => Self::Waiting { since_s },
                _ => Self::Waiting { since_s: now_s },
            },
            Mode::Evade => Self::Evading { reversed: false, step_aside },
            Mode::Follow => Self::Following,
            Mode::Avoid => Self::Avoiding,
            _ => Self::Tracking,
        }
    }

    /// Whether the robot waited since before `now_s - max_s`.
    pub(super) fn waited_longer_than(self, max_s: Real, now_s: Real) -> bool {
        matches!(self, Self::Waiting { since_s } if now_s - since_s > max_s)
    }

    /// Whether the robot was passing an oncoming obstacle.
    pub(super) fn evading(self) -> bool {
        matches!(self, Self::Evading { .. })
    }

    /// Whether the last pass's DWA command reversed.
    pub(super) fn reversed(self) -> bool {
        matches!(self, Self::Evading { reversed: true, .. })
    }

    /// Where the robot was stepping aside to.
    pub(super) fn step_aside(self) -> Option<Point2> {
        match self {
            Self::Evading { step_aside, .. } => step_aside,
            _ => None,
        }
    }
}

/// What the robot is doing: the chosen behaviour, the phases that run across
/// arbitrations, and the mode last reported.
#[derive(Clone, Debug, Default)]
pub(super) struct BehaviourState {
    /// What the last arbitration chose.
    pub(super) chosen: Behaviour,
    /// The mode the last step reported.
    pub(super) mode: Mode,
    /// Since when it has been reported, seconds.
    pub(super) mode_since_s: Real,
    /// Turning on the spot onto a new path, since when (seconds); it outlasts a recovery.
    pub(super) aligning_since_s: Option<Real>,
    /// Recovering, in which phase.
    pub(super) recovery: Option<RecoveryPhase>,
    /// Returning to the path after a pass, on this way back.
    pub(super) way_back: Option<Return>,
}

impl BehaviourState {
    /// Reports `mode` at `now_s`.
    pub(super) fn report(&mut self, mode: Mode, now_s: Real) {
        if mode != self.mode {
            self.mode = mode;
            self.mode_since_s = now_s;
        }
    }

    /// The last mode reported, when it is `wait` or `follow` and reported for less than
    /// `dwell_s` at `now_s`: arbitration holds it a little before going back to tracking.
    pub(super) fn held(&self, dwell_s: Real, now_s: Real) -> Option<Mode> {
        (matches!(self.mode, Mode::Wait | Mode::Follow) && now_s - self.mode_since_s < dwell_s)
            .then_some(self.mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_keeps_its_start_and_other_behaviours_end_it() {
        let waiting = Behaviour::Tracking.chosen(Mode::Wait, None, 1.0);
        assert_eq!(waiting, Behaviour::Waiting { since_s: 1.0 });
        assert_eq!(waiting.chosen(Mode::Wait, None, 3.0), Behaviour::Waiting { since_s: 1.0 });
        assert!(waiting.waited_longer_than(1.5, 3.0));
        assert!(!waiting.waited_longer_than(2.5, 3.0));
        assert_eq!(waiting.chosen(Mode::Follow, None, 3.0), Behaviour::Following);
        assert!(!Behaviour::Following.waited_longer_than(0.0, 99.0));
    }

    #[test]
    fn a_new_pass_starts_unreversed_and_carries_its_step_aside() {
        let target = Point2::new(1.0, 2.0);
        let evading =
            Behaviour::Evading { reversed: true, step_aside: None }.chosen(Mode::Evade, Some(target), 0.0);
        assert_eq!(evading, Behaviour::Evading { reversed: false, step_aside: Some(target) });
        assert!(evading.evading() && !evading.reversed());
        assert_eq!(evading.step_aside(), Some(target));
        assert_eq!(Behaviour::Avoiding.step_aside(), None);
        assert_eq!(Behaviour::Tracking.chosen(Mode::Track, Some(target), 0.0), Behaviour::Tracking);
    }

    #[test]
    fn wait_and_follow_are_held_for_the_dwell_from_when_they_were_first_reported() {
        let mut state = BehaviourState::default();
        state.report(Mode::Follow, 1.0);
        state.report(Mode::Follow, 1.3);
        assert_eq!(state.held(0.5, 1.4), Some(Mode::Follow));
        assert_eq!(state.held(0.5, 1.6), None);
        state.report(Mode::Avoid, 2.0);
        assert_eq!(state.held(0.5, 2.1), None, "only wait and follow are held");
    }
}

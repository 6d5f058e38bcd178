//! Recovery from being stuck: rotate towards the local goal, back off straight, then
//! replan (the replan is the step's, `step.rs`). [`RecoveryPhase::advance`] is the phase
//! machine, a pure function of the time, the heading error and whether there is room
//! behind.

use super::Navigator;
use super::commands::{bearing_error, turn_on_the_spot};
use super::params::RecoveryParams;
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::dwa::{DynamicWindow, PointIndex};
use crate::local::{Observation, VelocityCommand};

/// A recovery's phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RecoveryPhase {
    /// Rotating on the spot towards the local goal until `until_s` (seconds) at most.
    Rotate {
        /// When the rotation gives up, seconds.
        until_s: Real,
    },
    /// Backing off straight at the lowest speed until `until_s`, seconds.
    BackOff {
        /// When the back-off ends, seconds.
        until_s: Real,
    },
}

/// What a recovery phase has the robot do this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RecoveryAct {
    /// Turn on the spot towards the local goal.
    Turn,
    /// Reverse straight at the lowest speed.
    Reverse,
}

impl RecoveryPhase {
    /// The phase at `now_s` and what it does, with the heading error to the local goal
    /// `err_rad` and `can_back` whether the robot can back off (asked only when a rotation
    /// ends); `None` when the recovery is over. A rotation ends once aligned or timed out,
    /// into a back-off when there is room behind, else the recovery is over; a back-off
    /// ends at its time.
    pub(super) fn advance(
        self,
        now_s: Real,
        err_rad: Real,
        can_back: impl FnOnce() -> bool,
        r: &RecoveryParams,
    ) -> Option<(Self, RecoveryAct)> {
        match self {
            Self::Rotate { until_s } if err_rad.abs() < r.rotate_aligned_rad || now_s >= until_s => {
                can_back().then_some((Self::BackOff { until_s: now_s + r.back_off_s }, RecoveryAct::Reverse))
            }
            Self::Rotate { .. } => Some((self, RecoveryAct::Turn)),
            Self::BackOff { until_s } if now_s >= until_s => None,
            Self::BackOff { .. } => Some((self, RecoveryAct::Reverse)),
        }
    }
}

impl Navigator {
    /// The command of the recovery phase under way, and the phase; `None` when recovery is over.
    pub(super) fn recover(
        &mut self,
        observation: &Observation,
        window: &DynamicWindow,
        local_goal: Point2,
        points: &PointIndex,
    ) -> Option<(VelocityCommand, RecoveryPhase)> {
        let pose = observation.pose;
        let r = self.config.recovery;
        let robot = self.config.robot;
        let phase = self.behaviour.recovery?;
        let err = bearing_error(pose, local_goal);
        let can_back = || self.room_behind(pose, points);
        let next = phase.advance(self.time_s, err, can_back, &r);
        self.behaviour.recovery = next.map(|(phase, _)| phase);
        next.map(|(phase, act)| match act {
            RecoveryAct::Turn => (turn_on_the_spot(err, window, &robot), phase),
            RecoveryAct::Reverse => (reverse_straight(window, &robot), phase),
        })
    }
}

impl Navigator {
    /// Whether the robot at `pose` can back off straight: it can reverse, and the point
    /// [`RecoveryParams::back_off_room_m`] behind it keeps the body clear of the map and the
    /// sensed points.
    pub(super) fn room_behind(&self, pose: Pose, points: &PointIndex) -> bool {
        let robot = self.config.robot;
        robot.min_speed_mps < 0.0 && {
            let back =
                Vector2::new(pose.theta.cos(), pose.theta.sin()) * self.config.recovery.back_off_room_m;
            let behind = pose.position() - back;
            let clear = points
                .distance_m(behind)
                .min(self.map.clearance(self.config.unknown_is_free).clearance_at(behind));
            clear > robot.radius_m + self.config.dwa.static_margin_m
        }
    }
}

/// Straight back at the lowest (negative) speed, within the window.
pub(super) fn reverse_straight(window: &DynamicWindow, robot: &crate::local::RobotLimits) -> VelocityCommand {
    VelocityCommand {
        v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
        w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn advance(
        phase: RecoveryPhase,
        now_s: Real,
        err_rad: Real,
        room_behind: bool,
    ) -> Option<(RecoveryPhase, RecoveryAct)> {
        phase.advance(now_s, err_rad, || room_behind, &RecoveryParams::default())
    }

    #[test]
    fn the_phases_go_rotate_back_off_over() {
        let rotate = RecoveryPhase::Rotate { until_s: 3.0 };
        // Cases: (phase, now, heading error, room behind) -> what follows.
        let cases = [
            (rotate, 1.0, 1.0, true, Some((rotate, RecoveryAct::Turn))),
            (rotate, 1.0, 0.1, true, Some((RecoveryPhase::BackOff { until_s: 2.0 }, RecoveryAct::Reverse))),
            (rotate, 3.0, 1.0, true, Some((RecoveryPhase::BackOff { until_s: 4.0 }, RecoveryAct::Reverse))),
            (rotate, 1.0, 0.1, false, None),
            (
                RecoveryPhase::BackOff { until_s: 4.0 },
                3.5,
                1.0,
                true,
                Some((RecoveryPhase::BackOff { until_s: 4.0 }, RecoveryAct::Reverse)),
            ),
            (RecoveryPhase::BackOff { until_s: 4.0 }, 4.0, 0.0, true, None),
        ];
        for (phase, now, err, room, expected) in cases {
            assert_eq!(
                advance(phase, now, err, room),
                expected,
                "{phase:?} at {now} s, error {err} rad, room {room}"
            );
        }
    }

    #[test]
    fn room_behind_is_asked_only_when_a_rotation_ends() {
        let rotate = RecoveryPhase::Rotate { until_s: 3.0 };
        let r = RecoveryParams::default();
        assert!(rotate.advance(1.0, 1.0, || panic!("asked while rotating"), &r).is_some());
        let back_off = RecoveryPhase::BackOff { until_s: 4.0 };
        assert!(back_off.advance(3.0, 0.0, || panic!("asked while backing off"), &r).is_some());
    }
}

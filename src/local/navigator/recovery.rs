//! Recovery from being stuck: rotate, back off, then replan.

use super::*;
use crate::geom::{Point2, Real, Vector2};
use crate::local::dwa::{DynamicWindow, PointIndex};
use crate::local::{Observation, VelocityCommand};

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum RecoveryPhase {
    Rotate { until_s: Real },
    BackOff { until_s: Real },
}

impl Navigator {
    /// Command for a recovery phase, or `None` when recovery is over.
    pub(super) fn recover(
        &mut self,
        observation: &Observation,
        window: &DynamicWindow,
        local_goal: Point2,
        points: &PointIndex,
    ) -> Option<VelocityCommand> {
        let pose = observation.pose;
        let r = self.config.recovery;
        let robot = self.config.robot;
        match self.recovery? {
            RecoveryPhase::Rotate { until_s } => {
                let err = bearing_error(pose, local_goal);
                if err.abs() < 0.3 || self.time_s >= until_s {
                    let can_back = robot.min_speed_mps < 0.0 && {
                        let behind = pose.position() - Vector2::new(pose.theta.cos(), pose.theta.sin()) * 0.3;
                        let clear = points
                            .distance_m(behind)
                            .min(self.map.clearance(self.config.unknown_is_free).clearance_at(behind));
                        clear > robot.radius_m + self.config.dwa.static_margin_m
                    };
                    self.recovery =
                        can_back.then_some(RecoveryPhase::BackOff { until_s: self.time_s + r.back_off_s });
                    return self.recovery.map(|_| VelocityCommand {
                        v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                        w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
                    });
                }
                Some(turn_on_the_spot(err, window, &robot))
            }
            RecoveryPhase::BackOff { until_s } => {
                if self.time_s >= until_s {
                    self.recovery = None;
                    return None;
                }
                Some(VelocityCommand {
                    v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                    w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
                })
            }
        }
    }
}

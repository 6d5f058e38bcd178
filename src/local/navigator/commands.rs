//! Small velocity commands: turning on the spot, stepping aside.

use super::*;
use crate::geom::{Point2, Pose, Real, normalize_angle};
use crate::local::dwa::DynamicWindow;
use crate::local::{RobotLimits, VelocityCommand};

/// The angle from the robot's heading to the direction of `target`, rad.
pub(super) fn bearing_error(pose: Pose, target: Point2) -> Real {
    let to = target - pose.position();
    normalize_angle(to.y.atan2(to.x) - pose.theta)
}

/// The yaw rate that closes the heading error `err`: 2 err within the yaw-rate limit and
/// the window.
pub(super) fn yaw_towards(err: Real, window: &DynamicWindow, robot: &RobotLimits) -> Real {
    (2.0 * err)
        .clamp(-robot.max_yaw_rate_radps, robot.max_yaw_rate_radps)
        .clamp(window.w_min_radps, window.w_max_radps)
}

/// A turn on the spot that closes the heading error `err`: v = 0 within the window,
/// [`yaw_towards`].
pub(super) fn turn_on_the_spot(err: Real, window: &DynamicWindow, robot: &RobotLimits) -> VelocityCommand {
    VelocityCommand {
        v_mps: 0.0f64.clamp(window.v_min_mps, window.v_max_mps),
        w_radps: yaw_towards(err, window, robot),
    }
}

/// The command that steps aside to `target`: brake, turn on the spot towards it, drive
/// straight to it (slowing to stop on it), stand within `arrived_m` of it; and whether the
/// robot stands there.
pub(super) fn step_aside_command(
    pose: Pose,
    target: Point2,
    arrived_m: Real,
    window: &DynamicWindow,
    robot: &RobotLimits,
) -> (VelocityCommand, bool) {
    let dist = (target - pose.position()).norm();
    if dist < arrived_m {
        return (window.brake(), true);
    }
    let err = bearing_error(pose, target);
    let moving = window.v_min_mps > 0.0 || window.v_max_mps < 0.0;
    if err.abs() > ALIGNED_RAD {
        let command = if moving { window.brake() } else { turn_on_the_spot(err, window, robot) };
        return (command, false);
    }
    let v = (2.0 * robot.max_brake_mps2 * dist).sqrt().min(robot.max_speed_mps);
    let command = VelocityCommand {
        v_mps: v.clamp(window.v_min_mps, window.v_max_mps),
        w_radps: yaw_towards(err, window, robot),
    };
    (command, false)
}

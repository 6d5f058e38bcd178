//! Local planning: the optimised Dynamic Window Approach of the paper's section 3, fused
//! with the global plan (section 4).
//!
//! This module is pure: time arrives as `dt`, nothing is read from a clock or a socket.

use crate::geom::{Point2, Pose, Real, Vector2};

/// A velocity command for a differential-drive robot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    /// Forward speed, m/s.
    pub v_mps: Real,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub w_radps: Real,
}

/// What the controller is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Following the global path.
    #[default]
    Track,
    /// Holding still until a crossing or oncoming obstacle clears the path.
    Wait,
    /// Behind an obstacle moving the same way, speed capped to keep the safety gap.
    Follow,
    /// Ordinary DWA avoidance (or evading an obstacle that will not clear the path).
    Avoid,
    /// Stuck or oscillating: rotating, backing off or replanning.
    Recover,
    /// At the goal.
    Arrived,
    /// No way to the goal.
    Failed,
}

impl Mode {
    /// The name used on the wire and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
            Self::Wait => "wait",
            Self::Follow => "follow",
            Self::Avoid => "avoid",
            Self::Recover => "recover",
            Self::Arrived => "arrived",
            Self::Failed => "failed",
        }
    }
}

/// A tracked obstacle as the robot sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackObservation {
    /// Stable id across updates.
    pub id: String,
    /// Centre, world metres.
    pub position: Point2,
    /// Radius, metres.
    pub radius_m: Real,
    /// Velocity, m/s, when the sensor knows it; otherwise estimated from successive updates.
    pub velocity: Option<Vector2>,
}

/// One control-period input.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observation {
    /// Time since the previous observation, seconds.
    pub dt_s: Real,
    /// The robot's pose.
    pub pose: Pose,
    /// The robot's current velocity.
    pub velocity: VelocityCommand,
    /// Sensed obstacle points, world metres.
    pub points: Vec<Point2>,
    /// Tracked (possibly moving) obstacles.
    pub tracks: Vec<TrackObservation>,
}

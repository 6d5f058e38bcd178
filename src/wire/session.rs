//! Sessions on the wire: poses and goals, and the registry's view of an open session
//! (`GET /v1/sessions`).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::ws::{PathPoints, VelocityBody};
use crate::geom::Pose;
use crate::local::{Goal, Mode};

/// A pose on the wire.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PoseBody {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from +x.
    #[serde(default)]
    pub theta: f64,
}

impl From<PoseBody> for Pose {
    fn from(p: PoseBody) -> Self {
        Pose::new(p.x, p.y, p.theta)
    }
}

/// A goal on the wire: a position and an optional heading.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GoalBody {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians; absent accepts any heading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
}

impl From<GoalBody> for Goal {
    fn from(g: GoalBody) -> Self {
        Goal { position: crate::geom::Point2::new(g.x, g.y), theta: g.theta }
    }
}

/// An open session, as `GET /v1/sessions` lists it.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct SessionInfo {
    /// Session id.
    pub id: String,
    /// The map it runs on.
    pub map_id: String,
    /// The last reported pose.
    pub pose: PoseBody,
    /// The current goal.
    pub goal: GoalBody,
    /// The controller's mode after the last update.
    pub mode: Mode,
    /// Updates answered so far.
    pub updates: u64,
    /// The last reported velocity, clamped into the robot's limits (zero before the first
    /// update).
    pub velocity: VelocityBody,
    /// The last command the session was sent (`v` m/s, `w` rad/s); null before the first.
    pub command: Option<VelocityBody>,
    /// The point the last command drives to, `[x, y]` metres; null before the first.
    pub local_goal: Option<[f64; 2]>,
    /// The robot's body radius, metres.
    pub radius: f64,
}

/// One open session, as `GET /v1/sessions/{id}` describes it: what the list shows and
/// its current global path.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct SessionDetail {
    /// The session, as `GET /v1/sessions` lists it.
    #[serde(flatten)]
    pub session: SessionInfo,
    /// The current global path (the first one, or the latest replan or goal's).
    pub path: PathPoints,
}

/// `GET /v1/sessions`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct SessionList {
    /// Open sessions, by id.
    pub sessions: Vec<SessionInfo>,
}

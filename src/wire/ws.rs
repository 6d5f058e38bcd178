//! The messages of a WebSocket robot session (`GET /v1/sessions/ws`), as JSON: what the
//! robot sends ([`ClientMessage`], read strictly by [`ClientMessage::from_value`]) and what
//! the server answers ([`ServerMessage`], its `error` codes [`ErrorCode`], its `path`
//! reasons [`PathReason`], its `cmd` modes [`Mode`]). `service::ws` runs the protocol;
//! `fusion-nav loadtest` is a client of the same types.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::ErrorCode;
use super::session::{GoalBody, PoseBody};
use crate::geom::Point2;
use crate::local::Mode;
use crate::plan::postprocess::path_headings;

/// Optional robot limits of a session; absent fields keep the defaults. A value outside
/// its range (the schema's `minimum` and `maximum`, the server's `ROBOT_RANGES`) is
/// refused with `invalid_robot`.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotBody {
    /// Body radius, metres.
    #[schema(minimum = 0.0, maximum = 1.5)]
    pub radius: Option<f64>,
    /// Largest forward speed, m/s.
    #[schema(minimum = 0.01, maximum = 2.0)]
    pub max_speed: Option<f64>,
    /// Largest yaw rate, rad/s.
    #[schema(minimum = 0.01, maximum = 6.0)]
    pub max_yaw_rate: Option<f64>,
    /// Largest linear acceleration, m/s^2.
    #[schema(minimum = 0.01, maximum = 5.0)]
    pub max_accel: Option<f64>,
    /// Largest yaw acceleration, rad/s^2.
    #[schema(minimum = 0.01, maximum = 20.0)]
    pub max_yaw_accel: Option<f64>,
}

/// A velocity: the robot's measured one, or a command sent to it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VelocityBody {
    /// Forward speed, m/s.
    #[serde(default)]
    pub v: f64,
    /// Yaw rate, rad/s.
    #[serde(default)]
    pub w: f64,
}

/// A tracked obstacle.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackBody {
    /// Stable id across updates.
    pub id: String,
    /// Centre x, metres.
    pub x: f64,
    /// Centre y, metres.
    pub y: f64,
    /// Radius, metres.
    pub radius: f64,
    /// Velocity x, m/s, if known.
    #[serde(default)]
    pub vx: Option<f64>,
    /// Velocity y, m/s, if known.
    #[serde(default)]
    pub vy: Option<f64>,
}

/// What the robot senses.
#[derive(Clone, Debug, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ObstaclesBody {
    /// Obstacle points `[x, y]`, world metres.
    #[serde(default)]
    pub points: Vec<[f64; 2]>,
    /// Tracked obstacles.
    #[serde(default)]
    pub tracks: Vec<TrackBody>,
}

/// `start`: opens the session on a map.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StartMessage {
    /// The map's id.
    pub map_id: String,
    /// The robot's pose.
    pub pose: PoseBody,
    /// The goal.
    pub goal: GoalBody,
    /// Robot limits over the defaults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotBody>,
    /// Global planner (default improved).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<crate::plan::PlannerKind>,
    /// How close the heading must come to the goal's `theta` before the session reports
    /// `arrived`, radians (default 0.2; only used when the goal has a `theta`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.01, maximum = 3.0)]
    pub heading_tolerance: Option<f64>,
    /// Whether the session may plan and drive through unknown map cells (default false:
    /// they block, and a start or goal on one gets `start_unknown` or `goal_unknown`).
    #[serde(default)]
    pub unknown_is_free: bool,
    /// The robot's right of way among the robots on its map (default 0): of two that meet,
    /// the higher priority goes first, and on a tie the smaller session id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub priority: Option<i32>,
}

/// `update`: one control period; answered by exactly one `cmd` with the same `seq`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateMessage {
    /// Strictly increasing sequence number.
    pub seq: u64,
    /// The robot's pose.
    pub pose: PoseBody,
    /// The robot's velocity.
    #[serde(default)]
    pub velocity: VelocityBody,
    /// What the robot senses.
    #[serde(default)]
    pub obstacles: ObstaclesBody,
    /// Seconds since the previous update (default: the server's control period).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
}

/// `goal`: a new goal (the server replans and sends `path`). The goal may be given as
/// `goal: {x, y, theta?}` or flat as `x`, `y`, `theta`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GoalMessage {
    /// The new goal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<GoalBody>,
    /// Goal x, metres (flat form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    /// Goal y, metres (flat form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    /// Goal heading, radians (flat form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// Where to plan from (default: the last reported pose).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<PoseBody>,
}

impl GoalMessage {
    /// The goal, in whichever form it was given (`None` without x and y).
    pub fn goal(&self) -> Option<GoalBody> {
        self.goal.or(match (self.x, self.y) {
            (Some(x), Some(y)) => Some(GoalBody { x, y, theta: self.theta }),
            _ => None,
        })
    }
}

/// A message from the robot. Every message is an object with a `type`; a key the message
/// does not know is refused with `invalid_message` naming it and where it is.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMessage {
    /// Opens the session.
    Start(StartMessage),
    /// One control period.
    Update(UpdateMessage),
    /// A new goal.
    Goal(GoalMessage),
    /// Ends the session (the server closes with code 1000).
    Stop,
}

impl ClientMessage {
    /// Reads a message as the server does: a JSON object with a `type`, every other key
    /// one the message knows. The error names what is wrong and where (`robot`,
    /// `obstacles.tracks[0]`...), e.g. "`start` message, at `robot`: unknown field
    /// `radiuss`, expected one of ...".
    pub fn from_value(value: serde_json::Value) -> Result<Self, String> {
        let serde_json::Value::Object(mut object) = value else {
            return Err("a message must be a JSON object with a `type`".into());
        };
        let kind = match object.remove("type") {
            Some(serde_json::Value::String(kind)) => kind,
            Some(other) => return Err(format!("`type` must be a string, got {other}")),
            None => return Err("missing field `type`".into()),
        };
        if kind == "stop" {
            return match object.keys().next() {
                None => Ok(Self::Stop),
                Some(key) => Err(format!("`stop` message: unknown field `{key}`, there are none")),
            };
        }
        let body = serde_json::Value::Object(object);
        match kind.as_str() {
            "start" => read_body(&kind, body).map(Self::Start),
            "update" => read_body(&kind, body).map(Self::Update),
            "goal" => read_body(&kind, body).map(Self::Goal),
            other => Err(format!(
                "unknown message type `{other}`, expected one of `start`, `update`, `goal`, `stop`"
            )),
        }
    }
}

/// Deserialises the body of a `kind` message, the error naming the path to the fault.
fn read_body<T: serde::de::DeserializeOwned>(kind: &str, body: serde_json::Value) -> Result<T, String> {
    serde_path_to_error::deserialize(body).map_err(|error| {
        let path = error.path().to_string();
        if path == "." {
            format!("`{kind}` message: {}", error.inner())
        } else {
            format!("`{kind}` message, at `{path}`: {}", error.inner())
        }
    })
}

/// A path's points.
#[derive(Clone, Debug, Default, Serialize, Deserialize, ToSchema)]
pub struct PathPoints {
    /// Points `[x, y]`, world metres.
    pub points: Vec<[f64; 2]>,
    /// The heading at each point, radians (the path's tangent; the last one the goal's
    /// `theta` when it has one).
    #[serde(default)]
    pub headings: Vec<f64>,
}

/// A message from the server.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// The session is open.
    Started {
        /// Its id (see `GET /v1/sessions`).
        session_id: String,
        /// The global path.
        path: PathPoints,
    },
    /// The answer to one update.
    Cmd {
        /// The update's `seq`.
        seq: u64,
        /// Forward speed, m/s.
        v: f64,
        /// Yaw rate, rad/s.
        w: f64,
        /// Controller mode: track, wait, follow, evade, avoid, recover, arrived, failed.
        mode: Mode,
        /// The point being driven to, `[x, y]` metres.
        local_goal: [f64; 2],
    },
    /// A new global path.
    Path {
        /// `replan` (the controller replanned) or `goal` (after a `goal` message).
        reason: PathReason,
        /// Points `[x, y]`, world metres.
        points: Vec<[f64; 2]>,
        /// The heading at each point, radians (the path's tangent; the last one the
        /// goal's `theta` when it has one).
        #[serde(default)]
        headings: Vec<f64>,
    },
    /// The robot reached the goal (and, when the goal has a `theta`, turned to it).
    Arrived {
        /// The update that arrived.
        seq: u64,
    },
    /// A message could not be handled; the session goes on.
    Error {
        /// A stable code: malformed_json, invalid_message (also an unknown key, named with
        /// where it is), not_started, already_started, out_of_order, map_not_found,
        /// invalid_robot, overloaded (no session planning slot in time), or a planner code
        /// (start_blocked, goal_blocked, start_unknown, goal_unknown, goal_unreachable,
        /// start_too_close...).
        code: ErrorCode,
        /// A human-readable explanation.
        message: String,
        /// The offending update's `seq`, when there is one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seq: Option<u64>,
    },
}

/// Why the server sends a `path`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PathReason {
    /// The session's first path, planned at `start` (only the fleet stream sends it: the
    /// session itself gets its first path in `started`).
    Start,
    /// The controller replanned during an update.
    Replan,
    /// A `goal` message set a new goal.
    Goal,
    /// The map's keep-out zones changed and the path no longer kept out of them: the
    /// session replanned on the new map at its next update.
    MapChanged,
}

impl ServerMessage {
    /// An `error` message.
    pub fn error(code: ErrorCode, message: impl Into<String>, seq: Option<u64>) -> Self {
        Self::Error { code, message: message.into(), seq }
    }

    /// A `path` message: the points of `path` and their headings towards `goal`.
    pub fn path(reason: PathReason, path: &[Point2], goal: &GoalBody) -> Self {
        let PathPoints { points, headings } = PathPoints::new(path, goal);
        Self::Path { reason, points, headings }
    }
}

impl PathPoints {
    /// A path on the wire: its points and their headings towards `goal`.
    pub fn new(path: &[Point2], goal: &GoalBody) -> Self {
        Self { points: path.iter().map(|p| [p.x, p.y]).collect(), headings: path_headings(path, goal.theta) }
    }
}

/// The default of `heading_tolerance`, radians: the navigator's.
pub const DEFAULT_HEADING_TOLERANCE_RAD: f64 = 0.2;

/// The range `heading_tolerance` must lie in, radians.
pub const HEADING_TOLERANCE_RANGE_RAD: (f64, f64) = (0.01, 3.0);

/// A `start`'s `heading_tolerance`, checked against [`HEADING_TOLERANCE_RANGE_RAD`]
/// (absent: [`DEFAULT_HEADING_TOLERANCE_RAD`]).
pub fn heading_tolerance(given: Option<f64>) -> Result<f64, String> {
    let (lo, hi) = HEADING_TOLERANCE_RANGE_RAD;
    match given {
        None => Ok(DEFAULT_HEADING_TOLERANCE_RAD),
        Some(t) if t.is_finite() && (lo..=hi).contains(&t) => Ok(t),
        Some(t) => Err(format!("heading_tolerance must lie in [{lo}, {hi}] rad, got {t}")),
    }
}

/// Why a goal's `theta` is refused, if it is (it must be finite).
pub fn goal_theta_error(goal: &GoalBody) -> Option<String> {
    goal.theta.filter(|t| !t.is_finite()).map(|t| format!("goal.theta must be finite, got {t}"))
}

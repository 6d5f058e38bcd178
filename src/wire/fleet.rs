//! The messages of the live fleet stream (`GET /v1/maps/{id}/fleet`), as JSON: what the
//! server sends a watcher ([`FleetMessage`]: a `snapshot`, then `robots` at most at the
//! watcher's rate, `path` when a session's global path changes, `zones` when the map's
//! keep-out zones change, `ended` when a session ends, with its [`EndReason`]). A watcher sends nothing. `service::fleet` runs the
//! stream; the schemas are in the OpenAPI document.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::session::{PoseBody, SessionInfo};
use super::ws::{PathPoints, PathReason, VelocityBody};
use super::zones::ZoneInfo;
use crate::local::Mode;

/// One robot as the fleet stream shows it: the state of one session on the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotState {
    /// The session's id (see `GET /v1/sessions/{id}`).
    pub session_id: String,
    /// The last reported pose.
    pub pose: PoseBody,
    /// The last reported velocity, clamped into the robot's limits (zero before the first
    /// update).
    pub velocity: VelocityBody,
    /// The controller's mode after the last update (`track` before the first).
    pub mode: Mode,
    /// The point the last command drives to, `[x, y]` metres; null before the first update.
    pub local_goal: Option<[f64; 2]>,
    /// The robot's body radius, metres.
    pub radius: f64,
}

impl From<&SessionInfo> for RobotState {
    fn from(info: &SessionInfo) -> Self {
        Self {
            session_id: info.id.clone(),
            pose: info.pose,
            velocity: info.velocity,
            mode: info.mode,
            local_goal: info.local_goal,
            radius: info.radius,
        }
    }
}

/// One robot in a `snapshot`: its state and its current global path.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct FleetRobot {
    /// The robot's state, as `robots` carries it.
    #[serde(flatten)]
    pub state: RobotState,
    /// Its current global path.
    pub path: PathPoints,
}

/// Why a session ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The client sent `stop` (close 1000).
    Stopped,
    /// The client closed the connection, or it broke, or the client stopped reading.
    Closed,
    /// `DELETE /v1/sessions/{id}` ended it (close 1000).
    Deleted,
    /// The client was silent for `--ws-idle-timeout-ms` (close 1001).
    IdleTimeout,
    /// The client sent faster than `--ws-max-messages-per-s` allows (close 1008).
    RateLimited,
    /// The client sent a message over `--ws-max-message-bytes` (close 1009).
    TooLarge,
    /// The service is shutting down (close 1001).
    Shutdown,
    /// The session failed inside the service (close 1011).
    Error,
}

/// A message of the fleet stream.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FleetMessage {
    /// The first message, and again whenever the watcher fell behind the map's events
    /// (it then replaces everything the watcher knew).
    Snapshot {
        /// The map's revision (see `GET /v1/maps/{id}/zones`).
        map_revision: u64,
        /// Every session on the map, with its path.
        robots: Vec<FleetRobot>,
        /// The map's keep-out zones in force, oldest first.
        zones: Vec<ZoneInfo>,
    },
    /// The map's keep-out zones changed (one was added, deleted or expired).
    Zones {
        /// The map's revision after the change.
        map_revision: u64,
        /// The zones in force, oldest first.
        zones: Vec<ZoneInfo>,
    },
    /// The sessions on the map, at most at the watcher's rate and only when one changed.
    Robots {
        /// Every session on the map, by id.
        robots: Vec<RobotState>,
    },
    /// A session's global path changed.
    Path {
        /// The session.
        session_id: String,
        /// `start` (its first path), `replan` (the controller replanned during an update),
        /// `map_changed` (the map's zones changed under it) or `goal` (after a `goal`
        /// message).
        reason: PathReason,
        /// Points `[x, y]`, world metres.
        points: Vec<[f64; 2]>,
        /// The heading at each point, radians.
        headings: Vec<f64>,
    },
    /// A session ended; it is in no later `robots`.
    Ended {
        /// The session.
        session_id: String,
        /// Why.
        reason: EndReason,
    },
}

/// The default rate of `robots` messages, Hz.
pub const DEFAULT_FLEET_RATE_HZ: f64 = 5.0;

/// The range the `rate` query parameter must lie in, Hz.
pub const FLEET_RATE_RANGE_HZ: (f64, f64) = (0.1, 20.0);

/// The fleet stream's query string (`rate=<Hz>`), checked: the rate of `robots` messages
/// (absent: [`DEFAULT_FLEET_RATE_HZ`]). The error names what is wrong.
pub fn fleet_rate(query: Option<&str>) -> Result<f64, String> {
    let (lo, hi) = FLEET_RATE_RANGE_HZ;
    let mut rate = None;
    for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
        match key {
            "rate" if rate.is_some() => return Err("`rate` is given twice".into()),
            "rate" => rate = Some(value),
            _ => return Err(format!("unknown query parameter `{key}`, expected `rate`")),
        }
    }
    let Some(text) = rate else { return Ok(DEFAULT_FLEET_RATE_HZ) };
    match text.parse::<f64>() {
        Ok(hz) if hz.is_finite() && (lo..=hi).contains(&hz) => Ok(hz),
        _ => Err(format!("rate must be a number of Hz in [{lo}, {hi}], got `{text}`")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_read_strictly() {
        assert_eq!(fleet_rate(None), Ok(DEFAULT_FLEET_RATE_HZ));
        assert_eq!(fleet_rate(Some("")), Ok(DEFAULT_FLEET_RATE_HZ));
        assert_eq!(fleet_rate(Some("rate=20")), Ok(20.0));
        assert_eq!(fleet_rate(Some("rate=0.1")), Ok(0.1));
        let refused = [
            ("rate=0", "rate must be a number of Hz in [0.1, 20], got `0`"),
            ("rate=21", "got `21`"),
            ("rate=fast", "got `fast`"),
            ("rate=NaN", "got `NaN`"),
            ("rate=inf", "got `inf`"),
            ("rate", "got ``"),
            ("rate=1&rate=2", "`rate` is given twice"),
            ("hz=5", "unknown query parameter `hz`, expected `rate`"),
        ];
        for (query, want) in refused {
            let error = fleet_rate(Some(query)).expect_err(query);
            assert!(error.contains(want), "{query}: {error}");
        }
    }

    #[test]
    fn a_snapshot_robot_is_its_state_and_path_in_one_object() {
        let robot = FleetRobot {
            state: RobotState {
                session_id: "s1".into(),
                pose: PoseBody { x: 1.0, y: 2.0, theta: 0.5 },
                velocity: VelocityBody { v: 0.1, w: 0.0 },
                mode: Mode::Track,
                local_goal: None,
                radius: 0.2,
            },
            path: PathPoints { points: vec![[1.0, 2.0]], headings: vec![0.0] },
        };
        let json = serde_json::to_value(&robot).unwrap();
        assert_eq!(json["session_id"], "s1");
        assert_eq!(json["local_goal"], serde_json::Value::Null);
        assert_eq!(json["path"]["points"][0][1], 2.0);
        let ended = FleetMessage::Ended { session_id: "s1".into(), reason: EndReason::IdleTimeout };
        let json = serde_json::to_string(&ended).unwrap();
        assert_eq!(json, r#"{"type":"ended","session_id":"s1","reason":"idle_timeout"}"#);
    }
}

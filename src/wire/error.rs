//! Error bodies: the REST body `{"error": {"code", "message"}}` and the stable codes,
//! which a WebSocket `error` message carries too ([`ErrorCode`]).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::plan::{Endpoint, PlanError};

/// The JSON error body.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ErrorDetail {
    /// A stable machine-readable code, e.g. `goal_blocked`.
    pub code: ErrorCode,
    /// A human-readable explanation.
    pub message: String,
}

impl ErrorBody {
    /// A body from its parts.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self { error: ErrorDetail { code, message: message.into() } }
    }
}

/// A stable machine-readable error code: the `code` of a REST error body and of a
/// WebSocket `error` message, serialised as its snake_case name (`goal_blocked`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// REST: the body is not the JSON the route expects.
    BadRequest,
    /// The body or the map is too large.
    TooLarge,
    /// The request target is longer than the limit.
    UriTooLong,
    /// No or wrong bearer token.
    Unauthorized,
    /// No map has the id.
    MapNotFound,
    /// No session has the id.
    SessionNotFound,
    /// The map has no keep-out zone with the id.
    ZoneNotFound,
    /// A keep-out zone's polygon, name or expiry is invalid (the message says which
    /// vertex or field, and the limit).
    InvalidZone,
    /// The map already has the most keep-out zones allowed (`--max-zones-per-map`).
    TooManyZones,
    /// No such route.
    NotFound,
    /// REST: the route does not serve the method (405, with `Allow`).
    MethodNotAllowed,
    /// REST: the body's content type is not one the route takes (415).
    UnsupportedMediaType,
    /// REST: the WebSocket route was asked without an upgrade (426).
    UpgradeRequired,
    /// REST: any other 4xx status that no handler names a code for.
    ClientError,
    /// The request conflicts with the state (deleting a bundled map).
    Conflict,
    /// A map upload does not decode.
    InvalidMap,
    /// Too much work in progress (no planning slot in time, shutting down).
    Overloaded,
    /// The request took longer than the configured timeout.
    Timeout,
    /// The data dir cannot take the write.
    InsufficientStorage,
    /// A bug; the detail is logged, not sent.
    Internal,
    /// WebSocket: the message is not JSON.
    MalformedJson,
    /// WebSocket: the message is not one the protocol knows, has an unknown key (named with
    /// where it is), or a value out of range.
    InvalidMessage,
    /// WebSocket: an `update` or `goal` before `start`.
    NotStarted,
    /// WebSocket: a second `start`.
    AlreadyStarted,
    /// WebSocket: an `update` whose `seq` is not after the last one.
    OutOfOrder,
    /// WebSocket: a `start`'s robot limits out of range.
    InvalidRobot,
    /// Planner: the start is outside the map.
    StartOutsideMap,
    /// Planner: the goal is outside the map.
    GoalOutsideMap,
    /// Planner: the start is on an occupied cell.
    StartBlocked,
    /// Planner: the goal is on an occupied cell.
    GoalBlocked,
    /// Planner: the start is on an unknown cell (and unknown cells are not free).
    StartUnknown,
    /// Planner: the goal is on an unknown cell (and unknown cells are not free).
    GoalUnknown,
    /// Planner: the start is in a keep-out zone (or nearer one than the robot's radius)
    /// and no free point outside the zones can be reached from it.
    StartInKeepOut,
    /// Planner: the goal is in a keep-out zone or nearer one than the robot's radius.
    GoalInKeepOut,
    /// Planner: the start is closer to an obstacle than the robot's radius.
    StartTooClose,
    /// Planner: the goal is closer to an obstacle than the robot's radius.
    GoalTooClose,
    /// Planner: a field of the request is out of range.
    InvalidRequest,
    /// Planner: the start cannot reach the goal.
    GoalUnreachable,
    /// Planner: the search found no path.
    NoPath,
    /// Planner: with `strict_curvature`, a corner over the curvature limit.
    CurvatureUnmet,
    /// Planner: the search expanded its budget of nodes.
    ExpansionLimit,
    /// Planner: the search ran out of time.
    PlanTimeout,
}

impl ErrorCode {
    /// The code's name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BadRequest => "bad_request",
            Self::TooLarge => "too_large",
            Self::UriTooLong => "uri_too_long",
            Self::Unauthorized => "unauthorized",
            Self::MapNotFound => "map_not_found",
            Self::SessionNotFound => "session_not_found",
            Self::ZoneNotFound => "zone_not_found",
            Self::InvalidZone => "invalid_zone",
            Self::TooManyZones => "too_many_zones",
            Self::NotFound => "not_found",
            Self::MethodNotAllowed => "method_not_allowed",
            Self::UnsupportedMediaType => "unsupported_media_type",
            Self::UpgradeRequired => "upgrade_required",
            Self::ClientError => "client_error",
            Self::Conflict => "conflict",
            Self::InvalidMap => "invalid_map",
            Self::Overloaded => "overloaded",
            Self::Timeout => "timeout",
            Self::InsufficientStorage => "insufficient_storage",
            Self::Internal => "internal",
            Self::MalformedJson => "malformed_json",
            Self::InvalidMessage => "invalid_message",
            Self::NotStarted => "not_started",
            Self::AlreadyStarted => "already_started",
            Self::OutOfOrder => "out_of_order",
            Self::InvalidRobot => "invalid_robot",
            Self::StartOutsideMap => "start_outside_map",
            Self::GoalOutsideMap => "goal_outside_map",
            Self::StartBlocked => "start_blocked",
            Self::GoalBlocked => "goal_blocked",
            Self::StartUnknown => "start_unknown",
            Self::GoalUnknown => "goal_unknown",
            Self::StartInKeepOut => "start_in_keep_out",
            Self::GoalInKeepOut => "goal_in_keep_out",
            Self::StartTooClose => "start_too_close",
            Self::GoalTooClose => "goal_too_close",
            Self::InvalidRequest => "invalid_request",
            Self::GoalUnreachable => "goal_unreachable",
            Self::NoPath => "no_path",
            Self::CurvatureUnmet => "curvature_unmet",
            Self::ExpansionLimit => "expansion_limit",
            Self::PlanTimeout => "plan_timeout",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl From<&PlanError> for ErrorCode {
    /// The code of a planner error (shared by REST and WebSocket): one per endpoint where
    /// the error names one.
    fn from(error: &PlanError) -> Self {
        let end = |e: &Endpoint, start: Self, goal: Self| match e {
            Endpoint::Start => start,
            Endpoint::Goal => goal,
        };
        match error {
            PlanError::OutsideMap(e, ..) => end(e, Self::StartOutsideMap, Self::GoalOutsideMap),
            PlanError::Occupied(e, ..) => end(e, Self::StartBlocked, Self::GoalBlocked),
            PlanError::Unknown(e, ..) => end(e, Self::StartUnknown, Self::GoalUnknown),
            PlanError::InKeepOut(e, ..) => end(e, Self::StartInKeepOut, Self::GoalInKeepOut),
            PlanError::TooClose { endpoint, .. } => end(endpoint, Self::StartTooClose, Self::GoalTooClose),
            PlanError::InvalidRequest(_) => Self::InvalidRequest,
            PlanError::GoalUnreachable { .. } => Self::GoalUnreachable,
            PlanError::NoPath => Self::NoPath,
            PlanError::CurvatureUnmet { .. } => Self::CurvatureUnmet,
            PlanError::ExpansionLimit(_) => Self::ExpansionLimit,
            PlanError::Timeout(_) => Self::PlanTimeout,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_serialise_to_their_names() {
        let codes = [
            ErrorCode::BadRequest,
            ErrorCode::UriTooLong,
            ErrorCode::NotFound,
            ErrorCode::MethodNotAllowed,
            ErrorCode::UnsupportedMediaType,
            ErrorCode::UpgradeRequired,
            ErrorCode::ClientError,
            ErrorCode::MalformedJson,
            ErrorCode::OutOfOrder,
            ErrorCode::StartOutsideMap,
            ErrorCode::GoalTooClose,
            ErrorCode::PlanTimeout,
            ErrorCode::InsufficientStorage,
        ];
        for code in codes {
            let json = serde_json::to_string(&code).unwrap();
            assert_eq!(json, format!("\"{}\"", code.as_str()));
            assert_eq!(serde_json::from_str::<ErrorCode>(&json).unwrap(), code);
        }
    }

    #[test]
    fn a_body_serialises_its_code_as_the_name() {
        let body = ErrorBody::new(ErrorCode::MethodNotAllowed, "no");
        let json = serde_json::to_string(&body).unwrap();
        assert_eq!(json, r#"{"error":{"code":"method_not_allowed","message":"no"}}"#);
        assert_eq!(serde_json::from_str::<ErrorBody>(&json).unwrap().error.code, ErrorCode::MethodNotAllowed);
    }
}

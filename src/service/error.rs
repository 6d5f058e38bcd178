//! The one error type of the HTTP layer: every failure becomes a status and the JSON body
//! `{"error": {"code": "...", "message": "..."}}`.
//!
//! Client errors explain themselves; 5xx bodies stay generic and the detail goes to the log.

use axum::extract::FromRequest;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use crate::map::MapError;
use crate::plan::PlanError;
pub use crate::wire::{ErrorBody, ErrorCode, ErrorDetail};

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not the JSON the route expects (400).
    #[error("{0}")]
    BadRequest(String),
    /// The body or the map is too large (413).
    #[error("{0}")]
    TooLarge(String),
    /// The request target is longer than the limit (414).
    #[error("{0}")]
    UriTooLong(String),
    /// No or wrong bearer token (401).
    #[error("missing or invalid bearer token")]
    Unauthorized,
    /// No such map (404).
    #[error("no map with id `{0}`")]
    MapNotFound(String),
    /// No such route (404).
    #[error("no route {0}")]
    NoRoute(String),
    /// No such session (404).
    #[error("no session with id `{0}`")]
    SessionNotFound(String),
    /// No such keep-out zone on the map (404); the message names both.
    #[error("{0}")]
    ZoneNotFound(String),
    /// A keep-out zone's polygon, name or expiry is invalid (422).
    #[error("{0}")]
    InvalidZone(String),
    /// The map holds the most keep-out zones allowed (409).
    #[error("{0}")]
    TooManyZones(String),
    /// The request conflicts with the state (409), e.g. deleting a bundled map.
    #[error("{0}")]
    Conflict(String),
    /// A map upload could not be decoded (422), or has more cells than allowed (413).
    #[error("{0}")]
    InvalidMap(#[from] MapError),
    /// The planner refused or failed the request.
    #[error("{0}")]
    Plan(#[from] PlanError),
    /// Too much work in progress (503).
    #[error("{0}")]
    Overloaded(String),
    /// The data dir cannot take the write (507): disk full, read-only, or another I/O
    /// failure while storing; nothing was stored. The detail is logged, not sent.
    #[error("the change could not be stored: the data dir cannot be written; nothing was stored")]
    InsufficientStorage(String),
    /// The request took longer than the configured timeout (504).
    #[error("the request timed out")]
    Timeout,
    /// A bug or an I/O failure (500); the detail is logged, not sent.
    #[error("internal error")]
    Internal(String),
}

impl ApiError {
    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        match self {
            Self::BadRequest(_) => StatusCode::BAD_REQUEST,
            Self::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UriTooLong(_) => StatusCode::URI_TOO_LONG,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::MapNotFound(_) | Self::SessionNotFound(_) | Self::NoRoute(_) | Self::ZoneNotFound(_) => {
                StatusCode::NOT_FOUND
            }
            Self::Conflict(_) | Self::TooManyZones(_) => StatusCode::CONFLICT,
            Self::InvalidZone(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::InvalidMap(MapError::TooLarge { .. }) => StatusCode::PAYLOAD_TOO_LARGE,
            Self::InvalidMap(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Plan(PlanError::ExpansionLimit(_) | PlanError::Timeout(_)) => StatusCode::GATEWAY_TIMEOUT,
            Self::Plan(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Overloaded(_) => StatusCode::SERVICE_UNAVAILABLE,
            Self::Timeout => StatusCode::GATEWAY_TIMEOUT,
            Self::InsufficientStorage(_) => StatusCode::INSUFFICIENT_STORAGE,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The stable machine-readable code.
    pub fn code(&self) -> ErrorCode {
        match self {
            Self::BadRequest(_) => ErrorCode::BadRequest,
            Self::TooLarge(_) => ErrorCode::TooLarge,
            Self::UriTooLong(_) => ErrorCode::UriTooLong,
            Self::Unauthorized => ErrorCode::Unauthorized,
            Self::MapNotFound(_) => ErrorCode::MapNotFound,
            Self::SessionNotFound(_) => ErrorCode::SessionNotFound,
            Self::NoRoute(_) => ErrorCode::NotFound,
            Self::Conflict(_) => ErrorCode::Conflict,
            Self::ZoneNotFound(_) => ErrorCode::ZoneNotFound,
            Self::InvalidZone(_) => ErrorCode::InvalidZone,
            Self::TooManyZones(_) => ErrorCode::TooManyZones,
            Self::InvalidMap(MapError::TooLarge { .. }) => ErrorCode::TooLarge,
            Self::InvalidMap(_) => ErrorCode::InvalidMap,
            Self::Plan(e) => ErrorCode::from(e),
            Self::Overloaded(_) => ErrorCode::Overloaded,
            Self::Timeout => ErrorCode::Timeout,
            Self::InsufficientStorage(_) => ErrorCode::InsufficientStorage,
            Self::Internal(_) => ErrorCode::Internal,
        }
    }

    /// The JSON body.
    pub fn body(&self) -> ErrorBody {
        ErrorBody::new(self.code(), self.to_string())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        match &self {
            Self::Internal(detail) => tracing::error!(%detail, "internal error"),
            Self::InsufficientStorage(detail) => tracing::error!(%detail, "storage failed"),
            _ => {}
        }
        let mut response = (self.status(), axum::Json(self.body())).into_response();
        if matches!(self, Self::Unauthorized) {
            response
                .headers_mut()
                .insert(axum::http::header::WWW_AUTHENTICATE, axum::http::HeaderValue::from_static("Bearer"));
        }
        response
    }
}

impl From<JsonRejection> for ApiError {
    fn from(rejection: JsonRejection) -> Self {
        if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
            Self::TooLarge(format!("request body too large: {}", rejection.body_text()))
        } else {
            Self::BadRequest(rejection.body_text())
        }
    }
}

/// `axum::Json` whose rejections are [`ApiError`]s, so malformed bodies get the same
/// JSON error shape as everything else.
#[derive(Debug)]
pub struct AppJson<T>(pub T);

impl<T, S> FromRequest<S> for AppJson<T>
where
    axum::Json<T>: FromRequest<S, Rejection = JsonRejection>,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(request: axum::extract::Request, state: &S) -> Result<Self, Self::Rejection> {
        let axum::Json(value) = axum::Json::<T>::from_request(request, state).await?;
        Ok(Self(value))
    }
}

impl<T: Serialize> IntoResponse for AppJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Endpoint;

    #[test]
    fn plan_errors_have_distinct_codes_per_endpoint() {
        let start = ApiError::from(PlanError::Occupied(Endpoint::Start, 0.0, 0.0));
        let goal = ApiError::from(PlanError::Occupied(Endpoint::Goal, 0.0, 0.0));
        assert_eq!(start.code(), ErrorCode::StartBlocked);
        assert_eq!(goal.code(), ErrorCode::GoalBlocked);
        assert_eq!(goal.status(), StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(ApiError::from(PlanError::NoPath).code(), ErrorCode::NoPath);
        let unknown = ApiError::from(PlanError::Unknown(Endpoint::Goal, 0.0, 0.0));
        assert_eq!(
            (unknown.code(), unknown.status()),
            (ErrorCode::GoalUnknown, StatusCode::UNPROCESSABLE_ENTITY)
        );
        assert!(unknown.to_string().contains("unknown_is_free"), "{unknown}");
        let start = ApiError::from(PlanError::Unknown(Endpoint::Start, 0.0, 0.0));
        assert_eq!(start.code(), ErrorCode::StartUnknown);
        let unreachable =
            ApiError::from(PlanError::GoalUnreachable { goal_x: 1.0, goal_y: 2.0, radius_m: 0.3 });
        assert_eq!(
            (unreachable.code(), unreachable.status()),
            (ErrorCode::GoalUnreachable, StatusCode::UNPROCESSABLE_ENTITY)
        );
        let curvature = ApiError::from(PlanError::CurvatureUnmet {
            vertex: 2,
            x: 1.0,
            y: 2.0,
            curvature_per_m: Some(3.5),
            limit_per_m: 2.0,
        });
        assert_eq!(
            (curvature.code(), curvature.status()),
            (ErrorCode::CurvatureUnmet, StatusCode::UNPROCESSABLE_ENTITY)
        );
        assert!(curvature.to_string().contains("corner 2"), "{curvature}");
        let limit = ApiError::from(PlanError::Timeout(std::time::Duration::from_millis(5)));
        assert_eq!(limit.status(), StatusCode::GATEWAY_TIMEOUT);
    }
}

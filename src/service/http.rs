//! The REST routes: maps, plans, sessions, health. Each handler is a thin adapter from
//! wire types to [`crate::plan`] and the [`MapStore`](super::store::MapStore).

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::AppState;
use super::error::{ApiError, AppJson, ErrorBody};
use super::store::{StoreError, StoredMap};
use super::zones::unix_now_s;
use crate::plan::{Plan, PlanLimits, PlanRequest};
use crate::wire::{
    HealthBody, HealthStatus, MapInfo, MapList, MapUpload, PlanRequestBody, PlanResponse, SessionDetail,
    SessionList,
};

/// A map described at `now_s` (its expired zones removed first). Blocking: it may write
/// the zones file.
pub(super) fn describe(map: &StoredMap, now_s: f64) -> MapInfo {
    let grid = map.map.grid();
    let (map_revision, zones) = map.zones.list(now_s);
    MapInfo {
        id: map.id.clone(),
        name: map.name.clone(),
        width: grid.width(),
        height: grid.height(),
        resolution: grid.resolution_m(),
        origin: [grid.origin().x, grid.origin().y],
        kind: map.kind,
        format: map.format.clone(),
        map_revision,
        zones: zones.len(),
    }
}

impl From<StoreError> for ApiError {
    fn from(error: StoreError) -> Self {
        match error {
            StoreError::NotFound(id) => Self::MapNotFound(id),
            StoreError::ReadOnly(_) => Self::Conflict(error.to_string()),
            StoreError::Io { .. } => Self::InsufficientStorage(error.to_string()),
        }
    }
}

/// Runs blocking work on the blocking pool; a panic there becomes a 500.
pub(super) async fn blocking<T: Send + 'static>(
    work: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(work)
        .await
        .map_err(|e| ApiError::Internal(format!("blocking task failed: {e}")))
}

/// Lists every map.
#[utoipa::path(get, path = "/v1/maps", tag = "maps",
    responses((status = 200, body = MapList), (status = 401, body = ErrorBody)))]
pub async fn list_maps(State(state): State<AppState>) -> Result<AppJson<MapList>, ApiError> {
    let maps = state.store.list();
    let now_s = unix_now_s();
    let maps = blocking(move || maps.iter().map(|m| describe(m, now_s)).collect()).await?;
    Ok(AppJson(MapList { maps }))
}

/// Uploads a map (ROS YAML + base64 image, MovingAI text, or the JSON grid).
#[utoipa::path(post, path = "/v1/maps", tag = "maps", request_body = MapUpload,
    responses(
        (status = 201, body = MapInfo, description = "Stored"),
        (status = 400, body = ErrorBody, description = "Malformed body, or a key it does not know or that belongs to another format (named in the message)"),
        (status = 413, body = ErrorBody, description = "Body or map too large"),
        (status = 422, body = ErrorBody, description = "The map does not decode"),
        (status = 507, body = ErrorBody, description = "The data dir cannot be written (disk full, read-only); nothing was stored"),
    ))]
pub async fn upload_map(
    State(state): State<AppState>,
    AppJson(upload): AppJson<MapUpload>,
) -> Result<(StatusCode, AppJson<MapInfo>), ApiError> {
    let max_cells = state.config.max_map_cells;
    let store = state.store.clone();
    let info = blocking(move || -> Result<MapInfo, ApiError> {
        let file = format!("uploaded {} map `{}`", upload.source.format(), upload.name);
        let grid = upload.source.decode(&file, max_cells)?;
        let map = store.add_upload(upload, grid)?;
        Ok(describe(&map, unix_now_s()))
    })
    .await??;
    tracing::info!(id = info.id, "map uploaded");
    Ok((StatusCode::CREATED, AppJson(info)))
}

/// Describes one map.
#[utoipa::path(get, path = "/v1/maps/{id}", tag = "maps", params(("id" = String, Path, description = "Map id")),
    responses((status = 200, body = MapInfo), (status = 404, body = ErrorBody)))]
pub async fn describe_map(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<AppJson<MapInfo>, ApiError> {
    let map = state.store.get(&id).ok_or(ApiError::MapNotFound(id))?;
    Ok(AppJson(blocking(move || describe(&map, unix_now_s())).await?))
}

/// Renders one map as a PNG (black occupied, white free, grey unknown; top row = highest y).
#[utoipa::path(get, path = "/v1/maps/{id}/image.png", tag = "maps", params(("id" = String, Path, description = "Map id")),
    responses((status = 200, content_type = "image/png", body = Vec<u8>), (status = 404, body = ErrorBody)))]
pub async fn map_image(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let map = state.store.get(&id).ok_or(ApiError::MapNotFound(id))?;
    let png = blocking(move || crate::map::encode_png(map.map.grid())).await?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// Deletes an uploaded map (bundled maps: 409).
#[utoipa::path(delete, path = "/v1/maps/{id}", tag = "maps", params(("id" = String, Path, description = "Map id")),
    responses((status = 204, description = "Deleted"), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn delete_map(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let store = state.store.clone();
    blocking(move || store.delete(&id)).await??;
    Ok(StatusCode::NO_CONTENT)
}

/// Plans one global path.
#[utoipa::path(post, path = "/v1/plan", tag = "plan", request_body = PlanRequestBody,
    responses(
        (status = 200, body = PlanResponse),
        (status = 400, body = ErrorBody, description = "Malformed body, or a key it does not know (named in the message)"),
        (status = 404, body = ErrorBody, description = "Unknown map"),
        (status = 422, body = ErrorBody, description = "Start or goal outside the map (`start_outside_map`, `goal_outside_map`), on an occupied cell (`start_blocked`, `goal_blocked`), on an unknown cell while `unknown_is_free` is false (`start_unknown`, `goal_unknown`); a goal in a keep-out zone or nearer one than the robot's radius (`goal_in_keep_out`), a start in one with no free point outside the zones it can reach (`start_in_keep_out`; else the path leaves the zone first, `keep_out_exit`); too close to an obstacle (`start_too_close`, `goal_too_close`); a goal the start cannot reach (`goal_unreachable`); with `strict_curvature`, a corner over the curvature limit (`curvature_unmet`); a field out of range (`invalid_request`)"),
        (status = 503, body = ErrorBody, description = "Every planning slot busy"),
        (status = 504, body = ErrorBody, description = "Search limit (expansions or deadline) hit"),
    ))]
pub async fn plan(
    State(state): State<AppState>,
    AppJson(body): AppJson<PlanRequestBody>,
) -> Result<AppJson<PlanResponse>, ApiError> {
    let map = state.store.get(&body.map_id).ok_or_else(|| ApiError::MapNotFound(body.map_id.clone()))?;
    let request = body.to_request(state.plan_limits(body.timeout_ms))?;
    let (plan, revision) = state.run_plan(map, request).await?;
    Ok(AppJson(PlanResponse { map_revision: Some(revision), ..PlanResponse::from(&plan) }))
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "health", responses((status = 200, body = HealthBody)))]
pub async fn healthz() -> AppJson<HealthBody> {
    AppJson(HealthBody::from(HealthStatus::Ok))
}

/// Readiness: maps loaded, the data dir writable, and not shutting down.
#[utoipa::path(get, path = "/readyz", tag = "health",
    responses(
        (status = 200, body = HealthBody, description = "`ready`"),
        (status = 503, body = HealthBody, description = "`shutting_down`, or `storage_unwritable` when a file cannot be written in the data dir"),
    ))]
pub async fn readyz(State(state): State<AppState>) -> Response {
    let unavailable = |status: HealthStatus| {
        (StatusCode::SERVICE_UNAVAILABLE, AppJson(HealthBody::from(status))).into_response()
    };
    if state.shutdown.is_cancelled() {
        return unavailable(HealthStatus::ShuttingDown);
    }
    let store = state.store.clone();
    match blocking(move || store.check_writable()).await {
        Ok(Ok(())) => AppJson(HealthBody::from(HealthStatus::Ready)).into_response(),
        Ok(Err(error)) => {
            tracing::warn!(%error, "the data dir cannot be written");
            unavailable(HealthStatus::StorageUnwritable)
        }
        Err(_) => unavailable(HealthStatus::StorageUnwritable),
    }
}

/// Prometheus metrics, text format 0.0.4.
#[utoipa::path(get, path = "/metrics", tag = "health",
    responses((status = 200, content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<AppState>) -> Response {
    let text = state.metrics.render(state.sessions.len());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text).into_response()
}

/// Planning in the bounded pool.
impl AppState {
    /// The limits of one plan: `timeout_ms` capped by the configuration.
    pub fn plan_limits(&self, timeout_ms: Option<u64>) -> PlanLimits {
        let cap = self.config.plan_timeout();
        let timeout = timeout_ms.map_or(cap, |ms| Duration::from_millis(ms).min(cap));
        PlanLimits { max_expansions: Some(self.config.plan_max_expansions), timeout: Some(timeout) }
    }

    /// Runs one plan on the blocking pool, at most `plan_workers` at once, on the map's
    /// zones in force then ([`MapZones::planning_map`](super::zones::MapZones::planning_map),
    /// built there when they changed); waits for a slot at most `plan_queue_timeout_ms`
    /// (then 503). The plan and the map's revision it ran on.
    pub async fn run_plan(&self, map: Arc<StoredMap>, request: PlanRequest) -> Result<(Plan, u64), ApiError> {
        let started = Instant::now();
        let (result, revision) = self
            .run_blocking_plan(move || {
                let (revision, planning) = map.zones.planning_map(&map.map, unix_now_s());
                (crate::plan::plan(&planning, &request), revision)
            })
            .await?;
        self.metrics.record_plan(&result, started.elapsed());
        Ok((result?, revision))
    }
}

/// Lists open robot sessions.
#[utoipa::path(get, path = "/v1/sessions", tag = "sessions",
    responses((status = 200, body = SessionList), (status = 401, body = ErrorBody)))]
pub async fn list_sessions(State(state): State<AppState>) -> AppJson<SessionList> {
    AppJson(SessionList { sessions: state.sessions.list() })
}

/// Describes one open robot session: what the list shows, and its current global path.
#[utoipa::path(get, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, body = SessionDetail, description = "The session"),
        (status = 404, body = ErrorBody, description = "No open session has the id (`session_not_found`)"),
    ))]
pub async fn describe_session(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<AppJson<SessionDetail>, ApiError> {
    state.sessions.get(&id).map(AppJson).ok_or(ApiError::SessionNotFound(id))
}

/// Ends one robot session (its WebSocket closes with code 1000).
#[utoipa::path(delete, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 204, description = "Ending"), (status = 404, body = ErrorBody)))]
pub async fn end_session(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    if state.sessions.end(&id) { Ok(StatusCode::NO_CONTENT) } else { Err(ApiError::SessionNotFound(id)) }
}

/// Any other path: a JSON 404.
pub async fn no_route(uri: axum::http::Uri) -> ApiError {
    ApiError::NoRoute(uri.path().to_owned())
}

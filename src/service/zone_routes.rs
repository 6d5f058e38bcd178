//! The keep-out zone routes of a map: `POST`, `GET /v1/maps/{id}/zones` and
//! `DELETE /v1/maps/{id}/zones/{zone_id}`. Thin adapters from the wire types to
//! [`MapZones`](super::zones::MapZones); the writes run on the blocking pool.

use axum::extract::{Path, State};
use axum::http::StatusCode;

use super::AppState;
use super::error::{ApiError, AppJson, ErrorBody};
use super::http::blocking;
use super::zones::{ZoneError, unix_now_s};
use crate::map::Polygon;
use crate::wire::{ZoneCreate, ZoneInfo, ZoneList};

impl From<ZoneError> for ApiError {
    fn from(error: ZoneError) -> Self {
        match error {
            ZoneError::Polygon(_) => Self::InvalidZone(error.to_string()),
            ZoneError::TooMany { .. } => Self::TooManyZones(error.to_string()),
            ZoneError::NotFound { .. } => Self::ZoneNotFound(error.to_string()),
            ZoneError::Store(error) => Self::from(error),
        }
    }
}

/// Adds a keep-out zone to a map: from the answer on, every plan on the map avoids it,
/// and every robot session on it replans at its next update when its path crosses it.
#[utoipa::path(post, path = "/v1/maps/{id}/zones", tag = "zones", request_body = ZoneCreate,
    params(("id" = String, Path, description = "Map id")),
    responses(
        (status = 201, body = ZoneInfo, description = "In force and stored"),
        (status = 400, body = ErrorBody, description = "Malformed body, or a key it does not know (named in the message)"),
        (status = 404, body = ErrorBody, description = "Unknown map (`map_not_found`)"),
        (status = 409, body = ErrorBody, description = "The map holds `--max-zones-per-map` zones already (`too_many_zones`)"),
        (status = 422, body = ErrorBody, description = "The polygon (its vertex count, a vertex not finite or beyond 1e6 m, a repeated vertex, crossing edges, no area, off the map), the name or the expiry is invalid (`invalid_zone`, naming which)"),
        (status = 507, body = ErrorBody, description = "The data dir cannot be written; nothing changed"),
    ))]
pub async fn create_zone(
    State(state): State<AppState>,
    Path(id): Path<String>,
    AppJson(body): AppJson<ZoneCreate>,
) -> Result<(StatusCode, AppJson<ZoneInfo>), ApiError> {
    let map = state.store.get(&id).ok_or(ApiError::MapNotFound(id))?;
    let config = &state.config;
    body.check(config.zone_max_expiry_s).map_err(ApiError::InvalidZone)?;
    let polygon = Polygon::try_new(body.vertices(), config.zone_max_vertices)
        .map_err(|e| ApiError::from(ZoneError::Polygon(e)))?;
    let max_zones = config.max_zones_per_map;
    let info = blocking(move || {
        let now_s = unix_now_s();
        let expires_at = body.expires_in_s.map(|s| now_s + s);
        map.zones.add(&map.map, polygon, body.name, expires_at, (max_zones, now_s)).map(|info| (map, info))
    })
    .await?;
    let (map, info) = info?;
    tracing::info!(map = map.id, zone = info.id, revision = info.map_revision, "keep-out zone added");
    Ok((StatusCode::CREATED, AppJson(info)))
}

/// Lists the keep-out zones in force on a map, with its revision.
#[utoipa::path(get, path = "/v1/maps/{id}/zones", tag = "zones",
    params(("id" = String, Path, description = "Map id")),
    responses((status = 200, body = ZoneList), (status = 404, body = ErrorBody, description = "Unknown map")))]
pub async fn list_zones(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<AppJson<ZoneList>, ApiError> {
    let map = state.store.get(&id).ok_or(ApiError::MapNotFound(id))?;
    let (map_id, (map_revision, zones)) =
        blocking(move || (map.id.clone(), map.zones.list(unix_now_s()))).await?;
    Ok(AppJson(ZoneList { map_id, map_revision, zones }))
}

/// Deletes a keep-out zone: from the answer on, no plan avoids it.
#[utoipa::path(delete, path = "/v1/maps/{id}/zones/{zone_id}", tag = "zones",
    params(("id" = String, Path, description = "Map id"), ("zone_id" = String, Path, description = "Zone id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, body = ErrorBody, description = "Unknown map (`map_not_found`) or zone, or a zone that has expired (`zone_not_found`)"),
        (status = 507, body = ErrorBody, description = "The data dir cannot be written; nothing changed"),
    ))]
pub async fn delete_zone(
    State(state): State<AppState>,
    Path((id, zone_id)): Path<(String, String)>,
) -> Result<StatusCode, ApiError> {
    let map = state.store.get(&id).ok_or(ApiError::MapNotFound(id))?;
    let revision =
        blocking(move || map.zones.delete(&zone_id, unix_now_s()).map(|r| (map, zone_id, r))).await?;
    let (map, zone_id, revision) = revision?;
    tracing::info!(map = map.id, zone = zone_id, revision, "keep-out zone deleted");
    Ok(StatusCode::NO_CONTENT)
}

//! The live fleet stream of a map (`GET /v1/maps/{id}/fleet`): a WebSocket that shows a
//! watcher every robot session on the map. [`upgrade`] checks the map, the `rate` and
//! the watcher limits before the 101; [`stream::run`] sends the messages; [`hub`] is the
//! per-map event hub the sessions publish to (through the registry,
//! [`super::session::Sessions`], the one place a session's state changes).
//!
//! Invariants: a watcher never slows a session (publishing never waits for a watcher,
//! and no lock is held across an await); what the service keeps per watcher is bounded
//! (a map's events are one buffer of `fleet_event_buffer` for all its watchers, the
//! robots one latest value, the socket's write buffer `ws_write_buffer_bytes`); at most
//! `fleet_max_watchers_per_map` watchers of a map and `fleet_max_watchers` in all.

pub mod hub;
pub mod peers;
pub mod stream;

use axum::extract::ws::{WebSocket, WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::extract::{Path, RawQuery, State};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;

use super::store::StoredMap;
use super::zones::unix_now_s;
use super::{ApiError, AppState, Config, StartError};
use crate::wire::ZoneInfo;
use crate::wire::fleet::fleet_rate;

pub use hub::{FleetFeed, FleetHub, HubLimits, HubMember, LocalHub, WatchRefused};
pub use peers::{FleetBus, FleetMember, LocalFleets, PEER_RANGE_M};

/// Largest message a watcher may send, bytes (it sends none; anything closes the stream).
const WATCHER_MAX_MESSAGE_BYTES: usize = 4 << 10;

/// The most events a map's channel may be configured to retain.
pub const MAX_EVENT_BUFFER: usize = 1 << 16;

/// The revision and the zones in force of `map` now, as `snapshot` and `zones` carry them.
pub fn map_layers(map: &StoredMap) -> (u64, Vec<ZoneInfo>) {
    map.zones.list(unix_now_s())
}

/// The hub's limits in `config`.
pub fn hub_limits(config: &Config) -> HubLimits {
    HubLimits {
        max_watchers: config.fleet_max_watchers,
        max_watchers_per_map: config.fleet_max_watchers_per_map,
        event_buffer: config.fleet_event_buffer,
    }
}

/// The longest `obstacle_ttl_s`, seconds (an hour: a remembered obstacle longer than that
/// is a map change, for a keep-out zone).
pub const MAX_OBSTACLE_TTL_S: f64 = 3600.0;

/// Checks the fleet's configuration: the event buffer within [1, [`MAX_EVENT_BUFFER`]], the
/// obstacles' time to live within (0, [`MAX_OBSTACLE_TTL_S`]].
pub fn check(config: &Config) -> Result<(), StartError> {
    let n = config.fleet_event_buffer;
    if !(1..=MAX_EVENT_BUFFER).contains(&n) {
        return Err(StartError::Config(format!(
            "fleet_event_buffer must lie in [1, {MAX_EVENT_BUFFER}], got {n}"
        )));
    }
    let ttl = config.obstacle_ttl_s;
    if !(ttl > 0.0 && ttl <= MAX_OBSTACLE_TTL_S) {
        return Err(StartError::Config(format!(
            "obstacle_ttl_s must lie in (0, {MAX_OBSTACLE_TTL_S}] seconds, got {ttl}"
        )));
    }
    Ok(())
}

/// `GET /v1/maps/{id}/fleet`: upgrades to the map's fleet stream.
#[utoipa::path(get, path = "/v1/maps/{id}/fleet", tag = "fleet", operation_id = "fleet_stream",
    description = include_str!("fleet_stream.md"),
    params(
        ("id" = String, Path, description = "Map id"),
        ("rate" = Option<f64>, Query, minimum = 0.1, maximum = 20.0,
         description = "Most `robots` messages per second, Hz (default 5)"),
    ),
    responses(
        (status = 101, description = "Switching protocols: the stream runs over the WebSocket"),
        (status = 400, body = super::error::ErrorBody, description = "A bad `rate`, another query parameter (`bad_request`, naming it), or not a WebSocket upgrade request"),
        (status = 404, body = super::error::ErrorBody, description = "Unknown map (`map_not_found`)"),
        (status = 426, body = super::error::ErrorBody, description = "Upgrade to WebSocket required (`upgrade_required`)"),
        (status = 503, body = super::error::ErrorBody, description = "Too many watchers of the map or in all, or shutting down (`overloaded`)"),
    ))]
pub async fn upgrade(
    State(state): State<AppState>,
    Path(id): Path<String>,
    RawQuery(query): RawQuery,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let Some(map) = state.store.get(&id) else {
        return ApiError::MapNotFound(id).into_response();
    };
    let rate_hz = match fleet_rate(query.as_deref()) {
        Ok(rate_hz) => rate_hz,
        Err(message) => return ApiError::BadRequest(message).into_response(),
    };
    let ws = match ws {
        Ok(ws) => ws,
        Err(rejection) => return rejection.into_response(),
    };
    if state.shutdown.is_cancelled() {
        return ApiError::Overloaded("the service is shutting down".into()).into_response();
    }
    let feed = match state.hub.watch(&id) {
        Ok(feed) => feed,
        Err(refused) => return ApiError::Overloaded(refused.to_string()).into_response(),
    };
    // Tracked so that shutdown waits for the stream's close frame.
    let token = state.tasks.token();
    ws.max_message_size(WATCHER_MAX_MESSAGE_BYTES)
        .max_frame_size(WATCHER_MAX_MESSAGE_BYTES)
        .read_buffer_size(super::ws::WS_READ_BUFFER_BYTES)
        .max_write_buffer_size(state.config.ws_write_buffer_bytes)
        .write_buffer_size(0)
        .on_upgrade(move |socket: WebSocket| async move {
            let _token = token;
            let (sink, stream) = socket.split();
            stream::run(&state, &map, feed, rate_hz, sink, stream).await;
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_obstacles_time_to_live_must_be_positive_and_at_most_an_hour() {
        let mut config = Config::for_tests();
        assert!(check(&config).is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, MAX_OBSTACLE_TTL_S + 1.0] {
            config.obstacle_ttl_s = bad;
            let Err(StartError::Config(message)) = check(&config) else { panic!("{bad} accepted") };
            assert!(message.contains("obstacle_ttl_s"), "{message}");
        }
        config.obstacle_ttl_s = MAX_OBSTACLE_TTL_S;
        assert!(check(&config).is_ok());
    }
}

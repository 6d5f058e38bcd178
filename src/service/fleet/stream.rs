//! One watcher's fleet stream, from the snapshot to the close frame. Generic over
//! `Sink` / `Stream`, like the session socket.
//!
//! The loop waits for the first of: shutdown (close 1001), a map event (sent as it
//! comes; a lag is answered with a fresh snapshot), a change of the robots' state (sent
//! once the watcher's period since the last `robots` or snapshot has passed, so at most
//! `rate` times a second and only when something changed), or a message from the
//! watcher (a close ends the stream; text or binary closes it with 1003). Events come
//! before states, so a watcher sees a session's `path` before the `robots` that show it.
//! Once a period the loop also looks at the map's zones (two atomic reads) and sends
//! `zones` when they changed since what the watcher was last sent (an add, a delete or
//! an expiry), so a watcher learns of a change within one period.

use std::time::Duration;

use axum::extract::ws::{Message, close_code};
use futures_util::{Sink, Stream, StreamExt};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::Instant;

use super::FleetFeed;
use super::map_layers;
use crate::service::AppState;
use crate::service::store::StoredMap;
use crate::service::ws::{close_connection, send};
use crate::service::zones::unix_now_s;
use crate::wire::FleetMessage;

/// A close frame: its code and reason.
type Close = Option<(u16, &'static str)>;

/// Runs one watcher's stream on `feed` at most at `rate_hz` `robots` messages a second,
/// then closes the connection.
pub async fn run<W, R, E>(
    state: &AppState,
    map: &StoredMap,
    feed: FleetFeed,
    rate_hz: f64,
    mut sink: W,
    mut stream: R,
) where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send,
{
    let timeout = Duration::from_millis(state.config.ws_write_timeout_ms);
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let close = serve(state, map, feed, period, timeout, &mut sink, &mut stream).await;
    close_connection(&mut sink, &mut stream, close, timeout).await;
}

async fn serve<W, R, E>(
    state: &AppState,
    map: &StoredMap,
    mut feed: FleetFeed,
    period: Duration,
    timeout: Duration,
    sink: &mut W,
    stream: &mut R,
) -> Close
where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send,
{
    let mut revision = 0;
    let snapshot = |feed: &mut FleetFeed, revision: &mut u64| {
        let (now, zones) = map_layers(map);
        *revision = now;
        feed.snapshot(now, zones)
    };
    if !send(sink, &snapshot(&mut feed, &mut revision), timeout).await {
        return None;
    }
    let mut next_robots = Instant::now() + period;
    let mut next_zones = Instant::now() + period;
    let mut changed = false;
    loop {
        tokio::select! {
            biased;
            () = state.shutdown.cancelled() => return Some((close_code::AWAY, "server shutting down")),
            event = feed.events.recv() => {
                let sent = match event {
                    Ok(message) => send(sink, message.as_ref(), timeout).await,
                    Err(RecvError::Lagged(_)) => {
                        feed.resync();
                        changed = false;
                        next_robots = Instant::now() + period;
                        send(sink, &snapshot(&mut feed, &mut revision), timeout).await
                    }
                    Err(RecvError::Closed) => return Some((close_code::ERROR, "the fleet hub closed")),
                };
                if !sent {
                    return None;
                }
            }
            seen = feed.robots.changed(), if !changed => {
                if seen.is_err() {
                    return Some((close_code::ERROR, "the fleet hub closed"));
                }
                changed = true;
            }
            () = tokio::time::sleep_until(next_robots), if changed => {
                changed = false;
                next_robots = Instant::now() + period;
                if !send(sink, &feed.robots(), timeout).await {
                    return None;
                }
            }
            () = tokio::time::sleep_until(next_zones) => {
                next_zones = Instant::now() + period;
                if map.zones.changed_since(revision, unix_now_s()) {
                    let zones;
                    (revision, zones) = map_layers(map);
                    if !send(sink, &FleetMessage::Zones { map_revision: revision, zones }, timeout).await {
                        return None;
                    }
                }
            }
            message = stream.next() => match message {
                None | Some(Err(_) | Ok(Message::Close(_))) => return None,
                Some(Ok(Message::Text(_) | Message::Binary(_))) => {
                    return Some((close_code::UNSUPPORTED, "the fleet stream takes no messages"));
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
            },
        }
    }
}

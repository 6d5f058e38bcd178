//! The accept loop: a cap on open HTTP connections, a deadline for a request's headers,
//! TCP_NODELAY, and a graceful stop.
//!
//! `axum::serve` has neither a connection cap nor a header-read timeout (hyper's timeout
//! needs a timer that axum does not give it), so a client that opens connections and never
//! finishes its headers could hold file descriptors for ever. This loop serves the same
//! `Router` through hyper-util's connection builder with both.
//!
//! Invariants: at most `max_connections` HTTP connections are served at once; one over the
//! cap is answered `503` with the JSON error body and closed. A connection upgraded to a
//! WebSocket leaves the count when the upgrade completes (sessions have their own cap).

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::extract::Request;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::ServiceExt;

use super::error::{ErrorBody, ErrorCode};

/// The limits of the accept loop, from the configuration.
#[derive(Clone, Copy, Debug)]
pub struct ConnectionLimits {
    /// HTTP connections served at once.
    pub max_connections: usize,
    /// Longest time from a connection's first byte to the end of a request's headers.
    pub header_read_timeout: Duration,
}

/// How long a refused connection may take to receive its 503.
const REFUSAL_WRITE_TIMEOUT: Duration = Duration::from_secs(1);

/// Serves `app` on `listener` until `shutdown` is cancelled. Returns the tracker of the
/// connections still open: each has been asked to finish its request and close.
pub async fn accept(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    shutdown: CancellationToken,
) -> TaskTracker {
    let connections = TaskTracker::new();
    let slots = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    let mut builder = http1::Builder::new();
    builder.timer(TokioTimer::new()).header_read_timeout(limits.header_read_timeout);
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = shutdown.cancelled() => break,
        };
        let tcp = match accepted {
            Ok((tcp, _remote)) => tcp,
            Err(error) => {
                // Out of file descriptors, or a connection reset before accept: wait a
                // little rather than spin.
                tracing::warn!(%error, "accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        // A command is a small write, and Nagle's algorithm would hold it until the
        // previous segment is acknowledged, which a client's delayed ACK makes up to 40 ms.
        if let Err(error) = tcp.set_nodelay(true) {
            tracing::debug!(%error, "could not set TCP_NODELAY");
        }
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            connections.spawn(refuse(tcp, limits.max_connections));
            continue;
        };
        let service =
            TowerToHyperService::new(app.clone().map_request(|r: Request<Incoming>| r.map(Body::new)));
        let connection = builder.serve_connection(TokioIo::new(tcp), service).with_upgrades();
        let shutdown = shutdown.clone();
        connections.spawn(async move {
            let mut connection = std::pin::pin!(connection);
            let result = tokio::select! {
                result = connection.as_mut() => result,
                () = shutdown.cancelled() => {
                    connection.as_mut().graceful_shutdown();
                    connection.await
                }
            };
            if let Err(error) = result {
                tracing::debug!(%error, "connection ended with an error");
            }
            drop(permit);
        });
    }
    connections.close();
    connections
}

/// Answers a connection over the cap with a 503 and the JSON error body, then closes it.
async fn refuse(mut tcp: TcpStream, max_connections: usize) {
    let body = ErrorBody::new(
        ErrorCode::Overloaded,
        format!("{max_connections} connections are open, the limit; retry later"),
    );
    let body = serde_json::to_string(&body).unwrap_or_default();
    let response = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\
         retry-after: 1\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(REFUSAL_WRITE_TIMEOUT, async {
        tcp.write_all(response.as_bytes()).await?;
        tcp.shutdown().await
    })
    .await;
}

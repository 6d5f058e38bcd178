//! The networked service: REST maps and plans, WebSocket robot sessions, OpenAPI, metrics.
//!
//! A thin layer over the pure core in [`crate::map`], [`crate::plan`] and [`crate::local`]:
//! the only module that knows HTTP, WebSocket and JSON. [`router`] builds the finished
//! `Router` (tests call it directly); [`start`] binds and serves it with graceful
//! shutdown; [`run`] is what `fusion-nav serve` does.
//!
//! Invariants: planning runs on the blocking pool (REST plans at most `plan_workers` at
//! once; the starts, goals and replans of robot sessions at most `session_plan_workers` at
//! once, in slots of their own, so REST plans never delay a robot); the rest of a control
//! step runs inline on the async worker and never searches; the concurrency limit is one
//! semaphore shared by every connection; every WebSocket connection holds one of
//! `max_sessions` session slots from its upgrade on; shutdown waits at most the grace
//! period in all for requests and WebSocket sessions (which each send a close frame), and
//! [`run`] ends the process then, even with blocking work still running.

pub mod config;
pub mod error;
pub mod fleet;
pub mod http;
mod listener;
pub mod metrics;
mod middleware;
pub mod openapi;
pub mod protocol;
pub mod session;
mod steps;
pub mod store;
pub mod validate;
pub mod ws;
mod zone_routes;
pub mod zones;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::routing::{delete, get, post};
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

pub use config::{Config, LogFormat};
pub use error::{ApiError, AppJson};

use metrics::Metrics;
use session::{ControllerFactory, Sessions};
use store::{MapStore, StoreError};

/// Why the service could not start or serve.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The map store could not be opened.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A configuration value is unusable.
    #[error("configuration: {0}")]
    Config(String),
    /// The runtime or the server failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Everything the handlers share. Cheap to clone.
#[derive(Clone)]
pub struct AppState {
    /// The configuration.
    pub config: Arc<Config>,
    /// The maps.
    pub store: Arc<MapStore>,
    /// Open robot sessions.
    pub sessions: Arc<Sessions>,
    /// The per-map event hub of the fleet streams, which the sessions publish to.
    pub hub: Arc<dyn fleet::FleetHub>,
    /// Counters for `/metrics`.
    pub metrics: Arc<Metrics>,
    /// Builds each session's controller.
    pub controllers: ControllerFactory,
    /// Planning slots of REST plans: at most `plan_workers` plans at once.
    pub plan_slots: Arc<Semaphore>,
    /// Planning slots of robot sessions (starts, goals, the replans of control steps): at
    /// most `session_plan_workers` at once, never taken by a REST plan.
    pub session_plan_slots: Arc<Semaphore>,
    /// Session slots: `max_sessions` permits, one held by every WebSocket connection from
    /// its upgrade to its end (started or not).
    pub session_slots: Arc<Semaphore>,
    /// Request slots under /v1: one semaphore for every connection.
    pub request_slots: Arc<Semaphore>,
    /// Cancelled when the service shuts down.
    pub shutdown: CancellationToken,
    /// WebSocket sessions, awaited at shutdown.
    pub tasks: TaskTracker,
    /// The robots of each map, which the sessions share.
    pub fleet: Arc<dyn fleet::FleetBus>,
}

impl std::fmt::Debug for AppState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AppState").field("config", &self.config).finish_non_exhaustive()
    }
}

impl AppState {
    /// Opens the map store (blocking I/O) and builds the state.
    pub fn new(config: Config) -> Result<Self, StartError> {
        let store = MapStore::open(&config.maps_dir, &config.data_dir)?;
        fleet::check(&config)?;
        let hub: Arc<dyn fleet::FleetHub> = Arc::new(fleet::LocalHub::new(fleet::hub_limits(&config)));
        let fleets = Arc::new(fleet::LocalFleets::with_obstacle_ttl(config.obstacle_ttl_s));
        Ok(Self {
            plan_slots: Arc::new(Semaphore::new(config.plan_workers.max(1))),
            session_plan_slots: Arc::new(Semaphore::new(config.session_plan_workers.max(1))),
            session_slots: Arc::new(Semaphore::new(config.max_sessions)),
            request_slots: Arc::new(Semaphore::new(config.max_concurrent_requests.max(1))),
            config: Arc::new(config),
            store: Arc::new(store),
            sessions: Arc::new(Sessions::new(hub.clone())),
            hub,
            metrics: Arc::new(Metrics::default()),
            controllers: session::default_factory(),
            shutdown: CancellationToken::new(),
            tasks: TaskTracker::new(),
            fleet: fleets,
        })
    }

    /// The same state with another controller factory (tests, embedding).
    pub fn with_controllers(mut self, controllers: ControllerFactory) -> Self {
        self.controllers = controllers;
        self
    }

    /// The same state with another fleet hub (one carried by a message broker), before any
    /// session has started: the registry publishes to it.
    pub fn with_hub(mut self, hub: Arc<dyn fleet::FleetHub>) -> Self {
        self.sessions = Arc::new(Sessions::new(hub.clone()));
        self.hub = hub;
        self
    }

    /// The WebSocket limits of the configuration.
    pub fn session_limits(&self) -> ws::SessionLimits {
        let c = &self.config;
        ws::SessionLimits {
            max_message_bytes: c.ws_max_message_bytes,
            messages_per_s: c.ws_max_messages_per_s,
            burst: c.ws_burst,
            idle: Duration::from_millis(c.ws_idle_timeout_ms),
            write_timeout: Duration::from_millis(c.ws_write_timeout_ms),
            default_dt_s: c.ws_control_period_ms as f64 / 1000.0,
            caps: validate::UpdateCaps {
                max_points: c.ws_max_points,
                max_tracks: c.ws_max_tracks,
                max_track_id_bytes: c.ws_max_track_id_bytes,
            },
            replan_wait: Duration::from_millis(c.session_replan_wait_ms),
        }
    }

    /// Runs a REST plan on the blocking pool in a planning slot (waiting for one at most
    /// `plan_queue_timeout_ms`, then 503).
    pub async fn run_blocking_plan<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        self.run_in_slot(&self.plan_slots, work).await
    }

    /// Runs a session's plan (a start or a goal) on the blocking pool in a session planning
    /// slot, waiting for one at most `plan_queue_timeout_ms` (then `overloaded`). REST
    /// plans never hold these slots, so they cannot delay it.
    pub async fn run_session_plan<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        self.run_in_slot(&self.session_plan_slots, work).await
    }

    async fn run_in_slot<T: Send + 'static>(
        &self,
        slots: &Arc<Semaphore>,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        let wait = Duration::from_millis(self.config.plan_queue_timeout_ms);
        let permit = tokio::time::timeout(wait, slots.clone().acquire_owned())
            .await
            .map_err(|_| ApiError::Overloaded("every planning slot is busy; retry later".into()))?
            .map_err(|_| ApiError::Overloaded("the service is shutting down".into()))?;
        http::blocking(move || {
            let _permit = permit;
            work()
        })
        .await
    }
}

/// The finished application: every route, every middleware, the state applied.
pub fn router(state: AppState) -> Router {
    let config = state.config.clone();
    let v1 = Router::new()
        .route(
            "/maps",
            post(http::upload_map)
                .layer(DefaultBodyLimit::max(config.map_body_limit_bytes))
                .get(http::list_maps),
        )
        .route("/maps/{id}", get(http::describe_map).delete(http::delete_map))
        .route("/maps/{id}/image.png", get(http::map_image))
        .route("/maps/{id}/zones", post(zone_routes::create_zone).get(zone_routes::list_zones))
        .route("/maps/{id}/zones/{zone_id}", delete(zone_routes::delete_zone))
        .route("/maps/{id}/fleet", get(fleet::upgrade))
        .route("/plan", post(http::plan))
        .route("/sessions", get(http::list_sessions))
        .route("/sessions/{id}", get(http::describe_session).delete(http::end_session))
        .route("/sessions/ws", get(ws::upgrade))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::timeout))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::shed))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::auth));
    let app = Router::new()
        .nest("/v1", v1)
        .route("/healthz", get(http::healthz))
        .route("/readyz", get(http::readyz))
        .route("/metrics", get(http::metrics))
        .fallback(http::no_route)
        .layer(DefaultBodyLimit::max(config.body_limit_bytes))
        .with_state(state.clone())
        .merge(openapi::docs());
    outer_layers(app, &state)
}

/// Wraps `app` in the layers every response of the service passes through, outermost
/// first: panic catching (a panic becomes a JSON 500 with a generic body), request ids,
/// tracing, metrics, the URI limit, JSON bodies for every error, CORS. [`router`] applies
/// exactly these to its routes; it is public so a test can wrap a router of its own (a
/// handler that panics on purpose, which the service has none of) in the same layers.
pub fn outer_layers(app: Router, state: &AppState) -> Router {
    middleware::outer(app, state)
}

/// A running server.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    state: AppState,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Server {
    /// The bound address (useful with port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The shared state.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Starts a graceful shutdown.
    pub fn shutdown(&self) {
        self.state.shutdown.cancel();
    }

    /// Waits until the server has stopped (after [`Server::shutdown`]).
    pub async fn stopped(self) -> std::io::Result<()> {
        self.task.await.map_err(std::io::Error::other)?
    }
}

/// Binds `config.addr` and serves in a background task.
pub async fn start(state: AppState) -> Result<Server, StartError> {
    let addr = state.config.addr;
    let listener =
        tokio::net::TcpListener::bind(addr).await.map_err(|source| StartError::Bind { addr, source })?;
    let addr = listener.local_addr()?;
    middleware::check(&state.config)?;
    let task = tokio::spawn(serve(listener, state.clone()));
    tracing::info!(%addr, maps = state.store.list().len(), "fusion-nav listening");
    Ok(Server { addr, state, task })
}

/// Serves until `state.shutdown` is cancelled, then stops accepting, lets in-flight
/// requests finish and waits for the WebSocket sessions to close, all within one deadline
/// of `shutdown_grace_ms`.
pub async fn serve(listener: tokio::net::TcpListener, state: AppState) -> std::io::Result<()> {
    let grace = Duration::from_millis(state.config.shutdown_grace_ms);
    let limits = listener::ConnectionLimits {
        max_connections: state.config.max_connections,
        header_read_timeout: Duration::from_millis(state.config.header_read_timeout_ms),
    };
    let connections = listener::accept(listener, router(state.clone()), limits, state.shutdown.clone()).await;
    // One deadline for the requests and the sessions together: the whole shutdown takes
    // at most the grace period.
    let deadline = tokio::time::Instant::now() + grace;
    if tokio::time::timeout_at(deadline, connections.wait()).await.is_err() {
        tracing::warn!("in-flight requests still running after the shutdown grace period");
    }
    state.tasks.close();
    if tokio::time::timeout_at(deadline, state.tasks.wait()).await.is_err() {
        tracing::warn!("sessions still open after the shutdown grace period");
    }
    tracing::info!("fusion-nav stopped");
    Ok(())
}

/// Installs the global tracing subscriber (`RUST_LOG` filters; default `info`).
pub fn init_tracing(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Human => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// What `fusion-nav serve` does: build the runtime, start, wait for SIGTERM or Ctrl-C,
/// shut down gracefully.
pub fn run(config: Config) -> Result<(), StartError> {
    let mut runtime = tokio::runtime::Builder::new_multi_thread();
    runtime.enable_all().max_blocking_threads(config.blocking_threads.max(1));
    if config.worker_threads > 0 {
        runtime.worker_threads(config.worker_threads);
    }
    let runtime = runtime.build()?;
    let grace = Duration::from_millis(config.shutdown_grace_ms);
    let served = runtime.block_on(async move {
        let state = AppState::new(config)?;
        let server = start(state).await?;
        wait_for_signal().await;
        let signalled = std::time::Instant::now();
        tracing::info!("shutting down");
        server.shutdown();
        server.stopped().await?;
        Ok(signalled)
    });
    // Dropping the runtime would wait for every blocking task (a plan, a control step's
    // replan) however long it runs; the process ends within the grace period instead.
    let left = served.as_ref().map_or(Duration::ZERO, |signalled| grace.saturating_sub(signalled.elapsed()));
    runtime.shutdown_timeout(left);
    served.map(|_| ())
}

async fn wait_for_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}

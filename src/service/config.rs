//! The service's configuration: one struct, filled from command-line flags and
//! `FUSION_NAV_*` environment variables, or built in code by tests.
//!
//! Every limit the service enforces is a field here; handlers contain no magic numbers.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, ValueEnum};

/// How log lines are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Human,
    /// One JSON object per line.
    Json,
}

/// Everything `fusion-nav serve` can be told.
#[derive(Clone, Debug, Args, serde::Serialize)]
pub struct Config {
    /// Address to listen on.
    #[arg(long, env = "FUSION_NAV_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Folder of bundled maps, loaded read-only at start (id = file stem).
    #[arg(long, env = "FUSION_NAV_MAPS_DIR", default_value = "maps")]
    pub maps_dir: PathBuf,
    /// Folder where uploaded maps are stored (created if missing).
    #[arg(long, env = "FUSION_NAV_DATA_DIR", default_value = "data")]
    pub data_dir: PathBuf,
    /// Bearer token required on /v1 and the WebSocket upgrade; none means no auth.
    #[arg(long, env = "FUSION_NAV_API_TOKEN", hide_env_values = true)]
    #[serde(skip_serializing)]
    pub api_token: Option<String>,
    /// Log line format.
    #[arg(long, env = "FUSION_NAV_LOG_FORMAT", value_enum, default_value = "human")]
    pub log_format: LogFormat,
    /// Origins allowed by CORS (comma-separated; `*` allows any; empty allows none).
    #[arg(long, env = "FUSION_NAV_CORS_ORIGINS", value_delimiter = ',')]
    pub cors_origins: Vec<String>,
    /// Request timeout, milliseconds (answered with 504).
    #[arg(long, env = "FUSION_NAV_REQUEST_TIMEOUT_MS", default_value_t = 30_000)]
    pub request_timeout_ms: u64,
    /// Largest request body, bytes (map uploads have their own limit).
    #[arg(long, env = "FUSION_NAV_BODY_LIMIT_BYTES", default_value_t = 1 << 20)]
    pub body_limit_bytes: usize,
    /// Largest map upload body, bytes.
    #[arg(long, env = "FUSION_NAV_MAP_BODY_LIMIT_BYTES", default_value_t = 64 << 20)]
    pub map_body_limit_bytes: usize,
    /// Largest map, in cells (width x height), checked after parsing (413 beyond).
    #[arg(long, env = "FUSION_NAV_MAX_MAP_CELLS", default_value_t = 4096 * 4096)]
    pub max_map_cells: usize,
    /// Most keep-out zones one map may hold at once (one more: 409 `too_many_zones`).
    #[arg(long, env = "FUSION_NAV_MAX_ZONES_PER_MAP", default_value_t = 64)]
    pub max_zones_per_map: usize,
    /// Most vertices of one keep-out zone's polygon (422 `invalid_zone` beyond).
    #[arg(long, env = "FUSION_NAV_ZONE_MAX_VERTICES", default_value_t = 128)]
    pub zone_max_vertices: usize,
    /// Longest `expires_in_s` of a keep-out zone, seconds (the shortest is 1).
    #[arg(long, env = "FUSION_NAV_ZONE_MAX_EXPIRY_S", default_value_t = 2_592_000.0)]
    pub zone_max_expiry_s: f64,
    /// HTTP connections open at once; one more is answered 503 and closed. A connection
    /// upgraded to a WebSocket session leaves this count (sessions: `max_sessions`).
    #[arg(long, env = "FUSION_NAV_MAX_CONNECTIONS", default_value_t = 4_096)]
    pub max_connections: usize,
    /// Longest time a client may take to send a request's headers, milliseconds (then the
    /// connection is closed).
    #[arg(long, env = "FUSION_NAV_HEADER_READ_TIMEOUT_MS", default_value_t = 10_000)]
    pub header_read_timeout_ms: u64,
    /// Longest request target (path and query), bytes; longer is answered 414.
    #[arg(long, env = "FUSION_NAV_MAX_URI_BYTES", default_value_t = 8 << 10)]
    pub max_uri_bytes: usize,
    /// Requests under /v1 handled at once; more are shed with 503.
    #[arg(long, env = "FUSION_NAV_MAX_CONCURRENT_REQUESTS", default_value_t = 512)]
    pub max_concurrent_requests: usize,
    /// Global plans computed at once (the bounded planning pool).
    #[arg(long, env = "FUSION_NAV_PLAN_WORKERS", default_value_t = 2)]
    pub plan_workers: usize,
    /// How long a plan may wait for a planning slot before 503, milliseconds.
    #[arg(long, env = "FUSION_NAV_PLAN_QUEUE_TIMEOUT_MS", default_value_t = 5_000)]
    pub plan_queue_timeout_ms: u64,
    /// Largest planner deadline, milliseconds (a request's timeout_ms is capped by it).
    #[arg(long, env = "FUSION_NAV_PLAN_TIMEOUT_MS", default_value_t = 10_000)]
    pub plan_timeout_ms: u64,
    /// Largest number of nodes one search may expand.
    #[arg(long, env = "FUSION_NAV_PLAN_MAX_EXPANSIONS", default_value_t = 20_000_000)]
    pub plan_max_expansions: usize,
    /// Threads of the blocking pool that runs plans and the control steps that replan.
    #[arg(long, env = "FUSION_NAV_BLOCKING_THREADS", default_value_t = 64)]
    pub blocking_threads: usize,
    /// Worker threads of the async runtime (0: one per core).
    #[arg(long, env = "FUSION_NAV_WORKER_THREADS", default_value_t = 0)]
    pub worker_threads: usize,
    /// Plans of robot sessions computed at once (starts, goals and the replans of control
    /// steps), a share of the planning workers of their own: REST plans never delay them.
    #[arg(long, env = "FUSION_NAV_SESSION_PLAN_WORKERS", default_value_t = 2)]
    pub session_plan_workers: usize,
    /// How long a control step's replan may wait for a session planning slot before the
    /// step is answered without it (the old path; the replan is retried next update),
    /// milliseconds.
    #[arg(long, env = "FUSION_NAV_SESSION_REPLAN_WAIT_MS", default_value_t = 200)]
    pub session_replan_wait_ms: u64,
    /// Robot sessions open at once, counting connections that have not sent `start` yet;
    /// more upgrades are refused with 503.
    #[arg(long, env = "FUSION_NAV_MAX_SESSIONS", default_value_t = 2_000)]
    pub max_sessions: usize,
    /// Most obstacle points in one update (more: `invalid_message`).
    #[arg(long, env = "FUSION_NAV_WS_MAX_POINTS", default_value_t = 2_048)]
    pub ws_max_points: usize,
    /// Most tracks in one update (more: `invalid_message`).
    #[arg(long, env = "FUSION_NAV_WS_MAX_TRACKS", default_value_t = 64)]
    pub ws_max_tracks: usize,
    /// Longest track id, bytes (longer: `invalid_message`).
    #[arg(long, env = "FUSION_NAV_WS_MAX_TRACK_ID_BYTES", default_value_t = 64)]
    pub ws_max_track_id_bytes: usize,
    /// Largest WebSocket message, bytes (larger: close 1009).
    #[arg(long, env = "FUSION_NAV_WS_MAX_MESSAGE_BYTES", default_value_t = 256 << 10)]
    pub ws_max_message_bytes: usize,
    /// Sustained WebSocket messages per second per session (more: close 1008). Robots send
    /// 10-50 Hz; the default leaves room for simulators running faster than real time.
    #[arg(long, env = "FUSION_NAV_WS_MAX_MESSAGES_PER_S", default_value_t = 1000.0)]
    pub ws_max_messages_per_s: f64,
    /// Burst of WebSocket messages allowed above the sustained rate.
    #[arg(long, env = "FUSION_NAV_WS_BURST", default_value_t = 2000.0)]
    pub ws_burst: f64,
    /// Milliseconds of silence after which a session is closed (close 1001).
    #[arg(long, env = "FUSION_NAV_WS_IDLE_TIMEOUT_MS", default_value_t = 60_000)]
    pub ws_idle_timeout_ms: u64,
    /// Largest WebSocket write buffer, bytes (a client that stops reading is dropped).
    #[arg(long, env = "FUSION_NAV_WS_WRITE_BUFFER_BYTES", default_value_t = 1 << 20)]
    pub ws_write_buffer_bytes: usize,
    /// Longest wait to hand one message to a slow client, milliseconds.
    #[arg(long, env = "FUSION_NAV_WS_WRITE_TIMEOUT_MS", default_value_t = 5_000)]
    pub ws_write_timeout_ms: u64,
    /// Control period assumed when an update carries no `dt`, milliseconds.
    #[arg(long, env = "FUSION_NAV_WS_CONTROL_PERIOD_MS", default_value_t = 100)]
    pub ws_control_period_ms: u64,
    /// Fleet stream watchers (`GET /v1/maps/{id}/fleet`) at once in all; one more is
    /// refused with 503.
    #[arg(long, env = "FUSION_NAV_FLEET_MAX_WATCHERS", default_value_t = 256)]
    pub fleet_max_watchers: usize,
    /// Fleet stream watchers of one map at once; one more is refused with 503.
    #[arg(long, env = "FUSION_NAV_FLEET_MAX_WATCHERS_PER_MAP", default_value_t = 16)]
    pub fleet_max_watchers_per_map: usize,
    /// Events (`path`, `ended`) a map's fleet stream keeps for all its watchers together,
    /// 1 to 65536; a watcher further behind gets a fresh snapshot instead.
    #[arg(long, env = "FUSION_NAV_FLEET_EVENT_BUFFER", default_value_t = 64)]
    pub fleet_event_buffer: usize,
    /// How long an obstacle sensed off the map is remembered unseen, by its robot and by
    /// the other robots of its map, unless a sensed ray sees through it first, seconds;
    /// above 0, at most 3600.
    #[arg(long, env = "FUSION_NAV_OBSTACLE_TTL_S", default_value_t = 30.0)]
    pub obstacle_ttl_s: f64,
    /// How long shutdown waits for in-flight requests and sessions, milliseconds.
    #[arg(long, env = "FUSION_NAV_SHUTDOWN_GRACE_MS", default_value_t = 10_000)]
    pub shutdown_grace_ms: u64,
}

#[derive(Parser)]
struct Defaults {
    #[command(flatten)]
    config: Config,
}

impl Default for Config {
    /// The defaults of the flags (environment variables still apply).
    fn default() -> Self {
        Defaults::parse_from(["fusion-nav"]).config
    }
}

impl Config {
    /// A configuration for tests: port 0 on loopback, a fresh empty data dir under the
    /// system temp dir, the repository's `maps/`, no auth, small limits.
    pub fn for_tests() -> Self {
        static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let data_dir = std::env::temp_dir().join(format!(
            "fusion-nav-test-{}-{}-{n}",
            std::process::id(),
            unique_suffix()
        ));
        Self {
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
            maps_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("maps"),
            data_dir,
            api_token: None,
            log_format: LogFormat::Human,
            cors_origins: Vec::new(),
            request_timeout_ms: 30_000,
            body_limit_bytes: 1 << 20,
            map_body_limit_bytes: 16 << 20,
            max_map_cells: 4096 * 4096,
            max_zones_per_map: 64,
            zone_max_vertices: 128,
            zone_max_expiry_s: 2_592_000.0,
            max_connections: 1_024,
            header_read_timeout_ms: 10_000,
            max_uri_bytes: 8 << 10,
            max_concurrent_requests: 256,
            plan_workers: 2,
            plan_queue_timeout_ms: 5_000,
            plan_timeout_ms: 10_000,
            plan_max_expansions: 20_000_000,
            blocking_threads: 64,
            worker_threads: 0,
            session_plan_workers: 2,
            session_replan_wait_ms: 200,
            max_sessions: 1_000,
            ws_max_points: 2_048,
            ws_max_tracks: 64,
            ws_max_track_id_bytes: 64,
            ws_max_message_bytes: 256 << 10,
            ws_max_messages_per_s: 1000.0,
            ws_burst: 2000.0,
            ws_idle_timeout_ms: 60_000,
            ws_write_buffer_bytes: 1 << 20,
            ws_write_timeout_ms: 5_000,
            ws_control_period_ms: 100,
            fleet_max_watchers: 64,
            fleet_max_watchers_per_map: 8,
            fleet_event_buffer: 64,
            obstacle_ttl_s: 30.0,
            shutdown_grace_ms: 5_000,
        }
    }

    /// The request timeout.
    pub fn request_timeout(&self) -> Duration {
        Duration::from_millis(self.request_timeout_ms)
    }

    /// The largest planner deadline.
    pub fn plan_timeout(&self) -> Duration {
        Duration::from_millis(self.plan_timeout_ms)
    }
}

/// A suffix that differs between runs of the test binary.
fn unique_suffix() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0)
}

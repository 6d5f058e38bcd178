//! The JSON contract: every type that crosses the wire, for the service, the command line
//! (`plan --json`) and the clients in this crate (`fusion-nav loadtest`).
//!
//! These are the objects people's scripts rely on (issue 2, "Command line"): keep
//! existing fields, add new ones freely. The core never sees them; each converts to or
//! from a core type with `From`/`TryFrom`-style functions, and the service keeps only its
//! handlers, its state and the checks that need its store. Doc comments here become the
//! OpenAPI descriptions.
//!
//! - [`plan`]: `POST /v1/plan` (request and response, the latter also `plan --json`);
//! - [`maps`]: map uploads (read key by key by `upload.rs`), descriptions and lists;
//! - [`session`]: poses, goals and `GET /v1/sessions`;
//! - [`ws`]: the WebSocket session's client and server messages;
//! - [`zones`]: keep-out zones of a map (`/v1/maps/{id}/zones`);
//! - [`fleet`]: the messages of the live fleet stream of a map;
//! - [`error`]: error bodies and the stable [`ErrorCode`]s;
//! - [`health`]: `GET /healthz` and `GET /readyz`.

pub mod error;
pub mod fleet;
pub mod health;
pub mod maps;
pub mod plan;
pub mod session;
mod upload;
pub mod ws;
pub mod zones;

pub use error::{ErrorBody, ErrorCode, ErrorDetail};
pub use fleet::{
    DEFAULT_FLEET_RATE_HZ, EndReason, FLEET_RATE_RANGE_HZ, FleetMessage, FleetRobot, RobotState,
};
pub use health::{HealthBody, HealthStatus};
pub use maps::{GridBody, MapInfo, MapKind, MapList, MapSource, MapUpload};
pub use plan::{
    CornerSummary, GoalXyBody, PathMetrics, PlanPaths, PlanRequestBody, PlanResponse, SearchSummary,
    SmoothingSummary, XyBody,
};
pub use session::{GoalBody, PoseBody, SessionDetail, SessionInfo, SessionList};
pub use ws::{
    ClientMessage, DEFAULT_HEADING_TOLERANCE_RAD, GoalMessage, HEADING_TOLERANCE_RANGE_RAD, ObstaclesBody,
    PathPoints, PathReason, RobotBody, ServerMessage, StartMessage, TrackBody, UpdateMessage, VelocityBody,
};
pub use zones::{ZONE_MIN_EXPIRY_S, ZONE_NAME_MAX_BYTES, ZoneCreate, ZoneInfo, ZoneList};

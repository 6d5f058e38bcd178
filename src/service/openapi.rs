//! The OpenAPI document (utoipa) of every route and body, the WebSocket messages as
//! components, and the Swagger UI at `/docs` with its assets embedded in the binary.

use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa_swagger_ui::SwaggerUi;

use super::{error, http, session, store, ws};

/// The API description.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "fusion-nav",
        description = "Path planning for mobile robots: improved A* and an optimised DWA (Zong & Lin 2025). \
                       Routes under /v1 require `Authorization: Bearer <token>` when the server has a token.",
        license(name = "MIT OR Apache-2.0")
    ),
    paths(
        http::list_maps,
        http::upload_map,
        http::describe_map,
        http::map_image,
        http::delete_map,
        http::plan,
        http::list_sessions,
        http::end_session,
        ws::upgrade,
        http::healthz,
        http::readyz,
        http::metrics,
    ),
    components(schemas(
        error::ErrorBody,
        error::ErrorDetail,
        store::MapUpload,
        store::MapSource,
        store::GridBody,
        store::MapKind,
        http::MapInfo,
        http::MapList,
        http::XyBody,
        http::PlannerName,
        http::HeuristicName,
        http::PlanRequestBody,
        crate::wire::PlanResponse,
        crate::wire::SearchSummary,
        crate::wire::PlanPaths,
        crate::wire::PathMetrics,
        crate::wire::SmoothingSummary,
        crate::wire::CornerSummary,
        http::HealthBody,
        session::SessionInfo,
        session::SessionList,
        session::PoseBody,
        session::GoalBody,
        ws::ClientMessage,
        ws::ServerMessage,
        ws::StartMessage,
        ws::UpdateMessage,
        ws::GoalMessage,
        ws::RobotBody,
        ws::VelocityBody,
        ws::ObstaclesBody,
        ws::TrackBody,
        ws::PathPoints,
    )),
    modifiers(&BearerAuth),
    tags(
        (name = "maps", description = "Upload, list, describe, render and delete maps"),
        (name = "plan", description = "Global plans"),
        (name = "sessions", description = "Robot sessions over WebSocket"),
        (name = "health", description = "Liveness, readiness and metrics"),
    )
)]
pub struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The document as pretty JSON with a final newline (the form checked in at
/// `openapi/openapi.json`).
pub fn to_json() -> String {
    let mut text = ApiDoc::openapi().to_pretty_json().unwrap_or_default();
    text.push('\n');
    text
}

/// `/docs` (Swagger UI, embedded assets) and `/openapi.json`.
pub fn docs() -> axum::Router {
    SwaggerUi::new("/docs").url("/openapi.json", ApiDoc::openapi()).into()
}

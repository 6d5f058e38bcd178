//! The OpenAPI document (utoipa) of every route and body, the WebSocket messages as
//! components, and the Swagger UI at `/docs` with its assets embedded in the binary.

use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa_swagger_ui::SwaggerUi;

use super::{fleet, http, ws, zone_routes};
use crate::wire;

/// The API description.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "fusion-nav",
        description = "Path planning for mobile robots: improved A* and an optimised DWA (Zong & Lin 2025). \
                       Routes under /v1 require `Authorization: Bearer <token>` when the server has a token. \
                       Every error answers the JSON body `{\"error\": {\"code\", \"message\"}}`, whatever layer \
                       produces it: a method a route does not serve is `405 method_not_allowed` (with `Allow`), \
                       a request target over `--max-uri-bytes` is `414 uri_too_long`, more connections than \
                       `--max-connections` are `503 overloaded`.",
        license(name = "MIT OR Apache-2.0")
    ),
    paths(
        http::list_maps,
        http::upload_map,
        http::describe_map,
        http::map_image,
        http::delete_map,
        zone_routes::create_zone,
        zone_routes::list_zones,
        zone_routes::delete_zone,
        http::plan,
        http::list_sessions,
        http::describe_session,
        http::end_session,
        ws::upgrade,
        fleet::upgrade,
        http::healthz,
        http::readyz,
        http::metrics,
    ),
    components(schemas(
        wire::ErrorBody,
        wire::ErrorDetail,
        wire::MapUpload,
        wire::MapSource,
        wire::GridBody,
        wire::MapKind,
        wire::MapInfo,
        wire::MapList,
        wire::ZoneCreate,
        wire::ZoneInfo,
        wire::ZoneList,
        wire::XyBody,
        wire::GoalXyBody,
        crate::plan::PlannerKind,
        crate::plan::Heuristic,
        wire::PlanRequestBody,
        wire::PlanResponse,
        wire::SearchSummary,
        wire::PlanPaths,
        wire::PathMetrics,
        wire::SmoothingSummary,
        wire::CornerSummary,
        crate::plan::smooth::CornerOutcome,
        wire::HealthBody,
        wire::HealthStatus,
        wire::SessionInfo,
        wire::SessionList,
        wire::SessionDetail,
        wire::PoseBody,
        wire::GoalBody,
        wire::ClientMessage,
        wire::ServerMessage,
        wire::StartMessage,
        wire::UpdateMessage,
        wire::GoalMessage,
        wire::RobotBody,
        wire::VelocityBody,
        wire::ObstaclesBody,
        wire::TrackBody,
        wire::PathPoints,
        wire::PathReason,
        wire::ErrorCode,
        wire::FleetMessage,
        wire::FleetRobot,
        wire::RobotState,
        wire::EndReason,
        crate::local::Mode,
    )),
    modifiers(&BearerAuth, &CommonErrors),
    tags(
        (name = "maps", description = "Upload, list, describe, render and delete maps"),
        (name = "zones", description = "Keep-out zones of a map, at run time"),
        (name = "plan", description = "Global plans"),
        (name = "sessions", description = "Robot sessions over WebSocket"),
        (name = "fleet", description = "The live fleet stream of a map over WebSocket"),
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

/// Adds the errors any route can answer, produced by the middleware rather than the
/// handler: `414` on every route; `401`, `503` (shedding) and `504` (request timeout)
/// under `/v1`. A handler's own description of a status is kept.
struct CommonErrors;

impl utoipa::Modify for CommonErrors {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::{Content, Ref, ResponseBuilder};
        let error = |description: &str| {
            ResponseBuilder::new()
                .description(description)
                .content("application/json", Content::new(Some(Ref::from_schema_name("ErrorBody"))))
                .build()
        };
        for (path, item) in openapi.paths.paths.iter_mut() {
            let mut common = vec![("414", "Request target longer than --max-uri-bytes (`uri_too_long`)")];
            if path.starts_with("/v1") {
                common.push(("401", "Missing or wrong bearer token (`unauthorized`)"));
                common.push(("503", "Too many requests in progress (`overloaded`)"));
                common.push(("504", "The request took longer than --request-timeout-ms (`timeout`)"));
            }
            let operations = [
                &mut item.get,
                &mut item.post,
                &mut item.put,
                &mut item.delete,
                &mut item.patch,
                &mut item.head,
                &mut item.options,
                &mut item.trace,
            ];
            for operation in operations.into_iter().flatten() {
                for (status, description) in &common {
                    operation
                        .responses
                        .responses
                        .entry((*status).to_owned())
                        .or_insert_with(|| error(description).into());
                }
            }
        }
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

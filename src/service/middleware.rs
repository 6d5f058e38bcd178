//! The middleware: auth, load shedding, timeout, metrics, request ids, tracing, CORS and
//! panic catching.
//!
//! The concurrency limit is a semaphore in [`AppState`], not a `tower` layer: a layer added
//! with `Router::layer` is cloned per connection by `axum::serve`, so it would limit each
//! connection on its own and never shed.

use std::time::Instant;

use axum::Router;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderName, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use super::error::{ErrorBody, ErrorCode};
use super::{ApiError, AppState, Config, StartError};

/// Rejects requests without the configured bearer token (when one is set).
pub(super) async fn auth(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let Some(token) = state.config.api_token.as_deref() {
        let given = request.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
        if !constant_time_eq(bearer_token(given).as_bytes(), token.as_bytes()) {
            return ApiError::Unauthorized.into_response();
        }
    }
    next.run(request).await
}

/// The token of an `Authorization: Bearer <token>` header; the scheme name is
/// case-insensitive (RFC 9110, section 11.1). Anything else gives the empty string.
fn bearer_token(header: Option<&str>) -> &str {
    header
        .and_then(|v| v.trim_start().split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map_or("", |(_, token)| token.trim())
}

/// Equality whose time depends on the lengths only, not on where the inputs differ.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = (a.len() ^ b.len()) as u8 | u8::from(a.len() != b.len());
    for i in 0..a.len().max(b.len()) {
        diff |= a.get(i).copied().unwrap_or(0) ^ b.get(i).copied().unwrap_or(0);
    }
    diff == 0
}

/// Sheds requests beyond `max_concurrent_requests` with 503 instead of queueing them.
pub(super) async fn shed(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match state.request_slots.clone().try_acquire_owned() {
        Ok(permit) => {
            let response = next.run(request).await;
            drop(permit);
            response
        }
        Err(_) => {
            state.metrics.record_shed();
            ApiError::Overloaded("too many requests in progress; retry later".into()).into_response()
        }
    }
}

/// Answers 504 when a request takes longer than `request_timeout_ms`.
pub(super) async fn timeout(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match tokio::time::timeout(state.config.request_timeout(), next.run(request)).await {
        Ok(response) => response,
        Err(_) => ApiError::Timeout.into_response(),
    }
}

/// Counts every request by method, route and status, with its latency.
async fn record(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = method_label(request.method());
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_owned(), |p| p.as_str().to_owned());
    let response = next.run(request).await;
    state.metrics.record_request(method, &route, response.status().as_u16(), started.elapsed());
    response
}

/// The metrics label of a method: the standard ones by name, any other `OTHER`, so that
/// made-up methods cannot grow the number of series.
fn method_label(method: &Method) -> &'static str {
    const KNOWN: [(Method, &str); 9] = [
        (Method::GET, "GET"),
        (Method::POST, "POST"),
        (Method::PUT, "PUT"),
        (Method::DELETE, "DELETE"),
        (Method::HEAD, "HEAD"),
        (Method::OPTIONS, "OPTIONS"),
        (Method::PATCH, "PATCH"),
        (Method::TRACE, "TRACE"),
        (Method::CONNECT, "CONNECT"),
    ];
    KNOWN.iter().find(|(known, _)| known == method).map_or("OTHER", |(_, label)| label)
}

/// Refuses a request target longer than `max_uri_bytes` with a JSON 414. (hyper itself
/// refuses targets over 64 KiB, and heads over its read buffer, before any of this runs:
/// those answers have no body.)
async fn limit_uri(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let length = request.uri().path_and_query().map_or(0, |p| p.as_str().len());
    let limit = state.config.max_uri_bytes;
    if length > limit {
        return ApiError::UriTooLong(format!(
            "the request target is {length} bytes, more than the limit of {limit}"
        ))
        .into_response();
    }
    next.run(request).await
}

/// Gives every error response the JSON error body, whatever layer produced it (axum's
/// 405 and path and upgrade rejections answer in plain text). Headers such as `Allow`
/// are kept.
async fn json_errors(request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, ERROR_TEXT_LIMIT).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text);
    let message = match text.trim() {
        "" => status.canonical_reason().unwrap_or("error").to_owned(),
        _ if status.is_server_error() => "internal error".to_owned(),
        text => text.to_owned(),
    };
    let mut json = (status, axum::Json(ErrorBody::new(status_code(status), message))).into_response();
    for (name, value) in &parts.headers {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            json.headers_mut().insert(name.clone(), value.clone());
        }
    }
    json
}

/// How much of a plain-text error body is kept as the JSON message.
const ERROR_TEXT_LIMIT: usize = 4 << 10;

/// The stable code of an error status that no handler named.
fn status_code(status: StatusCode) -> ErrorCode {
    match status {
        StatusCode::BAD_REQUEST => ErrorCode::BadRequest,
        StatusCode::UNAUTHORIZED => ErrorCode::Unauthorized,
        StatusCode::NOT_FOUND => ErrorCode::NotFound,
        StatusCode::METHOD_NOT_ALLOWED => ErrorCode::MethodNotAllowed,
        StatusCode::PAYLOAD_TOO_LARGE => ErrorCode::TooLarge,
        StatusCode::URI_TOO_LONG => ErrorCode::UriTooLong,
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ErrorCode::UnsupportedMediaType,
        StatusCode::UPGRADE_REQUIRED => ErrorCode::UpgradeRequired,
        StatusCode::SERVICE_UNAVAILABLE => ErrorCode::Overloaded,
        StatusCode::GATEWAY_TIMEOUT => ErrorCode::Timeout,
        s if s.is_server_error() => ErrorCode::Internal,
        _ => ErrorCode::ClientError,
    }
}

/// The request target as it is logged: the values of query parameters that may carry a
/// secret (`token`, `access_token`, `api_token`) are replaced by `***`.
fn loggable_uri(uri: &axum::http::Uri) -> String {
    let Some(query) = uri.query() else { return uri.path().to_owned() };
    let redacted: Vec<String> = query
        .split('&')
        .map(|pair| match pair.split_once('=') {
            Some((key, _)) if SECRET_PARAMS.iter().any(|s| key.eq_ignore_ascii_case(s)) => {
                format!("{key}=***")
            }
            _ => pair.to_owned(),
        })
        .collect();
    format!("{}?{}", uri.path(), redacted.join("&"))
}

/// Query parameters whose values are never logged.
const SECRET_PARAMS: [&str; 3] = ["token", "access_token", "api_token"];

/// Request ids: a process-wide counter.
#[derive(Clone, Copy, Debug, Default)]
struct Counter;

impl MakeRequestId for Counter {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        HeaderValue::from_str(&format!("{:x}-{n}", std::process::id())).ok().map(RequestId::new)
    }
}

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Validates what the middleware needs from the configuration.
pub(super) fn check(config: &Config) -> Result<(), StartError> {
    cors(config).map(|_| ())
}

fn cors(config: &Config) -> Result<Option<CorsLayer>, StartError> {
    if config.cors_origins.is_empty() {
        return Ok(None);
    }
    let origin = if config.cors_origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        let origins = config
            .cors_origins
            .iter()
            .map(|o| {
                HeaderValue::from_str(o).map_err(|_| StartError::Config(format!("bad CORS origin `{o}`")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        AllowOrigin::list(origins)
    };
    Ok(Some(
        CorsLayer::new()
            .allow_origin(origin)
            .allow_methods([Method::GET, Method::POST, Method::DELETE])
            .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE]),
    ))
}

/// Wraps the application in the outer layers (outermost first): panic catching, request
/// ids, tracing, metrics, CORS.
pub(super) fn outer(app: Router, state: &AppState) -> Router {
    let app = match cors(&state.config) {
        Ok(Some(cors)) => app.layer(cors),
        _ => app,
    };
    app.layer(axum::middleware::from_fn(json_errors))
        .layer(axum::middleware::from_fn_with_state(state.clone(), limit_uri))
        .layer(axum::middleware::from_fn_with_state(state.clone(), record))
        .layer(PropagateRequestIdLayer::new(REQUEST_ID))
        .layer(TraceLayer::new_for_http().make_span_with(|request: &axum::http::Request<_>| {
            let id = request.headers().get(REQUEST_ID).and_then(|v| v.to_str().ok()).unwrap_or("-");
            let uri = loggable_uri(request.uri());
            tracing::info_span!("request", method = %request.method(), uri = %uri, request_id = %id)
        }))
        .layer(SetRequestIdLayer::new(REQUEST_ID, Counter))
        .layer(CatchPanicLayer::custom(|_| ApiError::Internal("a handler panicked".into()).into_response()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearer_scheme_is_case_insensitive() {
        assert_eq!(bearer_token(Some("Bearer abc")), "abc");
        assert_eq!(bearer_token(Some("bearer abc")), "abc");
        assert_eq!(bearer_token(Some("BEARER  abc ")), "abc");
        assert_eq!(bearer_token(Some("Basic abc")), "");
        assert_eq!(bearer_token(Some("Bearerabc")), "");
        assert_eq!(bearer_token(None), "");
    }

    #[test]
    fn made_up_methods_share_one_label() {
        assert_eq!(method_label(&Method::GET), "GET");
        assert_eq!(method_label(&Method::PATCH), "PATCH");
        assert_eq!(method_label(&Method::from_bytes(b"BREW").unwrap()), "OTHER");
        assert_eq!(method_label(&Method::from_bytes(b"XYZZY").unwrap()), "OTHER");
    }

    #[test]
    fn secrets_in_the_query_are_not_logged() {
        let uri: axum::http::Uri = "/v1/sessions/ws?map=a&token=s3cret&Access_Token=x".parse().unwrap();
        assert_eq!(loggable_uri(&uri), "/v1/sessions/ws?map=a&token=***&Access_Token=***");
        let plain: axum::http::Uri = "/v1/maps".parse().unwrap();
        assert_eq!(loggable_uri(&plain), "/v1/maps");
    }

    #[test]
    fn constant_time_eq_compares_whole_strings() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secret2"));
        assert!(!constant_time_eq(b"", b"x"));
        assert!(constant_time_eq(b"", b""));
    }
}

//! Paths of the service that had no test: readiness and upgrades during shutdown, CORS,
//! request ids, binary frames, a client that stops reading, an upload shadowed by a
//! bundled map, the planning-slot wait and the cap on a request's `timeout_ms`.

use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use futures_util::SinkExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tower::ServiceExt;

use crate::helpers::{TestApp, WsClient, eventually, room_upload, spawn_app, spawn_with};
use fusion_nav::service::{self, AppState, Config};

/// A session start on the bundled fig7-a map.
fn start_on_fig7a() -> Value {
    json!({"type": "start", "map_id": "fig7-a", "pose": {"x": 10.5, "y": 2.5, "theta": 0.0},
           "goal": {"x": 31.5, "y": 31.5}})
}

fn update_on_fig7a(seq: u64) -> Value {
    json!({"type": "update", "seq": seq, "pose": {"x": 10.5, "y": 2.5, "theta": 0.0}})
}

#[tokio::test]
async fn while_shutting_down_readyz_is_503_and_upgrades_are_refused() {
    let state = AppState::new(Config::for_tests()).unwrap();
    let app = service::router(state.clone());
    let ready = app.clone().oneshot(Request::get("/readyz").body(Body::empty()).unwrap()).await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);
    state.shutdown.cancel();
    let ready = app.clone().oneshot(Request::get("/readyz").body(Body::empty()).unwrap()).await.unwrap();
    assert_eq!(ready.status(), StatusCode::SERVICE_UNAVAILABLE);
    let body = axum::body::to_bytes(ready.into_body(), 1 << 16).await.unwrap();
    assert_eq!(serde_json::from_slice::<Value>(&body).unwrap()["status"], "shutting_down");
    // A well-formed upgrade request is refused with the JSON 503 while shutting down.
    let upgrade = Request::get("/v1/sessions/ws")
        .header("connection", "upgrade")
        .header("upgrade", "websocket")
        .header("sec-websocket-version", "13")
        .header("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ==")
        .body(Body::empty())
        .unwrap();
    let refused = app.oneshot(upgrade).await.unwrap();
    // Without a real connection hyper offers no upgrade: the extractor answers 426 then;
    // on a real one the handler's shutdown check answers 503. Either way no session opens.
    assert!(
        [StatusCode::SERVICE_UNAVAILABLE, StatusCode::UPGRADE_REQUIRED].contains(&refused.status()),
        "{}",
        refused.status()
    );
    assert!(state.sessions.is_empty());
    let _ = std::fs::remove_dir_all(&state.config.data_dir);
}

#[tokio::test]
async fn cors_allows_the_configured_origins_only_and_a_bad_origin_stops_the_start() {
    let mut config = Config::for_tests();
    config.cors_origins = vec!["http://fleet.example".into()];
    let app = spawn_with(config).await;
    let preflight = |origin: &'static str| {
        app.http
            .request(reqwest::Method::OPTIONS, app.url("/v1/maps"))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .send()
    };
    let allowed = preflight("http://fleet.example").await.unwrap();
    assert_eq!(
        allowed.headers().get("access-control-allow-origin").map(|v| v.to_str().unwrap()),
        Some("http://fleet.example")
    );
    let other = preflight("http://elsewhere.example").await.unwrap();
    assert!(other.headers().get("access-control-allow-origin").is_none());
    let mut bad = Config::for_tests();
    bad.cors_origins = vec!["http://bad\norigin".into()];
    let error = service::start(AppState::new(bad.clone()).unwrap()).await.unwrap_err();
    assert!(error.to_string().contains("bad CORS origin"), "{error}");
    let _ = std::fs::remove_dir_all(&bad.data_dir);
}

#[tokio::test]
async fn every_response_carries_a_request_id_and_a_given_one_is_kept() {
    let app = spawn_app().await;
    let fresh = app.http.get(app.url("/healthz")).send().await.unwrap();
    let id = fresh.headers().get("x-request-id").expect("a generated id").to_str().unwrap().to_owned();
    let next = app.http.get(app.url("/healthz")).send().await.unwrap();
    assert_ne!(next.headers().get("x-request-id").unwrap().to_str().unwrap(), id, "ids differ");
    let given =
        app.http.get(app.url("/v1/maps")).header("x-request-id", "robot-7-req-42").send().await.unwrap();
    assert_eq!(given.headers().get("x-request-id").unwrap(), "robot-7-req-42");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_binary_frame_is_an_error_and_the_session_goes_on() {
    let app = spawn_app().await;
    let mut client = WsClient::connect(&app).await;
    client.send(&start_on_fig7a()).await;
    assert_eq!(client.recv().await["type"], "started");
    client.ws.send(Message::binary(vec![1u8, 2, 3])).await.unwrap();
    let error = client.recv().await;
    assert_eq!(
        (error["type"].as_str(), error["code"].as_str()),
        (Some("error"), Some("invalid_message")),
        "{error}"
    );
    client.send(&update_on_fig7a(1)).await;
    let cmd = client.recv_reply().await;
    assert_eq!((cmd["type"].as_str(), cmd["seq"].as_u64()), (Some("cmd"), Some(1)), "{cmd}");
}

/// The ids of the open sessions.
async fn open_sessions(app: &TestApp) -> usize {
    let list: Value = app.http.get(app.url("/v1/sessions")).send().await.unwrap().json().await.unwrap();
    list["sessions"].as_array().unwrap().len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_dropped() {
    let mut config = Config::for_tests();
    // Above the largest message (the started path, about 30 KB), far below what a client
    // that never reads makes the server queue.
    config.ws_write_buffer_bytes = 64 << 10;
    config.ws_write_timeout_ms = 200;
    let app = spawn_with(config).await;
    let mut client = WsClient::connect(&app).await;
    client.send(&start_on_fig7a()).await;
    assert_eq!(client.recv().await["type"], "started");
    assert_eq!(open_sessions(&app).await, 1);
    // Updates keep coming, their commands are never read: once the socket's buffers are
    // full the server's writes time out and it drops the session.
    let mut dropped = false;
    for seq in 1..=200_000u64 {
        let sent = tokio::time::timeout(Duration::from_secs(1), client.send(&update_on_fig7a(seq))).await;
        if sent.is_err() || seq % 500 == 0 && open_sessions(&app).await == 0 {
            dropped = true;
            break;
        }
    }
    assert!(dropped, "the session was not dropped");
    let gone = eventually(100, Duration::from_millis(100), || async { open_sessions(&app).await == 0 }).await;
    assert!(gone, "the session is removed from the registry");
}

#[tokio::test]
async fn a_stored_upload_with_a_bundled_id_is_skipped_and_new_uploads_get_their_own_id() {
    let config = Config::for_tests();
    let uploads = config.data_dir.join("maps");
    std::fs::create_dir_all(&uploads).unwrap();
    // A stored upload whose id is a bundled map's (as if a map of that id had been added to
    // the maps folder after it was uploaded).
    let mut stored = room_upload();
    stored["name"] = json!("fig7-a");
    std::fs::write(uploads.join("fig7-a.json"), stored.to_string()).unwrap();
    let app = spawn_with(config).await;
    let map: Value = app.http.get(app.url("/v1/maps/fig7-a")).send().await.unwrap().json().await.unwrap();
    assert_eq!((map["kind"].as_str(), map["width"].as_u64()), (Some("bundled"), Some(50)), "{map}");
    let response = app.upload(&stored).await;
    assert_eq!(response.status(), 201);
    let uploaded: Value = response.json().await.unwrap();
    assert_ne!(uploaded["id"], "fig7-a");
    assert_eq!(uploaded["kind"], "uploaded");
}

/// A JSON grid upload of a comb: walls with a gap at alternating ends, so a search from
/// one corner to the other expands nearly every cell.
fn comb_upload(width: usize, height: usize) -> Value {
    let rows: Vec<String> = (0..height)
        .map(|row| {
            (0..width)
                .map(|col| {
                    let wall = col % 2 == 1;
                    let gap = if (col / 2) % 2 == 0 { row == 0 } else { row == height - 1 };
                    if wall && !gap { '#' } else { '.' }
                })
                .collect()
        })
        .collect();
    json!({"name": "comb", "format": "grid", "grid": {"rows": rows, "resolution": 1.0}})
}

fn corner_to_corner(map_id: &Value, width: usize, timeout_ms: u64) -> Value {
    json!({"map_id": map_id, "planner": "classic", "start": {"x": 0.5, "y": 0.5},
           "goal": {"x": width as f64 - 0.5, "y": 0.5}, "timeout_ms": timeout_ms})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_timeout_ms_is_capped_and_a_plan_waits_for_a_slot_at_most_the_queue_timeout() {
    let mut config = Config::for_tests();
    config.plan_timeout_ms = 1;
    let app = spawn_with(config).await;
    let (w, h) = (801, 400);
    let comb = app.upload(&comb_upload(w, h)).await.json::<Value>().await.unwrap();
    // The request asks for 100 s; the server's cap of 1 ms stops the search.
    let capped = app.plan(&corner_to_corner(&comb["id"], w, 100_000)).await;
    assert_eq!(capped.status(), 504);
    assert_eq!(capped.json::<Value>().await.unwrap()["error"]["code"], "plan_timeout");
    drop(app);

    let mut config = Config::for_tests();
    config.plan_workers = 2;
    config.plan_queue_timeout_ms = 50;
    let app = spawn_with(config).await;
    // Every planning slot taken (as by long plans): a plan waits 50 ms, then gets a 503.
    let held = app.state().plan_slots.clone().acquire_many_owned(2).await.unwrap();
    let fig7a = json!({"map_id": "fig7-a", "start": {"x": 10.5, "y": 2.5}, "goal": {"x": 31.5, "y": 31.5}});
    let refused = app.plan(&fig7a).await;
    assert_eq!(refused.status(), 503);
    let body: Value = refused.json().await.unwrap();
    assert_eq!(body["error"]["code"], "overloaded");
    assert!(body["error"]["message"].as_str().unwrap().contains("planning slot"), "{body}");
    drop(held);
    assert_eq!(app.plan(&fig7a).await.status(), 200);
}

/// A handler that panics, as a bug would: the service has no such route, so the test wraps
/// a router of its own in the service's own outer layers (`service::outer_layers`, what
/// `service::router` applies) and serves it over a real socket.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_handler_panic_is_a_generic_json_500_and_the_server_keeps_answering() {
    use axum::routing::get;
    async fn boom() -> &'static str {
        panic!("secret detail of the bug")
    }
    let state = AppState::new(Config::for_tests()).unwrap();
    let routes = axum::Router::new().route("/boom", get(boom)).route("/ok", get(|| async { "fine" }));
    let app = service::outer_layers(routes, &state);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let server = tokio::spawn(async move { axum::serve(listener, app).await });
    // One client: its requests share a kept-alive connection, which must survive the panic.
    let client = reqwest::Client::new();
    for round in 0..3 {
        let boom = client.get(format!("http://{addr}/boom")).send().await.expect("an answer, not a reset");
        assert_eq!(boom.status(), 500, "round {round}");
        assert_eq!(boom.headers()["content-type"], "application/json");
        let body: Value = boom.json().await.unwrap();
        assert_eq!(body["error"]["code"], "internal", "{body}");
        let message = body["error"]["message"].as_str().unwrap();
        assert!(!message.contains("secret detail"), "the panic's detail leaked: {message}");
        let ok = client.get(format!("http://{addr}/ok")).send().await.unwrap();
        assert_eq!(ok.status(), 200, "round {round}");
        assert!(ok.headers().contains_key("x-request-id"), "the service's layers wrap the routes");
        assert_eq!(ok.text().await.unwrap(), "fine");
    }
    // A fresh connection too.
    let fresh = reqwest::Client::new().get(format!("http://{addr}/ok")).send().await.unwrap();
    assert_eq!(fresh.status(), 200);
    assert!(!server.is_finished(), "the server is still serving");
    server.abort();
    let _ = std::fs::remove_dir_all(&state.config.data_dir);
}

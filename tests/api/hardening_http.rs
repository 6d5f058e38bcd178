//! Hardening of the HTTP layer, against the real server: the connection cap, the
//! header-read timeout, bounded metric labels, storage failures, JSON errors from every
//! layer, and the bearer scheme. Each test ends by checking that `/healthz` still answers.

use std::time::Duration;

use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::helpers::{TestApp, eventually, room_upload, spawn_app, spawn_with};
use fusion_nav::service::Config;

/// Generous: long enough never to fail on a busy machine, short enough to show no hang.
const ANSWERED_WITHIN: Duration = Duration::from_secs(10);

async fn assert_alive(app: &TestApp) {
    let health = tokio::time::timeout(ANSWERED_WITHIN, reqwest::get(app.url("/healthz")))
        .await
        .expect("/healthz answers in time")
        .expect("/healthz answers");
    assert_eq!(health.status(), 200);
}

/// The status and JSON error body of a response, asserting its content type.
async fn json_error(response: reqwest::Response) -> (u16, String, String) {
    let status = response.status().as_u16();
    let content_type = response.headers().get("content-type").map(|v| v.to_str().unwrap().to_owned());
    assert_eq!(content_type.as_deref(), Some("application/json"), "status {status}");
    let body: Value = response.json().await.expect("a JSON body");
    let code = body["error"]["code"].as_str().expect("error.code").to_owned();
    let message = body["error"]["message"].as_str().expect("error.message").to_owned();
    (status, code, message)
}

/// Sends raw bytes on a fresh connection and reads until the server closes it (or 10 s).
async fn raw_exchange(app: &TestApp, request: &[u8]) -> String {
    let mut stream = TcpStream::connect(app.addr).await.unwrap();
    stream.write_all(request).await.unwrap();
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(ANSWERED_WITHIN, stream.read_to_end(&mut answer)).await;
    String::from_utf8_lossy(&answer).into_owned()
}

#[tokio::test]
async fn a_connection_that_never_finishes_its_headers_is_closed() {
    let mut config = Config::for_tests();
    config.header_read_timeout_ms = 300;
    let app = spawn_with(config).await;
    let mut stream = TcpStream::connect(app.addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\nx-slow: ").await.unwrap();
    let mut rest = Vec::new();
    let closed = tokio::time::timeout(ANSWERED_WITHIN, stream.read_to_end(&mut rest)).await;
    assert!(closed.is_ok(), "the server closed the connection");
    assert_alive(&app).await;
}

#[tokio::test]
async fn connections_over_the_cap_get_a_json_503_and_the_rest_are_served() {
    let mut config = Config::for_tests();
    config.max_connections = 3;
    let app = spawn_with(config).await;
    // Three connections that have sent half a request hold every slot.
    let mut held = Vec::new();
    for _ in 0..3 {
        let mut stream = TcpStream::connect(app.addr).await.unwrap();
        stream.write_all(b"GET /healthz HTTP/1.1\r\n").await.unwrap();
        held.push(stream);
    }
    // The accept loop takes them in order, so a fourth is over the cap.
    let mut refused = String::new();
    for _ in 0..50 {
        refused = raw_exchange(&app, b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n").await;
        if refused.starts_with("HTTP/1.1 503") {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(refused.starts_with("HTTP/1.1 503"), "{refused}");
    let body: Value = serde_json::from_str(refused.split("\r\n\r\n").nth(1).unwrap()).unwrap();
    assert_eq!(body["error"]["code"], "overloaded");
    assert!(body["error"]["message"].as_str().unwrap().contains("3 connections"), "{body}");
    drop(held);
    // Freed slots serve again (the held connections' tasks end as they close).
    let served = eventually(100, Duration::from_millis(20), || async {
        raw_exchange(&app, b"GET /healthz HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n")
            .await
            .starts_with("HTTP/1.1 200")
    })
    .await;
    assert!(served, "a connection is served once the held ones close");
}

#[tokio::test]
async fn made_up_methods_do_not_grow_the_metrics() {
    let app = spawn_app().await;
    for i in 0..40 {
        let method = reqwest::Method::from_bytes(format!("BREW{i}").as_bytes()).unwrap();
        let response = app.http.request(method, app.url("/v1/maps")).send().await.unwrap();
        assert_eq!(response.status(), 405);
    }
    let metrics = app.http.get(app.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert!(!metrics.contains("BREW"), "no series per made-up method");
    let other = metrics
        .lines()
        .find(|l| {
            l.starts_with(
                "fusion_nav_http_requests_total{method=\"OTHER\",route=\"/v1/maps\",status=\"405\"}",
            )
        })
        .expect("one series for every other method");
    assert!(other.ends_with(" 40"), "{other}");
    assert_alive(&app).await;
}

#[tokio::test]
async fn an_unwritable_data_dir_is_not_ready_and_uploads_answer_507() {
    let config = Config::for_tests();
    let uploads = config.data_dir.join("maps");
    let app = spawn_with(config).await;
    assert_eq!(app.http.get(app.url("/readyz")).send().await.unwrap().status(), 200);
    // The uploads folder becomes a plain file: nothing can be created in it any more.
    std::fs::remove_dir_all(&uploads).unwrap();
    std::fs::write(&uploads, b"not a folder").unwrap();
    let ready = app.http.get(app.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), 503);
    assert_eq!(ready.json::<Value>().await.unwrap()["status"], "storage_unwritable");
    let (status, code, message) = json_error(app.upload(&room_upload()).await).await;
    assert_eq!((status, code.as_str()), (507, "insufficient_storage"), "{message}");
    assert!(message.contains("nothing was stored"), "{message}");
    let maps: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    assert!(maps["maps"].as_array().unwrap().iter().all(|m| m["kind"] != "uploaded"), "{maps}");
    // Once the folder is back, the service is ready and stores again.
    std::fs::remove_file(&uploads).unwrap();
    std::fs::create_dir(&uploads).unwrap();
    assert_eq!(app.http.get(app.url("/readyz")).send().await.unwrap().status(), 200);
    assert_eq!(app.upload(&room_upload()).await.status(), 201);
    assert_alive(&app).await;
}

#[tokio::test]
async fn every_layer_answers_errors_with_the_json_body() {
    let app = spawn_app().await;
    // 405 from the router, with its Allow header kept.
    let response = app.http.delete(app.url("/v1/plan")).send().await.unwrap();
    assert!(response.headers().get("allow").is_some(), "Allow is kept");
    assert_eq!(json_error(response).await.1, "method_not_allowed");
    // 414 from the URI limit.
    let long = format!("/v1/maps/{}", "a".repeat(9_000));
    let (status, code, message) = json_error(app.http.get(app.url(&long)).send().await.unwrap()).await;
    assert_eq!((status, code.as_str()), (414, "uri_too_long"), "{message}");
    assert!(message.contains("limit of 8192"), "{message}");
    // 400 from the path extractor: the id does not decode as UTF-8.
    let (status, code, message) =
        json_error(app.http.get(app.url("/v1/maps/%FF%FE")).send().await.unwrap()).await;
    assert_eq!((status, code.as_str()), (400, "bad_request"), "{message}");
    // 400 from the WebSocket extractor: a plain GET of the upgrade route.
    let (status, code, message) =
        json_error(app.http.get(app.ws_url().replace("ws://", "http://")).send().await.unwrap()).await;
    assert_eq!((status, code.as_str()), (400, "bad_request"), "{message}");
    assert!(message.to_lowercase().contains("upgrade"), "{message}");
    assert_alive(&app).await;
}

#[tokio::test]
async fn the_bearer_scheme_is_case_insensitive() {
    let mut config = Config::for_tests();
    config.api_token = Some("s3cret".into());
    let app = spawn_with(config).await;
    for header in ["Bearer s3cret", "bearer s3cret", "BEARER s3cret"] {
        let response =
            app.http.get(app.url("/v1/maps")).header("authorization", header).send().await.unwrap();
        assert_eq!(response.status(), 200, "{header}");
    }
    let wrong =
        app.http.get(app.url("/v1/maps")).header("authorization", "Basic s3cret").send().await.unwrap();
    assert_eq!(json_error(wrong).await.1, "unauthorized");
    assert_alive(&app).await;
}

//! Load shedding and the request timeout, against the real server.

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::helpers::{TestApp, spawn_with};
use fusion_nav::service::Config;

/// Opens a connection and sends a plan request whose body never completes, so the
/// request stays in flight (holding its concurrency slot) until `finish` or a timeout.
async fn hold_request(app: &TestApp) -> TcpStream {
    let mut stream = TcpStream::connect(app.addr).await.unwrap();
    let head = format!(
        "POST /v1/plan HTTP/1.1\r\nhost: {}\r\ncontent-type: application/json\r\ncontent-length: 1000\r\n\r\n{{\"map_id\":",
        app.addr
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.flush().await.unwrap();
    stream
}

/// Reads a whole HTTP/1.1 response (the server closes or we stop at the body's end).
async fn read_status(stream: &mut TcpStream) -> u16 {
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        let n =
            tokio::time::timeout(Duration::from_secs(30), stream.read(&mut chunk)).await.unwrap().unwrap();
        buffer.extend_from_slice(&chunk[..n]);
        if n == 0 || buffer.windows(4).any(|w| w == b"\r\n\r\n") {
            break;
        }
    }
    let text = String::from_utf8_lossy(&buffer);
    text.split_whitespace().nth(1).and_then(|s| s.parse().ok()).expect("status line")
}

#[tokio::test]
async fn the_concurrency_limit_is_global_and_sheds_with_503() {
    let mut config = Config::for_tests();
    config.max_concurrent_requests = 2;
    let app = spawn_with(config).await;
    // Two requests in flight on two connections take both slots...
    let mut first = hold_request(&app).await;
    let _second = hold_request(&app).await;
    // ...so a third, on a third connection, is shed at once; the server did not queue it.
    let mut shed = None;
    for _ in 0..100 {
        let response = app.http.get(app.url("/v1/maps")).send().await.unwrap();
        if response.status() == 503 {
            shed = Some(response);
            break;
        }
        // The held requests may not have reached the handler yet.
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let shed = shed.expect("a third concurrent request is shed");
    let body: serde_json::Value = shed.json().await.unwrap();
    assert_eq!(body["error"]["code"], "overloaded");
    // Health is outside /v1 and still answers.
    assert_eq!(app.http.get(app.url("/healthz")).send().await.unwrap().status(), 200);
    // Finishing one held request frees its slot.
    let rest = r#""none","start":{"x":0,"y":0},"goal":{"x":1,"y":1}}"#;
    let padding = " ".repeat(1000 - "{\"map_id\":".len() - rest.len());
    first.write_all(format!("{rest}{padding}").as_bytes()).await.unwrap();
    assert_eq!(read_status(&mut first).await, 404);
    let mut ok = false;
    for _ in 0..100 {
        if app.http.get(app.url("/v1/maps")).send().await.unwrap().status() == 200 {
            ok = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(ok, "a slot came back after the first request finished");
    let metrics = app.http.get(app.url("/metrics")).send().await.unwrap().text().await.unwrap();
    let shed: u64 = metrics
        .lines()
        .find_map(|line| line.strip_prefix("fusion_nav_http_requests_shed_total "))
        .and_then(|value| value.parse().ok())
        .expect("the shed counter is exported");
    assert!(shed >= 1, "{metrics}");
}

#[tokio::test]
async fn a_request_over_the_timeout_is_answered_504() {
    let mut config = Config::for_tests();
    config.request_timeout_ms = 300;
    let app = spawn_with(config).await;
    let mut held = hold_request(&app).await;
    assert_eq!(read_status(&mut held).await, 504);
}

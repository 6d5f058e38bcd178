//! Every error status, always with the JSON error body.

use serde_json::{Value, json};

use crate::helpers::{room_plan, room_upload, spawn_app, spawn_with};
use fusion_nav::service::Config;

/// Asserts the status and the `{"error": {"code", "message"}}` body; returns the code.
async fn error_code(response: reqwest::Response, status: u16) -> String {
    assert_eq!(response.status(), status);
    let body: Value = response.json().await.expect("JSON error body");
    assert!(body["error"]["message"].is_string(), "{body}");
    body["error"]["code"].as_str().expect("code").to_owned()
}

/// The status and the `error` object of an error response.
async fn error_body(response: reqwest::Response) -> (u16, Value) {
    let status = response.status().as_u16();
    let body: Value = response.json().await.expect("JSON error body");
    (status, body["error"].clone())
}

#[tokio::test]
async fn malformed_bodies_are_400() {
    let app = spawn_app().await;
    let response = app
        .http
        .post(app.url("/v1/plan"))
        .header("content-type", "application/json")
        .body("{oops")
        .send()
        .await
        .unwrap();
    assert_eq!(error_code(response, 400).await, "bad_request");
    let missing = app.http.post(app.url("/v1/plan")).json(&json!({"map_id": "x"})).send().await.unwrap();
    assert_eq!(error_code(missing, 400).await, "bad_request");
    let no_type = app.http.post(app.url("/v1/plan")).body("{}").send().await.unwrap();
    assert_eq!(error_code(no_type, 400).await, "bad_request");
    let bad_format = app.upload(&json!({"name": "x", "format": "bmp"})).await;
    assert_eq!(error_code(bad_format, 400).await, "bad_request");
}

#[tokio::test]
async fn unknown_maps_and_routes_are_404() {
    let app = spawn_app().await;
    let get = app.http.get(app.url("/v1/maps/no-such-map")).send().await.unwrap();
    assert_eq!(error_code(get, 404).await, "map_not_found");
    let plan = app.plan(&room_plan("no-such-map")).await;
    assert_eq!(error_code(plan, 404).await, "map_not_found");
    let delete = app.http.delete(app.url("/v1/maps/no-such-map")).send().await.unwrap();
    assert_eq!(error_code(delete, 404).await, "map_not_found");
    let session = app.http.delete(app.url("/v1/sessions/nope")).send().await.unwrap();
    assert_eq!(error_code(session, 404).await, "session_not_found");
    let route = app.http.get(app.url("/v2/nothing")).send().await.unwrap();
    assert_eq!(error_code(route, 404).await, "not_found");
}

#[tokio::test]
async fn deleting_a_bundled_map_is_409() {
    let app = spawn_app().await;
    app.state()
        .store
        .insert_bundled("fixed", fusion_nav::map::OccupancyGrid::from_ascii(&["...", "..."], 1.0));
    let response = app.http.delete(app.url("/v1/maps/fixed")).send().await.unwrap();
    assert_eq!(error_code(response, 409).await, "conflict");
    assert_eq!(app.http.get(app.url("/v1/maps/fixed")).send().await.unwrap().status(), 200);
}

#[tokio::test]
async fn bodies_and_maps_beyond_the_limits_are_413() {
    let mut config = Config::for_tests();
    config.body_limit_bytes = 1024;
    config.map_body_limit_bytes = 64 * 1024;
    config.max_map_cells = 1000;
    let app = spawn_with(config).await;
    // A plan body over the general limit.
    let mut body = room_plan("x");
    body["padding"] = "x".repeat(4096).into();
    assert_eq!(error_code(app.plan(&body).await, 413).await, "too_large");
    // A map body over the map limit.
    let mut big = room_upload();
    big["name"] = "y".repeat(100 * 1024).into();
    assert_eq!(error_code(app.upload(&big).await, 413).await, "too_large");
    // A map body within the limit (above the general one) whose grid is too large: 60 x 40 > 1000.
    let response = app.upload(&room_upload()).await;
    assert_eq!(error_code(response, 413).await, "too_large");
    let small =
        json!({"name": "small", "format": "grid", "grid": {"rows": ["....", "...."], "resolution": 1.0}});
    assert_eq!(app.upload(&small).await.status(), 201);
}

#[tokio::test]
async fn bad_maps_are_422() {
    let app = spawn_app().await;
    let ragged = json!({"name": "bad", "format": "grid", "grid": {"rows": ["...", ".."], "resolution": 1.0}});
    assert_eq!(error_code(app.upload(&ragged).await, 422).await, "invalid_map");
}

#[tokio::test]
async fn invalid_start_or_goal_and_no_path_are_422_with_distinct_codes() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let with = |start: (f64, f64), goal: (f64, f64)| {
        let mut body = room_plan(&id);
        body["start"] = json!({"x": start.0, "y": start.1});
        body["goal"] = json!({"x": goal.0, "y": goal.1});
        body
    };
    let cases = [
        (with((1.0, 3.0), (50.0, 3.0)), "goal_outside_map"),
        (with((-5.0, 3.0), (5.0, 3.0)), "start_outside_map"),
        (with((1.0, 3.0), (3.05, 3.0)), "goal_blocked"),
        (with((3.05, 3.0), (5.0, 3.0)), "start_blocked"),
    ];
    let mut codes = Vec::new();
    for (body, expected) in cases {
        let code = error_code(app.plan(&body).await, 422).await;
        assert_eq!(code, expected, "{body}");
        codes.push(code);
    }
    let mut close = with((1.0, 3.0), (3.25, 3.0));
    close["robot_radius"] = json!(0.3);
    assert_eq!(error_code(app.plan(&close).await, 422).await, "goal_too_close");
    assert!(codes.iter().collect::<std::collections::BTreeSet<_>>().len() == codes.len());
    let mut negative = room_plan(&id);
    negative["robot_radius"] = json!(-1.0);
    assert_eq!(error_code(app.plan(&negative).await, 422).await, "invalid_request");

    // A closed box: the goal is free but unreachable, told apart from a search that ran
    // out (a budget of no time at all still says `goal_unreachable`).
    let boxed = json!({"name": "boxed", "format": "grid", "grid": {"resolution": 1.0, "rows": [
        ".......", ".#####.", ".#...#.", ".#####.", "..?...."]}});
    let response = app.upload(&boxed).await;
    assert_eq!(response.status(), 201);
    let boxed: Value = response.json().await.unwrap();
    let body = json!({"map_id": boxed["id"], "start": {"x": 0.5, "y": 0.5}, "goal": {"x": 3.5, "y": 2.5}});
    let (status, error) = error_body(app.plan(&body).await).await;
    assert_eq!((status, error["code"].as_str()), (422, Some("goal_unreachable")), "{error}");
    assert!(error["message"].as_str().unwrap().contains("cannot be reached"), "{error}");

    // An unknown cell is told apart from an occupied one, and the message says how to plan
    // through unknown space.
    for (start, goal, code) in
        [((0.5, 0.5), (2.5, 0.5), "goal_unknown"), ((2.5, 0.5), (0.5, 0.5), "start_unknown")]
    {
        let body = json!({"map_id": boxed["id"], "start": {"x": start.0, "y": start.1}, "goal": {"x": goal.0, "y": goal.1}});
        let (status, error) = error_body(app.plan(&body).await).await;
        assert_eq!((status, error["code"].as_str()), (422, Some(code)), "{error}");
        assert!(error["message"].as_str().unwrap().contains("unknown_is_free"), "{error}");
        let mut through = body.clone();
        through["unknown_is_free"] = json!(true);
        assert_eq!(app.plan(&through).await.status(), 200);
    }
}

#[tokio::test]
async fn missing_or_wrong_tokens_are_401_when_a_token_is_set() {
    let mut config = Config::for_tests();
    config.api_token = Some("s3cret".into());
    let app = spawn_with(config).await;
    let none = app.http.get(app.url("/v1/maps")).send().await.unwrap();
    assert_eq!(error_code(none, 401).await, "unauthorized");
    let wrong = app.http.get(app.url("/v1/maps")).bearer_auth("nope").send().await.unwrap();
    assert_eq!(error_code(wrong, 401).await, "unauthorized");
    let right = app.http.get(app.url("/v1/maps")).bearer_auth("s3cret").send().await.unwrap();
    assert_eq!(right.status(), 200);
    // Health and docs stay open.
    assert_eq!(app.http.get(app.url("/healthz")).send().await.unwrap().status(), 200);
    // The WebSocket upgrade needs the token too.
    match tokio_tungstenite::connect_async(app.ws_url()).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => assert_eq!(response.status(), 401),
        other => panic!("an upgrade without a token must be refused with 401, got {other:?}"),
    }
    let mut request =
        tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(app.ws_url()).unwrap();
    request.headers_mut().insert("authorization", "Bearer s3cret".parse().unwrap());
    assert!(tokio_tungstenite::connect_async(request).await.is_ok());
}

#[tokio::test]
async fn without_a_token_no_auth_is_needed() {
    let app = spawn_app().await;
    assert_eq!(app.http.get(app.url("/v1/maps")).send().await.unwrap().status(), 200);
    let with_token = app.http.get(app.url("/v1/maps")).bearer_auth("anything").send().await.unwrap();
    assert_eq!(with_token.status(), 200);
}

#[tokio::test]
async fn a_search_limit_is_504() {
    let mut config = Config::for_tests();
    config.plan_max_expansions = 3;
    let app = spawn_with(config).await;
    let id = app.upload_room().await;
    assert_eq!(error_code(app.plan(&room_plan(&id)).await, 504).await, "expansion_limit");
    let metrics = app.http.get(app.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert!(metrics.contains("fusion_nav_plans_total{outcome=\"expansion_limit\"} 1"), "{metrics}");
}

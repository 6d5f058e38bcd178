//! Issue 15, maps and uploads: each hostile upload is refused with a 4xx naming the
//! problem, answered promptly (a generous bound, only to show it does not hang), stores
//! nothing, and leaves the server healthy.

use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};

use crate::helpers::{TestApp, spawn_app, spawn_with};
use fusion_nav::service::Config;

/// A ROS map_server YAML with the given resolution and origin.
fn ros_yaml(resolution: &str, origin: &str) -> String {
    format!(
        "image: m.pgm\nresolution: {resolution}\norigin: {origin}\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
}

/// A ROS upload of `yaml` with a 2 x 1 PGM image.
fn ros_upload(yaml: &str) -> Value {
    let image = base64::engine::general_purpose::STANDARD.encode(b"P2 2 1 255\n254 0\n");
    json!({"name": "hostile", "format": "ros", "yaml": yaml, "image": image})
}

/// A map YAML followed by an alias bomb: each anchor a list of ten aliases of the one
/// before, 10^8 scalars at eight levels once expanded.
fn alias_bomb() -> String {
    let mut bomb = ros_yaml("0.05", "[0.0, 0.0, 0.0]") + "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n";
    for i in 1..=8 {
        bomb += &format!("a{i}: &a{i} [{}]\n", vec![format!("*a{}", i - 1); 10].join(", "));
    }
    bomb
}

/// Uploads `body` and checks the refusal: status, error code, message fragments, a
/// prompt answer, nothing stored, and `/healthz` still answering.
async fn assert_refused(app: &TestApp, body: &Value, status: u16, code: &str, needles: &[&str]) {
    let started = Instant::now();
    let response = app.upload(body).await;
    assert!(started.elapsed() < Duration::from_secs(10), "answered after {:?}", started.elapsed());
    assert_eq!(response.status(), status);
    let answer: Value = response.json().await.expect("a JSON error body");
    assert_eq!(answer["error"]["code"], code, "{answer}");
    let message = answer["error"]["message"].as_str().expect("a message");
    for needle in needles {
        assert!(message.contains(needle), "`{message}` should contain `{needle}`");
    }
    let stored = std::fs::read_dir(app.state().config.data_dir.join("maps")).expect("uploads dir").count();
    assert_eq!(stored, 0, "a refused upload must not be stored");
    let health = app.http.get(app.url("/healthz")).send().await.expect("healthz answers");
    assert_eq!(health.status(), 200);
}

#[tokio::test]
async fn deeply_nested_block_yaml_is_refused_without_overflowing_the_stack() {
    let app = spawn_app().await;
    // 6000 nested block sequences: 12 KB that used to abort the process.
    let deep = format!("{}deep:\n{}x\n", ros_yaml("0.05", "[0.0, 0.0, 0.0]"), "- ".repeat(6000));
    assert!(deep.len() < 13_000);
    let needles = ["uploaded ros map `hostile`", "line 8", "deeper than the 8 levels"];
    assert_refused(&app, &ros_upload(&deep), 422, "invalid_map", &needles).await;
    let flow =
        format!("{}deep: {}x{}\n", ros_yaml("0.05", "[0.0, 0.0, 0.0]"), "[".repeat(6000), "]".repeat(6000));
    assert_refused(&app, &ros_upload(&flow), 422, "invalid_map", &["line 7"]).await;
}

#[tokio::test]
async fn yaml_alias_bomb_is_refused_before_it_expands() {
    let app = spawn_app().await;
    let bomb = alias_bomb();
    let needles = ["uploaded ros map `hostile`", "line 7", "anchors (`&name`) are not allowed"];
    assert_refused(&app, &ros_upload(&bomb), 422, "invalid_map", &needles).await;
}

#[tokio::test]
async fn oversized_yaml_is_refused_by_its_size() {
    let app = spawn_app().await;
    let big = format!("{}# {}\n", ros_yaml("0.05", "[0.0, 0.0, 0.0]"), "x".repeat(100_000));
    let needles = ["field `(document)`", "more than the 65536 a map YAML may have"];
    assert_refused(&app, &ros_upload(&big), 422, "invalid_map", &needles).await;
}

#[tokio::test]
async fn out_of_range_resolution_and_origin_are_refused_in_every_format() {
    let app = spawn_app().await;
    let range = "must be between 0.0001 and 100 metres per cell";
    for resolution in ["1e308", "1e-320"] {
        let body = ros_upload(&ros_yaml(resolution, "[0.0, 0.0, 0.0]"));
        assert_refused(&app, &body, 422, "invalid_map", &["field `resolution`", range]).await;
        let value: f64 = resolution.parse().unwrap();
        let grid =
            json!({"name": "g", "format": "grid", "grid": {"rows": ["..", ".."], "resolution": value}});
        assert_refused(
            &app,
            &grid,
            422,
            "invalid_map",
            &["uploaded grid map `g`", "field `resolution`", range],
        )
        .await;
        let text = "type octile\nheight 1\nwidth 2\nmap\n..\n";
        let movingai = json!({"name": "m", "format": "movingai", "text": text, "resolution": value});
        assert_refused(&app, &movingai, 422, "invalid_map", &["field `resolution`", range]).await;
    }
    let origin = "must lie within ±1000000 m on both axes";
    let body = ros_upload(&ros_yaml("0.05", "[1e308, -1e308, 0.0]"));
    assert_refused(&app, &body, 422, "invalid_map", &["field `origin`", origin]).await;
    let grid = json!({"name": "g", "format": "grid", "grid": {"rows": ["."], "origin": [1e308, -1e308]}});
    assert_refused(&app, &grid, 422, "invalid_map", &["field `origin`", origin]).await;
    // The far corner counts too: 100 m cells from 999 950 m end beyond 1e6 m.
    let far = json!({"name": "g", "format": "grid", "grid": {"rows": [".."], "resolution": 100, "origin": [999950, 0]}});
    assert_refused(&app, &far, 422, "invalid_map", &["field `resolution`", "beyond the ±1000000 m"]).await;
}

#[tokio::test]
async fn grid_bodies_missing_required_fields_are_refused_as_the_schema_says() {
    let app = spawn_app().await;
    let empty = json!({"name": "g", "format": "grid", "grid": {}});
    assert_refused(&app, &empty, 400, "bad_request", &["grid", "missing field `rows`"]).await;
    let unknown = json!({"name": "g", "format": "grid", "grid": {"rows": ["."], "resoluton": 1}});
    assert_refused(&app, &unknown, 400, "bad_request", &["unknown field `resoluton`"]).await;
    let no_grid = json!({"name": "g", "format": "grid"});
    assert_refused(&app, &no_grid, 400, "bad_request", &["missing field `grid`"]).await;
    let no_name = json!({"format": "grid", "grid": {"rows": ["."]}});
    assert_refused(&app, &no_name, 400, "bad_request", &["missing field `name`"]).await;
    let not_rows = json!({"name": "g", "format": "grid", "grid": {"rows": [".", 7]}});
    assert_refused(&app, &not_rows, 400, "bad_request", &["invalid type: integer `7`, expected a row"]).await;
    // The OpenAPI document says the same: `rows` is the one required key of a grid.
    let spec: Value = serde_json::from_str(&fusion_nav::service::openapi::to_json()).unwrap();
    assert_eq!(spec["components"]["schemas"]["GridBody"]["required"], json!(["rows"]));
}

#[tokio::test]
async fn integral_and_fractional_numbers_are_both_numbers() {
    let app = spawn_app().await;
    // JSON has one number type: 1 and 1.0 are the same resolution, in any key order.
    for resolution in [json!(1), json!(1.0), json!(0.5)] {
        let body =
            json!({"grid": {"resolution": resolution, "rows": ["..", ".#"]}, "format": "grid", "name": "n"});
        let response = app.upload(&body).await;
        assert_eq!(response.status(), 201, "{resolution}");
        let map: Value = response.json().await.unwrap();
        assert_eq!(map["resolution"].as_f64(), resolution.as_f64());
    }
}

#[tokio::test]
async fn a_grid_of_millions_of_one_cell_rows_is_read_promptly() {
    let mut config = Config::for_tests();
    config.max_map_cells = 2_000_000;
    let app = spawn_with(config).await;
    // 3 million one-cell rows (12 MB): more cells than the limit, refused after parsing.
    // At 0.1 m per cell they span 300 km, within the ±1e6 m a map may span.
    let rows = vec!["."; 3_000_000];
    let body = json!({"name": "tall", "format": "grid", "grid": {"rows": rows, "resolution": 0.1}});
    assert_refused(&app, &body, 413, "too_large", &["1 x 3000000 = 3000000 cells", "limit of 2000000"]).await;
    // 1.5 million are stored and described.
    let started = Instant::now();
    let rows = vec!["."; 1_500_000];
    let body = json!({"name": "tall", "format": "grid", "grid": {"rows": rows, "resolution": 0.1}});
    let response = app.upload(&body).await;
    assert!(started.elapsed() < Duration::from_secs(20), "answered after {:?}", started.elapsed());
    assert_eq!(response.status(), 201);
    let map: Value = response.json().await.unwrap();
    assert_eq!((map["width"].as_u64(), map["height"].as_u64()), (Some(1), Some(1_500_000)));
}

#[tokio::test]
async fn an_alias_bomb_stored_before_the_fix_is_skipped_at_start() {
    // A bomb stored by an older server must not be expanded again at every restart.
    let config = Config::for_tests();
    let uploads = config.data_dir.join("maps");
    std::fs::create_dir_all(&uploads).unwrap();
    let bomb = alias_bomb();
    std::fs::write(uploads.join("bomb-00000001.json"), ros_upload(&bomb).to_string()).unwrap();
    let started = Instant::now();
    let app = spawn_with(config).await;
    assert!(started.elapsed() < Duration::from_secs(10), "started after {:?}", started.elapsed());
    let list: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    assert!(list["maps"].as_array().unwrap().iter().all(|m| m["id"] != "bomb-00000001"), "{list}");
    assert_eq!(app.http.get(app.url("/healthz")).send().await.unwrap().status(), 200);
}

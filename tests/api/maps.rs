//! Map uploads, listing, description, rendering and deletion.

use serde_json::Value;

use crate::helpers::{room_plan, room_upload, spawn_app};

#[tokio::test]
async fn grid_upload_is_described_listed_rendered_and_deleted() {
    let app = spawn_app().await;
    let response = app.upload(&room_upload()).await;
    assert_eq!(response.status(), 201);
    let map: Value = response.json().await.unwrap();
    assert_eq!(map["name"], "room");
    assert_eq!(map["width"], 60);
    assert_eq!(map["height"], 40);
    approx::assert_relative_eq!(map["resolution"].as_f64().unwrap(), 0.1);
    assert_eq!(map["origin"], serde_json::json!([0.0, 0.0]));
    let id = map["id"].as_str().unwrap();

    let described: Value =
        app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().json().await.unwrap();
    assert_eq!(described, map);
    let list: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    assert!(list["maps"].as_array().unwrap().iter().any(|m| m["id"] == id), "{list}");

    let image = app.http.get(app.url(&format!("/v1/maps/{id}/image.png"))).send().await.unwrap();
    assert_eq!(image.status(), 200);
    assert_eq!(image.headers()["content-type"], "image/png");
    let bytes = image.bytes().await.unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");

    let plan = app.plan(&room_plan(id)).await;
    assert_eq!(plan.status(), 200);

    let deleted = app.http.delete(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap();
    assert_eq!(deleted.status(), 204);
    let gone = app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap();
    assert_eq!(gone.status(), 404);
}

#[tokio::test]
async fn uploads_get_distinct_ids() {
    let app = spawn_app().await;
    let a = app.upload_room().await;
    let b = app.upload_room().await;
    assert_ne!(a, b);
}

#[tokio::test]
async fn ros_upload_plans_on_the_turtlebot3_world() {
    use base64::Engine;
    let app = spawn_app().await;
    let dir = crate::helpers::data("ros/turtlebot3_world");
    let yaml = std::fs::read_to_string(dir.join("map.yaml")).unwrap();
    let image = base64::engine::general_purpose::STANDARD.encode(std::fs::read(dir.join("map.pgm")).unwrap());
    let response =
        app.upload(&serde_json::json!({"name": "tb3", "format": "ros", "yaml": yaml, "image": image})).await;
    assert_eq!(response.status(), 201);
    let map: Value = response.json().await.unwrap();
    assert_eq!(map["format"], "ros");
    approx::assert_relative_eq!(map["resolution"].as_f64().unwrap(), 0.05);
    assert_eq!(map["origin"], serde_json::json!([-10.0, -10.0]));
    let plan = app
        .plan(&serde_json::json!({"map_id": map["id"], "start": {"x": -1.9, "y": -0.5}, "goal": {"x": 1.9, "y": 0.5},
                                  "robot_radius": 0.1}))
        .await;
    assert_eq!(plan.status(), 200);
    let plan: Value = plan.json().await.unwrap();
    // No path is shorter than the straight line, and the smoothed improved path is no
    // longer than classic's optimal raw path.
    let straight = (3.8f64).hypot(1.0);
    let smoothed = plan["paths"]["smoothed"]["length_m"].as_f64().unwrap();
    let classic = app
        .plan(&serde_json::json!({"map_id": map["id"], "start": {"x": -1.9, "y": -0.5}, "goal": {"x": 1.9, "y": 0.5},
                                  "robot_radius": 0.1, "planner": "classic"}))
        .await;
    let classic: Value = classic.json().await.unwrap();
    let optimal = classic["paths"]["raw"]["length_m"].as_f64().unwrap();
    assert!(
        straight - 1e-6 <= smoothed && smoothed <= optimal + 1e-6,
        "{straight} <= {smoothed} <= {optimal}"
    );
    // The centre pillar is an obstacle.
    let blocked = app
        .plan(&serde_json::json!({"map_id": map["id"], "start": {"x": -1.9, "y": -0.5}, "goal": {"x": 0.0, "y": 0.0}}))
        .await;
    assert_eq!(blocked.status(), 422);
}

#[tokio::test]
async fn movingai_upload_plans_the_benchmark_optimum() {
    let app = spawn_app().await;
    let text = std::fs::read_to_string(crate::helpers::data("benchmarks/movingai/arena.map")).unwrap();
    let response = app
        .upload(&serde_json::json!({"name": "arena", "format": "movingai", "text": text, "resolution": 0.5}))
        .await;
    assert_eq!(response.status(), 201);
    let map: Value = response.json().await.unwrap();
    assert_eq!((map["width"].as_u64(), map["height"].as_u64()), (Some(49), Some(49)));
    // arena.map.scen: cell (1, 7) to (47, 44) counted from the top row, optimum 61.3259 cells.
    let cell = |x: f64, y: f64| serde_json::json!({"x": (x + 0.5) * 0.5, "y": (49.0 - 1.0 - y + 0.5) * 0.5});
    let body = serde_json::json!({"map_id": map["id"], "start": cell(1.0, 7.0), "goal": cell(47.0, 44.0),
                                  "planner": "classic"});
    let plan: Value = app.plan(&body).await.json().await.unwrap();
    approx::assert_abs_diff_eq!(
        plan["paths"]["raw"]["length_m"].as_f64().unwrap(),
        61.3259 * 0.5,
        epsilon = 1e-3
    );
}

#[tokio::test]
async fn bundled_maps_are_listed_by_file_stem_and_read_only() {
    let app = spawn_app().await;
    let list: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    let maps = list["maps"].as_array().unwrap();
    for id in ["fig7-a", "fig7-d", "warehouse", "arena"] {
        let map = maps.iter().find(|m| m["id"] == id).unwrap_or_else(|| panic!("{id} not bundled: {list}"));
        assert_eq!(map["kind"], "bundled");
    }
    let response = app.http.delete(app.url("/v1/maps/warehouse")).send().await.unwrap();
    assert_eq!(response.status(), 409);
}

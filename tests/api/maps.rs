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
    assert_eq!(map["width"], 40);
    assert_eq!(map["height"], 30);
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

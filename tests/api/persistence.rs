//! Uploaded maps survive a restart; half-written or corrupt files do not stop the server.

use serde_json::Value;

use crate::helpers::{room_plan, spawn_with};
use fusion_nav::service::Config;

#[tokio::test]
async fn uploads_are_there_after_a_restart() {
    let config = Config::for_tests();
    let app = spawn_with(config.clone()).await;
    let id = app.upload_room().await;
    let before: Value =
        app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().json().await.unwrap();
    app.stop().await;

    let app = spawn_with(config.clone()).await;
    let after = app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap();
    assert_eq!(after.status(), 200);
    assert_eq!(after.json::<Value>().await.unwrap(), before);
    assert_eq!(app.plan(&room_plan(&id)).await.status(), 200);
    // A deleted upload stays deleted.
    assert_eq!(app.http.delete(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().status(), 204);
    app.stop().await;
    let app = spawn_with(config).await;
    assert_eq!(app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().status(), 404);
}

#[tokio::test]
async fn half_written_and_corrupt_uploads_are_skipped() {
    let config = Config::for_tests();
    let app = spawn_with(config.clone()).await;
    let id = app.upload_room().await;
    app.stop().await;
    let dir = config.data_dir.join("maps");
    // What a kill -9 in the middle of an upload leaves: a temporary file.
    std::fs::write(dir.join("torn-0001.json.tmp"), b"{\"name\": \"torn\", \"form").unwrap();
    // And a file that is not an upload at all.
    std::fs::write(dir.join("garbage-0002.json"), b"not json").unwrap();

    let app = spawn_with(config).await;
    let list: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    let ids: Vec<&str> = list["maps"].as_array().unwrap().iter().filter_map(|m| m["id"].as_str()).collect();
    assert!(ids.contains(&id.as_str()), "{ids:?}");
    assert!(!ids.iter().any(|i| i.starts_with("torn") || i.starts_with("garbage")), "{ids:?}");
    assert!(!dir.join("torn-0001.json.tmp").exists(), "the temporary file is removed");
}

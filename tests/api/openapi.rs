//! The checked-in OpenAPI document is what the code generates and what the server serves.

use crate::helpers::spawn_app;

#[test]
fn openapi_json_is_up_to_date() {
    let generated = fusion_nav::service::openapi::to_json();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed == generated {
        return;
    }
    // Rewriting is for a developer's machine only: in CI the comparison always stands, so
    // the variable cannot make a stale document pass.
    let update = std::env::var_os("UPDATE_OPENAPI").is_some() && std::env::var_os("CI").is_none();
    assert!(update, "openapi/openapi.json is stale: run `UPDATE_OPENAPI=1 cargo test --test api openapi`");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, &generated).unwrap();
    eprintln!("openapi/openapi.json rewritten: commit it");
}

#[tokio::test]
async fn the_server_serves_the_same_document_and_the_docs() {
    let app = spawn_app().await;
    let served: serde_json::Value =
        app.http.get(app.url("/openapi.json")).send().await.unwrap().json().await.unwrap();
    let generated: serde_json::Value =
        serde_json::from_str(&fusion_nav::service::openapi::to_json()).unwrap();
    assert_eq!(served, generated);
    for path in [
        "/v1/maps",
        "/v1/maps/{id}",
        "/v1/maps/{id}/image.png",
        "/v1/plan",
        "/v1/sessions",
        "/v1/sessions/ws",
        "/healthz",
        "/metrics",
    ] {
        assert!(served["paths"].get(path).is_some(), "{path} undocumented");
    }
    for schema in ["ClientMessage", "ServerMessage", "ErrorBody", "PlanResponse", "MapUpload"] {
        assert!(served["components"]["schemas"].get(schema).is_some(), "{schema} missing");
    }
    let docs = app.http.get(app.url("/docs/")).send().await.unwrap();
    assert_eq!(docs.status(), 200);
    assert!(docs.text().await.unwrap().contains("swagger"), "the Swagger UI page");
    let js = app.http.get(app.url("/docs/swagger-ui-bundle.js")).send().await.unwrap();
    assert_eq!(js.status(), 200, "the UI's script is embedded");
}

//! `POST /v1/plan`: the answer has the shape of `fusion-nav plan --json`.

use serde_json::Value;

use crate::helpers::{room_plan, spawn_app};

#[tokio::test]
async fn plan_answers_the_plan_json_shape() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let response = app.plan(&room_plan(&id)).await;
    assert_eq!(response.status(), 200);
    let plan: Value = response.json().await.unwrap();
    assert_eq!(plan["found"], true);
    assert_eq!(plan["planner"], "improved");
    assert!(plan["fallback"].is_boolean());
    for key in ["expanded", "opened", "time_ms"] {
        assert!(plan["search"][key].is_number(), "search.{key}: {plan}");
    }
    for kind in ["raw", "simplified", "smoothed"] {
        let path = &plan["paths"][kind];
        for key in ["points", "length_m", "turning_angle_deg", "turning_points"] {
            assert!(!path[key].is_null(), "paths.{kind}.{key}: {plan}");
        }
        let points = path["points"].as_array().unwrap();
        let first = points.first().unwrap();
        let last = points.last().unwrap();
        approx::assert_abs_diff_eq!(first[0].as_f64().unwrap(), 1.0, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(last[0].as_f64().unwrap(), 5.0, epsilon = 1e-9);
        // The wall reaches down to y = 1.5, so the path must pass below it.
        let lowest = points.iter().map(|p| p[1].as_f64().unwrap()).fold(f64::INFINITY, f64::min);
        assert!(lowest < 1.5, "{kind} path stays above the wall's end: {lowest}");
    }
}

#[tokio::test]
async fn classic_planner_is_selectable() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let mut body = room_plan(&id);
    body["planner"] = "classic".into();
    let plan: Value = app.plan(&body).await.json().await.unwrap();
    assert_eq!(plan["planner"], "classic");
}

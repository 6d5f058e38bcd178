//! Keep-out zones at run time: added, listed and deleted over REST, persisted, avoided by
//! REST plans and by running robot sessions.

use serde_json::{Value, json};

use crate::helpers::{TestApp, WsClient, eventually, open_room_upload, spawn_app, spawn_with};
use fusion_nav::service::Config;

/// The zone of these tests: x 2.5 to 3.5 m, y 0.8 to 3.2 m, across the open room's middle.
const ZONE: [[f64; 2]; 4] = [[2.5, 0.8], [3.5, 0.8], [3.5, 3.2], [2.5, 3.2]];

fn inside_zone(p: &Value) -> bool {
    let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
    (2.5..=3.5).contains(&x) && (0.8..=3.2).contains(&y)
}

async fn upload_open_room(app: &TestApp) -> String {
    let response = app.upload(&open_room_upload()).await;
    assert_eq!(response.status(), 201);
    response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned()
}

fn across(map_id: &str) -> Value {
    json!({"map_id": map_id, "start": {"x": 1.0, "y": 2.0}, "goal": {"x": 5.0, "y": 2.0}, "robot_radius": 0.1})
}

/// Plans across the room: the smoothed path's length, its points and the map revision.
async fn plan_across(app: &TestApp, map_id: &str) -> (f64, Vec<Value>, u64) {
    let response = app.plan(&across(map_id)).await;
    assert_eq!(response.status(), 200);
    let body: Value = response.json().await.unwrap();
    let smoothed = &body["paths"]["smoothed"];
    let points = smoothed["points"].as_array().unwrap().clone();
    (smoothed["length_m"].as_f64().unwrap(), points, body["map_revision"].as_u64().unwrap())
}

async fn add_zone(app: &TestApp, map_id: &str, body: &Value) -> reqwest::Response {
    app.http.post(app.url(&format!("/v1/maps/{map_id}/zones"))).json(body).send().await.unwrap()
}

async fn get_json(app: &TestApp, path: &str) -> Value {
    let response = app.http.get(app.url(path)).send().await.unwrap();
    assert_eq!(response.status(), 200, "{path}");
    response.json().await.unwrap()
}

async fn delete(app: &TestApp, path: &str) -> reqwest::Response {
    app.http.delete(app.url(path)).send().await.unwrap()
}

#[tokio::test]
async fn a_zone_is_avoided_until_it_is_deleted_and_each_change_raises_the_revision() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let (direct, _, revision) = plan_across(&app, &id).await;
    assert_eq!(revision, 0);
    assert!((direct - 4.0).abs() < 0.05, "{direct}");

    let response = add_zone(&app, &id, &json!({"polygon": ZONE, "name": "spill"})).await;
    assert_eq!(response.status(), 201);
    let zone: Value = response.json().await.unwrap();
    assert_eq!(
        zone,
        json!({"id": "z1", "polygon": ZONE, "name": "spill", "expires_at": null, "map_revision": 1})
    );
    let list = get_json(&app, &format!("/v1/maps/{id}/zones")).await;
    assert_eq!(list, json!({"map_id": id, "map_revision": 1, "zones": [zone]}));
    let info = get_json(&app, &format!("/v1/maps/{id}")).await;
    assert_eq!((info["map_revision"].as_u64(), info["zones"].as_u64()), (Some(1), Some(1)), "{info}");

    let (around, points, revision) = plan_across(&app, &id).await;
    assert_eq!(revision, 1);
    assert!(around > direct + 1.0, "the way around ({around} m) is longer than the way through ({direct} m)");
    assert!(!points.iter().any(inside_zone), "the path crosses the zone: {points:?}");
    assert!(
        points.windows(2).all(|w| {
            let step = (w[1][0].as_f64().unwrap() - w[0][0].as_f64().unwrap())
                .hypot(w[1][1].as_f64().unwrap() - w[0][1].as_f64().unwrap());
            step < 0.1
        }),
        "the points are close enough for the check to mean something"
    );

    assert_eq!(delete(&app, &format!("/v1/maps/{id}/zones/z1")).await.status(), 204);
    let (again, _, revision) = plan_across(&app, &id).await;
    assert_eq!(revision, 2);
    assert!((again - direct).abs() < 1e-9, "{again} {direct}");
    let list = get_json(&app, &format!("/v1/maps/{id}/zones")).await;
    assert_eq!(list, json!({"map_id": id, "map_revision": 2, "zones": []}));

    let gone = delete(&app, &format!("/v1/maps/{id}/zones/z1")).await;
    assert_eq!(gone.status(), 404);
    let body: Value = gone.json().await.unwrap();
    assert_eq!(body["error"]["code"], "zone_not_found", "{body}");
    assert_eq!(body["error"]["message"], format!("map `{id}` has no keep-out zone `z1`"));
    for response in [
        add_zone(&app, "nowhere", &json!({"polygon": ZONE})).await,
        app.http.get(app.url("/v1/maps/nowhere/zones")).send().await.unwrap(),
        delete(&app, "/v1/maps/nowhere/zones/z1").await,
    ] {
        assert_eq!(response.status(), 404);
        assert_eq!(response.json::<Value>().await.unwrap()["error"]["code"], "map_not_found");
    }
}

#[tokio::test]
async fn zones_of_uploaded_and_bundled_maps_survive_a_restart() {
    let config = Config::for_tests();
    let app = spawn_with(config.clone()).await;
    let id = upload_open_room(&app).await;
    assert_eq!(add_zone(&app, &id, &json!({"polygon": ZONE})).await.status(), 201);
    let bundled = json!({"polygon": [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]], "expires_in_s": 3600});
    let response = add_zone(&app, "arena", &bundled).await;
    assert_eq!(response.status(), 201);
    let arena_zone: Value = response.json().await.unwrap();
    assert!(arena_zone["expires_at"].as_f64().is_some_and(|at| at > 1.7e9), "{arena_zone}");
    let before = get_json(&app, &format!("/v1/maps/{id}/zones")).await;
    let arena_before = get_json(&app, "/v1/maps/arena/zones").await;
    app.stop().await;
    let files = std::fs::read_dir(config.data_dir.join("zones")).unwrap();
    let mut names: Vec<String> = files.map(|f| f.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    let mut want = [format!("{id}.json"), "arena.json".into()];
    want.sort();
    assert_eq!(names, want);

    let app = spawn_with(config).await;
    assert_eq!(get_json(&app, &format!("/v1/maps/{id}/zones")).await, before);
    assert_eq!(get_json(&app, "/v1/maps/arena/zones").await, arena_before);
    let (_, points, revision) = plan_across(&app, &id).await;
    assert_eq!(revision, 1);
    assert!(!points.iter().any(inside_zone), "still avoided after the restart");
    // A deleted map takes its zones file with it.
    assert_eq!(delete(&app, &format!("/v1/maps/{id}")).await.status(), 204);
    assert!(!app.state().config.data_dir.join("zones").join(format!("{id}.json")).exists());
}

#[tokio::test]
async fn bad_zones_are_refused_with_their_code_and_what_is_wrong() {
    let mut config = Config::for_tests();
    config.max_zones_per_map = 2;
    let app = spawn_with(config).await;
    let id = upload_open_room(&app).await;
    let many: Vec<[f64; 2]> = (0..129)
        .map(|i| {
            let a = i as f64 / 129.0 * std::f64::consts::TAU;
            [3.0 + a.cos(), 2.0 + a.sin()]
        })
        .collect();
    let cases: Vec<(Value, u16, &str, &str)> = vec![
        (json!({"polygon": ZONE, "expire": 5}), 400, "bad_request", "unknown field `expire`"),
        (json!({"polygon": "square"}), 400, "bad_request", "polygon"),
        (json!({"name": "x"}), 400, "bad_request", "missing field `polygon`"),
        (
            json!({"polygon": [[1, 1], [2, 1]]}),
            422,
            "invalid_zone",
            "polygon: a polygon needs at least 3 vertices, got 2",
        ),
        (
            json!({"polygon": many}),
            422,
            "invalid_zone",
            "polygon: a polygon may have at most 128 vertices, got 129",
        ),
        (
            json!({"polygon": [[1, 1], [2, 1], [2e6, 2]]}),
            422,
            "invalid_zone",
            "polygon: vertex 2 lies beyond",
        ),
        (
            json!({"polygon": [[1, 1], [2, 1], [2, 1], [1, 2]]}),
            422,
            "invalid_zone",
            "polygon: vertex 2 repeats the vertex before it",
        ),
        (
            json!({"polygon": [[1, 1], [2, 2], [2, 1], [1, 2]]}),
            422,
            "invalid_zone",
            "polygon: the polygon crosses itself: edge 0 meets edge 2",
        ),
        (
            json!({"polygon": [[1, 1], [2, 2], [3, 3]]}),
            422,
            "invalid_zone",
            "polygon: the polygon is degenerate",
        ),
        (
            json!({"polygon": [[10, 10], [11, 10], [11, 11]]}),
            422,
            "invalid_zone",
            "does not overlap the map, x 0.000 to 6.000 m",
        ),
        (
            json!({"polygon": ZONE, "expires_in_s": 0.5}),
            422,
            "invalid_zone",
            "expires_in_s must lie in [1, 2592000] seconds, got 0.5",
        ),
        (
            json!({"polygon": ZONE, "expires_in_s": 3e6}),
            422,
            "invalid_zone",
            "expires_in_s must lie in [1, 2592000] seconds",
        ),
        (
            json!({"polygon": ZONE, "name": "n".repeat(129)}),
            422,
            "invalid_zone",
            "name is 129 bytes, more than the limit of 128",
        ),
    ];
    for (body, status, code, message) in cases {
        let response = add_zone(&app, &id, &body).await;
        assert_eq!(response.status(), status, "{body}");
        let error: Value = response.json().await.unwrap();
        assert_eq!(error["error"]["code"], code, "{body}: {error}");
        let text = error["error"]["message"].as_str().unwrap();
        assert!(text.contains(message), "{body}: {text}");
    }
    // Nothing was stored.
    assert_eq!(get_json(&app, &format!("/v1/maps/{id}/zones")).await["map_revision"], 0);
    for _ in 0..2 {
        assert_eq!(add_zone(&app, &id, &json!({"polygon": ZONE})).await.status(), 201);
    }
    let full = add_zone(&app, &id, &json!({"polygon": ZONE})).await;
    assert_eq!(full.status(), 409);
    let error: Value = full.json().await.unwrap();
    assert_eq!(error["error"]["code"], "too_many_zones");
    assert_eq!(
        error["error"]["message"],
        format!("map `{id}` already has 2 keep-out zones, the limit; delete one first")
    );
}

#[tokio::test]
async fn a_goal_in_a_zone_is_refused_and_a_start_in_one_leaves_it_first() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    assert_eq!(add_zone(&app, &id, &json!({"polygon": ZONE})).await.status(), 201);
    let mut into = across(&id);
    into["goal"] = json!({"x": 3.0, "y": 2.0});
    let response = app.plan(&into).await;
    assert_eq!(response.status(), 422);
    let error: Value = response.json().await.unwrap();
    assert_eq!(error["error"]["code"], "goal_in_keep_out", "{error}");
    assert!(
        error["error"]["message"].as_str().unwrap().starts_with("goal (3.000, 2.000) is in a keep-out zone")
    );

    let mut out = across(&id);
    out["start"] = json!({"x": 2.7, "y": 2.0});
    let response = app.plan(&out).await;
    assert_eq!(response.status(), 200);
    let body: Value = response.json().await.unwrap();
    let exit = &body["keep_out_exit"];
    // The nearest way out is the left side, x = 2.5, plus the robot's radius.
    assert!(!inside_zone(exit) && exit[0].as_f64().unwrap() < 2.5, "{exit}");
    let points = body["paths"]["smoothed"]["points"].as_array().unwrap();
    assert_eq!(points[0], json!([2.7, 2.0]));
    let outside = points.iter().position(|p| !inside_zone(p)).unwrap();
    assert!(points[outside..].iter().all(|p| !inside_zone(p)), "once out, the path stays out");
    assert!(outside <= 10, "out within about half a metre: {outside} points");
}

#[tokio::test]
async fn an_expired_zone_stops_applying_and_is_removed() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let response = add_zone(&app, &id, &json!({"polygon": ZONE, "expires_in_s": 1})).await;
    assert_eq!(response.status(), 201);
    let (around, _, _) = plan_across(&app, &id).await;
    assert!(around > 5.0, "{around}");
    let path = format!("/v1/maps/{id}/zones");
    let expired = eventually(200, std::time::Duration::from_millis(100), || async {
        get_json(&app, &path).await["zones"].as_array().is_some_and(Vec::is_empty)
    })
    .await;
    assert!(expired, "the zone expired within 20 s");
    assert_eq!(get_json(&app, &path).await["map_revision"], 2, "the expiry is a change");
    let (direct, _, revision) = plan_across(&app, &id).await;
    assert!(direct < 4.05 && revision == 2, "{direct} {revision}");
    let file = std::fs::read_to_string(app.state().config.data_dir.join("zones").join(format!("{id}.json")));
    assert_eq!(file.unwrap(), r#"{"revision":2,"zones":[]}"#, "not kept on disk either");
}

/// Sends an update at `pose` (at rest) with `seq`; the replies up to and including its `cmd`.
async fn update(client: &mut WsClient, seq: u64, pose: (f64, f64, f64), v: f64, w: f64) -> Vec<Value> {
    client
        .send(&json!({"type": "update", "seq": seq, "pose": {"x": pose.0, "y": pose.1, "theta": pose.2},
                      "velocity": {"v": v, "w": w}, "dt": 0.1}))
        .await;
    let mut replies = Vec::new();
    loop {
        let message = client.recv().await;
        let done = message["type"] == "cmd";
        assert!(matches!(message["type"].as_str(), Some("cmd" | "path" | "error")), "{message}");
        replies.push(message);
        if done {
            return replies;
        }
    }
}

async fn start_session(app: &TestApp, id: &str, pose: (f64, f64)) -> WsClient {
    let mut client = WsClient::connect(app).await;
    client
        .send(&json!({"type": "start", "map_id": id, "pose": {"x": pose.0, "y": pose.1, "theta": 0.0},
                      "goal": {"x": 5.0, "y": 2.0}, "robot": {"radius": 0.1}}))
        .await;
    let started = client.recv().await;
    assert_eq!(started["type"], "started", "{started}");
    client
}

#[tokio::test]
async fn a_session_whose_path_a_new_zone_crosses_replans_around_it() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let mut client = start_session(&app, &id, (1.0, 2.0)).await;
    let replies = update(&mut client, 1, (1.0, 2.0, 0.0), 0.0, 0.0).await;
    assert_eq!(replies.len(), 1, "{replies:?}");

    assert_eq!(add_zone(&app, &id, &json!({"polygon": ZONE})).await.status(), 201);
    let replies = update(&mut client, 2, (1.0, 2.0, 0.0), 0.0, 0.0).await;
    let [path, cmd] = replies.as_slice() else { panic!("{replies:?}") };
    assert_eq!(
        (path["type"].as_str(), path["reason"].as_str()),
        (Some("path"), Some("map_changed")),
        "{path}"
    );
    let points = path["points"].as_array().unwrap();
    assert_eq!(points[0], json!([1.0, 2.0]), "from the robot");
    assert_eq!(points.last().unwrap(), &json!([5.0, 2.0]), "to the goal");
    assert!(!points.iter().any(inside_zone), "the new path keeps out of the zone: {points:?}");
    assert_eq!(cmd["seq"], 2);

    // A zone the path does not cross changes the map but asks for no new path.
    let aside = json!({"polygon": [[0.2, 0.2], [0.6, 0.2], [0.6, 0.6]]});
    assert_eq!(add_zone(&app, &id, &aside).await.status(), 201);
    let replies = update(&mut client, 3, (1.0, 2.0, 0.0), 0.0, 0.0).await;
    assert_eq!(replies.len(), 1, "{replies:?}");
}

#[tokio::test]
async fn a_robot_inside_a_new_zone_drives_out_of_it_and_on_to_the_goal() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let mut client = start_session(&app, &id, (2.7, 2.0)).await;
    assert_eq!(add_zone(&app, &id, &json!({"polygon": ZONE})).await.status(), 201);
    let (mut x, mut y, mut th) = (2.7, 2.0, 0.0);
    let (mut v, mut w) = (0.0, 0.0);
    let mut left_at = None;
    for seq in 1..=600 {
        let replies = update(&mut client, seq, (x, y, th), v, w).await;
        if seq == 1 {
            let path = &replies[0];
            assert_eq!(path["reason"], "map_changed", "{replies:?}");
            assert_eq!(path["points"][0], json!([2.7, 2.0]), "{path}");
        }
        let cmd = replies.last().unwrap();
        if cmd["mode"] == "arrived" {
            break;
        }
        v = cmd["v"].as_f64().unwrap();
        w = cmd["w"].as_f64().unwrap();
        x += v * th.cos() * 0.1;
        y += v * th.sin() * 0.1;
        th += w * 0.1;
        let inside = inside_zone(&json!([x, y]));
        if let Some(at) = left_at {
            assert!(!inside, "update {seq}: back in the zone at ({x:.2}, {y:.2}) after leaving it at {at}");
        } else if !inside {
            left_at = Some(seq);
        }
    }
    let left_at = left_at.expect("the robot left the zone");
    assert!(left_at < 100, "it took {left_at} updates to leave");
    assert!((x - 5.0).hypot(y - 2.0) < 0.3, "arrived at the goal: ({x:.2}, {y:.2})");
}

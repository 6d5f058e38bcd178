//! Hardening of robot sessions (issue 15): each finding against a real server on a real
//! socket. Every test asserts the error or close code, a generous time bound (it must not
//! hang; these are not latency measurements) and that `/healthz` still answers.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::helpers::{TestApp, WsClient, open_room_upload, spawn_app, spawn_state, spawn_with};
use fusion_nav::service::{AppState, Config};

/// The bound within which every answer here must come: generous, to show no hang.
const BOUND: Duration = Duration::from_secs(10);

const START: (f64, f64) = (1.0, 3.0);
const GOAL: (f64, f64) = (5.0, 3.0);

async fn open_room(app: &TestApp) -> String {
    let response = app.upload(&open_room_upload()).await;
    response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned()
}

fn start_with(map_id: &str, robot: Value) -> Value {
    json!({"type": "start", "map_id": map_id, "pose": {"x": START.0, "y": START.1, "theta": 0.0},
           "goal": {"x": GOAL.0, "y": GOAL.1}, "robot": robot})
}

fn update_with(seq: u64, fields: Value) -> Value {
    let mut update = json!({"type": "update", "seq": seq, "pose": {"x": START.0, "y": START.1, "theta": 0.0},
                            "velocity": {"v": 0.0, "w": 0.0}, "obstacles": {"points": [], "tracks": []}});
    for (key, value) in fields.as_object().unwrap() {
        update[key] = value.clone();
    }
    update
}

/// The next message, which must come within [`BOUND`].
async fn within_bound(client: &mut WsClient) -> Value {
    tokio::time::timeout(BOUND, client.recv_reply()).await.expect("an answer within the bound")
}

async fn started(app: &TestApp, map_id: &str) -> WsClient {
    let mut client = WsClient::connect(app).await;
    client.send(&start_with(map_id, json!({"radius": 0.1}))).await;
    let started = within_bound(&mut client).await;
    assert_eq!(started["type"], "started", "{started}");
    client
}

async fn assert_healthy(app: &TestApp) {
    let health = tokio::time::timeout(BOUND, app.http.get(app.url("/healthz")).send())
        .await
        .expect("healthz within the bound")
        .expect("healthz answers");
    assert_eq!(health.status(), 200);
}

fn assert_error(reply: &Value, code: &str, mentions: &[&str]) {
    assert_eq!(reply["type"], "error", "{reply}");
    assert_eq!(reply["code"], code, "{reply}");
    let message = reply["message"].as_str().unwrap();
    for word in mentions {
        assert!(message.contains(word), "`{message}` does not mention `{word}`");
    }
}

/// Finding 1: an absurd speed (which once allocated 14 PB on the first sensed point) and
/// every other out-of-range parameter is refused, naming the field and its range.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robot_parameters_outside_their_ranges_are_refused_naming_field_and_range() {
    let app = spawn_app().await;
    let id = open_room(&app).await;
    let mut client = WsClient::connect(&app).await;
    let cases = [
        (json!({"max_speed": 1e6}), "robot.max_speed", "[0.01, 2]"),
        (json!({"max_speed": 30.0}), "robot.max_speed", "[0.01, 2]"),
        (json!({"radius": 2.0}), "robot.radius", "[0, 1.5]"),
        (json!({"max_yaw_rate": 100.0}), "robot.max_yaw_rate", "[0.01, 6]"),
        (json!({"max_accel": 0.0}), "robot.max_accel", "[0.01, 5]"),
        (json!({"max_yaw_accel": 1e9}), "robot.max_yaw_accel", "[0.01, 20]"),
    ];
    for (robot, field, range) in cases {
        client.send(&start_with(&id, robot)).await;
        assert_error(&within_bound(&mut client).await, "invalid_robot", &[field, range]);
    }
    // The fastest legal robot runs a step with a sensed point.
    client.send(&start_with(&id, json!({"radius": 0.1, "max_speed": 2.0}))).await;
    assert_eq!(within_bound(&mut client).await["type"], "started");
    client.send(&update_with(1, json!({"obstacles": {"points": [[2.0, 3.5]]}}))).await;
    assert_eq!(within_bound(&mut client).await["type"], "cmd");
    assert_healthy(&app).await;
}

/// Finding 2: a pose far off the map (which once spun a thread for ever in the look-ahead)
/// and every other implausible number is refused with `invalid_message` naming the field;
/// the session goes on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn implausible_updates_are_refused_naming_the_field_and_the_session_goes_on() {
    let app = spawn_app().await;
    let id = open_room(&app).await;
    let mut client = started(&app, &id).await;
    let point = |x: f64| json!([x, 3.0]);
    let track =
        |radius: f64, vx: f64| json!({"id": "t", "x": 2.0, "y": 2.0, "radius": radius, "vx": vx, "vy": 0.0});
    let cases = [
        (json!({"pose": {"x": 1e10, "y": 1e10}}), "pose"),
        (json!({"pose": {"x": -11.0, "y": 3.0}}), "pose"),
        (json!({"dt": 0.0}), "dt"),
        (json!({"dt": 100.0}), "dt"),
        (
            json!({"obstacles": {"points": [point(2.0), point(2.1), point(2.2), point(1e12)]}}),
            "obstacles.points[3]",
        ),
        (json!({"obstacles": {"tracks": [track(50.0, 0.0)]}}), "obstacles.tracks[0].radius"),
        (json!({"obstacles": {"tracks": [track(0.3, 0.0), track(0.3, 1e9)]}}), "obstacles.tracks[1].vx/vy"),
    ];
    for (seq, (fields, field)) in (1..).zip(cases) {
        client.send(&update_with(seq, fields)).await;
        let reply = within_bound(&mut client).await;
        assert_error(&reply, "invalid_message", &[field]);
        assert_eq!(reply["seq"], seq);
    }
    client.send(&update_with(100, json!({}))).await;
    let cmd = within_bound(&mut client).await;
    assert_eq!((cmd["type"].clone(), cmd["seq"].clone()), (json!("cmd"), json!(100)), "{cmd}");
    assert_healthy(&app).await;
}

/// Finding 3: a reported velocity far beyond the limits is clamped, and every command lies
/// inside the robot's limits whatever velocity is reported.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_command_lies_within_the_robot_limits_whatever_velocity_is_reported() {
    let app = spawn_app().await;
    let id = open_room(&app).await;
    let mut client = WsClient::connect(&app).await;
    let (max_speed, max_yaw_rate) = (0.4, 1.0);
    client
        .send(&start_with(&id, json!({"radius": 0.1, "max_speed": max_speed, "max_yaw_rate": max_yaw_rate})))
        .await;
    assert_eq!(within_bound(&mut client).await["type"], "started");
    let reported = [(1e6, 0.0), (-1e6, 1e6), (0.3, -1e6), (1e300, -1e300), (0.2, 0.5), (-0.5, 3.0)];
    for (seq, (v, w)) in (1..).zip(reported) {
        client.send(&update_with(seq, json!({"velocity": {"v": v, "w": w}}))).await;
        let cmd = within_bound(&mut client).await;
        assert_eq!(cmd["type"], "cmd", "{cmd}");
        let (v, w) = (cmd["v"].as_f64().unwrap(), cmd["w"].as_f64().unwrap());
        // The default robot may reverse at 0.1 m/s.
        assert!((-0.1 - 1e-9..=max_speed + 1e-9).contains(&v), "v {v} outside the limits: {cmd}");
        assert!(w.abs() <= max_yaw_rate + 1e-9, "w {w} outside the limits: {cmd}");
    }
    assert_healthy(&app).await;
}

fn tracks(prefix: &str, n: usize) -> Vec<Value> {
    (0..n)
        .map(|i| json!({"id": format!("{prefix}-{i}"), "x": 0.5 + 0.01 * i as f64, "y": 0.5, "radius": 0.1}))
        .collect()
}

/// Finding 4: points and tracks per update are capped (the error names the count and the
/// cap), track ids are bounded, and a stream of fresh track ids does not pile up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn updates_over_the_caps_are_refused_and_fresh_track_ids_do_not_pile_up() {
    let mut config = Config::for_tests();
    config.ws_max_points = 10;
    config.ws_max_tracks = 64;
    config.ws_max_track_id_bytes = 16;
    let app = spawn_with(config).await;
    let id = open_room(&app).await;
    let mut client = started(&app, &id).await;
    let points: Vec<Value> = (0..11).map(|i| json!([0.5 + 0.1 * i as f64, 0.5])).collect();
    client.send(&update_with(1, json!({"obstacles": {"points": points}}))).await;
    assert_error(&within_bound(&mut client).await, "invalid_message", &["11 points", "limit is 10"]);
    client.send(&update_with(2, json!({"obstacles": {"tracks": tracks("a", 65)}}))).await;
    assert_error(&within_bound(&mut client).await, "invalid_message", &["65 tracks", "limit is 64"]);
    let long_id = json!([{"id": "x".repeat(17), "x": 1.0, "y": 1.0, "radius": 0.1}]);
    client.send(&update_with(3, json!({"obstacles": {"tracks": long_id}}))).await;
    assert_error(
        &within_bound(&mut client).await,
        "invalid_message",
        &["obstacles.tracks[0].id", "limit is 16"],
    );
    // 60 updates of 64 fresh ids each at the shortest control period the navigator assumes
    // (1.2 s: longer than a track's timeout, so without the cap on remembered tracks 3200
    // would pile up): all answered within the bound.
    let begun = Instant::now();
    for seq in 10..70 {
        let fresh = tracks(&format!("s{seq}"), 64);
        client.send(&update_with(seq, json!({"dt": 0.02, "obstacles": {"tracks": fresh}}))).await;
        assert_eq!(within_bound(&mut client).await["type"], "cmd");
    }
    assert!(begun.elapsed() < BOUND, "60 updates of fresh tracks took {:?}", begun.elapsed());
    assert_healthy(&app).await;
}

/// Finding 5: connections that have not sent `start` count towards the session limit;
/// the upgrade beyond it is refused with a 503 JSON error, and a slot frees when a
/// connection ends.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_session_limit_counts_connections_that_have_not_started() {
    let mut config = Config::for_tests();
    config.max_sessions = 3;
    let app = spawn_with(config).await;
    let id = open_room(&app).await;
    let mut waiting = Vec::new();
    for _ in 0..2 {
        waiting.push(WsClient::connect(&app).await);
    }
    let running = started(&app, &id).await;
    let refused = tokio_tungstenite::connect_async(app.ws_url()).await.expect_err("the fourth is refused");
    let tokio_tungstenite::tungstenite::Error::Http(response) = refused else {
        panic!("not an HTTP refusal: {refused}");
    };
    assert_eq!(response.status(), 503);
    let body: Value =
        serde_json::from_slice(response.body().as_deref().unwrap_or_default()).expect("JSON body");
    assert_eq!(body["error"]["code"], "overloaded", "{body}");
    drop(running);
    let begun = Instant::now();
    loop {
        if tokio_tungstenite::connect_async(app.ws_url()).await.is_ok() {
            break;
        }
        assert!(begun.elapsed() < BOUND, "no slot freed after a connection ended");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    drop(waiting);
    assert_healthy(&app).await;
}

/// Finding 6: robots come first. With every REST planning slot held (as by long plans) and
/// thirty REST plans queued behind them, a session still starts, and its `goal` is
/// answered, within the bound. The slots are taken directly, so the test does not depend on
/// how long a plan takes on this machine.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_starts_while_rest_plans_saturate_their_slots() {
    let mut config = Config::for_tests();
    config.plan_workers = 1;
    config.plan_queue_timeout_ms = 60_000;
    let app = std::sync::Arc::new(spawn_with(config).await);
    let room = open_room(&app).await;
    let held = app.state().plan_slots.clone().acquire_owned().await.unwrap();
    let rest = json!({"map_id": room, "start": {"x": 1.0, "y": 1.0}, "goal": {"x": 5.0, "y": 3.0}});
    let flood: Vec<_> = (0..30)
        .map(|_| {
            let (app, rest) = (app.clone(), rest.clone());
            tokio::spawn(async move { app.plan(&rest).await.status() })
        })
        .collect();
    // The flood is queued: no REST plan gets through while the slot is held.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(flood.iter().all(|plan| !plan.is_finished()), "a REST plan passed the held slot");
    let begun = Instant::now();
    let mut client = started(&app, &room).await;
    client.send(&json!({"type": "goal", "x": 2.0, "y": 1.0})).await;
    let path = tokio::time::timeout(BOUND, client.recv()).await.expect("the new path within the bound");
    assert_eq!((path["type"].clone(), path["reason"].clone()), (json!("path"), json!("goal")), "{path}");
    assert!(begun.elapsed() < BOUND, "start and goal took {:?}", begun.elapsed());
    // Released, the queued REST plans go through.
    drop(held);
    for plan in flood {
        assert_eq!(plan.await.unwrap(), 200);
    }
    assert_healthy(&app).await;
}

/// Finding 7: `DELETE /v1/sessions/{id}` ends a session whose step is still running: the
/// client gets its close frame and the session leaves the list well before the step ends.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delete_ends_a_session_while_its_step_is_running() {
    let gate = std::sync::Arc::new(crate::helpers::Gate::default());
    let state = AppState::new(Config::for_tests())
        .unwrap()
        .with_controllers(crate::helpers::slow_searches(gate.clone()));
    let app = spawn_state(state).await;
    let id = open_room(&app).await;
    let mut client = WsClient::connect(&app).await;
    client.send(&start_with(&id, json!({"radius": 0.1}))).await;
    let started = within_bound(&mut client).await;
    let session_id = started["session_id"].as_str().unwrap().to_owned();
    // 2.5 m off the path: the step replans, and its search waits at the closed gate.
    client.send(&update_with(1, json!({"pose": {"x": 3.0, "y": 0.5, "theta": 0.0}}))).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let ended = app.http.delete(app.url(&format!("/v1/sessions/{session_id}"))).send().await.unwrap();
    assert_eq!(ended.status(), 204);
    // Closed while the step is still blocked (the gate stays shut until the end).
    let close = tokio::time::timeout(BOUND, client.recv()).await.expect("closed while the step runs");
    assert_eq!((close["type"].clone(), close["code"].clone()), (json!("close"), json!(1000)), "{close}");
    let list: Value = app.http.get(app.url("/v1/sessions")).send().await.unwrap().json().await.unwrap();
    assert!(list["sessions"].as_array().unwrap().is_empty(), "{list}");
    assert_healthy(&app).await;
    gate.set(true);
}

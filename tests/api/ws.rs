//! WebSocket robot sessions through real sockets.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{
    Gate, WsClient, drive, drive_paced, open_room_upload, slow_searches, spawn_app, spawn_state, spawn_with,
};
use fusion_nav::service::{AppState, Config};

const START: (f64, f64, f64) = (1.0, 3.0, 0.0);
const GOAL: (f64, f64) = (5.0, 3.0);

/// The room without its wall: the navigator can stall just past a wall's end, and these
/// tests are about the service, not the local planner.
async fn upload_open_room(app: &crate::helpers::TestApp) -> String {
    let response = app.upload(&open_room_upload()).await;
    response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned()
}

fn start_message(map_id: &str) -> Value {
    json!({"type": "start", "map_id": map_id, "pose": {"x": START.0, "y": START.1, "theta": START.2},
           "goal": {"x": GOAL.0, "y": GOAL.1}, "robot": {"radius": 0.1}})
}

fn update(seq: u64) -> Value {
    json!({"type": "update", "seq": seq, "pose": {"x": START.0, "y": START.1, "theta": START.2},
           "velocity": {"v": 0.0, "w": 0.0}, "obstacles": {"points": [], "tracks": []}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_drives_the_robot_to_the_goal_one_cmd_per_update() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let run = drive(&app, &id, START, GOAL, 2000).await;
    assert!(run.arrived, "not arrived after {} updates, at {:?}", run.updates, run.final_pose);
    let (x, y) = run.final_pose;
    assert!(
        ((x - GOAL.0).powi(2) + (y - GOAL.1).powi(2)).sqrt() < 0.3,
        "arrived far from the goal: {x}, {y}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_messages_get_errors_and_the_session_goes_on() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let mut client = WsClient::connect(&app).await;
    client.send(&update(1)).await;
    assert_eq!(client.recv().await["code"], "not_started");
    client.ws.send(Message::text("not json")).await.unwrap();
    assert_eq!(client.recv().await["code"], "malformed_json");
    client.send(&json!({"type": "dance"})).await;
    assert_eq!(client.recv().await["code"], "invalid_message");
    client
        .send(&json!({"type": "start", "map_id": "nope", "pose": {"x": 0, "y": 0}, "goal": {"x": 1, "y": 1}}))
        .await;
    assert_eq!(client.recv().await["code"], "map_not_found");
    let mut blocked = start_message(&id);
    blocked["goal"] = json!({"x": 3.05, "y": 3.0});
    client.send(&blocked).await;
    assert_eq!(client.recv().await["code"], "goal_blocked");

    client.send(&start_message(&id)).await;
    let started = client.recv().await;
    assert_eq!(started["type"], "started", "{started}");
    client.send(&start_message(&id)).await;
    assert_eq!(client.recv().await["code"], "already_started");
    client.send(&update(5)).await;
    assert_eq!(client.recv_reply().await["seq"], 5);
    client.send(&update(5)).await;
    let repeated = client.recv().await;
    assert_eq!(repeated["code"], "out_of_order");
    assert_eq!(repeated["seq"], 5);
    client.send(&update(3)).await;
    assert_eq!(client.recv().await["code"], "out_of_order");
    client.send(&update(6)).await;
    let cmd = client.recv_reply().await;
    assert_eq!(cmd["type"], "cmd");
    assert_eq!(cmd["seq"], 6);

    // A new goal replans and sends the path.
    client.send(&json!({"type": "goal", "goal": {"x": 5.0, "y": 0.5}})).await;
    let path = client.recv().await;
    assert_eq!(path["type"], "path", "{path}");
    assert_eq!(path["reason"], "goal");
    let last = path["points"].as_array().unwrap().last().unwrap().clone();
    approx::assert_abs_diff_eq!(last[1].as_f64().unwrap(), 0.5, epsilon = 1e-6);

    client.send(&json!({"type": "stop"})).await;
    let close = client.recv().await;
    assert_eq!(close["type"], "close");
    assert_eq!(close["code"], 1000);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_are_listed_and_can_be_ended() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let mut client = WsClient::connect(&app).await;
    client.send(&start_message(&id)).await;
    let started = client.recv().await;
    let session_id = started["session_id"].as_str().unwrap().to_owned();
    client.send(&update(1)).await;
    client.recv_reply().await;
    let list: Value = app.http.get(app.url("/v1/sessions")).send().await.unwrap().json().await.unwrap();
    let session =
        list["sessions"].as_array().unwrap().iter().find(|s| s["id"] == session_id.as_str()).unwrap().clone();
    assert_eq!(session["map_id"], id.as_str());
    assert_eq!(session["updates"], 1);
    approx::assert_abs_diff_eq!(session["goal"]["x"].as_f64().unwrap(), GOAL.0);
    approx::assert_abs_diff_eq!(session["pose"]["x"].as_f64().unwrap(), START.0);
    assert!(session["mode"].is_string());

    let ended = app.http.delete(app.url(&format!("/v1/sessions/{session_id}"))).send().await.unwrap();
    assert_eq!(ended.status(), 204);
    let close = client.recv().await;
    assert_eq!(close["type"], "close", "{close}");
    assert_eq!(close["code"], 1000);
    let metrics = app.http.get(app.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert!(metrics.contains("fusion_nav_sessions_open 0"), "{metrics}");
    assert!(metrics.contains("fusion_nav_commands_total 1"), "{metrics}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_concurrent_sessions_all_arrive() {
    let app = std::sync::Arc::new(spawn_app().await);
    // One map each: robots on one map are a fleet, and fifty on one goal would queue.
    let mut maps = Vec::new();
    for _ in 0..50 {
        maps.push(upload_open_room(&app).await);
    }
    let runs: Vec<_> = (0..50)
        .map(|i| {
            let app = app.clone();
            let id = maps[i].clone();
            // Starts spread along the left half, all going to the same goal.
            let start = (0.5 + 0.05 * (i % 10) as f64, 0.6 + 0.6 * (i / 10) as f64, 0.0);
            // Paced like a fast robot (200 Hz): the test is about concurrency, not speed.
            let pace = Some(Duration::from_millis(5));
            tokio::spawn(async move { drive_paced(&app, &id, start, GOAL, 3000, pace).await })
        })
        .collect();
    for (i, run) in runs.into_iter().enumerate() {
        let run = run.await.unwrap();
        assert!(run.arrived, "session {i} did not arrive: {:?}", run.final_pose);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_client_is_closed_and_the_others_finish() {
    let mut config = Config::for_tests();
    config.ws_max_messages_per_s = 200.0;
    config.ws_burst = 400.0;
    let app = std::sync::Arc::new(spawn_with(config).await);
    let id = upload_open_room(&app).await;
    // The flooder sends updates as fast as it can and never waits for the answers.
    let flooder = {
        let app = app.clone();
        let id = id.clone();
        tokio::spawn(async move {
            let mut client = WsClient::connect(&app).await;
            client.send(&start_message(&id)).await;
            assert_eq!(client.recv().await["type"], "started");
            let (mut sink, mut stream) = client.ws.split();
            let writer = tokio::spawn(async move {
                for seq in 1..=100_000u64 {
                    if sink.send(Message::text(update(seq).to_string())).await.is_err() {
                        break;
                    }
                }
            });
            let mut close = None;
            while let Some(message) = stream.next().await {
                if let Ok(Message::Close(frame)) = message {
                    close = frame.map(|f| (u16::from(f.code), f.reason.to_string()));
                    break;
                }
            }
            writer.abort();
            close
        })
    };
    // Meanwhile well-behaved robots drive to the goal at 100 Hz, half the limit.
    let runs: Vec<_> = (0..5)
        .map(|i| {
            let app = app.clone();
            let id = id.clone();
            let pace = Some(Duration::from_millis(10));
            tokio::spawn(async move {
                drive_paced(&app, &id, (1.0, 0.7 + 0.5 * i as f64, 0.0), GOAL, 3000, pace).await
            })
        })
        .collect();
    let close = tokio::time::timeout(Duration::from_secs(60), flooder).await.unwrap().unwrap();
    let (code, reason) = close.expect("the flooder gets a close frame");
    assert_eq!(code, 1008);
    assert!(reason.contains("rate"), "{reason}");
    for run in runs {
        assert!(run.await.unwrap().arrived);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_messages_and_idle_connections_are_closed_with_a_code() {
    // Two servers, so that the short idle timeout cannot close the big message's
    // connection before the message is read, however slow the machine.
    let mut config = Config::for_tests();
    config.ws_max_message_bytes = 4096;
    let app = spawn_with(config).await;
    let mut idle_config = Config::for_tests();
    idle_config.ws_idle_timeout_ms = 300;
    let idle_app = spawn_with(idle_config).await;
    let mut big = WsClient::connect(&app).await;
    let mut idle = WsClient::connect(&idle_app).await;
    big.ws
        .send(Message::text(format!("{{\"type\": \"stop\", \"pad\": \"{}\"}}", "x".repeat(8192))))
        .await
        .unwrap();
    let close = big.recv().await;
    assert_eq!(close["type"], "close", "{close}");
    assert_eq!(close["code"], 1009);
    let close = idle.recv().await;
    assert_eq!(close["code"], 1001);
    assert_eq!(close["reason"], "idle timeout");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_every_session_with_a_close_frame() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    let mut clients = Vec::new();
    for _ in 0..3 {
        let mut client = WsClient::connect(&app).await;
        client.send(&start_message(&id)).await;
        assert_eq!(client.recv().await["type"], "started");
        clients.push(client);
    }
    let stopping = tokio::spawn(app.stop());
    for mut client in clients {
        let close = client.recv().await;
        assert_eq!(close["type"], "close", "{close}");
        assert_eq!(close["code"], 1001);
        assert_eq!(close["reason"], "server shutting down");
    }
    tokio::time::timeout(Duration::from_secs(10), stopping).await.unwrap().unwrap();
}

/// Opens a session on the open room from [`START`] to [`GOAL`].
async fn started(app: &crate::helpers::TestApp, map_id: &str) -> WsClient {
    let mut client = WsClient::connect(app).await;
    client.send(&start_message(map_id)).await;
    let started = client.recv().await;
    assert_eq!(started["type"], "started", "{started}");
    client
}

fn update_at(seq: u64, x: f64, y: f64, theta: f64) -> Value {
    json!({"type": "update", "seq": seq, "pose": {"x": x, "y": y, "theta": theta},
           "velocity": {"v": 0.0, "w": 0.0}, "obstacles": {"points": [], "tracks": []}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_whose_steps_replan_do_not_delay_the_commands_of_the_others() {
    let gate = std::sync::Arc::new(Gate::default());
    let state = AppState::new(Config::for_tests()).unwrap().with_controllers(slow_searches(gate.clone()));
    let app = std::sync::Arc::new(spawn_state(state).await);
    let id = upload_open_room(&app).await;
    // As many replanning robots as the runtime has async workers: searches run on them
    // would stall every other session.
    let mut replanning = Vec::new();
    for _ in 0..2 {
        replanning.push(started(&app, &id).await);
    }
    let mut others = Vec::new();
    for _ in 0..3 {
        others.push(started(&app, &id).await);
    }
    // 2.5 m off the path along y = 3 (the navigator replans beyond 2 m): both searches
    // start and wait at the closed gate.
    for client in &mut replanning {
        client.send(&update_at(1, 3.0, 0.5, 0.0)).await;
    }
    let rounds = others.iter_mut().map(|client| async move {
        for seq in 1..=10 {
            client.send(&update(seq)).await;
            let cmd = client.recv().await;
            assert_eq!(cmd["type"], "cmd", "{cmd}");
            assert_eq!(cmd["seq"], seq);
        }
    });
    // Every command of the others arrives while the searches are still blocked: had the
    // searches run on the async workers, nothing would arrive until the gate gave up.
    tokio::time::timeout(Duration::from_secs(30), futures_util::future::join_all(rounds))
        .await
        .expect("the others were answered while the searches were blocked");
    for client in &mut replanning {
        assert!(
            tokio::time::timeout(Duration::from_millis(100), client.ws.next()).await.is_err(),
            "a replanning robot was answered before its search could run"
        );
    }
    gate.set(true);
    // The replanning robots get their new path, then their command (same seq).
    for client in &mut replanning {
        let path = client.recv().await;
        assert_eq!(path["type"], "path", "{path}");
        assert_eq!(path["reason"], "replan");
        let cmd = client.recv().await;
        assert_eq!(cmd["type"], "cmd", "{cmd}");
        assert_eq!(cmd["seq"], 1);
    }
    // Within the cooldown the next steps are inline again: answered with the gate closed.
    gate.set(false);
    for client in &mut replanning {
        client.send(&update_at(2, 3.0, 0.5, 0.0)).await;
        let cmd = tokio::time::timeout(Duration::from_secs(30), client.recv()).await.expect("an inline step");
        assert_eq!(cmd["seq"], 2, "{cmd}");
    }
    gate.set(true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_in_the_control_step_ends_only_that_session_with_an_error() {
    let state = AppState::new(Config::for_tests())
        .unwrap()
        .with_controllers(slow_searches(std::sync::Arc::default()));
    let app = spawn_state(state).await;
    let id = upload_open_room(&app).await;
    let mut other = started(&app, &id).await;
    let mut panicking = started(&app, &id).await;
    panicking.send(&update_at(1, START.0, START.1, 1000.0)).await;
    let error = panicking.recv().await;
    assert_eq!(error["type"], "error", "{error}");
    assert_eq!(error["code"], "internal");
    assert_eq!(error["seq"], 1);
    let close = panicking.recv().await;
    assert_eq!(close["type"], "close", "{close}");
    assert_eq!(close["code"], 1011);
    for seq in 1..=3 {
        other.send(&update(seq)).await;
        assert_eq!(other.recv_reply().await["seq"], seq);
    }
    let list: Value = app.http.get(app.url("/v1/sessions")).send().await.unwrap().json().await.unwrap();
    assert_eq!(list["sessions"].as_array().unwrap().len(), 1, "{list}");
}

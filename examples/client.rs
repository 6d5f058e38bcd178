//! A fleet manager's client of the fusion-nav service, to copy from:
//!
//! 1. upload a map over REST (`POST /v1/maps`, the JSON-grid format),
//! 2. plan a global path on it (`POST /v1/plan`),
//! 3. drive a simulated robot to the goal through a WebSocket session
//!    (`GET /v1/sessions/ws`: `start`, then one `update` per control period, each answered
//!    by one `cmd` with the same `seq`, until `arrived`),
//! 4. delete the map.
//!
//! Run a server (`cargo run --release`), then:
//!
//! ```text
//! cargo run --example client -- http://127.0.0.1:8080
//! ```
//!
//! Set `FUSION_NAV_API_TOKEN` when the server requires a bearer token.
//!
//! The messages are built here with `serde_json::json!`, as a client in another crate or
//! language would write them; their types are `fusion_nav::wire` (`ClientMessage`,
//! `ServerMessage`, the map upload `MapUpload`, `PlanRequestBody`, `PlanResponse`), the
//! schemas of `openapi/openapi.json`, and `fusion-nav loadtest` (`src/cli/loadtest/`)
//! drives sessions with those types themselves.

use std::time::Duration;

use futures_util::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Control period of the simulated robot, seconds.
const DT_S: f64 = 0.1;
/// Give up after this many control periods.
const MAX_STEPS: u64 = 3_000;

/// A 10 m x 6 m room at 0.1 m per cell, walled, with an inner wall at x = 5 m that
/// leaves a 2.4 m gap at the bottom: rows of `#` (blocked) and `.` (free), top row first.
fn room() -> Value {
    let (width, height) = (100, 60);
    let rows: Vec<String> = (0..height)
        .map(|row| {
            let y_cell = height - 1 - row; // rows are listed from the top
            (0..width)
                .map(|x| {
                    let border = x == 0 || x == width - 1 || y_cell == 0 || y_cell == height - 1;
                    let inner_wall = (50..52).contains(&x) && y_cell >= 25;
                    if border || inner_wall { '#' } else { '.' }
                })
                .collect()
        })
        .collect();
    json!({"rows": rows, "resolution": 0.1, "origin": [0.0, 0.0]})
}

/// Sends a request with the bearer token (when there is one) and returns the JSON body,
/// or the service's `{"error": {"code", "message"}}` as an error.
async fn call(request: reqwest::RequestBuilder, token: Option<&str>) -> Result<Value, Error> {
    let request = match token {
        Some(token) => request.bearer_auth(token),
        None => request,
    };
    let response = request.send().await?;
    let status = response.status();
    let body: Value = response.json().await?;
    if !status.is_success() {
        let error = &body["error"];
        return Err(format!("{status}: {} ({})", error["message"], error["code"]).into());
    }
    Ok(body)
}

#[tokio::main]
async fn main() -> Result<(), Error> {
    let base = std::env::args().nth(1).unwrap_or_else(|| "http://127.0.0.1:8080".to_owned());
    let base = base.trim_end_matches('/').to_owned();
    let token = std::env::var("FUSION_NAV_API_TOKEN").ok().filter(|t| !t.is_empty());
    let token = token.as_deref();
    let http = reqwest::Client::builder().timeout(Duration::from_secs(30)).build()?;

    // 1. Upload the map.
    let upload = json!({"name": "example-room", "format": "grid", "grid": room()});
    let map = call(http.post(format!("{base}/v1/maps")).json(&upload), token).await?;
    let map_id = map["id"].as_str().ok_or("no map id")?.to_owned();
    println!("uploaded map {map_id}: {} x {} cells at {} m", map["width"], map["height"], map["resolution"]);

    // 2. Plan across the room, through the gap.
    let (start, goal) = ([1.5, 4.5], [8.5, 4.5]);
    let request = json!({
        "map_id": map_id,
        "start": {"x": start[0], "y": start[1]},
        "goal": {"x": goal[0], "y": goal[1]},
        "planner": "improved",
        "robot_radius": 0.25,
    });
    let plan = call(http.post(format!("{base}/v1/plan")).json(&request), token).await?;
    let smoothed = &plan["paths"]["smoothed"];
    println!(
        "plan: {:.2} m, {} points, {} nodes expanded in {:.2} ms",
        smoothed["length_m"].as_f64().unwrap_or(f64::NAN),
        smoothed["points"].as_array().map_or(0, Vec::len),
        plan["search"]["expanded"],
        plan["search"]["time_ms"].as_f64().unwrap_or(f64::NAN),
    );

    // 3. A robot session over the WebSocket.
    let ws_url = format!("{}/v1/sessions/ws", base.replacen("http", "ws", 1));
    let mut ws_request = ws_url.as_str().into_client_request()?;
    if let Some(token) = token {
        ws_request.headers_mut().insert("authorization", format!("Bearer {token}").parse()?);
    }
    let (mut ws, _) = tokio_tungstenite::connect_async(ws_request).await?;
    let (mut x, mut y, mut theta) = (start[0], start[1], 0.0_f64);
    let (mut v, mut w) = (0.0_f64, 0.0_f64);
    let start_message = json!({
        "type": "start",
        "map_id": map_id,
        "pose": {"x": x, "y": y, "theta": theta},
        "goal": {"x": goal[0], "y": goal[1]},
        "robot": {"radius": 0.25, "max_speed": 0.8},
    });
    ws.send(Message::text(start_message.to_string())).await?;
    let started = next_json(&mut ws).await?;
    if started["type"] != "started" {
        return Err(format!("session refused: {started}").into());
    }
    println!("session {} started", started["session_id"]);

    let mut arrived = false;
    for seq in 1..=MAX_STEPS {
        // The robot moves for one period with the last command (a unicycle), then reports.
        x += v * theta.cos() * DT_S;
        y += v * theta.sin() * DT_S;
        theta += w * DT_S;
        let update = json!({
            "type": "update",
            "seq": seq,
            "pose": {"x": x, "y": y, "theta": theta},
            "velocity": {"v": v, "w": w},
            "dt": DT_S,
            // What the robot's sensors see: obstacle points and tracked movers, world metres.
            "obstacles": {"points": [], "tracks": []},
        });
        ws.send(Message::text(update.to_string())).await?;
        // Exactly one `cmd` answers each update; `path` (a replan) may come before it and
        // `arrived` after it.
        loop {
            let message = next_json(&mut ws).await?;
            match message["type"].as_str() {
                Some("cmd") if message["seq"] == seq => {
                    v = message["v"].as_f64().unwrap_or(0.0);
                    arrived |= message["mode"] == "arrived";
                    if message["mode"] == "failed" {
                        return Err(format!("the controller gave up at ({x:.2}, {y:.2})").into());
                    }
                    w = message["w"].as_f64().unwrap_or(0.0);
                    if seq % 20 == 0 {
                        println!(
                            "t {:5.1} s  pose ({x:.2}, {y:.2})  v {v:.2}  w {w:.2}  {}",
                            seq as f64 * DT_S,
                            message["mode"]
                        );
                    }
                    break;
                }
                Some("path") => println!(
                    "new path ({}): {} points",
                    message["reason"],
                    message["points"].as_array().map_or(0, Vec::len)
                ),
                Some("arrived") => arrived = true,
                Some("error") => return Err(format!("session error: {message}").into()),
                _ => {}
            }
        }
        if arrived {
            println!("arrived after {:.1} s at ({x:.2}, {y:.2})", seq as f64 * DT_S);
            break;
        }
        // A real robot sleeps until its next control period here; this one runs faster
        // than real time.
    }
    ws.send(Message::text(json!({"type": "stop"}).to_string())).await?;
    let _ =
        tokio::time::timeout(Duration::from_secs(1), async { while let Some(Ok(_)) = ws.next().await {} })
            .await;

    // 4. Clean up.
    let delete = http.delete(format!("{base}/v1/maps/{map_id}"));
    let delete = match token {
        Some(token) => delete.bearer_auth(token),
        None => delete,
    };
    delete.send().await?.error_for_status()?;
    println!("deleted map {map_id}");
    if !arrived {
        return Err("the robot did not arrive".into());
    }
    Ok(())
}

/// The next text message, parsed.
async fn next_json<S>(ws: &mut S) -> Result<Value, Error>
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
            Err(_) => return Err("no answer within 10 s".into()),
            Ok(None) => return Err("the server closed the session".into()),
            Ok(Some(message)) => match message? {
                Message::Text(text) => return Ok(serde_json::from_str(&text)?),
                Message::Close(frame) => return Err(format!("closed: {frame:?}").into()),
                _ => {}
            },
        }
    }
}

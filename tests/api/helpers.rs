//! `spawn_app()`, `TestApp` and fixtures shared by the API tests.

use std::net::SocketAddr;

use fusion_nav::geom::{Point2, Pose};
use fusion_nav::local::{Controller, Goal, Navigator, Observation, PlanOutcome, Step};
use fusion_nav::plan::{PlanError, PlanningMap};
use fusion_nav::service::session::{ControllerFactory, ControllerSpec, SessionController};
use fusion_nav::service::{self, AppState, Config, Server};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// A running server and a client for it.
pub struct TestApp {
    pub addr: SocketAddr,
    pub http: reqwest::Client,
    server: Option<Server>,
}

/// Starts a server with the test configuration.
pub async fn spawn_app() -> TestApp {
    spawn_with(Config::for_tests()).await
}

/// Starts a server with `config` (its `addr` should have port 0).
pub async fn spawn_with(config: Config) -> TestApp {
    spawn_state(AppState::new(config).expect("state")).await
}

/// Starts a server on `state` (its configuration's `addr` should have port 0).
pub async fn spawn_state(state: AppState) -> TestApp {
    let server = service::start(state).await.expect("server starts");
    TestApp { addr: server.addr(), http: reqwest::Client::new(), server: Some(server) }
}

impl TestApp {
    /// `http://addr{path}`.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    /// The WebSocket URL of robot sessions.
    pub fn ws_url(&self) -> String {
        format!("ws://{}/v1/sessions/ws", self.addr)
    }

    /// Shuts the server down and waits until it has stopped. The data dir is kept, for a
    /// restart on the same configuration; dropping a running `TestApp` removes it.
    pub async fn stop(mut self) {
        if let Some(server) = self.server.take() {
            server.shutdown();
            server.stopped().await.expect("clean stop");
        }
    }

    /// The server's state (sessions, store).
    pub fn state(&self) -> &AppState {
        self.server.as_ref().expect("running").state()
    }

    /// Uploads `body` and returns the response.
    pub async fn upload(&self, body: &Value) -> reqwest::Response {
        self.http.post(self.url("/v1/maps")).json(body).send().await.expect("request")
    }

    /// Uploads the room fixture and returns its id.
    pub async fn upload_room(&self) -> String {
        let response = self.upload(&room_upload()).await;
        assert_eq!(response.status(), 201);
        let body: Value = response.json().await.expect("json");
        body["id"].as_str().expect("id").to_owned()
    }

    /// POSTs a plan request.
    pub async fn plan(&self, body: &Value) -> reqwest::Response {
        self.http.post(self.url("/v1/plan")).json(body).send().await.expect("request")
    }
}

impl Drop for TestApp {
    /// Shuts a running server down and removes its data dir (`Config::for_tests` makes a
    /// fresh one under the system temp dir for every server).
    fn drop(&mut self) {
        if let Some(server) = &self.server {
            server.shutdown();
            let _ = std::fs::remove_dir_all(&server.state().config.data_dir);
        }
    }
}

/// A 6 m x 4 m room at 0.1 m/cell: a wall at x = 3.0-3.1 m from the top down to y = 1.5,
/// so a path from the left half to the right half passes below it.
pub fn room_rows() -> Vec<String> {
    (0..40)
        .map(|row| {
            (0..60)
                .map(|col| {
                    let border = row == 0 || row == 39 || col == 0 || col == 59;
                    let wall = col == 30 && row < 25;
                    if border || wall { '#' } else { '.' }
                })
                .collect()
        })
        .collect()
}

/// The room without its wall, as a grid upload.
pub fn open_room_upload() -> Value {
    let rows: Vec<String> = room_rows().into_iter().map(|r| r.replace('#', ".")).collect();
    let n = rows.len();
    let rows: Vec<String> = rows
        .into_iter()
        .enumerate()
        .map(
            |(i, r)| {
                if i == 0 || i == n - 1 { "#".repeat(r.len()) } else { format!("#{}#", &r[1..r.len() - 1]) }
            },
        )
        .collect();
    json!({"name": "open", "format": "grid", "grid": {"rows": rows, "resolution": 0.1, "origin": [0.0, 0.0]}})
}

/// The room as a grid upload.
pub fn room_upload() -> Value {
    json!({"name": "room", "format": "grid", "grid": {"rows": room_rows(), "resolution": 0.1, "origin": [0.0, 0.0]}})
}

/// A plan request across the room's wall.
pub fn room_plan(map_id: &str) -> Value {
    json!({"map_id": map_id, "start": {"x": 1.0, "y": 3.0}, "goal": {"x": 5.0, "y": 3.0}, "robot_radius": 0.1})
}

/// A WebSocket client of one session.
pub struct WsClient {
    pub ws: tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
}

impl WsClient {
    /// Connects.
    pub async fn connect(app: &TestApp) -> Self {
        let (ws, _) = tokio_tungstenite::connect_async(app.ws_url()).await.expect("ws connect");
        Self { ws }
    }

    /// Sends a JSON message.
    pub async fn send(&mut self, value: &Value) {
        self.ws.send(Message::text(value.to_string())).await.expect("ws send");
    }

    /// The next text message as JSON, or the close frame as `{"type": "close", "code", "reason"}`.
    pub async fn recv(&mut self) -> Value {
        loop {
            let message = tokio::time::timeout(std::time::Duration::from_secs(30), self.ws.next())
                .await
                .expect("a message within 30 s");
            match message {
                Some(Ok(Message::Text(text))) => {
                    return serde_json::from_str(&text).expect("server sends JSON");
                }
                Some(Ok(Message::Close(frame))) => {
                    let (code, reason) =
                        frame.map_or((0, String::new()), |f| (u16::from(f.code), f.reason.to_string()));
                    return json!({"type": "close", "code": code, "reason": reason});
                }
                Some(Ok(_)) => continue,
                Some(Err(e)) => return json!({"type": "transport_error", "message": e.to_string()}),
                None => return json!({"type": "eof"}),
            }
        }
    }

    /// The next message that is not `path` or `arrived`.
    pub async fn recv_reply(&mut self) -> Value {
        loop {
            let message = self.recv().await;
            if message["type"] != "path" && message["type"] != "arrived" {
                return message;
            }
        }
    }
}

/// The result of driving a unicycle robot through a session.
pub struct Drive {
    pub arrived: bool,
    pub updates: u64,
    pub final_pose: (f64, f64),
    /// The heading at the end, radians (not normalised).
    pub final_theta: f64,
    /// The `started` message.
    pub started: Value,
}

/// Opens a session from `start` to `goal` on `map_id` and drives the unicycle model
/// (dt = 0.1 s) with the commands until the server says `arrived` or `max_updates` pass.
/// Asserts one `cmd` per `update`, with the same `seq`.
pub async fn drive(
    app: &TestApp,
    map_id: &str,
    start: (f64, f64, f64),
    goal: (f64, f64),
    max_updates: u64,
) -> Drive {
    drive_paced(app, map_id, start, goal, max_updates, None).await
}

/// [`drive`], waiting `pace` between updates when given.
pub async fn drive_paced(
    app: &TestApp,
    map_id: &str,
    start: (f64, f64, f64),
    goal: (f64, f64),
    max_updates: u64,
    pace: Option<std::time::Duration>,
) -> Drive {
    let message = json!({"type": "start", "map_id": map_id, "pose": {"x": start.0, "y": start.1, "theta": start.2},
                         "goal": {"x": goal.0, "y": goal.1}, "robot": {"radius": 0.1}});
    drive_with(app, &message, max_updates, pace).await
}

/// Opens a session with the `start` message `message` and drives the unicycle model
/// (dt = 0.1 s) from its pose with the commands until the server says `arrived` or
/// `max_updates` pass, waiting `pace` between updates when given. Asserts one `cmd` per
/// `update`, with the same `seq`, and an `arrived` message right after the `cmd` that
/// arrives.
pub async fn drive_with(
    app: &TestApp,
    message: &Value,
    max_updates: u64,
    pace: Option<std::time::Duration>,
) -> Drive {
    let pose = &message["pose"];
    let start =
        (pose["x"].as_f64().unwrap(), pose["y"].as_f64().unwrap(), pose["theta"].as_f64().unwrap_or(0.0));
    let mut client = WsClient::connect(app).await;
    client.send(message).await;
    let started = client.recv().await;
    assert_eq!(started["type"], "started", "{started}");
    assert!(started["path"]["points"].as_array().is_some_and(|p| p.len() >= 2), "{started}");
    let (mut x, mut y, mut th) = start;
    let (mut v, mut w) = (0.0, 0.0);
    let dt = 0.1;
    for seq in 1..=max_updates {
        if let Some(pace) = pace {
            tokio::time::sleep(pace).await;
        }
        client
            .send(&json!({"type": "update", "seq": seq, "pose": {"x": x, "y": y, "theta": th},
                          "velocity": {"v": v, "w": w}, "obstacles": {"points": [], "tracks": []}}))
            .await;
        let cmd = client.recv_reply().await;
        assert_eq!(cmd["type"], "cmd", "{cmd}");
        assert_eq!(cmd["seq"], seq, "one cmd per update, same seq: {cmd}");
        v = cmd["v"].as_f64().expect("v");
        w = cmd["w"].as_f64().expect("w");
        x += v * th.cos() * dt;
        y += v * th.sin() * dt;
        th += w * dt;
        if cmd["mode"] == "arrived" {
            let arrived = client.recv().await;
            assert_eq!(
                (arrived["type"].as_str(), arrived["seq"].as_u64()),
                (Some("arrived"), Some(seq)),
                "{arrived}"
            );
            client.send(&json!({"type": "stop"})).await;
            let close = client.recv_reply().await;
            assert_eq!(close["type"], "close", "{close}");
            return Drive { arrived: true, updates: seq, final_pose: (x, y), final_theta: th, started };
        }
    }
    Drive { arrived: false, updates: max_updates, final_pose: (x, y), final_theta: th, started }
}

/// The path of a data file under the repository's `maps/` (e.g. `ros/turtlebot3_world`).
pub fn data(path: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("maps").join(path)
}

/// A gate the resumed steps of [`SlowSearches`] wait at: closed, a resumed step blocks the
/// thread that runs it until the test opens the gate (or a minute passes, so that a broken
/// service fails the test rather than hanging it).
#[derive(Default)]
pub struct Gate {
    open: std::sync::Mutex<bool>,
    opened: std::sync::Condvar,
}

impl Gate {
    /// Blocks until the gate is open (at most a minute).
    pub fn pass(&self) {
        let open = self.open.lock().unwrap();
        let _ =
            self.opened.wait_timeout_while(open, std::time::Duration::from_secs(60), |open| !*open).unwrap();
    }

    /// Opens or closes the gate.
    pub fn set(&self, open: bool) {
        *self.open.lock().unwrap() = open;
        self.opened.notify_all();
    }
}

/// The default navigator, but every step resumed after the plan it asked for (a replan)
/// first waits at the [`Gate`] (on whatever thread resumes it, which also ran the plan),
/// and a pose with theta > 100 rad makes the control step panic: to test where the service
/// runs each half of a step.
pub struct SlowSearches(Navigator, std::sync::Arc<Gate>);

impl Controller for SlowSearches {
    fn global_path(&self) -> &[Point2] {
        self.0.global_path()
    }

    fn step(&mut self, observation: &Observation) -> Step {
        assert!(observation.pose.theta < 100.0, "a test panic in the control step");
        self.0.step(observation)
    }

    fn resume(&mut self, observation: &Observation, outcome: PlanOutcome) -> Step {
        self.1.pass();
        self.0.resume(observation, outcome)
    }
}

impl SessionController for SlowSearches {
    fn set_goal(&mut self, from: Pose, goal: Goal) -> Result<(), PlanError> {
        self.0.set_goal(from, goal)
    }

    fn change_map(&mut self, map: std::sync::Arc<PlanningMap>, from: Pose) -> Result<bool, PlanError> {
        self.0.change_map(map, from)
    }
}

/// The controller factory of [`SlowSearches`] behind `gate`.
pub fn slow_searches(gate: std::sync::Arc<Gate>) -> ControllerFactory {
    std::sync::Arc::new(move |spec: ControllerSpec| {
        Ok(Box::new(SlowSearches(spec.navigator()?, gate.clone())) as Box<dyn SessionController>)
    })
}

/// Whether `check` holds within `tries` attempts, `pause` apart: for states the server
/// reaches on its own time (a slot freed, a session removed).
pub async fn eventually<F, Fut>(tries: usize, pause: std::time::Duration, mut check: F) -> bool
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    for _ in 0..tries {
        if check().await {
            return true;
        }
        tokio::time::sleep(pause).await;
    }
    false
}

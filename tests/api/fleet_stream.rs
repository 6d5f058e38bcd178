//! The live fleet stream (`GET /v1/maps/{id}/fleet`) and `GET /v1/sessions/{id}`, through
//! real sockets: watchers see sessions start, move and end; a late watcher gets them in
//! its snapshot; refusals are exact; a watcher that never reads stalls nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message};

use crate::helpers::{TestApp, WsClient, drive, eventually, open_room_upload, spawn_app, spawn_with};
use fusion_nav::service::Config;

type Socket = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The hang guard of every wait for a message.
const HANG_GUARD: Duration = Duration::from_secs(20);

async fn open_room(app: &TestApp) -> String {
    let response = app.upload(&open_room_upload()).await;
    response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned()
}

/// The upgrade request of `path` (with its query), with a bearer token when given.
fn request(app: &TestApp, path: &str, token: Option<&str>) -> tungstenite::handshake::client::Request {
    let mut request = format!("ws://{}{path}", app.addr).into_client_request().unwrap();
    if let Some(token) = token {
        request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    }
    request
}

/// Opens `path`'s fleet stream, or the refusal's status and JSON body.
async fn connect(app: &TestApp, path: &str, token: Option<&str>) -> Result<Socket, (u16, Value)> {
    match tokio_tungstenite::connect_async(request(app, path, token)).await {
        Ok((socket, _)) => Ok(socket),
        Err(tungstenite::Error::Http(response)) => {
            let body = serde_json::from_slice(response.body().as_deref().unwrap_or_default()).expect("JSON");
            Err((response.status().as_u16(), body))
        }
        Err(error) => panic!("not an HTTP refusal: {error}"),
    }
}

/// The next text message as JSON, `{"type": "close", "code"}` or `{"type": "eof"}`.
async fn recv(socket: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(HANG_GUARD, socket.next()).await.expect("a message in time");
        match message {
            Some(Ok(Message::Text(text))) => return serde_json::from_str(&text).expect("JSON"),
            Some(Ok(Message::Close(frame))) => {
                return json!({"type": "close", "code": frame.map_or(0, |f| u16::from(f.code))});
            }
            Some(Ok(_)) => continue,
            Some(Err(_)) | None => return json!({"type": "eof"}),
        }
    }
}

/// What a watcher has learnt, checked message by message against the stream's promises:
/// a session's first path is `start` (or a snapshot's) and comes before any `robots`
/// that shows it, no `robots` shows an ended session, and a session ends once.
#[derive(Default)]
struct Fleet {
    paths: BTreeMap<String, Value>,
    ended: BTreeMap<String, String>,
    robots: BTreeMap<String, Value>,
    /// Sessions the last snapshot showed, until their next `path`.
    snapshotted: BTreeSet<String>,
    /// The map's revision and zones, as last shown.
    zones: (u64, Value),
}

impl Fleet {
    fn take(&mut self, message: &Value) {
        match message["type"].as_str().unwrap() {
            "snapshot" => {
                self.zones = (message["map_revision"].as_u64().unwrap(), message["zones"].clone());
                self.robots.clear();
                for robot in message["robots"].as_array().unwrap() {
                    let id = robot["session_id"].as_str().unwrap().to_owned();
                    self.paths.insert(id.clone(), robot["path"]["points"].clone());
                    self.snapshotted.insert(id.clone());
                    self.robots.insert(id, robot.clone());
                }
            }
            "path" => {
                let id = message["session_id"].as_str().unwrap().to_owned();
                // A snapshot's events may repeat what it shows (a `start` it already has).
                let first = !self.paths.contains_key(&id) || self.snapshotted.contains(&id);
                assert!(
                    first || message["reason"] != "start",
                    "`start` is a session's first path: {message}"
                );
                assert!(
                    self.paths.contains_key(&id) || message["reason"] == "start",
                    "a session's first path is `start`: {message}"
                );
                self.snapshotted.remove(&id);
                self.paths.insert(id, message["points"].clone());
            }
            "robots" => {
                self.robots.clear();
                for robot in message["robots"].as_array().unwrap() {
                    let id = robot["session_id"].as_str().unwrap().to_owned();
                    assert!(self.paths.contains_key(&id), "robots before its path: {message}");
                    assert!(!self.ended.contains_key(&id), "robots after its end: {message}");
                    self.robots.insert(id, robot.clone());
                }
            }
            "ended" => {
                let id = message["session_id"].as_str().unwrap().to_owned();
                let reason = message["reason"].as_str().unwrap().to_owned();
                assert!(self.ended.insert(id.clone(), reason).is_none(), "ended twice: {message}");
                self.robots.remove(&id);
            }
            "zones" => {
                let revision = message["map_revision"].as_u64().unwrap();
                assert!(revision > self.zones.0, "zones without a new revision: {message}");
                self.zones = (revision, message["zones"].clone());
            }
            other => panic!("unexpected message {other}: {message}"),
        }
    }

    /// Reads until `done` holds (each message checked by [`Fleet::take`]).
    async fn until(&mut self, socket: &mut Socket, mut done: impl FnMut(&Self) -> bool) {
        while !done(self) {
            let message = recv(socket).await;
            self.take(&message);
        }
    }
}

/// A robot driven through a session: the unicycle model at dt = 0.1 s.
struct Robot {
    client: WsClient,
    id: String,
    points: Value,
    pose: (f64, f64, f64),
    velocity: (f64, f64),
    seq: u64,
    local_goal: Value,
}

impl Robot {
    async fn start(app: &TestApp, map: &str, at: (f64, f64), goal: (f64, f64)) -> Self {
        let mut client = WsClient::connect(app).await;
        client
            .send(&json!({"type": "start", "map_id": map, "pose": {"x": at.0, "y": at.1, "theta": 0.0},
                          "goal": {"x": goal.0, "y": goal.1}, "robot": {"radius": 0.1}}))
            .await;
        let started = client.recv().await;
        assert_eq!(started["type"], "started", "{started}");
        Self {
            client,
            id: started["session_id"].as_str().unwrap().to_owned(),
            points: started["path"]["points"].clone(),
            pose: (at.0, at.1, 0.0),
            velocity: (0.0, 0.0),
            seq: 0,
            local_goal: Value::Null,
        }
    }

    /// One update with the current pose and velocity; drives on with the command.
    async fn step(&mut self) -> Value {
        self.seq += 1;
        let (x, y, th) = self.pose;
        let update = json!({"type": "update", "seq": self.seq, "pose": {"x": x, "y": y, "theta": th},
                            "velocity": {"v": self.velocity.0, "w": self.velocity.1}});
        self.client.send(&update).await;
        let cmd = self.client.recv_reply().await;
        assert_eq!((cmd["type"].as_str(), cmd["seq"].as_u64()), (Some("cmd"), Some(self.seq)), "{cmd}");
        let (v, w) = (cmd["v"].as_f64().unwrap(), cmd["w"].as_f64().unwrap());
        self.pose = (x + v * th.cos() * 0.1, y + v * th.sin() * 0.1, th + w * 0.1);
        self.velocity = (v, w);
        self.local_goal = cmd["local_goal"].clone();
        cmd
    }

    /// Whether `robot` (a `robots` entry) shows the last update this robot sent.
    fn shown_by(&self, robot: &Value, sent_pose: (f64, f64), sent_velocity: (f64, f64)) -> bool {
        let close = |a: &Value, b: f64| (a.as_f64().unwrap() - b).abs() < 1e-9;
        close(&robot["pose"]["x"], sent_pose.0)
            && close(&robot["pose"]["y"], sent_pose.1)
            && close(&robot["velocity"]["v"], sent_velocity.0)
            && close(&robot["velocity"]["w"], sent_velocity.1)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_sees_two_sessions_start_move_and_end() {
    let app = spawn_app().await;
    let map = open_room(&app).await;
    let mut watcher = connect(&app, &format!("/v1/maps/{map}/fleet?rate=20"), None).await.expect("watcher");
    let snapshot = recv(&mut watcher).await;
    assert_eq!(snapshot, json!({"type": "snapshot", "map_revision": 0, "robots": [], "zones": []}));
    let mut fleet = Fleet::default();
    let mut robots = [
        Robot::start(&app, &map, (1.0, 3.0), (5.0, 3.0)).await,
        Robot::start(&app, &map, (1.0, 1.0), (5.0, 1.0)).await,
    ];
    fleet.until(&mut watcher, |f| robots.iter().all(|r| f.paths.contains_key(&r.id))).await;
    for robot in &robots {
        assert_eq!(fleet.paths[&robot.id], robot.points, "the `path` is the `started` path");
    }
    let mut last_x = [1.0, 1.0];
    for _round in 0..3 {
        let mut sent = Vec::new();
        for _ in 0..10 {
            sent.clear();
            for robot in &mut robots {
                let (pose, velocity) = ((robot.pose.0, robot.pose.1), robot.velocity);
                robot.step().await;
                sent.push((pose, velocity));
            }
        }
        // The stream catches up with the latest state: both robots as last reported.
        fleet
            .until(&mut watcher, |f| {
                robots.iter().zip(&sent).all(|(r, (pose, velocity))| {
                    f.robots.get(&r.id).is_some_and(|shown| r.shown_by(shown, *pose, *velocity))
                })
            })
            .await;
        for (i, robot) in robots.iter().enumerate() {
            let shown = &fleet.robots[&robot.id];
            assert_eq!(
                (shown["radius"].as_f64(), shown["mode"].as_str()),
                (Some(0.1), Some("track")),
                "{shown}"
            );
            assert_eq!(shown["local_goal"], robot.local_goal, "{shown}");
            let x = shown["pose"]["x"].as_f64().unwrap();
            assert!(x > last_x[i], "robot {i} moves on: {x} after {}", last_x[i]);
            last_x[i] = x;
        }
    }
    let [mut stopped, mut closed] = robots;
    stopped.client.send(&json!({"type": "stop"})).await;
    assert_eq!(stopped.client.recv().await["code"], 1000);
    closed.client.ws.close(None).await.unwrap();
    fleet.until(&mut watcher, |f| f.ended.len() == 2).await;
    assert_eq!(fleet.ended[&stopped.id], "stopped");
    assert_eq!(fleet.ended[&closed.id], "closed");
    fleet.until(&mut watcher, |f| f.robots.is_empty()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_sees_zones_come_and_go_and_the_path_they_change() {
    let app = spawn_app().await;
    let map = open_room(&app).await;
    let mut robot = Robot::start(&app, &map, (1.0, 3.0), (5.0, 3.0)).await;
    let mut watcher = connect(&app, &format!("/v1/maps/{map}/fleet?rate=20"), None).await.expect("watcher");
    let mut fleet = Fleet::default();
    fleet.take(&recv(&mut watcher).await);
    assert_eq!(fleet.zones, (0, json!([])), "no zones yet");

    let zones = app.url(&format!("/v1/maps/{map}/zones"));
    let square = json!({"polygon": [[2.5, 2.5], [3.5, 2.5], [3.5, 3.5], [2.5, 3.5]], "name": "spill"});
    let created: Value = app.http.post(&zones).json(&square).send().await.unwrap().json().await.unwrap();
    fleet.until(&mut watcher, |f| f.zones.0 == 1).await;
    assert_eq!(fleet.zones.1, json!([created]), "the zone as POST answered it");

    robot.step().await;
    let before = fleet.paths[&robot.id].clone();
    fleet.until(&mut watcher, |f| f.paths[&robot.id] != before).await;
    let crosses = |points: &Value| {
        points.as_array().unwrap().windows(2).any(|w| {
            let (a, b) = (&w[0], &w[1]);
            let mid = |i: usize| (a[i].as_f64().unwrap() + b[i].as_f64().unwrap()) / 2.0;
            (2.5..=3.5).contains(&mid(0)) && (2.5..=3.5).contains(&mid(1))
        })
    };
    assert!(!crosses(&fleet.paths[&robot.id]), "the new path keeps out: {}", fleet.paths[&robot.id]);

    let id = created["id"].as_str().unwrap();
    let deleted = app.http.delete(format!("{zones}/{id}")).send().await.unwrap();
    assert_eq!(deleted.status(), 204);
    fleet.until(&mut watcher, |f| f.zones.0 == 2).await;
    assert_eq!(fleet.zones.1, json!([]), "the zone is gone");

    let brief = json!({"polygon": [[4.5, 0.5], [5.0, 0.5], [5.0, 1.0]], "expires_in_s": 1.0});
    let made = app.http.post(&zones).json(&brief).send().await.unwrap();
    assert_eq!(made.status(), 201);
    fleet.until(&mut watcher, |f| f.zones.0 == 3).await;
    fleet.until(&mut watcher, |f| f.zones.0 == 4).await;
    assert_eq!(fleet.zones.1, json!([]), "the brief zone expired and the watcher was told");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_watcher_gets_the_sessions_in_its_snapshot_and_the_detail_shows_the_path() {
    let app = spawn_app().await;
    let map = open_room(&app).await;
    let mut robot = Robot::start(&app, &map, (1.0, 3.0), (5.0, 3.0)).await;
    for _ in 0..3 {
        robot.step().await;
    }
    robot.client.send(&json!({"type": "goal", "goal": {"x": 5.0, "y": 1.0}})).await;
    let path = robot.client.recv().await;
    assert_eq!((path["type"].as_str(), path["reason"].as_str()), (Some("path"), Some("goal")), "{path}");
    let reported = robot.pose;
    let cmd = robot.step().await;

    let url = app.url(&format!("/v1/sessions/{}", robot.id));
    let detail: Value = app.http.get(&url).send().await.unwrap().json().await.unwrap();
    assert_eq!(detail["id"], robot.id.as_str());
    assert_eq!((detail["map_id"].as_str(), detail["updates"].as_u64()), (Some(map.as_str()), Some(4)));
    assert_eq!(detail["path"]["points"], path["points"], "the current path is the goal's");
    assert_eq!(detail["path"]["headings"], path["headings"]);
    assert_eq!(detail["command"], json!({"v": cmd["v"], "w": cmd["w"]}), "the last command sent");
    assert_eq!(detail["local_goal"], cmd["local_goal"]);
    approx::assert_abs_diff_eq!(detail["pose"]["x"].as_f64().unwrap(), reported.0, epsilon = 1e-9);
    assert!(detail["velocity"]["v"].is_f64() && detail["radius"] == 0.1, "{detail}");

    let mut watcher = connect(&app, &format!("/v1/maps/{map}/fleet"), None).await.expect("watcher");
    let snapshot = recv(&mut watcher).await;
    assert_eq!((snapshot["type"].as_str(), snapshot["map_revision"].as_u64()), (Some("snapshot"), Some(0)));
    let [shown] = snapshot["robots"].as_array().unwrap().as_slice() else { panic!("{snapshot}") };
    assert_eq!(shown["session_id"], robot.id.as_str());
    assert_eq!(shown["path"]["points"], path["points"], "{shown}");
    assert_eq!((&shown["pose"], &shown["velocity"]), (&detail["pose"], &detail["velocity"]), "{shown}");
    assert_eq!(shown["local_goal"], cmd["local_goal"]);

    let mut fleet = Fleet::default();
    fleet.take(&snapshot);
    let deleted = app.http.delete(&url).send().await.unwrap();
    assert_eq!(deleted.status(), 204);
    fleet.until(&mut watcher, |f| !f.ended.is_empty()).await;
    assert_eq!(fleet.ended[&robot.id], "deleted");
    let gone = app.http.get(&url).send().await.unwrap();
    assert_eq!(gone.status(), 404);
    let body: Value = gone.json().await.unwrap();
    assert_eq!(body["error"]["code"], "session_not_found", "{body}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_rates_unknown_maps_and_watchers_over_the_limits_are_refused() {
    let mut config = Config::for_tests();
    config.fleet_max_watchers = 3;
    config.fleet_max_watchers_per_map = 2;
    let app = spawn_with(config).await;
    let map = open_room(&app).await;
    let refusals = [
        ("/v1/maps/nope/fleet".to_owned(), 404, "map_not_found", "no map with id `nope`"),
        (
            format!("/v1/maps/{map}/fleet?rate=0"),
            400,
            "bad_request",
            "rate must be a number of Hz in [0.1, 20], got `0`",
        ),
        (
            format!("/v1/maps/{map}/fleet?rate=fast"),
            400,
            "bad_request",
            "rate must be a number of Hz in [0.1, 20], got `fast`",
        ),
        (
            format!("/v1/maps/{map}/fleet?rate=25"),
            400,
            "bad_request",
            "rate must be a number of Hz in [0.1, 20], got `25`",
        ),
        (
            format!("/v1/maps/{map}/fleet?hz=5"),
            400,
            "bad_request",
            "unknown query parameter `hz`, expected `rate`",
        ),
    ];
    for (path, status, code, message) in refusals {
        let (got, body) = connect(&app, &path, None).await.expect_err(&path);
        assert_eq!((got, body["error"]["code"].as_str()), (status, Some(code)), "{path}: {body}");
        assert_eq!(body["error"]["message"], message, "{path}");
    }
    let fleet = format!("/v1/maps/{map}/fleet");
    let first = connect(&app, &fleet, None).await.expect("first");
    let _second = connect(&app, &fleet, None).await.expect("second");
    let (status, body) = connect(&app, &fleet, None).await.expect_err("a third of the map");
    assert_eq!((status, body["error"]["code"].as_str()), (503, Some("overloaded")), "{body}");
    let message = body["error"]["message"].as_str().unwrap();
    assert!(
        message.contains(&format!("2 fleet watchers of map `{map}`"))
            && message.contains("--fleet-max-watchers-per-map"),
        "{message}"
    );
    let _other = connect(&app, "/v1/maps/arena/fleet", None).await.expect("another map");
    let (status, body) = connect(&app, "/v1/maps/fig7-a/fleet", None).await.expect_err("a fourth in all");
    assert_eq!(status, 503);
    assert_eq!(
        body["error"]["message"],
        "3 fleet watchers are connected, the limit (--fleet-max-watchers); retry later"
    );
    drop(first);
    let freed =
        eventually(400, Duration::from_millis(50), || async { connect(&app, &fleet, None).await.is_ok() })
            .await;
    assert!(freed, "a closed watcher gives its slot back");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_stream_needs_the_token_when_one_is_set() {
    let mut config = Config::for_tests();
    config.api_token = Some("s3cret".into());
    let app = spawn_with(config).await;
    for token in [None, Some("wrong")] {
        let (status, body) = connect(&app, "/v1/maps/arena/fleet", token).await.expect_err("no token");
        assert_eq!((status, body["error"]["code"].as_str()), (401, Some("unauthorized")), "{body}");
    }
    let mut watcher = connect(&app, "/v1/maps/arena/fleet", Some("s3cret")).await.expect("with the token");
    assert_eq!(recv(&mut watcher).await["type"], "snapshot");
    let (status, _) = connect(&app, "/v1/maps/nope/fleet", None).await.expect_err("auth comes first");
    assert_eq!(status, 401);
}

/// A watcher that never reads fills its socket; the hub keeps at most
/// `fleet_event_buffer` events for it while sessions go on, and once it reads again it
/// gets a fresh snapshot in place of what it lost.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_that_never_reads_stalls_no_session_and_its_queue_is_bounded() {
    const BUFFER: usize = 8;
    let mut config = Config::for_tests();
    config.fleet_event_buffer = BUFFER;
    // The stuck watcher must stay connected (not be dropped for its slowness) for the
    // test to see what the hub keeps for it.
    config.ws_write_timeout_ms = 120_000;
    let app = spawn_with(config).await;
    let map = open_room(&app).await;
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = tokio_tungstenite::MaybeTlsStream::Plain(socket.connect(app.addr).await.unwrap());
    let (mut stuck, _) = tokio_tungstenite::client_async(
        request(&app, &format!("/v1/maps/{map}/fleet?rate=20"), None),
        stream,
    )
    .await
    .expect("watcher");
    let hub = app.state().hub.clone();
    assert_eq!(hub.limits().event_buffer, BUFFER);
    // Goals change a session's path over and over: each is a `path` event of ~80 points,
    // until the watcher's socket is full and its events wait in the hub.
    let mut robot = Robot::start(&app, &map, (1.0, 3.0), (5.0, 3.0)).await;
    let mut goals = 0;
    while hub.queued(&map) < BUFFER {
        assert!(goals < 5_000, "the watcher's socket never filled");
        let y = if goals % 2 == 0 { 1.0 } else { 3.0 };
        robot.client.send(&json!({"type": "goal", "goal": {"x": 5.0, "y": y}})).await;
        assert_eq!(robot.client.recv().await["type"], "path");
        goals += 1;
        assert!(hub.queued(&map) <= BUFFER, "the queue is bounded");
    }
    // Sessions go on while the watcher is stuck: one drives to its goal.
    let run = drive(&app, &map, (1.0, 1.0, 0.0), (5.0, 1.0), 2000).await;
    assert!(run.arrived, "not arrived after {} updates", run.updates);
    assert!(hub.queued(&map) <= BUFFER, "the queue is bounded");
    robot.client.send(&json!({"type": "stop"})).await;
    assert_eq!(robot.client.recv().await["code"], 1000);
    // Reading again, the watcher gets what its socket held, then (having lagged) a fresh
    // snapshot in place of what it lost, and catches up with the end: no robot left (told
    // by a `robots`, or by a snapshot after a lag).
    let mut fleet = Fleet::default();
    let mut shown = false;
    loop {
        let message = recv(&mut stuck).await;
        assert_ne!(message["type"], "eof", "the watcher was dropped");
        fleet.take(&message);
        // A `robots` or a resync's `snapshot` may tell the end.
        let Some(robots) = message["robots"].as_array().map(Vec::len) else { continue };
        shown |= robots > 0;
        if shown && robots == 0 {
            break;
        }
    }
    let _ = stuck.close(None).await;
}

#[tokio::test]
async fn an_unknown_session_has_no_detail() {
    let app = spawn_app().await;
    let response = app.http.get(app.url("/v1/sessions/s9-nope")).send().await.unwrap();
    assert_eq!(response.status(), 404);
    let body: Value = response.json().await.unwrap();
    assert_eq!(
        body["error"],
        json!({"code": "session_not_found", "message": "no session with id `s9-nope`"})
    );
}

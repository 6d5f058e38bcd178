//! Robots on one map see each other: sessions whose clients send only their poses meet
//! head-on and cross without touching, and the right of way decides who gives way.

use serde_json::{Value, json};

use crate::helpers::{TestApp, WsClient, spawn_app};

/// A corridor `length_m` x `width_m` (free inside a one-cell wall) at 0.1 m per cell.
fn corridor(length_m: f64, width_m: f64) -> Value {
    let (cols, rows) = ((length_m * 10.0) as usize, (width_m * 10.0) as usize);
    let rows: Vec<String> = (0..rows)
        .map(|r| {
            (0..cols)
                .map(|c| if r == 0 || r == rows - 1 || c == 0 || c == cols - 1 { '#' } else { '.' })
                .collect()
        })
        .collect();
    json!({"name": "corridor", "format": "grid", "grid": {"rows": rows, "resolution": 0.1, "origin": [0.0, 0.0]}})
}

/// A robot's start pose `(x, y, theta)`, goal `(x, y)` and priority.
type Spec = ((f64, f64, f64), (f64, f64), i32);

/// One robot a test drives: its session and its unicycle.
struct Robot {
    client: WsClient,
    pose: (f64, f64, f64),
    velocity: (f64, f64),
    modes: Vec<String>,
    arrived: bool,
}

/// Starts a session for each `(pose, goal, priority)` on `map_id`, then drives all of them
/// in lockstep (dt 0.1 s; each client sends its pose and velocity only, no obstacles) until
/// all arrive or `max_updates` pass. Returns the robots and the smallest centre distance
/// between two of them over the run.
async fn drive_fleet(app: &TestApp, map_id: &str, specs: &[Spec], max_updates: u64) -> (Vec<Robot>, f64) {
    let mut robots = Vec::new();
    for &(pose, goal, priority) in specs {
        let mut client = WsClient::connect(app).await;
        client
            .send(&json!({"type": "start", "map_id": map_id, "pose": {"x": pose.0, "y": pose.1, "theta": pose.2},
                          "goal": {"x": goal.0, "y": goal.1}, "priority": priority}))
            .await;
        let started = client.recv().await;
        assert_eq!(started["type"], "started", "{started}");
        robots.push(Robot { client, pose, velocity: (0.0, 0.0), modes: Vec::new(), arrived: false });
    }
    let mut closest = f64::INFINITY;
    let dt = 0.1;
    for seq in 1..=max_updates {
        for robot in robots.iter_mut().filter(|r| !r.arrived) {
            let (x, y, th) = robot.pose;
            robot
                .client
                .send(&json!({"type": "update", "seq": seq, "pose": {"x": x, "y": y, "theta": th},
                              "velocity": {"v": robot.velocity.0, "w": robot.velocity.1}}))
                .await;
            let cmd = robot.client.recv_reply().await;
            assert_eq!((cmd["type"].as_str(), cmd["seq"].as_u64()), (Some("cmd"), Some(seq)), "{cmd}");
            let (v, w) = (cmd["v"].as_f64().unwrap(), cmd["w"].as_f64().unwrap());
            robot.modes.push(cmd["mode"].as_str().unwrap().to_string());
            robot.arrived = cmd["mode"] == "arrived";
            robot.velocity = (v, w);
            robot.pose = (x + v * th.cos() * dt, y + v * th.sin() * dt, th + w * dt);
        }
        for (i, a) in robots.iter().enumerate() {
            for b in &robots[i + 1..] {
                closest = closest.min(((a.pose.0 - b.pose.0).powi(2) + (a.pose.1 - b.pose.1).powi(2)).sqrt());
            }
        }
        if robots.iter().all(|r| r.arrived) {
            break;
        }
    }
    (robots, closest)
}

#[tokio::test]
async fn two_robots_meeting_head_on_pass_and_the_one_without_the_right_of_way_gives_way() {
    let app = spawn_app().await;
    let response = app.upload(&corridor(12.0, 2.4)).await;
    assert_eq!(response.status(), 201);
    let map_id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let specs = [((0.8, 1.2, 0.0), (11.2, 1.2), 1), ((11.2, 1.2, std::f64::consts::PI), (0.8, 1.2), 0)];
    let (robots, closest) = drive_fleet(&app, &map_id, &specs, 1500).await;
    assert!(
        robots.iter().all(|r| r.arrived),
        "both arrive: {:?}",
        robots.iter().map(|r| r.pose).collect::<Vec<_>>()
    );
    // Default radius 0.2 m each: touching is a centre distance of 0.4 m.
    assert!(closest > 0.4 + 0.2, "closest {closest:.2} m");
    let evaded = |r: &Robot| r.modes.iter().any(|m| m == "evade");
    assert!(!evaded(&robots[0]), "the robot with the right of way holds its line: {:?}", robots[0].modes);
    assert!(evaded(&robots[1]), "the other gives way");
}

#[tokio::test]
async fn four_robots_crossing_a_room_never_touch_and_all_arrive() {
    let app = spawn_app().await;
    let response = app.upload(&corridor(10.0, 10.0)).await;
    let map_id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let half = std::f64::consts::FRAC_PI_2;
    let specs = [
        ((1.0, 5.3, 0.0), (9.0, 5.3), 0),
        ((4.7, 1.0, half), (4.7, 9.0), 0),
        ((9.0, 4.7, 2.0 * half), (1.0, 4.7), 0),
        ((5.3, 9.0, -half), (5.3, 1.0), 0),
    ];
    let (robots, closest) = drive_fleet(&app, &map_id, &specs, 1500).await;
    assert!(
        robots.iter().all(|r| r.arrived),
        "all arrive: {:?}",
        robots.iter().map(|r| r.pose).collect::<Vec<_>>()
    );
    assert!(closest > 0.4 + 0.2, "closest {closest:.2} m");
    let waited = robots.iter().filter(|r| r.modes.iter().any(|m| m == "wait")).count();
    assert!(waited >= 1, "someone gives way at the crossing");
}

/// Starts a session on `map_id` at `pose` going to `goal`.
async fn start(app: &TestApp, map_id: &str, pose: (f64, f64), goal: (f64, f64)) -> WsClient {
    let mut client = WsClient::connect(app).await;
    client
        .send(&json!({"type": "start", "map_id": map_id, "pose": {"x": pose.0, "y": pose.1, "theta": 0.0},
                      "goal": {"x": goal.0, "y": goal.1}}))
        .await;
    let started = client.recv().await;
    assert_eq!(started["type"], "started", "{started}");
    client
}

/// Sends one update at `pose` (at rest) with the sensed `points`; returns the `path`
/// messages before its `cmd`.
async fn update(client: &mut WsClient, seq: u64, pose: (f64, f64), points: &[[f64; 2]]) -> Vec<Value> {
    client
        .send(&json!({"type": "update", "seq": seq, "pose": {"x": pose.0, "y": pose.1, "theta": 0.0},
                      "velocity": {"v": 0.0, "w": 0.0}, "obstacles": {"points": points}}))
        .await;
    let mut paths = Vec::new();
    loop {
        let message = client.recv().await;
        match message["type"].as_str() {
            Some("path") => paths.push(message),
            Some("cmd") => return paths,
            _ => panic!("{message}"),
        }
    }
}

#[tokio::test]
async fn a_pallet_one_robot_reports_makes_another_replan_around_it_before_it_could_sense_it() {
    let app = spawn_app().await;
    let response = app.upload(&corridor(20.0, 6.0)).await;
    let map_id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    // B drives along y = 3 from x = 5; a pallet stands across its path at x = 11.8, 6.8 m
    // ahead. A, beside it at (10, 5), reports its face; B's client reports nothing.
    let mut b = start(&app, &map_id, (5.0, 3.0), (19.0, 3.0)).await;
    let mut a = start(&app, &map_id, (10.0, 5.0), (18.0, 5.0)).await;
    let pallet: Vec<[f64; 2]> = (0..=10).map(|i| [11.8, 2.5 + 0.1 * i as f64]).collect();
    assert!(update(&mut b, 1, (5.0, 3.0), &[]).await.is_empty(), "nothing known yet: no replan");
    update(&mut a, 1, (10.0, 5.0), &pallet).await;
    let paths = update(&mut b, 2, (5.0, 3.0), &[]).await;
    assert_eq!(paths.len(), 1, "{paths:?}");
    assert_eq!(paths[0]["reason"], "replan", "{}", paths[0]);
    let points: Vec<(f64, f64)> = paths[0]["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    // Every point of the new path, and every 2 cm between them, is clear of the pallet by
    // more than the default radius (0.2 m).
    let mut closest = f64::INFINITY;
    for w in points.windows(2) {
        for i in 0..=100 {
            let t = i as f64 / 100.0;
            let q = (w[0].0 + (w[1].0 - w[0].0) * t, w[0].1 + (w[1].1 - w[0].1) * t);
            for p in &pallet {
                closest = closest.min(((p[0] - q.0).powi(2) + (p[1] - q.1).powi(2)).sqrt());
            }
        }
    }
    assert!(closest > 0.2, "the new path keeps clear of the pallet: {closest:.2} m");
}

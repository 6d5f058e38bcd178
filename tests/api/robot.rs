//! What a robot needs of the API (issue 18): strict bodies and messages, goal headings,
//! a curvature limit that can be required, and a session that arrives facing the goal's
//! heading.

use std::f64::consts::{FRAC_PI_2, PI};

use serde_json::{Value, json};

use crate::helpers::{TestApp, WsClient, drive_with, open_room_upload, room_plan, spawn_app};

/// The status and the `error` object of a response.
async fn refused(response: reqwest::Response) -> (u16, Value) {
    let status = response.status().as_u16();
    let body: Value = response.json().await.expect("JSON body");
    (status, body["error"].clone())
}

/// Asserts a 400 `bad_request` whose message contains every one of `needles`.
async fn assert_bad_request(response: reqwest::Response, needles: &[&str]) {
    let (status, error) = refused(response).await;
    assert_eq!((status, error["code"].as_str()), (400, Some("bad_request")), "{error}");
    let message = error["message"].as_str().unwrap();
    for needle in needles {
        assert!(message.contains(needle), "`{needle}` not in {message}");
    }
}

async fn upload_open_room(app: &TestApp) -> String {
    let response = app.upload(&open_room_upload()).await;
    assert_eq!(response.status(), 201);
    response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned()
}

#[tokio::test]
async fn an_unknown_key_in_a_plan_body_is_refused_naming_it_and_where() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    // The misspelt radius of the issue: it used to plan with radius 0.
    let mut misspelt = room_plan(&id);
    misspelt["radius"] = json!(0.3);
    assert_bad_request(app.plan(&misspelt).await, &["unknown field `radius`", "robot_radius"]).await;
    let mut nested = room_plan(&id);
    nested["start"]["theta"] = json!(1.0);
    assert_bad_request(app.plan(&nested).await, &["start", "unknown field `theta`"]).await;
    let mut in_goal = room_plan(&id);
    in_goal["goal"]["yaw"] = json!(1.0);
    assert_bad_request(app.plan(&in_goal).await, &["goal", "unknown field `yaw`"]).await;
    // The known keys still plan.
    let mut known = room_plan(&id);
    known["strict_curvature"] = json!(false);
    known["goal"]["theta"] = json!(0.5);
    assert_eq!(app.plan(&known).await.status(), 200);
}

#[tokio::test]
async fn an_unknown_key_in_a_map_upload_is_refused_naming_it() {
    let app = spawn_app().await;
    let mut upload = open_room_upload();
    upload["resolutoin"] = json!(0.1);
    assert_bad_request(app.upload(&upload).await, &["unknown field `resolutoin`"]).await;
    // A key of another format: `resolution` belongs to `movingai`, not to `grid`.
    let mut other_format = open_room_upload();
    other_format["resolution"] = json!(0.1);
    assert_bad_request(app.upload(&other_format).await, &["`resolution`", "format `grid`"]).await;
    let ros = json!({"name": "r", "format": "ros", "yaml": "resolution: 0.1", "image": "", "text": "x"});
    assert_bad_request(app.upload(&ros).await, &["`text`", "format `ros`"]).await;
    let mut in_grid = open_room_upload();
    in_grid["grid"]["orign"] = json!([0.0, 0.0]);
    assert_bad_request(app.upload(&in_grid).await, &["unknown field `orign`"]).await;
    assert_eq!(app.upload(&open_room_upload()).await.status(), 201);
}

#[tokio::test]
async fn the_smoothed_path_carries_a_heading_per_point_ending_on_the_goal_theta() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    for theta in [None, Some(-FRAC_PI_2), Some(3.0 * PI)] {
        let mut body = room_plan(&id);
        if let Some(theta) = theta {
            body["goal"]["theta"] = json!(theta);
        }
        let response = app.plan(&body).await;
        assert_eq!(response.status(), 200);
        let plan: Value = response.json().await.unwrap();
        let smoothed = &plan["paths"]["smoothed"];
        let points = smoothed["points"].as_array().unwrap();
        let headings: Vec<f64> =
            smoothed["headings"].as_array().unwrap().iter().map(|h| h.as_f64().unwrap()).collect();
        assert_eq!(headings.len(), points.len());
        // Rounded to the microradian, so pi may read 3.141593.
        assert!(headings.iter().all(|h| h.abs() <= PI + 1e-6), "{headings:?}");
        // Beside the tangent: each interior heading points from the point before to the one after.
        let at = |i: usize| (points[i][0].as_f64().unwrap(), points[i][1].as_f64().unwrap());
        let ((x0, y0), (x2, y2)) = (at(9), at(11));
        assert!((headings[10] - (y2 - y0).atan2(x2 - x0)).abs() < 1e-5);
        let last = *headings.last().unwrap();
        match theta {
            // Normalised into (-pi, pi]: 3 pi arrives as pi (or -pi).
            Some(theta) => {
                assert!((last - theta).rem_euclid(2.0 * PI).min((theta - last).rem_euclid(2.0 * PI)) < 1e-5)
            }
            None => {
                let n = points.len();
                let ((xa, ya), (xb, yb)) = (at(n - 2), at(n - 1));
                assert!((last - (yb - ya).atan2(xb - xa)).abs() < 1e-5, "{last}");
            }
        }
        assert!(plan["paths"]["raw"].get("headings").is_none(), "only the smoothed path has headings");
    }
}

#[tokio::test]
async fn strict_curvature_fails_a_plan_whose_corners_break_the_limit_naming_the_corner() {
    let app = spawn_app().await;
    let id = app.upload_room().await;
    // The path rounds the wall's end at (3, 1.5): no curve of curvature 0.01 1/m (a 100 m
    // radius) fits in the room.
    let mut body = room_plan(&id);
    body["max_curvature"] = json!(0.01);
    let report_only = app.plan(&body).await;
    let status = report_only.status();
    let plan: Value = report_only.json().await.unwrap();
    assert_eq!(status, 200, "report-only stays the default: {plan}");
    assert!(plan["smoothing"]["over_limit"].as_u64().unwrap() > 0, "{}", plan["smoothing"]);
    body["strict_curvature"] = json!(true);
    let (status, error) = refused(app.plan(&body).await).await;
    assert_eq!((status, error["code"].as_str()), (422, Some("curvature_unmet")), "{error}");
    let message = error["message"].as_str().unwrap();
    let first = plan["smoothing"]["corners"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["curvature_per_m"].as_f64().is_none_or(|k| k > 0.01))
        .unwrap();
    let vertex = first["vertex"].as_u64().unwrap() as usize;
    let corner = &plan["paths"]["simplified"]["points"][vertex];
    let position = format!("({:.3}, {:.3})", corner[0].as_f64().unwrap(), corner[1].as_f64().unwrap());
    for needle in [format!("corner {vertex}"), position, "0.010 1/m".into()] {
        assert!(message.contains(&needle), "`{needle}` not in {message}");
    }
    // Within the limit, strict plans succeed (the two corners need 2.29 and 2.40 1/m).
    body["max_curvature"] = json!(3.0);
    assert_eq!(app.plan(&body).await.status(), 200);
}

/// Sends `message` and asserts the reply is `invalid_message` with every one of `needles`.
async fn expect_invalid(client: &mut WsClient, message: Value, needles: &[&str]) {
    client.send(&message).await;
    let reply = client.recv().await;
    assert_eq!(
        (reply["type"].as_str(), reply["code"].as_str()),
        (Some("error"), Some("invalid_message")),
        "{reply}"
    );
    let text = reply["message"].as_str().unwrap();
    for needle in needles {
        assert!(text.contains(needle), "`{needle}` not in {text}");
    }
}

/// A `start` on `map_id` from the room's left half to its right half.
fn start_on(map_id: &str) -> Value {
    json!({"type": "start", "map_id": map_id, "pose": {"x": 1.0, "y": 2.0, "theta": 0.0},
           "goal": {"x": 5.0, "y": 2.0}, "robot": {"radius": 0.1}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unknown_key_in_any_session_message_is_refused_naming_it_and_where() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let mut client = WsClient::connect(&app).await;
    let mut start = start_on(&id);
    start["radius"] = json!(0.3);
    expect_invalid(&mut client, start, &["`start` message", "unknown field `radius`"]).await;
    let mut robot = start_on(&id);
    robot["robot"]["radiuss"] = json!(0.3);
    expect_invalid(&mut client, robot, &["at `robot.radiuss`", "unknown field `radiuss`"]).await;
    let mut goal = start_on(&id);
    goal["goal"]["heading"] = json!(0.3);
    expect_invalid(&mut client, goal, &["at `goal.heading`", "unknown field `heading`"]).await;
    let mut pose = start_on(&id);
    pose["pose"]["z"] = json!(0.0);
    expect_invalid(&mut client, pose, &["at `pose.z`", "unknown field `z`"]).await;
    expect_invalid(
        &mut client,
        json!({"type": "stop", "now": true}),
        &["`stop` message", "unknown field `now`"],
    )
    .await;
    expect_invalid(&mut client, json!({"type": "dance"}), &["unknown message type `dance`"]).await;

    client.send(&start_on(&id)).await;
    assert_eq!(client.recv().await["type"], "started");
    let update = |seq: u64| {
        json!({"type": "update", "seq": seq, "pose": {"x": 1.0, "y": 2.0, "theta": 0.0},
               "velocity": {"v": 0.0, "w": 0.0}, "obstacles": {"points": [], "tracks": []}})
    };
    let mut top = update(1);
    top["dt_s"] = json!(0.1);
    expect_invalid(&mut client, top, &["`update` message", "unknown field `dt_s`"]).await;
    let mut velocity = update(1);
    velocity["velocity"]["vx"] = json!(0.1);
    expect_invalid(&mut client, velocity, &["at `velocity.vx`", "unknown field `vx`"]).await;
    let mut obstacles = update(1);
    obstacles["obstacles"]["lines"] = json!([]);
    expect_invalid(&mut client, obstacles, &["at `obstacles.lines`", "unknown field `lines`"]).await;
    let mut track = update(1);
    track["obstacles"]["tracks"] = json!([{"id": "a", "x": 3.0, "y": 3.0, "radius": 0.3, "speed": 1.0}]);
    expect_invalid(&mut client, track, &["at `obstacles.tracks[0].speed`", "unknown field `speed`"]).await;
    expect_invalid(
        &mut client,
        json!({"type": "goal", "goal": {"x": 4.0, "y": 2.0}, "replan": true}),
        &["`goal` message", "unknown field `replan`"],
    )
    .await;
    expect_invalid(
        &mut client,
        json!({"type": "goal", "goal": {"x": 4.0, "y": 2.0, "yaw": 1.0}}),
        &["at `goal.yaw`", "unknown field `yaw`"],
    )
    .await;
    // The session goes on: a good update is answered.
    client.send(&update(1)).await;
    assert_eq!(client.recv_reply().await["type"], "cmd");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_with_a_goal_theta_arrives_facing_it() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    for (theta, tolerance) in [(FRAC_PI_2, None), (-2.5, Some(0.05))] {
        let mut start = start_on(&id);
        start["goal"]["theta"] = json!(theta);
        if let Some(tolerance) = tolerance {
            start["heading_tolerance"] = json!(tolerance);
        }
        let run = drive_with(&app, &start, 2000, None).await;
        assert!(run.arrived, "not arrived after {} updates, at {:?}", run.updates, run.final_pose);
        let (x, y) = run.final_pose;
        assert!(((x - 5.0).powi(2) + (y - 2.0).powi(2)).sqrt() < 0.3, "arrived far from the goal: {x}, {y}");
        let error = fusion_nav::geom::normalize_angle(run.final_theta - theta).abs();
        // The arriving command is a standstill, so the pose it answered is the last one.
        assert!(error <= tolerance.unwrap_or(0.2) + 1e-9, "arrived facing {} for {theta}", run.final_theta);
        let headings = run.started["path"]["headings"].as_array().unwrap();
        assert_eq!(headings.len(), run.started["path"]["points"].as_array().unwrap().len());
        assert!((headings.last().unwrap().as_f64().unwrap() - theta).abs() < 1e-9);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_heading_tolerance_out_of_range_is_refused() {
    let app = spawn_app().await;
    let id = upload_open_room(&app).await;
    let mut client = WsClient::connect(&app).await;
    let mut start = start_on(&id);
    start["heading_tolerance"] = json!(0.0);
    client.send(&start).await;
    let reply = client.recv().await;
    assert_eq!(reply["code"], "invalid_message", "{reply}");
    assert!(reply["message"].as_str().unwrap().contains("heading_tolerance"), "{reply}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_goal_on_unknown_space_is_goal_unknown_unless_unknown_is_free() {
    let app = spawn_app().await;
    // The open room with an unknown patch around (5, 2).
    let mut upload = open_room_upload();
    let rows = upload["grid"]["rows"].as_array_mut().unwrap();
    for row in rows.iter_mut().skip(16).take(8) {
        let mut text = row.as_str().unwrap().to_owned();
        text.replace_range(46..54, "????????");
        *row = json!(text);
    }
    let response = app.upload(&upload).await;
    assert_eq!(response.status(), 201);
    let id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned();
    let mut client = WsClient::connect(&app).await;
    client.send(&start_on(&id)).await;
    let refused = client.recv().await;
    assert_eq!(refused["code"], "goal_unknown", "{refused}");
    assert!(refused["message"].as_str().unwrap().contains("unknown_is_free"), "{refused}");
    let mut through = start_on(&id);
    through["unknown_is_free"] = json!(true);
    client.send(&through).await;
    assert_eq!(client.recv().await["type"], "started");
}

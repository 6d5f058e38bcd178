//! Unit tests of the load test against stand-in servers on loopback.

use super::*;
use approx::assert_relative_eq;
use futures_util::{SinkExt as _, StreamExt as _};
use tokio_tungstenite::tungstenite::Message;

use crate::local::Mode;
use crate::wire::{ClientMessage, ErrorCode, PathPoints, ServerMessage, UpdateMessage};

#[test]
fn percentiles_by_nearest_rank() {
    let mut samples: Vec<u32> = (1..=100).rev().map(|ms| ms * 1000).collect();
    let l = LatencyMs::from_micros(&mut samples);
    assert_relative_eq!(l.p50, 50.0);
    assert_relative_eq!(l.p90, 90.0);
    assert_relative_eq!(l.p99, 99.0);
    assert_relative_eq!(l.max, 100.0);
    assert_relative_eq!(l.mean, 50.5);
    assert_eq!(LatencyMs::from_micros(&mut []), LatencyMs::default());
    let l = LatencyMs::from_micros(&mut [1500]);
    assert_relative_eq!(l.p50, 1.5);
    assert_relative_eq!(l.p99, 1.5);
}

#[test]
fn unicycle_drives_straight_and_on_arcs() {
    let mut robot = Unicycle { x: 1.0, y: 2.0, theta: 0.0, v: 0.5, w: 0.0 };
    robot.advance(2.0);
    assert_relative_eq!(robot.x, 2.0, epsilon = 1e-12);
    assert_relative_eq!(robot.y, 2.0, epsilon = 1e-12);
    // A half circle of radius v / w = 1 m turning left ends 2 m to the left, facing back.
    let mut robot = Unicycle { x: 0.0, y: 0.0, theta: 0.0, v: 1.0, w: 1.0 };
    for _ in 0..100 {
        robot.advance(std::f64::consts::PI / 100.0);
    }
    assert_relative_eq!(robot.x, 0.0, epsilon = 1e-9);
    assert_relative_eq!(robot.y, 2.0, epsilon = 1e-9);
    assert_relative_eq!(robot.theta.abs(), std::f64::consts::PI, epsilon = 1e-9);
}

/// What a stand-in server saw: every update, in order of arrival.
type Seen = Arc<std::sync::Mutex<Vec<UpdateMessage>>>;

/// A stand-in server on loopback: answers `start` with `started`, every update with a
/// `cmd` of the same seq driving at `v` m/s (turning at 0.1 rad/s when moving) and records
/// it, and `stop` by closing.
async fn echo_server(v: f64, seen: Seen) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move {
        while let Ok((stream, _)) = listener.accept().await {
            let seen = seen.clone();
            tokio::spawn(async move {
                let Ok(mut ws) = tokio_tungstenite::accept_async(stream).await else { return };
                while let Some(Ok(message)) = ws.next().await {
                    let Message::Text(text) = message else { continue };
                    let value = serde_json::from_str(&text).expect("json");
                    let answer = match ClientMessage::from_value(value) {
                        Ok(ClientMessage::Start(_)) => ServerMessage::Started {
                            session_id: "s".into(),
                            path: PathPoints { points: Vec::new(), headings: Vec::new() },
                        },
                        Ok(ClientMessage::Update(update)) => {
                            let seq = update.seq;
                            seen.lock().expect("lock").push(update);
                            let w = if v == 0.0 { 0.0 } else { 0.1 };
                            ServerMessage::Cmd { seq, v, w, mode: Mode::Track, local_goal: [0.0, 0.0] }
                        }
                        Ok(ClientMessage::Stop) => break,
                        _ => ServerMessage::Error {
                            code: ErrorCode::InvalidMessage,
                            message: "?".into(),
                            seq: None,
                        },
                    };
                    let text = serde_json::to_string(&answer).expect("json");
                    if ws.send(Message::text(text)).await.is_err() {
                        break;
                    }
                }
                let _ = ws.close(None).await;
            });
        }
    });
    addr
}

/// A stand-in server whose robots drive circles at 0.3 m/s, recording nothing kept.
async fn driving_server() -> std::net::SocketAddr {
    echo_server(0.3, Seen::default()).await
}

fn args(url: String, sessions: usize) -> LoadtestArgs {
    LoadtestArgs {
        sessions,
        rate: 20.0,
        duration: 0.5,
        connect_concurrency: 4,
        json: true,
        // Not from the environment's FUSION_NAV_API_TOKEN.
        api_token: None,
        ..LoadtestArgs::with_url(&url)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_update_gets_its_cmd() {
    let addr = driving_server().await;
    let report = load(&args(format!("ws://{addr}/v1/sessions/ws"), 8)).await.expect("load");
    assert_eq!((report.started, report.connect_errors, report.start_errors), (8, 0, 0));
    // 0.5 s at 20 Hz: about 10 updates each (ticks are spread over one period). A busy
    // machine misses ticks, never adds any: so at least one each, at most 11.
    assert!(report.updates >= 8 && report.updates <= 8 * 11, "{report:?}");
    assert_eq!(report.cmds, report.updates);
    assert_eq!((report.errors, report.unanswered, report.closed_early), (0, 0, 0));
    assert!(report.latency_ms.p50 > 0.0 && report.latency_ms.p50 <= report.latency_ms.p99);
    assert!(report.latency_ms.p99 <= report.latency_ms.max);
}

/// With a stagger the robots set off spread over it, and only the measured run counts:
/// the same number of updates as without, every one answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staggered_robots_count_only_the_measured_run() {
    let addr = driving_server().await;
    let mut a = args(format!("ws://{addr}/v1/sessions/ws"), 8);
    a.stagger = 0.6;
    let report = load(&a).await.expect("load");
    assert_eq!(report.started, 8);
    // Only the measured run counts: at most its 11 ticks each, however early they set off.
    assert!(report.updates >= 8 && report.updates <= 8 * 11, "{report:?}");
    assert_eq!((report.cmds, report.unanswered, report.errors), (report.updates, 0, 0));
    a.stagger = -1.0;
    assert!(load(&a).await.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_connection_is_counted_not_fatal() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    drop(listener);
    let report = load(&args(format!("ws://{addr}/v1/sessions/ws"), 3)).await.expect("load");
    assert_eq!((report.started, report.connect_errors, report.updates), (0, 3, 0));
    assert!(load(&args("not a url".into(), 1)).await.is_err());
}

/// Every point of a scan is within range of the pose, the first thing its beam meets: on
/// the boundary of a blocked cell of the map with free cells all the way from the robot,
/// or on the surface of a walker reported in the same update.
fn check_scan(grid: &crate::map::OccupancyGrid, update: &UpdateMessage, beams: usize, range_m: f64) {
    let pose = Point2::new(update.pose.x, update.pose.y);
    let obstacles = &update.obstacles;
    assert!(obstacles.points.len() <= beams, "{} points from {beams} beams", obstacles.points.len());
    for &[x, y] in &obstacles.points {
        let point = Point2::new(x, y);
        let distance = (point - pose).norm();
        assert!(distance <= range_m + 1e-9, "{point:?} is {distance} m away");
        let on_walker =
            obstacles.tracks.iter().any(|t| ((point - Point2::new(t.x, t.y)).norm() - t.radius).abs() < 1e-6);
        let cell = grid.world_to_cell(point);
        let res = grid.resolution_m();
        // On the closed square of a blocked cell (the hit lies on its boundary).
        let on_wall = (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                let c = crate::map::Cell::new(cell.x + dx, cell.y + dy);
                let centre = grid.cell_center(c);
                let half = res / 2.0 + 1e-9;
                grid.is_blocked(c, false) && (x - centre.x).abs() <= half && (y - centre.y).abs() <= half
            })
        });
        assert!(on_wall || on_walker, "{point:?} from {pose:?} is on no wall and no walker");
        // Nothing blocked on the way: sample the beam up to a cell short of the hit.
        let samples = ((distance - res) / 0.01).max(0.0) as usize;
        for k in 0..samples {
            let p = pose + (point - pose) * (k as f64 * 0.01 / distance);
            assert!(!grid.is_blocked(grid.world_to_cell(p), false), "{p:?} blocks the beam to {point:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scans_hit_the_map_within_range_and_walkers_in_range_are_tracks() {
    let seen = Seen::default();
    let addr = echo_server(0.0, seen.clone()).await;
    let mut a = args(format!("ws://{addr}/v1/sessions/ws"), 3);
    (a.map, a.start, a.goal) =
        ("warehouse".into(), Some(Coordinates { x: 2.0, y: 1.0 }), Some(Coordinates { x: 17.0, y: 13.0 }));
    (a.scan_beams, a.scan_range_m, a.tracks, a.seed) = (90, 8.0, 12, 3);
    let report = load(&a).await.expect("load");
    assert_eq!((report.started, report.cmds, report.errors), (3, report.updates, 0), "{report:?}");
    assert_eq!((report.scan_beams, report.walkers), (90, 12));
    assert!(report.points_per_update > 0.0 && report.points_per_update <= 90.0, "{report:?}");
    let grid = crate::map::load(std::path::Path::new("maps/warehouse.yaml")).expect("map");
    let updates = seen.lock().expect("lock").clone();
    assert!(!updates.is_empty());
    let mut tracked = 0;
    for update in &updates {
        check_scan(&grid, update, 90, 8.0);
        let pose = Point2::new(update.pose.x, update.pose.y);
        for track in &update.obstacles.tracks {
            assert!(track.id.starts_with("walker-"), "{track:?}");
            assert!((Point2::new(track.x, track.y) - pose).norm() - track.radius <= 8.0 + 1e-9);
            assert!(track.vx.is_some() && track.vy.is_some());
        }
        tracked += update.obstacles.tracks.len();
    }
    // 12 walkers on a 20 m x 15 m map, seen within 8 m of (2, 1): the seed places some there.
    assert!(tracked > 0, "no walker was ever in range");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cpu_of_a_server_pid_is_reported_per_cmd() {
    let addr = driving_server().await;
    let mut a = args(format!("ws://{addr}/v1/sessions/ws"), 2);
    // The stand-in server runs in this process: its CPU is this process's.
    a.server_pid = Some(std::process::id());
    let report = load(&a).await.expect("load");
    assert!(report.cmds > 0);
    let server = report.server_cpu_ms_per_cmd.expect("a server pid gives a figure");
    assert!(server >= 0.0 && report.client_cpu_ms_per_cmd.is_some());
    a.server_pid = None;
    assert_eq!(load(&a).await.expect("load").server_cpu_ms_per_cmd, None);
}

/// A change to the flags.
type Change = fn(&mut LoadtestArgs);

#[tokio::test]
async fn sensing_flags_out_of_range_are_refused_naming_the_flag() {
    let base = args("ws://127.0.0.1:9/v1/sessions/ws".into(), 1);
    let refused = |change: Change| {
        let mut a = base.clone();
        change(&mut a);
        a
    };
    let cases: [(Change, &str); 7] = [
        (|a| a.scan_beams = MAX_SCAN_BEAMS + 1, "--scan-beams must be in [0, 2048]"),
        (|a| a.scan_range_m = 0.0, "--scan-range-m must be in [0.1, 50] m"),
        (|a| a.scan_range_m = f64::NAN, "--scan-range-m"),
        (|a| a.scan_range_m = 50.5, "--scan-range-m"),
        (|a| a.tracks = MAX_TRACKS + 1, "--tracks must be in [0, 64]"),
        (|a| a.server_pid = Some(u32::MAX), "--server-pid 4294967295: cannot read /proc/4294967295/stat"),
        (|a| (a.scan_beams, a.map) = (10, "no-such-map".into()), "--map-file: no maps/no-such-map.json"),
    ];
    for (change, message) in cases {
        let error = load(&refused(change)).await.expect_err(message).to_string();
        assert!(error.starts_with(message), "{error:?} should start with {message:?}");
    }
    let mut a = base.clone();
    (a.tracks, a.map_file) = (2, Some("maps/missing.yaml".into()));
    let error = format!("{:#}", load(&a).await.expect_err("a missing file"));
    assert!(error.starts_with("--map-file maps/missing.yaml"), "{error}");
}

//! SIGTERM ends the real `fusion-nav serve` process within its grace period even while
//! blocking work (global plans longer than the grace period) and a robot session run.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// The grace period the server is started with.
const GRACE: Duration = Duration::from_millis(500);
/// What the process may take beyond it to exit: generous for an exit, and shorter than one
/// slow plan (checked), so waiting for the plans would fail the test.
const MARGIN: Duration = Duration::from_millis(1500);

/// The server's expansion limit: a little fewer than the slow plan's flood needs (about
/// 15.99M of the 16M cells), so it ends in a 504 after as long a search as the map allows.
const PLAN_MAX_EXPANSIONS: usize = 15_500_000;

/// Kills the child if the test fails before it exits, and removes its data dir.
struct Server(Child, std::path::PathBuf);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
        let _ = std::fs::remove_dir_all(&self.1);
    }
}

/// Starts the binary on port 0 and returns it with its address, read from its log.
fn spawn_server() -> (Server, String) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let data = std::env::temp_dir().join(format!("fusion-nav-sigterm-{}-{nanos}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_fusion-nav"))
        .args(["serve", "--addr", "127.0.0.1:0", "--plan-workers", "2"])
        .arg("--plan-max-expansions")
        .arg(PLAN_MAX_EXPANSIONS.to_string())
        .arg("--shutdown-grace-ms")
        .arg(GRACE.as_millis().to_string())
        .arg("--maps-dir")
        .arg(root.join("maps"))
        .arg("--data-dir")
        .arg(&data)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let stderr = child.stderr.take().expect("stderr");
    let (lines, received) = mpsc::channel();
    // Drains the log for the whole run, so the server never blocks on a full pipe.
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let server = Server(child, data);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let line =
            received.recv_timeout(deadline.saturating_duration_since(Instant::now())).expect("a log line");
        if line.contains("listening")
            && let Some(addr) = line.split("addr=").nth(1).and_then(|rest| rest.split_whitespace().next())
        {
            return (server, addr.trim_matches('"').to_owned());
        }
    }
}

/// A 4000 x 4000 free grid with a wall under its top three rows, open only at the right
/// end: a search from the bottom to the top-left corner floods most of the map before it
/// finds the way round, and stops at the server's expansion limit (`PLAN_MAX_EXPANSIONS`).
/// (A goal walled in all round no longer makes a slow plan: `goal_unreachable` is known
/// from the map's connected components before any search.)
fn walled_goal_upload() -> Value {
    let side = 4000;
    let rows: Vec<String> = (0..side)
        .map(|row| (0..side).map(|col| if row == 3 && col < side - 1 { '#' } else { '.' }).collect())
        .collect();
    json!({"name": "walled", "format": "grid", "grid": {"rows": rows, "resolution": 0.1, "origin": [0.0, 0.0]}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_ends_the_process_within_the_grace_period_while_work_runs() {
    let (mut server, addr) = spawn_server();
    let http = reqwest::Client::new();
    let uploaded =
        http.post(format!("http://{addr}/v1/maps")).json(&walled_goal_upload()).send().await.unwrap();
    assert_eq!(uploaded.status(), 201);
    let map_id = uploaded.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_owned();
    let slow = json!({"map_id": map_id, "start": {"x": 200.0, "y": 20.0}, "goal": {"x": 0.1, "y": 399.9},
                      "planner": "classic"});
    let timed = Instant::now();
    let answer = http.post(format!("http://{addr}/v1/plan")).json(&slow).send().await.unwrap();
    let one_plan = timed.elapsed();
    assert!(answer.status().is_client_error() || answer.status().is_server_error(), "{}", answer.status());
    assert!(one_plan > GRACE + MARGIN, "a slow plan took only {one_plan:?}: the test would prove nothing");

    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/sessions/ws")).await.unwrap();
    let start = json!({"type": "start", "map_id": "fig7-a", "pose": {"x": 10.5, "y": 2.5},
                       "goal": {"x": 31.5, "y": 31.5}});
    ws.send(Message::text(start.to_string())).await.unwrap();
    let started = tokio::time::timeout(Duration::from_secs(10), ws.next()).await.expect("started in time");
    assert!(matches!(started, Some(Ok(Message::Text(ref t))) if t.contains("started")), "{started:?}");
    let plans: Vec<_> = (0..4)
        .map(|_| {
            let (http, slow, addr) = (http.clone(), slow.clone(), addr.clone());
            tokio::spawn(async move { http.post(format!("http://{addr}/v1/plan")).json(&slow).send().await })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(300)).await;

    let pid = i32::try_from(server.0.id()).unwrap();
    // SAFETY: kill(2) with a valid pid of our own child and a standard signal.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let signalled = Instant::now();
    let status = loop {
        if let Some(status) = server.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            signalled.elapsed() < GRACE + MARGIN,
            "still running {:?} after SIGTERM",
            signalled.elapsed()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    eprintln!("one slow plan {one_plan:?}; exited {:?} after SIGTERM ({status})", signalled.elapsed());
    for plan in plans {
        plan.abort();
    }
}

//! `fusion-nav loadtest` against the real service on loopback: a short, small run where
//! every update must be answered by its `cmd` (latency numbers are for the README, not
//! asserted here).

use fusion_nav::cli::loadtest::{LoadtestArgs, load};
use fusion_nav::cli::plan::Coordinates;
use fusion_nav::service::{self, AppState, Config};

fn args(url: String) -> LoadtestArgs {
    LoadtestArgs {
        sessions: 6,
        rate: 10.0,
        duration: 1.5,
        connect_concurrency: 3,
        json: true,
        // Not from the environment's FUSION_NAV_API_TOKEN.
        api_token: None,
        ..LoadtestArgs::with_url(&url)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_session_starts_and_every_update_gets_its_cmd() {
    let server = service::start(AppState::new(Config::for_tests()).expect("state")).await.expect("server");
    let report = load(&args(format!("ws://{}/v1/sessions/ws", server.addr()))).await.expect("load");
    assert_eq!((report.started, report.connect_errors, report.start_errors), (6, 0, 0), "{report:?}");
    // About 15 updates per session; the ticker skips the ticks a busy machine misses, so
    // only the bounds that hold at any speed are asserted: every session sent updates, and
    // none sent more than 1.5 s at 10 Hz allows (with one tick of slack).
    assert!(report.updates >= 6 && report.updates <= 6 * 17, "{report:?}");
    assert_eq!(report.cmds, report.updates, "{report:?}");
    assert_eq!((report.errors, report.unanswered, report.closed_early), (0, 0, 0), "{report:?}");
    assert_eq!(service_sessions_after_stop(&server).await, 0);
    server.shutdown();
    let data_dir = server.state().config.data_dir.clone();
    server.stopped().await.expect("clean stop");
    let _ = std::fs::remove_dir_all(data_dir);
}

/// Robots that set off one after another over 4 s drive different stretches of the route
/// when the measured run starts, and every update of it is still answered: the ones that
/// wait longer than the service's idle timeout (here 2.5 s) keep their sessions alive.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn staggered_sessions_are_all_answered() {
    let mut config = Config::for_tests();
    config.ws_idle_timeout_ms = 2_500;
    let server = service::start(AppState::new(config).expect("state")).await.expect("server");
    let mut a = args(format!("ws://{}/v1/sessions/ws", server.addr()));
    a.stagger = 4.0;
    let report = load(&a).await.expect("load");
    assert_eq!((report.started, report.connect_errors, report.closed_early), (6, 0, 0), "{report:?}");
    // The measured run only: at most 1.5 s at 10 Hz each (and a tick of slack), however early the robots set off.
    assert!(report.updates >= 6 && report.updates <= 6 * 17, "the measured run only: {report:?}");
    assert_eq!((report.cmds, report.errors, report.unanswered), (report.updates, 0, 0), "{report:?}");
    server.shutdown();
    let data_dir = server.state().config.data_dir.clone();
    server.stopped().await.expect("clean stop");
    let _ = std::fs::remove_dir_all(data_dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_token_is_a_connect_error_and_the_right_one_works() {
    let mut config = Config::for_tests();
    config.api_token = Some("s3cret".into());
    let server = service::start(AppState::new(config).expect("state")).await.expect("server");
    let url = format!("ws://{}/v1/sessions/ws", server.addr());
    let mut wrong = args(url.clone());
    wrong.api_token = Some("nope".into());
    wrong.sessions = 2;
    let report = load(&wrong).await.expect("load");
    assert_eq!((report.started, report.connect_errors), (0, 2), "{report:?}");
    let mut right = args(url);
    right.api_token = Some("s3cret".into());
    right.sessions = 2;
    right.duration = 0.5;
    let report = load(&right).await.expect("load");
    assert_eq!(report.started, 2, "{report:?}");
    assert_eq!(report.cmds, report.updates, "{report:?}");
    server.shutdown();
    let data_dir = server.state().config.data_dir.clone();
    server.stopped().await.expect("clean stop");
    let _ = std::fs::remove_dir_all(data_dir);
}

/// Robots that send a 180-beam scan of the warehouse and the walkers in range with every
/// update, through the service's own validation: every update is answered by its `cmd`,
/// none is refused, and no scan has more points than beams.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scans_and_tracks_are_accepted_and_answered() {
    let server = service::start(AppState::new(Config::for_tests()).expect("state")).await.expect("server");
    let mut a = args(format!("ws://{}/v1/sessions/ws", server.addr()));
    (a.map, a.start, a.goal) =
        ("warehouse".into(), Some(Coordinates { x: 2.0, y: 1.0 }), Some(Coordinates { x: 17.0, y: 13.0 }));
    (a.sessions, a.scan_beams, a.tracks, a.stagger) = (4, 180, 6, 1.0);
    let report = load(&a).await.expect("load");
    assert_eq!((report.started, report.connect_errors, report.start_errors), (4, 0, 0), "{report:?}");
    assert_eq!((report.cmds, report.errors, report.unanswered), (report.updates, 0, 0), "{report:?}");
    assert!(report.updates > 0 && report.points_per_update > 0.0 && report.points_per_update <= 180.0);
    assert_eq!(report.walkers, 6);
    server.shutdown();
    let data_dir = server.state().config.data_dir.clone();
    server.stopped().await.expect("clean stop");
    let _ = std::fs::remove_dir_all(data_dir);
}

/// Open sessions once the load test has sent `stop` on each (the server may take a
/// moment to notice the close).
async fn service_sessions_after_stop(server: &service::Server) -> usize {
    for _ in 0..50 {
        let open = server.state().sessions.len();
        if open == 0 {
            return 0;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    server.state().sessions.len()
}

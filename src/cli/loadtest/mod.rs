//! `fusion-nav loadtest`: opens N WebSocket robot sessions against a running service,
//! drives each at R updates per second for a bounded time and reports the command
//! latency (update sent to its `cmd` received, matched by `seq`) as percentiles.
//!
//! Each session is a realistic robot: it integrates the commands it gets with a unicycle
//! model, sends its pose and velocity (no obstacles) and, on `arrived`, is sent back to
//! where it started with a `goal` message, so it keeps driving for the whole run.
//! Sessions' update ticks are spread evenly over one period rather than all at once; with
//! `--stagger S` the robots also set off spread over S seconds before the measured run, so
//! they are spread along the route rather than driving it in lock-step.

mod robot;

use std::io::IsTerminal as _;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context as _;
use serde::Serialize;
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

use super::plan::Coordinates;
pub use robot::Unicycle;
use robot::{Live, Plan, Run, SessionOutcome, session};

/// The start used when `--start` is absent: the query of the bundled `fig7-a` map.
pub const DEFAULT_START: Coordinates = Coordinates { x: 10.5, y: 2.5 };
/// The goal used when `--goal` is absent: the query of the bundled `fig7-a` map.
pub const DEFAULT_GOAL: Coordinates = Coordinates { x: 31.5, y: 31.5 };

/// How long one session may take to connect and get `started`.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How often a robot waiting to set off (`--stagger`) pings, so that the service does not
/// close its session as idle.
const KEEPALIVE: Duration = Duration::from_secs(1);
/// How long a session waits for its last commands after the run.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(2);

/// Arguments of `fusion-nav loadtest`.
#[derive(Clone, Debug, clap::Args)]
pub struct LoadtestArgs {
    /// WebSocket URL of the robot sessions.
    #[arg(long, default_value = "ws://127.0.0.1:8080/v1/sessions/ws")]
    pub url: String,
    /// Map id to drive on (default: the bundled fig7-a).
    #[arg(long, default_value = "fig7-a")]
    pub map: String,
    /// Sessions open at once.
    #[arg(long, default_value_t = 100)]
    pub sessions: usize,
    /// Updates per second of each session, Hz.
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Length of the measured run, seconds (after every session has started).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Start position X,Y, metres (default: fig7-a's start 10.5,2.5).
    #[arg(long)]
    pub start: Option<Coordinates>,
    /// Goal position X,Y, metres (default: fig7-a's goal 31.5,31.5).
    #[arg(long)]
    pub goal: Option<Coordinates>,
    /// Bearer token for the WebSocket upgrade.
    #[arg(long, env = "FUSION_NAV_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,
    /// Seconds over which the robots set off before the measured run (session i after i/N
    /// of it), so the fleet is spread along the route instead of driving it in lock-step;
    /// only the updates of the measured run are counted. 0: all set off together.
    #[arg(long, default_value_t = 0.0)]
    pub stagger: f64,
    /// Sessions connecting at the same time during the ramp-up.
    #[arg(long, default_value_t = 32)]
    pub connect_concurrency: usize,
    /// Worker threads of the client's runtime (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Command latency percentiles, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencyMs {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl LatencyMs {
    /// Percentiles (nearest rank) of `samples_us`, microseconds; zeros when empty.
    pub fn from_micros(samples_us: &mut [u32]) -> Self {
        if samples_us.is_empty() {
            return Self::default();
        }
        samples_us.sort_unstable();
        let rank = |q: f64| {
            let index = (q * samples_us.len() as f64).ceil() as usize;
            samples_us[index.clamp(1, samples_us.len()) - 1] as f64 / 1000.0
        };
        let sum: u64 = samples_us.iter().map(|&s| u64::from(s)).sum();
        Self {
            p50: rank(0.50),
            p90: rank(0.90),
            p99: rank(0.99),
            max: rank(1.0),
            mean: sum as f64 / samples_us.len() as f64 / 1000.0,
        }
    }
}

/// What a load test measured.
#[derive(Clone, Debug, Serialize)]
pub struct LoadReport {
    /// The WebSocket URL.
    pub url: String,
    /// The map id.
    pub map: String,
    /// Sessions asked for.
    pub sessions: usize,
    /// Sessions that got `started`.
    pub started: usize,
    /// Sessions that could not connect (refused, upgrade rejected, timeout).
    pub connect_errors: usize,
    /// Sessions whose `start` got an `error`.
    pub start_errors: usize,
    /// Sessions the server closed before the end of the run.
    pub closed_early: usize,
    /// Updates per second of each session, Hz.
    pub rate_hz: f64,
    /// Length of the measured run, seconds.
    pub duration_s: f64,
    /// Updates sent.
    pub updates: u64,
    /// `cmd` answers received (each matched to its update).
    pub cmds: u64,
    /// `error` messages received after `started`.
    pub errors: u64,
    /// Updates never answered.
    pub unanswered: u64,
    /// Times a robot reached its goal (it is then sent back).
    pub arrivals: u64,
    /// Commands per second over the run.
    pub cmds_per_s: f64,
    /// Update-to-cmd round trip, milliseconds.
    pub latency_ms: LatencyMs,
}

/// Runs the load test (inside a Tokio runtime) and returns what it measured.
pub async fn load(args: &LoadtestArgs) -> anyhow::Result<LoadReport> {
    anyhow::ensure!(args.sessions > 0, "--sessions must be at least 1");
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0,
        "--rate must be in (0, 1000] Hz"
    );
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0,
        "--duration must be in (0, 3600] s"
    );
    anyhow::ensure!(
        args.stagger.is_finite() && (0.0..=3600.0).contains(&args.stagger),
        "--stagger must be in [0, 3600] s"
    );
    let plan = Plan {
        url: args.url.clone(),
        token: args.api_token.clone(),
        map: args.map.clone(),
        start: args.start.unwrap_or(DEFAULT_START),
        goal: args.goal.unwrap_or(DEFAULT_GOAL),
        period: Duration::from_secs_f64(1.0 / args.rate),
    };
    // Fail early, with the reason, when the URL is unusable.
    plan.url.as_str().into_client_request().with_context(|| format!("bad WebSocket URL `{}`", plan.url))?;
    let live = Arc::new(Live::default());
    let connect_slots = Arc::new(tokio::sync::Semaphore::new(args.connect_concurrency.max(1)));
    let (go_tx, go_rx) = tokio::sync::watch::channel::<Option<Run>>(None);
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::unbounded_channel::<()>();
    let mut tasks = tokio::task::JoinSet::new();
    for index in 0..args.sessions {
        let plan = plan.clone();
        let live = live.clone();
        let slots = connect_slots.clone();
        let go = go_rx.clone();
        let ready = ready_tx.clone();
        let fraction = index as f64 / args.sessions as f64;
        let offset = Duration::from_secs_f64(args.stagger * fraction) + plan.period.mul_f64(fraction);
        tasks.spawn(session(plan, live, slots, ready, go, offset));
    }
    drop(ready_tx);
    wait_for_ramp_up(args, &mut ready_rx).await;
    let set_off = Instant::now();
    let start = set_off + Duration::from_secs_f64(args.stagger);
    let end = start + Duration::from_secs_f64(args.duration);
    go_tx.send_replace(Some(Run { set_off, start, end }));
    show_progress(args, &live, start, end).await;
    let mut outcomes = Vec::with_capacity(args.sessions);
    while let Some(outcome) = tasks.join_next().await {
        outcomes.push(outcome.context("a session task failed")?);
    }
    let elapsed = (Instant::now().min(end) - start).as_secs_f64();
    Ok(report(args, &plan, outcomes, elapsed))
}

/// The ramp-up: waits until every session has connected and started, or failed.
async fn wait_for_ramp_up(args: &LoadtestArgs, ready_rx: &mut tokio::sync::mpsc::UnboundedReceiver<()>) {
    let progress = std::io::stderr().is_terminal() && !args.json;
    let ramp_start = Instant::now();
    let mut ready = 0;
    while ready_rx.recv().await.is_some() {
        ready += 1;
        if progress {
            eprint!(
                "\rconnecting {ready}/{} ({:.1} s)   ",
                args.sessions,
                ramp_start.elapsed().as_secs_f64()
            );
        }
    }
}

/// On a terminal, a progress line once a second until `end`.
async fn show_progress(args: &LoadtestArgs, live: &Live, start: Instant, end: Instant) {
    if !std::io::stderr().is_terminal() || args.json {
        return;
    }
    if args.stagger > 0.0 {
        eprint!("\rsetting off over {:.0} s   ", args.stagger);
    }
    let mut ticker = tokio::time::interval_at(start + Duration::from_secs(1), Duration::from_secs(1));
    let mut last = 0;
    while Instant::now() < end {
        ticker.tick().await;
        let cmds = live.cmds.load(Ordering::Relaxed);
        eprint!(
            "\r{:5.1}/{:.0} s  cmds {cmds} ({}/s)  errors {}   ",
            start.elapsed().as_secs_f64().min(args.duration),
            args.duration,
            cmds - last,
            live.errors.load(Ordering::Relaxed)
        );
        last = cmds;
    }
    eprintln!();
}

fn report(args: &LoadtestArgs, plan: &Plan, outcomes: Vec<SessionOutcome>, elapsed_s: f64) -> LoadReport {
    let count = |f: fn(&SessionOutcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    let sum = |f: fn(&SessionOutcome) -> u64| outcomes.iter().map(f).sum::<u64>();
    let mut latencies: Vec<u32> = outcomes.iter().flat_map(|o| o.latencies_us.iter().copied()).collect();
    let cmds = sum(|o| o.cmds);
    LoadReport {
        url: plan.url.clone(),
        map: plan.map.clone(),
        sessions: args.sessions,
        started: count(|o| o.started),
        connect_errors: count(|o| o.connect_error),
        start_errors: count(|o| o.start_error),
        closed_early: count(|o| o.closed_early),
        rate_hz: args.rate,
        duration_s: elapsed_s,
        updates: sum(|o| o.updates),
        cmds,
        errors: sum(|o| o.errors),
        unanswered: sum(|o| o.unanswered),
        arrivals: sum(|o| o.arrivals),
        cmds_per_s: if elapsed_s > 0.0 { cmds as f64 / elapsed_s } else { 0.0 },
        latency_ms: LatencyMs::from_micros(&mut latencies),
    }
}

fn print_table(report: &LoadReport) {
    let l = &report.latency_ms;
    println!("url          {}  (map {})", report.url, report.map);
    println!(
        "sessions     {} asked, {} started, {} connect errors, {} start errors, {} closed early",
        report.sessions, report.started, report.connect_errors, report.start_errors, report.closed_early
    );
    println!("run          {:.1} s at {} Hz per session", report.duration_s, report.rate_hz);
    println!(
        "messages     {} updates, {} cmds ({:.0}/s), {} errors, {} unanswered, {} arrivals",
        report.updates, report.cmds, report.cmds_per_s, report.errors, report.unanswered, report.arrivals
    );
    println!(
        "latency ms   p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}  mean {:.2}",
        l.p50, l.p90, l.p99, l.max, l.mean
    );
}

/// Runs the load test on its own multi-thread runtime and prints the report.
pub fn run(args: LoadtestArgs) -> anyhow::Result<()> {
    let mut builder = tokio::runtime::Builder::new_multi_thread();
    builder.enable_all();
    if args.threads > 0 {
        builder.worker_threads(args.threads);
    }
    let runtime = builder.build().context("cannot build the runtime")?;
    let report = runtime.block_on(load(&args))?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    anyhow::ensure!(report.started > 0, "no session started");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use futures_util::{SinkExt as _, StreamExt as _};
    use serde_json::{Value, json};
    use tokio_tungstenite::tungstenite::Message;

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

    /// A stand-in server on loopback: answers `start` with `started`, every update with a
    /// `cmd` of the same seq, and `stop` by closing.
    async fn echo_server() -> std::net::SocketAddr {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(async move {
            while let Ok((stream, _)) = listener.accept().await {
                tokio::spawn(async move {
                    let Ok(mut ws) = tokio_tungstenite::accept_async(stream).await else { return };
                    while let Some(Ok(message)) = ws.next().await {
                        let Message::Text(text) = message else { continue };
                        let value: Value = serde_json::from_str(&text).expect("json");
                        let answer = match value["type"].as_str() {
                            Some("start") => {
                                json!({"type": "started", "session_id": "s", "path": {"points": []}})
                            }
                            Some("update") => json!({"type": "cmd", "seq": value["seq"], "v": 0.3, "w": 0.1,
                                "mode": "track", "local_goal": [0.0, 0.0]}),
                            Some("stop") => break,
                            _ => json!({"type": "error", "code": "invalid_message", "message": "?"}),
                        };
                        if ws.send(Message::text(answer.to_string())).await.is_err() {
                            break;
                        }
                    }
                    let _ = ws.close(None).await;
                });
            }
        });
        addr
    }

    fn args(url: String, sessions: usize) -> LoadtestArgs {
        LoadtestArgs {
            url,
            map: "fig7-a".into(),
            sessions,
            rate: 20.0,
            duration: 0.5,
            start: None,
            goal: None,
            api_token: None,
            stagger: 0.0,
            connect_concurrency: 4,
            threads: 0,
            json: true,
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn every_update_gets_its_cmd() {
        let addr = echo_server().await;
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
        let addr = echo_server().await;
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
}

//! `fusion-nav loadtest`: opens N WebSocket robot sessions against a running service,
//! drives each at R updates per second for a bounded time and reports the command
//! latency (update sent to its `cmd` received, matched by `seq`) as percentiles.
//!
//! Each session is a realistic robot: it integrates the commands it gets with a unicycle
//! model, sends its pose and velocity and, on `arrived`, is sent back to where it started
//! with a `goal` message, so it keeps driving for the whole run. With `--scan-beams` each
//! update also carries a lidar scan ray-cast at the robot's pose on the map (read at the
//! client from `--map-file`), hitting the walls, the other robots and the walkers; with
//! `--tracks` the walkers in range are sent as tracks ([`scan`], [`walkers`]). Keep-out
//! zones are not simulated.
//! Sessions' update ticks are spread evenly over one period rather than all at once; with
//! `--stagger S` the robots also set off spread over S seconds before the measured run, so
//! they are spread along the route rather than driving it in lock-step.

mod cpu;
mod robot;
pub mod scan;
pub mod walkers;

use std::io::IsTerminal as _;
use std::path::PathBuf;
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
use scan::{Fleet, Lidar, Sensors};
use walkers::Walkers;

use crate::geom::Point2;
use crate::local::RobotLimits;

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
/// The most beams of `--scan-beams`: the service's default `--ws-max-points`, so that a
/// scan (at most one point per beam) always fits in an update of a default server.
pub const MAX_SCAN_BEAMS: usize = 2048;
/// The range of `--scan-range-m`, metres.
pub const SCAN_RANGE_M: (f64, f64) = (0.1, 50.0);
/// The most walkers of `--tracks`: the service's default `--ws-max-tracks`, so that every
/// walker in range fits in an update of a default server.
pub const MAX_TRACKS: usize = 64;
/// The extensions `--map-file` is looked for with under `maps/` when it is not given.
const MAP_EXTENSIONS: [&str; 4] = ["json", "yaml", "yml", "map"];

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
    /// Lidar beams per update, 0 to 2048 (0: no scan). Each update then carries the scan
    /// ray-cast at the robot's pose over 360 degrees: per beam, its first hit within
    /// --scan-range-m on a blocked or unknown cell of the map, another robot of the run (a
    /// disc of the default radius 0.2 m; robots overlapping the scanning one are left out)
    /// or a walker. At most one point per beam, so at most 2048 points, the service's
    /// default --ws-max-points; a server started with a lower --ws-max-points answers
    /// larger scans with `error`, counted in errors. Keep-out zones are not simulated.
    #[arg(long, default_value_t = 0)]
    pub scan_beams: usize,
    /// The lidar's range and the distance walkers are seen as tracks, metres, 0.1 to 50.
    #[arg(long, default_value_t = 8.0)]
    pub scan_range_m: f64,
    /// Walkers on the map, 0 to 64, shared by the whole fleet: discs of radius 0.3 m
    /// walking straight at 0.3 to 1 m/s on free space and bouncing off walls, placed from
    /// --seed at least 1.5 m from the start and the goal. Each update carries those whose
    /// surface is within --scan-range-m as `obstacles.tracks` (ids `walker-<i>`, true
    /// velocities), and the scan hits them.
    #[arg(long, default_value_t = 0)]
    pub tracks: usize,
    /// Seed of the walkers' placement and headings.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The map file the scan is cast on and the walkers walk, read at the client; it must
    /// be the map the service serves as `--map` (default: `maps/<MAP>.json`, `.yaml`, `.yml` or
    /// `.map`, as the service's bundled maps are found). Only read with --scan-beams or
    /// --tracks.
    #[arg(long)]
    pub map_file: Option<PathBuf>,
    /// Process id of the server, on the same Linux host: its CPU time (user and system,
    /// all threads, from /proc/PID/stat in 10 ms ticks) over the measured run is reported
    /// per command. Everything the process does in that time counts.
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

impl LoadtestArgs {
    /// What `fusion-nav loadtest --url URL` parses to: every other flag at its default (for
    /// tests and embedding, so they start from the CLI's own defaults).
    pub fn with_url(url: &str) -> Self {
        #[derive(clap::Parser)]
        struct Command {
            #[command(flatten)]
            args: LoadtestArgs,
        }
        <Command as clap::Parser>::parse_from(["loadtest", "--url", url]).args
    }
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
    /// Lidar beams per update (0: no scan).
    pub scan_beams: usize,
    /// The lidar's range, metres.
    pub scan_range_m: f64,
    /// Walkers placed on the map (at most `--tracks`; fewer on a tight map).
    pub walkers: usize,
    /// Obstacle points per measured update, mean.
    pub points_per_update: f64,
    /// Tracks per measured update, mean.
    pub tracks_per_update: f64,
    /// Client time spent sensing (the scan and the tracks) per measured update, mean,
    /// microseconds of wall-clock time on the session's task.
    pub sensing_us_per_update: f64,
    /// Client process CPU time (all its threads) per command over the measured run,
    /// milliseconds.
    pub client_cpu_ms_per_cmd: Option<f64>,
    /// CPU time of the `--server-pid` process per command over the measured run,
    /// milliseconds; `None` without the flag.
    pub server_cpu_ms_per_cmd: Option<f64>,
}

/// Checks every flag's range; the error names the flag.
fn check(args: &LoadtestArgs) -> anyhow::Result<()> {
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
    anyhow::ensure!(
        args.scan_beams <= MAX_SCAN_BEAMS,
        "--scan-beams must be in [0, {MAX_SCAN_BEAMS}] (the service's default --ws-max-points), got {}",
        args.scan_beams
    );
    let (lo, hi) = SCAN_RANGE_M;
    anyhow::ensure!(
        args.scan_range_m.is_finite() && (lo..=hi).contains(&args.scan_range_m),
        "--scan-range-m must be in [{lo}, {hi}] m, got {}",
        args.scan_range_m
    );
    anyhow::ensure!(
        args.tracks <= MAX_TRACKS,
        "--tracks must be in [0, {MAX_TRACKS}] (the service's default --ws-max-tracks), got {}",
        args.tracks
    );
    if let Some(pid) = args.server_pid {
        cpu::process_cpu(pid).map_err(|e| anyhow::anyhow!("--server-pid {pid}: {e}"))?;
    }
    Ok(())
}

/// What the robots sense, when they sense anything: the map read from `--map-file` (or
/// found under `maps/`), the lidar and the walkers.
fn sensors(args: &LoadtestArgs, start: Coordinates, goal: Coordinates) -> anyhow::Result<Option<Sensors>> {
    if args.scan_beams == 0 && args.tracks == 0 {
        return Ok(None);
    }
    let path = match &args.map_file {
        Some(path) => path.clone(),
        None => MAP_EXTENSIONS
            .iter()
            .map(|ext| PathBuf::from(format!("maps/{}.{ext}", args.map)))
            .find(|path| path.is_file())
            .with_context(|| {
                format!(
                    "--map-file: no maps/{}.json, .yaml, .yml or .map here; give the file the service serves as --map",
                    args.map
                )
            })?,
    };
    let grid = crate::map::load(&path).with_context(|| format!("--map-file {}", path.display()))?;
    let keep_away = [Point2::new(start.x, start.y), Point2::new(goal.x, goal.y)];
    let walkers = (args.tracks > 0).then(|| Walkers::place(grid.clone(), args.tracks, args.seed, &keep_away));
    Ok(Some(Sensors {
        lidar: (args.scan_beams > 0).then(|| Lidar::new(args.scan_beams, args.scan_range_m)),
        range_m: args.scan_range_m,
        walkers,
        fleet: Fleet::new(args.sessions, RobotLimits::default().radius_m),
        grid,
    }))
}

/// CPU time used so far by this process and by the `--server-pid` process.
#[derive(Clone, Copy, Debug)]
struct CpuSample {
    client: Option<Duration>,
    server: Option<Duration>,
}

impl CpuSample {
    fn take(server_pid: Option<u32>) -> Self {
        Self {
            client: cpu::process_cpu(std::process::id()).ok(),
            server: server_pid.and_then(|pid| cpu::process_cpu(pid).ok()),
        }
    }
}

/// Runs the load test (inside a Tokio runtime) and returns what it measured.
pub async fn load(args: &LoadtestArgs) -> anyhow::Result<LoadReport> {
    check(args)?;
    let start = args.start.unwrap_or(DEFAULT_START);
    let goal = args.goal.unwrap_or(DEFAULT_GOAL);
    let plan = Plan {
        url: args.url.clone(),
        token: args.api_token.clone(),
        map: args.map.clone(),
        start,
        goal,
        period: Duration::from_secs_f64(1.0 / args.rate),
        sensors: sensors(args, start, goal)?.map(Arc::new),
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
        tasks.spawn(session(plan, live, slots, ready, go, index, offset));
    }
    drop(ready_tx);
    wait_for_ramp_up(args, &mut ready_rx).await;
    let set_off = Instant::now();
    let start = set_off + Duration::from_secs_f64(args.stagger);
    let end = start + Duration::from_secs_f64(args.duration);
    go_tx.send_replace(Some(Run { set_off, start, end }));
    let progress = std::io::stderr().is_terminal() && !args.json;
    if progress && args.stagger > 0.0 {
        eprint!("\rsetting off over {:.0} s   ", args.stagger);
    }
    tokio::time::sleep_until(start).await;
    let cpu_start = CpuSample::take(args.server_pid);
    if progress {
        show_progress(args, &live, start, end).await;
    }
    tokio::time::sleep_until(end).await;
    let cpu_end = CpuSample::take(args.server_pid);
    let mut outcomes = Vec::with_capacity(args.sessions);
    while let Some(outcome) = tasks.join_next().await {
        outcomes.push(outcome.context("a session task failed")?);
    }
    let elapsed = (Instant::now().min(end) - start).as_secs_f64();
    let mut report = report(args, &plan, outcomes, elapsed);
    let per_cmd = |a: Option<Duration>, b: Option<Duration>| {
        let cpu = b?.checked_sub(a?)?;
        (report.cmds > 0).then(|| cpu.as_secs_f64() * 1000.0 / report.cmds as f64)
    };
    report.client_cpu_ms_per_cmd = per_cmd(cpu_start.client, cpu_end.client);
    report.server_cpu_ms_per_cmd = per_cmd(cpu_start.server, cpu_end.server);
    Ok(report)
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

/// A progress line once a second from `start` until `end`.
async fn show_progress(args: &LoadtestArgs, live: &Live, start: Instant, end: Instant) {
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
    let updates = sum(|o| o.updates);
    let per_update = |total: f64| if updates > 0 { total / updates as f64 } else { 0.0 };
    let sensing_s: f64 = outcomes.iter().map(|o| o.sensing.as_secs_f64()).sum();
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
        updates,
        cmds,
        errors: sum(|o| o.errors),
        unanswered: sum(|o| o.unanswered),
        arrivals: sum(|o| o.arrivals),
        cmds_per_s: if elapsed_s > 0.0 { cmds as f64 / elapsed_s } else { 0.0 },
        latency_ms: LatencyMs::from_micros(&mut latencies),
        scan_beams: args.scan_beams,
        scan_range_m: args.scan_range_m,
        walkers: plan.sensors.as_ref().and_then(|s| s.walkers.as_ref()).map_or(0, |w| w.count()),
        points_per_update: per_update(sum(|o| o.points) as f64),
        tracks_per_update: per_update(sum(|o| o.tracks) as f64),
        sensing_us_per_update: per_update(sensing_s * 1e6),
        client_cpu_ms_per_cmd: None,
        server_cpu_ms_per_cmd: None,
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
    if report.scan_beams > 0 || report.walkers > 0 {
        println!(
            "sensing      {} beams to {} m, {} walkers: {:.1} points and {:.1} tracks per update, {:.1} us each",
            report.scan_beams,
            report.scan_range_m,
            report.walkers,
            report.points_per_update,
            report.tracks_per_update,
            report.sensing_us_per_update
        );
    }
    let ms = |cpu: Option<f64>| cpu.map_or("-".to_string(), |ms| format!("{ms:.3}"));
    println!(
        "cpu ms/cmd   server {}  client {}",
        ms(report.server_cpu_ms_per_cmd),
        ms(report.client_cpu_ms_per_cmd)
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
mod tests;

//! `fusion-nav sim`: runs the closed-loop simulator ([`crate::sim`]) on a named scenario
//! or a batch of seeded random worlds, prints the metrics (a table, or `--json`), and with
//! `--out DIR` writes a CSV time series of each run.

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde_json::{Value, json};

use crate::geom::Real;
use crate::sim::{self, ControllerKind, EndReason, Metrics, ModeCounts, Outcome, Trace, World};

/// Which controller `--controller` names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerArg {
    /// The fusion controller with the safety-distance behaviours.
    #[default]
    Optimized,
    /// Plain DWA on the same global path, behaviours off.
    Classic,
}

impl From<ControllerArg> for ControllerKind {
    fn from(arg: ControllerArg) -> Self {
        match arg {
            ControllerArg::Optimized => Self::Optimized,
            ControllerArg::Classic => Self::Classic,
        }
    }
}

/// Arguments of `fusion-nav sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario: paper-fig8, head-on, opposite, same, crossing or random.
    #[arg(long)]
    pub scenario: String,
    /// Controller.
    #[arg(long, value_enum, default_value_t = ControllerArg::Optimized)]
    pub controller: ControllerArg,
    /// Seed of the random worlds (world i is built from seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of random worlds (only for `random`).
    #[arg(long, default_value_t = 100)]
    pub worlds: usize,
    /// Directory for the CSV time series and SVG pictures (created if missing).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `fusion-nav sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let kind = ControllerKind::from(args.controller);
    let worlds = if args.scenario == "random" {
        anyhow::ensure!(args.worlds > 0, "--worlds must be at least 1");
        sim::random_worlds(args.seed, args.worlds)
    } else {
        vec![sim::scenario(&args.scenario, args.seed)?]
    };
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let progress = args.scenario == "random" && !args.json && std::io::stderr().is_terminal();
    let mut results = Vec::with_capacity(worlds.len());
    for (i, world) in worlds.iter().enumerate() {
        let outcome = simulate(world, kind);
        if let Some(dir) = &args.out {
            let stem = if args.scenario == "random" {
                format!("random-{}-{}", args.seed + i as u64, kind.name())
            } else {
                format!("{}-{}", world.name, kind.name())
            };
            write_outputs(dir, &stem, world, &outcome, kind)?;
        }
        if progress {
            eprint!("\r{}/{} worlds", i + 1, worlds.len());
        }
        results.push(outcome.metrics);
    }
    if progress {
        eprintln!();
    }
    if args.scenario == "random" {
        let per_world: Vec<Value> = results
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let mut v = metrics_json("random", kind, m);
                v["seed"] = json!(args.seed + i as u64);
                v
            })
            .collect();
        let summary = summary_json(kind, &results);
        if args.json {
            println!("{}", json!({ "worlds": per_world, "summary": summary }));
        } else {
            print!("{}", batch_table(args.seed, kind, &results));
        }
    } else if args.json {
        println!("{}", metrics_json(&worlds[0].name, kind, &results[0]));
    } else {
        print!("{}", metrics_table(&worlds[0].name, kind, &results[0]));
    }
    Ok(())
}

/// Runs the navigator in the world; a world without a global path is a failed run of no
/// steps.
fn simulate(world: &World, kind: ControllerKind) -> Outcome {
    match sim::run_navigator(world, sim::navigator_config(world, kind)) {
        Ok(outcome) => outcome,
        Err(_) => Outcome {
            metrics: Metrics {
                reached: false,
                end: EndReason::Failed,
                collisions: 0,
                time_s: 0.0,
                path_length_m: 0.0,
                min_clearance_static_m: world.static_distance(world.start.position(), world.robot.radius_m),
                min_distance_dynamic_m: None,
                heading_change_deg: 0.0,
                modes: ModeCounts::default(),
                steps: 0,
            },
            trace: Trace::default(),
        },
    }
}

/// Rounds for printing: millimetres and tenths of a degree are plenty.
fn round(x: Real, decimals: i32) -> Real {
    let k = 10f64.powi(decimals);
    (x * k).round() / k
}

/// The `--json` object of one run.
fn metrics_json(scenario: &str, kind: ControllerKind, m: &Metrics) -> Value {
    json!({
        "scenario": scenario,
        "controller": kind.name(),
        "reached": m.reached,
        "collisions": m.collisions,
        "time_s": round(m.time_s, 2),
        "path_length_m": round(m.path_length_m, 3),
        "min_clearance_static_m": round(m.min_clearance_static_m, 3),
        "min_distance_dynamic_m": m.min_distance_dynamic_m.map(|d| round(d, 3)),
        "heading_change_deg": round(m.heading_change_deg, 1),
        "modes": {
            "track": m.modes.track,
            "wait": m.modes.wait,
            "follow": m.modes.follow,
            "avoid": m.modes.avoid,
            "recover": m.modes.recover,
        },
        "end": m.end.name(),
    })
}

/// Aggregates of a batch.
struct Summary {
    worlds: usize,
    reached: usize,
    with_collisions: usize,
    collisions: usize,
    heading_change_deg: Real,
    heading_change_reached_deg: Real,
    time_reached_s: Real,
    path_reached_m: Real,
    min_distance_dynamic_m: Option<Real>,
    min_clearance_static_m: Real,
    timeouts: usize,
    failed: usize,
    modes: ModeCounts,
}

fn summarize(results: &[Metrics]) -> Summary {
    let mut s = Summary {
        worlds: results.len(),
        reached: 0,
        with_collisions: 0,
        collisions: 0,
        heading_change_deg: 0.0,
        heading_change_reached_deg: 0.0,
        time_reached_s: 0.0,
        path_reached_m: 0.0,
        min_distance_dynamic_m: None,
        min_clearance_static_m: Real::INFINITY,
        timeouts: 0,
        failed: 0,
        modes: ModeCounts::default(),
    };
    for m in results {
        if m.reached {
            s.reached += 1;
            s.heading_change_reached_deg += m.heading_change_deg;
            s.time_reached_s += m.time_s;
            s.path_reached_m += m.path_length_m;
        }
        s.with_collisions += usize::from(m.collisions > 0);
        s.collisions += m.collisions;
        s.heading_change_deg += m.heading_change_deg;
        if let Some(d) = m.min_distance_dynamic_m {
            s.min_distance_dynamic_m = Some(s.min_distance_dynamic_m.map_or(d, |x: Real| x.min(d)));
        }
        s.min_clearance_static_m = s.min_clearance_static_m.min(m.min_clearance_static_m);
        s.timeouts += usize::from(m.end == EndReason::Timeout);
        s.failed += usize::from(m.end == EndReason::Failed);
        let c = &mut s.modes;
        c.track += m.modes.track;
        c.wait += m.modes.wait;
        c.follow += m.modes.follow;
        c.avoid += m.modes.avoid;
        c.recover += m.modes.recover;
    }
    s
}

fn summary_json(kind: ControllerKind, results: &[Metrics]) -> Value {
    let s = summarize(results);
    let n = s.worlds.max(1) as Real;
    let per_reached = |x: Real| if s.reached > 0 { Some(round(x / s.reached as Real, 3)) } else { None };
    json!({
        "controller": kind.name(),
        "worlds": s.worlds,
        "reached": s.reached,
        "success_rate": round(s.reached as Real / n, 4),
        "collision_rate": round(s.with_collisions as Real / n, 4),
        "worlds_with_collisions": s.with_collisions,
        "collisions_total": s.collisions,
        "heading_change_deg_total": round(s.heading_change_deg, 1),
        "heading_change_deg_mean_reached": per_reached(s.heading_change_reached_deg),
        "time_s_mean_reached": per_reached(s.time_reached_s),
        "path_length_m_mean_reached": per_reached(s.path_reached_m),
        "min_distance_dynamic_m": s.min_distance_dynamic_m.map(|d| round(d, 3)),
        "min_clearance_static_m": round(s.min_clearance_static_m, 3),
        "timeouts": s.timeouts,
        "failed": s.failed,
        "modes": {
            "track": s.modes.track,
            "wait": s.modes.wait,
            "follow": s.modes.follow,
            "avoid": s.modes.avoid,
            "recover": s.modes.recover,
        },
    })
}

fn fmt_opt(d: Option<Real>) -> String {
    d.map_or_else(|| "-".to_string(), |d| format!("{d:.3}"))
}

fn metrics_table(scenario: &str, kind: ControllerKind, m: &Metrics) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "scenario                {scenario}");
    let _ = writeln!(s, "controller              {}", kind.name());
    let _ = writeln!(s, "reached                 {} ({})", m.reached, m.end.name());
    let _ = writeln!(s, "collisions              {}", m.collisions);
    let _ = writeln!(s, "time                    {:.1} s", m.time_s);
    let _ = writeln!(s, "path length             {:.2} m", m.path_length_m);
    let _ = writeln!(s, "min clearance static    {:.3} m", m.min_clearance_static_m);
    let _ = writeln!(s, "min distance dynamic    {} m", fmt_opt(m.min_distance_dynamic_m));
    let _ = writeln!(s, "heading change          {:.1} deg", m.heading_change_deg);
    let c = m.modes;
    let _ = writeln!(
        s,
        "modes (steps)           track {} wait {} follow {} avoid {} recover {}",
        c.track, c.wait, c.follow, c.avoid, c.recover
    );
    s
}

fn batch_table(seed: u64, kind: ControllerKind, results: &[Metrics]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>6} {:>7} {:>5} {:>7} {:>7} {:>8} {:>8} {:>8}",
        "seed", "reached", "coll", "time_s", "path_m", "head_deg", "min_dyn", "min_stat"
    );
    for (i, m) in results.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>6} {:>7} {:>5} {:>7.1} {:>7.2} {:>8.1} {:>8} {:>8.3}",
            seed + i as u64,
            m.reached,
            m.collisions,
            m.time_s,
            m.path_length_m,
            m.heading_change_deg,
            fmt_opt(m.min_distance_dynamic_m),
            m.min_clearance_static_m
        );
    }
    let sum = summarize(results);
    let n = sum.worlds.max(1) as Real;
    let _ = writeln!(
        s,
        "{}: {} worlds, reached {} ({:.1} %), worlds with collisions {} ({:.1} %), collisions {}, heading change {:.0} deg in all, timeouts {}, failed {}",
        kind.name(),
        sum.worlds,
        sum.reached,
        100.0 * sum.reached as Real / n,
        sum.with_collisions,
        100.0 * sum.with_collisions as Real / n,
        sum.collisions,
        sum.heading_change_deg,
        sum.timeouts,
        sum.failed
    );
    s
}

/// Writes `<stem>.csv` (the SVG pictures come with the shared SVG canvas).
fn write_outputs(
    dir: &Path,
    stem: &str,
    world: &World,
    outcome: &Outcome,
    _kind: ControllerKind,
) -> anyhow::Result<()> {
    let files = [(format!("{stem}.csv"), csv(world, &outcome.trace))];
    for (name, body) in files {
        let path = dir.join(name);
        std::fs::write(&path, body).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The time series: one row per control step.
fn csv(world: &World, trace: &Trace) -> String {
    let mut s = String::from("t_s,x_m,y_m,theta_rad,v_mps,w_radps,mode");
    for o in &world.dynamic {
        let _ = write!(s, ",{0}_x_m,{0}_y_m", o.id);
    }
    s.push('\n');
    for sample in &trace.samples {
        let p = &sample.pose;
        let _ = write!(
            s,
            "{:.2},{:.4},{:.4},{:.5},{:.4},{:.5},{}",
            sample.t_s,
            p.x,
            p.y,
            p.theta,
            sample.command.v_mps,
            sample.command.w_radps,
            sample.mode.name()
        );
        for q in &sample.obstacles {
            let _ = write!(s, ",{:.4},{:.4}", q.x, q.y);
        }
        s.push('\n');
    }
    s
}

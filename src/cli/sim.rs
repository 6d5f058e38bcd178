//! `fusion-nav sim`: runs the closed-loop simulator ([`crate::sim`]) on a named scenario
//! or a batch of seeded random worlds, prints the metrics (a table, or `--json`), and with
//! `--out DIR` writes a CSV time series and SVG pictures of each run (the trajectory
//! picture of the paper's Figures 8 and 10, the attitude angle of Figure 11, and the
//! linear and angular velocity of Figure 12).

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::PathBuf;

use anyhow::Context as _;
use serde_json::{Value, json};

use super::sim_pictures::fmt_opt;
use crate::geom::{Point2, Pose, Real};
use crate::local::NavigatorConfig;
use crate::sim::{self, ControllerKind, EndReason, Metrics, ModeCounts, Outcome, Trace, World};

/// A pose `X,Y` or `X,Y,THETA` as given on the command line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseArg {
    /// x, metres.
    pub x: Real,
    /// y, metres.
    pub y: Real,
    /// Heading, radians, when given.
    pub theta: Option<Real>,
}

impl std::str::FromStr for PoseArg {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let values: Vec<Real> = s
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<Real>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or(format!("`{v}` is not a number"))
            })
            .collect::<Result<_, _>>()?;
        match values[..] {
            [x, y] => Ok(Self { x, y, theta: None }),
            [x, y, theta] => Ok(Self { x, y, theta: Some(theta) }),
            _ => Err(format!("expected X,Y or X,Y,THETA, got `{s}`")),
        }
    }
}

/// Arguments of `fusion-nav sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario: paper-fig8, head-on, opposite, same, crossing or random (or `--map`); or a
    /// fleet of robots that see each other: fleet-corridor, fleet-crossing or fleet-random.
    #[arg(long, required_unless_present = "map", conflicts_with = "map")]
    pub scenario: Option<String>,
    /// A map file (any format `plan --map` reads) to run the closed loop on instead of a
    /// scenario, from `--start` to `--goal`, with `--walkers` random walkers drawn from
    /// `--seed`.
    #[arg(long, value_name = "FILE", requires_all = ["start", "goal"])]
    pub map: Option<PathBuf>,
    /// With `--map`: the start `X,Y` in world metres, or `X,Y,THETA` with the heading in
    /// radians (default 0).
    #[arg(long, allow_hyphen_values = true, requires = "map")]
    pub start: Option<PoseArg>,
    /// With `--map`: the goal `X,Y`, or `X,Y,THETA` to arrive facing THETA radians.
    #[arg(long, allow_hyphen_values = true, requires = "map")]
    pub goal: Option<PoseArg>,
    /// With `--map`: how many random walkers to place on the map's free space (fewer when
    /// the map has no room for them; at most 64).
    #[arg(long, default_value_t = 2, requires = "map")]
    pub walkers: usize,
    /// Controller.
    #[arg(long, value_enum, default_value = "optimized")]
    pub controller: ControllerKind,
    /// Seed of the random worlds (world i is built from seed + i), or of the walkers of
    /// `--map`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of random worlds (only for `random`).
    #[arg(long, default_value_t = 100)]
    pub worlds: usize,
    /// Fleet scenarios: how many robots, 1 to 16 (default: the scenario's 4, 4 or 6).
    #[arg(long, value_name = "N")]
    pub robots: Option<usize>,
    /// Fleet scenarios: how the robots see each other (`tracks` is the ablation: only as
    /// sensed tracks without velocity, no right of way).
    #[arg(long, value_enum, default_value = "fleet")]
    pub sharing: sim::Sharing,
    /// Directory for the CSV time series and SVG pictures (created if missing).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The safety distance d, metres: the optimized controller's behaviours keep it
    /// (default: the preset's 0.3); given with classic, its DWA keeps it from the moving
    /// obstacles instead of only its static margin (no behaviours).
    #[arg(long, value_name = "M")]
    pub safety_distance: Option<Real>,
    /// Drop every world's moving obstacles: the ablation that shows what they cost (without
    /// them the behaviours never engage and both controllers drive alike).
    #[arg(long)]
    pub static_only: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// What the worlds of one `sim` run are: a named scenario, the random batch, or a map.
enum Batch {
    /// One named scenario.
    Scenario,
    /// `--scenario random`: `--worlds` seeded worlds.
    Random,
    /// `--map`: one world on a map file, with what it reports beside the metrics.
    Map(Value),
}

/// Builds the worlds `args` ask for.
fn build_worlds(args: &SimArgs) -> anyhow::Result<(Batch, Vec<World>)> {
    if let Some(path) = &args.map {
        let (start, goal) =
            (args.start.context("--map needs --start")?, args.goal.context("--map needs --goal")?);
        let grid = crate::map::load(path)?;
        let name = path.file_stem().map_or_else(|| "map".into(), |s| s.to_string_lossy().into_owned());
        let built = sim::map_world(
            &name,
            grid,
            Pose::new(start.x, start.y, start.theta.unwrap_or(0.0)),
            Point2::new(goal.x, goal.y),
            goal.theta,
            args.walkers,
            args.seed,
        )
        .with_context(|| format!("cannot run on {}", path.display()))?;
        if built.walkers_placed < args.walkers {
            eprintln!(
                "fusion-nav: {} of {} walkers placed: the map has no more room for them",
                built.walkers_placed, args.walkers
            );
        }
        let extra = json!({
            "map": path.display().to_string(),
            "seed": args.seed,
            "walkers": args.walkers,
            "walkers_placed": built.walkers_placed,
        });
        return Ok((Batch::Map(extra), vec![built.world]));
    }
    let scenario = args.scenario.as_deref().context("--scenario or --map is required")?;
    if scenario == "random" {
        anyhow::ensure!(args.worlds > 0, "--worlds must be at least 1");
        return Ok((Batch::Random, sim::random_worlds(args.seed, args.worlds)));
    }
    Ok((Batch::Scenario, vec![sim::scenario(scenario, args.seed)?]))
}

/// Runs `fusion-nav sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let kind = args.controller;
    if let Some(d) = args.safety_distance {
        anyhow::ensure!(
            d.is_finite() && (0.0..=2.0).contains(&d),
            "--safety-distance must be between 0 and 2 m, got {d}"
        );
    }
    if let Some(name) = args.scenario.as_deref().filter(|s| s.starts_with("fleet-")) {
        return super::sim_fleet::run(&args, name);
    }
    anyhow::ensure!(args.robots.is_none(), "--robots is for the fleet scenarios");
    let (batch, mut worlds) = build_worlds(&args)?;
    let random = matches!(batch, Batch::Random);
    if args.static_only {
        for world in &mut worlds {
            world.dynamic.clear();
        }
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let progress = random && !args.json && std::io::stderr().is_terminal();
    let mut results = Vec::with_capacity(worlds.len());
    for (i, world) in worlds.iter().enumerate() {
        let mut config = sim::navigator_config(world, kind);
        if let Some(d) = args.safety_distance {
            config.behaviours.safety_distance_m = d;
            config.behaviours.classic_keeps_d = kind == ControllerKind::Classic;
        }
        let outcome = simulate(world, config);
        if let Some(dir) = &args.out {
            let stem = if random {
                format!("random-{}-{}", args.seed + i as u64, kind.name())
            } else {
                format!("{}-{}", world.name, kind.name())
            };
            super::sim_pictures::write_outputs(dir, &stem, world, &outcome, kind)?;
        }
        if progress {
            eprint!("\r{}/{} worlds", i + 1, worlds.len());
        }
        results.push(outcome.metrics);
    }
    if progress {
        eprintln!();
    }
    report(&args, kind, &batch, &worlds, &results);
    Ok(())
}

/// Prints the results: a table, or `--json`.
fn report(args: &SimArgs, kind: ControllerKind, batch: &Batch, worlds: &[World], results: &[Metrics]) {
    // The d kept from moving obstacles, as the JSON reports it: the behaviours' (the
    // preset's unless given), none for classic unless given.
    let safety_distance_m = match kind {
        ControllerKind::Optimized => {
            Some(args.safety_distance.unwrap_or(NavigatorConfig::default().behaviours.safety_distance_m))
        }
        ControllerKind::Classic => args.safety_distance,
    };
    if let Batch::Random = batch {
        let per_world: Vec<Value> = results
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let mut v = metrics_json("random", kind, m);
                v["seed"] = json!(args.seed + i as u64);
                v
            })
            .collect();
        let mut summary = summary_json(kind, results);
        summary["safety_distance_m"] = json!(safety_distance_m);
        summary["static_only"] = json!(args.static_only);
        if args.json {
            println!("{}", json!({ "worlds": per_world, "summary": summary }));
        } else {
            print!("{}", batch_table(args.seed, kind, results));
        }
    } else if args.json {
        let mut v = metrics_json(&worlds[0].name, kind, &results[0]);
        v["safety_distance_m"] = json!(safety_distance_m);
        v["static_only"] = json!(args.static_only);
        if let Batch::Map(extra) = batch {
            for (key, value) in extra.as_object().into_iter().flatten() {
                v[key] = value.clone();
            }
        }
        println!("{v}");
    } else {
        print!("{}", metrics_table(&worlds[0].name, kind, &results[0]));
    }
}

/// Runs the navigator in the world; a world without a global path is a failed run of no
/// steps.
fn simulate(world: &World, config: NavigatorConfig) -> Outcome {
    match sim::run_navigator(world, config) {
        Ok(outcome) => outcome,
        Err(_) => Outcome {
            metrics: Metrics {
                reached: false,
                end: EndReason::Failed,
                collisions: 0,
                collisions_static: 0,
                collisions_dynamic: 0,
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
        "collisions_static": m.collisions_static,
        "collisions_dynamic": m.collisions_dynamic,
        "time_s": round(m.time_s, 2),
        "path_length_m": round(m.path_length_m, 3),
        "min_clearance_static_m": round(m.min_clearance_static_m, 3),
        "min_distance_dynamic_m": m.min_distance_dynamic_m.map(|d| round(d, 3)),
        "heading_change_deg": round(m.heading_change_deg, 1),
        "modes": {
            "track": m.modes.track,
            "wait": m.modes.wait,
            "follow": m.modes.follow,
            "evade": m.modes.evade,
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
    with_static_collisions: usize,
    with_dynamic_collisions: usize,
    collisions: usize,
    collisions_static: usize,
    collisions_dynamic: usize,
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
        with_static_collisions: 0,
        with_dynamic_collisions: 0,
        collisions: 0,
        collisions_static: 0,
        collisions_dynamic: 0,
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
        s.with_static_collisions += usize::from(m.collisions_static > 0);
        s.with_dynamic_collisions += usize::from(m.collisions_dynamic > 0);
        s.collisions += m.collisions;
        s.collisions_static += m.collisions_static;
        s.collisions_dynamic += m.collisions_dynamic;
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
        c.evade += m.modes.evade;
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
        "worlds_with_static_collisions": s.with_static_collisions,
        "worlds_with_dynamic_collisions": s.with_dynamic_collisions,
        "collisions_total": s.collisions,
        "collisions_static_total": s.collisions_static,
        "collisions_dynamic_total": s.collisions_dynamic,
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
            "evade": s.modes.evade,
            "avoid": s.modes.avoid,
            "recover": s.modes.recover,
        },
    })
}

fn metrics_table(scenario: &str, kind: ControllerKind, m: &Metrics) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "scenario                {scenario}");
    let _ = writeln!(s, "controller              {}", kind.name());
    let _ = writeln!(s, "reached                 {} ({})", m.reached, m.end.name());
    let _ = writeln!(
        s,
        "collisions              {} (static {}, dynamic {})",
        m.collisions, m.collisions_static, m.collisions_dynamic
    );
    let _ = writeln!(s, "time                    {:.1} s", m.time_s);
    let _ = writeln!(s, "path length             {:.2} m", m.path_length_m);
    let _ = writeln!(s, "min clearance static    {:.3} m", m.min_clearance_static_m);
    let _ = writeln!(s, "min distance dynamic    {} m", fmt_opt(m.min_distance_dynamic_m));
    let _ = writeln!(s, "heading change          {:.1} deg", m.heading_change_deg);
    let c = m.modes;
    let _ = writeln!(
        s,
        "modes (steps)           track {} wait {} follow {} evade {} avoid {} recover {}",
        c.track, c.wait, c.follow, c.evade, c.avoid, c.recover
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
        "{}: {} worlds, reached {} ({:.1} %), worlds with collisions {} ({:.1} %; static {}, dynamic {}), collisions {}, heading change {:.0} deg in all, timeouts {}, failed {}",
        kind.name(),
        sum.worlds,
        sum.reached,
        100.0 * sum.reached as Real / n,
        sum.with_collisions,
        100.0 * sum.with_collisions as Real / n,
        sum.with_static_collisions,
        sum.with_dynamic_collisions,
        sum.collisions,
        sum.heading_change_deg,
        sum.timeouts,
        sum.failed
    );
    s
}

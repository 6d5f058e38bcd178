//! `fusion-nav sim`: runs the closed-loop simulator ([`crate::sim`]) on a named scenario
//! or a batch of seeded random worlds, prints the metrics (a table, or `--json`), and with
//! `--out DIR` writes a CSV time series and SVG pictures of each run (the trajectory
//! picture of the paper's Figures 8 and 10, the attitude angle of Figure 11, and the
//! linear and angular velocity of Figure 12).

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde_json::{Value, json};

use crate::geom::{Point2, Real};
use crate::local::{Mode, NavigatorConfig};
use crate::sim::{self, ControllerKind, EndReason, Metrics, ModeCounts, Outcome, Shape, Trace, World};
use crate::svg::{LegendEntry, LegendSymbol, LineChart, MapStyle, Series, Stroke, SvgCanvas};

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

/// Runs `fusion-nav sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let kind = ControllerKind::from(args.controller);
    if let Some(d) = args.safety_distance {
        anyhow::ensure!(
            d.is_finite() && (0.0..=2.0).contains(&d),
            "--safety-distance must be between 0 and 2 m, got {d}"
        );
    }
    let mut worlds = if args.scenario == "random" {
        anyhow::ensure!(args.worlds > 0, "--worlds must be at least 1");
        sim::random_worlds(args.seed, args.worlds)
    } else {
        vec![sim::scenario(&args.scenario, args.seed)?]
    };
    if args.static_only {
        for world in &mut worlds {
            world.dynamic.clear();
        }
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // The d kept from moving obstacles, as the JSON reports it: the behaviours' (the
    // preset's unless given), none for classic unless given.
    let safety_distance_m = match kind {
        ControllerKind::Optimized => {
            Some(args.safety_distance.unwrap_or(NavigatorConfig::default().behaviours.safety_distance_m))
        }
        ControllerKind::Classic => args.safety_distance,
    };
    let progress = args.scenario == "random" && !args.json && std::io::stderr().is_terminal();
    let mut results = Vec::with_capacity(worlds.len());
    for (i, world) in worlds.iter().enumerate() {
        let mut config = sim::navigator_config(world, kind);
        if let Some(d) = args.safety_distance {
            config.behaviours.safety_distance_m = d;
            config.behaviours.classic_keeps_d = kind == ControllerKind::Classic;
        }
        let outcome = simulate(world, config);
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
        let mut summary = summary_json(kind, &results);
        summary["safety_distance_m"] = json!(safety_distance_m);
        summary["static_only"] = json!(args.static_only);
        if args.json {
            println!("{}", json!({ "worlds": per_world, "summary": summary }));
        } else {
            print!("{}", batch_table(args.seed, kind, &results));
        }
    } else if args.json {
        let mut v = metrics_json(&worlds[0].name, kind, &results[0]);
        v["safety_distance_m"] = json!(safety_distance_m);
        v["static_only"] = json!(args.static_only);
        println!("{v}");
    } else {
        print!("{}", metrics_table(&worlds[0].name, kind, &results[0]));
    }
    Ok(())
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

fn fmt_opt(d: Option<Real>) -> String {
    d.map_or_else(|| "-".to_string(), |d| format!("{d:.3}"))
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

/// Writes `<stem>.csv`, `<stem>-map.svg`, `<stem>-attitude.svg` and `<stem>-velocity.svg`.
fn write_outputs(
    dir: &Path,
    stem: &str,
    world: &World,
    outcome: &Outcome,
    kind: ControllerKind,
) -> anyhow::Result<()> {
    let files = [
        (format!("{stem}.csv"), csv(world, &outcome.trace)),
        (format!("{stem}-map.svg"), map_svg(world, outcome, kind)),
        (format!("{stem}-attitude.svg"), attitude_svg(world, &outcome.trace, kind)),
        (format!("{stem}-velocity.svg"), velocity_svg(world, &outcome.trace, kind)),
    ];
    for (name, body) in files {
        let path = dir.join(name);
        std::fs::write(&path, body).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The time series: one row per control step.
fn csv(world: &World, trace: &Trace) -> String {
    let mut s = String::from(
        "t_s,x_m,y_m,theta_rad,v_mps,w_radps,mode,goal_x_m,goal_y_m,dwa_safe,dwa_n_safe,dwa_n_sampled,dwa_static_gap_m,dwa_dynamic_gap_m",
    );
    for o in &world.dynamic {
        let _ = write!(s, ",{0}_x_m,{0}_y_m", o.id);
    }
    s.push('\n');
    for sample in &trace.samples {
        let p = &sample.pose;
        let _ = write!(
            s,
            "{:.2},{:.4},{:.4},{:.5},{:.4},{:.5},{},{:.4},{:.4}",
            sample.t_s,
            p.x,
            p.y,
            p.theta,
            sample.command.v_mps,
            sample.command.w_radps,
            sample.mode.name(),
            sample.local_goal.x,
            sample.local_goal.y
        );
        match &sample.dwa {
            Some(d) => {
                let _ = write!(
                    s,
                    ",{},{},{},{:.4},{:.4}",
                    u8::from(d.safe),
                    d.n_safe,
                    d.n_sampled,
                    d.static_gap_m,
                    d.dynamic_gap_m
                );
            }
            None => s.push_str(",,,,,"),
        }
        for q in &sample.obstacles {
            let _ = write!(s, ",{:.4},{:.4}", q.x, q.y);
        }
        s.push('\n');
    }
    s
}

/// Colour of a mode on the trajectory.
fn mode_color(mode: Mode) -> &'static str {
    match mode {
        Mode::Track => "#2ca02c",
        Mode::Wait => "#ff7f0e",
        Mode::Follow => "#9467bd",
        Mode::Evade => "#e377c2",
        Mode::Avoid => "#d62728",
        Mode::Recover => "#8c564b",
        Mode::Arrived | Mode::Failed => "#000000",
    }
}

const OBSTACLE_COLORS: [&str; 6] = ["#e6ab02", "#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#a6761d"];

/// The trajectory picture: map, unknown obstacles (grey) and what the sensor saw of them,
/// moving obstacles' tracks with their positions every 10 s, the global path (and any
/// replans), and the driven trajectory coloured by mode, with the robot at the same times.
fn map_svg(world: &World, outcome: &Outcome, kind: ControllerKind) -> String {
    let grid = world.map.grid();
    let (min, max) = grid.bounds();
    let width_px = 720.0;
    let mut canvas = SvgCanvas::new(min, max, width_px, 20.0);
    let legend_rows = 2.0;
    let mut margins = canvas.margins();
    margins.top = 44.0;
    margins.bottom = 24.0 + 18.0 * legend_rows;
    canvas.set_margins(margins);
    canvas.grid(grid, &MapStyle { grid_lines: None, ..MapStyle::default() });
    let outline = Stroke::solid("#555555", 1.0);
    for shape in &world.unknown_static {
        match *shape {
            Shape::Circle { center, radius_m } => canvas.disc(center, radius_m, "#b0b0b0", Some(&outline)),
            Shape::Rect { .. } => {
                let corners = shape.corners().unwrap_or_default();
                let pts: String = corners
                    .iter()
                    .map(|&c| {
                        let (x, y) = canvas.to_px(c);
                        format!("{x:.1},{y:.1}")
                    })
                    .collect::<Vec<_>>()
                    .join(" ");
                canvas.raw(&format!(r##"<polygon points="{pts}" fill="#b0b0b0" stroke="#555555"/>"##));
            }
        }
    }
    canvas.dots(&outcome.trace.sensed_points, 1.2, "#d62728");
    let samples = &outcome.trace.samples;
    // Global path, then replans.
    for (i, (_, path)) in outcome.trace.global_paths.iter().enumerate() {
        let stroke = if i == 0 {
            Stroke::dashed("#1f77b4", 2.0, "6 4")
        } else {
            Stroke::dashed("#9ecae1", 1.5, "3 3")
        };
        canvas.polyline(path, &stroke);
    }
    // Moving obstacles: tracks and snapshots.
    let snapshot_every = 10.0;
    let is_snapshot = |t: Real| {
        let k = (t / snapshot_every).round();
        (t - k * snapshot_every).abs() < 1e-6
    };
    for (j, o) in world.dynamic.iter().enumerate() {
        let color = OBSTACLE_COLORS[j % OBSTACLE_COLORS.len()];
        let track: Vec<Point2> = samples.iter().filter_map(|s| s.obstacles.get(j).copied()).collect();
        canvas.polyline(&track, &Stroke::solid(color, 1.5));
        for s in samples.iter().filter(|s| is_snapshot(s.t_s)) {
            if let Some(&p) = s.obstacles.get(j) {
                canvas.disc(p, o.radius_m, color, Some(&Stroke::solid("#000000", 0.8)));
                canvas.text_at(p, &format!("{:.0}", s.t_s), 9.0, "middle");
            }
        }
        if let Some(&p) = track.first() {
            canvas.text_at(Point2::new(p.x + o.radius_m + 0.1, p.y - 0.1), &o.id, 10.0, "start");
        }
    }
    // Driven trajectory, one polyline per run of the same mode.
    let mut i = 0;
    while i + 1 < samples.len() {
        let mode = samples[i].mode;
        let mut j = i + 1;
        while j + 1 < samples.len() && samples[j].mode == mode {
            j += 1;
        }
        let pts: Vec<Point2> = samples[i..=j].iter().map(|s| s.pose.position()).collect();
        canvas.polyline(&pts, &Stroke::solid(mode_color(mode), 2.5));
        i = j;
    }
    // Where the robot stood still waiting (a wait run barely moves, so mark it).
    for pair in samples.windows(2) {
        if pair[1].mode == Mode::Wait && pair[0].mode != Mode::Wait {
            canvas.circle(
                pair[1].pose.position(),
                4.0,
                mode_color(Mode::Wait),
                Some(&Stroke::solid("#000000", 0.8)),
            );
        }
    }
    for s in samples.iter().filter(|s| is_snapshot(s.t_s)) {
        canvas.disc(s.pose.position(), world.robot.radius_m, "none", Some(&Stroke::solid("#000000", 1.0)));
    }
    let start = world.start.position();
    canvas.circle(start, 5.0, "#2ca02c", Some(&Stroke::solid("#000000", 1.0)));
    canvas.circle(world.goal.position, 5.0, "#d62728", Some(&Stroke::solid("#000000", 1.0)));
    let m = &outcome.metrics;
    let title = format!(
        "{} ({}): {} in {:.1} s, {} collisions, min gap dynamic {} m, static {:.2} m, heading change {:.0} deg",
        world.name,
        kind.name(),
        if m.reached { "reached" } else { m.end.name() },
        m.time_s,
        m.collisions,
        fmt_opt(m.min_distance_dynamic_m),
        m.min_clearance_static_m,
        m.heading_change_deg
    );
    canvas.text(margins.left, 26.0, &title, 12.0, "start");
    let mut entries = vec![
        LegendEntry {
            symbol: LegendSymbol::Line(Stroke::dashed("#1f77b4", 2.0, "6 4")),
            label: "global path".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Line(Stroke::dashed("#9ecae1", 1.5, "3 3")),
            label: "replanned".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Swatch { fill: "#b0b0b0".into(), outline: "#555555".into() },
            label: "unknown static".into(),
        },
        LegendEntry { symbol: LegendSymbol::Dot { fill: "#d62728".into() }, label: "sensed".into() },
    ];
    for mode in [Mode::Track, Mode::Wait, Mode::Follow, Mode::Evade, Mode::Avoid, Mode::Recover] {
        entries.push(LegendEntry {
            symbol: LegendSymbol::Line(Stroke::solid(mode_color(mode), 2.5)),
            label: mode.name().into(),
        });
    }
    entries.push(LegendEntry {
        symbol: LegendSymbol::Line(Stroke::solid(OBSTACLE_COLORS[0], 1.5)),
        label: format!(
            "moving obstacles (discs every {snapshot_every:.0} s, robot outline at the same times)"
        ),
    });
    let y = margins.top + canvas.plot_height_px() + 8.0;
    canvas.legend(margins.left, y, canvas.plot_width_px(), &entries);
    canvas.finish()
}

/// Heading over time, unwrapped, degrees (Figure 11).
fn attitude_svg(world: &World, trace: &Trace, kind: ControllerKind) -> String {
    let mut points = Vec::with_capacity(trace.samples.len());
    let mut unwrapped = trace.samples.first().map_or(0.0, |s| s.pose.theta);
    let mut prev = unwrapped;
    for s in &trace.samples {
        unwrapped += crate::geom::normalize_angle(s.pose.theta - prev);
        prev = s.pose.theta;
        points.push((s.t_s, unwrapped.to_degrees()));
    }
    LineChart {
        title: format!("{} ({}): attitude angle", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "heading (deg)".into(),
        series: vec![Series { name: "heading".into(), stroke: Stroke::solid("#1f77b4", 1.5), points }],
    }
    .render(640.0, 220.0)
}

/// Linear and angular velocity over time, stacked (Figure 12).
fn velocity_svg(world: &World, trace: &Trace, kind: ControllerKind) -> String {
    let v: Vec<(Real, Real)> = trace.samples.iter().map(|s| (s.t_s, s.command.v_mps)).collect();
    let w: Vec<(Real, Real)> =
        trace.samples.iter().map(|s| (s.t_s, s.command.w_radps.to_degrees())).collect();
    let top = LineChart {
        title: format!("{} ({}): linear velocity", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "v (m/s)".into(),
        series: vec![Series { name: "v".into(), stroke: Stroke::solid("#1f77b4", 1.5), points: v }],
    }
    .render(640.0, 200.0);
    let bottom = LineChart {
        title: format!("{} ({}): angular velocity", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "w (deg/s)".into(),
        series: vec![Series { name: "w".into(), stroke: Stroke::solid("#d62728", 1.5), points: w }],
    }
    .render(640.0, 200.0);
    stack_svgs(&[top, bottom])
}

/// Stacks complete SVG documents vertically into one (as nested `<svg>` elements).
fn stack_svgs(docs: &[String]) -> String {
    let size = |doc: &str, attr: &str| -> Real {
        let key = format!("{attr}=\"");
        doc.find(&key)
            .and_then(|i| doc[i + key.len()..].split('"').next().and_then(|v| v.parse().ok()))
            .unwrap_or(0.0)
    };
    let width = docs.iter().map(|d| size(d, "width")).fold(0.0, Real::max);
    let mut y = 0.0;
    let mut body = String::new();
    for doc in docs {
        let h = size(doc, "height");
        body.push_str(&doc.replacen("<svg ", &format!("<svg x=\"0\" y=\"{y}\" "), 1));
        y += h;
    }
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{y}\" viewBox=\"0 0 {width} {y}\">\n{body}</svg>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One row per sample, one column per header field, and the goal and DWA columns are
    /// what the controller reported.
    #[test]
    fn the_csv_has_a_column_for_every_field_the_local_goal_and_the_dwa() {
        let world = sim::scenario("same", 0).unwrap();
        let outcome =
            sim::run_navigator(&world, sim::navigator_config(&world, ControllerKind::Optimized)).unwrap();
        let text = csv(&world, &outcome.trace);
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(
            header[..9],
            ["t_s", "x_m", "y_m", "theta_rad", "v_mps", "w_radps", "mode", "goal_x_m", "goal_y_m"]
        );
        assert_eq!(
            header[9..14],
            ["dwa_safe", "dwa_n_safe", "dwa_n_sampled", "dwa_static_gap_m", "dwa_dynamic_gap_m"]
        );
        assert_eq!(header.len(), 14 + 2 * world.dynamic.len());
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), outcome.trace.samples.len());
        for (row, sample) in rows.iter().zip(&outcome.trace.samples) {
            assert_eq!(row.len(), header.len());
            let gx: Real = row[7].parse().unwrap();
            let gy: Real = row[8].parse().unwrap();
            assert!((gx - sample.local_goal.x).abs() < 1e-4 && (gy - sample.local_goal.y).abs() < 1e-4);
            match &sample.dwa {
                Some(d) => {
                    assert_eq!(row[9], if d.safe { "1" } else { "0" });
                    assert_eq!(row[11].parse::<usize>().unwrap(), d.n_sampled);
                }
                None => assert!(row[9..14].iter().all(|f| f.is_empty())),
            }
        }
        // Most steps ran the DWA, and most of those found a trajectory meeting every constraint.
        let ran: Vec<_> = outcome.trace.samples.iter().filter_map(|s| s.dwa).collect();
        assert!(ran.len() > outcome.trace.samples.len() / 2);
        assert!(ran.iter().filter(|d| d.safe).count() > ran.len() / 2);
    }
}

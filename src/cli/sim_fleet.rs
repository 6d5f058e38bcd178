//! `fusion-nav sim --scenario fleet-*`: several robots on one floor that see each other
//! through the fleet ([`crate::sim::run_fleet`]); prints each robot's run and the fleet's
//! contacts and deadlocks (a table, or `--json`), and with `--out DIR` draws every robot's
//! trajectory on the map.

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::Path;

use anyhow::Context as _;
use serde_json::{Value, json};

use super::sim::SimArgs;
use crate::geom::{Point2, Real};
use crate::sim::{self, FleetOutcome, FleetWorld, MAX_FLEET_ROBOTS, RobotRun, Sharing};
use crate::svg::{LegendEntry, LegendSymbol, MAP_AXES_MARGINS, MapStyle, Stroke, SvgCanvas};

/// One colour per robot, in turn.
const ROBOT_COLORS: [&str; 8] =
    ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2"];

/// Runs a fleet scenario.
pub(super) fn run(args: &SimArgs, name: &str) -> anyhow::Result<()> {
    if let Some(n) = args.robots {
        anyhow::ensure!(
            (1..=MAX_FLEET_ROBOTS).contains(&n),
            "--robots must be 1 to {MAX_FLEET_ROBOTS}, got {n}"
        );
    }
    let world = sim::fleet_scenario(name, args.robots, args.seed).with_context(|| {
        format!("unknown fleet scenario `{name}`: one of {}", sim::FLEET_SCENARIOS.join(", "))
    })?;
    let mut config = sim::navigator_config(&world.world, args.controller);
    if let Some(d) = args.safety_distance {
        config.behaviours.safety_distance_m = d;
    }
    if !args.json && std::io::stderr().is_terminal() {
        eprintln!("fusion-nav: running {name} with {} robots ...", world.robots.len());
    }
    let outcome = sim::run_fleet(&world, config, args.sharing)
        .map_err(|(id, e)| anyhow::anyhow!("robot {id} has no path: {e}"))?;
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_svg(dir, name, &world, &outcome, args.sharing)?;
    }
    if args.json {
        println!("{}", fleet_json(name, args, &world, &outcome));
    } else {
        print!("{}", fleet_table(name, args.sharing, &outcome));
    }
    Ok(())
}

fn sharing_name(sharing: Sharing) -> &'static str {
    match sharing {
        Sharing::Fleet => "fleet",
        Sharing::Tracks => "tracks",
    }
}

fn round(x: Real, decimals: i32) -> Real {
    let k = 10f64.powi(decimals);
    (x * k).round() / k
}

/// The `--json` object of a fleet run.
fn fleet_json(name: &str, args: &SimArgs, world: &FleetWorld, o: &FleetOutcome) -> Value {
    let robots: Vec<Value> = o.robots.iter().map(robot_json).collect();
    json!({
        "scenario": name,
        "controller": args.controller.name(),
        "sharing": sharing_name(args.sharing),
        "robots": world.robots.len(),
        "seed": args.seed,
        "arrivals": o.arrivals,
        "deadlocks": o.deadlocks,
        "robot_contacts": o.robot_contacts,
        "walker_contacts": o.walker_contacts,
        "static_contacts": o.static_contacts,
        "min_robot_gap_m": round(o.min_robot_gap_m, 3),
        "time_s": round(o.time_s, 2),
        "runs": robots,
    })
}

fn robot_json(r: &RobotRun) -> Value {
    let m = &r.modes;
    json!({
        "id": r.id,
        "reached": r.reached,
        "end": r.end.name(),
        "time_s": round(r.time_s, 2),
        "path_length_m": round(r.path_length_m, 3),
        "deadlocked": r.deadlocked,
        "modes": {
            "track": m.track, "wait": m.wait, "follow": m.follow, "evade": m.evade,
            "avoid": m.avoid, "recover": m.recover,
        },
    })
}

/// The table of a fleet run: a row per robot, then the fleet's totals.
fn fleet_table(name: &str, sharing: Sharing, o: &FleetOutcome) -> String {
    let mut out = format!("{name} ({} robots, sharing {})\n", o.robots.len(), sharing_name(sharing));
    let _ = writeln!(out, "{:<6} {:<8} {:>8} {:>9} {:>11}", "robot", "end", "time s", "path m", "deadlocked");
    for r in &o.robots {
        let end = if r.reached { "reached" } else { r.end.name() };
        let _ = writeln!(
            out,
            "{:<6} {:<8} {:>8.1} {:>9.2} {:>11}",
            r.id,
            end,
            r.time_s,
            r.path_length_m,
            if r.deadlocked { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        out,
        "arrivals {}/{}, deadlocks {}, contacts robot-robot {} robot-walker {} robot-wall {}, smallest robot gap {:.2} m",
        o.arrivals,
        o.robots.len(),
        o.deadlocks,
        o.robot_contacts,
        o.walker_contacts,
        o.static_contacts,
        o.min_robot_gap_m
    );
    out
}

/// Writes `<name>-fleet.svg`: the map, the walkers' ways, and each robot's trajectory from
/// its start (circle) to its goal (square), with its outline every 10 s.
fn write_svg(
    dir: &Path,
    name: &str,
    world: &FleetWorld,
    o: &FleetOutcome,
    sharing: Sharing,
) -> anyhow::Result<()> {
    let base = &world.world;
    let grid = base.map.grid();
    let (min, max) = grid.bounds();
    let mut canvas = SvgCanvas::new(min, max, 720.0, 20.0);
    let mut margins = canvas.margins();
    margins.top = 44.0;
    margins.left += MAP_AXES_MARGINS.left;
    margins.bottom = 24.0 + MAP_AXES_MARGINS.bottom + 18.0 * 2.0;
    canvas.set_margins(margins);
    canvas.grid(grid, &MapStyle { grid_lines: None, ..MapStyle::default() });
    for walker in &base.dynamic {
        let way: Vec<Point2> = (0..=(o.time_s as usize)).map(|t| walker.position(t as Real)).collect();
        canvas.polyline(&way, &Stroke::dashed("#7f7f7f", 1.2, "2 3"));
    }
    let mut legend = Vec::new();
    for (i, (spec, run)) in world.robots.iter().zip(&o.robots).enumerate() {
        let color = ROBOT_COLORS[i % ROBOT_COLORS.len()];
        let path: Vec<Point2> = run.poses.iter().map(|p| p.position()).collect();
        canvas.polyline(&path, &Stroke::solid(color, 2.0));
        for p in run.poses.iter().step_by((10.0 / base.dt_s).round().max(1.0) as usize) {
            canvas.disc(p.position(), base.robot.radius_m, "none", Some(&Stroke::solid(color, 1.0)));
        }
        canvas.circle(spec.start.position(), 4.5, color, Some(&Stroke::solid("#000000", 1.0)));
        let g = spec.goal.position;
        let half = base.robot.radius_m;
        canvas.rect(
            g - crate::geom::Vector2::new(half, half),
            g + crate::geom::Vector2::new(half, half),
            color,
            None,
        );
        let label = format!("{}{}", run.id, if run.reached { "" } else { " (not reached)" });
        legend.push(LegendEntry { symbol: LegendSymbol::Line(Stroke::solid(color, 2.0)), label });
    }
    legend.push(LegendEntry {
        symbol: LegendSymbol::Line(Stroke::dashed("#7f7f7f", 1.2, "2 3")),
        label: "walkers".into(),
    });
    let title = format!(
        "{name} ({} robots, sharing {}): {} arrived, {} deadlocked, {} robot contacts, smallest robot gap {:.2} m",
        o.robots.len(),
        sharing_name(sharing),
        o.arrivals,
        o.deadlocks,
        o.robot_contacts,
        o.min_robot_gap_m
    );
    canvas.text(margins.left, 26.0, &title, 12.0, "start");
    canvas.map_axes();
    let y = margins.top + canvas.plot_height_px() + MAP_AXES_MARGINS.bottom + 8.0;
    canvas.legend(margins.left, y, canvas.plot_width_px(), &legend);
    let path = dir.join(format!("{name}-fleet.svg"));
    std::fs::write(&path, canvas.finish()).with_context(|| format!("writing {}", path.display()))
}

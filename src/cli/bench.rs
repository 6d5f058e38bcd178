//! `fusion-nav bench`: runs every query of a MovingAI `.scen` file through classic or
//! improved A* and compares the lengths with the file's optimum (Sturtevant 2012).
//!
//! One [`SearchState`] serves the whole file, and each map's traversability mask is
//! built once, so the per-query time is the search alone.

use std::collections::BTreeMap;
use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;

use super::compare;
use crate::map::{self, Scenario};
use crate::plan::{
    Heuristic, ImprovedOptions, PassableGrid, PlannerKind, PlanningMap, SearchQuery, SearchState,
};

/// Arguments of `fusion-nav bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The MovingAI scenario file (with `--compare`: only this one instead of the suite).
    #[arg(long, required_unless_present = "compare")]
    pub scen: Option<PathBuf>,
    /// Compare the whole pipeline of classic and improved, map by map, on the bundled
    /// benchmark and ROS maps (or on `--scen` alone).
    #[arg(long)]
    pub compare: bool,
    /// With `--compare`: the bundled maps folder.
    #[arg(long, default_value = "maps")]
    pub maps: PathBuf,
    /// With `--compare`: queries sampled evenly from each scenario file.
    #[arg(long, default_value_t = 100)]
    pub sample: usize,
    /// With `--compare`: seeded random queries on each ROS map.
    #[arg(long, default_value_t = 16)]
    pub ros_queries: usize,
    /// With `--compare`: runs of each planner per query (the least CPU time counts).
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// With `--compare`: robot radius, metres (at 1 m per cell, 0.2 m inflates nothing).
    #[arg(long, default_value_t = 0.2)]
    pub radius: f64,
    /// Folder holding the maps (looked up by the basename of the map column); default:
    /// the scenario file's folder.
    #[arg(long)]
    pub maps_dir: Option<PathBuf>,
    /// Which planner (classic's lengths must equal the file's optimum).
    #[arg(long, value_enum, default_value = "classic")]
    pub planner: PlannerKind,
    /// Which heuristic h(n).
    #[arg(long, value_enum, default_value = "chebyshev")]
    pub heuristic: Heuristic,
    /// Improved planner without direction pruning (Table 1).
    #[arg(long)]
    pub no_pruning: bool,
    /// Improved planner without the dynamic weighted heuristic (equations 4-6).
    #[arg(long)]
    pub no_dynamic_weight: bool,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
}

/// One query's result, as `--json` prints it (lengths in cells).
#[derive(Clone, Debug, Serialize)]
pub struct ScenarioResult {
    /// The .scen bucket.
    pub bucket: u32,
    /// The map column as written.
    pub map: String,
    /// Start (column, row from the map file's top line).
    pub start: [i32; 2],
    /// Goal, same convention.
    pub goal: [i32; 2],
    /// The file's optimal length, cells.
    pub optimal: f64,
    /// The found length, cells (`null` when no path was found).
    pub length: Option<f64>,
    /// Whether a path was found.
    pub found: bool,
    /// Whether the length is within the file's printed precision of the optimum.
    pub optimal_match: bool,
    /// Nodes expanded.
    pub expanded: usize,
    /// Distinct cells opened.
    pub opened: usize,
    /// Whether the improved search fell back to the full neighbourhood.
    pub fallback: bool,
    /// Search time, microseconds.
    pub time_us: f64,
}

/// Totals over a set of queries.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Totals {
    /// Queries.
    pub scenarios: usize,
    /// Queries with a path.
    pub found: usize,
    /// Found lengths off the optimum by more than the printed precision (or not found).
    pub mismatches: usize,
    /// Queries whose improved search fell back.
    pub fallbacks: usize,
    /// Sum of expanded nodes.
    pub expanded: u64,
    /// Sum of opened cells.
    pub opened: u64,
    /// Sum of search times, microseconds.
    pub time_us: f64,
    /// Sum of found lengths, cells.
    pub length: f64,
    /// Sum of the optima of the found queries, cells.
    pub optimal: f64,
}

impl Totals {
    fn add(&mut self, r: &ScenarioResult) {
        self.scenarios += 1;
        self.found += usize::from(r.found);
        self.mismatches += usize::from(!r.optimal_match);
        self.fallbacks += usize::from(r.fallback);
        self.expanded += r.expanded as u64;
        self.opened += r.opened as u64;
        self.time_us += r.time_us;
        if let Some(length) = r.length {
            self.length += length;
            self.optimal += r.optimal;
        }
    }

    /// Found length over optimum, summed over the found queries.
    fn length_ratio(&self) -> f64 {
        if self.optimal > 0.0 { self.length / self.optimal } else { 1.0 }
    }
}

/// The `--json` document.
#[derive(Debug, Serialize)]
struct Report<'a> {
    scenarios: &'a [ScenarioResult],
    summary: Summary<'a>,
}

#[derive(Debug, Serialize)]
struct Summary<'a> {
    scen: String,
    planner: &'static str,
    heuristic: &'static str,
    direction_pruning: bool,
    dynamic_weight: bool,
    #[serde(flatten)]
    totals: &'a Totals,
    mean_expanded: f64,
    mean_opened: f64,
    mean_time_us: f64,
    length_ratio: f64,
    buckets: Vec<BucketSummary>,
}

#[derive(Debug, Serialize)]
struct BucketSummary {
    bucket: u32,
    #[serde(flatten)]
    totals: Totals,
}

/// Runs every scenario of a file with one reused search state; `progress` is called
/// after each query with (done, total).
pub fn run_scenarios(
    scenarios: &[Scenario],
    maps_dir: &Path,
    query_for: impl Fn(&Scenario, &map::OccupancyGrid) -> SearchQuery,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<ScenarioResult>> {
    let mut maps: HashMap<String, (Arc<PassableGrid>, PlanningMap)> = HashMap::new();
    let mut state = SearchState::new();
    let mut results = Vec::with_capacity(scenarios.len());
    for (k, s) in scenarios.iter().enumerate() {
        let name = s.map_file_name().to_string();
        if !maps.contains_key(&name) {
            let path = maps_dir.join(&name);
            let grid =
                map::load_movingai(&path, 1.0).with_context(|| format!("loading the map of {}", s.map))?;
            let planning = PlanningMap::new(grid);
            let passable = planning.passable(0.0, false);
            maps.insert(name.clone(), (passable, planning));
        }
        let (passable, planning) = &maps[&name];
        let grid = planning.grid();
        anyhow::ensure!(
            (s.width, s.height) == (grid.width(), grid.height()),
            "scenario {} names a {} x {} map, but {} is {} x {}",
            k + 1,
            s.width,
            s.height,
            name,
            grid.width(),
            grid.height()
        );
        let query = query_for(s, grid);
        state.reserve_for(passable);
        let started = Instant::now();
        let found = state.search(passable, &query);
        let time_us = started.elapsed().as_secs_f64() * 1e6;
        let stats = state.last_stats();
        let length = found.ok().map(|p| p.cost_cells);
        results.push(ScenarioResult {
            bucket: s.bucket,
            map: s.map.clone(),
            start: [s.start.0, s.start.1],
            goal: [s.goal.0, s.goal.1],
            optimal: s.optimal,
            length,
            found: length.is_some(),
            optimal_match: length.is_some_and(|l| (l - s.optimal).abs() <= s.tolerance()),
            expanded: stats.expanded,
            opened: stats.opened,
            fallback: stats.fallback,
            time_us,
        });
        progress(k + 1, scenarios.len());
    }
    Ok(results)
}

/// Runs `fusion-nav bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if args.compare {
        return run_compare(&args);
    }
    let scen = args.scen.clone().context("--scen is required")?;
    let scenarios = map::load_scen(&scen)?;
    let maps_dir = match &args.maps_dir {
        Some(dir) => dir.clone(),
        None => scen.parent().map(Path::to_path_buf).unwrap_or_default(),
    };
    let heuristic = args.heuristic;
    let options = ImprovedOptions {
        direction_pruning: !args.no_pruning,
        dynamic_weight: !args.no_dynamic_weight,
        ..ImprovedOptions::default()
    };
    let classic = args.planner == PlannerKind::Classic;
    let show_progress = !args.json && std::io::stderr().is_terminal();
    let step = (scenarios.len() / 100).max(1);
    let results = run_scenarios(
        &scenarios,
        &maps_dir,
        |s, grid| {
            let start = grid.file_cell_to_cell(s.start.0, s.start.1);
            let goal = grid.file_cell_to_cell(s.goal.0, s.goal.1);
            if classic {
                SearchQuery::classic(start, goal, heuristic)
            } else {
                SearchQuery::improved(start, goal, heuristic, options)
            }
        },
        |done, total| {
            if show_progress && (done % step == 0 || done == total) {
                eprint!("\r{done}/{total} scenarios");
                if done == total {
                    eprintln!();
                }
            }
        },
    )?;

    let mut totals = Totals::default();
    let mut buckets: BTreeMap<u32, Totals> = BTreeMap::new();
    for r in &results {
        totals.add(r);
        buckets.entry(r.bucket).or_default().add(r);
    }
    let planner = if classic { "classic" } else { "improved" };
    if args.json {
        let pruning = !classic && options.direction_pruning;
        let weight = !classic && options.dynamic_weight;
        print_json(&scen, planner, heuristic, [pruning, weight], &results, &buckets, &totals)?;
    } else {
        print_tables(&scen, planner, heuristic, &results, &buckets, &totals);
    }
    let not_found = totals.scenarios - totals.found;
    if not_found > 0 {
        anyhow::bail!("{not_found} of {} scenarios found no path", totals.scenarios);
    }
    if classic && totals.mismatches > 0 {
        anyhow::bail!(
            "{} of {} classic lengths differ from the optimum",
            totals.mismatches,
            totals.scenarios
        );
    }
    Ok(())
}

/// Prints the `--json` report: every scenario and the summary. `switches` are whether
/// direction pruning and the dynamic weight were on.
fn print_json(
    scen: &Path,
    planner: &'static str,
    heuristic: Heuristic,
    switches: [bool; 2],
    results: &[ScenarioResult],
    buckets: &BTreeMap<u32, Totals>,
    totals: &Totals,
) -> anyhow::Result<()> {
    let n = totals.scenarios.max(1) as f64;
    let report = Report {
        scenarios: results,
        summary: Summary {
            scen: scen.display().to_string(),
            planner,
            heuristic: heuristic.name(),
            direction_pruning: switches[0],
            dynamic_weight: switches[1],
            totals,
            mean_expanded: totals.expanded as f64 / n,
            mean_opened: totals.opened as f64 / n,
            mean_time_us: totals.time_us / n,
            length_ratio: totals.length_ratio(),
            buckets: buckets.iter().map(|(&bucket, t)| BucketSummary { bucket, totals: t.clone() }).collect(),
        },
    };
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string(&report)?)?;
    Ok(())
}

/// `bench --compare`: the table of [`compare::run`].
fn run_compare(args: &BenchArgs) -> anyhow::Result<()> {
    let options = compare::CompareOptions {
        maps: args.maps.clone(),
        scen: args.scen.clone(),
        sample: args.sample,
        ros_queries: args.ros_queries,
        reps: args.reps,
        radius_m: args.radius,
        heuristic: args.heuristic,
    };
    anyhow::ensure!(args.radius.is_finite() && args.radius >= 0.0, "--radius must be a finite number >= 0");
    let show_progress = !args.json && std::io::stderr().is_terminal();
    let summaries = compare::run(&options, |k, n, name| {
        if show_progress {
            eprint!("\r\x1b[K[{}/{n}] {name}", k + 1);
        }
    })?;
    if show_progress {
        eprintln!("\r\x1b[K{} maps compared", summaries.len());
    }
    anyhow::ensure!(!summaries.is_empty(), "no maps found under {}", args.maps.display());
    if args.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "maps": summaries }))?);
    } else {
        compare::print(&summaries, &options);
    }
    Ok(())
}

fn print_tables(
    scen: &Path,
    planner: &str,
    heuristic: Heuristic,
    results: &[ScenarioResult],
    buckets: &BTreeMap<u32, Totals>,
    totals: &Totals,
) {
    println!(
        "{}: {} scenarios, {planner} A*, {} heuristic",
        scen.display(),
        totals.scenarios,
        heuristic.name()
    );
    println!(
        "{:>6} {:>5} {:>5} {:>8} {:>11} {:>11} {:>11} {:>9}",
        "bucket", "n", "found", "mismatch", "expanded", "opened", "time_us", "len/opt"
    );
    let row = |label: String, t: &Totals| {
        let n = t.scenarios.max(1) as f64;
        println!(
            "{label:>6} {:>5} {:>5} {:>8} {:>11.1} {:>11.1} {:>11.1} {:>9.5}",
            t.scenarios,
            t.found,
            t.mismatches,
            t.expanded as f64 / n,
            t.opened as f64 / n,
            t.time_us / n,
            t.length_ratio()
        );
    };
    for (bucket, t) in buckets {
        row(bucket.to_string(), t);
    }
    row("total".into(), totals);
    println!("(expanded, opened and time_us are means per query; len/opt = sum of lengths / sum of optima)");
    if planner == "classic" {
        for r in results.iter().filter(|r| !r.optimal_match) {
            println!(
                "MISMATCH {} {:?} -> {:?}: length {} vs optimal {}",
                r.map,
                r.start,
                r.goal,
                r.length.map_or("none".to_string(), |l| format!("{l:.8}")),
                r.optimal
            );
        }
    } else if totals.fallbacks > 0 {
        println!("{} queries fell back to the full neighbourhood", totals.fallbacks);
    }
}

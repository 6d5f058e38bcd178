//! `fusion-nav bench --compare`: the whole pipeline (search, simplification, smoothing)
//! of classic and improved A* on the same queries, map by map.
//!
//! The suite is every `.scen` file under `<maps>/benchmarks/movingai` (an even sample
//! of its queries) and every ROS map (`<maps>/*.yaml`, `<maps>/ros/*/map.yaml`, with
//! seeded random queries that classic can solve), all planned with one robot radius.
//! Each query runs classic and improved alternately, `reps` times each, and keeps each
//! one's least thread CPU time, so that other processes on a shared machine count less.

use std::path::{Path, PathBuf};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::geom::{Point2, Real};
use crate::map::{self, OccupancyGrid};
use crate::plan::{Heuristic, Plan, PlanRequest, PlannerKind, PlanningMap, plan};

/// Which maps and how many queries.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// The bundled maps folder.
    pub maps: PathBuf,
    /// One scenario file instead of the suite.
    pub scen: Option<PathBuf>,
    /// Queries sampled from each scenario file.
    pub sample: usize,
    /// Random queries on each ROS map.
    pub ros_queries: usize,
    /// Runs of each planner per query; the least CPU time counts.
    pub reps: usize,
    /// Robot radius, metres.
    pub radius_m: Real,
    /// h(n) of both planners.
    pub heuristic: Heuristic,
}

/// One planner's run of one query: least times over the reps.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Run {
    /// `plan()` from request to smoothed path: thread CPU time, microseconds.
    pub pipeline_us: f64,
    /// The search alone (`search.time_ms`, wall clock), microseconds.
    pub search_us: f64,
    /// Nodes expanded.
    pub expanded: usize,
    /// Whether the pruned search fell back.
    pub fallback: bool,
    /// Length of the raw cell path, metres.
    pub raw_m: f64,
    /// Length of the smoothed path, metres.
    pub smoothed_m: f64,
}

/// One map's totals.
#[derive(Clone, Debug, Serialize)]
pub struct MapSummary {
    /// File name.
    pub map: String,
    /// Queries both planners solved.
    pub queries: usize,
    /// Improved / classic, summed expanded nodes.
    pub expanded_ratio: f64,
    /// Improved / classic, summed search times.
    pub search_ratio: f64,
    /// Improved / classic, summed pipeline times.
    pub pipeline_ratio: f64,
    /// The median over queries of improved / classic pipeline time.
    pub median_query_ratio: f64,
    /// Search time per expanded node, nanoseconds.
    pub classic_ns_per_node: f64,
    /// The same for improved.
    pub improved_ns_per_node: f64,
    /// Improved's smoothed length over classic's raw length, summed.
    pub length_ratio: f64,
    /// Queries whose improved search fell back.
    pub fallbacks: usize,
    /// Mean classic pipeline time per query, microseconds.
    pub classic_us: f64,
    /// Mean classic search time per query, microseconds.
    pub classic_search_us: f64,
    /// Mean improved pipeline time per query, microseconds.
    pub improved_us: f64,
    /// Mean improved search time per query, microseconds.
    pub improved_search_us: f64,
}

/// Runs the comparison; `progress` is called with each map's name before it runs.
pub fn run(
    options: &CompareOptions,
    mut progress: impl FnMut(usize, usize, &str),
) -> anyhow::Result<Vec<MapSummary>> {
    let cases = cases(options)?;
    let mut summaries = Vec::with_capacity(cases.len());
    for (k, (name, planning, queries)) in cases.iter().enumerate() {
        progress(k, cases.len(), name);
        let runs: Vec<(Run, Run)> =
            queries.iter().filter_map(|&(s, g)| compare_query(planning, options, s, g)).collect();
        summaries.push(summarise(name, &runs));
    }
    Ok(summaries)
}

/// (name, map, queries) of every map of the suite.
type Case = (String, PlanningMap, Vec<(Point2, Point2)>);

fn cases(options: &CompareOptions) -> anyhow::Result<Vec<Case>> {
    if let Some(scen) = &options.scen {
        return Ok(vec![scen_case(scen, options.sample)?]);
    }
    let scens = list(&options.maps.join("benchmarks/movingai"), "scen")?;
    let mut cases = scens.iter().map(|f| scen_case(f, options.sample)).collect::<anyhow::Result<Vec<_>>>()?;
    let mut ros = list(&options.maps, "yaml")?;
    for dir in entries(&options.maps.join("ros"), Path::is_dir)? {
        ros.extend(list(&dir, "yaml")?);
    }
    ros.sort();
    for yaml in ros {
        let grid = map::load(&yaml).with_context(|| format!("loading {}", yaml.display()))?;
        let planning = PlanningMap::new(grid);
        let queries = random_queries(&planning, options);
        cases.push((
            yaml.strip_prefix(&options.maps).unwrap_or(&yaml).display().to_string(),
            planning,
            queries,
        ));
    }
    Ok(cases)
}

/// The entries of `dir` that `keep` accepts, sorted (none when `dir` is missing).
fn entries(dir: &Path, keep: impl Fn(&Path) -> bool) -> anyhow::Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let read = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    let mut found: Vec<PathBuf> = read.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| keep(p)).collect();
    found.sort();
    Ok(found)
}

fn list(dir: &Path, ext: &str) -> anyhow::Result<Vec<PathBuf>> {
    entries(dir, |p| p.is_file() && p.extension().is_some_and(|e| e == ext))
}

/// A MovingAI scenario file: its map at 1 m per cell and `sample` queries spread
/// evenly over the file (so every length bucket is in).
fn scen_case(scen: &Path, sample: usize) -> anyhow::Result<Case> {
    let scenarios = map::load_scen(scen)?;
    let first = scenarios.first().with_context(|| format!("{} has no scenarios", scen.display()))?;
    let map_path = scen.parent().unwrap_or(Path::new(".")).join(first.map_file_name());
    let grid =
        map::load_movingai(&map_path, 1.0).with_context(|| format!("loading {}", map_path.display()))?;
    let every = (scenarios.len() / sample.max(1)).max(1);
    let queries = scenarios
        .iter()
        .step_by(every)
        .take(sample)
        .map(|s| {
            let at = |(x, y): (i32, i32)| grid.cell_center(grid.file_cell_to_cell(x, y));
            (at(s.start), at(s.goal))
        })
        .collect();
    let name = scen.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok((name, PlanningMap::new(grid), queries))
}

/// Seeded random pairs of cells the radius fits on, at least a quarter of the diagonal
/// of the free space's bounding box apart, that classic can join.
fn random_queries(planning: &PlanningMap, options: &CompareOptions) -> Vec<(Point2, Point2)> {
    let grid: &OccupancyGrid = planning.grid();
    let clearance = planning.clearance(false);
    let free: Vec<Point2> = (0..grid.len())
        .map(|i| grid.cell_of(i))
        .filter(|&c| clearance.is_traversable(c, options.radius_m))
        .map(|c| grid.cell_center(c))
        .collect();
    let (lo, hi) = free
        .iter()
        .fold((Point2::new(Real::MAX, Real::MAX), Point2::new(Real::MIN, Real::MIN)), |(lo, hi), p| {
            (Point2::new(lo.x.min(p.x), lo.y.min(p.y)), Point2::new(hi.x.max(p.x), hi.y.max(p.y)))
        });
    let diagonal = (hi - lo).norm();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut queries = Vec::new();
    for _ in 0..options.ros_queries * 50 {
        if queries.len() == options.ros_queries || free.len() < 2 {
            break;
        }
        let (s, g) = (free[rng.random_range(0..free.len())], free[rng.random_range(0..free.len())]);
        if (g - s).norm() < diagonal / 4.0 {
            continue;
        }
        if plan(planning, &request(options, PlannerKind::Classic, s, g)).is_ok() {
            queries.push((s, g));
        }
    }
    queries
}

fn request(options: &CompareOptions, planner: PlannerKind, start: Point2, goal: Point2) -> PlanRequest {
    let mut request = PlanRequest::new(start, goal);
    request.planner = planner;
    request.heuristic = options.heuristic;
    request.robot_radius_m = options.radius_m;
    request
}

/// Both planners on one query, alternating; `None` when either finds no path.
fn compare_query(
    planning: &PlanningMap,
    options: &CompareOptions,
    start: Point2,
    goal: Point2,
) -> Option<(Run, Run)> {
    let mut best = [Run { pipeline_us: f64::INFINITY, search_us: f64::INFINITY, ..Run::default() }; 2];
    for _ in 0..options.reps.max(1) {
        for (k, planner) in [PlannerKind::Classic, PlannerKind::Improved].into_iter().enumerate() {
            let request = request(options, planner, start, goal);
            let started = thread_cpu_us();
            let found: Plan = plan(planning, &request).ok()?;
            let pipeline_us = thread_cpu_us() - started;
            let run = &mut best[k];
            run.pipeline_us = run.pipeline_us.min(pipeline_us);
            run.search_us = run.search_us.min(found.search.time_ms * 1e3);
            run.expanded = found.search.expanded;
            run.fallback = found.search.fallback;
            run.raw_m = found.raw.length_m;
            run.smoothed_m = found.smoothed.length_m;
        }
    }
    Some((best[0], best[1]))
}

fn summarise(name: &str, runs: &[(Run, Run)]) -> MapSummary {
    let sum = |f: &dyn Fn(&(Run, Run)) -> f64| runs.iter().map(f).sum::<f64>();
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let mut per_query: Vec<f64> = runs.iter().map(|(c, i)| ratio(i.pipeline_us, c.pipeline_us)).collect();
    per_query.sort_by(f64::total_cmp);
    let (c_expanded, i_expanded) = (sum(&|r| r.0.expanded as f64), sum(&|r| r.1.expanded as f64));
    let (c_search, i_search) = (sum(&|r| r.0.search_us), sum(&|r| r.1.search_us));
    MapSummary {
        map: name.to_string(),
        queries: runs.len(),
        expanded_ratio: ratio(i_expanded, c_expanded),
        search_ratio: ratio(i_search, c_search),
        pipeline_ratio: ratio(sum(&|r| r.1.pipeline_us), sum(&|r| r.0.pipeline_us)),
        median_query_ratio: median(&per_query),
        classic_ns_per_node: ratio(c_search * 1e3, c_expanded),
        improved_ns_per_node: ratio(i_search * 1e3, i_expanded),
        length_ratio: ratio(sum(&|r| r.1.smoothed_m), sum(&|r| r.0.raw_m)),
        fallbacks: runs.iter().filter(|r| r.1.fallback).count(),
        classic_us: ratio(sum(&|r| r.0.pipeline_us), runs.len() as f64),
        classic_search_us: ratio(c_search, runs.len() as f64),
        improved_us: ratio(sum(&|r| r.1.pipeline_us), runs.len() as f64),
        improved_search_us: ratio(i_search, runs.len() as f64),
    }
}

/// The median of sorted values (NaN when empty).
pub fn median(sorted: &[f64]) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => sorted[n / 2],
        n => (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0,
    }
}

/// CPU time this thread has run, microseconds (`CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu_us() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call, and the
    // clock id is a constant the kernel knows.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e6 + ts.tv_nsec as f64 * 1e-3
}

/// Prints the table and the verdict lines.
pub fn print(summaries: &[MapSummary], options: &CompareOptions) {
    println!(
        "improved / classic, whole pipeline (search, simplification, smoothing), radius {} m, {} heuristic, least CPU time of {} runs",
        options.radius_m,
        options.heuristic.name(),
        options.reps.max(1)
    );
    println!(
        "{:<40} {:>7} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>7} {:>9}",
        "map",
        "queries",
        "expanded",
        "search",
        "pipeline",
        "median",
        "ns/node",
        "ns/node",
        "length",
        "fallbacks"
    );
    println!(
        "{:<40} {:>7} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>7} {:>9}",
        "", "", "", "", "", "query", "classic", "improved", "", ""
    );
    for s in summaries {
        println!(
            "{:<40} {:>7} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>9.1} {:>9.1} {:>7.3} {:>9}",
            s.map,
            s.queries,
            s.expanded_ratio,
            s.search_ratio,
            s.pipeline_ratio,
            s.median_query_ratio,
            s.classic_ns_per_node,
            s.improved_ns_per_node,
            s.length_ratio,
            s.fallbacks
        );
    }
    let mut pipeline: Vec<f64> =
        summaries.iter().map(|s| s.pipeline_ratio).filter(|r| r.is_finite()).collect();
    pipeline.sort_by(f64::total_cmp);
    let mut node_cost: Vec<f64> = summaries
        .iter()
        .map(|s| s.improved_ns_per_node / s.classic_ns_per_node)
        .filter(|r| r.is_finite())
        .collect();
    node_cost.sort_by(f64::total_cmp);
    println!(
        "median over maps: pipeline {:.3}, cost per expanded node improved / classic {:.2} (max {:.2})",
        median(&pipeline),
        median(&node_cost),
        node_cost.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "(length: improved's smoothed length over classic's raw length; pipeline: ratio of summed times)"
    );
}

//! `fusion-nav paper`: reproduces Table 2 of Zong & Lin (2025) on the two bundled
//! paper-like maps (`maps/fig7-a.json`, `maps/fig7-d.json`), classic against improved A*,
//! with the improved/classic ratios next to the paper's own, and an SVG of every run.
//!
//! The paper's rows compare the traditional algorithm's path (no post-processing) with
//! the improved pipeline's final path, so the headline row takes classic's raw path and
//! improved's smoothed path; a second set of ratios compares both smoothed paths, which
//! isolates what the search changes.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use serde::Serialize;

use super::plan::render_plan_svg;
use crate::geom::{Point2, Real};
use crate::plan::{PathReport, Plan, PlanRequest, PlannerKind, PlanningMap, SmoothOptions};

/// Arguments of `fusion-nav paper`.
#[derive(Debug, clap::Args)]
pub struct PaperArgs {
    /// Where the SVGs go.
    #[arg(long, default_value = "paper-out")]
    pub out: PathBuf,
    /// Where the bundled maps are.
    #[arg(long, default_value = "maps")]
    pub maps_dir: PathBuf,
    /// Runs per planner and map; times are their median.
    #[arg(long, default_value_t = 21)]
    pub runs: usize,
    /// Largest curvature of the smoothed paths, 1/m (0.5: a 2 m turning radius on the 1 m grids).
    #[arg(long, default_value_t = 0.5)]
    pub max_curvature: Real,
    /// Robot radius, metres.
    #[arg(long, default_value_t = 0.0)]
    pub robot_radius: Real,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// The maps of Table 2 and the paper's rows for them: (file stem, figure pair, traditional
/// row, improved row), each row (time s, turning deg, turning points, expanded nodes, length m).
const TABLE2: [(&str, &str, [Real; 5], [Real; 5]); 2] = [
    ("fig7-a", "Figure A -> B", [0.179, 585.0, 13.0, 282.0, 47.355], [0.104, 123.2, 6.0, 140.0, 41.399]),
    ("fig7-d", "Figure D -> E", [0.366, 790.3, 14.0, 546.0, 76.965], [0.218, 190.4, 8.0, 270.0, 69.286]),
];

/// Metrics of one path.
#[derive(Clone, Debug, Serialize)]
pub struct PathRow {
    /// Length, metres.
    pub length_m: Real,
    /// Sum of absolute heading changes, degrees.
    pub turning_angle_deg: Real,
    /// Turning points.
    pub turning_points: usize,
}

impl From<&PathReport> for PathRow {
    fn from(p: &PathReport) -> Self {
        Self {
            length_m: p.length_m,
            turning_angle_deg: p.turning_angle_deg,
            turning_points: p.turning_points,
        }
    }
}

/// One planner's row of Table 2.
#[derive(Clone, Debug, Serialize)]
pub struct PlannerRow {
    /// Median wall time of the whole plan (search and post-processing), milliseconds.
    pub time_ms: Real,
    /// Median search time, milliseconds.
    pub search_time_ms: Real,
    /// Nodes expanded (Table 2's "planning nodes").
    pub expanded: usize,
    /// Cells opened (Figure 7's "search cost").
    pub opened: usize,
    /// Whether the improved search fell back to the full neighbourhood.
    pub fallback: bool,
    /// Turning angle of the path the paper reports for this planner, degrees.
    pub turning_angle_deg: Real,
    /// Turning points of that path.
    pub turning_points: usize,
    /// Length of that path, metres.
    pub length_m: Real,
    /// Which path those three figures are of: `raw` for classic, `smoothed` for improved.
    pub reported_path: &'static str,
    /// The search's path.
    pub raw: PathRow,
    /// After collinear and redundant-turn removal.
    pub simplified: PathRow,
    /// After Bezier smoothing.
    pub smoothed: PathRow,
    /// The SVG drawn of this run.
    pub svg: String,
}

/// Improved / classic ratios.
#[derive(Clone, Debug, Serialize)]
pub struct Ratios {
    /// Planning time.
    pub time: Real,
    /// Turning angle.
    pub turning_angle: Real,
    /// Turning points.
    pub turning_points: Real,
    /// Expanded nodes.
    pub expanded: Real,
    /// Opened cells (`null` for the paper, which gives no numbers, only "-75 %").
    pub opened: Option<Real>,
    /// Path length.
    pub length: Real,
}

/// One map's part of the report.
#[derive(Clone, Debug, Serialize)]
pub struct MapRow {
    /// Map name (file stem).
    pub map: String,
    /// The paper's figures this map stands in for.
    pub paper_figures: String,
    /// Start, world metres.
    pub start: [Real; 2],
    /// Goal, world metres.
    pub goal: [Real; 2],
    /// Classic A*.
    pub classic: PlannerRow,
    /// Improved A*.
    pub improved: PlannerRow,
    /// Improved / classic as the paper compares them (classic raw path, improved smoothed path).
    pub ratio: Ratios,
    /// Improved / classic with both paths smoothed (the search's own effect on the path).
    pub ratio_smoothed: Ratios,
    /// The paper's own ratios from its Table 2 rows.
    pub paper_ratio: Ratios,
}

/// The whole report (`--json`).
#[derive(Clone, Debug, Serialize)]
pub struct PaperReport {
    /// One entry per map.
    pub maps: Vec<MapRow>,
}

/// Median of a non-empty slice.
fn median(values: &mut [Real]) -> Real {
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n == 0 {
        return Real::NAN;
    }
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

/// Plans `runs` times and returns the last plan with the median times.
fn timed_plan(map: &PlanningMap, request: &PlanRequest, runs: usize) -> anyhow::Result<(Plan, Real, Real)> {
    let mut wall = Vec::with_capacity(runs);
    let mut search = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        let plan = crate::plan::plan(map, request)?;
        wall.push(t0.elapsed().as_secs_f64() * 1e3);
        search.push(plan.search.time_ms);
        last = Some(plan);
    }
    let plan = last.expect("at least one run");
    Ok((plan, median(&mut wall), median(&mut search)))
}

fn ratio(a: Real, b: Real) -> Real {
    if b.abs() > 0.0 { a / b } else { Real::NAN }
}

/// Runs `fusion-nav paper`.
pub fn run(args: PaperArgs) -> anyhow::Result<()> {
    let report = build_report(&args)?;
    let mut stdout = std::io::stdout().lock();
    if args.json {
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        write!(stdout, "{}", human_report(&report))?;
    }
    Ok(())
}

/// Plans every map with both planners and draws the SVGs.
pub fn build_report(args: &PaperArgs) -> anyhow::Result<PaperReport> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut maps = Vec::new();
    for (stem, figures, paper_classic, paper_improved) in TABLE2 {
        let path = args.maps_dir.join(format!("{stem}.json"));
        let spec = crate::map::load_grid_spec(&path)?;
        let (Some(start), Some(goal)) = (spec.start, spec.goal) else {
            anyhow::bail!("{} has no start and goal", path.display());
        };
        let grid = crate::map::load(&path)?;
        let map = PlanningMap::new(grid);
        let mut rows = Vec::new();
        for planner in [PlannerKind::Classic, PlannerKind::Improved] {
            let mut request =
                PlanRequest::new(Point2::new(start[0], start[1]), Point2::new(goal[0], goal[1]));
            request.planner = planner;
            request.robot_radius_m = args.robot_radius;
            request.smooth = SmoothOptions { max_curvature: args.max_curvature, ..SmoothOptions::default() };
            request.record_opened = true;
            let (plan, time_ms, search_time_ms) = timed_plan(&map, &request, args.runs)
                .with_context(|| format!("{} on {stem}", planner.name()))?;
            let svg_path = args.out.join(format!("{stem}-{}.svg", planner.name()));
            let title =
                format!("{} A* on {stem} (like the paper's {})", planner.name(), figure_of(figures, planner));
            std::fs::write(&svg_path, render_plan_svg(map.grid(), &request, &plan, &title))
                .with_context(|| format!("cannot write {}", svg_path.display()))?;
            let reported = if planner == PlannerKind::Classic { &plan.raw } else { &plan.smoothed };
            rows.push(PlannerRow {
                time_ms,
                search_time_ms,
                expanded: plan.search.expanded,
                opened: plan.search.opened,
                fallback: plan.search.fallback,
                turning_angle_deg: reported.turning_angle_deg,
                turning_points: reported.turning_points,
                length_m: reported.length_m,
                reported_path: if planner == PlannerKind::Classic { "raw" } else { "smoothed" },
                raw: PathRow::from(&plan.raw),
                simplified: PathRow::from(&plan.simplified),
                smoothed: PathRow::from(&plan.smoothed),
                svg: svg_path.display().to_string(),
            });
        }
        let improved = rows.pop().expect("two rows");
        let classic = rows.pop().expect("two rows");
        let ratio_of = |c: &PlannerRow, i: &PlannerRow, cp: &PathRow, ip: &PathRow| Ratios {
            time: ratio(i.time_ms, c.time_ms),
            turning_angle: ratio(ip.turning_angle_deg, cp.turning_angle_deg),
            turning_points: ratio(ip.turning_points as Real, cp.turning_points as Real),
            expanded: ratio(i.expanded as Real, c.expanded as Real),
            opened: Some(ratio(i.opened as Real, c.opened as Real)),
            length: ratio(ip.length_m, cp.length_m),
        };
        let headline = ratio_of(&classic, &improved, &classic.raw, &improved.smoothed);
        let smoothed = ratio_of(&classic, &improved, &classic.smoothed, &improved.smoothed);
        let paper_ratio = Ratios {
            time: paper_improved[0] / paper_classic[0],
            turning_angle: paper_improved[1] / paper_classic[1],
            turning_points: paper_improved[2] / paper_classic[2],
            expanded: paper_improved[3] / paper_classic[3],
            opened: None,
            length: paper_improved[4] / paper_classic[4],
        };
        maps.push(MapRow {
            map: stem.to_string(),
            paper_figures: figures.to_string(),
            start,
            goal,
            classic,
            improved,
            ratio: headline,
            ratio_smoothed: smoothed,
            paper_ratio,
        });
    }
    Ok(PaperReport { maps })
}

/// "Figure A" for classic and "Figure B" for improved, from "Figure A -> B".
fn figure_of(figures: &str, planner: PlannerKind) -> String {
    let (a, b) = figures.split_once(" -> ").unwrap_or((figures, figures));
    match planner {
        PlannerKind::Classic => a.to_string(),
        PlannerKind::Improved => format!("Figure {b}"),
    }
}

/// The tables of the human-readable report.
pub fn human_report(report: &PaperReport) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    for m in &report.maps {
        let _ = writeln!(
            out,
            "{} ({}), start ({}, {}) goal ({}, {})",
            m.map, m.paper_figures, m.start[0], m.start[1], m.goal[0], m.goal[1]
        );
        let _ = writeln!(
            out,
            "  {:<9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9}",
            "", "time_ms", "turn_deg", "turn_pts", "expanded", "opened", "length_m", "raw_m", "smooth_m"
        );
        for (name, r) in [("classic", &m.classic), ("improved", &m.improved)] {
            let _ = writeln!(
                out,
                "  {:<9} {:>9.3} {:>9.1} {:>9} {:>8} {:>8} {:>9.3} {:>9.3} {:>9.3}",
                name,
                r.time_ms,
                r.turning_angle_deg,
                r.turning_points,
                r.expanded,
                r.opened,
                r.length_m,
                r.raw.length_m,
                r.smoothed.length_m
            );
        }
        for (name, r) in [("ratio", &m.ratio), ("smoothed", &m.ratio_smoothed), ("paper", &m.paper_ratio)] {
            let opened = r.opened.map_or_else(|| "-".to_string(), |o| format!("{o:.3}"));
            let _ = writeln!(
                out,
                "  {:<9} {:>9.3} {:>9.3} {:>9.3} {:>8.3} {:>8} {:>9.3}",
                name, r.time, r.turning_angle, r.turning_points, r.expanded, opened, r.length
            );
        }
        let _ = writeln!(out, "  svg: {}, {}", m.classic.svg, m.improved.svg);
    }
    let _ = writeln!(
        out,
        "turn and length columns: classic's raw path against improved's smoothed path, as Table 2 compares them;\n\
         'smoothed' row: both paths smoothed. time: median of the runs, whole plan (search + post-processing)."
    );
    out
}

/// Whether `path` looks like the bundled maps folder (for friendlier errors).
pub fn has_paper_maps(dir: &Path) -> bool {
    TABLE2.iter().all(|(stem, ..)| dir.join(format!("{stem}.json")).is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even() {
        assert!((median(&mut [3.0, 1.0, 2.0]) - 2.0).abs() < 1e-12);
        assert!((median(&mut [4.0, 1.0, 2.0, 3.0]) - 2.5).abs() < 1e-12);
    }

    #[test]
    fn paper_report_on_the_bundled_maps() {
        let out = std::env::temp_dir().join(format!("fusion-nav-paper-test-{}", std::process::id()));
        let args = PaperArgs {
            out: out.clone(),
            maps_dir: PathBuf::from("maps"),
            runs: 1,
            max_curvature: 0.5,
            robot_radius: 0.0,
            json: true,
        };
        assert!(has_paper_maps(&args.maps_dir));
        let report = build_report(&args).expect("the bundled maps plan");
        assert_eq!(report.maps.len(), 2);
        for m in &report.maps {
            assert!(m.improved.expanded > 0 && m.classic.expanded > 0);
            assert!(m.improved.smoothed.length_m <= m.improved.raw.length_m + 1e-9);
            let svg = std::fs::read_to_string(&m.classic.svg).expect("svg written");
            // The figures carry metre axes and a scale bar.
            assert!(svg.contains("<svg") && svg.contains(">x (m)<") && svg.contains(">y (m)<"));
            assert!(svg.contains(" m</text>"), "a scale bar label");
            let value = serde_json::to_value(m).expect("serialises");
            for key in ["map", "classic", "improved", "ratio"] {
                assert!(value.get(key).is_some(), "{key}");
            }
        }
        let _ = std::fs::remove_dir_all(out);
    }
}

//! `fusion-nav plan`: one global plan on a map file, printed as a table or as the
//! [`PlanResponse`] JSON object, optionally drawn as SVG.

use std::path::PathBuf;
use std::str::FromStr;

use std::io::Write as _;

use anyhow::Context as _;

use crate::geom::{Point2, Real};
use crate::map::OccupancyGrid;
use crate::plan::{Heuristic, Plan, PlanRequest, PlannerKind, PlanningMap, SmoothOptions};
use crate::svg::{LegendEntry, LegendSymbol, MAP_AXES_MARGINS, MapStyle, Margins, Stroke, SvgCanvas};
use crate::wire::PlanResponse;

/// A coordinate pair `X,Y` as given on the command line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coordinates {
    /// First value (x, or the cell column with `--cells`).
    pub x: Real,
    /// Second value (y, or the cell row with `--cells`).
    pub y: Real,
}

impl FromStr for Coordinates {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (x, y) = s.split_once(',').ok_or_else(|| format!("expected X,Y, got `{s}`"))?;
        let parse = |v: &str| {
            v.trim()
                .parse::<Real>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{v}` is not a number"))
        };
        Ok(Self { x: parse(x)?, y: parse(y)? })
    }
}

/// Arguments of `fusion-nav plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Map file: MovingAI `.map`, ROS map_server `.yaml`, or JSON grid `.json`.
    #[arg(long)]
    pub map: PathBuf,
    /// Start `X,Y` in world metres (cell column,row with `--cells`). Negative values work
    /// as `--start=-1.9,-0.5` or `--start -1.9,-0.5`.
    #[arg(long, allow_hyphen_values = true)]
    pub start: Coordinates,
    /// Goal `X,Y` in world metres (cell column,row with `--cells`).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Coordinates,
    /// Which planner.
    #[arg(long, value_enum, default_value = "improved")]
    pub planner: PlannerKind,
    /// Which heuristic h(n).
    #[arg(long, value_enum, default_value = "chebyshev")]
    pub heuristic: Heuristic,
    /// Robot radius, metres: cells with less clearance are not traversable.
    #[arg(long, default_value_t = 0.0)]
    pub robot_radius: Real,
    /// Largest curvature the robot can follow, 1/m (the smoothing's kappa_max).
    #[arg(long, default_value_t = SmoothOptions::default().max_curvature)]
    pub max_curvature: Real,
    /// Spacing of the sampled smoothed path, metres.
    #[arg(long, default_value_t = SmoothOptions::default().sample_spacing_m)]
    pub sample_spacing: Real,
    /// Treat unknown cells as traversable.
    #[arg(long)]
    pub unknown_free: bool,
    /// Heading to arrive with at the goal, radians counter-clockwise from +x: the last of
    /// the smoothed path's headings (default: the path's tangent).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    pub goal_theta: Option<Real>,
    /// Fail (exit 1, naming the corner) when a corner cannot be rounded within
    /// `--max-curvature`, instead of only reporting it.
    #[arg(long)]
    pub strict_curvature: bool,
    /// Improved planner without direction pruning (Table 1).
    #[arg(long)]
    pub no_pruning: bool,
    /// Improved planner without the dynamic weighted heuristic (equations 4-6).
    #[arg(long)]
    pub no_dynamic_weight: bool,
    /// Read `--start`/`--goal` as cell column,row in the file's own convention (MovingAI
    /// and JSON count rows from the top line, ROS from the bottom); cell centres are used.
    #[arg(long)]
    pub cells: bool,
    /// Print the plan as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Draw the map, the searched cells and the paths into this SVG file.
    #[arg(long, value_name = "OUT.svg")]
    pub svg: Option<PathBuf>,
}

impl PlanArgs {
    /// The request these arguments describe, on `grid`.
    pub fn request(&self, grid: &OccupancyGrid) -> PlanRequest {
        let point = |c: Coordinates| {
            if self.cells {
                grid.cell_center(grid.file_cell_to_cell(c.x.round() as i32, c.y.round() as i32))
            } else {
                Point2::new(c.x, c.y)
            }
        };
        let mut request = PlanRequest::new(point(self.start), point(self.goal));
        request.planner = self.planner;
        request.heuristic = self.heuristic;
        request.robot_radius_m = self.robot_radius;
        request.unknown_is_free = self.unknown_free;
        request.goal_theta = self.goal_theta;
        request.strict_curvature = self.strict_curvature;
        request.improved.direction_pruning = !self.no_pruning;
        request.improved.dynamic_weight = !self.no_dynamic_weight;
        request.smooth =
            SmoothOptions { max_curvature: self.max_curvature, sample_spacing_m: self.sample_spacing };
        // The drawing shades the searched cells.
        request.record_opened = self.svg.is_some();
        request
    }
}

/// Runs `fusion-nav plan`.
pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    let grid = crate::map::load(&args.map)?;
    let request = args.request(&grid);
    let map = PlanningMap::new(grid);
    let plan = crate::plan::plan(&map, &request)?;
    if let Some(path) = &args.svg {
        let title = format!("{} A* on {}", plan.planner.name(), file_label(&args.map));
        std::fs::write(path, render_plan_svg(map.grid(), &request, &plan, &title))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let mut stdout = std::io::stdout().lock();
    if args.json {
        writeln!(stdout, "{}", serde_json::to_string(&PlanResponse::from(&plan))?)?;
    } else {
        write!(stdout, "{}", human_report(&request, &plan))?;
    }
    Ok(())
}

/// The file name of a path, for titles.
pub(crate) fn file_label(path: &std::path::Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// The human-readable summary: search statistics and a table of the three paths.
pub fn human_report(request: &PlanRequest, plan: &Plan) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "planner {} (fallback: {}), robot radius {:.3} m, from ({:.3}, {:.3}) to ({:.3}, {:.3})",
        plan.planner.name(),
        if plan.search.fallback { "yes" } else { "no" },
        request.robot_radius_m,
        request.start.x,
        request.start.y,
        request.goal.x,
        request.goal.y
    );
    let _ = writeln!(
        out,
        "search: {} expanded, {} opened, {:.3} ms",
        plan.search.expanded, plan.search.opened, plan.search.time_ms
    );
    let _ = writeln!(
        out,
        "{:<11} {:>10} {:>12} {:>12} {:>7}",
        "path", "length_m", "turning_deg", "turning_pts", "points"
    );
    for (name, path) in [("raw", &plan.raw), ("simplified", &plan.simplified), ("smoothed", &plan.smoothed)] {
        let _ = writeln!(
            out,
            "{:<11} {:>10.3} {:>12.1} {:>12} {:>7}",
            name,
            path.length_m,
            path.turning_angle_deg,
            path.turning_points,
            path.points.len()
        );
    }
    let s = &plan.smoothing;
    let _ = writeln!(
        out,
        "smoothing: {} corners: {} smoothed, {} tightened, {} kept sharp; peak curvature {:.3} 1/m (limit {:.3}, {} over)",
        s.corners.len(),
        s.smoothed,
        s.tightened,
        s.kept_sharp,
        s.max_curvature_per_m,
        s.curvature_limit_per_m,
        s.over_limit
    );
    out
}

/// Colours of the plan drawings.
const OPENED: &str = "#9ecae1";
const RAW: &str = "#1f4e9c";
const SMOOTHED: &str = "#d62728";
const START: &str = "#2ca02c";
const GOAL: &str = "#ff7f0e";

/// Draws a plan: the map (free white, occupied black, unknown grey), the cells the search
/// opened shaded (the paper's Figure 7 "search cost"), the raw path dashed with its
/// vertices, the smoothed path, start and goal markers, a legend and a metrics caption.
/// Large unknown borders (common in ROS maps) are cropped away: the drawing shows the
/// known cells, the path and the searched cells, with a few cells of margin.
pub fn render_plan_svg(grid: &OccupancyGrid, request: &PlanRequest, plan: &Plan, title: &str) -> String {
    let (grid, opened) = crop_to_content(grid, plan, request);
    let grid = &grid;
    let (min, max) = grid.bounds();
    let longest = grid.width().max(grid.height()) as Real;
    // About 800 px on the longest side, at most 24 px per cell; never below 1 px per cell.
    let cell_px = (800.0 / longest).clamp(1.0, 24.0);
    let plot_width = (grid.width() as Real * cell_px).max(1.0);
    let mut canvas = SvgCanvas::new(min, max, plot_width, 12.0);
    let axes = MAP_AXES_MARGINS;
    canvas.set_margins(Margins {
        left: 12.0 + axes.left,
        right: 12.0,
        top: 34.0,
        bottom: 12.0 + axes.bottom,
    });
    canvas.grid(grid, &MapStyle::default());
    canvas.cells(grid, &opened, OPENED, 0.75);
    let raw_width = (cell_px * 0.18).clamp(1.0, 3.0);
    let smooth_width = (cell_px * 0.28).clamp(1.5, 4.0);
    canvas.polyline(
        &plan.raw.points,
        &Stroke::dashed(RAW, raw_width, &format!("{} {}", num1(raw_width * 3.0), num1(raw_width * 2.0))),
    );
    canvas.polyline(&plan.smoothed.points, &Stroke::solid(SMOOTHED, smooth_width));
    let dot = (cell_px * 0.12).clamp(0.0, 2.5);
    if dot >= 1.0 {
        canvas.dots(&plan.simplified.points, dot * 1.4, RAW);
    }
    let marker = (cell_px * 0.45).clamp(4.0, 9.0);
    let outline = Stroke::solid("#000000", 1.0);
    canvas.circle(request.start, marker, START, Some(&outline));
    canvas.circle(request.goal, marker, GOAL, Some(&outline));
    let width = canvas.plot_width_px();
    let left = canvas.margins().left;
    canvas.text(left, 22.0, title, 15.0, "start");
    canvas.map_axes();
    let y0 = canvas.margins().top + canvas.plot_height_px() + axes.bottom + 8.0;
    let entries = [
        LegendEntry {
            symbol: LegendSymbol::Swatch { fill: "#000000".into(), outline: "#000000".into() },
            label: "occupied".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Swatch { fill: "#9e9e9e".into(), outline: "#9e9e9e".into() },
            label: "unknown".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Swatch { fill: OPENED.into(), outline: "#6baed6".into() },
            label: format!("searched ({} opened)", plan.search.opened),
        },
        LegendEntry { symbol: LegendSymbol::Line(Stroke::dashed(RAW, 2.0, "6 4")), label: "raw path".into() },
        LegendEntry {
            symbol: LegendSymbol::Line(Stroke::solid(SMOOTHED, 3.0)),
            label: "smoothed path".into(),
        },
        LegendEntry { symbol: LegendSymbol::Dot { fill: START.into() }, label: "start".into() },
        LegendEntry { symbol: LegendSymbol::Dot { fill: GOAL.into() }, label: "goal".into() },
    ];
    let legend_width = width.max(300.0);
    let used = canvas.legend(left, y0, legend_width, &entries);
    let mut y = y0 + used + 16.0;
    let caption = caption_lines(plan);
    let chars_per_line = ((legend_width / 6.6) as usize).max(30);
    for line in caption.iter().flat_map(|l| wrap(l, chars_per_line)) {
        canvas.text(left, y, &line, 12.0, "start");
        y += 16.0;
    }
    let bottom = y - (canvas.margins().top + canvas.plot_height_px());
    let right = (legend_width - width).max(0.0) + 12.0;
    canvas.set_margins(Margins { left, right, top: canvas.margins().top, bottom });
    canvas.finish()
}

/// The part of `grid` holding known cells, the paths, the endpoints and the opened cells,
/// with 3 cells of margin, and the opened cells' indices in that part. The grid itself
/// when cropping would save little.
fn crop_to_content(grid: &OccupancyGrid, plan: &Plan, request: &PlanRequest) -> (OccupancyGrid, Vec<usize>) {
    let (w, h) = (grid.width() as i32, grid.height() as i32);
    let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
    let mut take = |c: crate::map::Cell| {
        x0 = x0.min(c.x);
        y0 = y0.min(c.y);
        x1 = x1.max(c.x);
        y1 = y1.max(c.y);
    };
    for (i, &state) in grid.cells().iter().enumerate() {
        if state != crate::map::CellState::Unknown {
            take(grid.cell_of(i));
        }
    }
    for &i in &plan.opened_cells {
        take(grid.cell_of(i));
    }
    for p in plan.raw.points.iter().chain(&plan.smoothed.points).chain([&request.start, &request.goal]) {
        take(grid.world_to_cell(*p));
    }
    let (x0, y0) = ((x0 - 3).max(0), (y0 - 3).max(0));
    let (x1, y1) = ((x1 + 3).min(w - 1), (y1 + 3).min(h - 1));
    let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
    if x1 < x0 || y1 < y0 || (cw as i64 * ch as i64) as f64 > 0.8 * (w as i64 * h as i64) as f64 {
        return (grid.clone(), plan.opened_cells.clone());
    }
    let mut cells = Vec::with_capacity((cw * ch) as usize);
    for y in y0..=y1 {
        let row = (y * w) as usize;
        cells.extend_from_slice(&grid.cells()[row + x0 as usize..=row + x1 as usize]);
    }
    let res = grid.resolution_m();
    let origin = grid.origin() + crate::geom::Vector2::new(x0 as Real * res, y0 as Real * res);
    let Ok(cropped) = OccupancyGrid::try_new(cw as usize, ch as usize, res, origin, cells) else {
        return (grid.clone(), plan.opened_cells.clone());
    };
    let opened = plan
        .opened_cells
        .iter()
        .map(|&i| grid.cell_of(i))
        .filter(|c| c.x >= x0 && c.x <= x1 && c.y >= y0 && c.y <= y1)
        .map(|c| ((c.y - y0) * cw + (c.x - x0)) as usize)
        .collect();
    (cropped, opened)
}

/// One decimal, for dash patterns.
fn num1(v: Real) -> String {
    format!("{v:.1}")
}

/// The metrics caption of a plan drawing.
fn caption_lines(plan: &Plan) -> Vec<String> {
    let path = |name: &str, p: &crate::plan::PathReport| {
        format!("{name}: {:.2} m, {:.1} deg over {} turns", p.length_m, p.turning_angle_deg, p.turning_points)
    };
    vec![
        format!(
            "search: {} expanded, {} opened, {:.2} ms{}",
            plan.search.expanded,
            plan.search.opened,
            plan.search.time_ms,
            if plan.search.fallback { ", fallback to full neighbourhood" } else { "" }
        ),
        format!("{}; {}", path("raw", &plan.raw), path("simplified", &plan.simplified)),
        format!(
            "{}; peak curvature {:.2} 1/m (limit {:.2}, {} corners over it), {} smoothed, {} tightened, {} sharp",
            path("smoothed", &plan.smoothed),
            plan.smoothing.max_curvature_per_m,
            plan.smoothing.curvature_limit_per_m,
            plan.smoothing.over_limit,
            plan.smoothing.smoothed,
            plan.smoothing.tightened,
            plan.smoothing.kept_sharp
        ),
    ]
}

/// Splits a line at spaces so that no piece is longer than `width` characters (when it can).
fn wrap(line: &str, width: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut current = String::new();
    for word in line.split(' ') {
        if !current.is_empty() && current.len() + 1 + word.len() > width {
            out.push(std::mem::take(&mut current));
        }
        if !current.is_empty() {
            current.push(' ');
        }
        current.push_str(word);
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_parse_negative_and_refuse_garbage() {
        assert_eq!("-1.9,-0.5".parse::<Coordinates>(), Ok(Coordinates { x: -1.9, y: -0.5 }));
        assert!("1.9".parse::<Coordinates>().is_err());
        assert!("a,1".parse::<Coordinates>().is_err());
        assert!("inf,1".parse::<Coordinates>().is_err());
    }

    #[test]
    fn negative_coordinates_parse_with_and_without_equals() {
        use clap::Parser as _;
        for args in [
            ["fusion-nav", "plan", "--map", "m.yaml", "--start=-1.9,-0.5", "--goal=1.9,0.5"].as_slice(),
            ["fusion-nav", "plan", "--map", "m.yaml", "--start", "-1.9,-0.5", "--goal", "-2,3"].as_slice(),
        ] {
            let cli = crate::cli::Cli::try_parse_from(args).expect("parses");
            let Some(crate::cli::Command::Plan(plan)) = cli.command else { panic!("not plan") };
            assert_eq!(plan.start, Coordinates { x: -1.9, y: -0.5 });
        }
    }

    #[test]
    fn cells_are_read_in_the_file_convention() {
        use clap::Parser as _;
        let args = ["fusion-nav", "plan", "--map", "m.map", "--start", "0,0", "--goal", "2,1", "--cells"];
        let Some(crate::cli::Command::Plan(plan)) = crate::cli::Cli::try_parse_from(args).unwrap().command
        else {
            panic!("not plan")
        };
        // Two rows, top row first: file cell (0, 0) is the top-left cell, centre (0.5, 1.5).
        let grid = OccupancyGrid::from_ascii(&["...", "..."], 1.0);
        let request = plan.request(&grid);
        assert_eq!(request.start, Point2::new(0.5, 1.5));
        assert_eq!(request.goal, Point2::new(2.5, 0.5));
        assert!(!request.record_opened);
    }

    #[test]
    fn wrap_keeps_words() {
        assert_eq!(wrap("aa bb cc", 5), vec!["aa bb", "cc"]);
    }
}

//! Global planning: classic and improved A* (paper section 2), post-processing and
//! Bezier smoothing, with the metrics of Table 2.
//!
//! [`plan`] is the one entry point the CLI, the service and the local planner use.

mod astar;
mod components;
mod error;
mod keep_out;
pub mod postprocess;
mod sat;
pub mod smooth;

use std::cell::RefCell;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use crate::geom::{Point2, Real, Vector2};
use crate::map::{Cell, CellState, ClearanceMap, OccupancyGrid, SquareDistance};

pub use astar::{
    Direction, DirectionSet, PassableGrid, SearchPath, SearchQuery, SearchState, kept_directions,
};
pub use components::Components;
pub use error::{Endpoint, PlanError};
pub use sat::SummedAreaTable;

/// Largest grid (cells) whose search state a thread keeps between plans (4M cells: 80 MB).
const KEEP_STATE_CELLS: usize = 4 << 20;

/// Coarsest cell the local planner looks clearances up on, metres: coarser maps get a
/// subdivided copy for it ([`PlanningMap::local_clearance`]).
pub const LOCAL_CLEARANCE_CELL_M: Real = 0.1;
/// Most cells of that subdivided copy (4M: 16 MB).
const LOCAL_CLEARANCE_CELLS: usize = 4 << 20;

/// How many traversability masks (one per robot radius and unknown-cell rule) a
/// [`PlanningMap`] keeps, and as many component labellings.
const PASSABLE_CACHE: usize = 4;

/// A few values per (radius bits, unknown_is_free), newest last.
type RadiusCache<T> = Mutex<Vec<(u64, bool, Arc<T>)>>;

/// The cached value for (`radius_m`, `unknown_is_free`), else `build()`'s, kept in place
/// of the least recently used one. `build` runs without the lock held.
fn cached<T>(
    cache: &RadiusCache<T>,
    radius_m: Real,
    unknown_is_free: bool,
    build: impl FnOnce() -> T,
) -> Arc<T> {
    let key = radius_m.to_bits();
    let mut entries = cache.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(pos) = entries.iter().position(|(k, u, _)| *k == key && *u == unknown_is_free) {
        let entry = entries.remove(pos);
        let value = Arc::clone(&entry.2);
        entries.push(entry);
        return value;
    }
    drop(entries);
    let value = Arc::new(build());
    let mut entries = cache.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if entries.len() >= PASSABLE_CACHE {
        entries.remove(0);
    }
    entries.push((key, unknown_is_free, Arc::clone(&value)));
    value
}

/// A grid prepared for planning: the grid and its clearance maps, computed once.
#[derive(Debug)]
pub struct PlanningMap {
    grid: OccupancyGrid,
    clearance_unknown_blocked: OnceLock<ClearanceMap>,
    clearance_unknown_free: OnceLock<ClearanceMap>,
    exact_unknown_blocked: OnceLock<SquareDistance>,
    exact_unknown_free: OnceLock<SquareDistance>,
    local_unknown_blocked: OnceLock<ClearanceMap>,
    local_unknown_free: OnceLock<ClearanceMap>,
    /// Recently used masks, keyed by (radius bits, unknown_is_free), newest last.
    passable: RadiusCache<PassableGrid>,
    /// The connected components of those masks, keyed alike.
    components: RadiusCache<Components>,
    /// The base map and the keep-out cells, on a map derived with zones.
    keep_out: Option<keep_out::KeepOut>,
}

impl PlanningMap {
    /// Wraps a grid; clearance maps are computed on first use.
    pub fn new(grid: OccupancyGrid) -> Self {
        Self {
            grid,
            clearance_unknown_blocked: OnceLock::new(),
            clearance_unknown_free: OnceLock::new(),
            exact_unknown_blocked: OnceLock::new(),
            exact_unknown_free: OnceLock::new(),
            local_unknown_blocked: OnceLock::new(),
            local_unknown_free: OnceLock::new(),
            passable: Mutex::new(Vec::new()),
            components: Mutex::new(Vec::new()),
            keep_out: None,
        }
    }

    /// The occupancy grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// The clearance map, with unknown cells as obstacles unless `unknown_is_free`.
    pub fn clearance(&self, unknown_is_free: bool) -> &ClearanceMap {
        if unknown_is_free {
            self.clearance_unknown_free.get_or_init(|| ClearanceMap::new(&self.grid, true))
        } else {
            self.clearance_unknown_blocked.get_or_init(|| ClearanceMap::new(&self.grid, false))
        }
    }

    /// The clearance the local planner looks up for every pose of every sampled trajectory:
    /// the map's own on grids of at most [`LOCAL_CLEARANCE_CELL_M`], else on the grid
    /// subdivided down to that cell (within 4M cells). The per-cell value lies within
    /// [-[`CLEARANCE_UNDER_CELLS`](crate::map::CLEARANCE_UNDER_CELLS),
    /// +[`CLEARANCE_OVER_CELLS`](crate::map::CLEARANCE_OVER_CELLS)] of its cells of the
    /// exact distance, so on a 1 m map the bound alone says "maybe touching" a metre from
    /// every wall and each such pose costs an exact query;
    /// on 0.1 m cells that band is a tenth as wide. Computed on first use.
    pub fn local_clearance(&self, unknown_is_free: bool) -> &ClearanceMap {
        let res = self.grid.resolution_m();
        let by_size = (LOCAL_CLEARANCE_CELLS as Real / self.grid.len().max(1) as Real).sqrt().floor();
        let factor = ((res / LOCAL_CLEARANCE_CELL_M).ceil().min(by_size).max(1.0)) as usize;
        if factor == 1 {
            return self.clearance(unknown_is_free);
        }
        let cache = if unknown_is_free { &self.local_unknown_free } else { &self.local_unknown_blocked };
        cache.get_or_init(|| ClearanceMap::new(&self.grid.subdivided(factor), unknown_is_free))
    }

    /// Exact point-to-obstacle distances (cells as squares), with unknown cells as
    /// obstacles unless `unknown_is_free`; its per-tile lists are built on first use.
    pub fn square_distance(&self, unknown_is_free: bool) -> &SquareDistance {
        let cache = if unknown_is_free { &self.exact_unknown_free } else { &self.exact_unknown_blocked };
        cache
            .get_or_init(|| SquareDistance::new(&self.grid, self.clearance(unknown_is_free), unknown_is_free))
    }

    /// The cells a robot of `radius_m` may occupy (`clearance >= radius_m`), as the
    /// search's padded mask; the last few (radius, unknown rule) pairs are cached.
    pub fn passable(&self, radius_m: Real, unknown_is_free: bool) -> Arc<PassableGrid> {
        cached(&self.passable, radius_m, unknown_is_free, || {
            PassableGrid::new(self.clearance(unknown_is_free), radius_m)
        })
    }

    /// The connected components of [`Self::passable`]'s cells for the same radius and
    /// unknown rule ([`Components`]); the last few are cached alike. O(cells) on a miss.
    pub fn components(&self, radius_m: Real, unknown_is_free: bool) -> Arc<Components> {
        cached(&self.components, radius_m, unknown_is_free, || {
            Components::new(&self.passable(radius_m, unknown_is_free))
        })
    }
}

/// Which global planner runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(
    feature = "service",
    derive(clap::ValueEnum, serde::Serialize, serde::Deserialize, utoipa::ToSchema)
)]
#[cfg_attr(feature = "service", serde(rename_all = "lowercase"), schema(as = PlannerName))]
pub enum PlannerKind {
    /// The paper's baseline A*.
    Classic,
    /// Direction pruning and the dynamic weighted heuristic (section 2.4).
    #[default]
    Improved,
}

impl PlannerKind {
    /// The name used on the command line and the wire.
    pub fn name(self) -> &'static str {
        match self {
            Self::Classic => "classic",
            Self::Improved => "improved",
        }
    }
}

/// The distance estimate of the search, h(n).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(
    feature = "service",
    derive(clap::ValueEnum, serde::Serialize, serde::Deserialize, utoipa::ToSchema)
)]
#[cfg_attr(feature = "service", serde(rename_all = "lowercase"), schema(as = HeuristicName))]
pub enum Heuristic {
    /// max(|dx|, |dy|): the paper's choice.
    #[default]
    Chebyshev,
    /// max + (sqrt 2 - 1) min: exact on an empty 8-connected grid.
    Octile,
    /// Straight-line distance.
    Euclidean,
}

/// Switches for the two changes of the improved planner, so each can be measured alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImprovedOptions {
    /// Table 1: expand only the 5 directions within 90 degrees of the goal bearing.
    pub direction_pruning: bool,
    /// Equations 4-6: f = g + (1 + r/R - lg P) h.
    pub dynamic_weight: bool,
    /// Floor for the obstacle ratio P; `None` uses 1/A (one cell of the rectangle).
    pub p_min: Option<Real>,
}

impl Default for ImprovedOptions {
    fn default() -> Self {
        Self { direction_pruning: true, dynamic_weight: true, p_min: None }
    }
}

/// Bounds on the work one search may do.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanLimits {
    /// Most nodes the search may expand.
    pub max_expansions: Option<usize>,
    /// Wall-clock budget of the search.
    pub timeout: Option<Duration>,
}

/// Smoothing parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothOptions {
    /// Largest curvature the robot can follow, 1/m.
    pub max_curvature: Real,
    /// Spacing of the sampled smoothed path, metres.
    pub sample_spacing_m: Real,
}

impl Default for SmoothOptions {
    fn default() -> Self {
        Self { max_curvature: 2.0, sample_spacing_m: 0.05 }
    }
}

/// Everything one global plan needs besides the map.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanRequest {
    /// Start, world metres.
    pub start: Point2,
    /// Goal, world metres.
    pub goal: Point2,
    /// Which planner.
    pub planner: PlannerKind,
    /// Which heuristic.
    pub heuristic: Heuristic,
    /// Improved-planner switches (ignored by the classic planner).
    pub improved: ImprovedOptions,
    /// Robot radius, metres: cells with less clearance are not traversable.
    pub robot_radius_m: Real,
    /// Whether unknown cells are traversable.
    pub unknown_is_free: bool,
    /// Smoothing.
    pub smooth: SmoothOptions,
    /// Search limits.
    pub limits: PlanLimits,
    /// Whether [`Plan::opened_cells`] is filled (for pictures); off by default.
    pub record_opened: bool,
    /// The heading to arrive with, radians: the last of [`Plan::headings`]; `None` (the
    /// default) ends on the path's tangent.
    pub goal_theta: Option<Real>,
    /// Whether a corner whose curves cannot meet `smooth.max_curvature` (over the limit, or
    /// kept sharp) fails the plan with [`PlanError::CurvatureUnmet`]; off by default, when
    /// such corners are only reported in [`Plan::smoothing`].
    pub strict_curvature: bool,
}

impl PlanRequest {
    /// A request with default options.
    pub fn new(start: Point2, goal: Point2) -> Self {
        Self {
            start,
            goal,
            planner: PlannerKind::default(),
            heuristic: Heuristic::default(),
            improved: ImprovedOptions::default(),
            robot_radius_m: 0.0,
            unknown_is_free: false,
            smooth: SmoothOptions::default(),
            limits: PlanLimits::default(),
            record_opened: false,
            goal_theta: None,
            strict_curvature: false,
        }
    }
}

/// A path with the paper's metrics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathReport {
    /// Points, world metres.
    pub points: Vec<Point2>,
    /// Length, metres.
    pub length_m: Real,
    /// Sum of absolute heading changes, degrees.
    pub turning_angle_deg: Real,
    /// Interior points where the heading changes.
    pub turning_points: usize,
}

impl PathReport {
    /// Measures a polyline.
    pub fn from_points(points: Vec<Point2>) -> Self {
        let mut length_m = 0.0;
        let mut turning_angle_deg = 0.0;
        let mut turning_points = 0;
        for w in points.windows(2) {
            length_m += (w[1] - w[0]).norm();
        }
        // A cell path repeats its steps: a step equal to the one before has its heading.
        let mut previous: Option<(Vector2, Real)> = None;
        let headings: Vec<Real> = points
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|step| step.norm() > 1e-12)
            .map(|step| match previous {
                Some((last, heading)) if last == step => heading,
                _ => {
                    let heading = step.y.atan2(step.x);
                    previous = Some((step, heading));
                    heading
                }
            })
            .collect();
        for h in headings.windows(2) {
            let d = crate::geom::normalize_angle(h[1] - h[0]).abs();
            if d > 1e-9 {
                turning_angle_deg += d.to_degrees();
                turning_points += 1;
            }
        }
        Self { points, length_m, turning_angle_deg, turning_points }
    }
}

/// Search statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SearchStats {
    /// Nodes taken off the open list and expanded (the paper's "planning nodes").
    pub expanded: usize,
    /// Distinct cells ever put on the open list (the paper's "search cost").
    pub opened: usize,
    /// Search time, milliseconds.
    pub time_ms: Real,
    /// Whether the pruned search exhausted and the full neighbourhood was used.
    pub fallback: bool,
    /// Cells whose obstacle ratio P was raised to its floor (dynamic weight only;
    /// each cell counted once, when first opened).
    pub weight_clamped: usize,
}

/// A finished global plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Planner that ran.
    pub planner: PlannerKind,
    /// Search statistics.
    pub search: SearchStats,
    /// The cells of the raw search path.
    pub raw_cells: Vec<Cell>,
    /// The raw path, cell centres.
    pub raw: PathReport,
    /// After collinear and redundant-turn removal.
    pub simplified: PathReport,
    /// After Bezier corner smoothing, sampled.
    pub smoothed: PathReport,
    /// Flat indices of every cell the search opened (for pictures), in order; empty
    /// unless [`PlanRequest::record_opened`].
    pub opened_cells: Vec<usize>,
    /// What the corner smoothing did to each corner of the simplified path.
    pub smoothing: smooth::SmoothReport,
    /// The heading at each point of [`Plan::smoothed`], radians in [-pi, pi]
    /// ([`postprocess::path_headings`]): the path's tangent, the last one the request's
    /// `goal_theta` when it has one.
    pub headings: Vec<Real>,
    /// When the start stood in a keep-out zone (or nearer one than the robot's radius):
    /// the first point of the path the zones leave free. The paths go there by the
    /// shortest way ([`PlanningMap::with_keep_out`]) and on to the goal. `None` otherwise.
    pub keep_out_exit: Option<Point2>,
}

/// Plans a path on `map`: validates the request, runs the chosen A* on the cells with
/// `clearance >= robot_radius_m`, then post-processes the raw path. The raw path's first
/// and last points are exactly the requested start and goal; the cells between are cell
/// centres.
///
/// The search state is thread-local and reused across calls, and the traversability
/// mask is cached in `map`, so repeated plans on one map allocate little.
///
/// ```
/// use fusion_nav::map::OccupancyGrid;
/// use fusion_nav::plan::{plan, PlanningMap, PlanRequest, PlannerKind};
/// use fusion_nav::geom::Point2;
/// let map = PlanningMap::new(OccupancyGrid::from_ascii(&["....", ".##.", "...."], 1.0));
/// let mut request = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(3.5, 2.5));
/// request.planner = PlannerKind::Classic;
/// let plan = plan(&map, &request).unwrap();
/// assert_eq!(plan.raw.points.first(), Some(&Point2::new(0.5, 0.5)));
/// assert_eq!(plan.raw.points.last(), Some(&Point2::new(3.5, 2.5)));
/// ```
pub fn plan(map: &PlanningMap, request: &PlanRequest) -> Result<Plan, PlanError> {
    validate(request)?;
    let Some(way) = keep_out::escape(map, request)? else { return plan_checked(map, request) };
    let exit = *way.last().expect("an escape has two points or more");
    let mut plan = plan_checked(map, &PlanRequest { start: exit, ..request.clone() })?;
    keep_out::prepend_escape(&mut plan, &way, request, map.grid());
    Ok(plan)
}

/// [`plan`] of a validated request whose start no keep-out zone holds.
fn plan_checked(map: &PlanningMap, request: &PlanRequest) -> Result<Plan, PlanError> {
    let grid = map.grid();
    let start = endpoint_cell(map, request, request.start, Endpoint::Start)?;
    let goal = endpoint_cell(map, request, request.goal, Endpoint::Goal)?;
    if !map.components(request.robot_radius_m, request.unknown_is_free).connected(start, goal) {
        return Err(PlanError::GoalUnreachable {
            goal_x: request.goal.x,
            goal_y: request.goal.y,
            radius_m: request.robot_radius_m,
        });
    }
    let passable = map.passable(request.robot_radius_m, request.unknown_is_free);
    let query = SearchQuery {
        start,
        goal,
        heuristic: request.heuristic,
        improved: (request.planner == PlannerKind::Improved).then_some(request.improved),
        limits: request.limits,
        record_opened: request.record_opened,
    };
    let (found, search, opened_cells) = search_on_this_thread(&passable, &query);
    let path = found?;
    let mut points: Vec<Point2> = path.cells.iter().map(|&c| grid.cell_center(c)).collect();
    if points.len() == 1 {
        points.push(request.goal);
    }
    points[0] = request.start;
    *points.last_mut().expect("a path has at least two points") = request.goal;
    let raw = PathReport::from_points(points);
    let mut plan = Plan {
        planner: request.planner,
        search,
        raw_cells: path.cells,
        simplified: raw.clone(),
        smoothed: raw.clone(),
        raw,
        opened_cells,
        smoothing: smooth::SmoothReport::default(),
        headings: Vec::new(),
        keep_out_exit: None,
    };
    postprocess_plan(map, request, &mut plan);
    if request.strict_curvature {
        check_curvature(&plan)?;
    }
    Ok(plan)
}

/// The cell of endpoint `p`, or why a robot cannot stand there: off the map, in an
/// occupied or unknown cell, or nearer an obstacle than its radius.
fn endpoint_cell(
    map: &PlanningMap,
    request: &PlanRequest,
    p: Point2,
    e: Endpoint,
) -> Result<Cell, PlanError> {
    let grid = map.grid();
    let clearance = map.clearance(request.unknown_is_free);
    let cell = grid.world_to_cell(p);
    if !grid.contains(cell) {
        return Err(PlanError::OutsideMap(e, p.x, p.y));
    }
    if keep_out::held_by_zone(map, request, p) {
        return Err(PlanError::InKeepOut(e, p.x, p.y));
    }
    if grid.is_blocked(cell, request.unknown_is_free) {
        if grid.state(cell) == Some(CellState::Unknown) {
            return Err(PlanError::Unknown(e, p.x, p.y));
        }
        return Err(PlanError::Occupied(e, p.x, p.y));
    }
    if !clearance.is_traversable(cell, request.robot_radius_m) {
        return Err(PlanError::TooClose {
            endpoint: e,
            clearance_m: clearance.clearance_m(cell),
            radius_m: request.robot_radius_m,
        });
    }
    Ok(cell)
}

/// Runs `query` on this thread's search state: the outcome, its statistics and the
/// indices of the cells it opened (when recorded).
fn search_on_this_thread(
    passable: &PassableGrid,
    query: &SearchQuery,
) -> (Result<SearchPath, PlanError>, SearchStats, Vec<usize>) {
    thread_local! {
        static STATE: RefCell<SearchState> = RefCell::new(SearchState::new());
    }
    STATE.with(|state| {
        let mut state = state.borrow_mut();
        let found = state.search(passable, query);
        let result = (found, state.last_stats(), state.opened_cells().to_vec());
        // A thread keeps its state for the next plan, but not the memory of a huge map
        // (20 bytes per cell): beyond KEEP_STATE_CELLS the next plan starts afresh.
        if state.capacity_cells() > KEEP_STATE_CELLS {
            *state = SearchState::new();
        }
        result
    })
}

/// The first corner of `plan` whose curves break the curvature limit, as an error.
fn check_curvature(plan: &Plan) -> Result<(), PlanError> {
    let limit = plan.smoothing.curvature_limit_per_m;
    let unmet = plan.smoothing.corners.iter().find(|corner| match corner.curvature_per_m {
        Some(k) => k > limit * (1.0 + 1e-9),
        None => true,
    });
    match unmet {
        None => Ok(()),
        Some(corner) => {
            let at = plan.simplified.points[corner.vertex];
            Err(PlanError::CurvatureUnmet {
                vertex: corner.vertex,
                x: at.x,
                y: at.y,
                curvature_per_m: corner.curvature_per_m,
                limit_per_m: limit,
            })
        }
    }
}

/// Fills `plan.simplified`, `plan.smoothed` and `plan.smoothing` from `plan.raw`:
/// collinear and redundant-turn removal ([`postprocess::simplify`]), then corner
/// smoothing ([`smooth::smooth`]), both on the request's inflated map.
///
/// The smoothed path's `turning_points` counts the corners it rounds or keeps (one per
/// corner of the simplified path), not its samples; its length and turning angle are
/// measured on the samples.
pub fn postprocess_plan(map: &PlanningMap, request: &PlanRequest, plan: &mut Plan) {
    let clearance = map.clearance(request.unknown_is_free);
    let simplified = postprocess::simplify(&plan.raw.points, clearance, request.robot_radius_m);
    let smoothed = smooth::smooth(&simplified, clearance, request.robot_radius_m, &request.smooth);
    plan.simplified = PathReport::from_points(simplified);
    let mut report = PathReport::from_points(smoothed.points);
    report.turning_points = smoothed.report.corners.len();
    plan.smoothed = report;
    plan.smoothing = smoothed.report;
    plan.headings = postprocess::path_headings(&plan.smoothed.points, request.goal_theta);
}

/// Refuses requests whose numbers make no sense.
fn validate(request: &PlanRequest) -> Result<(), PlanError> {
    let finite = |p: Point2| p.x.is_finite() && p.y.is_finite();
    if !finite(request.start) || !finite(request.goal) {
        return Err(PlanError::InvalidRequest("start and goal must be finite".into()));
    }
    if !(request.robot_radius_m.is_finite() && request.robot_radius_m >= 0.0) {
        return Err(PlanError::InvalidRequest(format!(
            "robot radius must be a finite number of metres >= 0, got {}",
            request.robot_radius_m
        )));
    }
    if let Some(theta) = request.goal_theta {
        if !theta.is_finite() {
            return Err(PlanError::InvalidRequest(format!("goal theta must be finite, got {theta}")));
        }
    }
    if let Some(p_min) = request.improved.p_min {
        if !(p_min > 0.0 && p_min <= 1.0) {
            return Err(PlanError::InvalidRequest(format!("p_min must lie in (0, 1], got {p_min}")));
        }
    }
    Ok(())
}

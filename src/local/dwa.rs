//! The Dynamic Window Approach of the paper's section 3: the window (equations 11-13), the
//! trajectory rollout of the unicycle model, and the evaluation G = sigma (alpha heading +
//! beta dist + gamma velocity) with each term normalised over the sampled set (equations
//! 14-17), plus the two fusion terms of section 4 (distance to the global path, progress
//! along it). One departure: the heading term counts the turn each arc makes, so an arc
//! that turns the long way round to face the goal scores the worst heading, not the best
//! (`unwrapped_heading_error`; for every other arc it is equation 15's angle).
//!
//! Obstacles come in three kinds: the static map (clearance lookups), sensed points
//! ([`PointIndex`]: an `rstar` R-tree plus a robot-centred distance grid for O(1) lookups)
//! and moving obstacles ([`MovingObstacle`]), predicted at constant velocity and checked
//! against each trajectory pose at the matching time.
//!
//! Cost of one [`DwaPlanner::plan`]: O(samples x steps x (1 + nearby moving obstacles)),
//! with no allocation once the buffers have grown.

use rstar::RTree;

use super::{RobotLimits, VelocityCommand};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::map::{CLEARANCE_BAND_CELLS, CLEARANCE_OVER_CELLS, ClearanceMap, OccupancyGrid, SquareDistance};

/// A robot inside the static margin may take an arc whose chord over this much of its
/// start leads up the clearance gradient, seconds (capped at the horizon).
const ESCAPE_CHORD_S: Real = 1.0;

/// How each evaluation term is normalised over the sampled set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Normalization {
    /// The paper's equations 15-17: each term divided by its sum over the set.
    #[default]
    Sum,
    /// (x - min) / (max - min) over the set.
    MinMax,
}

/// Sampling, horizon and evaluation weights of the DWA.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DwaParams {
    /// Most forward-speed samples across the window.
    pub v_samples: usize,
    /// Most yaw-rate samples across the window (w = 0 is added when inside the window).
    pub w_samples: usize,
    /// Speed sampling step, m/s; `None` spreads `v_samples` evenly over the window.
    pub v_resolution_mps: Option<Real>,
    /// Yaw-rate sampling step, rad/s; `None` spreads `w_samples` evenly over the window.
    pub w_resolution_radps: Option<Real>,
    /// Prediction horizon, seconds.
    pub horizon_s: Real,
    /// Rollout step, seconds.
    pub sim_step_s: Real,
    /// The smoothing coefficient sigma of equation 14.
    pub sigma: Real,
    /// alpha: weight of the heading term (180 deg minus the angle to the local goal).
    pub heading_weight: Real,
    /// beta: weight of the clearance term.
    pub clearance_weight: Real,
    /// gamma: weight of the velocity term.
    pub velocity_weight: Real,
    /// Fusion: weight of the closeness of the trajectory's end to the global path.
    pub path_weight: Real,
    /// Fusion: weight of the progress along the global path.
    pub progress_weight: Real,
    /// Clearance term cap, metres (beyond it all trajectories count as equally clear).
    pub clearance_cap_m: Real,
    /// Path-distance term cap, metres.
    pub path_distance_cap_m: Real,
    /// Surface gap below which a static obstacle counts as hit, metres.
    pub static_margin_m: Real,
    /// Normalisation of the terms.
    pub normalization: Normalization,
    /// Cell size of the robot-centred distance grid of sensed points, metres.
    pub point_grid_resolution_m: Real,
    /// Shortest control period the window assumes, seconds (`Observation::dt_s` is clamped).
    pub min_control_period_s: Real,
    /// Longest control period the window assumes, seconds.
    pub max_control_period_s: Real,
}

impl DwaParams {
    /// The section 5.2 figures (docs/paper.md, section 2.4): resolutions 0.01 m/s and 1 deg/s, weights heading
    /// 0.05, dist 0.2, velocity 0.1, prediction 3.0 s at 0.1 s. The fusion terms, which the
    /// paper does not weigh, get small weights.
    pub fn paper() -> Self {
        Self {
            v_samples: 101,
            w_samples: 41,
            v_resolution_mps: Some(0.01),
            w_resolution_radps: Some(1f64.to_radians()),
            horizon_s: 3.0,
            sim_step_s: 0.1,
            sigma: 1.0,
            heading_weight: 0.05,
            clearance_weight: 0.2,
            velocity_weight: 0.1,
            path_weight: 0.05,
            progress_weight: 0.05,
            clearance_cap_m: 1.0,
            path_distance_cap_m: 1.0,
            static_margin_m: 0.02,
            normalization: Normalization::Sum,
            point_grid_resolution_m: 0.05,
            min_control_period_s: 0.02,
            max_control_period_s: 0.5,
        }
    }

    /// Number of rollout steps over the horizon.
    pub fn steps(&self) -> usize {
        ((self.horizon_s / self.sim_step_s.max(1e-3)).round() as usize).max(1)
    }

    /// Largest distance the robot can cover over the horizon, metres.
    pub fn reach_m(&self, limits: &RobotLimits) -> Real {
        self.horizon_s * limits.max_speed_mps.abs().max(limits.min_speed_mps.abs())
    }
}

impl Default for DwaParams {
    /// A real-robot preset: 20 speeds x 40 yaw rates (plus w = 0), 3 s horizon at 0.1 s,
    /// weights tuned in the simulator (README, Benchmarks). The window of one 0.1 s period
    /// spans 0.15 m/s and 0.6 rad/s with the default limits, so the samples are 8 mm/s and
    /// 0.015 rad/s apart.
    fn default() -> Self {
        Self {
            v_samples: 20,
            w_samples: 40,
            v_resolution_mps: None,
            w_resolution_radps: None,
            horizon_s: 3.0,
            sim_step_s: 0.1,
            sigma: 1.0,
            heading_weight: 0.2,
            clearance_weight: 0.2,
            velocity_weight: 0.3,
            path_weight: 0.3,
            progress_weight: 0.3,
            clearance_cap_m: 1.0,
            path_distance_cap_m: 1.0,
            static_margin_m: 0.03,
            normalization: Normalization::Sum,
            point_grid_resolution_m: 0.05,
            min_control_period_s: 0.02,
            max_control_period_s: 0.5,
        }
    }
}

/// The dynamic window: the velocities a command may take this period (equations 11-12).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicWindow {
    /// Lowest speed, m/s.
    pub v_min_mps: Real,
    /// Highest speed, m/s.
    pub v_max_mps: Real,
    /// Lowest yaw rate, rad/s.
    pub w_min_radps: Real,
    /// Highest yaw rate, rad/s.
    pub w_max_radps: Real,
}

impl DynamicWindow {
    /// The robot's limits intersected with what the accelerations reach from `current`
    /// within `dt_s`. Speeds moving away from zero use the acceleration limit, speeds moving
    /// towards zero the braking limit. When the current velocity lies outside the limits
    /// (so the intersection is empty), the window is the reachable velocity nearest to them.
    ///
    /// ```
    /// use fusion_nav::local::{DynamicWindow, RobotLimits, VelocityCommand};
    /// let limits = RobotLimits::paper();
    /// let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 0.5, w_radps: 0.0 }, 0.1);
    /// assert!((w.v_max_mps - 0.52).abs() < 1e-9 && (w.v_min_mps - 0.48).abs() < 1e-9);
    /// ```
    pub fn new(limits: &RobotLimits, current: VelocityCommand, dt_s: Real) -> Self {
        let dt = dt_s.max(0.0);
        let v = current.v_mps;
        let up = if v < 0.0 { limits.max_brake_mps2 } else { limits.max_accel_mps2 };
        let down = if v > 0.0 { limits.max_brake_mps2 } else { limits.max_accel_mps2 };
        let (v_min_mps, v_max_mps) =
            intersect(v - down * dt, v + up * dt, limits.min_speed_mps, limits.max_speed_mps);
        let w = current.w_radps;
        let dw = limits.max_yaw_accel_radps2 * dt;
        let (w_min_radps, w_max_radps) =
            intersect(w - dw, w + dw, -limits.max_yaw_rate_radps, limits.max_yaw_rate_radps);
        Self { v_min_mps, v_max_mps, w_min_radps, w_max_radps }
    }

    /// Whether a command lies inside the window (with a tolerance of 1e-9).
    pub fn contains(&self, command: VelocityCommand) -> bool {
        const EPS: Real = 1e-9;
        command.v_mps >= self.v_min_mps - EPS
            && command.v_mps <= self.v_max_mps + EPS
            && command.w_radps >= self.w_min_radps - EPS
            && command.w_radps <= self.w_max_radps + EPS
    }

    /// The command of the window nearest to zero velocity (hardest braking).
    pub fn brake(&self) -> VelocityCommand {
        VelocityCommand {
            v_mps: 0.0f64.clamp(self.v_min_mps, self.v_max_mps),
            w_radps: 0.0f64.clamp(self.w_min_radps, self.w_max_radps),
        }
    }
}

/// Intersects the reachable interval [lo, hi] with the limits [min, max]; an empty
/// intersection gives the reachable end nearest to the limits.
fn intersect(lo: Real, hi: Real, min: Real, max: Real) -> (Real, Real) {
    let (a, b) = (lo.max(min), hi.min(max));
    if a <= b {
        (a, b)
    } else if lo > max {
        (lo, lo)
    } else {
        (hi, hi)
    }
}

/// The admissibility rule of equation 13: the robot can stop before the nearest obstacle on
/// the trajectory: |v| <= sqrt(2 dist v_brake) and |w| <= sqrt(2 dist w_brake), `dist_m` the
/// distance travelled along the trajectory to that obstacle (infinite when none).
///
/// ```
/// use fusion_nav::local::{is_admissible, RobotLimits};
/// let limits = RobotLimits::paper(); // brakes at 0.2 m/s^2
/// assert!(is_admissible(1.0, 0.0, 2.5, &limits)); // 1 m/s stops in exactly 2.5 m
/// assert!(!is_admissible(1.0, 0.0, 2.4, &limits));
/// ```
pub fn is_admissible(v_mps: Real, w_radps: Real, dist_m: Real, limits: &RobotLimits) -> bool {
    if dist_m.is_infinite() {
        return true;
    }
    let d = dist_m.max(0.0);
    v_mps * v_mps <= 2.0 * d * limits.max_brake_mps2 + 1e-12
        && w_radps * w_radps <= 2.0 * d * limits.max_yaw_accel_radps2 + 1e-12
}

/// Sensed obstacle points: an `rstar` R-tree of the points near the robot, and a
/// robot-centred distance grid over the same points for O(1) lower-bound lookups; lookups
/// close to collision are refined with an exact nearest-neighbour query.
#[derive(Debug, Default)]
pub struct PointIndex {
    tree: Option<RTree<[Real; 2]>>,
    grid: Option<ClearanceMap>,
    origin: Point2,
    side: usize,
    inv_resolution: Real,
    resolution_m: Real,
    cap_m: Real,
    refine_below_m: Real,
}

impl PointIndex {
    /// Indexes the points within `reach_m + cap_m` of `centre` (farther points cannot
    /// matter: clearances are only needed up to `cap_m` on poses within `reach_m`).
    /// Lookups whose answer could fall on either side of `refine_below_m` are refined by an
    /// exact R-tree query, so comparisons with it are exact. O(n log n + (reach / resolution)^2).
    pub fn new(
        points: &[Point2],
        centre: Point2,
        reach_m: Real,
        cap_m: Real,
        resolution_m: Real,
        refine_below_m: Real,
    ) -> Self {
        let res = resolution_m.max(0.01);
        let half = reach_m.max(0.0) + cap_m.max(0.0) + 3.0 * res;
        let near: Vec<[Real; 2]> = points
            .iter()
            .filter(|p| (p.x - centre.x).abs() <= half && (p.y - centre.y).abs() <= half)
            .map(|p| [p.x, p.y])
            .collect();
        if near.is_empty() {
            return Self { cap_m, refine_below_m, resolution_m: res, ..Self::default() };
        }
        let n = (2.0 * half / res).ceil() as usize + 1;
        let origin = Point2::new(centre.x - half, centre.y - half);
        let mut grid = OccupancyGrid::free(n, n, res, origin);
        for p in &near {
            grid.set(grid.world_to_cell(Point2::new(p[0], p[1])), crate::map::CellState::Occupied);
        }
        let clearance = ClearanceMap::new(&grid, true);
        Self {
            tree: Some(RTree::bulk_load(near)),
            grid: Some(clearance),
            origin,
            side: n,
            inv_resolution: 1.0 / res,
            resolution_m: res,
            cap_m,
            refine_below_m,
        }
    }

    /// Whether no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.tree.is_none()
    }

    /// Distance from `p` to the nearest indexed point, metres, capped at the index's cap
    /// (a lower bound, at most 2.9 grid cells low; exact on which side of the refinement
    /// threshold it lies).
    pub fn distance_m(&self, p: Point2) -> Real {
        self.lower_bound_m(p).min(self.cap_m)
    }

    /// Like [`Self::distance_m`] but not capped: a lower bound on the distance to the
    /// nearest point, at most 2.9 cells low, exact where it decides which side of the
    /// refinement threshold the point lies (far from every point: the grid edge's distance). Within a
    /// cell and a half it is 1-Lipschitz, so callers may skip lookups along a trajectory.
    pub fn lower_bound_m(&self, p: Point2) -> Real {
        let Some(grid) = &self.grid else { return Real::INFINITY };
        let fx = (p.x - self.origin.x) * self.inv_resolution;
        let fy = (p.y - self.origin.y) * self.inv_resolution;
        // Off the grid counts as far: poses beyond the indexed reach are not asked about.
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.side as Real && fy < self.side as Real) {
            return self.cap_m;
        }
        let cell = grid.padded_values()[(fy as usize + 1) * (self.side + 2) + fx as usize + 1] as Real;
        // Cell-centre distance minus half a cell, so the point-to-point distance is at
        // least this minus (sqrt 2 - 1/2) cells.
        let lower = cell - CLEARANCE_OVER_CELLS * self.resolution_m;
        // The true distance is in [lower, lower + 2.9 cells]: refine only when that band
        // straddles the threshold.
        if lower < self.refine_below_m && lower + 2.9 * self.resolution_m >= self.refine_below_m {
            self.exact_distance_m(p)
        } else {
            lower
        }
    }

    /// Exact distance from `p` to the nearest indexed point (infinite when empty).
    pub fn exact_distance_m(&self, p: Point2) -> Real {
        self.tree
            .as_ref()
            .and_then(|t| t.nearest_neighbor(&[p.x, p.y]))
            .map_or(Real::INFINITY, |q| ((q[0] - p.x).powi(2) + (q[1] - p.y).powi(2)).sqrt())
    }
}

/// A moving (or tracked) obstacle, predicted at constant velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingObstacle {
    /// Centre now, world metres.
    pub position: Point2,
    /// Velocity, m/s (zero treats the obstacle as static).
    pub velocity: Vector2,
    /// Radius, metres.
    pub radius_m: Real,
}

impl MovingObstacle {
    /// Predicted centre after `t_s` seconds.
    pub fn position_at(&self, t_s: Real) -> Point2 {
        self.position + self.velocity * t_s
    }
}

/// The global path near the robot, resampled, for the fusion terms.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathWindow {
    /// Points, world metres.
    pub points: Vec<Point2>,
    /// Arc length of each point along the global path, metres.
    pub s_m: Vec<Real>,
}

impl PathWindow {
    /// Distance from `p` to the nearest window point and that point's arc length.
    pub fn nearest(&self, p: Point2) -> Option<(Real, Real)> {
        nearest_of(&self.points, &self.s_m, p)
    }

    /// The window points (and their arc lengths) that can be the nearest to some point of
    /// the box [lo, hi], in order, into `points` and `s_m`: a point whose distance to the
    /// box exceeds the smallest farthest-corner distance of any point is strictly farther
    /// from every point of the box than that one. So for every p in the box, the nearest
    /// among those kept is [`Self::nearest`]'s answer, ties included.
    pub fn candidates_for_box(&self, lo: Point2, hi: Point2, points: &mut Vec<Point2>, s_m: &mut Vec<Real>) {
        keep_for_box(&self.points, &self.s_m, lo, hi, points, s_m);
    }
}

/// [`PathWindow::candidates_for_box`] over any points (in order) and their arc lengths.
/// Those kept for a box include those kept for any box inside it (the distance to the box
/// only shrinks as it grows, the farthest-corner distances only grow), so the points kept
/// for a box may stand in for the window for the boxes inside it.
fn keep_for_box(
    from: &[Point2],
    from_s: &[Real],
    lo: Point2,
    hi: Point2,
    points: &mut Vec<Point2>,
    s_m: &mut Vec<Real>,
) {
    points.clear();
    s_m.clear();
    let near2 = |q: &Point2| {
        let dx = (lo.x - q.x).max(q.x - hi.x).max(0.0);
        let dy = (lo.y - q.y).max(q.y - hi.y).max(0.0);
        dx * dx + dy * dy
    };
    let far2 = |q: &Point2| {
        let dx = (q.x - lo.x).abs().max((q.x - hi.x).abs());
        let dy = (q.y - lo.y).abs().max((q.y - hi.y).abs());
        dx * dx + dy * dy
    };
    let bound = from.iter().map(far2).fold(Real::INFINITY, Real::min);
    // A hair generous, so rounding never drops a point that ties.
    let bound = bound * (1.0 + 1e-9) + 1e-12;
    for (q, &s) in from.iter().zip(from_s) {
        if near2(q) <= bound {
            points.push(*q);
            s_m.push(s);
        }
    }
}

/// The nearest of `points` to `p` (the first of equals) with its arc length.
fn nearest_of(points: &[Point2], s_m: &[Real], p: Point2) -> Option<(Real, Real)> {
    // The smallest squared distance first (a vectorisable minimum), then the first point
    // that has it.
    let d2 = |q: &Point2| (q.x - p.x) * (q.x - p.x) + (q.y - p.y) * (q.y - p.y);
    let best = points.iter().map(d2).fold(Real::INFINITY, |m, d| if d < m { d } else { m });
    let i = points.iter().position(|q| d2(q) == best)?;
    Some((best.sqrt(), s_m[i]))
}

/// What one DWA evaluation is asked.
#[derive(Clone, Copy, Debug)]
pub struct DwaQuery<'a> {
    /// Robot pose.
    pub pose: Pose,
    /// Robot velocity now.
    pub velocity: VelocityCommand,
    /// Control period, seconds (already clamped).
    pub dt_s: Real,
    /// The point to drive to, world metres.
    pub local_goal: Point2,
    /// The global path near the robot (empty: no fusion terms).
    pub path: &'a PathWindow,
    /// Cap on the forward speed (following, nearing the goal), m/s.
    pub speed_cap_mps: Option<Real>,
    /// Required surface gap to moving obstacles over the horizon, metres.
    pub dynamic_gap_m: Real,
    /// Factor on the path and progress weights (lower while avoiding).
    pub path_weight_scale: Real,
}

/// What the static map, the sensed points and the moving obstacles look like this step.
#[derive(Clone, Copy, Debug)]
pub struct ObstacleField<'a> {
    /// Static map clearance.
    pub map: Option<&'a ClearanceMap>,
    /// Exact distances to the map's cells as squares, used near contact; without it the
    /// per-cell clearance less [`CLEARANCE_OVER_CELLS`] is used there too.
    pub exact: Option<&'a SquareDistance>,
    /// Sensed points.
    pub points: &'a PointIndex,
    /// Moving obstacles.
    pub moving: &'a [MovingObstacle],
}

/// The selected command and what the evaluation saw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DwaChoice {
    /// The command.
    pub command: VelocityCommand,
    /// The window it was chosen from.
    pub window: DynamicWindow,
    /// Smallest static surface gap along the chosen trajectory, metres (capped).
    pub static_gap_m: Real,
    /// Smallest predicted surface gap to moving obstacles along it, metres (capped).
    pub dynamic_gap_m: Real,
    /// Whether the command met every constraint (else it is the least-bad fallback).
    pub safe: bool,
    /// Trajectories that met every constraint.
    pub n_safe: usize,
    /// Trajectories sampled.
    pub n_sampled: usize,
}

#[derive(Clone, Copy, Debug, Default)]
struct Candidate {
    v: Real,
    w: Real,
    /// The last rolled-out pose, relative to the robot.
    end: Vector2,
    static_gap: Real,
    dynamic_gap: Real,
    admissible: bool,
    heading: Real,
    path_closeness: Real,
    progress: Real,
}

/// The DWA evaluator with its reusable buffers.
#[derive(Clone, Debug)]
pub struct DwaPlanner {
    params: DwaParams,
    limits: RobotLimits,
    candidates: Vec<Candidate>,
    moving: Vec<MovingObstacle>,
    resting: Vec<(Point2, Real)>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// Unit heading at the end of each trajectory.
    end_headings: Vec<Vector2>,
    dynamic_gap: Vec<f32>,
    min_d2: Vec<f32>,
    /// One yaw rate's rollout at unit speed, relative to the robot, by step.
    unit: Vec<[Real; 2]>,
    /// One trajectory's poses, relative to the robot (the pose-by-pose static pass).
    poses: Vec<[Real; 2]>,
    /// The path window's points that can be nearest to one yaw rate's trajectory ends.
    near_points: Vec<Point2>,
    near_s: Vec<Real>,
    /// Those that can be nearest to any trajectory's end.
    fan_points: Vec<Point2>,
    fan_s: Vec<Real>,
}

impl DwaPlanner {
    /// A planner for these parameters and limits.
    pub fn new(params: DwaParams, limits: RobotLimits) -> Self {
        Self {
            params,
            limits,
            candidates: Vec::new(),
            moving: Vec::new(),
            resting: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            end_headings: Vec::new(),
            dynamic_gap: Vec::new(),
            min_d2: Vec::new(),
            unit: Vec::new(),
            poses: Vec::new(),
            near_points: Vec::new(),
            near_s: Vec::new(),
            fan_points: Vec::new(),
            fan_s: Vec::new(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &DwaParams {
        &self.params
    }

    /// The robot limits.
    pub fn limits(&self) -> &RobotLimits {
        &self.limits
    }

    /// Samples the window, rolls every sample out over the horizon, and returns the best
    /// command by G among the safe ones (static admissibility of equation 13 and the
    /// required gap to moving obstacles); when none is safe, the admissible one with the
    /// largest predicted gap; when none is admissible, the hardest braking.
    pub fn plan(&mut self, query: &DwaQuery<'_>, field: &ObstacleField<'_>) -> DwaChoice {
        let p = self.params;
        let limits = self.limits;
        let window = DynamicWindow::new(&limits, query.velocity, query.dt_s);
        let mut v_hi = window.v_max_mps;
        if let Some(cap) = query.speed_cap_mps {
            v_hi = v_hi.min(cap.max(window.v_min_mps));
        }
        let vs = sample_axis(window.v_min_mps, v_hi, p.v_samples, p.v_resolution_mps, false);
        let ws = sample_axis(window.w_min_radps, window.w_max_radps, p.w_samples, p.w_resolution_radps, true);
        let steps = p.steps();
        let dt = p.sim_step_s;
        let radius = limits.radius_m;
        let cap = p.clearance_cap_m;
        let reach = p.reach_m(&limits);

        // Predict the moving obstacles that can come near the robot within the horizon;
        // obstacles at rest join the static ones (they follow the stopping rule).
        self.moving.clear();
        self.resting.clear();
        let here = query.pose.position();
        for o in field.moving {
            let speed = o.velocity.norm();
            let travel = speed * p.horizon_s;
            if (o.position - here).norm() - o.radius_m - radius - travel - reach > cap + query.dynamic_gap_m {
                continue;
            }
            if speed < 1e-6 {
                self.resting.push((o.position, o.radius_m));
            } else {
                self.moving.push(*o);
            }
        }
        let slack = 1.5 * p.point_grid_resolution_m.max(field.map.map_or(0.0, |m| m.resolution_m()));
        // The map's clearance is per cell: within a cell the surface may be up to half a
        // cell nearer than the cell's value says ([`CLEARANCE_OVER_CELLS`], the worst case).
        let map_bias = field.map.map_or(0.0, |m| CLEARANCE_OVER_CELLS * m.resolution_m());
        let near_contact = radius + p.static_margin_m + 2.0 * slack;
        let map_clearance = |map: &ClearanceMap, q: Point2| {
            let c = map.clearance_at(q) - map_bias;
            match field.exact {
                Some(exact) if c < near_contact => exact.distance_m(q, near_contact + map_bias),
                _ => c,
            }
        };
        let static_clearance = |q: Point2, resting: &[(Point2, Real)]| {
            let mut clear = field.points.lower_bound_m(q);
            if let Some(map) = field.map {
                clear = clear.min(map_clearance(map, q));
            }
            for &(o, r) in resting {
                clear = clear.min((o - q).norm() - r);
            }
            clear
        };
        // A robot already inside the margin (pushed, or sensed late) may still move, but
        // only away from the obstacle (its first second's chord climbs the clearance
        // gradient, or it turns on the spot), with the contact threshold lowered to its
        // present gap less a cell of lookup noise. The chord, not the first step: the first
        // step runs along the present heading whatever the turn rate, so beside a corner with
        // the goal along the obstacle every forward arc was refused, the robot stood turning
        // towards the goal and its recoveries ran out (random worlds 716, 1012, 3507).
        let gap_now = static_clearance(here, &self.resting) - radius;
        let escaping = gap_now < p.static_margin_m;
        let contact_m = if escaping { gap_now - slack } else { p.static_margin_m };
        let chord = ((ESCAPE_CHORD_S / dt).round() as usize).clamp(1, steps) - 1;
        let gradient = if escaping {
            let h = 0.1;
            let f = |dx: Real, dy: Real| static_clearance(here + Vector2::new(dx, dy), &self.resting);
            Vector2::new(f(h, 0.0) - f(-h, 0.0), f(0.0, h) - f(0.0, -h))
        } else {
            Vector2::zeros()
        };

        // Pass 1: roll every sample out (poses relative to the robot) one yaw rate at a
        // time and check it against the static obstacles (map, sensed points, obstacles at
        // rest) right away; with moving obstacles, also store every pose by step so their
        // pass runs over all trajectories at once. (Without them a step touches a few
        // kilobytes, not the 8 bytes x samples x steps of the full rollout: hundreds of
        // robot sessions take turns on the same cores.)
        let n = vs.len() * ws.len();
        let by_step = !self.moving.is_empty();
        if by_step {
            // Every element is written below: grow without clearing.
            self.xs.resize(n * steps, 0.0);
            self.ys.resize(n * steps, 0.0);
        }
        self.candidates.clear();
        let (c0, s0) = (query.pose.theta.cos(), query.pose.theta.sin());
        let mut end_headings = std::mem::take(&mut self.end_headings);
        end_headings.clear();
        let statics = StaticPass {
            field,
            table: field.map.map(|m| MapTable::new(m, here)),
            resting: &self.resting,
            here,
            radius,
            slack,
            map_bias,
            near_contact,
            contact_m,
            dt_s: dt,
        };
        let mut poses = std::mem::take(&mut self.poses);
        poses.resize(steps, [0.0; 2]);
        let mut unit = std::mem::take(&mut self.unit);
        let nv = vs.len();
        // With the map the only static source, each trajectory is checked against its
        // per-cell values with skips, and exactly only where they may touch.
        let map_only = statics.table.as_ref().filter(|_| field.points.is_empty() && self.resting.is_empty());
        for (wi, &w) in ws.iter().enumerate() {
            // The heading before each step depends on w alone, so every speed of one w rolls
            // out the same unit-speed polyline, scaled by its speed.
            let (cw, sw) = ((w * dt).cos(), (w * dt).sin());
            let (mut c, mut s) = (c0, s0);
            let (mut ux, mut uy) = (0.0, 0.0);
            unit.clear();
            for _ in 0..steps {
                ux += c * dt;
                uy += s * dt;
                unit.push([ux, uy]);
                (c, s) = (c * cw - s * sw, s * cw + c * sw);
            }
            let end_heading = Vector2::new(c, s);
            let first = wi * nv;
            if by_step {
                for (k, &[ux, uy]) in unit.iter().enumerate() {
                    let (xk, yk) = (&mut self.xs[k * n + first..][..nv], &mut self.ys[k * n + first..][..nv]);
                    for ((x, y), &v) in xk.iter_mut().zip(yk.iter_mut()).zip(&vs) {
                        (*x, *y) = ((v * ux) as f32, (v * uy) as f32);
                    }
                }
            }
            for &v in &vs {
                end_headings.push(end_heading);
                let (static_gap, hit_dist) = if let Some(table) = map_only {
                    statics.map_lane(table, &unit, v, cap)
                } else {
                    for (q, &[ux, uy]) in poses.iter_mut().zip(&unit) {
                        *q = [v * ux, v * uy];
                    }
                    statics.evaluate(v.abs(), &poses, cap)
                };
                let away = !escaping
                    || v.abs() < 1e-9
                    || Vector2::new(v * unit[chord][0], v * unit[chord][1]).dot(&gradient) > 0.0;
                let [ex, ey] = unit[steps - 1];
                self.candidates.push(Candidate {
                    v,
                    w,
                    end: Vector2::new(v * ex, v * ey),
                    static_gap,
                    admissible: away && is_admissible(v, w, hit_dist, &limits),
                    ..Candidate::default()
                });
            }
        }
        self.unit = unit;
        self.poses = poses;

        // Pass 3: moving obstacles at their predicted positions at matching times, the
        // smallest squared distance per (obstacle, trajectory), over all trajectories at
        // once (vectorisable); steps at which an obstacle cannot come within the cap of
        // any trajectory are skipped.
        let v_reach = vs.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        self.dynamic_gap.clear();
        self.dynamic_gap.resize(n, cap as f32);
        self.min_d2.resize(n, 0.0);
        for o in &self.moving {
            let r = o.radius_m + radius;
            self.min_d2.fill(f32::INFINITY);
            let mut touched = false;
            for k in 0..steps {
                let t = (k + 1) as Real * dt;
                let rel = o.position_at(t) - here;
                if rel.norm() - r - v_reach * t >= cap {
                    continue;
                }
                touched = true;
                let (ox, oy) = (rel.x as f32, rel.y as f32);
                let (xs, ys) = (&self.xs[k * n..(k + 1) * n], &self.ys[k * n..(k + 1) * n]);
                for ((m, &x), &y) in self.min_d2.iter_mut().zip(xs).zip(ys) {
                    let d2 = (x - ox) * (x - ox) + (y - oy) * (y - oy);
                    *m = m.min(d2);
                }
            }
            if touched {
                for (g, &m) in self.dynamic_gap.iter_mut().zip(&self.min_d2) {
                    *g = g.min(m.sqrt() - r as f32);
                }
            }
        }

        // Evaluation terms. The trajectories of one yaw rate end close together: the path
        // points that can be nearest to any of them are picked once per yaw rate. The
        // heading term counts the turn the arc makes, not only where its end heading points
        // (a departure from equation 15, see `unwrapped_heading_error`).
        let horizon = steps as Real * dt;
        let goal_bearing = signed_angle(Vector2::new(c0, s0), query.local_goal - here);
        let (mut near_points, mut near_s) =
            (std::mem::take(&mut self.near_points), std::mem::take(&mut self.near_s));
        let (mut fan_points, mut fan_s) =
            (std::mem::take(&mut self.fan_points), std::mem::take(&mut self.fan_s));
        let (lo, hi) = bounding_box(&self.candidates);
        query.path.candidates_for_box(here + lo, here + hi, &mut fan_points, &mut fan_s);
        for (wi, group) in self.candidates.chunks_mut(nv).enumerate() {
            let (lo, hi) = bounding_box(group);
            keep_for_box(&fan_points, &fan_s, here + lo, here + hi, &mut near_points, &mut near_s);
            for (j, cand) in group.iter_mut().enumerate() {
                let i = wi * nv + j;
                let end = here + cand.end;
                let to_goal = query.local_goal - end;
                let heading_err = if to_goal.norm() < 1e-6 {
                    0.0
                } else {
                    let end_err = signed_angle(end_headings[i], to_goal);
                    unwrapped_heading_error(cand.w * horizon, end_err, goal_bearing)
                };
                let (path_dist, s_end) = nearest_of(&near_points, &near_s, end).unwrap_or((0.0, 0.0));
                cand.dynamic_gap = (self.dynamic_gap[i] as Real).min(cap);
                cand.heading = 180.0 - heading_err.to_degrees();
                cand.path_closeness = p.path_distance_cap_m - path_dist.min(p.path_distance_cap_m);
                cand.progress = s_end;
            }
        }
        (self.near_points, self.near_s) = (near_points, near_s);
        (self.fan_points, self.fan_s) = (fan_points, fan_s);
        self.end_headings = end_headings;

        let n_sampled = self.candidates.len();
        let n_safe =
            self.candidates.iter().filter(|c| c.admissible && c.dynamic_gap >= query.dynamic_gap_m).count();
        let chosen = if n_safe > 0 {
            let gap = query.dynamic_gap_m;
            self.best_by_score(query, |c| c.admissible && c.dynamic_gap >= gap)
        } else if self.candidates.iter().any(|c| c.admissible) {
            // No trajectory keeps the gap: keep as much of it as possible.
            let best_gap = self
                .candidates
                .iter()
                .filter(|c| c.admissible)
                .map(|c| c.dynamic_gap)
                .fold(Real::MIN, Real::max);
            self.best_by_score(query, |c| c.admissible && c.dynamic_gap >= best_gap - 1e-3)
        } else {
            None
        };
        match chosen {
            Some(c) => DwaChoice {
                command: VelocityCommand { v_mps: c.v, w_radps: c.w },
                window,
                static_gap_m: c.static_gap,
                dynamic_gap_m: c.dynamic_gap,
                safe: n_safe > 0,
                n_safe,
                n_sampled,
            },
            None => DwaChoice {
                command: window.brake(),
                window,
                static_gap_m: self.candidates.iter().map(|c| c.static_gap).fold(cap, Real::min),
                dynamic_gap_m: self.candidates.iter().map(|c| c.dynamic_gap).fold(cap, Real::min),
                safe: false,
                n_safe,
                n_sampled,
            },
        }
    }

    /// The candidate with the largest G among those passing `keep`.
    fn best_by_score(&self, query: &DwaQuery<'_>, keep: impl Fn(&Candidate) -> bool) -> Option<Candidate> {
        let p = &self.params;
        let set = || self.candidates.iter().filter(|c| keep(c));
        let v_floor = self.limits.min_speed_mps.min(0.0);
        let progress_floor = set().map(|c| c.progress).fold(Real::INFINITY, Real::min);
        let terms = |c: &Candidate| {
            [
                c.heading,
                c.static_gap.min(c.dynamic_gap).clamp(0.0, p.clearance_cap_m),
                c.v - v_floor,
                c.path_closeness,
                c.progress - progress_floor,
            ]
        };
        let path_scale = if query.path.points.is_empty() { 0.0 } else { query.path_weight_scale };
        let weights = [
            p.heading_weight,
            p.clearance_weight,
            p.velocity_weight,
            p.path_weight * path_scale,
            p.progress_weight * path_scale,
        ];
        let mut lo = [Real::INFINITY; 5];
        let mut hi = [Real::NEG_INFINITY; 5];
        let mut sum = [0.0; 5];
        for c in set() {
            for (i, t) in terms(c).into_iter().enumerate() {
                lo[i] = lo[i].min(t);
                hi[i] = hi[i].max(t);
                sum[i] += t;
            }
        }
        let norm = |i: usize, t: Real| match p.normalization {
            Normalization::Sum => {
                if sum[i] > 1e-12 {
                    t / sum[i]
                } else {
                    0.0
                }
            }
            Normalization::MinMax => {
                if hi[i] - lo[i] > 1e-12 {
                    (t - lo[i]) / (hi[i] - lo[i])
                } else {
                    0.0
                }
            }
        };
        let mut best: Option<(Real, Candidate)> = None;
        for c in set() {
            let t = terms(c);
            let g = p.sigma * (0..5).map(|i| weights[i] * norm(i, t[i])).sum::<Real>();
            if best.is_none_or(|(b, _)| g > b) {
                best = Some((g, *c));
            }
        }
        best.map(|(_, c)| c)
    }
}

/// The static obstacles as one trajectory sees them: the map (per-cell clearance, refined by
/// the exact square distance near contact), the sensed points and the obstacles at rest.
struct StaticPass<'a> {
    field: &'a ObstacleField<'a>,
    /// The map's per-cell clearance, indexed from robot-relative positions.
    table: Option<MapTable<'a>>,
    resting: &'a [(Point2, Real)],
    here: Point2,
    radius: Real,
    slack: Real,
    /// How far the exact map distance can lie below the per-cell value.
    map_bias: Real,
    /// Exact map distances are capped here (less the bias).
    near_contact: Real,
    /// Surface gap below which a pose touches.
    contact_m: Real,
    /// Rollout step, seconds.
    dt_s: Real,
}

/// The map's per-cell clearance looked up from positions relative to the robot: one
/// multiply-add per axis instead of a division, and a clamp into the grid padded by one
/// obstacle cell instead of a branch for positions off the map (a position on a cell
/// boundary may land in either cell, whose values both bound it).
struct MapTable<'a> {
    /// [`ClearanceMap::padded_values`].
    values: &'a [f32],
    /// Width plus two.
    stride: usize,
    /// The largest padded column and row (width and height plus one).
    last: [Real; 2],
    /// The robot's position in padded cells.
    offset: [Real; 2],
    inv_resolution: Real,
    resolution_m: Real,
}

impl<'a> MapTable<'a> {
    fn new(map: &'a ClearanceMap, here: Point2) -> Self {
        let inv = 1.0 / map.resolution_m();
        let origin = map.origin();
        Self {
            values: map.padded_values(),
            stride: map.width() + 2,
            last: [map.width() as Real + 1.0, map.height() as Real + 1.0],
            offset: [(here.x - origin.x) * inv + 1.0, (here.y - origin.y) * inv + 1.0],
            inv_resolution: inv,
            resolution_m: map.resolution_m(),
        }
    }

    /// The clearance of the cell at (x, y) metres from the robot (off the grid: blocked).
    #[inline]
    fn clearance_at(&self, x: Real, y: Real) -> f32 {
        let fx = clamp_cell(x * self.inv_resolution + self.offset[0], self.last[0]);
        let fy = clamp_cell(y * self.inv_resolution + self.offset[1], self.last[1]);
        // SAFETY: both are finite and in [0, last] (clamped just above), so truncation to u32
        // is defined (the floor), and the index is within the padded grid, whose last element
        // is (height + 1) * stride + width + 1. (Checked conversion and indexing cost a
        // dozen instructions per call here, on the DWA's hottest line.)
        unsafe {
            let (cx, cy) = (fx.to_int_unchecked::<u32>() as usize, fy.to_int_unchecked::<u32>() as usize);
            *self.values.get_unchecked(cy * self.stride + cx)
        }
    }
}

/// The bounding box of the candidates' trajectory ends (relative to the robot); not empty.
fn bounding_box(candidates: &[Candidate]) -> (Vector2, Vector2) {
    // Plain comparisons: no NaN occurs here, and `f64::min` costs more.
    let (mut lo, mut hi) = (candidates[0].end, candidates[0].end);
    for c in candidates {
        let e = c.end;
        lo.x = if e.x < lo.x { e.x } else { lo.x };
        lo.y = if e.y < lo.y { e.y } else { lo.y };
        hi.x = if e.x > hi.x { e.x } else { hi.x };
        hi.y = if e.y > hi.y { e.y } else { hi.y };
    }
    (lo, hi)
}

/// `f` clamped into [0, last], a NaN to 0: on x86-64 one `maxsd` and one `minsd` (plain
/// comparisons compile to branches there, on the DWA's hottest line).
#[inline(always)]
fn clamp_cell(f: Real, last: Real) -> Real {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvtsd_f64, _mm_max_sd, _mm_min_sd, _mm_set_sd, _mm_setzero_pd};
        // `maxsd a, b` is `a > b ? a : b`: b when a is NaN.
        // SAFETY: SSE2 is part of the x86-64 baseline, so these are always available.
        unsafe { _mm_cvtsd_f64(_mm_min_sd(_mm_max_sd(_mm_set_sd(f), _mm_setzero_pd()), _mm_set_sd(last))) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let f = if f > 0.0 { f } else { 0.0 };
        if f < last { f } else { last }
    }
}

impl StaticPass<'_> {
    /// With the map the only static source: the smallest static gap (at most the `cap`) of
    /// the trajectory at `speed` along the unit-speed polyline `unit` (relative to the
    /// robot), up to and including its first contact, and the distance travelled before that
    /// contact (infinite when none). The same decisions as [`Self::evaluate`] with the map
    /// alone: contacts are decided where the per-cell bounds straddle the threshold by the
    /// exact square distance (or the last one less the distance travelled since).
    ///
    /// Poses that cannot matter are skipped: the per-cell value c lies within [-[`CLEARANCE_UNDER_CELLS`](crate::map::CLEARANCE_UNDER_CELLS), +[`CLEARANCE_OVER_CELLS`]]
    /// cells of the exact distance, which is 1-Lipschitz, so c at a pose an arc length a on
    /// is at least c - a - 1.63 cells. After a lookup that is neither a contact nor below
    /// max(smallest gap + radius, contact threshold) + [`CLEARANCE_BAND_CELLS`], the next poses within that
    /// excess can neither lower the smallest gap nor touch (each rollout step moves exactly
    /// |v| dt).
    fn map_lane(&self, table: &MapTable<'_>, unit: &[[Real; 2]], speed: Real, cap: Real) -> (Real, Real) {
        let (radius, map_bias, contact_m) = (self.radius, self.map_bias, self.contact_m);
        let contact_cell = contact_m + map_bias + radius;
        let map_band = CLEARANCE_BAND_CELLS * table.resolution_m;
        let within = self.near_contact + map_bias;
        let step_m = speed.abs() * self.dt_s;
        let per_step = 1.0 / step_m;
        // A lookup of c above this skips (c - it) / step more poses: the floor
        // max(smallest + radius, contact threshold) plus the band, plus one step.
        let skip_above = |smallest: Real| {
            let floor = smallest + radius;
            (if floor > contact_cell { floor } else { contact_cell }) + map_band + step_m
        };
        let mut smallest = cap;
        let mut above = skip_above(smallest);
        // The last exact map gap taken, and the distance travelled there.
        let mut exact_floor = (Real::NEG_INFINITY, 0.0);
        let mut k = 0;
        while let Some(&[ux, uy]) = unit.get(k) {
            let (x, y) = (speed * ux, speed * uy);
            let c = table.clearance_at(x, y) as Real;
            let mut gap = c - radius;
            if c >= contact_cell {
                if gap < smallest {
                    smallest = gap;
                    above = skip_above(smallest);
                }
                k += 1;
                if c > above {
                    // Infinite for a trajectory at rest: it skips to the end.
                    let skip = (c - above) * per_step + 1.0;
                    if skip >= (unit.len() - k) as Real {
                        break;
                    }
                    // SAFETY: `skip` is in [1, steps) (checked just above; not NaN: c > above).
                    k += unsafe { skip.to_int_unchecked::<u32>() } as usize;
                }
                continue;
            }
            // The lower bound says contact: settle it where the bounds straddle.
            let mut contact_gap = gap - map_bias;
            if contact_gap + map_band >= contact_m {
                let travelled = speed.abs() * ((k + 1) as Real * self.dt_s);
                let floor = exact_floor.0 - (travelled - exact_floor.1);
                if floor >= contact_m {
                    contact_gap = floor;
                } else if let Some(exact) = self.field.exact {
                    let e = exact.distance_m(Point2::new(self.here.x + x, self.here.y + y), within) - radius;
                    exact_floor = (e, travelled);
                    contact_gap = e;
                    gap = e;
                }
            }
            smallest = smallest.min(gap);
            if contact_gap < contact_m {
                return (smallest.min(contact_gap), speed.abs() * k as Real * self.dt_s);
            }
            above = skip_above(smallest);
            k += 1;
        }
        (smallest, Real::INFINITY)
    }

    /// The smallest static gap along one rolled-out trajectory (`poses`, relative to the
    /// robot) from pose `from` on, given the `smallest` before it (the cap at the start),
    /// up to and including its first contact, and the distance travelled before that
    /// contact (infinite when none).
    ///
    /// Each pose's gap is the smallest over the sources: the map's per-cell clearance (the
    /// exact square distance lies within [-0.92, +0.71] cells of it), the sensed points'
    /// grid (a lower bound, refined near contact by the R-tree) and the obstacles at rest.
    /// Contacts are decided on lower bounds, and exactly where the map's bounds straddle the
    /// contact threshold (the exact square distance, or the last one less the distance
    /// travelled since). Clearances are (nearly) 1-Lipschitz: after a lookup at gap g, the
    /// next one that can matter is (g - floor - slack) metres on.
    fn evaluate(&self, speed: Real, poses: &[[Real; 2]], cap: Real) -> (Real, Real) {
        // Plain comparisons: no NaN can occur here, and `f64::min` costs three more
        // instructions on the DWA's hottest loop.
        let lesser = |a: Real, b: Real| if a < b { a } else { b };
        let field = self.field;
        let radius = self.radius;
        let map_band = field.map.map_or(0.0, |m| CLEARANCE_BAND_CELLS * m.resolution_m());
        let within = self.near_contact + self.map_bias;
        let mut smallest = cap;
        let (mut next_points_m, mut next_map_m) = (0.0, 0.0);
        // The last exact map gap above the contact threshold, and where it was taken: the
        // exact distance is 1-Lipschitz, so it bounds the next poses' from below.
        let mut exact_floor = (Real::NEG_INFINITY, 0.0);
        for (k, &[x, y]) in poses.iter().enumerate() {
            let travelled = speed * (k + 1) as Real * self.dt_s;
            if travelled < next_points_m && travelled < next_map_m && self.resting.is_empty() {
                continue; // no source can come below the smallest gap yet
            }
            let q = || Point2::new(self.here.x + x, self.here.y + y);
            let mut other = Real::INFINITY;
            let points_due = travelled >= next_points_m;
            if points_due {
                other = field.points.lower_bound_m(q()) - radius;
            }
            for &(o, r) in self.resting {
                other = lesser(other, (o - q()).norm() - r - radius);
            }
            // The map's per-cell value (the clearance term's estimate) and its lower bound.
            let (mut map, mut map_lower) = (Real::INFINITY, Real::INFINITY);
            let map_due = travelled >= next_map_m;
            if let Some(table) = self.table.as_ref().filter(|_| map_due) {
                map = table.clearance_at(x, y) as Real - radius;
                map_lower = map - self.map_bias;
            }
            let mut gap = lesser(other, map);
            let mut contact_gap = lesser(other, map_lower);
            if contact_gap < self.contact_m
                && other >= self.contact_m
                && map_lower + map_band >= self.contact_m
            {
                // Only the map's lower bound says contact, and its upper bound does not.
                let floor = exact_floor.0 - (travelled - exact_floor.1);
                if floor >= self.contact_m {
                    contact_gap = lesser(other, floor);
                } else if let Some(exact) = field.exact {
                    let e = exact.distance_m(q(), within) - radius;
                    exact_floor = (e, travelled);
                    contact_gap = lesser(other, e);
                    gap = contact_gap;
                }
            }
            smallest = lesser(smallest, gap);
            if contact_gap < self.contact_m {
                return (lesser(smallest, contact_gap), speed * k as Real * self.dt_s);
            }
            // Each source is (nearly) 1-Lipschitz: it cannot lower the smallest gap, nor
            // come within contact, before the robot has moved its excess (less the slack).
            if points_due {
                next_points_m = skip_to(travelled, other, smallest.max(self.contact_m) + self.slack, speed);
            }
            if map_due {
                let floor = smallest.max(self.contact_m + self.map_bias);
                next_map_m = skip_to(travelled, map, floor + map_band, speed);
            }
        }
        (smallest, Real::INFINITY)
    }
}

/// Arc length at which a clearance source whose gap is `gap_m` at `travelled_m` can next
/// come below `floor_m` (it is 1-Lipschitz up to the slack folded into `floor_m`).
fn skip_to(travelled_m: Real, gap_m: Real, floor_m: Real, speed_mps: Real) -> Real {
    if speed_mps <= 0.0 {
        Real::INFINITY
    } else if gap_m > floor_m {
        travelled_m + (gap_m - floor_m)
    } else {
        travelled_m
    }
}

/// atan2(y, x) for y >= 0, in [0, pi], to within 2e-5 rad (a degree-11 odd minimax
/// polynomial on [0, 1] after folding by symmetry): the heading term of every sampled
/// trajectory, where libm's `atan2` was a tenth of a control step.
fn angle_of(y: Real, x: Real) -> Real {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        return 0.0;
    }
    let a = num / den;
    let s = a * a;
    let mut r = a
        * (0.99997726
            + s * (-0.33262347 + s * (0.19354346 + s * (-0.11643287 + s * (0.05265332 + s * -0.01172120)))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 { PI - r } else { r }
}

/// The signed angle from the unit vector `h` to `to`, in [-pi, pi] (counter-clockwise
/// positive), by [`angle_of`].
fn signed_angle(h: Vector2, to: Vector2) -> Real {
    let a = angle_of(h.perp(&to).abs(), h.dot(&to));
    if h.perp(&to) < 0.0 { -a } else { a }
}

/// The heading term's error of one arc, in [0, pi]: the angle between the end heading and
/// the direction from the end to the goal (`end_err`, signed, the paper's equation 15),
/// taken the way round the robot would turn. The arc turns by `turn_rad` (w times the
/// horizon, unwrapped), so the goal's direction relative to the present heading is
/// `turn_rad + end_err` up to whole turns; the representative nearest `goal_bearing` (the
/// goal's direction from the robot now, relative to its heading) is the one the robot
/// turns towards, and the error is how far the arc's turn misses it, capped at pi.
///
/// Departure from the paper (README, simulator section): equation 15 wraps the end heading,
/// so a 3 s arc at 1.5 rad/s (258 degrees) that turns the long way round, or circles a close
/// local goal and comes back facing it, scores as well as the short turn; robots of the
/// simulator then turned up to 320 degrees the long way round to face a path 140 degrees
/// away. For an arc that
/// turns less than pi past the goal's direction this is equation 15's angle exactly.
fn unwrapped_heading_error(turn_rad: Real, end_err: Real, goal_bearing: Real) -> Real {
    use std::f64::consts::{PI, TAU};
    let miss = goal_bearing - (turn_rad + end_err);
    if miss.abs() <= PI {
        // Most arcs: no whole turn between them and the goal (and no rounding call).
        return end_err.abs().min(PI);
    }
    let k = (miss / TAU).round();
    (end_err + k * TAU).abs().min(PI)
}

/// Samples [lo, hi]: evenly with `n` samples, or at `resolution` steps (at most `n`), both
/// ends included; with `with_zero`, 0 is added when it lies strictly inside.
fn sample_axis(lo: Real, hi: Real, n: usize, resolution: Option<Real>, with_zero: bool) -> Vec<Real> {
    if hi - lo < 1e-9 {
        return vec![lo];
    }
    let count = match resolution {
        Some(r) if r > 0.0 => (((hi - lo) / r).floor() as usize + 1).clamp(2, n.max(2)),
        _ => n.max(2),
    };
    let mut out: Vec<Real> = (0..count).map(|i| lo + (hi - lo) * i as Real / (count - 1) as Real).collect();
    if with_zero && lo < 0.0 && hi > 0.0 && out.iter().all(|x| x.abs() > 1e-9) {
        out.push(0.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::CLEARANCE_UNDER_CELLS;

    /// The heading error is the paper's end-heading angle for arcs that turn less than pi
    /// past the goal's direction, and pi (the worst) for arcs that turn further, however
    /// their end heading wraps round.
    #[test]
    fn heading_error_counts_the_turn_the_long_way_round() {
        use std::f64::consts::PI;
        let wrap = |a: Real| (a + PI).rem_euclid(2.0 * PI) - PI;
        for i in 0..=40 {
            for j in 0..=60 {
                let bearing = -3.1 + 6.2 * i as Real / 40.0;
                let turn = -4.5 + 9.0 * j as Real / 60.0;
                // A robot turning on the spot: the goal's direction from the end is the
                // bearing less the turn.
                let got = unwrapped_heading_error(turn, wrap(bearing - turn), bearing);
                let want = (bearing - turn).abs().min(PI);
                assert!((got - want).abs() < 1e-9, "bearing {bearing} turn {turn}: {got} vs {want}");
                if (bearing - turn).abs() <= PI {
                    assert!((got - wrap(bearing - turn).abs()).abs() < 1e-9);
                }
            }
        }
    }

    /// A robot already turning hard to the right with the goal 100 degrees to its left: every
    /// 3 s arc of the window turns the long way round (189 to 258 degrees), and the fastest
    /// ends facing the goal. Equation 15's wrapped angle would score that arc nearly best;
    /// here every such arc scores the worst heading.
    #[test]
    fn arcs_that_turn_the_long_way_round_score_the_worst_heading() {
        use std::f64::consts::PI;
        let limits = RobotLimits::default();
        let mut planner = DwaPlanner::new(DwaParams::default(), limits);
        let points = PointIndex::default();
        let path = PathWindow::default();
        let goal_dir = 100f64.to_radians();
        let query = DwaQuery {
            pose: Pose::new(0.0, 0.0, 0.0),
            velocity: VelocityCommand { v_mps: 0.0, w_radps: -1.4 },
            dt_s: 0.1,
            local_goal: Point2::new(5.0 * goal_dir.cos(), 5.0 * goal_dir.sin()),
            path: &path,
            speed_cap_mps: None,
            dynamic_gap_m: 0.3,
            path_weight_scale: 1.0,
        };
        let field = ObstacleField { map: None, exact: None, points: &points, moving: &[] };
        planner.plan(&query, &field);
        let fastest = planner
            .candidates
            .iter()
            .filter(|c| c.v.abs() < 0.06)
            .min_by(|a, b| a.w.total_cmp(&b.w))
            .unwrap();
        let end_dir = fastest.w * 3.0;
        let wrapped = (end_dir - goal_dir + PI).rem_euclid(2.0 * PI) - PI;
        assert!(wrapped.abs() < 10f64.to_radians(), "the fastest arc ends facing the goal");
        for c in &planner.candidates {
            assert!(c.w < -1.0, "{c:?}");
            assert!(c.heading < 1e-6, "a long-way arc scores {} (w {}, v {})", c.heading, c.w, c.v);
        }
    }

    #[test]
    fn axis_sampling_includes_ends_and_zero() {
        let s = sample_axis(-1.0, 1.0, 4, None, true);
        assert_eq!(s.len(), 5);
        assert!((s[0] + 1.0).abs() < 1e-12 && (s[3] - 1.0).abs() < 1e-12);
        assert!(s.iter().any(|x| x.abs() < 1e-12));
        let r = sample_axis(0.0, 0.04, 100, Some(0.01), false);
        assert_eq!(r.len(), 5);
    }

    #[test]
    fn empty_intersection_brakes_as_hard_as_possible() {
        let limits = RobotLimits::paper();
        let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 2.0, w_radps: 0.0 }, 0.1);
        assert!((w.v_min_mps - 1.98).abs() < 1e-9 && (w.v_max_mps - 1.98).abs() < 1e-9);
    }

    #[test]
    fn point_index_lower_bound_and_refinement() {
        let pts: Vec<Point2> = (0..50).map(|i| Point2::new(1.0 + 0.013 * i as Real, 0.37)).collect();
        let index = PointIndex::new(&pts, Point2::origin(), 2.0, 1.0, 0.05, 0.3);
        for i in 0..200 {
            let q = Point2::new(-0.5 + 0.0125 * i as Real, 0.1 + 0.003 * i as Real);
            let exact = index.exact_distance_m(q);
            let got = index.distance_m(q);
            assert!(got <= exact.min(1.0) + 1e-9, "{q:?}: {got} > {exact}");
            assert!(got >= exact.min(1.0) - 2.9 * 0.05, "{q:?}: {got} << {exact}");
            assert_eq!(got < 0.3, exact < 0.3, "{q:?}: {got} vs {exact}");
        }
    }

    /// On a coarse map the per-cell bounds straddle the contact threshold along a wall:
    /// contacts must still be decided exactly, and the reported gap must be the exact one
    /// within the per-cell value's error ([-0.71, +0.92] cells). Both static passes: the
    /// map-only lane (no sensed points) and the general one (a sensed point, 2 m behind the
    /// robot, too far to matter but enough to select it).
    #[test]
    fn contacts_along_a_wall_are_decided_exactly() {
        let mut rows = vec!["..............."; 6];
        rows[3] = "###############"; // a wall across the map
        let grid = OccupancyGrid::from_ascii(&rows, 1.0);
        let clearance = ClearanceMap::new(&grid, false);
        let exact = SquareDistance::new(&grid, &clearance, false);
        let limits = RobotLimits::default();
        let mut planner = DwaPlanner::new(DwaParams::default(), limits);
        let path = PathWindow::default();
        for (gap_m, with_point) in [0.05, 0.1, 0.3].into_iter().flat_map(|g| [(g, false), (g, true)]) {
            // Drive along +x below the wall, `gap_m` from its surface.
            let (lo, _) = grid.bounds();
            let wall = (0..grid.height())
                .find(|&y| grid.is_blocked(crate::map::Cell::new(0, y as i32), false))
                .unwrap();
            let surface = lo.y + wall as Real;
            let pose = Pose::new(2.0, surface - limits.radius_m - gap_m, 0.0);
            let behind = [Point2::new(pose.x - 2.0, pose.y)];
            let points = if with_point {
                PointIndex::new(&behind, pose.position(), 3.0, 1.0, 0.05, 0.5)
            } else {
                PointIndex::default()
            };
            assert_eq!(points.is_empty(), !with_point);
            let query = DwaQuery {
                pose,
                velocity: VelocityCommand { v_mps: 0.3, w_radps: 0.0 },
                dt_s: 0.1,
                local_goal: Point2::new(12.0, pose.y),
                path: &path,
                speed_cap_mps: None,
                dynamic_gap_m: 0.3,
                path_weight_scale: 1.0,
            };
            let field =
                ObstacleField { map: Some(&clearance), exact: Some(&exact), points: &points, moving: &[] };
            let choice = planner.plan(&query, &field);
            assert!(choice.safe, "gap {gap_m}, point {with_point}: {choice:?}");
            // Roll the chosen command out and take the exact smallest gap.
            let (v, w) = (choice.command.v_mps, choice.command.w_radps);
            let (mut x, mut y, mut th) = (pose.x, pose.y, pose.theta);
            let mut smallest = DwaParams::default().clearance_cap_m;
            for _ in 0..30 {
                x += v * th.cos() * 0.1;
                y += v * th.sin() * 0.1;
                th += w * 0.1;
                smallest = smallest.min(exact.distance_m(Point2::new(x, y), 10.0) - limits.radius_m);
            }
            assert!(
                smallest >= DwaParams::default().static_margin_m,
                "gap {gap_m}, point {with_point}: touches ({smallest})"
            );
            let error = choice.static_gap_m - smallest;
            assert!(
                (-CLEARANCE_UNDER_CELLS..=CLEARANCE_OVER_CELLS).contains(&error),
                "gap {gap_m}, point {with_point}: {} vs {smallest}",
                choice.static_gap_m
            );
        }
    }

    /// The points kept for a box give every point of the box the full window's answer
    /// (the first nearest point), on windows with uneven spacing, hairpins and repeats; so
    /// do those kept, from them, for a box inside it.
    #[test]
    fn path_points_kept_for_a_box_give_the_same_nearest() {
        let mut rng = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as Real / (1u64 << 53) as Real
        };
        let (mut kept, mut kept_s) = (Vec::new(), Vec::new());
        let (mut inner, mut inner_s) = (Vec::new(), Vec::new());
        for case in 0..300 {
            let mut window = PathWindow::default();
            let (mut q, mut s, mut heading) = (Point2::new(0.0, 0.0), 0.0, 0.0);
            for _ in 0..(1 + case % 60) {
                window.points.push(q);
                window.s_m.push(s);
                let step = if case % 7 == 0 { 0.0 } else { 0.02 + 0.08 * uniform() };
                heading += if case % 5 == 0 { 0.5 } else { 0.3 * (uniform() - 0.5) };
                q += Vector2::new(heading.cos(), heading.sin()) * step;
                s += step;
            }
            let lo = Point2::new(4.0 * uniform() - 1.0, 4.0 * uniform() - 2.0);
            let hi = lo + Vector2::new(uniform(), 0.5 * uniform()) * if case % 3 == 0 { 0.0 } else { 1.0 };
            window.candidates_for_box(lo, hi, &mut kept, &mut kept_s);
            assert!(!kept.is_empty() && kept.len() <= window.points.len());
            // A box inside, its points picked from those kept for the outer one.
            let (a, b) = (uniform(), uniform());
            let inner_lo = Point2::new(lo.x + (hi.x - lo.x) * a * 0.5, lo.y + (hi.y - lo.y) * b * 0.5);
            let inner_hi = Point2::new(hi.x - (hi.x - lo.x) * b * 0.5, hi.y - (hi.y - lo.y) * a * 0.5);
            keep_for_box(&kept, &kept_s, inner_lo, inner_hi, &mut inner, &mut inner_s);
            for _ in 0..30 {
                let p = Point2::new(lo.x + (hi.x - lo.x) * uniform(), lo.y + (hi.y - lo.y) * uniform());
                assert_eq!(window.nearest(p), nearest_of(&kept, &kept_s, p), "case {case}, {p:?}");
                let (u, v) = (uniform(), uniform());
                let p = Point2::new(
                    inner_lo.x + (inner_hi.x - inner_lo.x) * u,
                    inner_lo.y + (inner_hi.y - inner_lo.y) * v,
                );
                assert_eq!(window.nearest(p), nearest_of(&inner, &inner_s, p), "case {case}, inner {p:?}");
            }
        }
    }

    /// The map-only pass (`StaticPass::map_lane`, with its skips) and the pose-by-pose pass
    /// (`StaticPass::evaluate`, its own skips) are two implementations of
    /// one rule: on random maps (0.05 m cells, and a 1 m map on its 0.1 m local clearance),
    /// random poses and fans of arcs, each trajectory's smallest gap and first-contact
    /// distance must agree exactly.
    #[test]
    fn map_only_lanes_agree_with_the_pose_by_pose_pass() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let params = DwaParams::default();
        let radius = RobotLimits::default().radius_m;
        let (dt, steps, cap) = (params.sim_step_s, params.steps(), params.clearance_cap_m);
        let mut compared = (0, 0);
        for round in 0..12 {
            let coarse = round % 3 == 2;
            let (cells, res) = if coarse { (12, 1.0) } else { (120, 0.05) };
            let mut grid = OccupancyGrid::free(cells, cells, res, Point2::origin());
            for _ in 0..(if coarse { 10 } else { 14 }) {
                let (x, y) = (rng.random_range(0..cells as i32), rng.random_range(0..cells as i32));
                let (w, h) = (rng.random_range(1..cells as i32 / 4), rng.random_range(1..cells as i32 / 4));
                for cy in y..(y + h) {
                    for cx in x..(x + w) {
                        grid.set(crate::map::Cell::new(cx, cy), crate::map::CellState::Occupied);
                    }
                }
            }
            let exact = SquareDistance::new(&grid, &ClearanceMap::new(&grid, false), false);
            let map = crate::plan::PlanningMap::new(grid.clone());
            let clearance = map.local_clearance(false);
            let points = PointIndex::default();
            let field =
                ObstacleField { map: Some(clearance), exact: Some(&exact), points: &points, moving: &[] };
            let side = cells as Real * res;
            for _ in 0..40 {
                let here = Point2::new(rng.random_range(0.5..side - 0.5), rng.random_range(0.5..side - 0.5));
                if exact.distance_m(here, 1.0) < radius + 0.05 {
                    continue;
                }
                let slack = 1.5 * params.point_grid_resolution_m.max(clearance.resolution_m());
                let statics = StaticPass {
                    field: &field,
                    table: Some(MapTable::new(clearance, here)),
                    resting: &[],
                    here,
                    radius,
                    slack,
                    map_bias: CLEARANCE_OVER_CELLS * clearance.resolution_m(),
                    near_contact: radius + params.static_margin_m + 2.0 * slack,
                    contact_m: params.static_margin_m,
                    dt_s: dt,
                };
                let theta: Real = rng.random_range(-3.0..3.0);
                let w: Real = rng.random_range(-1.0..1.0);
                let (mut x, mut y, mut th) = (0.0, 0.0, theta);
                let unit: Vec<[Real; 2]> = (0..steps)
                    .map(|_| {
                        (x, y, th) = (x + th.cos() * dt, y + th.sin() * dt, th + w * dt);
                        [x, y]
                    })
                    .collect();
                let table = statics.table.as_ref().unwrap();
                for v in (0..20).map(|j| -0.1 + 0.06 * j as Real) {
                    let poses: Vec<[Real; 2]> = unit.iter().map(|&[x, y]| [v * x, v * y]).collect();
                    let by_pose = statics.evaluate(v.abs(), &poses, cap);
                    let by_lane = statics.map_lane(table, &unit, v, cap);
                    assert_eq!(by_lane, by_pose, "round {round}, {here:?}, v {v}, w {w}");
                    compared.0 += 1;
                    compared.1 += usize::from(by_pose.1.is_finite());
                }
            }
        }
        // Enough of both kinds to mean something.
        assert!(compared.0 > 3000 && compared.1 > 300, "{compared:?}");
    }

    #[test]
    fn angle_of_is_atan2_on_the_upper_half_plane() {
        let mut worst: Real = 0.0;
        for i in 0..=20_000 {
            let t = std::f64::consts::PI * i as Real / 20_000.0;
            for r in [1e-3, 1.0, 250.0] {
                let (y, x) = (r * t.sin(), r * t.cos());
                worst = worst.max((angle_of(y.abs(), x) - y.abs().atan2(x)).abs());
            }
        }
        assert!(worst < 2e-5, "{worst}");
        assert_eq!(angle_of(0.0, 0.0), 0.0);
    }
}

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
//! [`DwaPlanner::plan`] is a pipeline of named stages over one scratch struct that owns
//! every reusable buffer: the window, the sampled velocities, the moving obstacles sorted
//! from those at rest, per yaw rate the rollout and the static check of each speed
//! (`statics`), the moving obstacles (`moving`), the score terms, their normalisation and
//! the choice (`score`). The only `unsafe` code is in `fast`, behind safe wrappers.
//!
//! Cost of one [`DwaPlanner::plan`]: O(samples x steps x (1 + nearby moving obstacles)),
//! with no allocation once the buffers have grown.

mod fast;
mod heading;
mod moving;
mod path;
mod points;
mod rollout;
mod score;
mod statics;
#[cfg(test)]
mod tests;
mod window;

pub use moving::MovingObstacle;
pub use path::PathWindow;
pub use points::PointIndex;
pub use window::{DynamicWindow, is_admissible};

use super::{RobotLimits, VelocityCommand};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::map::{ClearanceMap, SquareDistance};
use moving::DynamicGaps;
use path::PathCandidates;
use rollout::PosesByStep;
use statics::StaticPass;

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
    /// per-cell clearance less [`CLEARANCE_OVER_CELLS`](crate::map::CLEARANCE_OVER_CELLS) is used there too.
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

/// One sampled trajectory and what the stages found out about it.
#[derive(Clone, Copy, Debug, Default)]
struct Candidate {
    /// Speed, m/s.
    v: Real,
    /// Yaw rate, rad/s.
    w: Real,
    /// The last rolled-out pose, relative to the robot, metres.
    end: Vector2,
    /// Smallest static surface gap up to the first contact, metres (capped).
    static_gap: Real,
    /// Smallest predicted surface gap to moving obstacles, metres (capped).
    dynamic_gap: Real,
    /// Equation 13 (and the escape rule of a robot inside the margin).
    admissible: bool,
    /// The heading term: 180 minus the heading error, degrees.
    heading: Real,
    /// The path-distance cap less the end's distance to the path, metres.
    path_closeness: Real,
    /// The arc length along the global path of the point nearest the end, metres.
    progress: Real,
}

/// Every buffer [`DwaPlanner::plan`] reuses from one call to the next. The stages borrow
/// disjoint fields; the buffers only grow, so a step allocates nothing once they have grown.
#[derive(Clone, Debug, Default)]
struct Scratch {
    /// The sampled speeds, m/s.
    vs: Vec<Real>,
    /// The sampled yaw rates, rad/s.
    ws: Vec<Real>,
    /// The moving obstacles that can come near within the horizon.
    moving: Vec<MovingObstacle>,
    /// The obstacles at rest that can matter (centre, radius in metres): static ones.
    resting: Vec<(Point2, Real)>,
    /// One yaw rate's rollout at unit speed, relative to the robot, by step.
    unit: Vec<[Real; 2]>,
    /// Every trajectory's poses by step (only with moving obstacles).
    by_step: PosesByStep,
    /// The unit heading at the end of each yaw rate's trajectories.
    end_headings: Vec<Vector2>,
    /// Each trajectory's smallest predicted gap to the moving obstacles.
    dynamic: DynamicGaps,
    /// The path points that can be nearest to the trajectories' ends.
    path: PathCandidates,
    /// The sampled trajectories, yaw rate by yaw rate, speed by speed.
    candidates: Vec<Candidate>,
}

/// The DWA evaluator with its reusable buffers.
#[derive(Clone, Debug)]
pub struct DwaPlanner {
    params: DwaParams,
    limits: RobotLimits,
    scratch: Scratch,
}

impl DwaPlanner {
    /// A planner for these parameters and limits.
    pub fn new(params: DwaParams, limits: RobotLimits) -> Self {
        Self { params, limits, scratch: Scratch::default() }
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
        let (params, limits, s) = (&self.params, &self.limits, &mut self.scratch);
        let window = DynamicWindow::new(limits, query.velocity, query.dt_s);
        window::sample_velocities(params, &window, query.speed_cap_mps, &mut s.vs, &mut s.ws);
        moving::sort_out(params, limits, query, field.moving, &mut s.moving, &mut s.resting);
        roll_out_and_check_static(params, limits, query, field, s);
        let here = query.pose.position();
        moving::predict_gaps(params, limits, here, &s.vs, &s.moving, &s.by_step, &mut s.dynamic);
        let nv = s.vs.len();
        score::score_terms(
            params,
            query,
            &s.end_headings,
            &s.dynamic.gap_m,
            nv,
            &mut s.path,
            &mut s.candidates,
        );
        score::choose(params, limits, query, window, &s.candidates)
    }
}

/// The rollout and the static check, one yaw rate at a time: the unit-speed polyline of the
/// yaw rate, every speed's poses (that polyline scaled) stored by step when there are moving
/// obstacles, and each speed's static check against the map, the sensed points and the
/// obstacles at rest, into `scratch.candidates`. (Without moving obstacles a step touches a
/// few kilobytes, not the 8 bytes x samples x steps of the full rollout: hundreds of robot
/// sessions take turns on the same cores.)
fn roll_out_and_check_static(
    params: &DwaParams,
    limits: &RobotLimits,
    query: &DwaQuery<'_>,
    field: &ObstacleField<'_>,
    scratch: &mut Scratch,
) {
    let steps = params.steps();
    let statics = StaticPass::new(params, limits, field, &scratch.resting, query.pose.position());
    let (vs, nv) = (&scratch.vs, scratch.vs.len());
    let by_step = !scratch.moving.is_empty();
    scratch.by_step.reset(nv * scratch.ws.len(), steps, by_step);
    scratch.end_headings.clear();
    scratch.candidates.clear();
    let heading = Vector2::new(query.pose.theta.cos(), query.pose.theta.sin());
    for (wi, &w) in scratch.ws.iter().enumerate() {
        let end_heading = rollout::roll_out_unit(heading, w, params.sim_step_s, steps, &mut scratch.unit);
        scratch.end_headings.push(end_heading);
        if by_step {
            scratch.by_step.store(&scratch.unit, vs, wi * nv);
        }
        statics.check_lane(&scratch.unit, w, vs, &mut scratch.candidates);
    }
}

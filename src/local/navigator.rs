//! The fusion controller of the paper's section 4: the improved A* path is the global plan,
//! the DWA of section 3 drives towards a look-ahead point on it, and the safety-distance
//! behaviours of section 3.5.1 (wait, follow, avoid; and evade, reported as its own mode)
//! handle moving obstacles.
//!
//! Beyond the paper (docs/paper.md, section 2.5, lists these departures): velocities of tracks are estimated by a
//! filtered finite difference; waiting is chosen only for an obstacle whose predicted track
//! leaves the path corridor, or crosses it without reaching the robot (one coming head-on
//! along the path is evaded instead, one that reaches the robot is avoided), or for one
//! that would reach the robot where it stops but passes it at d once the robot has backed
//! off straight for a few seconds (the "back off", checked against every track's
//! prediction; then the robot turns by nothing instead of swerving); sensed
//! static points that block the path ahead trigger a global replan on the map plus those
//! points; a robot that makes no progress rotates, backs off and replans (`recover`).

use std::collections::HashMap;
use std::sync::Arc;

use super::dwa::{
    DwaParams, DwaPlanner, DwaQuery, DynamicWindow, MovingObstacle, ObstacleField, PathWindow, PointIndex,
};
use super::{
    Controller, DwaSummary, Goal, Mode, Observation, PendingSearch, RobotLimits, StepOutput, StepProgress,
    TrackObservation, VelocityCommand,
};
use crate::geom::{Point2, Pose, Real, Vector2, normalize_angle};
use crate::map::{CLEARANCE_BAND_CELLS, CLEARANCE_OVER_CELLS, Cell, CellState};
use crate::plan::{PlanError, PlanLimits, PlanRequest, PlannerKind, PlanningMap, SmoothOptions, plan};

/// The safety-distance behaviours of section 3.5.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BehaviourParams {
    /// Whether the behaviours run; `false` is the "classic" controller: plain DWA on the
    /// same global path with the same constant-velocity prediction of the tracks, keeping
    /// only the static margin from them (no safety distance, no wait, follow or evade;
    /// see [`Self::classic_keeps_d`]).
    pub enabled: bool,
    /// The safety distance d: the surface gap kept to moving obstacles, metres.
    pub safety_distance_m: Real,
    /// With the behaviours off, the DWA still keeps d (instead of only its static margin)
    /// from the moving obstacles' predictions: classic at the same safety distance, the
    /// ablation of the behaviours alone (`sim --controller classic --safety-distance M`).
    pub classic_keeps_d: bool,
    /// Below this angle between obstacle motion and path direction the robot follows, degrees.
    pub follow_angle_deg: Real,
    /// Above this angle the robot waits (or evades a head-on obstacle), degrees.
    pub wait_angle_deg: Real,
    /// Hysteresis on both angles, degrees: a track keeps its class until the angle passes
    /// the threshold by this much.
    pub angle_hysteresis_deg: Real,
    /// A track engages the behaviours when its gap is below d + the robot's stopping
    /// distance + this, metres.
    pub engage_margin_m: Real,
    /// An engaged track is released only beyond the engage distance + this, metres.
    pub release_margin_m: Real,
    /// Tracks slower than this count as at rest, m/s.
    pub min_track_speed_mps: Real,
    /// How far ahead a track's predicted motion is checked against the path corridor, seconds.
    pub conflict_horizon_s: Real,
    /// How far ahead a conflicting track is predicted to see whether it clears the
    /// corridor sideways (wait) or not (evade), seconds.
    pub clear_horizon_s: Real,
    /// The engage distance grows by the closing speed times this, seconds.
    pub lead_time_s: Real,
    /// Extra lateral room beyond d when passing an oncoming obstacle, metres.
    pub evade_extra_m: Real,
    /// After passing an oncoming obstacle the robot returns to the path along a reference
    /// that comes back from its offset on a cosine ramp this long, where that is all free
    /// (0: straight for the look-ahead point), metres.
    pub return_ramp_m: Real,
    /// Following aims at a gap of d plus this (or plus [`Self::follow_headway_s`] times the
    /// leader's speed, if more), so a leader that stops or turns back leaves room to react,
    /// metres.
    pub follow_extra_gap_m: Real,
    /// The time headway of following, as in adaptive cruise control: the gap beyond d is
    /// at least the leader's speed times this, so a leader that turns back and walks at the
    /// robot takes about this long to come within d of it, seconds.
    pub follow_headway_s: Real,
    /// Gain of the follow speed cap on the gap error, 1/s.
    pub follow_gain_per_s: Real,
    /// Smallest time a behaviour mode is held before going back to `track`, seconds.
    pub min_dwell_s: Real,
    /// Longest wait before the robot tries to go round, seconds.
    pub max_wait_s: Real,
    /// Longest straight back-off at the lowest (negative) speed that makes waiting keep d
    /// from a track that would reach the robot's stopping point (0: never back off; then
    /// such a track is evaded or avoided), seconds.
    pub max_back_off_s: Real,
    /// The back-offs tried are multiples of this, seconds.
    pub back_off_step_s: Real,
    /// Margin beyond d that waiting (after a back-off) must keep in the prediction, metres.
    pub back_off_margin_m: Real,
    /// Gain of the velocity estimate's low-pass filter (1 = raw finite differences).
    pub velocity_filter_gain: Real,
    /// Tracks unseen for this long are forgotten, seconds.
    pub track_timeout_s: Real,
    /// Most tracks remembered at once: beyond it the longest unseen are forgotten first
    /// (so a stream of fresh ids cannot grow the per-step work without bound).
    pub max_tracks: usize,
}

impl Default for BehaviourParams {
    fn default() -> Self {
        Self {
            enabled: true,
            safety_distance_m: 0.3,
            classic_keeps_d: false,
            follow_angle_deg: 15.0,
            wait_angle_deg: 45.0,
            angle_hysteresis_deg: 5.0,
            engage_margin_m: 0.6,
            release_margin_m: 0.3,
            min_track_speed_mps: 0.05,
            conflict_horizon_s: 4.0,
            clear_horizon_s: 15.0,
            lead_time_s: 3.0,
            evade_extra_m: 0.25,
            return_ramp_m: 6.0,
            follow_extra_gap_m: 0.8,
            follow_headway_s: 3.0,
            follow_gain_per_s: 0.8,
            min_dwell_s: 0.5,
            max_wait_s: 20.0,
            max_back_off_s: 6.0,
            back_off_step_s: 0.5,
            back_off_margin_m: 0.05,
            velocity_filter_gain: 0.5,
            track_timeout_s: 1.0,
            max_tracks: 256,
        }
    }
}

/// Global replanning around sensed static obstacles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplanParams {
    /// Whether the controller replans at all.
    pub enabled: bool,
    /// Fewest seconds between two replans.
    pub cooldown_s: Real,
    /// Sensed points are remembered (for replanning) this long, seconds.
    pub point_memory_s: Real,
    /// Replan when the robot is farther than this from the path, metres.
    pub max_path_deviation_m: Real,
}

impl Default for ReplanParams {
    fn default() -> Self {
        Self { enabled: true, cooldown_s: 2.0, point_memory_s: 30.0, max_path_deviation_m: 2.0 }
    }
}

/// Stuck detection and recovery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecoveryParams {
    /// Whether the controller recovers (else it keeps trying).
    pub enabled: bool,
    /// Stuck when the progress along the path stays under `stuck_progress_m` this long, seconds.
    pub stuck_window_s: Real,
    /// Progress that counts, metres.
    pub stuck_progress_m: Real,
    /// Longest rotation in place, seconds.
    pub rotate_s: Real,
    /// Back-off duration at the lowest (negative) speed, seconds.
    pub back_off_s: Real,
    /// Recoveries without progress before the controller gives up (`failed`).
    pub max_recoveries: usize,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            enabled: true,
            stuck_window_s: 6.0,
            stuck_progress_m: 0.15,
            rotate_s: 3.0,
            back_off_s: 1.0,
            max_recoveries: 6,
        }
    }
}

/// Everything the navigator needs besides the map, start and goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavigatorConfig {
    /// Kinematic limits.
    pub robot: RobotLimits,
    /// DWA sampling and weights.
    pub dwa: DwaParams,
    /// Safety-distance behaviours.
    pub behaviours: BehaviourParams,
    /// Which global planner.
    pub planner: PlannerKind,
    /// Arrival when the robot centre is this close to the goal, metres.
    pub arrival_tolerance_m: Real,
    /// Arrival also needs the heading within this of the goal's, when the goal has one, rad.
    pub arrival_heading_tolerance_rad: Option<Real>,
    /// Distance of the local goal ahead of the robot's projection on the path, metres.
    pub lookahead_m: Real,
    /// Extra clearance the global planner keeps beyond the robot radius, metres.
    pub plan_margin_m: Real,
    /// Largest curvature of the smoothed global path, 1/m.
    pub max_curvature_per_m: Real,
    /// Whether unknown map cells are traversable for the global planner.
    pub unknown_is_free: bool,
    /// Bounds on every global search: the first plan, new goals and replans (none by
    /// default; the service sets its own).
    pub plan_limits: PlanLimits,
    /// Replanning.
    pub replan: ReplanParams,
    /// Recovery.
    pub recovery: RecoveryParams,
    /// On a new path the robot first turns on the spot towards it when its heading is off
    /// the direction to the local goal by more than this, until it is within
    /// [`ALIGNED_RAD`] (`None`: it sets off along the DWA's arcs at once), rad.
    pub align_heading_rad: Option<Real>,
}

/// The heading error at which turning on the spot towards a new path ends, rad (10 deg).
pub const ALIGNED_RAD: Real = 0.175;

impl Default for NavigatorConfig {
    /// A small indoor robot ([`RobotLimits::default`]) with the real-robot DWA preset.
    fn default() -> Self {
        Self {
            robot: RobotLimits::default(),
            dwa: DwaParams::default(),
            behaviours: BehaviourParams::default(),
            planner: PlannerKind::Improved,
            arrival_tolerance_m: 0.15,
            arrival_heading_tolerance_rad: Some(0.2),
            lookahead_m: 1.0,
            plan_margin_m: 0.15,
            max_curvature_per_m: 2.0,
            unknown_is_free: false,
            plan_limits: PlanLimits::default(),
            replan: ReplanParams::default(),
            recovery: RecoveryParams::default(),
            align_heading_rad: Some(std::f64::consts::FRAC_PI_4),
        }
    }
}

impl NavigatorConfig {
    /// The section 5.2 robot and DWA figures (docs/paper.md, section 2.4), with the behaviours on.
    pub fn paper() -> Self {
        Self {
            robot: RobotLimits::paper(),
            dwa: DwaParams::paper(),
            arrival_tolerance_m: 0.3,
            lookahead_m: 1.5,
            max_curvature_per_m: 1.0,
            ..Self::default()
        }
    }

    /// The same configuration with the safety-distance behaviours off: the classic DWA.
    pub fn classic(mut self) -> Self {
        self.behaviours.enabled = false;
        self
    }
}

/// Most samples a control step takes along one stretch of path or one sideways shift
/// (0.05-0.2 m apart: 500 m and more): a bound on loops whose count follows from input
/// distances, far above what a legal step needs (a look-ahead and a DWA reach of metres).
const MAX_PATH_SAMPLES: usize = 10_000;

/// Most samples along one line of sight (0.05 m apart: 500 m), whatever the distance
/// between the robot and its target.
const MAX_SIGHT_SAMPLES: usize = 10_000;

/// The global path with its arc lengths.
#[derive(Clone, Debug, Default)]
struct GlobalPath {
    points: Vec<Point2>,
    s_m: Vec<Real>,
}

impl GlobalPath {
    fn new(points: Vec<Point2>) -> Self {
        let mut s_m = Vec::with_capacity(points.len());
        let mut s = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                s += (p - points[i - 1]).norm();
            }
            s_m.push(s);
        }
        Self { points, s_m }
    }

    fn length_m(&self) -> Real {
        self.s_m.last().copied().unwrap_or(0.0)
    }

    /// Nearest point of the path to `p` among segments overlapping [s_lo, s_hi]:
    /// (arc length, distance).
    fn project(&self, p: Point2, s_lo: Real, s_hi: Real) -> (Real, Real) {
        if self.points.len() < 2 {
            return (0.0, self.points.first().map_or(Real::INFINITY, |q| (q - p).norm()));
        }
        let start = self.s_m.partition_point(|&s| s < s_lo).saturating_sub(1);
        let mut best = (0.0, Real::INFINITY);
        for i in start..self.points.len() - 1 {
            if self.s_m[i] > s_hi {
                break;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 1e-18 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let d = (a + ab * t - p).norm();
            if d < best.1 {
                best = (self.s_m[i] + t * len2.sqrt(), d);
            }
        }
        best
    }

    fn point_at(&self, s: Real) -> Point2 {
        let Some(&last) = self.points.last() else { return Point2::origin() };
        if s >= self.length_m() {
            return last;
        }
        let i = self.s_m.partition_point(|&x| x <= s).clamp(1, self.points.len() - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = self.s_m[i] - self.s_m[i - 1];
        if seg < 1e-12 {
            return a;
        }
        a + (b - a) * ((s - self.s_m[i - 1]) / seg).clamp(0.0, 1.0)
    }

    /// Unit tangent at arc length `s` (zero for a degenerate path).
    fn tangent_at(&self, s: Real) -> Vector2 {
        let a = self.point_at((s - 0.1).max(0.0));
        let b = self.point_at((s + 0.1).min(self.length_m()));
        let d = b - a;
        if d.norm() > 1e-9 { d / d.norm() } else { Vector2::zeros() }
    }
}

/// The class a track is in, for hysteresis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TrackClass {
    Follow,
    Wait,
    Evade,
    Avoid,
}

#[derive(Clone, Debug)]
struct TrackState {
    position: Point2,
    velocity: Vector2,
    radius_m: Real,
    last_seen_s: Real,
    observations: usize,
    class: Option<TrackClass>,
    evade_side: Option<Real>,
    trailed: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum RecoveryPhase {
    Rotate { until_s: Real },
    BackOff { until_s: Real },
}

/// What the behaviours decide for one step.
#[derive(Clone, Copy, Debug)]
struct Decision {
    mode: Mode,
    speed_cap_mps: Option<Real>,
    path_weight_scale: Real,
    /// A local goal that replaces the look-ahead point (passing an oncoming obstacle).
    local_goal: Option<Point2>,
    /// Waiting needs room first: back off straight at the lowest (negative) speed.
    back_off: bool,
    /// Step aside to this point beside the path and stand there
    /// ([`Navigator::step_aside_target`]).
    step_aside: Option<Point2>,
}

/// The way back to the path after a pass: the reference path (local goal and path terms)
/// shifted sideways by `offset_m` at `from_s` (where the pass ended, arc length of the
/// global path), back on the path `ramp_m` later along a cosine ramp.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Return {
    /// Signed (left positive) offset where the ramp starts, metres.
    offset_m: Real,
    from_s: Real,
    ramp_m: Real,
}

impl Return {
    /// The signed sideways shift of the reference at arc length `s`, metres.
    fn shift_at(&self, s: Real) -> Real {
        let u = ((s - self.from_s) / self.ramp_m.max(1e-6)).clamp(0.0, 1.0);
        self.offset_m * (0.5 + 0.5 * (std::f64::consts::PI * u).cos())
    }

    /// Where the reference is back on the path.
    fn end_s(&self) -> Real {
        self.from_s + self.ramp_m
    }
}

/// How a track's predicted motion meets the path.
#[derive(Clone, Copy, Debug)]
struct TrackConflict {
    /// Arc length of its projection on the path, metres.
    s_m: Real,
    /// Angle between its motion and the path direction where it is, degrees.
    beta_deg: Real,
    /// Signed lateral offset from the path (left positive), metres.
    offset_m: Real,
    /// Left normal of the path there.
    normal: Vector2,
    /// Whether it is ahead of the robot.
    ahead: bool,
    /// Whether its predicted track enters the corridor ahead or reaches the robot.
    conflict: bool,
    /// Whether it leaves the corridor sideways without coming within d of the robot.
    clears: bool,
    /// Whether its predicted track comes within d of where the robot stops.
    reaches: bool,
    /// Whether it would conflict but for the robot going on past its way
    /// ([`Navigator::passes_behind`]): standing still would put the robot in it.
    going_on: bool,
}

/// The fusion controller: global path, DWA and safety-distance behaviours.
#[derive(Debug)]
pub struct Navigator {
    map: Arc<PlanningMap>,
    config: NavigatorConfig,
    goal: Goal,
    path: GlobalPath,
    dwa: DwaPlanner,
    mode: Mode,
    mode_since_s: Real,
    time_s: Real,
    robot_s: Real,
    tracks: HashMap<String, TrackState>,
    memory: HashMap<Cell, Real>,
    last_replan_s: Real,
    progress_s: Real,
    progress_time_s: Real,
    recoveries: usize,
    recovery: Option<RecoveryPhase>,
    wait_started_s: Option<Real>,
    window: PathWindow,
    /// Whether the last step passed an oncoming obstacle (`decide`).
    evading: bool,
    /// The way back to the path after a pass, while it lasts.
    back: Option<Return>,
    moving: Vec<MovingObstacle>,
    searches: usize,
    /// Turning on the spot towards a new path (`NavigatorConfig::align_heading_rad`).
    aligning: bool,
    /// When the present turn on the spot began, seconds.
    aligning_since_s: Real,
    /// Where the robot is stepping aside to, while it does.
    step_aside: Option<Point2>,
    /// Whether the last step's DWA command, passing an oncoming obstacle, reversed.
    evade_reversed: bool,
    /// This step's DWA evaluation, for its output.
    dwa_summary: Option<DwaSummary>,
}

impl Navigator {
    /// Plans the smoothed global path from `start` to `goal` and sets up the controller.
    pub fn new(
        map: Arc<PlanningMap>,
        start: Pose,
        goal: Goal,
        config: NavigatorConfig,
    ) -> Result<Self, PlanError> {
        let path = plan_path(&map, &config, start.position(), goal.position)?;
        let mut navigator = Self {
            map,
            config,
            goal,
            path: GlobalPath::new(path),
            dwa: DwaPlanner::new(config.dwa, config.robot),
            mode: Mode::Track,
            mode_since_s: 0.0,
            time_s: 0.0,
            robot_s: 0.0,
            tracks: HashMap::new(),
            memory: HashMap::new(),
            last_replan_s: Real::NEG_INFINITY,
            progress_s: 0.0,
            progress_time_s: 0.0,
            recoveries: 0,
            recovery: None,
            wait_started_s: None,
            window: PathWindow::default(),
            evading: false,
            back: None,
            moving: Vec::new(),
            searches: 1,
            aligning: false,
            aligning_since_s: 0.0,
            step_aside: None,
            evade_reversed: false,
            dwa_summary: None,
        };
        navigator.start_aligning(start);
        Ok(navigator)
    }

    /// Whether the robot, at `pose` at the start of the path, turns on the spot first.
    fn start_aligning(&mut self, pose: Pose) {
        let target = self.path.point_at(self.config.lookahead_m);
        self.aligning = self.config.align_heading_rad.is_some_and(|limit| {
            (target - pose.position()).norm() > 1e-9 && bearing_error(pose, target).abs() > limit
        });
        self.aligning_since_s = self.time_s;
    }

    /// Replans to a new goal from `from`; on error the old goal and path stay.
    pub fn set_goal(&mut self, from: Pose, goal: Goal) -> Result<(), PlanError> {
        self.searches += 1;
        let path = plan_path(&self.map, &self.config, from.position(), goal.position)?;
        self.goal = goal;
        self.path = GlobalPath::new(path);
        self.back = None;
        self.robot_s = 0.0;
        self.set_mode(Mode::Track);
        self.reset_progress();
        self.recoveries = 0;
        self.recovery = None;
        self.start_aligning(from);
        Ok(())
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The configuration.
    pub fn config(&self) -> &NavigatorConfig {
        &self.config
    }

    /// The goal.
    pub fn goal(&self) -> Goal {
        self.goal
    }

    /// How many global searches this navigator has run: its first plan, new goals and
    /// replans (failed ones too).
    pub fn searches(&self) -> usize {
        self.searches
    }

    /// The estimated velocity of a track, m/s (`None` for an unknown id).
    pub fn track_velocity(&self, id: &str) -> Option<Vector2> {
        self.tracks.get(id).map(|t| t.velocity)
    }

    fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            self.mode = mode;
            self.mode_since_s = self.time_s;
        }
    }

    fn reset_progress(&mut self) {
        self.progress_s = self.robot_s;
        self.progress_time_s = self.time_s;
    }

    fn output(
        &mut self,
        command: VelocityCommand,
        mode: Mode,
        local_goal: Point2,
        replanned: Option<Vec<Point2>>,
    ) -> StepOutput {
        self.set_mode(mode);
        StepOutput { command, mode, local_goal, replanned, dwa: self.dwa_summary.take() }
    }

    /// Updates the track states: given velocities are used, others are a low-pass
    /// filtered finite difference of successive positions.
    fn update_tracks(&mut self, observed: &[TrackObservation]) {
        let gain = self.config.behaviours.velocity_filter_gain.clamp(0.0, 1.0);
        let now = self.time_s;
        for t in observed {
            match self.tracks.get_mut(&t.id) {
                Some(state) => {
                    let elapsed = now - state.last_seen_s;
                    let velocity = match t.velocity {
                        Some(v) => v,
                        None if elapsed > 1e-6 => {
                            let raw = (t.position - state.position) / elapsed;
                            if state.observations < 2 {
                                raw
                            } else {
                                state.velocity + (raw - state.velocity) * gain
                            }
                        }
                        None => state.velocity,
                    };
                    state.velocity = velocity;
                    state.position = t.position;
                    state.radius_m = t.radius_m;
                    state.last_seen_s = now;
                    state.observations += 1;
                }
                None => {
                    self.tracks.insert(
                        t.id.clone(),
                        TrackState {
                            position: t.position,
                            velocity: t.velocity.unwrap_or_else(Vector2::zeros),
                            radius_m: t.radius_m,
                            last_seen_s: now,
                            observations: 1,
                            class: None,
                            evade_side: None,
                            trailed: false,
                        },
                    );
                }
            }
        }
        let timeout = self.config.behaviours.track_timeout_s;
        self.tracks.retain(|_, t| now - t.last_seen_s <= timeout);
        self.forget_stalest_tracks();
    }

    /// Keeps at most `max_tracks` tracks: the longest unseen (then the greatest ids) go.
    fn forget_stalest_tracks(&mut self) {
        let cap = self.config.behaviours.max_tracks;
        if self.tracks.len() <= cap {
            return;
        }
        let mut by_age: Vec<(Real, String)> =
            self.tracks.iter().map(|(id, t)| (t.last_seen_s, id.clone())).collect();
        by_age.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| b.1.cmp(&a.1)));
        let excess = self.tracks.len() - cap;
        for (_, id) in by_age.into_iter().take(excess) {
            self.tracks.remove(&id);
        }
    }

    /// Sensed points that are not known to the map and not on a track: unknown static
    /// obstacles.
    fn novel_points<'a>(&'a self, points: &'a [Point2]) -> impl Iterator<Item = &'a Point2> + 'a {
        let clearance = self.map.clearance(self.config.unknown_is_free);
        let res = self.map.grid().resolution_m();
        points.iter().filter(move |p| {
            clearance.clearance_at(**p) > res
                && self.tracks.values().all(|t| (t.position - **p).norm() > t.radius_m + 0.1)
        })
    }

    /// Remembers novel points and decides whether to replan: when they block the path
    /// ahead, when the robot is far off the path, or when `force`d (the end of a recovery),
    /// and only once the cooldown is over. True when a replan is due (its time is then
    /// recorded); the search itself is [`Self::replan`]'s.
    fn replan_due(&mut self, observation: &Observation, force: bool) -> bool {
        if !self.config.replan.enabled {
            return false;
        }
        let now = self.time_s;
        let grid = self.map.grid();
        let novel: Vec<Point2> = self.novel_points(&observation.points).copied().collect();
        for p in &novel {
            self.memory.insert(grid.world_to_cell(*p), now);
        }
        let memory_s = self.config.replan.point_memory_s;
        self.memory.retain(|_, seen| now - *seen <= memory_s);
        if now - self.last_replan_s < self.config.replan.cooldown_s {
            return false;
        }
        let here = observation.pose.position();
        let radius = self.config.robot.radius_m + self.config.dwa.static_margin_m;
        let (_, off_path) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
        let mut blocked = force || off_path > self.config.replan.max_path_deviation_m;
        if !blocked && !novel.is_empty() {
            let ahead = self.config.dwa.reach_m(&self.config.robot) + self.config.lookahead_m;
            let mut s = self.robot_s;
            let mut budget = MAX_PATH_SAMPLES;
            while s <= (self.robot_s + ahead).min(self.path.length_m()) && !blocked && budget > 0 {
                let q = self.path.point_at(s);
                blocked = novel.iter().any(|p| (p - q).norm() < radius);
                s += 0.1;
                budget -= 1;
            }
        }
        if blocked {
            self.last_replan_s = now;
        }
        blocked
    }

    /// The global search of a replan that [`Self::replan_due`] found due: from `here` on the
    /// map plus the remembered points. Returns the new path (`None` when there is none).
    /// The one place a control step searches, and only [`Controller::finish_step`] calls it.
    fn replan(&mut self, here: Point2) -> Option<Vec<Point2>> {
        self.searches += 1;
        let mut grid = self.map.grid().clone();
        let keep_clear = self.config.robot.radius_m + 2.0 * grid.resolution_m();
        for cell in self.memory.keys() {
            if (grid.cell_center(*cell) - here).norm() > keep_clear {
                grid.set(*cell, CellState::Occupied);
            }
        }
        let map = PlanningMap::new(grid);
        let points = plan_path(&map, &self.config, here, self.goal.position).ok()?;
        self.path = GlobalPath::new(points.clone());
        self.back = None;
        self.robot_s = 0.0;
        // Progress is measured on the new path from here on, but a replan is not progress:
        // the stuck timer keeps running, or a robot pinned where every new path looks
        // blocked would replan every cooldown and never recover.
        self.progress_s = 0.0;
        Some(points)
    }

    /// The local goal: the look-ahead point on the reference (the path, or the way back to
    /// it after a pass, [`Navigator::reference_at`]), or the farthest reference point short
    /// of it that the robot sees along a straight line with room for its body (so a corner
    /// between the robot and the look-ahead point does not pull it into the corner); the
    /// final goal near the end. With no point ahead in sight (the robot off the path beside
    /// an obstacle) the reference point abreast of the robot, when that is in sight and more
    /// than 0.1 m off (on the path it would be the robot itself): back to the path first,
    /// rather than facing a point across a corner it cannot drive past; else the reference
    /// 0.2 m ahead.
    fn visible_lookahead(&self, here: Point2, points: &PointIndex) -> Point2 {
        let robot = self.config.robot;
        let clearance = self.map.clearance(self.config.unknown_is_free);
        let exact = self.map.square_distance(self.config.unknown_is_free);
        let res = self.map.grid().resolution_m();
        let room = robot.radius_m + self.config.dwa.static_margin_m;
        // The per-cell value less its bias is a lower bound; where it says no, the exact
        // distance decides (on a 1 m grid the bound alone hid nearly every path point, and
        // the local goal, 0.2 m ahead, made the DWA creep so as not to overshoot it).
        let map_clear = |q: Point2| {
            let lower = clearance.clearance_at(q) - CLEARANCE_OVER_CELLS * res;
            lower >= room || (lower + CLEARANCE_BAND_CELLS * res >= room && exact.distance_m(q, room) >= room)
        };
        let clear = |q: Point2| map_clear(q) && points.distance_m(q) >= room;
        let visible = |target: Point2| {
            let d = (target - here).norm();
            let n = ((d / 0.05).ceil() as usize).min(MAX_SIGHT_SAMPLES);
            (1..=n).all(|i| clear(here + (target - here) * (i as Real / n as Real)))
        };
        let end = self.path.length_m();
        let mut s = (self.robot_s + self.config.lookahead_m).min(end);
        let mut budget = MAX_PATH_SAMPLES;
        while s > self.robot_s + 0.2 && budget > 0 {
            let q = if s >= end { self.goal.position } else { self.reference_at(s) };
            if visible(q) {
                return q;
            }
            s -= 0.2;
            budget -= 1;
        }
        if self.robot_s + self.config.lookahead_m >= end {
            return self.goal.position;
        }
        let abreast = self.reference_at(self.robot_s);
        if (abreast - here).norm() > 0.1 && visible(abreast) {
            return abreast;
        }
        self.reference_at((self.robot_s + 0.2).min(end))
    }

    /// The resampled path near the robot, for the DWA's fusion terms.
    fn update_window(&mut self) {
        let ahead = self.config.dwa.reach_m(&self.config.robot) + self.config.lookahead_m;
        let (lo, hi) = ((self.robot_s - 0.5).max(0.0), (self.robot_s + ahead).min(self.path.length_m()));
        self.window.points.clear();
        self.window.s_m.clear();
        let n = (((hi - lo) / 0.1).ceil() as usize).clamp(1, MAX_PATH_SAMPLES);
        for i in 0..=n {
            let s = lo + (hi - lo) * i as Real / n as Real;
            self.window.points.push(self.reference_at(s));
            self.window.s_m.push(s);
        }
    }

    /// The reference path at arc length `s`: the global path, shifted sideways on the way
    /// back after a pass.
    fn reference_at(&self, s: Real) -> Point2 {
        match &self.back {
            Some(back) => self.shifted(back, s),
            None => self.path.point_at(s),
        }
    }

    /// The path point at arc length `s`, shifted sideways as `back` says there.
    fn shifted(&self, back: &Return, s: Real) -> Point2 {
        let t = self.path.tangent_at(s);
        self.path.point_at(s) + Vector2::new(-t.y, t.x) * back.shift_at(s)
    }

    /// The room the robot's body needs to stand somewhere: its radius and the DWA's static
    /// margin, metres.
    fn body_m(&self) -> Real {
        self.config.robot.radius_m + self.config.dwa.static_margin_m
    }

    /// Whether `q` is at least `room_m` from the map (its clearance less
    /// [`CLEARANCE_OVER_CELLS`], the most the per-cell value can read over the exact distance) and from the sensed points.
    fn has_room(&self, q: Point2, room_m: Real, points: &PointIndex) -> bool {
        let cell_bias = CLEARANCE_OVER_CELLS * self.map.grid().resolution_m();
        self.map.clearance(self.config.unknown_is_free).clearance_at(q) - cell_bias >= room_m
            && points.distance_m(q) >= room_m
    }

    /// A way back from `offset_m` at `from_s` whose reference keeps the robot's body a
    /// margin clear of the map and the sensed points along its whole length (every 0.1 m).
    fn free_return(&self, offset_m: Real, from_s: Real, points: &PointIndex) -> Option<Return> {
        let ramp_m = self.config.behaviours.return_ramp_m;
        if ramp_m <= 0.0 || from_s + ramp_m > self.path.length_m() {
            return None;
        }
        let back = Return { offset_m, from_s, ramp_m };
        let room = self.body_m() + 0.1;
        let n = (ramp_m / 0.1).ceil() as usize;
        (0..=n)
            .map(|i| from_s + ramp_m * i as Real / n as Real)
            .map(|s| self.shifted(&back, s))
            .all(|q| self.has_room(q, room, points))
            .then_some(back)
    }

    /// How a track's predicted motion meets the path ahead of the robot, braking to
    /// `stop_m` from `speed_mps`: a conflict, unless the track passes behind the robot as it
    /// goes on ([`Navigator::passes_behind`]).
    fn analyse(&self, t: &TrackState, pose: Pose, speed_mps: Real, stop_m: Real) -> TrackConflict {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let here = pose.position();
        let d = b.safety_distance_m;
        let look = self.config.dwa.reach_m(&robot) + self.config.lookahead_m;
        let (s_lo, s_hi) = (self.robot_s - robot.radius_m - t.radius_m, self.robot_s + look);
        let corridor = t.radius_m + robot.radius_m + d;
        let (s_o, _) = self.path.project(t.position, s_lo - 1.0, s_hi + 1.0);
        let tangent = self.path.tangent_at(s_o);
        let normal = Vector2::new(-tangent.y, tangent.x);
        let offset_m = (t.position - self.path.point_at(s_o)).dot(&normal);
        let speed = t.velocity.norm();
        let beta_deg = if tangent.norm() > 0.5 && speed > 1e-9 {
            (t.velocity.dot(&tangent) / speed).clamp(-1.0, 1.0).acos().to_degrees()
        } else {
            90.0
        };
        // Where the robot will stand once it has braked.
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let stand = here + heading * stop_m;
        let (mut entered, mut conflict, mut clears, mut reaches) = (false, false, false, false);
        let steps = (b.conflict_horizon_s / 0.2).ceil() as usize;
        let clear_steps = (b.clear_horizon_s.max(b.conflict_horizon_s) / 0.2).ceil() as usize;
        for k in 0..=clear_steps {
            let p = t.position + t.velocity * (k as Real * 0.2);
            if (p - stand).norm() - t.radius_m - robot.radius_m < d {
                reaches = true;
                conflict = true;
                break;
            }
            let (s, off) = self.path.project(p, s_lo - 1.0, s_hi + 1.0);
            let ahead = s >= s_lo && s <= s_hi;
            if off < corridor && ahead {
                // A conflict only if it happens soon; later ones still decide clearing.
                if k <= steps || entered {
                    entered = true;
                    conflict = true;
                }
            } else if entered && off >= corridor {
                // Left the corridor sideways before reaching the robot.
                clears = true;
                break;
            }
        }
        let going_on = conflict && self.passes_behind(t, speed_mps);
        if going_on {
            (conflict, reaches) = (false, false);
        }
        let ahead = (t.position - here).dot(&heading) > 0.0 || s_o > self.robot_s;
        TrackConflict {
            s_m: s_o,
            beta_deg,
            offset_m,
            normal,
            ahead,
            conflict,
            clears: clears && !reaches,
            reaches,
            going_on,
        }
    }

    /// Whether a track passes behind the robot as the robot goes on: the robot is already
    /// over the track's way (it crosses the path's tangent no farther ahead than the robot's
    /// front), and going on along the path from `speed_mps`, speeding up to its top speed,
    /// keeps d from it until it is behind and drawing away. Then the robot clears the way
    /// instead of stopping in it or stepping aside (the DWA still keeps d from the
    /// prediction). A robot at rest is not going on: it waits as before, and one short of
    /// the track's way never races it across.
    ///
    /// Cost: one check every 0.1 s over the conflict horizon, only for a track in conflict.
    fn passes_behind(&self, t: &TrackState, speed_mps: Real) -> bool {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        if speed_mps < b.min_track_speed_mps {
            return false;
        }
        // Where the track's way crosses the path's tangent at the robot, ahead of it: the
        // robot must already be over it (its front past it), never race it across.
        let tangent = self.path.tangent_at(self.robot_s);
        let cross = tangent.perp(&t.velocity);
        if cross.abs() < 1e-9 {
            return false;
        }
        let ahead_m = (t.position - self.path.point_at(self.robot_s)).perp(&t.velocity) / cross;
        if ahead_m > robot.radius_m {
            return false;
        }
        let need = b.safety_distance_m + t.radius_m + robot.radius_m;
        let (v0, a) = (speed_mps, robot.max_accel_mps2.max(1e-6));
        let accelerating_s = (robot.max_speed_mps - v0).max(0.0) / a;
        let dt = 0.1;
        for k in 0..=(b.conflict_horizon_s / dt).ceil() as usize {
            let time = k as Real * dt;
            let ta = time.min(accelerating_s);
            let s = self.robot_s + v0 * time + a * ta * (0.5 * ta + (time - ta));
            let (p, tangent) = (self.path.point_at(s), self.path.tangent_at(s));
            let rel = t.position + t.velocity * time - p;
            if rel.norm() < need {
                return false;
            }
            // Behind the robot and drawing away from it.
            if rel.dot(&tangent) < 0.0 && (t.velocity - tangent * (v0 + a * ta)).dot(&rel) > 0.0 {
                return true;
            }
        }
        false
    }

    /// Whether waiting keeps the safety distance to every moving track, if need be after
    /// backing off straight first: the smallest back-off, seconds at the lowest (negative)
    /// speed, for which the robot (braking now, reversing that long, then braking to a
    /// stand) keeps d plus [`BehaviourParams::back_off_margin_m`] from every track's
    /// constant-velocity prediction over the clear horizon, with room for its body behind
    /// it; 0 when standing still is enough, `None` when no back-off up to
    /// [`BehaviourParams::max_back_off_s`] is (or the robot cannot reverse).
    ///
    /// Cost: (tried back-offs) x (horizon steps) x (moving tracks), only for a track that
    /// would otherwise be evaded or avoided.
    fn back_off_s(&self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Option<Real> {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let dt = 0.1;
        let steps = (b.clear_horizon_s / dt).ceil() as usize;
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let need = b.safety_distance_m + b.back_off_margin_m;
        let moving: Vec<&TrackState> =
            self.tracks.values().filter(|t| t.velocity.norm() >= b.min_track_speed_mps).collect();
        let room = |q: Point2| self.has_room(q, self.body_m(), points);
        let reverse = robot.min_speed_mps.min(0.0);
        let mut tries = vec![0.0];
        if reverse < 0.0 {
            let mut t = b.back_off_step_s.max(dt);
            while t <= b.max_back_off_s + 1e-9 {
                tries.push(t);
                t += b.back_off_step_s.max(dt);
            }
        }
        'tries: for &back_s in &tries {
            let (mut p, mut v, mut reversed, mut checked) = (pose.position(), speed_mps, 0.0, 0.0);
            for k in 1..=steps {
                let target = if reversed < back_s - 1e-9 { reverse } else { 0.0 };
                // Towards zero is braking, away from it accelerating.
                let braking = (target < v && v > 0.0) || (target > v && v < 0.0);
                let rate = if braking { robot.max_brake_mps2 } else { robot.max_accel_mps2 };
                v = if target < v { (v - rate * dt).max(target) } else { (v + rate * dt).min(target) };
                if v < 0.0 {
                    reversed += dt;
                }
                p += heading * (v * dt);
                if v < 0.0 {
                    checked += v.abs() * dt;
                    if checked >= 0.05 || reversed >= back_s - 1e-9 {
                        checked = 0.0;
                        if !room(p) {
                            continue 'tries;
                        }
                    }
                }
                let t = k as Real * dt;
                for o in &moving {
                    let q = o.position + o.velocity * t;
                    if (q - p).norm() - o.radius_m - robot.radius_m < need {
                        continue 'tries;
                    }
                }
            }
            return Some(back_s);
        }
        None
    }

    /// Where to step aside to from a track that the DWA's arcs cannot pass in time: the
    /// point across the path from the robot nearest to it (shifts of 0 to 1.5 m in 0.1 m
    /// steps, `side` first at each; 0 is standing still) such that braking, turning on the
    /// spot towards it, driving straight to it and standing there
    /// ([`step_aside_command`]) keeps d + [`BehaviourParams::back_off_margin_m`] from every
    /// moving track's constant-velocity prediction over the clear horizon, with room for
    /// the body on the way; `None` when no shift does. The sampled arcs of the DWA cannot
    /// turn first and then go, which is what getting out of the way of a walker that comes
    /// at the robot from close by takes.
    ///
    /// Cost: up to 32 shifts x (horizon steps) x (moving tracks), only while a step aside
    /// is due or under way.
    fn step_aside_target(
        &self,
        pose: Pose,
        speed_mps: Real,
        side: Real,
        points: &PointIndex,
    ) -> Option<Point2> {
        let here = pose.position();
        let tangent = self.path.tangent_at(self.robot_s);
        let normal = Vector2::new(-tangent.y, tangent.x);
        if normal.norm() < 0.5 {
            return None;
        }
        let room = |q: Point2| self.has_room(q, self.body_m(), points);
        // Whether each side is still free out to the shift tried (checked every 0.05 m).
        let mut open = [room(here); 2];
        for step in 0..=15 {
            let shift = 0.1 * step as Real;
            for (i, side) in [side, -side].into_iter().enumerate() {
                let target = here + normal * (side * shift);
                open[i] = open[i] && room(here + normal * (side * (shift - 0.05).max(0.0))) && room(target);
                if open[i] && self.step_aside_keeps_d(pose, speed_mps, target) {
                    return Some(target);
                }
            }
        }
        None
    }

    /// Whether stepping aside to `target` (the commands of [`step_aside_command`], rolled
    /// out at 0.1 s) keeps d + [`BehaviourParams::back_off_margin_m`] from every moving
    /// track's constant-velocity prediction over the clear horizon.
    fn step_aside_keeps_d(&self, pose: Pose, speed_mps: Real, target: Point2) -> bool {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let dt = 0.1;
        let need = b.safety_distance_m + b.back_off_margin_m;
        let moving: Vec<&TrackState> =
            self.tracks.values().filter(|t| t.velocity.norm() >= b.min_track_speed_mps).collect();
        let (mut pose, mut velocity) = (pose, VelocityCommand { v_mps: speed_mps, w_radps: 0.0 });
        for k in 1..=(b.clear_horizon_s / dt).ceil() as usize {
            let window = DynamicWindow::new(&robot, velocity, dt);
            velocity = step_aside_command(pose, target, &window, &robot).0;
            pose.theta += velocity.w_radps * dt;
            pose.x += velocity.v_mps * pose.theta.cos() * dt;
            pose.y += velocity.v_mps * pose.theta.sin() * dt;
            let t = k as Real * dt;
            for o in &moving {
                let q = o.position + o.velocity * t;
                if (q - pose.position()).norm() - o.radius_m - robot.radius_m < need {
                    return false;
                }
            }
        }
        true
    }

    /// The safety-distance behaviours: classifies each nearby moving track and merges the
    /// classes into a mode, a speed cap, a weight on the path terms and, when evading, a
    /// local goal beside the obstacle.
    fn decide(&mut self, pose: Pose, speed_mps: Real, points: &PointIndex) -> Decision {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        let here = pose.position();
        let d = b.safety_distance_m;
        let stop = speed_mps.max(0.0).powi(2) / (2.0 * robot.max_brake_mps2.max(1e-6));
        let heading = Vector2::new(pose.theta.cos(), pose.theta.sin());
        let mut decision = Decision {
            mode: Mode::Track,
            speed_cap_mps: None,
            path_weight_scale: 1.0,
            local_goal: None,
            back_off: false,
            step_aside: None,
        };
        let (mut any_wait, mut any_avoid, mut any_follow) = (false, false, false);
        let mut any_back_off = false;
        // Whether some track passes behind the robot only as long as it goes on.
        let mut any_going_on = false;
        let mut back_off: Option<Option<Real>> = None;
        // The nearest track evaded: its gap, the point beside it, the side passed on, and
        // whether it is a leader the robot trailed that has turned back towards it.
        let mut evade: Option<(Real, Point2, Real, bool)> = None;
        let ids: Vec<String> = self.tracks.keys().cloned().collect();
        for id in ids {
            let t = self.tracks[&id].clone();
            let speed = t.velocity.norm();
            let rel = t.position - here;
            let gap = rel.norm() - t.radius_m - robot.radius_m;
            // How fast the gap closes, for an engage distance that grows with it.
            let closing = if rel.norm() > 1e-9 {
                -(t.velocity - heading * speed_mps).dot(&(rel / rel.norm()))
            } else {
                0.0
            };
            let mut engage = d + stop + b.engage_margin_m + closing.max(0.0) * b.lead_time_s;
            if t.class.is_some() {
                engage += b.release_margin_m;
            }
            let mut trail = false;
            let class = if speed < b.min_track_speed_mps || gap > engage {
                None
            } else {
                let c = self.analyse(&t, pose, speed_mps, stop);
                any_going_on |= c.going_on;
                let h = b.angle_hysteresis_deg;
                let follow_limit = if t.class == Some(TrackClass::Follow) {
                    b.follow_angle_deg + h
                } else {
                    b.follow_angle_deg
                };
                let wait_limit = match t.class {
                    Some(TrackClass::Wait | TrackClass::Evade) => b.wait_angle_deg - h,
                    _ => b.wait_angle_deg,
                };
                let head_on_limit = if t.class == Some(TrackClass::Evade) {
                    180.0 - b.wait_angle_deg - h
                } else {
                    180.0 - b.wait_angle_deg
                };
                let corridor = t.radius_m + robot.radius_m + d;
                // Whether waiting (after a short straight back-off) keeps d from one that
                // would reach the robot where it stops.
                let back = if c.conflict && c.reaches && c.beta_deg > wait_limit {
                    // The same for every track (it checks them all): once per step.
                    *back_off.get_or_insert_with(|| self.back_off_s(pose, speed_mps, points))
                } else {
                    None
                };
                if c.beta_deg < follow_limit {
                    (c.ahead && c.offset_m.abs() < corridor).then_some(TrackClass::Follow)
                } else if c.beta_deg > wait_limit {
                    match (c.conflict, c.clears) {
                        (false, _) => None,
                        (true, true) if t.class != Some(TrackClass::Evade) => Some(TrackClass::Wait),
                        // One that would reach the robot where it stops, but passes it
                        // once the robot has backed off a little, is waited for too:
                        // backing off and waiting turn the robot by nothing, stepping
                        // aside and back (or the DWA's swerve) by the detour's angle four
                        // times.
                        (true, _) if back.is_some() => {
                            any_back_off |= back.is_some_and(|s| s > 0.0);
                            Some(TrackClass::Wait)
                        }
                        // Only an obstacle coming along the path is passed beside; one
                        // crossing it is waited for (the paper's rule), or avoided by
                        // the plain DWA when it would reach the robot.
                        (true, _) if c.beta_deg <= head_on_limit => {
                            if c.reaches {
                                Some(TrackClass::Avoid)
                            } else {
                                Some(TrackClass::Wait)
                            }
                        }
                        (true, _) => {
                            // Pass on the side with more room (keeping the side once chosen).
                            let pass = t.radius_m + robot.radius_m + d + b.evade_extra_m;
                            // Where it will be, sideways, when the robot meets it: an
                            // obstacle drifting across the path must not draw the robot
                            // along with it.
                            let tangent = Vector2::new(c.normal.y, -c.normal.x);
                            let closing = (speed_mps - t.velocity.dot(&tangent)).max(0.2);
                            let t_meet =
                                ((c.s_m - self.robot_s).max(0.0) / closing).min(b.conflict_horizon_s);
                            let lateral = t.velocity.dot(&c.normal);
                            let offset = c.offset_m + lateral * t_meet;
                            // The robot passes it beside the path where they meet, never
                            // behind the robot (an obstacle walking back along the path
                            // must not draw the robot back with it), and no farther off
                            // the path than passing it needs.
                            let s_pass = c.s_m.max(self.robot_s + self.config.lookahead_m.min(1.0));
                            let base = self.path.point_at(s_pass);
                            let need = |side: Real| (pass + side * offset).max(0.0);
                            // How far the robot's body can step off the path there (the map
                            // and the sensed points), up to what passing needs: the
                            // step-aside point stays in free space (a point inside a shelf
                            // would pull the robot against it, out of the aisle).
                            let free = |side: Real| {
                                let limit = need(side);
                                let mut shift: Real = 0.0;
                                let mut budget = MAX_PATH_SAMPLES;
                                while shift + 0.05 <= limit && budget > 0 {
                                    let q = base + c.normal * (side * (shift + 0.05));
                                    if !self.has_room(q, self.body_m(), points) {
                                        break;
                                    }
                                    shift += 0.05;
                                    budget -= 1;
                                }
                                shift
                            };
                            // Room at the obstacle's side now (up to 0.5 m counts), and a
                            // preference for the side away from where it will be once the
                            // robot has passed it (so behind one that crosses); ties go right.
                            let room = |side: Real| {
                                let q = t.position + c.normal * (side * pass);
                                let clearance = self.map.clearance(self.config.unknown_is_free);
                                points.distance_m(q).min(clearance.clearance_at(q)) - robot.radius_m
                            };
                            let passed = c.offset_m + lateral * (t_meet + pass / closing);
                            let lean = -passed.clamp(-0.5, 0.5);
                            let score = |side: Real| room(side).min(0.5) + side * lean;
                            let side = match t.evade_side {
                                Some(s) if room(s) > 0.05 => s,
                                _ if score(1.0) > score(-1.0) + 0.05 => 1.0,
                                _ => -1.0,
                            };
                            let target = base + c.normal * (side * free(side));
                            if let Some(state) = self.tracks.get_mut(&id) {
                                state.evade_side = Some(side);
                            }
                            if evade.is_none_or(|(g, ..)| gap < g) {
                                evade = Some((gap, target, side, t.trailed));
                            }
                            Some(TrackClass::Evade)
                        }
                    }
                } else {
                    // One ahead in the corridor that moves the same way (within the wait
                    // angle) is also trailed at the follow gap while the DWA goes round it,
                    // so a leader that stops or turns back leaves room to react.
                    trail = c.ahead && c.offset_m.abs() < corridor;
                    c.conflict.then_some(TrackClass::Avoid)
                }
            };
            if let Some(state) = self.tracks.get_mut(&id) {
                state.trailed = class == Some(TrackClass::Follow)
                    || (class == Some(TrackClass::Avoid) && trail)
                    || (state.trailed && class.is_some());
                state.class = class;
                if class != Some(TrackClass::Evade) {
                    state.evade_side = None;
                }
            }
            match class {
                Some(TrackClass::Wait) => any_wait = true,
                Some(TrackClass::Avoid) | Some(TrackClass::Follow) => {
                    if class == Some(TrackClass::Avoid) {
                        any_avoid = true;
                        if !trail {
                            continue;
                        }
                    } else {
                        any_follow = true;
                    }
                    let tangent = self.path.tangent_at(self.robot_s);
                    let along = t.velocity.dot(&tangent).max(0.0);
                    let err = gap - d - b.follow_extra_gap_m.max(b.follow_headway_s * speed);
                    let extra = if err >= 0.0 {
                        (b.follow_gain_per_s * err).min((2.0 * robot.max_brake_mps2 * err).sqrt())
                    } else {
                        b.follow_gain_per_s * err
                    };
                    let cap = (along + extra).max(0.0);
                    decision.speed_cap_mps = Some(decision.speed_cap_mps.map_or(cap, |c: Real| c.min(cap)));
                }
                Some(TrackClass::Evade) | None => {}
            }
        }
        let waited_too_long = self.wait_started_s.is_some_and(|t0| self.time_s - t0 > b.max_wait_s);
        // Once a pass is over, the robot returns to the path along a reference that comes
        // back from where it is on a long cosine ramp, where all of that is free, rather than
        // straight for the look-ahead point.
        if evade.is_some() {
            self.back = None;
        } else if self.evading {
            let (s, _) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
            let t = self.path.tangent_at(s);
            let offset = (here - self.path.point_at(s)).dot(&Vector2::new(-t.y, t.x));
            self.back = self.free_return(offset, s, points);
        } else if self.back.is_some_and(|r| self.robot_s > r.end_s()) {
            self.back = None;
        }
        self.evading = evade.is_some();
        // A leader that turns back and walks at the robot trailing it comes within d sooner
        // than the DWA's arcs can pass it (they cannot turn first and then go): step aside
        // to a spot checked to keep d and stand there while it passes, when there is one.
        // The same when the DWA's best way past an oncoming obstacle was to back away from
        // it: reversing at the lowest speed from a walker that comes faster loses d.
        let reversed = std::mem::take(&mut self.evade_reversed);
        self.step_aside = match evade {
            Some((_, _, side, turned_back)) if turned_back || reversed || self.step_aside.is_some() => {
                self.step_aside_target(pose, speed_mps, side, points)
            }
            _ => None,
        };
        decision.step_aside = self.step_aside;
        if let Some((_, target, ..)) = evade {
            decision.mode = Mode::Evade;
            decision.path_weight_scale = 0.0;
            decision.local_goal = Some(target);
        } else if any_avoid || (any_wait && (waited_too_long || any_going_on)) {
            // Waiting for one track must not stop the robot in the way of another that passes
            // behind it only while it goes on (world 5239: braking for a walker ahead, it stood
            // in the way of a fast one crossing behind it): the DWA, keeping d, decides.
            decision.mode = Mode::Avoid;
            decision.path_weight_scale = 0.3;
        } else if any_wait {
            decision.mode = Mode::Wait;
            decision.speed_cap_mps = Some(0.0);
            decision.back_off = any_back_off;
        } else if any_follow {
            decision.mode = Mode::Follow;
            decision.path_weight_scale = 2.0;
        } else if matches!(self.mode, Mode::Wait | Mode::Follow)
            && self.time_s - self.mode_since_s < b.min_dwell_s
        {
            // Hold a behaviour a little before going back to tracking.
            decision.mode = self.mode;
            if self.mode == Mode::Wait {
                decision.speed_cap_mps = Some(0.0);
            }
        }
        if decision.mode == Mode::Wait {
            self.wait_started_s.get_or_insert(self.time_s);
        } else {
            self.wait_started_s = None;
        }
        decision
    }

    /// Command for a recovery phase, or `None` when recovery is over.
    fn recover(
        &mut self,
        observation: &Observation,
        window: &DynamicWindow,
        local_goal: Point2,
        points: &PointIndex,
    ) -> Option<VelocityCommand> {
        let pose = observation.pose;
        let r = self.config.recovery;
        let robot = self.config.robot;
        match self.recovery? {
            RecoveryPhase::Rotate { until_s } => {
                let err = bearing_error(pose, local_goal);
                if err.abs() < 0.3 || self.time_s >= until_s {
                    let can_back = robot.min_speed_mps < 0.0 && {
                        let behind = pose.position() - Vector2::new(pose.theta.cos(), pose.theta.sin()) * 0.3;
                        let clear = points
                            .distance_m(behind)
                            .min(self.map.clearance(self.config.unknown_is_free).clearance_at(behind));
                        clear > robot.radius_m + self.config.dwa.static_margin_m
                    };
                    self.recovery =
                        can_back.then_some(RecoveryPhase::BackOff { until_s: self.time_s + r.back_off_s });
                    return self.recovery.map(|_| VelocityCommand {
                        v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                        w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
                    });
                }
                Some(turn_on_the_spot(err, window, &robot))
            }
            RecoveryPhase::BackOff { until_s } => {
                if self.time_s >= until_s {
                    self.recovery = None;
                    return None;
                }
                Some(VelocityCommand {
                    v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                    w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
                })
            }
        }
    }
}

/// The angle from the robot's heading to the direction of `target`, rad.
fn bearing_error(pose: Pose, target: Point2) -> Real {
    let to = target - pose.position();
    normalize_angle(to.y.atan2(to.x) - pose.theta)
}

/// The yaw rate that closes the heading error `err`: 2 err within the yaw-rate limit and
/// the window.
fn yaw_towards(err: Real, window: &DynamicWindow, robot: &RobotLimits) -> Real {
    (2.0 * err)
        .clamp(-robot.max_yaw_rate_radps, robot.max_yaw_rate_radps)
        .clamp(window.w_min_radps, window.w_max_radps)
}

/// A turn on the spot that closes the heading error `err`: v = 0 within the window,
/// [`yaw_towards`].
fn turn_on_the_spot(err: Real, window: &DynamicWindow, robot: &RobotLimits) -> VelocityCommand {
    VelocityCommand {
        v_mps: 0.0f64.clamp(window.v_min_mps, window.v_max_mps),
        w_radps: yaw_towards(err, window, robot),
    }
}

/// The command that steps aside to `target`: brake, turn on the spot towards it, drive
/// straight to it (slowing to stop on it), stand; and whether the robot stands there.
fn step_aside_command(
    pose: Pose,
    target: Point2,
    window: &DynamicWindow,
    robot: &RobotLimits,
) -> (VelocityCommand, bool) {
    let dist = (target - pose.position()).norm();
    if dist < 0.05 {
        return (window.brake(), true);
    }
    let err = bearing_error(pose, target);
    let moving = window.v_min_mps > 0.0 || window.v_max_mps < 0.0;
    if err.abs() > ALIGNED_RAD {
        let command = if moving { window.brake() } else { turn_on_the_spot(err, window, robot) };
        return (command, false);
    }
    let v = (2.0 * robot.max_brake_mps2 * dist).sqrt().min(robot.max_speed_mps);
    let command = VelocityCommand {
        v_mps: v.clamp(window.v_min_mps, window.v_max_mps),
        w_radps: yaw_towards(err, window, robot),
    };
    (command, false)
}

/// Plans the smoothed global path with the navigator's settings.
fn plan_path(
    map: &PlanningMap,
    config: &NavigatorConfig,
    start: Point2,
    goal: Point2,
) -> Result<Vec<Point2>, PlanError> {
    let mut request = PlanRequest::new(start, goal);
    request.planner = config.planner;
    request.robot_radius_m = config.robot.radius_m + config.plan_margin_m.max(0.0);
    request.unknown_is_free = config.unknown_is_free;
    request.limits = config.plan_limits;
    request.smooth = SmoothOptions { max_curvature: config.max_curvature_per_m, ..SmoothOptions::default() };
    let result = plan(map, &request)?;
    let mut points =
        if result.smoothed.points.len() >= 2 { result.smoothed.points } else { result.raw.points };
    if points.len() < 2 {
        points = vec![start, goal];
    }
    Ok(points)
}

/// What the start of a step leaves for the rest of it.
#[derive(Debug)]
pub(super) struct Begun {
    /// The clamped control period, seconds.
    dt_s: Real,
    /// The dynamic window of this period.
    window: DynamicWindow,
    /// Distance to the goal, metres.
    to_goal_m: Real,
}

/// What the behaviours and recovery leave for the DWA.
#[derive(Debug)]
pub(super) struct Control {
    points: PointIndex,
    local_goal: Point2,
    decision: Decision,
    replanned: Option<Vec<Point2>>,
}

/// Where a step stopped for its global search (inside [`PendingSearch`]).
#[derive(Debug)]
pub(super) enum Resume {
    /// Nothing of the step has run (the default of [`Controller::step_until_search`]).
    Whole,
    /// At the replan check before the control step (sensed points block the path ahead, or
    /// the robot is off the path).
    Replan(Begun),
    /// At the replan that ends a recovery (boxed: rare, and the largest).
    RecoveryReplan(Begun, Box<Control>),
}

impl Navigator {
    /// The start of a step: the clock, the tracks, the progress along the path, and the
    /// steps that end there (failed, at the goal).
    fn begin_step(&mut self, observation: &Observation) -> Result<Begun, StepOutput> {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let dt = if observation.dt_s.is_finite() {
            observation.dt_s.clamp(p.min_control_period_s, p.max_control_period_s)
        } else {
            p.min_control_period_s
        };
        self.time_s += dt;
        let pose = observation.pose;
        let here = pose.position();
        let window = DynamicWindow::new(&robot, observation.velocity, dt);
        self.update_tracks(&observation.tracks);
        if self.mode == Mode::Failed {
            return Err(self.output(window.brake(), Mode::Failed, self.goal.position, None));
        }

        // Progress along the path (a window around the last projection, so loops in the
        // path do not make the projection jump).
        self.robot_s = self.path.project(here, self.robot_s - 1.0, self.robot_s + 3.0).0;

        // Arrival.
        let goal = self.goal.position;
        let to_goal = (goal - here).norm();
        if to_goal <= self.config.arrival_tolerance_m {
            let heading_err = match (self.goal.theta, self.config.arrival_heading_tolerance_rad) {
                (Some(theta), Some(tol)) => {
                    Some(normalize_angle(theta - pose.theta)).filter(|e| e.abs() > tol)
                }
                _ => None,
            };
            let command = match heading_err {
                None => window.brake(),
                Some(err) => turn_on_the_spot(err, &window, &robot),
            };
            let stopped = command.v_mps.abs() < 1e-9 && command.w_radps.abs() < 1e-9;
            let mode = if heading_err.is_none() && stopped { Mode::Arrived } else { Mode::Track };
            return Err(self.output(command, mode, goal, None));
        }
        if self.mode == Mode::Arrived {
            self.set_mode(Mode::Track);
        }
        Ok(Begun { dt_s: dt, window, to_goal_m: to_goal })
    }

    /// The step after the first replan check (`replanned`: what that replan found): local
    /// goal, behaviours, stuck detection and recovery, then the DWA, unless a recovery
    /// ends with a replan due (the search is left to [`Controller::finish_step`]).
    fn step_after_replan_check(
        &mut self,
        observation: &Observation,
        begun: Begun,
        replanned: Option<Vec<Point2>>,
    ) -> StepProgress {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let pose = observation.pose;
        let here = pose.position();
        if replanned.is_some() {
            self.robot_s = self.path.project(here, 0.0, 3.0).0;
        }
        let reach = p.reach_m(&robot);
        let points = PointIndex::new(
            &observation.points,
            here,
            reach,
            p.clearance_cap_m,
            p.point_grid_resolution_m,
            robot.radius_m + p.static_margin_m,
        );

        // Moving obstacles: predicted at constant estimated velocity (both controllers: the
        // prediction is the DWA's obstacle model, not a behaviour).
        let behaviours = self.config.behaviours;
        self.moving.clear();
        for t in self.tracks.values() {
            let velocity = if t.velocity.norm() >= behaviours.min_track_speed_mps {
                t.velocity
            } else {
                Vector2::zeros()
            };
            self.moving.push(MovingObstacle { position: t.position, velocity, radius_m: t.radius_m });
        }

        let decision = if behaviours.enabled {
            self.decide(pose, observation.velocity.v_mps, &points)
        } else {
            Decision {
                mode: Mode::Track,
                speed_cap_mps: None,
                path_weight_scale: 1.0,
                local_goal: None,
                back_off: false,
                step_aside: None,
            }
        };
        // After `decide`, which starts and ends the ways back after a pass.
        let local_goal = decision.local_goal.unwrap_or_else(|| self.visible_lookahead(here, &points));
        self.update_window();

        // Stuck detection: no progress along the path for a while outside wait/follow.
        let r = self.config.recovery;
        if self.robot_s > self.progress_s + r.stuck_progress_m
            || matches!(decision.mode, Mode::Wait | Mode::Follow)
        {
            if self.robot_s > self.progress_s + 1.0 {
                self.recoveries = 0;
            }
            self.progress_s = self.progress_s.max(self.robot_s);
            self.progress_time_s = self.time_s;
        }
        // Recovery turns and backs up blind to moving obstacles: not with one close by.
        let crowded = self.tracks.values().any(|t| {
            t.velocity.norm() >= behaviours.min_track_speed_mps
                && (t.position - here).norm() - t.radius_m - robot.radius_m
                    < behaviours.safety_distance_m + behaviours.engage_margin_m
        });
        if crowded {
            self.recovery = None;
        }
        if r.enabled
            && !crowded
            && self.recovery.is_none()
            && self.time_s - self.progress_time_s > r.stuck_window_s
        {
            self.recoveries += 1;
            if self.recoveries > r.max_recoveries {
                let output = self.output(begun.window.brake(), Mode::Failed, local_goal, replanned);
                return StepProgress::Done(output);
            }
            self.recovery = Some(RecoveryPhase::Rotate { until_s: self.time_s + r.rotate_s });
            self.progress_time_s = self.time_s;
        }
        if self.recovery.is_some() {
            if let Some(command) = self.recover(observation, &begun.window, local_goal, &points) {
                return StepProgress::Done(self.output(command, Mode::Recover, local_goal, replanned));
            }
            // Recovery over: replan from here, around what has been seen.
            if self.replan_due(observation, true) {
                let control = Control { points, local_goal, decision, replanned };
                return StepProgress::SearchDue(PendingSearch(Resume::RecoveryReplan(
                    begun,
                    Box::new(control),
                )));
            }
            self.progress_time_s = self.time_s;
        }
        // Turning on the spot towards a new path, unless a behaviour or a moving obstacle
        // close by needs the DWA.
        if self.aligning {
            let err = bearing_error(pose, local_goal);
            if err.abs() < ALIGNED_RAD || crowded || decision.mode != Mode::Track || self.recovery.is_some() {
                self.aligning = false;
            } else {
                // Turning counts as progress, but only for a stuck window: a robot that
                // cannot turn (held, or its heading misreported) is stuck like any other.
                if self.time_s - self.aligning_since_s < self.config.recovery.stuck_window_s {
                    self.progress_time_s = self.time_s;
                }
                let command = turn_on_the_spot(err, &begun.window, &robot);
                return StepProgress::Done(self.output(command, Mode::Track, local_goal, replanned));
            }
        }
        let control = Control { points, local_goal, decision, replanned };
        StepProgress::Done(self.control(observation, begun, control))
    }

    /// The end of a step: the goal's speed cap and the DWA.
    fn control(&mut self, observation: &Observation, begun: Begun, control: Control) -> StepOutput {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let behaviours = self.config.behaviours;
        let pose = observation.pose;
        let here = pose.position();
        let Control { points, local_goal, mut decision, replanned } = control;
        let window = begun.window;
        // Slow down for the goal so the robot can stop on it.
        let goal_cap =
            (2.0 * robot.max_brake_mps2 * (begun.to_goal_m - 0.5 * self.config.arrival_tolerance_m).max(0.0))
                .sqrt();
        if goal_cap < robot.max_speed_mps {
            decision.speed_cap_mps = Some(decision.speed_cap_mps.map_or(goal_cap, |c| c.min(goal_cap)));
        }
        let dynamic_gap_m = if behaviours.enabled || behaviours.classic_keeps_d {
            behaviours.safety_distance_m
        } else {
            p.static_margin_m
        };
        let query = DwaQuery {
            pose,
            velocity: observation.velocity,
            dt_s: begun.dt_s,
            local_goal,
            path: &self.window,
            speed_cap_mps: decision.speed_cap_mps,
            dynamic_gap_m,
            path_weight_scale: decision.path_weight_scale,
        };
        let field = ObstacleField {
            map: Some(self.map.local_clearance(self.config.unknown_is_free)),
            exact: Some(self.map.square_distance(self.config.unknown_is_free)),
            points: &points,
            moving: &self.moving,
        };
        let choice = self.dwa.plan(&query, &field);
        self.dwa_summary = Some(DwaSummary::from(&choice));
        self.evade_reversed = decision.local_goal.is_some() && choice.command.v_mps < 0.0;
        let mut mode = decision.mode;
        if mode == Mode::Track {
            let (_, off_path) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
            let near = choice.static_gap_m.min(choice.dynamic_gap_m) < 0.5 * p.clearance_cap_m;
            if off_path > 0.3 || (near && off_path > 0.1) {
                mode = Mode::Avoid;
            }
        }
        // Waiting is standing still: brake straight, no turning on the spot (the track was
        // judged not to come within d of where the robot stops), or first backing off
        // straight when that is what keeps d (`Navigator::back_off_s`).
        let command = match mode {
            _ if decision.step_aside.is_some() => {
                let target = decision.step_aside.unwrap_or(here);
                let (command, standing) = step_aside_command(pose, target, &window, &robot);
                mode = if standing { Mode::Wait } else { Mode::Evade };
                command
            }
            Mode::Wait if decision.back_off => VelocityCommand {
                v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
            },
            Mode::Wait => window.brake(),
            _ => choice.command,
        };
        self.output(command, mode, local_goal, replanned)
    }
}

impl Controller for Navigator {
    fn global_path(&self) -> &[Point2] {
        &self.path.points
    }

    fn step(&mut self, observation: &Observation) -> StepOutput {
        match self.step_until_search(observation) {
            StepProgress::Done(output) => output,
            StepProgress::SearchDue(pending) => self.finish_step(observation, pending),
        }
    }

    /// Stops at the first replan that is due, decided by the same checks as [`Self::step`]
    /// (it is the first half of it): the one before the control step, or the one that ends
    /// a recovery. `Navigator::replan`, the only search a step runs, is never called from here.
    fn step_until_search(&mut self, observation: &Observation) -> StepProgress {
        let begun = match self.begin_step(observation) {
            Ok(begun) => begun,
            Err(output) => return StepProgress::Done(output),
        };
        if self.replan_due(observation, false) {
            return StepProgress::SearchDue(PendingSearch(Resume::Replan(begun)));
        }
        self.step_after_replan_check(observation, begun, None)
    }

    /// Finishes the step as if its search had found no new path (the old path stays), and
    /// lets the next step retry the replan at once (no cooldown).
    fn finish_step_without_search(
        &mut self,
        observation: &Observation,
        pending: PendingSearch,
    ) -> StepOutput {
        let output = match pending.0 {
            Resume::Whole => self.step(observation),
            Resume::Replan(begun) => match self.step_after_replan_check(observation, begun, None) {
                StepProgress::Done(output) => output,
                StepProgress::SearchDue(pending) => self.finish_step_without_search(observation, pending),
            },
            Resume::RecoveryReplan(begun, control) => {
                self.progress_time_s = self.time_s;
                self.control(observation, begun, *control)
            }
        };
        self.last_replan_s = Real::NEG_INFINITY;
        output
    }

    fn finish_step(&mut self, observation: &Observation, pending: PendingSearch) -> StepOutput {
        let here = observation.pose.position();
        match pending.0 {
            Resume::Whole => self.step(observation),
            Resume::Replan(begun) => {
                let replanned = self.replan(here);
                match self.step_after_replan_check(observation, begun, replanned) {
                    StepProgress::Done(output) => output,
                    // Both replans in one step (a cooldown of zero).
                    StepProgress::SearchDue(pending) => self.finish_step(observation, pending),
                }
            }
            Resume::RecoveryReplan(begun, mut control) => {
                if let Some(new) = self.replan(here) {
                    control.replanned = Some(new);
                    self.update_window();
                }
                self.progress_time_s = self.time_s;
                self.control(observation, begun, *control)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;

    fn navigator(max_tracks: usize) -> Navigator {
        let map = Arc::new(PlanningMap::new(OccupancyGrid::free(100, 100, 0.1, Point2::origin())));
        let mut config = NavigatorConfig::default();
        config.behaviours.max_tracks = max_tracks;
        let goal = Goal { position: Point2::new(8.0, 8.0), theta: None };
        Navigator::new(map, Pose::new(1.0, 1.0, 0.0), goal, config).unwrap()
    }

    fn fresh_tracks(round: usize, n: usize) -> Vec<TrackObservation> {
        (0..n)
            .map(|i| TrackObservation {
                id: format!("r{round}-{i}"),
                position: Point2::new(5.0, 5.0 + 0.1 * i as Real),
                radius_m: 0.2,
                velocity: None,
            })
            .collect()
    }

    #[test]
    fn remembered_tracks_are_capped_and_the_longest_unseen_go_first() {
        let mut nav = navigator(10);
        for round in 0..5 {
            let observation = Observation {
                dt_s: 0.02,
                pose: Pose::new(1.0, 1.0, 0.0),
                tracks: fresh_tracks(round, 4),
                ..Observation::default()
            };
            nav.step(&observation);
        }
        assert_eq!(nav.tracks.len(), 10);
        assert!(
            nav.tracks.keys().all(|id| !id.starts_with("r0-") && !id.starts_with("r1-")),
            "{:?}",
            nav.tracks.keys()
        );
        assert!((0..4).all(|i| nav.tracks.contains_key(&format!("r4-{i}"))));
    }

    #[test]
    fn a_step_far_off_the_map_ends_within_its_loop_caps() {
        let mut nav = navigator(256);
        let observation =
            Observation { dt_s: 0.1, pose: Pose::new(1e10, 1e10, 0.0), ..Observation::default() };
        let output = nav.step(&observation);
        assert!(output.command.v_mps.is_finite() && output.command.w_radps.is_finite());
    }
}

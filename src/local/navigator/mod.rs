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

mod behaviour;
mod classify;
mod commands;
mod conflict;
mod cooperate;
mod escape;
mod params;
mod path;
mod recovery;
mod reference;
mod replan;
mod state;
mod step;
mod tracks;

pub use params::{ALIGNED_RAD, BehaviourParams, NavigatorConfig, RecoveryParams, ReplanParams};
pub use recovery::RecoveryPhase;

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::sync::Arc;

use super::dwa::{DwaPlanner, MovingObstacle, PathWindow};
use super::{
    Behaviour, Controller, DwaSummary, Goal, Mode, Observation, PathRequest, PlanOutcome, Step, StepOutput,
    VelocityCommand,
};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::map::{ObstacleLayer, SensedCells};
use crate::plan::{PlanError, PlanningMap};
use behaviour::Decision;
use behaviour::{AfterDwa, reported};
use commands::{bearing_error, step_aside_command, turn_on_the_spot};
use path::{
    GlobalPath, LOOKAHEAD_STEP_M, MAX_PATH_SAMPLES, MAX_SIGHT_SAMPLES, PATH_STEP_M, PROJECTION_WINDOW_M,
    Return, SIGHT_STEP_M,
};
use recovery::reverse_straight;
use state::{BehaviourState, Choice};
use step::Pending;
use tracks::TrackState;

/// The fusion controller: global path, DWA and safety-distance behaviours.
#[derive(Debug)]
pub struct Navigator {
    /// The map the step (its DWA, its look-ahead) drives on.
    map: Arc<PlanningMap>,
    /// While the robot stands in a keep-out zone of this map, `map` is the map without
    /// the zones (it leaves along its path) and this is the map to plan on and to take
    /// once it is out ([`Self::change_map`]).
    exit_map: Option<Arc<PlanningMap>>,
    config: NavigatorConfig,
    goal: Goal,
    path: GlobalPath,
    dwa: DwaPlanner,
    /// What the robot is doing: the behaviour chosen, the phases under way, the mode.
    behaviour: BehaviourState,
    /// The navigator's clock: the sum of the (clamped) control periods, seconds.
    time_s: Real,
    /// The robot's arc length along the path, metres.
    robot_s: Real,
    tracks: HashMap<String, TrackState>,
    /// Cells of sensed points the map lacks, and when each was last seen.
    memory: ObstacleLayer,
    /// What this step's sensing did to `memory`, for its output.
    sensed: SensedCells,
    last_replan_s: Real,
    /// The farthest progress along the path, metres, and when it was made, seconds.
    progress_s: Real,
    progress_time_s: Real,
    /// Recoveries since the last real progress.
    recoveries: usize,
    /// The reference near the robot, resampled for the DWA's path terms.
    window: PathWindow,
    /// The tracks as the DWA predicts them this step.
    moving: Vec<MovingObstacle>,
    searches: usize,
    /// This step's DWA evaluation, for its output.
    dwa_summary: Option<DwaSummary>,
    /// The step waiting for the plan it asked for.
    pending: Option<Pending>,
    /// Whether the caller could not run a plan this step asked for (then the next step
    /// may ask again at once).
    skipped_plan: bool,
}

impl Navigator {
    /// Plans the smoothed global path from `start` to `goal` inline ([`Self::plan_request`],
    /// [`PathRequest::run`]) and sets up the controller ([`Self::with_path`]).
    pub fn new(
        map: Arc<PlanningMap>,
        start: Pose,
        goal: Goal,
        config: NavigatorConfig,
    ) -> Result<Self, PlanError> {
        let path = Self::plan_request(&map, &config, start, goal).run()?;
        Ok(Self::with_path(map, start, goal, config, path))
    }

    /// The plan of the first path (or of a new goal's) from `start` to `goal`, for a caller
    /// that plans where searches belong and then calls [`Self::with_path`].
    pub fn plan_request(
        map: &Arc<PlanningMap>,
        config: &NavigatorConfig,
        start: Pose,
        goal: Goal,
    ) -> PathRequest {
        replan::path_request(map, config, start.position(), goal.position)
    }

    /// Sets up the controller on the global path `path` from `start` to `goal` (what
    /// [`Self::plan_request`] planned; at least two points).
    pub fn with_path(
        map: Arc<PlanningMap>,
        start: Pose,
        goal: Goal,
        config: NavigatorConfig,
        path: Vec<Point2>,
    ) -> Self {
        let mut navigator = Self {
            map: map.clone(),
            exit_map: None,
            config,
            goal,
            path: GlobalPath::new(path),
            dwa: DwaPlanner::new(config.dwa, config.robot),
            behaviour: BehaviourState::default(),
            time_s: 0.0,
            robot_s: 0.0,
            tracks: HashMap::new(),
            memory: ObstacleLayer::new(config.replan.max_obstacle_cells),
            sensed: SensedCells::default(),
            last_replan_s: Real::NEG_INFINITY,
            progress_s: 0.0,
            progress_time_s: 0.0,
            recoveries: 0,
            window: PathWindow::default(),
            moving: Vec::new(),
            searches: 1,
            dwa_summary: None,
            pending: None,
            skipped_plan: false,
        };
        navigator.start_aligning(start);
        navigator.drive_on(map, start.position());
        navigator
    }

    /// Whether the robot, at `pose` at the start of the path, turns on the spot first.
    fn start_aligning(&mut self, pose: Pose) {
        let target = self.path.point_at(self.config.lookahead_m);
        let aligning = self.config.align_heading_rad.is_some_and(|limit| {
            (target - pose.position()).norm() > 1e-9 && bearing_error(pose, target).abs() > limit
        });
        self.behaviour.aligning_since_s = aligning.then_some(self.time_s);
    }

    /// Plans the way to a new goal from `from` inline ([`Self::goal_request`],
    /// [`PathRequest::run`]) and takes it ([`Self::set_goal_path`]); on error the old goal
    /// and path stay.
    pub fn set_goal(&mut self, from: Pose, goal: Goal) -> Result<(), PlanError> {
        self.searches += 1;
        let path = self.goal_request(from, goal).run()?;
        self.take_goal(from, goal, path);
        Ok(())
    }

    /// The plan of the way to a new goal from `from`, for a caller that plans where
    /// searches belong and then calls [`Self::set_goal_path`].
    pub fn goal_request(&self, from: Pose, goal: Goal) -> PathRequest {
        Self::plan_request(self.planning_map(), &self.config, from, goal)
    }

    /// Takes a new goal and the path to it from `from` (what [`Self::goal_request`]
    /// planned): tracking starts afresh on it.
    pub fn set_goal_path(&mut self, from: Pose, goal: Goal, path: Vec<Point2>) {
        self.searches += 1;
        self.take_goal(from, goal, path);
    }

    fn take_goal(&mut self, from: Pose, goal: Goal, path: Vec<Point2>) {
        self.goal = goal;
        self.path = GlobalPath::new(path);
        self.behaviour.way_back = None;
        self.robot_s = 0.0;
        self.report(Behaviour::Tracking);
        self.reset_progress();
        self.recoveries = 0;
        self.behaviour.recovery = None;
        self.start_aligning(from);
    }

    /// The mode of the last step (of the new goal's start after a goal change).
    pub fn mode(&self) -> Mode {
        self.behaviour.mode()
    }

    /// What the last step reported the robot doing.
    pub fn behaviour(&self) -> &Behaviour {
        &self.behaviour.reported
    }

    /// The configuration.
    pub fn config(&self) -> &NavigatorConfig {
        &self.config
    }

    /// The goal.
    pub fn goal(&self) -> Goal {
        self.goal
    }

    /// How many global plans this navigator has had run: its first plan, new goals and
    /// replans (failed ones too; not those the caller could not run).
    pub fn searches(&self) -> usize {
        self.searches
    }

    /// The estimated velocity of a track, m/s (`None` for an unknown id).
    pub fn track_velocity(&self, id: &str) -> Option<Vector2> {
        self.tracks.get(id).map(|t| t.velocity)
    }

    fn report(&mut self, behaviour: Behaviour) {
        self.behaviour.report(behaviour, self.time_s);
    }

    fn reset_progress(&mut self) {
        self.progress_s = self.robot_s;
        self.progress_time_s = self.time_s;
    }

    fn output(
        &mut self,
        command: VelocityCommand,
        behaviour: Behaviour,
        local_goal: Point2,
        replanned: Option<Vec<Point2>>,
    ) -> StepOutput {
        self.report(behaviour.clone());
        let sensed = std::mem::take(&mut self.sensed);
        StepOutput { command, behaviour, local_goal, replanned, dwa: self.dwa_summary.take(), sensed }
    }
}

impl Controller for Navigator {
    fn global_path(&self) -> &[Point2] {
        &self.path.points
    }

    /// The step up to the first replan that is due: the one before the control step, or
    /// the one that ends a recovery.
    fn step(&mut self, observation: &Observation) -> Step {
        let with_discs = peer_discs(observation);
        let observation = with_discs.as_ref().unwrap_or(observation);
        self.pending = None;
        self.leave_zone(observation.pose.position());
        let begun = match self.begin_step(observation) {
            ControlFlow::Continue(begun) => begun,
            ControlFlow::Break(output) => return Step::Command(output),
        };
        if self.replan_due(observation, false) {
            self.pending = Some(Pending::Replan(begun));
            return Step::Plan(self.replan_request(observation));
        }
        self.step_after_replan_check(observation, begun, None)
    }

    /// Goes on from the replan the step asked for. A plan that was not run leaves the old
    /// path, and the next step may ask again at once (no cooldown). With no step waiting,
    /// a fresh step.
    fn resume(&mut self, observation: &Observation, outcome: PlanOutcome) -> Step {
        let with_discs = peer_discs(observation);
        let observation = with_discs.as_ref().unwrap_or(observation);
        let step = match self.pending.take() {
            None => return self.step(observation),
            Some(Pending::Replan(begun)) => {
                let replanned = self.take_replan(outcome);
                // Both replans in one step when the recovery's is due too (a cooldown of zero).
                self.step_after_replan_check(observation, begun, replanned)
            }
            Some(Pending::RecoveryReplan(begun, mut control)) => {
                if let Some(new) = self.take_replan(outcome) {
                    control.replanned = Some(new);
                    self.update_window();
                }
                self.progress_time_s = self.time_s;
                Step::Command(self.control(observation, begun, *control))
            }
        };
        if matches!(step, Step::Command(_)) && std::mem::take(&mut self.skipped_plan) {
            self.last_replan_s = Real::NEG_INFINITY;
        }
        step
    }
}

/// Points on the rim of each peer to treat as an obstacle (breaking a waiting cycle), this
/// many per peer.
const PEER_DISC_POINTS: usize = 16;

/// The observation with the rims of the peers to treat as obstacles among its sensed
/// points (so the DWA keeps clear of them and a replan goes around them); `None` when there
/// is none.
fn peer_discs(observation: &Observation) -> Option<Observation> {
    let obstacles = observation.peers.iter().filter(|p| p.obstacle);
    obstacles.clone().next()?;
    let mut augmented = observation.clone();
    for p in obstacles {
        augmented.points.extend((0..PEER_DISC_POINTS).map(|i| {
            let a = std::f64::consts::TAU * i as Real / PEER_DISC_POINTS as Real;
            p.pose.position() + Vector2::new(a.cos(), a.sin()) * p.radius_m
        }));
    }
    Some(augmented)
}

#[cfg(test)]
mod tests {
    use super::tracks::TrackClass;
    use super::*;
    use crate::local::{Peer, Side, TrackObservation};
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
            nav.step_inline(&observation);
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
        let output = nav.step_inline(&observation);
        assert!(output.command.v_mps.is_finite() && output.command.w_radps.is_finite());
    }

    /// A navigator at rest at (1, 3) heading along its straight path to (19, 3) on a
    /// 20 m x 6 m floor.
    fn on_open_floor(config: NavigatorConfig) -> Navigator {
        let map = Arc::new(PlanningMap::new(OccupancyGrid::free(200, 60, 0.1, Point2::origin())));
        let goal = Goal { position: Point2::new(19.0, 3.0), theta: None };
        Navigator::new(map, Pose::new(1.0, 3.0, 0.0), goal, config).unwrap()
    }

    fn walker(x: Real, y: Real, vx: Real, vy: Real) -> Observation {
        let track = TrackObservation {
            id: "walker".into(),
            position: Point2::new(x, y),
            radius_m: 0.2,
            velocity: Some(Vector2::new(vx, vy)),
        };
        Observation {
            dt_s: 0.1,
            pose: Pose::new(1.0, 3.0, 0.0),
            tracks: vec![track],
            ..Observation::default()
        }
    }

    #[test]
    fn one_step_among_walkers_picks_the_behaviour_the_situation_calls_for() {
        let walker_id = Some("walker".to_string());
        let cases = [
            (
                "a walker coming head-on along the path is evaded",
                walker(3.5, 3.0, -0.5, 0.0),
                Mode::Evade,
                walker_id.as_deref(),
            ),
            (
                "a walker crossing ahead that will clear the path is waited for",
                walker(2.5, 4.0, 0.0, -0.8),
                Mode::Wait,
                walker_id.as_deref(),
            ),
            (
                "a walker ahead going the same way is followed",
                walker(2.2, 3.0, 0.3, 0.0),
                Mode::Follow,
                walker_id.as_deref(),
            ),
            ("a walker far ahead changes nothing", walker(15.0, 3.0, -0.5, 0.0), Mode::Track, None),
            ("nor does one walking away beside the path", walker(2.0, 4.5, 0.0, 0.5), Mode::Track, None),
        ];
        for (situation, observation, mode, whom) in cases {
            let mut nav = on_open_floor(NavigatorConfig::default());
            let output = nav.step_inline(&observation);
            assert_eq!((output.mode(), output.behaviour.track()), (mode, whom), "{situation}");
            assert_eq!(nav.behaviour(), &output.behaviour, "{situation}");
            let mut classic = on_open_floor(NavigatorConfig::default().classic());
            assert_eq!(
                classic.step_inline(&observation).behaviour,
                Behaviour::Tracking,
                "classic: {situation}"
            );
        }
    }

    /// A robot of the fleet at (x, y) heading `theta` at `v` m/s, and whether the robot
    /// observing it has the right of way over it.
    fn peer(x: Real, y: Real, theta: Real, v: Real, right_of_way: bool) -> Observation {
        let peer = Peer {
            id: "r2".into(),
            pose: Pose::new(x, y, theta),
            command: VelocityCommand { v_mps: v, w_radps: 0.0 },
            radius_m: 0.2,
            right_of_way,
            obstacle: false,
        };
        Observation { dt_s: 0.1, pose: Pose::new(1.0, 3.0, 0.0), peers: vec![peer], ..Observation::default() }
    }

    #[test]
    fn a_robot_coming_head_on_is_evaded_only_by_the_one_that_gives_way() {
        let mut giving = on_open_floor(NavigatorConfig::default());
        let output = giving.step_inline(&peer(3.5, 3.0, std::f64::consts::PI, 0.5, false));
        assert!(matches!(&output.behaviour, Behaviour::Evading { track, .. } if track == "r2"), "{output:?}");
        let mut holding = on_open_floor(NavigatorConfig::default());
        let output = holding.step_inline(&peer(3.5, 3.0, std::f64::consts::PI, 0.5, true));
        assert_eq!(output.behaviour, Behaviour::Tracking, "the robot with the right of way holds its line");
        let velocity = holding.tracks["r2"].velocity;
        assert!((velocity - Vector2::new(-0.5, 0.0)).norm() < 1e-12, "the announced velocity: {velocity:?}");
    }

    #[test]
    fn at_a_crossing_the_robot_that_gets_there_first_goes_first() {
        // A robot crossing the path at x = 2.5 from below: waited for while it gets there
        // well before this robot would, not when this robot, much nearer, gets there first.
        let mut later = on_open_floor(NavigatorConfig::default());
        let output = later.step_inline(&peer(2.5, 2.2, std::f64::consts::FRAC_PI_2, 0.5, true));
        assert!(
            matches!(&output.behaviour, Behaviour::Waiting { track: Some(t), .. } if t == "r2"),
            "{output:?}"
        );
        let mut first = on_open_floor(NavigatorConfig::default());
        let output = first.step_inline(&peer(6.0, 0.5, std::f64::consts::FRAC_PI_2, 0.2, false));
        assert_ne!(output.mode(), Mode::Wait, "{output:?}");
    }

    #[test]
    fn a_client_track_on_a_peer_is_that_peer_and_a_cycle_breaker_drives_around_it() {
        let mut nav = on_open_floor(NavigatorConfig::default());
        let mut observation = peer(5.0, 3.0, 0.0, 0.0, false);
        observation.tracks.push(TrackObservation {
            id: "lidar-7".into(),
            position: Point2::new(5.1, 3.05),
            radius_m: 0.25,
            velocity: None,
        });
        nav.step_inline(&observation);
        assert_eq!(nav.tracks.keys().collect::<Vec<_>>(), ["r2"], "not counted twice");
        observation.peers[0].obstacle = true;
        let with_discs = peer_discs(&observation).expect("an obstacle peer");
        assert_eq!(with_discs.points.len(), PEER_DISC_POINTS);
        assert!(with_discs.points.iter().all(|p| ((p - Point2::new(5.0, 3.0)).norm() - 0.2).abs() < 1e-9));
        nav.step_inline(&observation);
        assert!(!nav.tracks.contains_key("r2"), "an obstacle, not a track");
        assert!(peer_discs(&Observation::default()).is_none());
    }

    #[test]
    fn a_walker_evaded_is_passed_on_one_side_beside_the_path() {
        let mut nav = on_open_floor(NavigatorConfig::default());
        let output = nav.step_inline(&walker(3.5, 3.0, -0.5, 0.0));
        let Behaviour::Evading { track, side } = &output.behaviour else { panic!("{:?}", output.behaviour) };
        assert_eq!(track, "walker");
        let class = nav.tracks["walker"].class;
        assert!(
            matches!(class, Some(TrackClass::Evade { side: sign }) if sign.abs() == 1.0 && Side::of(sign) == *side),
            "{class:?} {side:?}"
        );
        // The local goal is beside the path, ahead of the robot.
        assert!(
            output.local_goal.x > 1.0 && (output.local_goal.y - 3.0).abs() > 0.3,
            "{:?}",
            output.local_goal
        );
    }

    fn at_rest(x: Real, y: Real) -> Observation {
        Observation { dt_s: 0.1, pose: Pose::new(x, y, 0.0), ..Observation::default() }
    }

    #[test]
    fn a_replan_the_caller_could_not_run_leaves_the_path_and_is_asked_for_again_at_once() {
        let mut nav = on_open_floor(NavigatorConfig::default());
        let path = nav.global_path().to_vec();
        // 2.5 m off the path (more than the 2 m deviation that asks for a replan).
        let away = at_rest(3.0, 5.5);
        let Step::Plan(request) = nav.step(&away) else { panic!("no replan asked for") };
        assert_eq!(request.request.start, Point2::new(3.0, 5.5));
        assert!(request.overlay.is_some(), "a replan plans around the sensed points");
        let Step::Command(output) = nav.resume(&away, PlanOutcome::NotRun) else { panic!("asked twice") };
        assert!(output.replanned.is_none());
        assert_eq!(nav.global_path(), &path[..]);
        assert!(matches!(nav.step(&away), Step::Plan(_)), "asked again, no cooldown");
        // A plan that found no path keeps the path too, and the cooldown holds.
        let failed = PlanOutcome::Planned(Err(PlanError::InvalidRequest("test".into())));
        let Step::Command(output) = nav.resume(&away, failed) else { panic!("asked twice") };
        assert!(output.replanned.is_none());
        assert_eq!(nav.global_path(), &path[..]);
        assert!(matches!(nav.step(&away), Step::Command(_)), "within the cooldown");
    }

    #[test]
    fn a_goal_the_caller_planned_is_taken_as_it_is() {
        let mut nav = on_open_floor(NavigatorConfig::default());
        let goal = Goal { position: Point2::new(10.0, 1.0), theta: None };
        let from = Pose::new(1.0, 3.0, 0.0);
        let request = nav.goal_request(from, goal);
        assert_eq!((request.request.start, request.request.goal), (from.position(), goal.position));
        assert!(request.overlay.is_none(), "a goal plans on the map as it is");
        let path = request.run().unwrap();
        nav.set_goal_path(from, goal, path.clone());
        assert_eq!(nav.global_path(), &path[..]);
        assert_eq!(nav.goal(), goal);
        assert_eq!(nav.searches(), 2);
    }
}

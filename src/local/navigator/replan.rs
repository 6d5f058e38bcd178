//! Replanning around sensed static obstacles (the robot's own and those its fleet
//! remembers), and onto a changed map (keep-out zones).

use std::collections::BTreeSet;
use std::sync::Arc;

use super::*;
use crate::geom::Point2;
use crate::local::{Observation, PathRequest, PlanOutcome};
use crate::map::{Cell, SensedCells, seen_through};
use crate::plan::postprocess::segment_is_free;
use crate::plan::{PlanRequest, PlanningMap, SmoothOptions};

impl Navigator {
    /// Remembers novel points and decides whether to replan: when they block the path
    /// ahead, when a remembered obstacle of the fleet the robot has not sensed itself lies
    /// on the path within [`ReplanParams::obstacle_horizon_m`], when the robot is far off
    /// the path, or when `force`d (the end of a recovery), and only once the cooldown is
    /// over. True when a replan is due (its time is then recorded); the request is
    /// [`Self::replan_request`].
    pub(super) fn replan_due(&mut self, observation: &Observation, force: bool) -> bool {
        if !self.config.replan.enabled {
            return false;
        }
        let now = self.time_s;
        let novel = self.sense_obstacles(observation);
        if now - self.last_replan_s < self.config.replan.cooldown_s {
            return false;
        }
        let here = observation.pose.position();
        let (_, off_path) =
            self.path.project(here, self.robot_s - PROJECTION_WINDOW_M, self.robot_s + PROJECTION_WINDOW_M);
        let mut blocked = force || off_path > self.config.replan.max_path_deviation_m;
        if !blocked && !novel.is_empty() {
            let ahead = self.config.dwa.reach_m(&self.config.robot) + self.config.lookahead_m;
            blocked = self.blocks_path_ahead(&novel, ahead);
        }
        if !blocked {
            let grid = self.map.grid();
            let shared: Vec<Point2> = self
                .shared_obstacles(observation)
                .filter(|cell| !self.memory.contains(*cell))
                .map(|cell| grid.cell_center(cell))
                .collect();
            blocked =
                !shared.is_empty() && self.blocks_path_ahead(&shared, self.config.replan.obstacle_horizon_m);
        }
        if blocked {
            self.last_replan_s = now;
        }
        blocked
    }

    /// Updates the remembered obstacles from the step's sensing: the remembered cells (the
    /// robot's and the fleet's) that a sensed ray sees through are cleared, the cells of
    /// novel points are marked, the cells unseen for [`ReplanParams::obstacle_ttl_s`] are
    /// forgotten; what was marked and cleared goes to the step's output. Returns the novel
    /// points.
    fn sense_obstacles(&mut self, observation: &Observation) -> Vec<Point2> {
        let now = self.time_s;
        let grid = self.map.grid();
        let novel: Vec<Point2> = self.novel_points(&observation.points).copied().collect();
        let mut candidates: BTreeSet<Cell> = self.memory.cells().collect();
        candidates.extend(observation.obstacles.iter().copied());
        let cleared = seen_through(grid, observation.pose.position(), &observation.points, &candidates);
        let marked: BTreeSet<Cell> = novel.iter().map(|p| grid.world_to_cell(*p)).collect();
        self.memory.clear(&cleared);
        self.memory.mark(marked.iter().copied(), now);
        self.memory.decay(now, self.config.replan.obstacle_ttl_s);
        // The fleet is not told of cells beside a peer: the peer's rim the navigator adds to
        // break a waiting cycle is no sensed obstacle, and would stay behind it as a ghost.
        let shared = marked.into_iter().filter(|cell| !self.near_a_peer(observation, *cell)).collect();
        self.sensed = SensedCells { marked: shared, cleared };
        novel
    }

    /// Whether `cell`'s centre is within a peer's radius, the track margin and a cell of
    /// that peer.
    fn near_a_peer(&self, observation: &Observation, cell: Cell) -> bool {
        let grid = self.map.grid();
        let margin = self.config.replan.track_point_margin_m + grid.resolution_m();
        let p = grid.cell_center(cell);
        observation.peers.iter().any(|peer| (peer.pose.position() - p).norm() <= peer.radius_m + margin)
    }

    /// Whether the path from the robot to `ahead_m` further passes nearer any of `points`
    /// than the robot's radius and static margin. O(path samples x points).
    fn blocks_path_ahead(&self, points: &[Point2], ahead_m: Real) -> bool {
        let radius = self.config.robot.radius_m + self.config.dwa.static_margin_m;
        let mut s = self.robot_s;
        let mut budget = MAX_PATH_SAMPLES;
        while s <= (self.robot_s + ahead_m).min(self.path.length_m()) && budget > 0 {
            let q = self.path.point_at(s);
            if points.iter().any(|p| (p - q).norm() < radius) {
                return true;
            }
            s += PATH_STEP_M;
            budget -= 1;
        }
        false
    }

    /// The fleet's remembered cells this robot plans around: all but those within its
    /// radius and two cells of itself, or within a peer's radius, the track margin and a
    /// cell of that peer (where the robot or the peer may have been sensed: neither is a
    /// static obstacle).
    fn shared_obstacles<'a>(&'a self, observation: &'a Observation) -> impl Iterator<Item = Cell> + 'a {
        let grid = self.map.grid();
        let here = observation.pose.position();
        let keep_clear = self.config.robot.radius_m + 2.0 * grid.resolution_m();
        observation.obstacles.iter().copied().filter(move |cell| {
            (grid.cell_center(*cell) - here).norm() > keep_clear && !self.near_a_peer(observation, *cell)
        })
    }

    /// The replan [`Self::replan_due`] found due, for the caller to run: from the robot's
    /// position on the map plus its remembered cells (all but those within its radius and
    /// two cells of itself, where the robot itself may have been seen) and the fleet's
    /// ([`Self::shared_obstacles`]).
    pub(super) fn replan_request(&self, observation: &Observation) -> PathRequest {
        let here = observation.pose.position();
        let grid = self.map.grid();
        let keep_clear = self.config.robot.radius_m + 2.0 * grid.resolution_m();
        let mut cells: BTreeSet<Cell> =
            self.memory.cells().filter(|cell| (grid.cell_center(*cell) - here).norm() > keep_clear).collect();
        cells.extend(self.shared_obstacles(observation));
        let mut request = self.path_request(here, self.goal.position);
        request.overlay = Some(cells.into_iter().collect());
        request
    }

    /// A plan of the smoothed global path from `start` to `goal` with the navigator's
    /// settings, on its map as it is.
    pub(super) fn path_request(&self, start: Point2, goal: Point2) -> PathRequest {
        path_request(self.planning_map(), &self.config, start, goal)
    }

    /// Switches to `map` (the same map with other keep-out zones, say), so the DWA and
    /// every later plan see it. When the global path is no longer free on it for the
    /// planning radius ([`crate::plan::postprocess::segment_is_free`]), plans anew from
    /// `from` to the goal, inline (the caller runs this where plans run), and takes that
    /// path: `Ok(true)`. A failed plan keeps the old path on the new map (the DWA still
    /// keeps out of what the map blocks). O(path points) when no plan is needed.
    pub fn change_map(&mut self, map: Arc<PlanningMap>, from: Pose) -> Result<bool, PlanError> {
        self.drive_on(map, from.position());
        let request = self.path_request(from.position(), self.goal.position);
        let clearance = self.planning_map().clearance(request.request.unknown_is_free);
        let radius = request.request.robot_radius_m;
        let free = self.path.points.windows(2).all(|w| segment_is_free(w[0], w[1], clearance, radius));
        if free {
            return Ok(false);
        }
        self.searches += 1;
        let points = request.run()?;
        self.apply_replan(&points);
        self.reset_progress();
        self.start_aligning(from);
        Ok(true)
    }

    /// Drives on `map` from `here`: at once, unless the robot stands in one of its
    /// keep-out zones (nearer the zones' cells than its radius, but clear on the map
    /// without them). Then the DWA drives on the map without the zones, so the robot can
    /// follow its path out, and [`Self::leave_zone`] takes `map` once it is out; plans
    /// run on `map` all along.
    pub(super) fn drive_on(&mut self, map: Arc<PlanningMap>, here: Point2) {
        self.map = map.clone();
        self.exit_map = None;
        if let Some(base) = map.keep_out_base()
            && self.held_by_zone(&map, here)
        {
            self.map = base.clone();
            self.exit_map = Some(map);
        }
    }

    /// Takes the map with the zones once the robot at `here` is out of them (the start of
    /// every step).
    pub(super) fn leave_zone(&mut self, here: Point2) {
        if let Some(map) = &self.exit_map
            && !self.held_by_zone(map, here)
        {
            self.map = self.exit_map.take().expect("checked");
        }
    }

    /// Whether `here` is nearer than the robot's radius to a keep-out zone of `map`: to
    /// what `map` blocks, and nearer that than to what its base map blocks.
    fn held_by_zone(&self, map: &PlanningMap, here: Point2) -> bool {
        let Some(base) = map.keep_out_base() else { return false };
        let unknown = self.config.unknown_is_free;
        let with_zones = map.clearance(unknown).clearance_at(here);
        with_zones < self.config.robot.radius_m && with_zones < base.clearance(unknown).clearance_at(here)
    }

    /// The map plans run on: the map with the zones even while the robot leaves one.
    pub(super) fn planning_map(&self) -> &Arc<PlanningMap> {
        self.exit_map.as_ref().unwrap_or(&self.map)
    }

    /// Takes a replanned path: the reference, progress and way back start afresh on it.
    pub(super) fn apply_replan(&mut self, points: &[Point2]) {
        self.path = GlobalPath::new(points.to_vec());
        self.behaviour.way_back = None;
        self.robot_s = 0.0;
        // Progress is measured on the new path from here on, but a replan is not progress:
        // the stuck timer keeps running, or a robot pinned where every new path looks
        // blocked would replan every cooldown and never recover.
        self.progress_s = 0.0;
    }

    /// What a replan's outcome gives the step: the new path when there is one. A plan the
    /// caller could not run leaves the path as it is and lets the next step ask again at
    /// once (no cooldown: `resume` lifts it when the step is done).
    pub(super) fn take_replan(&mut self, outcome: PlanOutcome) -> Option<Vec<Point2>> {
        match outcome {
            PlanOutcome::Planned(result) => {
                self.searches += 1;
                let points = result.ok()?;
                self.apply_replan(&points);
                Some(points)
            }
            PlanOutcome::NotRun => {
                self.skipped_plan = true;
                None
            }
        }
    }
}

/// A plan of the smoothed global path from `start` to `goal` with the navigator's
/// settings, on `map` as it is.
pub(super) fn path_request(
    map: &Arc<PlanningMap>,
    config: &NavigatorConfig,
    start: Point2,
    goal: Point2,
) -> PathRequest {
    let mut request = PlanRequest::new(start, goal);
    request.planner = config.planner;
    request.robot_radius_m = config.robot.radius_m + config.plan_margin_m.max(0.0);
    request.unknown_is_free = config.unknown_is_free;
    request.limits = config.plan_limits;
    request.smooth = SmoothOptions { max_curvature: config.max_curvature_per_m, ..SmoothOptions::default() };
    PathRequest { map: map.clone(), overlay: None, request }
}

//! Replanning around sensed static obstacles, and onto a changed map (keep-out zones).

use std::sync::Arc;

use super::*;
use crate::geom::Point2;
use crate::local::{Observation, PathRequest, PlanOutcome};
use crate::map::Cell;
use crate::plan::postprocess::segment_is_free;
use crate::plan::{PlanRequest, PlanningMap, SmoothOptions};

impl Navigator {
    /// Remembers novel points and decides whether to replan: when they block the path
    /// ahead, when the robot is far off the path, or when `force`d (the end of a recovery),
    /// and only once the cooldown is over. True when a replan is due (its time is then
    /// recorded); the request is [`Self::replan_request`].
    pub(super) fn replan_due(&mut self, observation: &Observation, force: bool) -> bool {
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
        let (_, off_path) =
            self.path.project(here, self.robot_s - PROJECTION_WINDOW_M, self.robot_s + PROJECTION_WINDOW_M);
        let mut blocked = force || off_path > self.config.replan.max_path_deviation_m;
        if !blocked && !novel.is_empty() {
            let ahead = self.config.dwa.reach_m(&self.config.robot) + self.config.lookahead_m;
            let mut s = self.robot_s;
            let mut budget = MAX_PATH_SAMPLES;
            while s <= (self.robot_s + ahead).min(self.path.length_m()) && !blocked && budget > 0 {
                let q = self.path.point_at(s);
                blocked = novel.iter().any(|p| (p - q).norm() < radius);
                s += PATH_STEP_M;
                budget -= 1;
            }
        }
        if blocked {
            self.last_replan_s = now;
        }
        blocked
    }

    /// The replan [`Self::replan_due`] found due, for the caller to run: from `here` on the
    /// map plus the remembered points (all but those within the robot's radius and two
    /// cells of `here`, where the robot itself may have been seen).
    pub(super) fn replan_request(&self, here: Point2) -> PathRequest {
        let grid = self.map.grid();
        let keep_clear = self.config.robot.radius_m + 2.0 * grid.resolution_m();
        let mut cells: Vec<Cell> = self
            .memory
            .keys()
            .copied()
            .filter(|cell| (grid.cell_center(*cell) - here).norm() > keep_clear)
            .collect();
        cells.sort_unstable();
        let mut request = self.path_request(here, self.goal.position);
        request.overlay = Some(cells);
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

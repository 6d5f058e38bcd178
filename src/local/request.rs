//! The global plans a controller asks its caller for: [`PathRequest`] (what to plan, on
//! which map, with which sensed obstacles added) and [`PlanOutcome`] (what became of it).
//!
//! A controller never searches itself ([`super::Controller`]): it hands one of these to
//! the caller, which runs it with [`PathRequest::run`] wherever searches belong.

use std::sync::Arc;

use crate::geom::Point2;
use crate::map::Cell;
use crate::plan::{PlanError, PlanRequest, PlanningMap, plan};

/// A global plan a controller needs: the search ([`PlanRequest`]: start, goal, planner,
/// robot radius, limits, smoothing) on a map, with the sensed obstacles the map lacks.
#[derive(Clone, Debug)]
pub struct PathRequest {
    /// The map to plan on.
    pub map: Arc<PlanningMap>,
    /// The sensed-obstacle overlay: cells planned as occupied on a copy of the map
    /// (`None`: the map as it is, without a copy; [`PlanningMap::with_overlay`]), sorted.
    pub overlay: Option<Vec<Cell>>,
    /// The search.
    pub request: PlanRequest,
}

impl PathRequest {
    /// Runs the plan: the smoothed path when it has two points or more, else the raw one,
    /// else the straight line from start to goal. Pure and deterministic; it takes as long
    /// as the search ([`crate::plan::plan`], bounded by the request's limits).
    pub fn run(&self) -> Result<Vec<Point2>, PlanError> {
        let result = match &self.overlay {
            None => plan(&self.map, &self.request)?,
            // The copy keeps the map's keep-out layer: a start in a zone still leaves it.
            Some(cells) => plan(&self.map.with_overlay(cells), &self.request)?,
        };
        let mut points =
            if result.smoothed.points.len() >= 2 { result.smoothed.points } else { result.raw.points };
        if points.len() < 2 {
            points = vec![self.request.start, self.request.goal];
        }
        Ok(points)
    }
}

/// What became of a [`PathRequest`], for [`super::Controller::resume`].
#[derive(Clone, Debug, PartialEq)]
pub enum PlanOutcome {
    /// The caller ran it: the path, or why there is none.
    Planned(Result<Vec<Point2>, PlanError>),
    /// The caller could not run it in time (the service when every planning slot is busy):
    /// the controller goes on with its current path and may ask again at its next step.
    NotRun,
}

//! Why a plan fails: [`PlanError`], and [`Endpoint`], the end of a request at fault.

use std::time::Duration;

use crate::geom::Real;

/// Which end of a request is at fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endpoint {
    /// The start.
    Start,
    /// The goal.
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Start => "start",
            Self::Goal => "goal",
        })
    }
}

/// Why a plan failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The start or goal lies outside the map.
    #[error("{0} ({1:.3}, {2:.3}) is outside the map")]
    OutsideMap(Endpoint, Real, Real),
    /// The start or goal is on an occupied cell.
    #[error("{0} ({1:.3}, {2:.3}) is on an occupied cell")]
    Occupied(Endpoint, Real, Real),
    /// The start or goal is on an unknown cell, and unknown cells block
    /// (`unknown_is_free` is false).
    #[error("{0} ({1:.3}, {2:.3}) is on an unknown cell, which blocks unless `unknown_is_free` is set")]
    Unknown(Endpoint, Real, Real),
    /// The start or goal is free but closer to an obstacle than the robot radius.
    #[error(
        "{endpoint} is {clearance_m:.3} m from an obstacle, closer than the robot radius {radius_m:.3} m"
    )]
    TooClose {
        /// Which end.
        endpoint: Endpoint,
        /// Its clearance, metres.
        clearance_m: Real,
        /// The robot radius, metres.
        radius_m: Real,
    },
    /// The start or goal lies in a keep-out zone or nearer one than the robot's radius
    /// (and is clear of the map's own obstacles); for the start, only when no free point
    /// outside the zones can be reached from it.
    #[error("{0} ({1:.3}, {2:.3}) is in a keep-out zone, or nearer one than the robot's radius")]
    InKeepOut(Endpoint, Real, Real),
    /// A request field is out of range (non-finite coordinates, negative radius...).
    #[error("invalid request: {0}")]
    InvalidRequest(String),
    /// The start and the goal lie in different connected components of the traversable
    /// cells for the robot radius ([`Components`](super::Components)): no search can join them. Known before
    /// any search runs.
    #[error(
        "goal ({goal_x:.3}, {goal_y:.3}) cannot be reached from the start: for a robot of radius {radius_m:.3} m it lies in a region of free space the start's does not connect to"
    )]
    GoalUnreachable {
        /// The goal, world metres.
        goal_x: Real,
        /// The goal, world metres.
        goal_y: Real,
        /// The robot radius, metres.
        radius_m: Real,
    },
    /// The search exhausted every reachable cell without meeting the goal. [`plan`](super::plan())
    /// reports an unreachable goal as [`PlanError::GoalUnreachable`] before searching, so
    /// this comes only from a bare [`SearchState::search`](super::SearchState::search).
    #[error("no path from start to goal")]
    NoPath,
    /// `strict_curvature` is set and a corner of the simplified path cannot be rounded
    /// within the curvature limit (its segments are too short, a collision-free curve
    /// had to be tighter, or it stays sharp).
    #[error(
        "corner {vertex} of the simplified path, at ({x:.3}, {y:.3}), {}, over the curvature limit {limit_per_m:.3} 1/m (strict_curvature)",
        match curvature_per_m { Some(k) => format!("needs curvature {k:.3} 1/m"), None => "stays sharp".to_string() }
    )]
    CurvatureUnmet {
        /// The corner's index in the simplified path's points.
        vertex: usize,
        /// The corner, world metres.
        x: Real,
        /// The corner, world metres.
        y: Real,
        /// The peak curvature of its curves, 1/m; `None` when it stays sharp.
        curvature_per_m: Option<Real>,
        /// The limit, 1/m.
        limit_per_m: Real,
    },
    /// The search hit `max_expansions`.
    #[error("search stopped after {0} expansions (the limit)")]
    ExpansionLimit(usize),
    /// The search hit its timeout.
    #[error("search stopped at its {0:?} deadline")]
    Timeout(Duration),
}

//! `POST /v1/plan`: the request body, and the response that is also `plan --json`'s object.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::geom::Point2;
use crate::plan::smooth::{CornerOutcome, CornerReport, SmoothReport};
use crate::plan::{
    Heuristic, PathReport, Plan, PlanError, PlanLimits, PlanRequest, PlannerKind, SearchStats,
};

/// A point in the map frame, metres.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct XyBody {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
}

/// A goal in the map frame: a point and, optionally, the heading to arrive with.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GoalXyBody {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading at the goal, radians counter-clockwise from +x: the last of the smoothed
    /// path's `headings` (absent: the path's tangent there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
}

/// `POST /v1/plan`: one global plan on a stored map. A key not listed here is refused
/// (`bad_request`, naming it).
#[derive(Clone, Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequestBody {
    /// The map's id.
    pub map_id: String,
    /// Start, world metres.
    pub start: XyBody,
    /// Goal, world metres, with an optional heading.
    pub goal: GoalXyBody,
    /// Planner (default improved).
    #[serde(default)]
    pub planner: PlannerKind,
    /// Heuristic (default chebyshev).
    #[serde(default)]
    pub heuristic: Heuristic,
    /// Robot radius, metres (default 0): cells with less clearance are not traversable.
    #[serde(default)]
    pub robot_radius: Option<f64>,
    /// Largest curvature of the smoothed path, 1/m.
    #[serde(default)]
    pub max_curvature: Option<f64>,
    /// Planner deadline, milliseconds (capped by the server's limit).
    #[serde(default)]
    pub timeout_ms: Option<u64>,
    /// Whether unknown cells are traversable (default false). When false, a start or
    /// goal on an unknown cell is refused with `start_unknown` or `goal_unknown`.
    #[serde(default)]
    pub unknown_is_free: bool,
    /// Whether a corner the smoothing cannot round within `max_curvature` fails the plan
    /// with `curvature_unmet`, naming the corner (default false: such corners are only
    /// reported in `smoothing`).
    #[serde(default)]
    pub strict_curvature: bool,
}

impl PlanRequestBody {
    /// The core request, with `limits` (the configuration's, see
    /// `AppState::plan_limits`); a field out of range is [`PlanError::InvalidRequest`].
    pub fn to_request(&self, limits: PlanLimits) -> Result<PlanRequest, PlanError> {
        let mut request =
            PlanRequest::new(Point2::new(self.start.x, self.start.y), Point2::new(self.goal.x, self.goal.y));
        request.planner = self.planner;
        request.heuristic = self.heuristic;
        request.unknown_is_free = self.unknown_is_free;
        request.strict_curvature = self.strict_curvature;
        if let Some(theta) = self.goal.theta {
            if !theta.is_finite() {
                return Err(PlanError::InvalidRequest(format!("goal.theta must be finite, got {theta}")));
            }
            request.goal_theta = Some(theta);
        }
        if let Some(radius) = self.robot_radius {
            if !(radius.is_finite() && radius >= 0.0) {
                return Err(PlanError::InvalidRequest(format!("robot_radius must be >= 0, got {radius}")));
            }
            request.robot_radius_m = radius;
        }
        if let Some(curvature) = self.max_curvature {
            if !(curvature.is_finite() && curvature > 0.0) {
                return Err(PlanError::InvalidRequest(format!("max_curvature must be > 0, got {curvature}")));
            }
            request.smooth.max_curvature = curvature;
        }
        let goal = XyBody { x: self.goal.x, y: self.goal.y };
        for (name, p) in [("start", self.start), ("goal", goal)] {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(PlanError::InvalidRequest(format!("{name} must have finite coordinates")));
            }
        }
        request.limits = limits;
        Ok(request)
    }
}

/// One global plan: the `plan --json` object and the `POST /v1/plan` response body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanResponse {
    /// Whether a path was found (always true in a successful response: failures are errors).
    pub found: bool,
    /// The planner that ran: `classic` or `improved`.
    pub planner: PlannerKind,
    /// Whether the improved planner's pruned search exhausted and the full
    /// 8-neighbourhood was searched instead.
    pub fallback: bool,
    /// Search statistics.
    pub search: SearchSummary,
    /// The raw, simplified and smoothed paths with their metrics.
    pub paths: PlanPaths,
    /// What the corner smoothing did.
    pub smoothing: SmoothingSummary,
    /// The map's revision the plan ran on (`POST /v1/plan`; absent from `plan --json`):
    /// it counts the changes of the map's keep-out zones, which every plan avoids.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_revision: Option<u64>,
    /// When the start stood in a keep-out zone (or nearer one than the robot's radius):
    /// the first point `[x, y]` of the path outside the zones, reached by the shortest
    /// way; the paths go there first. Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keep_out_exit: Option<[f64; 2]>,
}

/// Search statistics of one plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SearchSummary {
    /// Nodes expanded by the search (Table 2's "planning nodes").
    pub expanded: u64,
    /// Distinct cells ever put on the open list (Figure 7's shaded "search cost").
    pub opened: u64,
    /// Search time, milliseconds.
    pub time_ms: f64,
}

/// The three stages of the path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanPaths {
    /// The search's path through cell centres, from the start point to the goal point.
    pub raw: PathMetrics,
    /// After collinear and redundant turning point removal (line of sight on the inflated map).
    pub simplified: PathMetrics,
    /// After curvature-continuous Bezier corner smoothing, sampled at the request's spacing.
    pub smoothed: PathMetrics,
}

/// A path and the paper's metrics of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PathMetrics {
    /// Points `[x, y]`, world metres in the map frame, rounded to the micrometre.
    #[schema(value_type = Vec<Vec<f64>>)]
    pub points: Vec<[f64; 2]>,
    /// Length, metres.
    pub length_m: f64,
    /// Sum of the absolute heading changes along the path, degrees (Table 2's "angle of divergence").
    pub turning_angle_deg: f64,
    /// Turning points (Table 2's "inflections"). For the smoothed path: the corners it
    /// rounds or keeps, not its samples.
    pub turning_points: u64,
    /// The smoothed path only: the heading at each point, radians counter-clockwise from
    /// +x, one per point (the path's tangent; the last one the goal's `theta` when the
    /// request gave one), rounded to the microradian.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub headings: Option<Vec<f64>>,
}

/// Outcome of the corner smoothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SmoothingSummary {
    /// The curvature limit the smoothing aimed for, 1/m.
    pub curvature_limit_per_m: f64,
    /// Largest peak curvature of the curves actually used, 1/m (0 when none).
    pub max_curvature_per_m: f64,
    /// Corners rounded with the full-size curve.
    pub smoothed: u64,
    /// Corners rounded with a tighter curve because the full one collided.
    pub tightened: u64,
    /// Corners left sharp (no collision-free curve, or a hairpin).
    pub kept_sharp: u64,
    /// Curved corners whose curvature exceeds the limit (segments too short, or tightened).
    pub over_limit: u64,
    /// Every corner of the simplified path, in order.
    pub corners: Vec<CornerSummary>,
}

/// One corner of the simplified path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CornerSummary {
    /// Index of the corner in `paths.simplified.points`.
    pub vertex: u64,
    /// Deflection angle, degrees (0 = straight on).
    pub deflection_deg: f64,
    /// Distance from the corner at which the curves start, metres (0 when sharp).
    pub d_m: f64,
    /// Peak curvature of the curves, 1/m; null when the corner stays sharp.
    pub curvature_per_m: Option<f64>,
    /// Whether the curves had to shrink to fit the adjacent segments (the curvature then
    /// exceeds the limit).
    pub limited_by_segments: bool,
    /// What became of the corner.
    pub outcome: CornerOutcome,
}

/// Rounds metres to the micrometre (radians to the microradian), so printed coordinates
/// carry no float noise.
fn micrometres(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

impl From<&PathReport> for PathMetrics {
    fn from(path: &PathReport) -> Self {
        Self {
            points: path.points.iter().map(|p| [micrometres(p.x), micrometres(p.y)]).collect(),
            length_m: path.length_m,
            turning_angle_deg: path.turning_angle_deg,
            turning_points: path.turning_points as u64,
            headings: None,
        }
    }
}

impl From<&SearchStats> for SearchSummary {
    fn from(search: &SearchStats) -> Self {
        Self { expanded: search.expanded as u64, opened: search.opened as u64, time_ms: search.time_ms }
    }
}

impl From<&CornerReport> for CornerSummary {
    fn from(corner: &CornerReport) -> Self {
        Self {
            vertex: corner.vertex as u64,
            deflection_deg: corner.deflection_deg,
            d_m: corner.d_m,
            curvature_per_m: corner.curvature_per_m,
            limited_by_segments: corner.limited_by_segments,
            outcome: corner.outcome,
        }
    }
}

impl From<&SmoothReport> for SmoothingSummary {
    fn from(report: &SmoothReport) -> Self {
        Self {
            curvature_limit_per_m: report.curvature_limit_per_m,
            max_curvature_per_m: report.max_curvature_per_m,
            smoothed: report.smoothed as u64,
            tightened: report.tightened as u64,
            kept_sharp: report.kept_sharp as u64,
            over_limit: report.over_limit as u64,
            corners: report.corners.iter().map(CornerSummary::from).collect(),
        }
    }
}

impl From<&Plan> for PlanResponse {
    fn from(plan: &Plan) -> Self {
        Self {
            found: true,
            planner: plan.planner,
            fallback: plan.search.fallback,
            search: SearchSummary::from(&plan.search),
            paths: PlanPaths {
                raw: PathMetrics::from(&plan.raw),
                simplified: PathMetrics::from(&plan.simplified),
                smoothed: PathMetrics {
                    headings: Some(plan.headings.iter().map(|&h| micrometres(h)).collect()),
                    ..PathMetrics::from(&plan.smoothed)
                },
            },
            smoothing: SmoothingSummary::from(&plan.smoothing),
            map_revision: None,
            keep_out_exit: plan.keep_out_exit.map(|p| [p.x, p.y]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_outcomes_serialise_to_their_snake_case_names() {
        for (outcome, name) in [
            (CornerOutcome::Smoothed, "smoothed"),
            (CornerOutcome::Tightened, "tightened"),
            (CornerOutcome::KeptSharp, "kept_sharp"),
        ] {
            let json = serde_json::to_string(&outcome).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            assert_eq!(serde_json::from_str::<CornerOutcome>(&json).unwrap(), outcome);
        }
    }
}

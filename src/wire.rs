//! Wire types shared by the command line (`plan --json`) and the service (`POST /v1/plan`).
//!
//! These are the JSON objects people's scripts rely on (issue 2, "Command line"): keep
//! existing fields, add new ones freely. The core never sees them; each converts from a
//! core type with `From`. Doc comments here become the OpenAPI descriptions.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::plan::smooth::{CornerOutcome, CornerReport, SmoothReport};
use crate::plan::{PathReport, Plan, SearchStats};

/// One global plan: the `plan --json` object and the `POST /v1/plan` response body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanResponse {
    /// Whether a path was found (always true in a successful response: failures are errors).
    pub found: bool,
    /// The planner that ran: `classic` or `improved`.
    pub planner: String,
    /// Whether the improved planner's pruned search exhausted and the full
    /// 8-neighbourhood was searched instead.
    pub fallback: bool,
    /// Search statistics.
    pub search: SearchSummary,
    /// The raw, simplified and smoothed paths with their metrics.
    pub paths: PlanPaths,
    /// What the corner smoothing did.
    pub smoothing: SmoothingSummary,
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
    /// `smoothed`, `tightened` or `kept_sharp`.
    pub outcome: String,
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

/// The wire name of a corner outcome.
pub fn outcome_name(outcome: CornerOutcome) -> &'static str {
    match outcome {
        CornerOutcome::Smoothed => "smoothed",
        CornerOutcome::Tightened => "tightened",
        CornerOutcome::KeptSharp => "kept_sharp",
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
            outcome: outcome_name(corner.outcome).to_string(),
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
            planner: plan.planner.name().to_string(),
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
        }
    }
}

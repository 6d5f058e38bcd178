//! The evaluation G = sigma (alpha heading + beta dist + gamma velocity) of the paper's
//! equations 14-17 plus the two fusion terms of section 4 (closeness of the trajectory's end
//! to the global path, progress along it): the terms of each trajectory, their
//! normalisation over the set, and the choice of the command.

use super::super::{RobotLimits, VelocityCommand};
use super::heading::{signed_angle, unwrapped_heading_error};
use super::path::{PathCandidates, keep_for_box, nearest_of};
use super::{Candidate, DwaChoice, DwaParams, DwaQuery, DynamicWindow, Normalization};
use crate::geom::{Real, Vector2};

/// Fills in each candidate's dynamic gap (from `dynamic_gap_m`) and its heading, path and
/// progress terms; the candidates come in groups of `nv` speeds per yaw rate, whose end
/// headings are `end_headings`. The trajectories of one yaw rate end close together: the
/// path points that can be nearest to any of them are picked once per yaw rate. The heading
/// term counts the turn the arc makes, not only where its end heading points (a departure
/// from equation 15, see `unwrapped_heading_error`).
pub(super) fn score_terms(
    params: &DwaParams,
    query: &DwaQuery<'_>,
    end_headings: &[Vector2],
    dynamic_gap_m: &[f32],
    nv: usize,
    path: &mut PathCandidates,
    candidates: &mut [Candidate],
) {
    let p = params;
    let (here, cap) = (query.pose.position(), p.clearance_cap_m);
    let horizon = p.steps() as Real * p.sim_step_s;
    let heading_now = Vector2::new(query.pose.theta.cos(), query.pose.theta.sin());
    let goal_bearing = signed_angle(heading_now, query.local_goal - here);
    let PathCandidates { fan, near } = path;
    let (lo, hi) = bounding_box(candidates);
    query.path.candidates_for_box(here + lo, here + hi, &mut fan.points, &mut fan.s_m);
    for (wi, group) in candidates.chunks_mut(nv).enumerate() {
        let (lo, hi) = bounding_box(group);
        keep_for_box(&fan.points, &fan.s_m, here + lo, here + hi, &mut near.points, &mut near.s_m);
        for (j, cand) in group.iter_mut().enumerate() {
            let end = here + cand.end;
            let to_goal = query.local_goal - end;
            let heading_err = if to_goal.norm() < 1e-6 {
                0.0
            } else {
                let end_err = signed_angle(end_headings[wi], to_goal);
                unwrapped_heading_error(cand.w * horizon, end_err, goal_bearing)
            };
            let (path_dist, s_end) = nearest_of(&near.points, &near.s_m, end).unwrap_or((0.0, 0.0));
            cand.dynamic_gap = (dynamic_gap_m[wi * nv + j] as Real).min(cap);
            cand.heading = 180.0 - heading_err.to_degrees();
            cand.path_closeness = p.path_distance_cap_m - path_dist.min(p.path_distance_cap_m);
            cand.progress = s_end;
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

/// The command: the best by G among the safe candidates (admissible and keeping the
/// required gap to moving obstacles); when none is safe, among the admissible ones that
/// keep the largest gap; when none is admissible, the hardest braking of `window`.
pub(super) fn choose(
    params: &DwaParams,
    limits: &RobotLimits,
    query: &DwaQuery<'_>,
    window: DynamicWindow,
    candidates: &[Candidate],
) -> DwaChoice {
    let cap = params.clearance_cap_m;
    let n_sampled = candidates.len();
    let n_safe = candidates.iter().filter(|c| c.admissible && c.dynamic_gap >= query.dynamic_gap_m).count();
    let chosen = if n_safe > 0 {
        let gap = query.dynamic_gap_m;
        best_by_score(params, limits, query, candidates, |c| c.admissible && c.dynamic_gap >= gap)
    } else if candidates.iter().any(|c| c.admissible) {
        // No trajectory keeps the gap: keep as much of it as possible.
        let best_gap =
            candidates.iter().filter(|c| c.admissible).map(|c| c.dynamic_gap).fold(Real::MIN, Real::max);
        let keep = |c: &Candidate| c.admissible && c.dynamic_gap >= best_gap - 1e-3;
        best_by_score(params, limits, query, candidates, keep)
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
            static_gap_m: candidates.iter().map(|c| c.static_gap).fold(cap, Real::min),
            dynamic_gap_m: candidates.iter().map(|c| c.dynamic_gap).fold(cap, Real::min),
            safe: false,
            n_safe,
            n_sampled,
        },
    }
}

/// The five terms of one candidate: heading, clearance (the smaller gap, capped), velocity
/// (above the lowest possible), path closeness and progress (above the least in the set,
/// `progress_floor`).
fn terms(params: &DwaParams, v_floor: Real, progress_floor: Real, c: &Candidate) -> [Real; 5] {
    [
        c.heading,
        c.static_gap.min(c.dynamic_gap).clamp(0.0, params.clearance_cap_m),
        c.v - v_floor,
        c.path_closeness,
        c.progress - progress_floor,
    ]
}

/// The normalisation of each term over the set (equations 15-17, or min-max).
struct Normalise {
    normalization: Normalization,
    lo: [Real; 5],
    hi: [Real; 5],
    sum: [Real; 5],
}

impl Normalise {
    /// Over the terms of the set.
    fn over(normalization: Normalization, set: impl Iterator<Item = [Real; 5]>) -> Self {
        let mut lo = [Real::INFINITY; 5];
        let mut hi = [Real::NEG_INFINITY; 5];
        let mut sum = [0.0; 5];
        for terms in set {
            for (i, t) in terms.into_iter().enumerate() {
                lo[i] = lo[i].min(t);
                hi[i] = hi[i].max(t);
                sum[i] += t;
            }
        }
        Self { normalization, lo, hi, sum }
    }

    /// Term `i` of value `t`, normalised (0 when the set does not vary in it).
    fn term(&self, i: usize, t: Real) -> Real {
        let (lo, hi, sum) = (&self.lo, &self.hi, &self.sum);
        match self.normalization {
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
        }
    }
}

/// The candidate with the largest G among those passing `keep` (the first of equals).
fn best_by_score(
    params: &DwaParams,
    limits: &RobotLimits,
    query: &DwaQuery<'_>,
    candidates: &[Candidate],
    keep: impl Fn(&Candidate) -> bool,
) -> Option<Candidate> {
    let p = params;
    let set = || candidates.iter().filter(|c| keep(c));
    let v_floor = limits.min_speed_mps.min(0.0);
    let progress_floor = set().map(|c| c.progress).fold(Real::INFINITY, Real::min);
    let terms = |c: &Candidate| terms(p, v_floor, progress_floor, c);
    let path_scale = if query.path.points.is_empty() { 0.0 } else { query.path_weight_scale };
    let weights = [
        p.heading_weight,
        p.clearance_weight,
        p.velocity_weight,
        p.path_weight * path_scale,
        p.progress_weight * path_scale,
    ];
    let norm = Normalise::over(p.normalization, set().map(terms));
    let mut best: Option<(Real, Candidate)> = None;
    for c in set() {
        let t = terms(c);
        let g = p.sigma * (0..5).map(|i| weights[i] * norm.term(i, t[i])).sum::<Real>();
        if best.is_none_or(|(b, _)| g > b) {
            best = Some((g, *c));
        }
    }
    best.map(|(_, c)| c)
}

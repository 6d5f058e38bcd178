//! The static check of one trajectory: its smallest surface gap to the static obstacles (the
//! map, the sensed points and the obstacles at rest) up to its first contact, and the
//! distance travelled before that contact, for the admissibility rule of equation 13.
//!
//! Contacts are decided on lower bounds, and exactly where the map's per-cell bounds straddle
//! the contact threshold (the exact square distance, or the last exact value less the distance
//! travelled since). Every source is (nearly) 1-Lipschitz, so the poses that can neither lower
//! the smallest gap nor touch are skipped.

use super::super::RobotLimits;
use super::fast::{PaddedCells, truncate_below};
use super::window::is_admissible;
use super::{Candidate, DwaParams, ObstacleField};
use crate::geom::{Point2, Real, Vector2};
use crate::map::{CLEARANCE_BAND_CELLS, CLEARANCE_OVER_CELLS, ClearanceMap};

/// A robot inside the static margin may take an arc whose chord over this much of its
/// start leads up the clearance gradient, seconds (capped at the horizon).
const ESCAPE_CHORD_S: Real = 1.0;

/// The static obstacles as the trajectories of one control step see them: the map (per-cell
/// clearance, refined by the exact square distance near contact), the sensed points and the
/// obstacles at rest.
pub(super) struct StaticPass<'a> {
    field: &'a ObstacleField<'a>,
    limits: &'a RobotLimits,
    /// Clearance cap, metres: the smallest gap reported is at most this.
    cap: Real,
    /// The map's per-cell clearance, indexed from robot-relative positions.
    table: Option<MapTable<'a>>,
    /// Whether the map is the only static source (no sensed points, none at rest).
    map_only: bool,
    resting: &'a [(Point2, Real)],
    here: Point2,
    radius: Real,
    slack: Real,
    /// How far the exact map distance can lie below the per-cell value.
    map_bias: Real,
    /// Exact map distances are capped here (less the bias).
    near_contact: Real,
    /// Surface gap below which a pose touches.
    contact_m: Real,
    /// Rollout step, seconds.
    dt_s: Real,
    /// Set when the robot starts inside the static margin.
    escape: Option<Escape>,
}

/// A robot already inside the margin (pushed, or sensed late) may still move, but only away
/// from the obstacle (its first second's chord climbs the clearance gradient, or it turns on
/// the spot), with the contact threshold lowered to its present gap less a cell of lookup
/// noise. The chord, not the first step: the first step runs along the present heading
/// whatever the turn rate, so beside a corner with the goal along the obstacle every forward
/// arc was refused, the robot stood turning towards the goal and its recoveries ran out
/// (random worlds 716, 1012, 3507).
#[derive(Clone, Copy, Debug)]
struct Escape {
    /// The rollout step that ends the chord.
    chord: usize,
    /// The static clearance's (central difference) gradient at the robot.
    gradient: Vector2,
}

impl<'a> StaticPass<'a> {
    /// The static check from `here` against `field` and the obstacles at rest (centre,
    /// radius in metres); with the robot inside the margin, the escape rule.
    pub(super) fn new(
        params: &DwaParams,
        limits: &'a RobotLimits,
        field: &'a ObstacleField<'a>,
        resting: &'a [(Point2, Real)],
        here: Point2,
    ) -> Self {
        let slack = 1.5 * params.point_grid_resolution_m.max(field.map.map_or(0.0, |m| m.resolution_m()));
        // The map's clearance is per cell: within a cell the surface may be up to half a
        // cell nearer than the cell's value says ([`CLEARANCE_OVER_CELLS`], the worst case).
        let map_bias = field.map.map_or(0.0, |m| CLEARANCE_OVER_CELLS * m.resolution_m());
        let (radius, margin, dt) = (limits.radius_m, params.static_margin_m, params.sim_step_s);
        let mut pass = Self {
            field,
            limits,
            cap: params.clearance_cap_m,
            table: field.map.map(|m| MapTable::new(m, here)),
            map_only: field.points.is_empty() && resting.is_empty(),
            resting,
            here,
            radius,
            slack,
            map_bias,
            near_contact: radius + margin + 2.0 * slack,
            contact_m: margin,
            dt_s: dt,
            escape: None,
        };
        let gap_now = pass.clearance_at(here) - radius;
        if gap_now < margin {
            let h = 0.1;
            let f = |dx: Real, dy: Real| pass.clearance_at(here + Vector2::new(dx, dy));
            let gradient = Vector2::new(f(h, 0.0) - f(-h, 0.0), f(0.0, h) - f(0.0, -h));
            let chord = ((ESCAPE_CHORD_S / dt).round() as usize).clamp(1, params.steps()) - 1;
            pass.contact_m = gap_now - slack;
            pass.escape = Some(Escape { chord, gradient });
        }
        pass
    }

    /// The static clearance at `q` (world metres), a lower bound on the distance to the
    /// nearest static surface: the sensed points' grid, the map's per-cell value less the
    /// bias (the exact square distance near contact) and the obstacles at rest.
    fn clearance_at(&self, q: Point2) -> Real {
        let field = self.field;
        let mut clear = field.points.lower_bound_m(q);
        if let Some(map) = field.map {
            let c = map.clearance_at(q) - self.map_bias;
            let c = match field.exact {
                Some(exact) if c < self.near_contact => {
                    exact.distance_m(q, self.near_contact + self.map_bias)
                }
                _ => c,
            };
            clear = clear.min(c);
        }
        for &(o, r) in self.resting {
            clear = clear.min((o - q).norm() - r);
        }
        clear
    }

    /// Whether the trajectory at speed `v_mps` along the unit-speed polyline `unit` may be
    /// taken by the escape rule (always, for a robot outside the margin).
    fn moves_away(&self, v_mps: Real, unit: &[[Real; 2]]) -> bool {
        let Some(escape) = &self.escape else { return true };
        let [cx, cy] = unit[escape.chord];
        v_mps.abs() < 1e-9 || Vector2::new(v_mps * cx, v_mps * cy).dot(&escape.gradient) > 0.0
    }

    /// Checks the trajectories of one yaw rate `w_radps`, the unit-speed polyline `unit`
    /// (relative to the robot) at each of the speeds `vs`, into `candidates`: each one's
    /// smallest static gap and whether it is admissible (equation 13 on the distance to its
    /// first contact, and the escape rule).
    pub(super) fn check_lane(
        &self,
        unit: &[[Real; 2]],
        w_radps: Real,
        vs: &[Real],
        candidates: &mut Vec<Candidate>,
    ) {
        let [ex, ey] = unit[unit.len() - 1];
        for &v in vs {
            let (static_gap, hit_dist) = self.check(unit, v);
            let away = self.moves_away(v, unit);
            candidates.push(Candidate {
                v,
                w: w_radps,
                end: Vector2::new(v * ex, v * ey),
                static_gap,
                admissible: away && is_admissible(v, w_radps, hit_dist, self.limits),
                ..Candidate::default()
            });
        }
    }

    /// The static check of the trajectory at speed `v_mps` along the unit-speed polyline
    /// `unit` (relative to the robot), [`Self::walk`] with the sources present.
    fn check(&self, unit: &[[Real; 2]], v_mps: Real) -> (Real, Real) {
        match &self.table {
            Some(table) if self.map_only => self.walk::<false>(Some(table), unit, v_mps, self.cap),
            table => self.walk::<true>(table.as_ref(), unit, v_mps, self.cap),
        }
    }

    /// The static check of the trajectory at `speed` (m/s, signed) along the unit-speed
    /// polyline `unit` (relative to the robot): its smallest static gap (at most `cap`), up
    /// to and including its first contact, and the distance travelled before that contact
    /// (infinite when none). `OTHERS`: whether there are sensed points or obstacles at rest
    /// (without them, `table` must be the map's).
    ///
    /// Each pose's gap is the smallest over the sources: the map's per-cell clearance (it
    /// reads at most [`CLEARANCE_OVER_CELLS`] over the exact square distance and
    /// [`CLEARANCE_UNDER_CELLS`](crate::map::CLEARANCE_UNDER_CELLS) under it), the sensed
    /// points' grid (a lower bound, refined near contact by the R-tree) and the obstacles at
    /// rest. Contacts are decided on lower bounds, and exactly where the map's bounds
    /// straddle the contact threshold (the exact square distance, or the last one less the
    /// distance travelled since).
    ///
    /// Poses that cannot matter are skipped, source by source. The exact map distance is
    /// 1-Lipschitz, so the per-cell value c at a pose an arc length a on is at least c - a -
    /// (the two errors) cells: after a lookup that is neither a contact nor below max(smallest
    /// gap + radius, contact threshold) + [`CLEARANCE_BAND_CELLS`], the next poses within that
    /// excess can neither lower the smallest gap nor touch (each rollout step moves exactly
    /// |v| dt). The points' grid is 1-Lipschitz up to the slack, so likewise above
    /// max(smallest gap, contact threshold) + slack. The obstacles at rest are looked at
    /// with the points (their exact gap is 1-Lipschitz, and the points' skip is the more
    /// cautious), and on every pose walked to for another source.
    #[inline(always)]
    fn walk<const OTHERS: bool>(
        &self,
        table: Option<&MapTable<'_>>,
        unit: &[[Real; 2]],
        speed: Real,
        cap: Real,
    ) -> (Real, Real) {
        let (radius, map_bias, contact_m) = (self.radius, self.map_bias, self.contact_m);
        let contact_cell = contact_m + map_bias + radius;
        let map_band = table.map_or(0.0, |t| CLEARANCE_BAND_CELLS * t.resolution_m);
        let step_m = speed.abs() * self.dt_s;
        let per_step = 1.0 / step_m;
        // A lookup of c above this skips (c - it) / step more poses: the floor
        // max(smallest + radius, contact threshold) plus the band, plus one step.
        let map_above = |smallest: Real| {
            let floor = smallest + radius;
            (if floor > contact_cell { floor } else { contact_cell }) + map_band + step_m
        };
        // Likewise for the sensed points (and, with them, the obstacles at rest): the floor
        // max(smallest, contact threshold) plus the slack, plus one step.
        let points_above =
            |smallest: Real| (if smallest > contact_m { smallest } else { contact_m }) + self.slack + step_m;
        // No lane is near 2^32 poses long (its polyline would take 64 GiB).
        let lane_len = unit.len().min(u32::MAX as usize) as u32;
        let next_due = |k: usize, excess: Real| next_due(k, excess, per_step, lane_len);
        let mut smallest = cap;
        let mut above = map_above(smallest);
        // The last exact map gap taken, and the distance travelled there: the exact
        // distance is 1-Lipschitz, so it bounds the next poses' from below.
        let mut exact_floor = (Real::NEG_INFINITY, 0.0);
        // The next pose at which each source is due.
        let mut map_next = if table.is_some() { 0 } else { usize::MAX };
        let mut points_next = if OTHERS { 0 } else { usize::MAX };
        // A trajectory at rest has one pose, however many steps.
        let unit = if step_m > 0.0 { unit } else { &unit[..unit.len().min(1)] };
        let mut k = 0;
        while let Some(&[ux, uy]) = unit.get(k) {
            let (x, y) = (speed * ux, speed * uy);
            let q = || Point2::new(self.here.x + x, self.here.y + y);
            let points_due = OTHERS && k >= points_next;
            let other = if OTHERS { self.other_gap(q, points_due) } else { Real::INFINITY };
            // The map's per-cell value (without the other sources, every pose walked to is
            // one the map is due at).
            let map_due = !OTHERS || k >= map_next;
            let c = table.filter(|_| map_due).map_or(Real::INFINITY, |t| t.clearance_at(x, y) as Real);
            let mut gap = lesser(other, c - radius);
            let other_touches = OTHERS && other < contact_m;
            if c < contact_cell || other_touches {
                // A lower bound says contact: settle the map's where its bounds straddle.
                let map_lower = (c - radius) - map_bias;
                let mut contact_gap = lesser(other, map_lower);
                if !other_touches && map_lower + map_band >= contact_m {
                    let travelled = speed.abs() * ((k + 1) as Real * self.dt_s);
                    match self.settle(travelled, &mut exact_floor, q) {
                        Settled::Floor(floor) => contact_gap = lesser(other, floor),
                        Settled::Exact(e) => {
                            contact_gap = lesser(other, e);
                            gap = contact_gap;
                        }
                        Settled::Open => {}
                    }
                }
                if contact_gap < contact_m {
                    return (lesser(lesser(smallest, gap), contact_gap), speed.abs() * k as Real * self.dt_s);
                }
            }
            if gap < smallest {
                smallest = gap;
                above = map_above(smallest);
            }
            if map_due {
                map_next = next_due(k, c - above);
            }
            if points_due {
                points_next = next_due(k, other - points_above(smallest));
            }
            k = map_next.min(points_next);
        }
        (smallest, Real::INFINITY)
    }

    /// The smallest gap at the pose `q` to the sensed points (when `points_due`, their grid's
    /// lower bound) and to the obstacles at rest, metres (infinite when none).
    #[inline(always)]
    fn other_gap(&self, q: impl Fn() -> Point2, points_due: bool) -> Real {
        let mut other = Real::INFINITY;
        if points_due {
            other = self.field.points.lower_bound_m(q()) - self.radius;
        }
        for &(o, r) in self.resting {
            other = lesser(other, (o - q()).norm() - r - self.radius);
        }
        other
    }

    /// The map's gap at the pose `q`, `travelled_m` along the trajectory, where its per-cell
    /// bounds straddle the contact threshold: the last exact gap `exact_floor` (value,
    /// distance travelled there) less the distance travelled since, when that clears the
    /// threshold (the exact distance is 1-Lipschitz); else the exact gap, which becomes the
    /// new `exact_floor`.
    #[inline(always)]
    fn settle(&self, travelled_m: Real, exact_floor: &mut (Real, Real), q: impl Fn() -> Point2) -> Settled {
        let floor = exact_floor.0 - (travelled_m - exact_floor.1);
        if floor >= self.contact_m {
            Settled::Floor(floor)
        } else if let Some(exact) = self.field.exact {
            let e = exact.distance_m(q(), self.near_contact + self.map_bias) - self.radius;
            *exact_floor = (e, travelled_m);
            Settled::Exact(e)
        } else {
            Settled::Open
        }
    }
}

/// The lesser of `a` and `b` by a plain comparison: no NaN can occur in the static check,
/// and `f64::min` costs three more instructions on the DWA's hottest loop.
#[inline(always)]
fn lesser(a: Real, b: Real) -> Real {
    if a < b { a } else { b }
}

/// How [`StaticPass::settle`] settled a map gap whose bounds straddle the contact threshold.
enum Settled {
    /// By the last exact gap less the distance travelled since, metres (clear of contact).
    Floor(Real),
    /// By the exact gap here, metres.
    Exact(Real),
    /// Not at all (no exact distances): the lower bound stands.
    Open,
}

/// The first pose after `k` at which a source `excess` metres above its floor is due again
/// (none: `usize::MAX`), each pose `1 / per_step` metres on, in a lane of `lane_len` poses.
#[inline(always)]
fn next_due(k: usize, excess: Real, per_step: Real, lane_len: u32) -> usize {
    if excess > 0.0 {
        // Infinite for a trajectory at rest: it skips to the end.
        let skip = excess * per_step + 1.0;
        truncate_below(skip, lane_len - (k + 1) as u32).map_or(usize::MAX, |n| k + 1 + n as usize)
    } else {
        k + 1
    }
}

/// The map's per-cell clearance looked up from positions relative to the robot: one
/// multiply-add per axis instead of a division, and a clamp into the grid padded by one
/// obstacle cell instead of a branch for positions off the map (a position on a cell
/// boundary may land in either cell, whose values both bound it).
pub(super) struct MapTable<'a> {
    cells: PaddedCells<'a>,
    /// The robot's position in padded cells.
    offset: [Real; 2],
    inv_resolution: Real,
    resolution_m: Real,
}

impl<'a> MapTable<'a> {
    fn new(map: &'a ClearanceMap, here: Point2) -> Self {
        let inv = 1.0 / map.resolution_m();
        let origin = map.origin();
        Self {
            cells: PaddedCells::new(map),
            offset: [(here.x - origin.x) * inv + 1.0, (here.y - origin.y) * inv + 1.0],
            inv_resolution: inv,
            resolution_m: map.resolution_m(),
        }
    }

    /// The clearance of the cell at (x, y) metres from the robot (off the grid: blocked).
    #[inline]
    fn clearance_at(&self, x: Real, y: Real) -> f32 {
        self.cells
            .value_at(x * self.inv_resolution + self.offset[0], y * self.inv_resolution + self.offset[1])
    }
}

#[cfg(test)]
mod tests {
    use super::super::PointIndex;
    use super::*;
    use crate::map::{OccupancyGrid, SquareDistance};

    /// The static rule without skips: every source looked up at every pose.
    fn every_pose(pass: &StaticPass<'_>, unit: &[[Real; 2]], speed: Real, cap: Real) -> (Real, Real) {
        let (radius, contact_m, map_bias) = (pass.radius, pass.contact_m, pass.map_bias);
        let map_band = pass.table.as_ref().map_or(0.0, |t| CLEARANCE_BAND_CELLS * t.resolution_m);
        let (mut smallest, mut exact_floor) = (cap, (Real::NEG_INFINITY, 0.0));
        for (k, &[ux, uy]) in unit.iter().enumerate() {
            let (x, y) = (speed * ux, speed * uy);
            let q = Point2::new(pass.here.x + x, pass.here.y + y);
            let mut other = pass.field.points.lower_bound_m(q) - radius;
            for &(o, r) in pass.resting {
                other = other.min((o - q).norm() - r - radius);
            }
            let c = pass.table.as_ref().map_or(Real::INFINITY, |t| t.clearance_at(x, y) as Real);
            let mut gap = other.min(c - radius);
            if c < contact_m + map_bias + radius || other < contact_m {
                let map_lower = (c - radius) - map_bias;
                let mut contact_gap = other.min(map_lower);
                if other >= contact_m && map_lower + map_band >= contact_m {
                    let travelled = speed.abs() * ((k + 1) as Real * pass.dt_s);
                    let floor = exact_floor.0 - (travelled - exact_floor.1);
                    if floor >= contact_m {
                        contact_gap = other.min(floor);
                    } else if let Some(exact) = pass.field.exact {
                        let e = exact.distance_m(q, pass.near_contact + map_bias) - radius;
                        exact_floor = (e, travelled);
                        contact_gap = other.min(e);
                        gap = contact_gap;
                    }
                }
                if contact_gap < contact_m {
                    return (smallest.min(gap).min(contact_gap), speed.abs() * k as Real * pass.dt_s);
                }
            }
            smallest = smallest.min(gap);
        }
        (smallest, Real::INFINITY)
    }

    /// The static check skips only poses that cannot matter: on random maps (0.05 m cells,
    /// and a 1 m map on its 0.1 m local clearance), with and without sensed points and
    /// obstacles at rest, from random poses along fans of arcs, each trajectory's smallest
    /// gap and first-contact distance equal those of the same rule applied at every pose;
    /// and with the map alone, the map-only walk equals the general one.
    #[test]
    fn skipping_poses_changes_no_static_check() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let params = DwaParams::default();
        let limits = RobotLimits::default();
        let radius = limits.radius_m;
        let (dt, steps, cap) = (params.sim_step_s, params.steps(), params.clearance_cap_m);
        let mut compared = [0; 3];
        for round in 0..18 {
            let coarse = round % 3 == 2;
            let (cells, res) = if coarse { (12, 1.0) } else { (120, 0.05) };
            let mut grid = OccupancyGrid::free(cells, cells, res, Point2::origin());
            for _ in 0..(if coarse { 10 } else { 14 }) {
                let (x, y) = (rng.random_range(0..cells as i32), rng.random_range(0..cells as i32));
                let (w, h) = (rng.random_range(1..cells as i32 / 4), rng.random_range(1..cells as i32 / 4));
                for cy in y..(y + h) {
                    for cx in x..(x + w) {
                        grid.set(crate::map::Cell::new(cx, cy), crate::map::CellState::Occupied);
                    }
                }
            }
            let exact = SquareDistance::new(&grid, &ClearanceMap::new(&grid, false), false);
            let map = crate::plan::PlanningMap::new(grid.clone());
            let clearance = map.local_clearance(false);
            let side = cells as Real * res;
            // A third of the rounds with sensed points, a third with them and obstacles at
            // rest too.
            let others = round % 6 >= 3;
            for _ in 0..40 {
                let here = Point2::new(rng.random_range(0.5..side - 0.5), rng.random_range(0.5..side - 0.5));
                if exact.distance_m(here, 1.0) < radius + 0.05 {
                    continue;
                }
                let sensed: Vec<Point2> = (0..if others { 30 } else { 0 })
                    .map(|_| here + Vector2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)))
                    .collect();
                // Indexed as far as the fastest arc below goes (poses beyond the reach are
                // never asked about), refined at the contact threshold, as the navigator does.
                let (reach, refine) = (1.1 * params.horizon_s, radius + params.static_margin_m);
                let points =
                    PointIndex::new(&sensed, here, reach, cap, params.point_grid_resolution_m, refine);
                let resting: Vec<(Point2, Real)> = (0..if others && round % 2 == 0 { 2 } else { 0 })
                    .map(|_| {
                        (here + Vector2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)), 0.2)
                    })
                    .collect();
                let field =
                    ObstacleField { map: Some(clearance), exact: Some(&exact), points: &points, moving: &[] };
                let statics = StaticPass::new(&params, &limits, &field, &resting, here);
                if statics.escape.is_some() {
                    continue;
                }
                assert_eq!(statics.map_only, !others);
                let theta: Real = rng.random_range(-3.0..3.0);
                let w: Real = rng.random_range(-1.0..1.0);
                let (mut x, mut y, mut th) = (0.0, 0.0, theta);
                let unit: Vec<[Real; 2]> = (0..steps)
                    .map(|_| {
                        (x, y, th) = (x + th.cos() * dt, y + th.sin() * dt, th + w * dt);
                        [x, y]
                    })
                    .collect();
                let table = statics.table.as_ref();
                for v in (0..20).map(|j| -0.1 + 0.06 * j as Real) {
                    let want = every_pose(&statics, &unit, v, cap);
                    let got = statics.walk::<true>(table, &unit, v, cap);
                    assert_eq!(got, want, "round {round}, {here:?}, v {v}, w {w}");
                    if !others {
                        assert_eq!(
                            statics.walk::<false>(table, &unit, v, cap),
                            want,
                            "round {round}, map only"
                        );
                    }
                    compared[usize::from(others)] += 1;
                    compared[2] += usize::from(want.1.is_finite());
                }
            }
        }
        // Enough of every kind to mean something.
        assert!(compared[0] > 2000 && compared[1] > 2000 && compared[2] > 500, "{compared:?}");
    }
}

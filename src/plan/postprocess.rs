//! Path post-processing (paper section 2.4.3): collinear node removal and redundant
//! turning point removal by collision-checked line of sight on the inflated map.
//!
//! The line-of-sight test is conservative: a straight segment is free for a robot of
//! radius r exactly when every grid cell the segment touches (its supercover, corners
//! included) has clearance >= r, the same rule the search uses for single cells.

use crate::geom::{Point2, Real, Vector2};
use crate::map::{Cell, ClearanceMap};

/// Two directions closer than this (sine of the angle between them) count as equal.
const DIRECTION_EPS: Real = 1e-9;

/// Drops every interior node whose incoming and outgoing directions are equal, and
/// repeated points. Directions are compared as unit vectors (cross and dot products),
/// never as slopes. A reversal (a hairpin) is a turn and is kept. O(n).
///
/// ```
/// use fusion_nav::geom::Point2;
/// use fusion_nav::plan::postprocess::remove_collinear;
/// let p = |x, y| Point2::new(x, y);
/// let path = [p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0), p(2.0, 1.0), p(2.0, 2.0)];
/// assert_eq!(remove_collinear(&path), vec![p(0.0, 0.0), p(2.0, 0.0), p(2.0, 2.0)]);
/// ```
pub fn remove_collinear(points: &[Point2]) -> Vec<Point2> {
    let mut out: Vec<Point2> = Vec::with_capacity(points.len());
    for &p in points {
        if out.last().is_some_and(|&q| (p - q).norm() <= 1e-12) {
            continue;
        }
        if out.len() >= 2 {
            let a = out[out.len() - 2];
            let b = out[out.len() - 1];
            if same_direction(b - a, p - b) {
                out.pop();
            }
        }
        out.push(p);
    }
    out
}

/// Whether two non-zero vectors point the same way.
fn same_direction(u: Vector2, v: Vector2) -> bool {
    let (nu, nv) = (u.norm(), v.norm());
    if nu <= 0.0 || nv <= 0.0 {
        return true;
    }
    let (u, v) = (u / nu, v / nv);
    (u.x * v.y - u.y * v.x).abs() < DIRECTION_EPS && u.dot(&v) > 0.0
}

/// Whether the straight segment from `a` to `b` keeps a robot of `radius_m` clear of
/// obstacles: every cell the segment touches (supercover traversal, both neighbours when
/// it passes exactly through a cell corner) has clearance >= `radius_m`. Cells off the
/// grid block. O(cells crossed).
///
/// ```
/// use fusion_nav::geom::Point2;
/// use fusion_nav::map::{ClearanceMap, OccupancyGrid};
/// use fusion_nav::plan::postprocess::segment_is_free;
/// let grid = OccupancyGrid::from_ascii(&["...", ".#.", "..."], 1.0);
/// let clearance = ClearanceMap::new(&grid, false);
/// assert!(segment_is_free(Point2::new(0.5, 0.5), Point2::new(2.5, 0.5), &clearance, 0.0));
/// assert!(!segment_is_free(Point2::new(0.5, 0.5), Point2::new(2.5, 2.5), &clearance, 0.0));
/// ```
pub fn segment_is_free(a: Point2, b: Point2, clearance: &ClearanceMap, radius_m: Real) -> bool {
    let mut free = true;
    // Clearance is a distance to the obstacles, so it changes by at most the distance
    // between two cell centres: a cell whose centre lies within `safe` of `centre`
    // (the last cell looked up) has clearance >= radius and needs no lookup. The margin
    // covers the f32 rounding of the stored values, so the answer is the one every
    // lookup would give.
    let (mut centre, mut safe) = ((0, 0), -1.0);
    for_each_segment_cell(a, b, clearance.origin(), clearance.resolution_m(), |cell| {
        if safe >= 0.0 {
            let (dx, dy) =
                (Real::from(cell.x) - Real::from(centre.0), Real::from(cell.y) - Real::from(centre.1));
            if dx * dx + dy * dy <= safe * safe {
                return true;
            }
        }
        let c = clearance.clearance_m(cell);
        if c < radius_m {
            free = false;
        } else {
            centre = (cell.x, cell.y);
            safe = (c - radius_m - 1e-6 * (c.abs() + radius_m.abs()) - 1e-9) / clearance.resolution_m();
        }
        free
    });
    free
}

/// Calls `visit` for every cell the segment touches, in order, until it returns false.
/// Returns false for non-finite input after visiting nothing.
pub(crate) fn for_each_segment_cell(
    a: Point2,
    b: Point2,
    origin: Point2,
    resolution_m: Real,
    mut visit: impl FnMut(Cell) -> bool,
) {
    let (x0, y0) = ((a.x - origin.x) / resolution_m, (a.y - origin.y) / resolution_m);
    let (x1, y1) = ((b.x - origin.x) / resolution_m, (b.y - origin.y) / resolution_m);
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
        visit(Cell::new(i32::MIN, i32::MIN));
        return;
    }
    let to_i = |v: Real| v.floor().clamp(-1e9, 1e9) as i64;
    let (mut cx, mut cy) = (to_i(x0), to_i(y0));
    let (ex, ey) = (to_i(x1), to_i(y1));
    let (dx, dy) = (x1 - x0, y1 - y0);
    let sx: i64 = if dx > 0.0 {
        1
    } else if dx < 0.0 {
        -1
    } else {
        0
    };
    let sy: i64 = if dy > 0.0 {
        1
    } else if dy < 0.0 {
        -1
    } else {
        0
    };
    let t_delta_x = if sx != 0 { 1.0 / dx.abs() } else { Real::INFINITY };
    let t_delta_y = if sy != 0 { 1.0 / dy.abs() } else { Real::INFINITY };
    let mut t_max_x = match sx {
        1 => (cx as Real + 1.0 - x0) / dx,
        -1 => (x0 - cx as Real) / -dx,
        _ => Real::INFINITY,
    };
    let mut t_max_y = match sy {
        1 => (cy as Real + 1.0 - y0) / dy,
        -1 => (y0 - cy as Real) / -dy,
        _ => Real::INFINITY,
    };
    let cell = |x: i64, y: i64| Cell::new(x.clamp(i32::MIN as i64, i32::MAX as i64) as i32, y as i32);
    if !visit(cell(cx, cy)) {
        return;
    }
    // Each step moves one cell in x or y (or both at a corner), so this bounds the loop.
    let max_steps = (ex - cx).abs() + (ey - cy).abs() + 2;
    const TIE: Real = 1e-9;
    for _ in 0..max_steps {
        let t_next = t_max_x.min(t_max_y);
        if t_next > 1.0 {
            return;
        }
        if (t_max_x - t_max_y).abs() <= TIE {
            // Through a cell corner: the supercover includes both side cells.
            if !visit(cell(cx + sx, cy)) || !visit(cell(cx, cy + sy)) {
                return;
            }
            cx += sx;
            cy += sy;
            t_max_x += t_delta_x;
            t_max_y += t_delta_y;
        } else if t_max_x < t_max_y {
            cx += sx;
            t_max_x += t_delta_x;
        } else {
            cy += sy;
            t_max_y += t_delta_y;
        }
        if !visit(cell(cx, cy)) {
            return;
        }
    }
}

/// Greedy farthest line of sight (the paper's Figure 3, 1-4-5 example): from each kept
/// node, jump to the farthest later node reachable by a segment that
/// [`segment_is_free`] accepts. When not even the next node is visible (possible only
/// for a first or last segment that starts off a cell centre), the next node is kept, so
/// the result never loses a segment the input had. Keeps the first and last points.
/// O(n^2) segment checks in the worst case, O(n) when most of the path is visible.
pub fn remove_redundant_turns(points: &[Point2], clearance: &ClearanceMap, radius_m: Real) -> Vec<Point2> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut out = vec![points[0]];
    let mut i = 0;
    let last = points.len() - 1;
    while i < last {
        let mut next = i + 1;
        for j in (i + 2..=last).rev() {
            if segment_is_free(points[i], points[j], clearance, radius_m) {
                next = j;
                break;
            }
        }
        out.push(points[next]);
        i = next;
    }
    out
}

/// Both steps: [`remove_collinear`], then [`remove_redundant_turns`], then collinear
/// removal again (a line-of-sight jump can leave three aligned nodes).
///
/// ```
/// use fusion_nav::geom::Point2;
/// use fusion_nav::map::{ClearanceMap, OccupancyGrid};
/// use fusion_nav::plan::postprocess::simplify;
/// let grid = OccupancyGrid::free(5, 5, 1.0, Point2::origin());
/// let clearance = ClearanceMap::new(&grid, false);
/// let p = |x, y| Point2::new(x, y);
/// let staircase = [p(0.5, 0.5), p(1.5, 0.5), p(1.5, 1.5), p(2.5, 1.5), p(2.5, 2.5)];
/// assert_eq!(simplify(&staircase, &clearance, 0.0), vec![p(0.5, 0.5), p(2.5, 2.5)]);
/// ```
pub fn simplify(points: &[Point2], clearance: &ClearanceMap, radius_m: Real) -> Vec<Point2> {
    let collinear = remove_collinear(points);
    remove_collinear(&remove_redundant_turns(&collinear, clearance, radius_m))
}

/// The heading at each point of a path, radians in [-pi, pi]: the direction from the
/// nearest distinct point before it to the nearest distinct point after it (the tangent
/// of a finely sampled curve; one-sided at the ends), and `goal_theta`, normalised, at the
/// last point when given. A path of one point (or of repeated points) heads along
/// `goal_theta`, else 0. O(n) unless points repeat.
///
/// ```
/// use fusion_nav::geom::Point2;
/// use fusion_nav::plan::postprocess::path_headings;
/// let path = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0)];
/// let free = path_headings(&path, None);
/// assert_eq!(free[0], 0.0);
/// assert!((free[1] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
/// assert!((free[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
/// assert_eq!(path_headings(&path, Some(3.0))[2], 3.0);
/// ```
pub fn path_headings(points: &[Point2], goal_theta: Option<Real>) -> Vec<Real> {
    let distinct = |p: Point2, q: &&Point2| (**q - p).norm() > 1e-12;
    let mut headings: Vec<Real> = (0..points.len())
        .map(|i| {
            let p = points[i];
            let behind = points[..i].iter().rev().find(|q| distinct(p, q)).copied().unwrap_or(p);
            let ahead = points[i + 1..].iter().find(|q| distinct(p, q)).copied().unwrap_or(p);
            let d = ahead - behind;
            if d.norm() > 1e-12 {
                d.y.atan2(d.x)
            } else {
                goal_theta.map_or(0.0, crate::geom::normalize_angle)
            }
        })
        .collect();
    if let (Some(theta), Some(last)) = (goal_theta, headings.last_mut()) {
        *last = crate::geom::normalize_angle(theta);
    }
    headings
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;

    fn p(x: Real, y: Real) -> Point2 {
        Point2::new(x, y)
    }

    fn cells(a: Point2, b: Point2) -> Vec<(i32, i32)> {
        let mut out = Vec::new();
        for_each_segment_cell(a, b, Point2::origin(), 1.0, |c| {
            out.push((c.x, c.y));
            true
        });
        out
    }

    #[test]
    fn collinear_compares_directions_including_vertical_lines() {
        let path = [p(1.0, 0.0), p(1.0, 1.0), p(1.0, 2.0), p(1.0, 2.0), p(0.0, 3.0), p(-1.0, 4.0)];
        assert_eq!(remove_collinear(&path), vec![p(1.0, 0.0), p(1.0, 2.0), p(-1.0, 4.0)]);
        // A reversal is not collinear.
        let hairpin = [p(0.0, 0.0), p(2.0, 0.0), p(1.0, 0.0)];
        assert_eq!(remove_collinear(&hairpin).len(), 3);
    }

    #[test]
    fn skipping_safe_cells_gives_the_answer_of_every_lookup() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut free, mut blocked) = (0, 0);
        for _ in 0..40 {
            let res = [1.0, 0.05, 0.3][rng.random_range(0..3)];
            let rows: Vec<String> = (0..40)
                .map(|_| (0..50).map(|_| if rng.random::<f64>() < 0.03 { '#' } else { '.' }).collect())
                .collect();
            let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
            let clearance = ClearanceMap::new(&OccupancyGrid::from_ascii(&rows, res), false);
            for _ in 0..200 {
                let mut at = || p(rng.random_range(-1.0..51.0) * res, rng.random_range(-1.0..41.0) * res);
                let (a, b) = (at(), at());
                let radius = rng.random_range(0.0..4.0) * res;
                let mut every = true;
                for_each_segment_cell(a, b, clearance.origin(), res, |c| {
                    every &= clearance.clearance_m(c) >= radius;
                    every
                });
                assert_eq!(segment_is_free(a, b, &clearance, radius), every, "{a:?} {b:?} r {radius}");
                if every { free += 1 } else { blocked += 1 }
            }
        }
        assert!(free > 500 && blocked > 500, "{free} free, {blocked} blocked");
    }

    #[test]
    fn supercover_takes_both_cells_at_a_corner() {
        assert_eq!(cells(p(0.5, 0.5), p(1.5, 1.5)), vec![(0, 0), (1, 0), (0, 1), (1, 1)]);
        assert_eq!(cells(p(0.5, 0.5), p(2.5, 0.5)), vec![(0, 0), (1, 0), (2, 0)]);
        assert_eq!(cells(p(2.5, 0.5), p(0.2, 0.7)), vec![(2, 0), (1, 0), (0, 0)]);
        // A shallow line: every touched cell, none skipped.
        let c = cells(p(0.1, 0.1), p(3.9, 1.2));
        assert_eq!(c.first(), Some(&(0, 0)));
        assert_eq!(c.last(), Some(&(3, 1)));
        for w in c.windows(2) {
            assert_eq!((w[1].0 - w[0].0).abs() + (w[1].1 - w[0].1).abs(), 1, "{c:?}");
        }
    }

    #[test]
    fn supercover_matches_dense_sampling() {
        // Every cell a dense sampling finds is in the supercover.
        let (a, b) = (p(0.3, 4.7), p(7.9, 0.35));
        let cover = cells(a, b);
        for k in 0..=10_000 {
            let q = a + (b - a) * (k as Real / 10_000.0);
            let c = (q.x.floor() as i32, q.y.floor() as i32);
            assert!(cover.contains(&c), "{c:?} missing");
        }
    }

    #[test]
    fn redundant_turns_jump_to_the_farthest_visible_node() {
        // A wall in the middle column blocks the direct line from bottom-left to top-left.
        let grid = OccupancyGrid::from_ascii(&[".....", "..#..", "..#..", "....."], 1.0);
        let clearance = ClearanceMap::new(&grid, false);
        let path =
            [p(0.5, 0.5), p(1.5, 0.5), p(2.5, 0.5), p(3.5, 0.5), p(3.5, 1.5), p(3.5, 2.5), p(4.5, 3.5)];
        let out = remove_redundant_turns(&path, &clearance, 0.0);
        assert_eq!(out, vec![p(0.5, 0.5), p(3.5, 0.5), p(4.5, 3.5)]);
        for w in out.windows(2) {
            assert!(segment_is_free(w[0], w[1], &clearance, 0.0));
        }
    }

    #[test]
    fn radius_makes_segments_blocked() {
        let grid = OccupancyGrid::from_ascii(&[".....", ".....", "..#..", ".....", "....."], 1.0);
        let clearance = ClearanceMap::new(&grid, false);
        assert!(segment_is_free(p(0.5, 0.5), p(4.5, 0.5), &clearance, 0.5));
        assert!(!segment_is_free(p(0.5, 0.5), p(4.5, 0.5), &clearance, 1.0));
        assert!(!segment_is_free(p(0.5, 0.5), p(5.5, 0.5), &clearance, 0.0), "off the grid");
        assert!(!segment_is_free(p(Real::NAN, 0.5), p(4.5, 0.5), &clearance, 0.0));
    }
}

//! The global path near the robot, for the fusion terms of the paper's section 4: its
//! nearest point to a trajectory's end, and the points that can be nearest to any point of
//! a box (so the search runs over few points per yaw rate).

use crate::geom::{Point2, Real};

/// The global path near the robot, resampled, for the fusion terms.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathWindow {
    /// Points, world metres.
    pub points: Vec<Point2>,
    /// Arc length of each point along the global path, metres.
    pub s_m: Vec<Real>,
}

impl PathWindow {
    /// Distance from `p` to the nearest window point and that point's arc length.
    pub fn nearest(&self, p: Point2) -> Option<(Real, Real)> {
        nearest_of(&self.points, &self.s_m, p)
    }

    /// The window points (and their arc lengths) that can be the nearest to some point of
    /// the box [lo, hi], in order, into `points` and `s_m`: a point whose distance to the
    /// box exceeds the smallest farthest-corner distance of any point is strictly farther
    /// from every point of the box than that one. So for every p in the box, the nearest
    /// among those kept is [`Self::nearest`]'s answer, ties included.
    pub fn candidates_for_box(&self, lo: Point2, hi: Point2, points: &mut Vec<Point2>, s_m: &mut Vec<Real>) {
        keep_for_box(&self.points, &self.s_m, lo, hi, points, s_m);
    }
}

/// [`PathWindow::candidates_for_box`] over any points (in order) and their arc lengths.
/// Those kept for a box include those kept for any box inside it (the distance to the box
/// only shrinks as it grows, the farthest-corner distances only grow), so the points kept
/// for a box may stand in for the window for the boxes inside it.
pub(super) fn keep_for_box(
    from: &[Point2],
    from_s: &[Real],
    lo: Point2,
    hi: Point2,
    points: &mut Vec<Point2>,
    s_m: &mut Vec<Real>,
) {
    points.clear();
    s_m.clear();
    let near2 = |q: &Point2| {
        let dx = (lo.x - q.x).max(q.x - hi.x).max(0.0);
        let dy = (lo.y - q.y).max(q.y - hi.y).max(0.0);
        dx * dx + dy * dy
    };
    let far2 = |q: &Point2| {
        let dx = (q.x - lo.x).abs().max((q.x - hi.x).abs());
        let dy = (q.y - lo.y).abs().max((q.y - hi.y).abs());
        dx * dx + dy * dy
    };
    let bound = from.iter().map(far2).fold(Real::INFINITY, Real::min);
    // A hair generous, so rounding never drops a point that ties.
    let bound = bound * (1.0 + 1e-9) + 1e-12;
    for (q, &s) in from.iter().zip(from_s) {
        if near2(q) <= bound {
            points.push(*q);
            s_m.push(s);
        }
    }
}

/// The nearest of `points` to `p` (the first of equals) with its arc length.
pub(super) fn nearest_of(points: &[Point2], s_m: &[Real], p: Point2) -> Option<(Real, Real)> {
    // The smallest squared distance first (a vectorisable minimum), then the first point
    // that has it.
    let d2 = |q: &Point2| (q.x - p.x) * (q.x - p.x) + (q.y - p.y) * (q.y - p.y);
    let best = points.iter().map(d2).fold(Real::INFINITY, |m, d| if d < m { d } else { m });
    let i = points.iter().position(|q| d2(q) == best)?;
    Some((best.sqrt(), s_m[i]))
}

/// Reusable path points with their arc lengths.
#[derive(Clone, Debug, Default)]
pub(super) struct PathPoints {
    /// Points, world metres.
    pub(super) points: Vec<Point2>,
    /// Arc length of each along the global path, metres.
    pub(super) s_m: Vec<Real>,
}

/// The path points that can be nearest to the trajectories' ends (one of the planner's
/// scratch buffers).
#[derive(Clone, Debug, Default)]
pub(super) struct PathCandidates {
    /// Those that can be nearest to any trajectory's end.
    pub(super) fan: PathPoints,
    /// Those of the fan that can be nearest to one yaw rate's trajectory ends.
    pub(super) near: PathPoints,
}

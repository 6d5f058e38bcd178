//! The global path with its arc lengths, and the way back to it after a pass.

use crate::geom::{Point2, Real, Vector2};

/// Most samples a control step takes along one stretch of path or one sideways shift
/// (0.05-0.2 m apart: 500 m and more): a bound on loops whose count follows from input
/// distances, far above what a legal step needs (a look-ahead and a DWA reach of metres).
pub(super) const MAX_PATH_SAMPLES: usize = 10_000;

/// Most samples along one line of sight (0.05 m apart: 500 m), whatever the distance
/// between the robot and its target.
pub(super) const MAX_SIGHT_SAMPLES: usize = 10_000;

/// How far apart a line of sight is sampled for room, metres.
pub(super) const SIGHT_STEP_M: Real = 0.05;

/// How far apart the path is sampled: the DWA's path window, the replan check for sensed
/// points on the path ahead, the way back's room check, metres.
pub(super) const PATH_STEP_M: Real = 0.1;

/// The look-ahead point is sought back along the reference in steps of this, down to
/// this far ahead of the robot, metres.
pub(super) const LOOKAHEAD_STEP_M: Real = 0.2;

/// Half the span of path over which the tangent is taken, metres.
pub(super) const TANGENT_HALF_SPAN_M: Real = 0.1;

/// The robot is projected onto the path within this arc length either side of where it
/// was, metres.
pub(super) const PROJECTION_WINDOW_M: Real = 1.0;

/// The global path with its arc lengths.
#[derive(Clone, Debug, Default)]
pub(super) struct GlobalPath {
    pub(super) points: Vec<Point2>,
    pub(super) s_m: Vec<Real>,
}

impl GlobalPath {
    pub(super) fn new(points: Vec<Point2>) -> Self {
        let mut s_m = Vec::with_capacity(points.len());
        let mut s = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                s += (p - points[i - 1]).norm();
            }
            s_m.push(s);
        }
        Self { points, s_m }
    }

    pub(super) fn length_m(&self) -> Real {
        self.s_m.last().copied().unwrap_or(0.0)
    }

    /// Nearest point of the path to `p` among segments overlapping [s_lo, s_hi]:
    /// (arc length, distance).
    pub(super) fn project(&self, p: Point2, s_lo: Real, s_hi: Real) -> (Real, Real) {
        if self.points.len() < 2 {
            return (0.0, self.points.first().map_or(Real::INFINITY, |q| (q - p).norm()));
        }
        let start = self.s_m.partition_point(|&s| s < s_lo).saturating_sub(1);
        let mut best = (0.0, Real::INFINITY);
        for i in start..self.points.len() - 1 {
            if self.s_m[i] > s_hi {
                break;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 1e-18 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let d = (a + ab * t - p).norm();
            if d < best.1 {
                best = (self.s_m[i] + t * len2.sqrt(), d);
            }
        }
        best
    }

    pub(super) fn point_at(&self, s: Real) -> Point2 {
        let Some(&last) = self.points.last() else { return Point2::origin() };
        if s >= self.length_m() {
            return last;
        }
        let i = self.s_m.partition_point(|&x| x <= s).clamp(1, self.points.len() - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = self.s_m[i] - self.s_m[i - 1];
        if seg < 1e-12 {
            return a;
        }
        a + (b - a) * ((s - self.s_m[i - 1]) / seg).clamp(0.0, 1.0)
    }

    /// Unit tangent at arc length `s` (zero for a degenerate path).
    pub(super) fn tangent_at(&self, s: Real) -> Vector2 {
        let a = self.point_at((s - TANGENT_HALF_SPAN_M).max(0.0));
        let b = self.point_at((s + TANGENT_HALF_SPAN_M).min(self.length_m()));
        let d = b - a;
        if d.norm() > 1e-9 { d / d.norm() } else { Vector2::zeros() }
    }
}

/// The way back to the path after a pass: the reference path (local goal and path terms)
/// shifted sideways by `offset_m` at `from_s` (where the pass ended, arc length of the
/// global path), back on the path `ramp_m` later along a cosine ramp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Return {
    /// Signed (left positive) offset where the ramp starts, metres.
    pub(super) offset_m: Real,
    pub(super) from_s: Real,
    pub(super) ramp_m: Real,
}

impl Return {
    /// The signed sideways shift of the reference at arc length `s`, metres.
    pub(super) fn shift_at(&self, s: Real) -> Real {
        let u = ((s - self.from_s) / self.ramp_m.max(1e-6)).clamp(0.0, 1.0);
        self.offset_m * (0.5 + 0.5 * (std::f64::consts::PI * u).cos())
    }

    /// Where the reference is back on the path.
    pub(super) fn end_s(&self) -> Real {
        self.from_s + self.ramp_m
    }
}

//! Curvature-continuous corner smoothing (paper section 2.3, equations 8-9).
//!
//! Equation 9 is the corner formula of K. Yang and S. Sukkarieh, "An Analytical
//! Continuous-Curvature Path-Smoothing Algorithm", IEEE T-RO 26(3), 2010 (after Walton,
//! Meek and Ali 2003): each corner W2 of a polyline is replaced by two symmetric cubic
//! Bezier spirals that leave the straight segments with curvature 0 and meet on the
//! corner's bisector with equal curvature (G2). With beta half the deflection angle, the
//! curves start at distance
//! `d = ((c2 + 4)^2 / (54 c3)) sin(beta) / (kappa_max cos(beta)^2)` from the corner and
//! peak at `kappa_max` at the joint. The construction and the constants are in
//! `docs/paper.md` (section 1.5), which this module follows to the letter.
//!
//! Rules on top of the construction:
//! - Two corners that share a segment each use at most half of it; the first and the
//!   last segments belong wholly to their one corner. When `d` must shrink to fit, the
//!   curve's peak curvature exceeds `kappa_max`; the report says by how much.
//! - The smoothed path is sampled at `sample_spacing_m` (each straight piece and each
//!   curve divided evenly by arc length), and the sampled polyline of every curve is
//!   checked against the inflated map with [`segment_is_free`]. A curve that collides
//!   is tightened (d halved, up to [`MAX_TIGHTENINGS`] times) and finally the plain
//!   corner is kept.

use std::ops::Range;

use super::SmoothOptions;
use super::postprocess::segment_is_free;
use crate::geom::{Point2, Real, Vector2};
use crate::map::ClearanceMap;

/// c1 of Yang & Sukkarieh (2010).
pub const C1: Real = 7.2364;
/// c2 = 0.4 (sqrt 6 - 1).
pub const C2: Real = 0.4 * (2.449_489_742_783_178 - 1.0);
/// c3 = (c2 + 4) / (c1 + 6).
pub const C3: Real = (C2 + 4.0) / (C1 + 6.0);
/// How many times a colliding curve is tightened (d halved) before the corner stays sharp.
pub const MAX_TIGHTENINGS: usize = 4;
/// Deflections below this (radians) are not corners.
const MIN_DEFLECTION_RAD: Real = 1e-9;
/// Deflections closer than this to pi (radians) are hairpins no curve can round.
const HAIRPIN_MARGIN_RAD: Real = 1e-6;
/// Points per curve of the arc-length table used for even sampling.
const ARC_TABLE: usize = 64;

/// (c2 + 4)^2 / (54 c3): the factor of the corner formula.
fn corner_factor() -> Real {
    (C2 + 4.0).powi(2) / (54.0 * C3)
}

/// Distance from the corner at which the curves start, metres, for a deflection
/// `gamma_rad` (0 = straight on, near pi = hairpin) and a peak curvature `kappa_per_m`.
///
/// ```
/// use fusion_nav::plan::smooth::{corner_curvature, corner_distance};
/// let d = corner_distance(std::f64::consts::FRAC_PI_2, 2.0);
/// assert!((corner_curvature(std::f64::consts::FRAC_PI_2, d) - 2.0).abs() < 1e-12);
/// ```
pub fn corner_distance(gamma_rad: Real, kappa_per_m: Real) -> Real {
    let beta = 0.5 * gamma_rad;
    corner_factor() * beta.sin() / (kappa_per_m * beta.cos().powi(2))
}

/// The peak curvature, 1/m, of the corner curves for a deflection `gamma_rad` and a
/// corner distance `d_m`: the corner formula solved for kappa.
pub fn corner_curvature(gamma_rad: Real, d_m: Real) -> Real {
    let beta = 0.5 * gamma_rad;
    corner_factor() * beta.sin() / (d_m * beta.cos().powi(2))
}

/// The deflection angle at `w2` between the segments `w1 -> w2` and `w2 -> w3`, radians:
/// 0 for a straight line, pi for a full reversal.
pub fn deflection(w1: Point2, w2: Point2, w3: Point2) -> Real {
    let (a, b) = (w2 - w1, w3 - w2);
    let (na, nb) = (a.norm(), b.norm());
    if na <= 0.0 || nb <= 0.0 {
        return 0.0;
    }
    (a.dot(&b) / (na * nb)).clamp(-1.0, 1.0).acos()
}

/// The two cubic Bezier curves that round one corner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerCurves {
    /// First curve, in path order: B0 (on the incoming segment) .. B3 (the joint).
    pub first: [Point2; 4],
    /// Second curve, as constructed: E0 (on the outgoing segment) .. E3 (the joint).
    /// The path runs it backwards, E3 -> E0.
    pub second: [Point2; 4],
}

impl CornerCurves {
    /// Builds the curves of the corner `w2` between `w1` and `w3`, starting and ending
    /// `d_m` from the corner. `None` for a straight line, a hairpin or a zero-length
    /// segment.
    ///
    /// ```
    /// use fusion_nav::geom::Point2;
    /// use fusion_nav::plan::smooth::CornerCurves;
    /// let c = CornerCurves::new(Point2::new(0.0, 0.0), Point2::new(2.0, 0.0), Point2::new(2.0, 2.0), 0.5)
    ///     .unwrap();
    /// assert!((c.first[0] - Point2::new(1.5, 0.0)).norm() < 1e-12);
    /// assert!((c.first[3] - c.second[3]).norm() < 1e-3 * 0.5);
    /// ```
    pub fn new(w1: Point2, w2: Point2, w3: Point2, d_m: Real) -> Option<Self> {
        let gamma = deflection(w1, w2, w3);
        if !(gamma > MIN_DEFLECTION_RAD && gamma < std::f64::consts::PI - HAIRPIN_MARGIN_RAD) {
            return None;
        }
        if !(d_m > 0.0 && d_m.is_finite()) {
            return None;
        }
        let beta = 0.5 * gamma;
        let u1 = (w1 - w2).normalize();
        let u2 = (w3 - w2).normalize();
        let h = C3 * d_m;
        let g = C2 * C3 * d_m;
        let k = 6.0 * C3 * beta.cos() / (C2 + 4.0) * d_m;
        let b0 = w2 + u1 * d_m;
        let b1 = b0 - u1 * g;
        let b2 = b1 - u1 * h;
        let e0 = w2 + u2 * d_m;
        let e1 = e0 - u2 * g;
        let e2 = e1 - u2 * h;
        let ud = (e2 - b2).normalize();
        let b3 = b2 + ud * k;
        let e3 = e2 - ud * k;
        Some(Self { first: [b0, b1, b2, b3], second: [e0, e1, e2, e3] })
    }
}

/// A point of the cubic Bezier with control points `c` at parameter `t` (equation 8).
pub fn bezier_point(c: &[Point2; 4], t: Real) -> Point2 {
    let s = 1.0 - t;
    let v = c[0].coords * (s * s * s)
        + c[1].coords * (3.0 * s * s * t)
        + c[2].coords * (3.0 * s * t * t)
        + c[3].coords * (t * t * t);
    Point2::from(v)
}

/// Signed curvature, 1/m (positive = turning left), of the cubic Bezier `c` at `t`.
pub fn bezier_curvature(c: &[Point2; 4], t: Real) -> Real {
    let s = 1.0 - t;
    let d1: Vector2 =
        (c[1] - c[0]) * (3.0 * s * s) + (c[2] - c[1]) * (6.0 * s * t) + (c[3] - c[2]) * (3.0 * t * t);
    let d2: Vector2 =
        (c[2] - c[1] * 2.0 + c[0].coords) * (6.0 * s) + (c[3] - c[2] * 2.0 + c[1].coords) * (6.0 * t);
    let speed = d1.norm();
    if speed <= 1e-300 {
        return Real::INFINITY;
    }
    (d1.x * d2.y - d1.y * d2.x) / speed.powi(3)
}

/// Points of `c` evenly spaced by arc length, `spacing_m` apart or less (to the 1 %
/// accuracy of the arc-length table), from `t = 0`
/// to `t = 1` (or backwards when `reverse`), the starting point excluded.
fn sample_bezier(c: &[Point2; 4], spacing_m: Real, reverse: bool, out: &mut Vec<Point2>) {
    let param = |i: usize| {
        let t = i as Real / ARC_TABLE as Real;
        if reverse { 1.0 - t } else { t }
    };
    let mut table = [0.0; ARC_TABLE + 1];
    let mut prev = bezier_point(c, param(0));
    for i in 1..=ARC_TABLE {
        let q = bezier_point(c, param(i));
        table[i] = table[i - 1] + (q - prev).norm();
        prev = q;
    }
    let length = table[ARC_TABLE];
    let n = ((length / spacing_m).ceil() as usize).max(1);
    let mut j = 0;
    for k in 1..=n {
        if k == n {
            out.push(bezier_point(c, param(ARC_TABLE)));
            break;
        }
        let s = length * k as Real / n as Real;
        while j + 1 < ARC_TABLE && table[j + 1] < s {
            j += 1;
        }
        let span = table[j + 1] - table[j];
        let f = if span > 0.0 { (s - table[j]) / span } else { 0.0 };
        let t = (j as Real + f) / ARC_TABLE as Real;
        out.push(bezier_point(c, if reverse { 1.0 - t } else { t }));
    }
}

/// Points of the segment `a -> b` at most `spacing_m` apart, `a` excluded, `b` included.
fn sample_line(a: Point2, b: Point2, spacing_m: Real, out: &mut Vec<Point2>) {
    let length = (b - a).norm();
    if length <= 1e-12 {
        return;
    }
    let n = ((length / spacing_m).ceil() as usize).max(1);
    for k in 1..n {
        out.push(a + (b - a) * (k as Real / n as Real));
    }
    out.push(b);
}

/// What became of one corner; on the wire (a plan's `smoothing.corners[].outcome`) its
/// snake_case name: `smoothed`, `tightened`, `kept_sharp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "service", derive(serde::Serialize, serde::Deserialize, utoipa::ToSchema))]
#[cfg_attr(feature = "service", serde(rename_all = "snake_case"))]
pub enum CornerOutcome {
    /// Rounded with the full-size curve (d as the formula gives, or as large as the
    /// segments allow).
    Smoothed,
    /// The full-size curve collided; a tighter one (d halved one or more times) is used.
    Tightened,
    /// No collision-free curve was found (or the corner is a hairpin): the plain corner stays.
    KeptSharp,
}

/// The smoothing of one corner of the input polyline.
#[derive(Clone, Debug, PartialEq)]
pub struct CornerReport {
    /// Index of the corner in the input (simplified) polyline.
    pub vertex: usize,
    /// Deflection angle, degrees (0 = straight on).
    pub deflection_deg: Real,
    /// Distance from the corner at which the curves start, metres (0 when sharp).
    pub d_m: Real,
    /// Peak curvature of the curves, 1/m; `None` when the corner stays sharp.
    pub curvature_per_m: Option<Real>,
    /// Whether d had to shrink to fit the adjacent segments (the curvature then exceeds
    /// the limit).
    pub limited_by_segments: bool,
    /// What was done.
    pub outcome: CornerOutcome,
    /// Indices into the smoothed points of this corner's curve, from its first point
    /// (B0) to its last (E0) inclusive; for a sharp corner, the corner point alone.
    pub samples: Range<usize>,
}

/// Per-corner outcomes of one smoothing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SmoothReport {
    /// Every corner, in path order.
    pub corners: Vec<CornerReport>,
    /// Corners rounded with the full-size curve.
    pub smoothed: usize,
    /// Corners rounded with a tightened curve.
    pub tightened: usize,
    /// Corners left sharp.
    pub kept_sharp: usize,
    /// Curved corners whose peak curvature exceeds the limit (d shrunk to fit or tightened).
    pub over_limit: usize,
    /// Largest peak curvature over the curved corners, 1/m (0 when none).
    pub max_curvature_per_m: Real,
    /// The limit the smoothing aimed for, 1/m.
    pub curvature_limit_per_m: Real,
}

/// A smoothed, sampled path and what the smoothing did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SmoothedPath {
    /// The sampled path, from the first input point to the last.
    pub points: Vec<Point2>,
    /// Per-corner outcomes.
    pub report: SmoothReport,
}

/// Smooths the corners of `points` (a simplified path whose segments are collision-free)
/// for a robot of `radius_m` on `clearance`, with the curvature limit and the sample
/// spacing of `options`. A non-positive or non-finite curvature limit leaves every corner
/// sharp; a non-positive spacing uses half a cell. O(corners x tightenings x curve
/// samples + path length / spacing).
///
/// ```
/// use fusion_nav::geom::Point2;
/// use fusion_nav::map::{ClearanceMap, OccupancyGrid};
/// use fusion_nav::plan::SmoothOptions;
/// use fusion_nav::plan::smooth::smooth;
/// let grid = OccupancyGrid::free(10, 10, 1.0, Point2::origin());
/// let clearance = ClearanceMap::new(&grid, false);
/// let path = [Point2::new(1.5, 1.5), Point2::new(8.5, 1.5), Point2::new(8.5, 8.5)];
/// let out = smooth(&path, &clearance, 0.0, &SmoothOptions { max_curvature: 1.0, sample_spacing_m: 0.1 });
/// assert_eq!(out.report.smoothed, 1);
/// assert!((out.report.max_curvature_per_m - 1.0).abs() < 1e-9);
/// assert_eq!(out.points.last(), Some(&Point2::new(8.5, 8.5)));
/// ```
pub fn smooth(
    points: &[Point2],
    clearance: &ClearanceMap,
    radius_m: Real,
    options: &SmoothOptions,
) -> SmoothedPath {
    let kappa = options.max_curvature;
    let resolution = clearance.resolution_m();
    let spacing = if options.sample_spacing_m.is_finite() && options.sample_spacing_m > 0.0 {
        options.sample_spacing_m.max(resolution / 64.0)
    } else {
        resolution / 2.0
    };
    let report = SmoothReport { curvature_limit_per_m: kappa, ..SmoothReport::default() };
    let Some(&first) = points.first() else {
        return SmoothedPath { points: Vec::new(), report };
    };
    let n = points.len();
    let gammas: Vec<Real> = (0..n)
        .map(|i| if i == 0 || i + 1 == n { 0.0 } else { deflection(points[i - 1], points[i], points[i + 1]) })
        .collect();
    let is_corner = |i: usize| gammas[i] > MIN_DEFLECTION_RAD;
    let mut path = Smoothing { out: vec![first], cursor: first, spacing, report };
    for i in 1..n.saturating_sub(1) {
        if !is_corner(i) {
            continue;
        }
        let (w1, w2, w3) = (points[i - 1], points[i], points[i + 1]);
        let gamma = gammas[i];
        let share = |other: usize, length: Real| if is_corner(other) { 0.5 * length } else { length };
        let fit = share(i - 1, (w2 - w1).norm()).min(share(i + 1, (w3 - w2).norm()));
        let wanted = if kappa.is_finite() && kappa > 0.0 { corner_distance(gamma, kappa) } else { 0.0 };
        let corner = Corner { vertex: i, deflection_rad: gamma, limited: wanted > fit };
        match free_curves([w1, w2, w3], wanted.min(fit), spacing, clearance, radius_m) {
            Some((samples, d, halvings)) => path.curve(&corner, &samples, d, halvings, kappa),
            None => path.sharp(&corner, w2),
        }
    }
    let Smoothing { mut out, cursor, report, .. } = path;
    sample_line(cursor, points[n - 1], spacing, &mut out);
    // A last curve that takes the whole last segment ends within rounding of the end: end
    // exactly on it.
    if let Some(last) = out.last_mut() {
        *last = points[n - 1];
    }
    SmoothedPath { points: out, report }
}

/// The corner curves of `corner` at distance `d`, halved up to [`MAX_TIGHTENINGS`] times
/// until every sample segment is free for `radius_m`: the samples, the distance used and
/// how many halvings it took. `None` when no distance is free (or the curves degenerate).
fn free_curves(
    corner: [Point2; 3],
    mut d: Real,
    spacing: Real,
    clearance: &ClearanceMap,
    radius_m: Real,
) -> Option<(Vec<Point2>, Real, usize)> {
    let [w1, w2, w3] = corner;
    for halvings in 0..=MAX_TIGHTENINGS {
        let curves = CornerCurves::new(w1, w2, w3, d)?;
        let mut samples = vec![curves.first[0]];
        sample_bezier(&curves.first, spacing, false, &mut samples);
        sample_bezier(&curves.second, spacing, true, &mut samples);
        if samples.windows(2).all(|s| segment_is_free(s[0], s[1], clearance, radius_m)) {
            return Some((samples, d, halvings));
        }
        d *= 0.5;
    }
    None
}

/// One corner of the polyline being smoothed.
struct Corner {
    /// Its index in the polyline.
    vertex: usize,
    /// Its deflection, radians.
    deflection_rad: Real,
    /// Whether the segments, not the curvature limit, bounded its distance.
    limited: bool,
}

/// The smoothed path as it grows, corner by corner.
struct Smoothing {
    out: Vec<Point2>,
    /// Where the straight run to the next corner starts.
    cursor: Point2,
    spacing: Real,
    report: SmoothReport,
}

impl Smoothing {
    /// The straight run up to a corner's curves, then the curves (`samples`, at distance
    /// `d`, after `halvings`), and the corner's report.
    fn curve(&mut self, corner: &Corner, samples: &[Point2], d: Real, halvings: usize, kappa: Real) {
        let out = &mut self.out;
        sample_line(self.cursor, samples[0], self.spacing, out);
        if (out[out.len() - 1] - samples[0]).norm() > 1e-12 {
            out.push(samples[0]);
        }
        let start = out.len() - 1;
        out.extend_from_slice(&samples[1..]);
        self.cursor = samples[samples.len() - 1];
        let curvature = corner_curvature(corner.deflection_rad, d);
        let outcome = if halvings == 0 { CornerOutcome::Smoothed } else { CornerOutcome::Tightened };
        let report = &mut self.report;
        match outcome {
            CornerOutcome::Smoothed => report.smoothed += 1,
            _ => report.tightened += 1,
        }
        if curvature > kappa * (1.0 + 1e-9) {
            report.over_limit += 1;
        }
        report.max_curvature_per_m = report.max_curvature_per_m.max(curvature);
        report.corners.push(CornerReport {
            vertex: corner.vertex,
            deflection_deg: corner.deflection_rad.to_degrees(),
            d_m: d,
            curvature_per_m: Some(curvature),
            limited_by_segments: corner.limited,
            outcome,
            samples: start..out.len(),
        });
    }

    /// The straight run up to a corner kept sharp at `vertex`, and its report.
    fn sharp(&mut self, corner: &Corner, vertex: Point2) {
        sample_line(self.cursor, vertex, self.spacing, &mut self.out);
        self.cursor = vertex;
        self.report.kept_sharp += 1;
        self.report.corners.push(CornerReport {
            vertex: corner.vertex,
            deflection_deg: corner.deflection_rad.to_degrees(),
            d_m: 0.0,
            curvature_per_m: None,
            limited_by_segments: corner.limited,
            outcome: CornerOutcome::KeptSharp,
            samples: self.out.len() - 1..self.out.len(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;
    use std::f64::consts::PI;

    fn corner(gamma: Real, d: Real) -> CornerCurves {
        let w1 = Point2::new(-10.0, 0.0);
        let w2 = Point2::origin();
        let w3 = Point2::new(10.0 * gamma.cos(), 10.0 * gamma.sin());
        CornerCurves::new(w1, w2, w3, d).expect("a real corner")
    }

    #[test]
    fn constants_match_the_notes() {
        assert!((C2 - 0.579_795_897).abs() < 1e-8);
        assert!((C3 - (C2 + 4.0) / 13.2364).abs() < 1e-15);
    }

    #[test]
    fn curves_peak_at_kappa_max_at_the_joint_for_20_to_150_degrees() {
        let kappa = 2.0;
        for deg in (20..=150).step_by(5) {
            let gamma = (deg as Real).to_radians();
            let d = corner_distance(gamma, kappa);
            let c = corner(gamma, d);
            // B3 = E3 on the bisector, to the rounding of c1.
            assert!((c.first[3] - c.second[3]).norm() < 1e-3 * d, "{deg}: joint gap");
            // Curvature 0 at the ends, kappa_max at the joint, never above it.
            assert!(bezier_curvature(&c.first, 0.0).abs() < 1e-9);
            assert!(bezier_curvature(&c.second, 0.0).abs() < 1e-9);
            let at_joint = bezier_curvature(&c.first, 1.0);
            assert!((at_joint - kappa).abs() < 1e-3 * kappa, "{deg}: joint curvature {at_joint}");
            let mut peak: Real = 0.0;
            let mut peak_t = 0.0;
            for k in 0..=1000 {
                let t = k as Real / 1000.0;
                let kap = bezier_curvature(&c.first, t).abs();
                if kap > peak {
                    peak = kap;
                    peak_t = t;
                }
            }
            assert!((peak - kappa).abs() < 2e-3 * kappa, "{deg}: peak {peak}");
            assert!(peak_t > 0.99, "{deg}: peak at t = {peak_t}");
            // Curvature grows monotonically from 0 to the joint (a spiral).
            let mut last = -1.0;
            for k in 0..=100 {
                let kap = bezier_curvature(&c.first, k as Real / 100.0).abs();
                assert!(kap >= last - 1e-9, "{deg}: not monotone");
                last = kap;
            }
        }
    }

    #[test]
    fn joint_is_g1_and_g2_continuous() {
        for deg in [20.0, 45.0, 90.0, 135.0, 150.0] {
            let gamma = (deg as Real).to_radians();
            let c = corner(gamma, 1.0);
            // Path direction at the joint: along B3 - B2 on the first curve and along
            // -(E3 - E2) = E2 -> E3 reversed... the second curve runs E3 -> E0.
            let t1 = (c.first[3] - c.first[2]).normalize();
            let t2 = (c.second[2] - c.second[3]).normalize();
            assert!((t1 - t2).norm() < 1e-3, "{deg}: tangent jump");
            // Same signed curvature along the path direction. The second curve is run
            // backwards, which flips the sign of its parametric curvature.
            let k1 = bezier_curvature(&c.first, 1.0);
            let k2 = -bezier_curvature(&c.second, 1.0);
            assert!((k1 - k2).abs() < 2e-3 * k1.abs(), "{deg}: {k1} vs {k2}");
            // Tangent continuity at the ends: B0 -> B1 along the incoming segment.
            let incoming = Vector2::new(1.0, 0.0);
            assert!(((c.first[1] - c.first[0]).normalize() - incoming).norm() < 1e-12);
            let outgoing = Vector2::new(gamma.cos(), gamma.sin());
            assert!(((c.second[0] - c.second[1]).normalize() - outgoing).norm() < 1e-12);
        }
    }

    #[test]
    fn shrunk_d_reports_higher_curvature() {
        let gamma = PI / 2.0;
        let d = corner_distance(gamma, 2.0);
        assert!((corner_curvature(gamma, d / 2.0) - 4.0).abs() < 1e-9);
        let c = corner(gamma, d / 2.0);
        assert!((bezier_curvature(&c.first, 1.0) - 4.0).abs() < 4e-3);
    }

    #[test]
    fn shared_segments_are_split_and_ends_are_whole() {
        let grid = OccupancyGrid::free(40, 40, 1.0, Point2::origin());
        let clearance = ClearanceMap::new(&grid, false);
        // Two right-angle corners 2 m apart; kappa 0.5 wants d = 1.59 m each.
        let path =
            [Point2::new(1.5, 1.5), Point2::new(30.5, 1.5), Point2::new(30.5, 3.5), Point2::new(1.5, 3.5)];
        let out =
            smooth(&path, &clearance, 0.0, &SmoothOptions { max_curvature: 0.5, sample_spacing_m: 0.05 });
        assert_eq!(out.report.corners.len(), 2);
        for c in &out.report.corners {
            assert!(c.limited_by_segments);
            assert!((c.d_m - 1.0).abs() < 1e-12);
            assert!(c.curvature_per_m.unwrap() > 0.5);
        }
        assert_eq!(out.report.over_limit, 2);
        // A single corner with a short first segment uses all of it.
        let path = [Point2::new(1.5, 1.5), Point2::new(2.5, 1.5), Point2::new(2.5, 30.5)];
        let out =
            smooth(&path, &clearance, 0.0, &SmoothOptions { max_curvature: 0.5, sample_spacing_m: 0.05 });
        assert!((out.report.corners[0].d_m - 1.0).abs() < 1e-12);
        assert!((out.points[0] - path[0]).norm() < 1e-12);
    }

    #[test]
    fn colliding_curve_is_tightened_then_kept_sharp() {
        // An obstacle just inside the corner: the full curve (d = 6.35 m at kappa 0.25,
        // joint near (6.4, 1.9)) cuts cell (6, 1), a tighter one passes below it.
        let mut rows = vec!["..........".to_string(); 10];
        rows[8] = "......#...".to_string();
        let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
        let grid = OccupancyGrid::from_ascii(&rows, 1.0);
        let clearance = ClearanceMap::new(&grid, false);
        let path = [Point2::new(0.5, 0.5), Point2::new(8.5, 0.5), Point2::new(8.5, 9.5)];
        assert!(segment_is_free(path[0], path[1], &clearance, 0.0));
        assert!(segment_is_free(path[1], path[2], &clearance, 0.0));
        let opts = SmoothOptions { max_curvature: 0.25, sample_spacing_m: 0.05 };
        let out = smooth(&path, &clearance, 0.0, &opts);
        assert_eq!(out.report.tightened, 1, "{:?}", out.report);
        assert!(out.points.windows(2).all(|w| segment_is_free(w[0], w[1], &clearance, 0.0)));
        // A corner on a cell vertex with an obstacle cell filling its inside: the
        // segments run along grid lines, every curve, however tight, enters the obstacle.
        let grid = OccupancyGrid::from_ascii(&["....", "....", ".#..", "...."], 1.0);
        let clearance = ClearanceMap::new(&grid, false);
        let path = [Point2::new(2.0, 0.2), Point2::new(2.0, 2.0), Point2::new(0.2, 2.0)];
        assert!(path.windows(2).all(|w| segment_is_free(w[0], w[1], &clearance, 0.0)));
        let out = smooth(&path, &clearance, 0.0, &opts);
        assert_eq!(out.report.kept_sharp, 1, "{:?}", out.report);
        assert!(out.points.contains(&path[1]));
        assert!(out.points.windows(2).all(|w| segment_is_free(w[0], w[1], &clearance, 0.0)));
    }

    #[test]
    fn samples_are_evenly_spaced_and_end_at_the_goal() {
        let grid = OccupancyGrid::free(20, 20, 1.0, Point2::origin());
        let clearance = ClearanceMap::new(&grid, false);
        let path = [Point2::new(1.5, 1.5), Point2::new(15.5, 3.5), Point2::new(4.5, 17.5)];
        let out =
            smooth(&path, &clearance, 0.0, &SmoothOptions { max_curvature: 1.0, sample_spacing_m: 0.1 });
        assert_eq!(out.points.first(), Some(&path[0]));
        assert_eq!(out.points.last(), Some(&path[2]));
        for w in out.points.windows(2) {
            let step = (w[1] - w[0]).norm();
            assert!(step <= 0.1 * 1.01 && step > 0.03, "{step}");
        }
    }

    #[test]
    fn hairpins_and_bad_limits_stay_sharp() {
        let grid = OccupancyGrid::free(20, 20, 1.0, Point2::origin());
        let clearance = ClearanceMap::new(&grid, false);
        let path = [Point2::new(1.5, 1.5), Point2::new(10.5, 1.5), Point2::new(3.5, 1.5)];
        let out = smooth(&path, &clearance, 0.0, &SmoothOptions::default());
        assert_eq!(out.report.kept_sharp, 1);
        let path = [Point2::new(1.5, 1.5), Point2::new(10.5, 1.5), Point2::new(10.5, 8.5)];
        let out =
            smooth(&path, &clearance, 0.0, &SmoothOptions { max_curvature: 0.0, sample_spacing_m: 0.1 });
        assert_eq!(out.report.kept_sharp, 1);
        let out = smooth(
            &path,
            &clearance,
            0.0,
            &SmoothOptions { max_curvature: Real::NAN, sample_spacing_m: -1.0 },
        );
        assert_eq!(out.report.kept_sharp, 1);
        assert_eq!(out.points.last(), Some(&path[2]));
    }
}

//! The dynamic window (the paper's equations 11-12), the admissibility rule of equation 13,
//! and the sampling of the window's velocities.

use super::super::{RobotLimits, VelocityCommand};
use super::DwaParams;
use crate::geom::Real;

/// The dynamic window: the velocities a command may take this period (equations 11-12).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicWindow {
    /// Lowest speed, m/s.
    pub v_min_mps: Real,
    /// Highest speed, m/s.
    pub v_max_mps: Real,
    /// Lowest yaw rate, rad/s.
    pub w_min_radps: Real,
    /// Highest yaw rate, rad/s.
    pub w_max_radps: Real,
}

impl DynamicWindow {
    /// The robot's limits intersected with what the accelerations reach from `current`
    /// within `dt_s`. Speeds moving away from zero use the acceleration limit, speeds moving
    /// towards zero the braking limit. When the current velocity lies outside the limits
    /// (so the intersection is empty), the window is the reachable velocity nearest to them.
    ///
    /// ```
    /// use fusion_nav::local::{DynamicWindow, RobotLimits, VelocityCommand};
    /// let limits = RobotLimits::paper();
    /// let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 0.5, w_radps: 0.0 }, 0.1);
    /// assert!((w.v_max_mps - 0.52).abs() < 1e-9 && (w.v_min_mps - 0.48).abs() < 1e-9);
    /// ```
    pub fn new(limits: &RobotLimits, current: VelocityCommand, dt_s: Real) -> Self {
        let dt = dt_s.max(0.0);
        let v = current.v_mps;
        let up = if v < 0.0 { limits.max_brake_mps2 } else { limits.max_accel_mps2 };
        let down = if v > 0.0 { limits.max_brake_mps2 } else { limits.max_accel_mps2 };
        let (v_min_mps, v_max_mps) =
            intersect(v - down * dt, v + up * dt, limits.min_speed_mps, limits.max_speed_mps);
        let w = current.w_radps;
        let dw = limits.max_yaw_accel_radps2 * dt;
        let (w_min_radps, w_max_radps) =
            intersect(w - dw, w + dw, -limits.max_yaw_rate_radps, limits.max_yaw_rate_radps);
        Self { v_min_mps, v_max_mps, w_min_radps, w_max_radps }
    }

    /// Whether a command lies inside the window (with a tolerance of 1e-9).
    pub fn contains(&self, command: VelocityCommand) -> bool {
        const EPS: Real = 1e-9;
        command.v_mps >= self.v_min_mps - EPS
            && command.v_mps <= self.v_max_mps + EPS
            && command.w_radps >= self.w_min_radps - EPS
            && command.w_radps <= self.w_max_radps + EPS
    }

    /// The command of the window nearest to zero velocity (hardest braking).
    pub fn brake(&self) -> VelocityCommand {
        VelocityCommand {
            v_mps: 0.0f64.clamp(self.v_min_mps, self.v_max_mps),
            w_radps: 0.0f64.clamp(self.w_min_radps, self.w_max_radps),
        }
    }
}

/// Intersects the reachable interval [lo, hi] with the limits [min, max]; an empty
/// intersection gives the reachable end nearest to the limits.
fn intersect(lo: Real, hi: Real, min: Real, max: Real) -> (Real, Real) {
    let (a, b) = (lo.max(min), hi.min(max));
    if a <= b {
        (a, b)
    } else if lo > max {
        (lo, lo)
    } else {
        (hi, hi)
    }
}

/// The admissibility rule of equation 13: the robot can stop before the nearest obstacle on
/// the trajectory: |v| <= sqrt(2 dist v_brake) and |w| <= sqrt(2 dist w_brake), `dist_m` the
/// distance travelled along the trajectory to that obstacle (infinite when none).
///
/// ```
/// use fusion_nav::local::{is_admissible, RobotLimits};
/// let limits = RobotLimits::paper(); // brakes at 0.2 m/s^2
/// assert!(is_admissible(1.0, 0.0, 2.5, &limits)); // 1 m/s stops in exactly 2.5 m
/// assert!(!is_admissible(1.0, 0.0, 2.4, &limits));
/// ```
pub fn is_admissible(v_mps: Real, w_radps: Real, dist_m: Real, limits: &RobotLimits) -> bool {
    if dist_m.is_infinite() {
        return true;
    }
    let d = dist_m.max(0.0);
    v_mps * v_mps <= 2.0 * d * limits.max_brake_mps2 + 1e-12
        && w_radps * w_radps <= 2.0 * d * limits.max_yaw_accel_radps2 + 1e-12
}

/// The speeds (`vs`, m/s) and yaw rates (`ws`, rad/s) to roll out from `window`, the top
/// speed capped at `speed_cap_mps` (never below the window's lowest).
pub(super) fn sample_velocities(
    params: &DwaParams,
    window: &DynamicWindow,
    speed_cap_mps: Option<Real>,
    vs: &mut Vec<Real>,
    ws: &mut Vec<Real>,
) {
    let mut v_hi = window.v_max_mps;
    if let Some(cap) = speed_cap_mps {
        v_hi = v_hi.min(cap.max(window.v_min_mps));
    }
    sample_axis(window.v_min_mps, v_hi, params.v_samples, params.v_resolution_mps, false, vs);
    let (w_lo, w_hi) = (window.w_min_radps, window.w_max_radps);
    sample_axis(w_lo, w_hi, params.w_samples, params.w_resolution_radps, true, ws);
}

/// Samples [lo, hi] into `out`: evenly with `n` samples, or at `resolution` steps (at most
/// `n`), both ends included; with `with_zero`, 0 is added when it lies strictly inside.
pub(super) fn sample_axis(
    lo: Real,
    hi: Real,
    n: usize,
    resolution: Option<Real>,
    with_zero: bool,
    out: &mut Vec<Real>,
) {
    out.clear();
    if hi - lo < 1e-9 {
        out.push(lo);
        return;
    }
    let count = match resolution {
        Some(r) if r > 0.0 => (((hi - lo) / r).floor() as usize + 1).clamp(2, n.max(2)),
        _ => n.max(2),
    };
    out.extend((0..count).map(|i| lo + (hi - lo) * i as Real / (count - 1) as Real));
    if with_zero && lo < 0.0 && hi > 0.0 && out.iter().all(|x| x.abs() > 1e-9) {
        out.push(0.0);
    }
}

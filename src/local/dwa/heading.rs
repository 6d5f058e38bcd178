//! The heading term's angles: a fast `atan2` for the upper half plane, the signed angle
//! between two directions, and the error of an arc counted the way round the robot turns.

use crate::geom::{Real, Vector2};

/// atan2(y, x) for y >= 0, in [0, pi], to within 2e-5 rad (a degree-11 odd minimax
/// polynomial on [0, 1] after folding by symmetry): the heading term of every sampled
/// trajectory, where libm's `atan2` was a tenth of a control step.
pub(super) fn angle_of(y: Real, x: Real) -> Real {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        return 0.0;
    }
    let a = num / den;
    let s = a * a;
    let mut r = a
        * (0.99997726
            + s * (-0.33262347 + s * (0.19354346 + s * (-0.11643287 + s * (0.05265332 + s * -0.01172120)))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 { PI - r } else { r }
}

/// The signed angle from the unit vector `h` to `to`, in [-pi, pi] (counter-clockwise
/// positive), by [`angle_of`].
pub(super) fn signed_angle(h: Vector2, to: Vector2) -> Real {
    let a = angle_of(h.perp(&to).abs(), h.dot(&to));
    if h.perp(&to) < 0.0 { -a } else { a }
}

/// The heading term's error of one arc, in [0, pi]: the angle between the end heading and
/// the direction from the end to the goal (`end_err`, signed, the paper's equation 15),
/// taken the way round the robot would turn. The arc turns by `turn_rad` (w times the
/// horizon, unwrapped), so the goal's direction relative to the present heading is
/// `turn_rad + end_err` up to whole turns; the representative nearest `goal_bearing` (the
/// goal's direction from the robot now, relative to its heading) is the one the robot
/// turns towards, and the error is how far the arc's turn misses it, capped at pi.
///
/// Departure from the paper (README, simulator section): equation 15 wraps the end heading,
/// so a 3 s arc at 1.5 rad/s (258 degrees) that turns the long way round, or circles a close
/// local goal and comes back facing it, scores as well as the short turn; robots of the
/// simulator then turned up to 320 degrees the long way round to face a path 140 degrees
/// away. For an arc that
/// turns less than pi past the goal's direction this is equation 15's angle exactly.
pub(super) fn unwrapped_heading_error(turn_rad: Real, end_err: Real, goal_bearing: Real) -> Real {
    use std::f64::consts::{PI, TAU};
    let miss = goal_bearing - (turn_rad + end_err);
    if miss.abs() <= PI {
        // Most arcs: no whole turn between them and the goal (and no rounding call).
        return end_err.abs().min(PI);
    }
    let k = (miss / TAU).round();
    (end_err + k * TAU).abs().min(PI)
}

//! Geometry vocabulary shared by every module: scalar, point, vector and pose aliases.
//!
//! World coordinates are metres in the map frame (x right, y up, as in ROS); angles are
//! radians, counter-clockwise from +x.

/// The scalar type of the whole crate.
pub type Real = f64;
/// A point in the map frame, metres.
pub type Point2 = nalgebra::Point2<Real>;
/// A displacement or velocity in the map frame.
pub type Vector2 = nalgebra::Vector2<Real>;

/// A planar pose: position in metres and heading `theta` in radians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// x, metres.
    pub x: Real,
    /// y, metres.
    pub y: Real,
    /// Heading, radians counter-clockwise from +x.
    pub theta: Real,
}

impl Pose {
    /// A pose from its parts.
    pub fn new(x: Real, y: Real, theta: Real) -> Self {
        Self { x, y, theta }
    }

    /// The position part.
    pub fn position(&self) -> Point2 {
        Point2::new(self.x, self.y)
    }
}

/// Wraps an angle to (-pi, pi].
///
/// ```
/// use fusion_nav::geom::normalize_angle;
/// assert!((normalize_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
/// ```
pub fn normalize_angle(angle_rad: Real) -> Real {
    use std::f64::consts::{PI, TAU};
    let a = angle_rad.rem_euclid(TAU);
    if a > PI { a - TAU } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    #[test]
    fn normalize_angle_maps_onto_the_half_open_interval_ending_at_pi() {
        // Pi itself, and minus pi, are pi: the interval is (-pi, pi], so a heading error of
        // exactly half a turn has one sign.
        assert_abs_diff_eq!(normalize_angle(PI), PI, epsilon = 1e-12);
        assert_abs_diff_eq!(normalize_angle(-PI), PI, epsilon = 1e-12);
        assert_abs_diff_eq!(normalize_angle(0.0), 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(normalize_angle(-1.5 * PI), FRAC_PI_2, epsilon = 1e-12);
        assert_abs_diff_eq!(normalize_angle(7.0), 7.0 - TAU, epsilon = 1e-12);
        assert_abs_diff_eq!(normalize_angle(-7.0), TAU - 7.0, epsilon = 1e-12);
    }
}

//! Validation of robot sessions' messages: the physical ranges of a robot's limits and
//! the plausibility of an update's pose, velocity, obstacles and `dt`.
//!
//! Pure functions over the wire types of [`super::ws`], used by the server and by the
//! `ws_messages` fuzz target alike. Every range is in one table here ([`ROBOT_RANGES`],
//! [`DT_S`], [`TRACK_RADIUS_M`], [`TRACK_SPEED_MPS`], [`WORLD_MARGIN_M`]); the caps on counts
//! are the configuration's ([`UpdateCaps`]). The ranges are chosen so that the worst legal
//! control step is bounded (benches/dwa.rs, `worst_legal_update`): the DWA's distance grid of
//! sensed points grows with the square of the speed times the horizon, so the speed is the
//! range that matters most.

use crate::geom::{Point2, Real, Vector2};
use crate::local::{Observation, RobotLimits, TrackObservation, VelocityCommand};
use crate::map::OccupancyGrid;

use crate::wire::{RobotBody, TrackBody, UpdateMessage};

/// A closed range of legal values of one field, with its unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// The field's name on the wire.
    pub field: &'static str,
    /// Smallest legal value.
    pub min: Real,
    /// Largest legal value.
    pub max: Real,
    /// The unit, for messages.
    pub unit: &'static str,
}

impl Range {
    /// `value` when it is finite and inside the range; else a message naming
    /// `prefix.field`, the range and the value.
    pub fn check(&self, prefix: &str, value: Real) -> Result<Real, String> {
        if value.is_finite() && value >= self.min && value <= self.max {
            Ok(value)
        } else {
            Err(format!(
                "{prefix}{} must be within [{}, {}] {}, got {value}",
                self.field, self.min, self.max, self.unit
            ))
        }
    }
}

/// Body radius: up to a 3 m wide robot.
pub const ROBOT_RADIUS_M: Range = Range { field: "radius", min: 0.0, max: 1.5, unit: "m" };
/// Largest forward speed: indoor and warehouse robots. This range bounds a step's cost.
pub const ROBOT_MAX_SPEED_MPS: Range = Range { field: "max_speed", min: 0.01, max: 2.0, unit: "m/s" };
/// Largest yaw rate.
pub const ROBOT_MAX_YAW_RATE_RADPS: Range =
    Range { field: "max_yaw_rate", min: 0.01, max: 6.0, unit: "rad/s" };
/// Largest linear acceleration.
pub const ROBOT_MAX_ACCEL_MPS2: Range = Range { field: "max_accel", min: 0.01, max: 5.0, unit: "m/s^2" };
/// Largest yaw acceleration.
pub const ROBOT_MAX_YAW_ACCEL_RADPS2: Range =
    Range { field: "max_yaw_accel", min: 0.01, max: 20.0, unit: "rad/s^2" };

/// Every settable robot parameter's range (the DWA's horizon and sampling are not settable).
pub const ROBOT_RANGES: [Range; 5] = [
    ROBOT_RADIUS_M,
    ROBOT_MAX_SPEED_MPS,
    ROBOT_MAX_YAW_RATE_RADPS,
    ROBOT_MAX_ACCEL_MPS2,
    ROBOT_MAX_YAW_ACCEL_RADPS2,
];

/// Seconds since the previous update.
pub const DT_S: Range = Range { field: "dt", min: 0.001, max: 1.0, unit: "s" };
/// A track's radius.
pub const TRACK_RADIUS_M: Range = Range { field: "radius", min: 0.0, max: 5.0, unit: "m" };
/// Each component of a track's velocity (a running person is 5 m/s).
pub const TRACK_SPEED_MPS: Range = Range { field: "vx/vy", min: -20.0, max: 20.0, unit: "m/s" };
/// How far outside the map's bounds a pose, point or track may lie, metres.
pub const WORLD_MARGIN_M: Real = 10.0;

/// The caps on what one update may carry (from the configuration).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UpdateCaps {
    /// Most obstacle points.
    pub max_points: usize,
    /// Most tracks.
    pub max_tracks: usize,
    /// Longest track id, bytes.
    pub max_track_id_bytes: usize,
}

/// What an update is checked against: the session's map area, robot and caps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateRules {
    /// Control period assumed when an update carries no `dt`, seconds.
    pub default_dt_s: Real,
    /// Lower-left corner of the legal area (the map's bounds less the margin).
    pub area_min: Point2,
    /// Upper-right corner of the legal area (the map's bounds plus the margin).
    pub area_max: Point2,
    /// The session's robot: a reported velocity is clamped into its limits.
    pub robot: RobotLimits,
    /// The caps on counts.
    pub caps: UpdateCaps,
}

impl UpdateRules {
    /// The rules of a session on `grid`: its bounds grown by [`WORLD_MARGIN_M`].
    pub fn new(grid: &OccupancyGrid, robot: RobotLimits, default_dt_s: Real, caps: UpdateCaps) -> Self {
        let (lo, hi) = grid.bounds();
        let margin = Vector2::new(WORLD_MARGIN_M, WORLD_MARGIN_M);
        Self { default_dt_s, area_min: lo - margin, area_max: hi + margin, robot, caps }
    }

    /// `(x, y)` as a point when it is finite and inside the legal area; else a message
    /// naming `field`.
    fn point(&self, field: &str, x: Real, y: Real) -> Result<Point2, String> {
        let inside = |v: Real, lo: Real, hi: Real| v.is_finite() && v >= lo && v <= hi;
        if inside(x, self.area_min.x, self.area_max.x) && inside(y, self.area_min.y, self.area_max.y) {
            Ok(Point2::new(x, y))
        } else {
            Err(format!(
                "{field} ({x}, {y}) is outside the map's bounds plus {WORLD_MARGIN_M} m: \
                 x within [{}, {}], y within [{}, {}]",
                self.area_min.x, self.area_max.x, self.area_min.y, self.area_max.y
            ))
        }
    }
}

impl RobotBody {
    /// These limits over `base`; an error names a field outside its range
    /// ([`ROBOT_RANGES`]).
    pub fn apply(&self, base: RobotLimits) -> Result<RobotLimits, String> {
        let mut robot = base;
        let fields = [
            (ROBOT_RADIUS_M, self.radius, &mut robot.radius_m),
            (ROBOT_MAX_SPEED_MPS, self.max_speed, &mut robot.max_speed_mps),
            (ROBOT_MAX_YAW_RATE_RADPS, self.max_yaw_rate, &mut robot.max_yaw_rate_radps),
            (ROBOT_MAX_ACCEL_MPS2, self.max_accel, &mut robot.max_accel_mps2),
            (ROBOT_MAX_YAW_ACCEL_RADPS2, self.max_yaw_accel, &mut robot.max_yaw_accel_radps2),
        ];
        for (range, value, slot) in fields {
            if let Some(value) = value {
                *slot = range.check("robot.", value)?;
            }
        }
        Ok(robot)
    }
}

/// `velocity` clamped into the robot's speed and yaw-rate limits.
pub fn clamp_velocity(velocity: VelocityCommand, robot: &RobotLimits) -> VelocityCommand {
    let (lo, hi) = (robot.min_speed_mps.min(robot.max_speed_mps), robot.max_speed_mps);
    let w = robot.max_yaw_rate_radps.abs();
    VelocityCommand { v_mps: velocity.v_mps.clamp(lo, hi), w_radps: velocity.w_radps.clamp(-w, w) }
}

/// The control step's input from an update: every number finite and plausible (the pose,
/// points and tracks inside the map's bounds plus [`WORLD_MARGIN_M`], `dt` within
/// [`DT_S`], tracks' radii and velocities within [`TRACK_RADIUS_M`] and
/// [`TRACK_SPEED_MPS`]), the counts within the caps, the velocity clamped into the robot's
/// limits. An error names the offending field, e.g. `obstacles.points[3]`.
pub fn observation(update: &UpdateMessage, rules: &UpdateRules) -> Result<Observation, String> {
    let dt_s = DT_S.check("", update.dt.unwrap_or(rules.default_dt_s))?;
    let p = update.pose;
    rules.point("pose", p.x, p.y)?;
    if !p.theta.is_finite() {
        return Err(format!("pose.theta must be finite, got {}", p.theta));
    }
    let v = update.velocity;
    if !(v.v.is_finite() && v.w.is_finite()) {
        return Err(format!("velocity must be finite, got v {} w {}", v.v, v.w));
    }
    let velocity = clamp_velocity(VelocityCommand { v_mps: v.v, w_radps: v.w }, &rules.robot);
    Ok(Observation {
        dt_s,
        pose: p.into(),
        velocity,
        points: points(&update.obstacles.points, rules)?,
        tracks: tracks(&update.obstacles.tracks, rules)?,
        peers: Vec::new(),
        obstacles: Vec::new(),
    })
}

fn points(raw: &[[Real; 2]], rules: &UpdateRules) -> Result<Vec<Point2>, String> {
    let cap = rules.caps.max_points;
    if raw.len() > cap {
        return Err(format!("obstacles.points has {} points, the limit is {cap}", raw.len()));
    }
    raw.iter().enumerate().map(|(i, &[x, y])| rules.point(&format!("obstacles.points[{i}]"), x, y)).collect()
}

fn tracks(raw: &[TrackBody], rules: &UpdateRules) -> Result<Vec<TrackObservation>, String> {
    let cap = rules.caps.max_tracks;
    if raw.len() > cap {
        return Err(format!("obstacles.tracks has {} tracks, the limit is {cap}", raw.len()));
    }
    raw.iter().enumerate().map(|(i, t)| track(i, t, rules)).collect()
}

fn track(i: usize, t: &TrackBody, rules: &UpdateRules) -> Result<TrackObservation, String> {
    let field = format!("obstacles.tracks[{i}]");
    let id_cap = rules.caps.max_track_id_bytes;
    if t.id.len() > id_cap {
        return Err(format!("{field}.id is {} bytes long, the limit is {id_cap}", t.id.len()));
    }
    let position = rules.point(&field, t.x, t.y)?;
    let radius_m = TRACK_RADIUS_M.check(&format!("{field}."), t.radius)?;
    let velocity = match (t.vx, t.vy) {
        (Some(vx), Some(vy)) => {
            let vx = TRACK_SPEED_MPS.check(&format!("{field}."), vx)?;
            let vy = TRACK_SPEED_MPS.check(&format!("{field}."), vy)?;
            Some(Vector2::new(vx, vy))
        }
        _ => None,
    };
    Ok(TrackObservation { id: t.id.clone(), position, radius_m, velocity })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{ObstaclesBody, PoseBody, VelocityBody};

    fn rules() -> UpdateRules {
        let grid = OccupancyGrid::free(100, 50, 0.1, Point2::new(0.0, 0.0));
        let caps = UpdateCaps { max_points: 4, max_tracks: 2, max_track_id_bytes: 8 };
        UpdateRules::new(&grid, RobotLimits::default(), 0.1, caps)
    }

    fn update() -> UpdateMessage {
        UpdateMessage {
            seq: 1,
            pose: PoseBody { x: 1.0, y: 1.0, theta: 0.0 },
            velocity: VelocityBody::default(),
            obstacles: ObstaclesBody::default(),
            dt: None,
        }
    }

    fn track_body(id: &str) -> TrackBody {
        TrackBody { id: id.into(), x: 2.0, y: 2.0, radius: 0.3, vx: Some(0.5), vy: Some(0.0) }
    }

    #[test]
    fn a_robot_parameter_outside_its_range_is_named_with_the_range() {
        let body = RobotBody { max_speed: Some(1e6), ..RobotBody::default() };
        let message = body.apply(RobotLimits::default()).unwrap_err();
        assert!(message.contains("robot.max_speed") && message.contains("[0.01, 2]"), "{message}");
        for range in ROBOT_RANGES {
            assert!(range.check("", range.min).is_ok() && range.check("", range.max).is_ok());
            assert!(range.check("", range.max * 1.01 + 1e-9).is_err(), "{}", range.field);
            assert!(range.check("", Real::NAN).is_err());
        }
    }

    #[test]
    fn the_openapi_schema_states_the_same_ranges() {
        let schema = serde_json::to_value(<RobotBody as utoipa::PartialSchema>::schema()).unwrap();
        for range in ROBOT_RANGES {
            let field = &schema["properties"][range.field];
            assert_eq!(field["minimum"].as_f64(), Some(range.min), "{}: {field}", range.field);
            assert_eq!(field["maximum"].as_f64(), Some(range.max), "{}: {field}", range.field);
        }
    }

    #[test]
    fn legal_robot_parameters_are_applied() {
        let body = RobotBody { radius: Some(0.0), max_speed: Some(2.0), ..RobotBody::default() };
        let robot = body.apply(RobotLimits::default()).unwrap();
        assert_eq!((robot.radius_m, robot.max_speed_mps), (0.0, 2.0));
    }

    #[test]
    fn a_pose_far_off_the_map_is_refused() {
        let mut far = update();
        far.pose = PoseBody { x: 1e10, y: 1e10, theta: 0.0 };
        assert!(observation(&far, &rules()).unwrap_err().starts_with("pose"));
        let mut near = update();
        near.pose = PoseBody { x: -9.0, y: 14.0, theta: 0.0 };
        assert!(observation(&near, &rules()).is_ok());
    }

    #[test]
    fn a_bad_point_or_track_is_named_by_its_index() {
        let mut bad = update();
        bad.obstacles.points = vec![[1.0, 1.0], [2.0, 2.0], [3.0, Real::INFINITY]];
        assert!(observation(&bad, &rules()).unwrap_err().starts_with("obstacles.points[2]"));
        let mut bad = update();
        bad.obstacles.tracks = vec![track_body("a"), TrackBody { radius: 50.0, ..track_body("b") }];
        assert!(observation(&bad, &rules()).unwrap_err().starts_with("obstacles.tracks[1].radius"));
        let mut bad = update();
        bad.obstacles.tracks = vec![TrackBody { vx: Some(1e9), ..track_body("a") }];
        assert!(observation(&bad, &rules()).unwrap_err().starts_with("obstacles.tracks[0].vx/vy"));
        let mut bad = update();
        bad.obstacles.tracks = vec![track_body("a-very-long-id")];
        assert!(observation(&bad, &rules()).unwrap_err().contains("limit is 8"));
    }

    #[test]
    fn counts_over_the_caps_are_refused_naming_count_and_cap() {
        let mut many = update();
        many.obstacles.points = vec![[1.0, 1.0]; 5];
        assert_eq!(
            observation(&many, &rules()).unwrap_err(),
            "obstacles.points has 5 points, the limit is 4"
        );
        let mut many = update();
        many.obstacles.tracks = vec![track_body("a"), track_body("b"), track_body("c")];
        assert_eq!(
            observation(&many, &rules()).unwrap_err(),
            "obstacles.tracks has 3 tracks, the limit is 2"
        );
    }

    #[test]
    fn dt_outside_its_range_is_refused_and_absent_dt_is_the_default() {
        for dt in [0.0, -1.0, 5.0, Real::NAN] {
            let mut bad = update();
            bad.dt = Some(dt);
            assert!(observation(&bad, &rules()).unwrap_err().starts_with("dt"), "{dt}");
        }
        assert!((observation(&update(), &rules()).unwrap().dt_s - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_reported_velocity_is_clamped_into_the_limits() {
        let mut fast = update();
        fast.velocity = VelocityBody { v: 1e6, w: -1e6 };
        let robot = RobotLimits::default();
        let velocity = observation(&fast, &rules()).unwrap().velocity;
        assert_eq!((velocity.v_mps, velocity.w_radps), (robot.max_speed_mps, -robot.max_yaw_rate_radps));
        fast.velocity = VelocityBody { v: Real::NAN, w: 0.0 };
        assert!(observation(&fast, &rules()).unwrap_err().starts_with("velocity"));
    }
}

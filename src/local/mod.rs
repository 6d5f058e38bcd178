//! Local planning: the optimised Dynamic Window Approach of the paper's section 3, fused
//! with the global plan (section 4).
//!
//! This module is pure: time arrives as `dt`, nothing is read from a clock or a socket.
//! A controller never runs a global search: a step that needs one asks its caller
//! ([`Step::Plan`], a [`PathRequest`]) and is resumed with the outcome ([`PlanOutcome`]).

mod behaviour;
mod dwa;
mod navigator;
mod request;

pub use behaviour::{Behaviour, Mode, RecoveryPhase, Side};
pub use dwa::{
    DwaChoice, DwaParams, DwaPlanner, DwaQuery, DynamicWindow, MovingObstacle, Normalization, ObstacleField,
    PathWindow, PointIndex, is_admissible,
};
pub use navigator::{ALIGNED_RAD, BehaviourParams, Navigator, NavigatorConfig, RecoveryParams, ReplanParams};
pub use request::{PathRequest, PlanOutcome};

use crate::geom::{Point2, Pose, Real, Vector2};
use crate::map::{Cell, SensedCells};

/// A velocity command for a differential-drive robot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    /// Forward speed, m/s.
    pub v_mps: Real,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub w_radps: Real,
}

/// A tracked obstacle as the robot sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackObservation {
    /// Stable id across updates.
    pub id: String,
    /// Centre, world metres.
    pub position: Point2,
    /// Radius, metres.
    pub radius_m: Real,
    /// Velocity, m/s, when the sensor knows it; otherwise estimated from successive updates.
    pub velocity: Option<Vector2>,
}

/// One control-period input.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observation {
    /// Time since the previous observation, seconds.
    pub dt_s: Real,
    /// The robot's pose.
    pub pose: Pose,
    /// The robot's current velocity.
    pub velocity: VelocityCommand,
    /// Sensed obstacle points, world metres.
    pub points: Vec<Point2>,
    /// Tracked (possibly moving) obstacles.
    pub tracks: Vec<TrackObservation>,
    /// The other robots of the fleet nearby, as they announced themselves
    /// ([`crate::fleet::Fleet::peers_of`]); a track within [`PEER_TRACK_MARGIN_M`] of one
    /// is taken to be that robot and dropped.
    pub peers: Vec<Peer>,
    /// The obstacles off the map that the fleet remembers near the robot (sensed by any
    /// robot of the map; [`crate::fleet::Fleet::obstacles_near`]): cells of the map's grid,
    /// sorted. Those on the path ahead make the robot replan around them.
    pub obstacles: Vec<Cell>,
}

/// A sensed track whose centre is within the peer's radius plus this of a peer's centre is
/// that robot, seen by the client's sensors too: the navigator drops it, metres.
pub const PEER_TRACK_MARGIN_M: Real = 0.3;

/// Another robot of the fleet as this one sees it: exactly where it is and the arc it has
/// chosen for the horizon (a DWA trajectory is a constant command), from its own
/// announcement, with the right of way between the two.
#[derive(Clone, Debug, PartialEq)]
pub struct Peer {
    /// Its id.
    pub id: String,
    /// Its pose.
    pub pose: Pose,
    /// The command it chose: it drives this arc from `pose`.
    pub command: VelocityCommand,
    /// Its radius, metres.
    pub radius_m: Real,
    /// Whether this robot has the right of way over it ([`crate::fleet::has_right_of_way`]):
    /// in a head-on meeting it holds its line and the peer gives way; at a crossing that
    /// both reach at about the same time it goes first.
    pub right_of_way: bool,
    /// Whether this robot breaks a waiting cycle with it: it treats the peer as a static
    /// obstacle (drives and replans around it) instead of waiting for it.
    pub obstacle: bool,
}

/// A goal pose: position, and heading when it matters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// Goal position, world metres.
    pub position: Point2,
    /// Goal heading, radians; `None` accepts any heading.
    pub theta: Option<Real>,
}

/// The robot's kinematic limits (differential drive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotLimits {
    /// Body radius, metres.
    pub radius_m: Real,
    /// Largest forward speed, m/s.
    pub max_speed_mps: Real,
    /// Smallest speed (negative allows reversing), m/s.
    pub min_speed_mps: Real,
    /// Largest yaw rate magnitude, rad/s.
    pub max_yaw_rate_radps: Real,
    /// Largest linear acceleration, m/s^2.
    pub max_accel_mps2: Real,
    /// Largest linear braking deceleration, m/s^2.
    pub max_brake_mps2: Real,
    /// Largest yaw acceleration, rad/s^2.
    pub max_yaw_accel_radps2: Real,
}

impl RobotLimits {
    /// The section 5.2 robot (docs/paper.md, section 2.4): 1 m/s, 20 deg/s, 0.2 m/s^2, 50 deg/s^2.
    pub fn paper() -> Self {
        Self {
            radius_m: 0.2,
            max_speed_mps: 1.0,
            min_speed_mps: 0.0,
            max_yaw_rate_radps: 20f64.to_radians(),
            max_accel_mps2: 0.2,
            max_brake_mps2: 0.2,
            max_yaw_accel_radps2: 50f64.to_radians(),
        }
    }
}

impl Default for RobotLimits {
    /// A small indoor robot (TurtleBot-like): 0.5 m/s, 1.5 rad/s.
    fn default() -> Self {
        Self {
            radius_m: 0.2,
            max_speed_mps: 0.5,
            min_speed_mps: -0.1,
            max_yaw_rate_radps: 1.5,
            max_accel_mps2: 0.5,
            max_brake_mps2: 1.0,
            max_yaw_accel_radps2: 3.0,
        }
    }
}

/// What one control step decides.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOutput {
    /// The command to send.
    pub command: VelocityCommand,
    /// What the robot is doing (its [`Behaviour::mode`] is the wire's `mode`).
    pub behaviour: Behaviour,
    /// The point the local planner is driving to, world metres.
    pub local_goal: Point2,
    /// The new global path, when this step replanned.
    pub replanned: Option<Vec<Point2>>,
    /// What the DWA made of the step, when the step ran it (a turn on the spot or a
    /// recovery does not); its command may still give way to waiting or a step aside.
    pub dwa: Option<DwaSummary>,
    /// What the step's sensing did to the robot's remembered obstacles (cells marked by
    /// points off the map, cells seen through), for the fleet to share.
    pub sensed: SensedCells,
}

impl StepOutput {
    /// The wire's mode of the step's behaviour.
    pub fn mode(&self) -> Mode {
        self.behaviour.mode()
    }
}

/// The DWA's evaluation of one step, for traces (`sim --out`) and debugging.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DwaSummary {
    /// Whether the chosen trajectory met every constraint (else it is the least-bad one).
    pub safe: bool,
    /// Trajectories that met every constraint.
    pub n_safe: usize,
    /// Trajectories sampled.
    pub n_sampled: usize,
    /// Smallest static surface gap along the chosen trajectory, metres (capped).
    pub static_gap_m: Real,
    /// Smallest predicted surface gap to moving obstacles along it, metres (capped).
    pub dynamic_gap_m: Real,
}

impl From<&DwaChoice> for DwaSummary {
    fn from(choice: &DwaChoice) -> Self {
        Self {
            safe: choice.safe,
            n_safe: choice.n_safe,
            n_sampled: choice.n_sampled,
            static_gap_m: choice.static_gap_m,
            dynamic_gap_m: choice.dynamic_gap_m,
        }
    }
}

/// What one control step comes to: a command, or a global plan the controller needs first.
#[derive(Debug)]
#[must_use = "a `Step::Plan` must be run and handed back with `Controller::resume`"]
pub enum Step {
    /// The step is done.
    Command(StepOutput),
    /// The step waits for this global plan: the caller runs it ([`PathRequest::run`]) and
    /// hands the result to [`Controller::resume`] with the same observation.
    Plan(PathRequest),
}

/// A closed-loop controller: one observation in, one command out. The simulator and the
/// service drive any implementation of this.
///
/// A controller never runs a global search itself: a step that needs one (a replan)
/// returns [`Step::Plan`], the caller runs it where searches belong (the simulator inline,
/// the service on its planning workers) and resumes the step with the outcome; the resumed
/// step may ask again (a recovery's replan after a replan), so the caller loops.
/// [`Self::step_inline`] is that loop for callers that plan inline.
pub trait Controller {
    /// The current global path, world metres.
    fn global_path(&self) -> &[Point2];
    /// One control step, up to its first global plan.
    fn step(&mut self, observation: &Observation) -> Step;
    /// Goes on with the step that asked for a plan, with the same observation and what
    /// became of the plan. The default, for a controller that never asks for one, steps
    /// afresh.
    fn resume(&mut self, observation: &Observation, outcome: PlanOutcome) -> Step {
        let _ = outcome;
        self.step(observation)
    }
    /// One whole control step, running every plan it asks for inline ([`PathRequest::run`]).
    fn step_inline(&mut self, observation: &Observation) -> StepOutput {
        let mut step = self.step(observation);
        loop {
            match step {
                Step::Command(output) => return output,
                Step::Plan(request) => step = self.resume(observation, PlanOutcome::Planned(request.run())),
            }
        }
    }
}

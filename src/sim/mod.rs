//! A deterministic closed-loop simulator for the local planner: the experiments of the
//! paper's section 5.2 and 5.3 (Figures 8, 10, 11 and 12). `fusion-nav sim` drives it.
//!
//! [`run`] advances a [`World`] at its control period `dt`: each step the sensor builds an
//! [`Observation`] (lidar points on the static obstacles the planner's map lacks, and the
//! moving obstacles in range), the controller answers with a command, the simulator clips
//! the command to the robot's speed and acceleration limits (so a controller cannot cheat),
//! integrates it with exact unicycle kinematics, and moves the obstacles, which never
//! yield. [`Metrics`] summarise the run; [`Trace`] keeps the time series for pictures.
//!
//! Everything here is pure: no I/O, no clock, and the only randomness is the seeded
//! generator that builds the `random` worlds ([`scenario()`]).

pub mod fleet;
pub mod fleet_scenarios;
pub mod map_world;
pub mod scenario;
pub mod sensor;
pub mod world;

pub use fleet::{DEADLOCK_AFTER_S, FleetOutcome, FleetRobot, FleetWorld, RobotRun, Sharing, run_fleet};
pub use fleet_scenarios::{FLEET_SCENARIOS, MAX_FLEET_ROBOTS, fleet_scenario};
pub use map_world::{MapWorld, MapWorldError, map_world};
pub use scenario::{SCENARIOS, ScenarioError, random_worlds, scenario};
pub use world::{DynamicObstacle, Motion, PathEnd, SensorConfig, Shape, World};

use crate::geom::{Point2, Pose, Real, normalize_angle};
use crate::local::{
    Controller, DwaSummary, Mode, Navigator, NavigatorConfig, Observation, RobotLimits, VelocityCommand,
};
use crate::plan::PlanError;

/// Which controller drives the robot in [`run_navigator`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "service", derive(clap::ValueEnum))]
pub enum ControllerKind {
    /// The fusion controller with the safety-distance behaviours ([`NavigatorConfig::default`]).
    #[cfg_attr(
        feature = "service",
        value(help = "The fusion controller with the safety-distance behaviours")
    )]
    #[default]
    Optimized,
    /// The same controller with the behaviours off: plain DWA on the same global path
    /// ([`NavigatorConfig::classic`]).
    #[cfg_attr(feature = "service", value(help = "Plain DWA on the same global path, behaviours off"))]
    Classic,
}

impl ControllerKind {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Optimized => "optimized",
            Self::Classic => "classic",
        }
    }
}

/// The navigator configuration the simulator uses for a world: the default preset (or its
/// classic variant) with the world's robot limits.
pub fn navigator_config(world: &World, kind: ControllerKind) -> NavigatorConfig {
    let config = NavigatorConfig::default();
    let mut config = match kind {
        ControllerKind::Optimized => config,
        ControllerKind::Classic => config.classic(),
    };
    config.robot = world.robot;
    config
}

/// Builds a [`Navigator`] for the world (it plans its global path on `world.map`) and
/// runs it; the error is the global planner's when there is no path.
pub fn run_navigator(world: &World, config: NavigatorConfig) -> Result<Outcome, PlanError> {
    let mut navigator = Navigator::new(world.map.clone(), world.start, world.goal, config)?;
    Ok(run(world, &mut navigator))
}

/// Steps spent in each mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ModeCounts {
    /// Steps in `track`.
    pub track: usize,
    /// Steps in `wait`.
    pub wait: usize,
    /// Steps in `follow`.
    pub follow: usize,
    /// Steps in `evade`.
    pub evade: usize,
    /// Steps in `avoid`.
    pub avoid: usize,
    /// Steps in `recover`.
    pub recover: usize,
    /// Steps in `arrived` (at most one: the run ends there).
    pub arrived: usize,
    /// Steps in `failed` (at most one: the run ends there).
    pub failed: usize,
}

impl ModeCounts {
    fn add(&mut self, mode: Mode) {
        match mode {
            Mode::Track => self.track += 1,
            Mode::Wait => self.wait += 1,
            Mode::Follow => self.follow += 1,
            Mode::Evade => self.evade += 1,
            Mode::Avoid => self.avoid += 1,
            Mode::Recover => self.recover += 1,
            Mode::Arrived => self.arrived += 1,
            Mode::Failed => self.failed += 1,
        }
    }
}

/// Why a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndReason {
    /// The controller said `arrived` (within the goal tolerance or not: see
    /// [`Metrics::reached`]).
    Arrived,
    /// The controller said `failed`.
    Failed,
    /// `max_time_s` ran out.
    Timeout,
}

impl EndReason {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Arrived => "arrived",
            Self::Failed => "failed",
            Self::Timeout => "timeout",
        }
    }
}

/// What a run measured. Distances are between surfaces (robot disc to obstacle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// The controller said `arrived` with the robot within the world's goal tolerance.
    pub reached: bool,
    /// Why the run ended.
    pub end: EndReason,
    /// Contact episodes: each time the robot starts touching an obstacle (surface
    /// distance < 0), counted per obstacle (the map's walls count as one obstacle, each
    /// unknown static shape and each moving obstacle as one).
    pub collisions: usize,
    /// The contact episodes with static obstacles (map walls and unknown shapes).
    pub collisions_static: usize,
    /// The contact episodes with moving obstacles.
    pub collisions_dynamic: usize,
    /// Simulated time until the run ended, seconds.
    pub time_s: Real,
    /// Distance the robot drove (arc length, forwards and backwards), metres.
    pub path_length_m: Real,
    /// Smallest surface distance to a static obstacle (map walls or unknown shapes), metres.
    pub min_clearance_static_m: Real,
    /// Smallest surface distance to a moving obstacle, metres; `None` without any.
    pub min_distance_dynamic_m: Option<Real>,
    /// Sum of the absolute heading changes, degrees.
    pub heading_change_deg: Real,
    /// Steps spent in each mode.
    pub modes: ModeCounts,
    /// Control steps run.
    pub steps: usize,
}

/// One recorded control step: the state at `t_s` and the command applied from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time, seconds.
    pub t_s: Real,
    /// Robot pose at `t_s`.
    pub pose: Pose,
    /// The command applied over the next period, after clipping.
    pub command: VelocityCommand,
    /// The controller's mode at this step.
    pub mode: Mode,
    /// Centres of the moving obstacles at `t_s`, in the world's order.
    pub obstacles: Vec<Point2>,
    /// The local goal the controller reported.
    pub local_goal: Point2,
    /// The DWA's evaluation of the step, when it ran ([`crate::local::StepOutput::dwa`]).
    pub dwa: Option<DwaSummary>,
}

/// The time series of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// One sample per control step, and a last one (with a zero command) at the end.
    pub samples: Vec<Sample>,
    /// The global paths the controller drove along: the first at t = 0, then one per
    /// replan, with the time it appeared.
    pub global_paths: Vec<(Real, Vec<Point2>)>,
    /// Every point the sensor reported (deduplicated to 5 cm), for pictures.
    pub sensed_points: Vec<Point2>,
}

/// A finished run.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The measurements.
    pub metrics: Metrics,
    /// The time series.
    pub trace: Trace,
}

/// Clips a command to the robot's limits given the velocity it has now: speed and yaw
/// rate bounds, and what the accelerations (speeding up) and braking (slowing down) reach
/// in `dt_s`.
pub fn clip_command(
    command: VelocityCommand,
    current: VelocityCommand,
    limits: &RobotLimits,
    dt_s: Real,
) -> VelocityCommand {
    let finite = |x: Real| if x.is_finite() { x } else { 0.0 };
    let (v_cmd, w_cmd) = (finite(command.v_mps), finite(command.w_radps));
    let v0 = current.v_mps;
    // Moving away from zero is accelerating, moving towards it is braking.
    let up = (limits.max_accel_mps2 * dt_s).max(0.0);
    let down = (limits.max_brake_mps2 * dt_s).max(0.0);
    let (lo, hi) = if v0 > 0.0 {
        (v0 - down, v0 + up)
    } else if v0 < 0.0 {
        (v0 - up, v0 + down)
    } else {
        (-up, up)
    };
    let v = v_cmd.clamp(lo, hi).clamp(limits.min_speed_mps.min(0.0), limits.max_speed_mps.max(0.0));
    let dw = (limits.max_yaw_accel_radps2 * dt_s).max(0.0);
    let w0 = current.w_radps;
    let w_max = limits.max_yaw_rate_radps.abs();
    let w = w_cmd.clamp(w0 - dw, w0 + dw).clamp(-w_max, w_max);
    VelocityCommand { v_mps: v, w_radps: w }
}

/// Integrates a unicycle exactly (along the circular arc) for `dt_s`.
pub fn integrate(pose: Pose, command: VelocityCommand, dt_s: Real) -> Pose {
    let VelocityCommand { v_mps: v, w_radps: w } = command;
    let theta = pose.theta + w * dt_s;
    let (x, y) = if w.abs() < 1e-9 {
        let mid = pose.theta + 0.5 * w * dt_s;
        (pose.x + v * dt_s * mid.cos(), pose.y + v * dt_s * mid.sin())
    } else {
        let r = v / w;
        (pose.x + r * (theta.sin() - pose.theta.sin()), pose.y - r * (theta.cos() - pose.theta.cos()))
    };
    Pose::new(x, y, normalize_angle(theta))
}

/// Surface distances at time `t_s`: to the map walls, to each unknown shape, and to each
/// moving obstacle (in the world's order), for a robot at `p`.
fn distances(world: &World, p: Point2, t_s: Real) -> (Real, Vec<Real>, Vec<Real>) {
    let r = world.robot.radius_m;
    let map = world.map_distance(p) - r;
    let shapes = world.unknown_static.iter().map(|s| s.signed_distance(p) - r).collect();
    let dynamic = world.dynamic.iter().map(|o| (o.position(t_s) - p).norm() - o.radius_m - r).collect();
    (map, shapes, dynamic)
}

/// Runs `controller` in `world` until it arrives, fails, or the world's time runs out.
///
/// The controller must have been built for this world (same map, start and goal). Each
/// step at `t = k dt`: the sensor observes ([`sensor::scan`], [`sensor::tracks`]), the
/// controller steps (running the plans it asks for inline, [`Controller::step_inline`]), a
/// final `arrived` or `failed` ends the run, otherwise the command is clipped
/// ([`clip_command`]), the robot integrated ([`integrate`]) and the clock advanced; then
/// contacts and clearances are measured at the new time.
pub fn run(world: &World, controller: &mut dyn Controller) -> Outcome {
    let dt = world.dt_s;
    let max_steps = (world.max_time_s / dt).ceil().max(0.0) as usize;
    let mut pose = world.start;
    let mut velocity = VelocityCommand::default();
    let mut t = 0.0;
    let mut trace =
        Trace { global_paths: vec![(0.0, controller.global_path().to_vec())], ..Trace::default() };
    let mut sensed = std::collections::HashSet::new();
    let mut modes = ModeCounts::default();
    let mut path_length_m = 0.0;
    let mut heading_change_rad = 0.0;
    let mut contacts = Contacts::new(world, pose.position());
    let mut end = EndReason::Timeout;
    let mut steps = 0;
    for k in 0..max_steps {
        t = k as Real * dt;
        let obstacles: Vec<Point2> = world.dynamic.iter().map(|o| o.position(t)).collect();
        let observation = observe(world, pose, velocity, t, &mut sensed, &mut trace.sensed_points);
        let output = controller.step_inline(&observation);
        steps += 1;
        modes.add(output.mode());
        if let Some(path) = &output.replanned {
            trace.global_paths.push((t, path.clone()));
        }
        let last = matches!(output.mode(), Mode::Arrived | Mode::Failed);
        let command = if last {
            VelocityCommand::default()
        } else {
            clip_command(output.command, velocity, &world.robot, dt)
        };
        let (mode, local_goal, dwa) = (output.mode(), output.local_goal, output.dwa);
        trace.samples.push(Sample { t_s: t, pose, command, mode, obstacles, local_goal, dwa });
        if last {
            end = if output.mode() == Mode::Arrived { EndReason::Arrived } else { EndReason::Failed };
            break;
        }
        let next = integrate(pose, command, dt);
        path_length_m += command.v_mps.abs() * dt;
        heading_change_rad += normalize_angle(next.theta - pose.theta).abs();
        pose = next;
        velocity = command;
        t = (k + 1) as Real * dt;
        contacts.measure(world, pose.position(), t);
        if k + 1 == max_steps {
            let obstacles = world.dynamic.iter().map(|o| o.position(t)).collect();
            let command = VelocityCommand::default();
            trace.samples.push(Sample { t_s: t, pose, command, mode, obstacles, local_goal, dwa: None });
        }
    }
    let reached =
        end == EndReason::Arrived && (pose.position() - world.goal.position).norm() <= world.goal_tolerance_m;
    Outcome {
        metrics: Metrics {
            reached,
            end,
            collisions: contacts.collisions_static + contacts.collisions_dynamic,
            collisions_static: contacts.collisions_static,
            collisions_dynamic: contacts.collisions_dynamic,
            time_s: t,
            path_length_m,
            min_clearance_static_m: contacts.min_static,
            min_distance_dynamic_m: contacts.min_dynamic,
            heading_change_deg: heading_change_rad.to_degrees(),
            modes,
            steps,
        },
        trace,
    }
}

/// What the robot senses at `t` from `pose`: the scan (each new point, to 5 cm, also kept
/// in `sensed_points`) and the tracks in range.
fn observe(
    world: &World,
    pose: Pose,
    velocity: VelocityCommand,
    t: Real,
    sensed: &mut std::collections::HashSet<(i64, i64)>,
    sensed_points: &mut Vec<Point2>,
) -> Observation {
    let points = sensor::scan(world, &pose);
    for p in &points {
        if sensed.insert(((p.x / 0.05).round() as i64, (p.y / 0.05).round() as i64)) {
            sensed_points.push(*p);
        }
    }
    Observation {
        dt_s: world.dt_s,
        pose,
        velocity,
        points,
        tracks: sensor::tracks(world, &pose, t),
        peers: Vec::new(),
        obstacles: Vec::new(),
    }
}

/// A run's contact episodes and smallest surface gaps, per obstacle: the map, then the
/// unknown shapes, then the moving obstacles.
struct Contacts {
    min_static: Real,
    min_dynamic: Option<Real>,
    touching: Vec<bool>,
    n_static: usize,
    collisions_static: usize,
    collisions_dynamic: usize,
}

impl Contacts {
    /// The contacts of a robot at `p` at the start (time 0).
    fn new(world: &World, p: Point2) -> Self {
        let (map0, shapes0, dyn0) = distances(world, p, 0.0);
        let min_static = shapes0.iter().copied().fold(map0, Real::min);
        let min_dynamic =
            dyn0.iter().copied().fold(None, |m: Option<Real>, d| Some(m.map_or(d, |m| m.min(d))));
        let touching: Vec<bool> = std::iter::once(map0).chain(shapes0).chain(dyn0).map(|d| d < 0.0).collect();
        let n_static = 1 + world.unknown_static.len();
        let collisions_static = touching[..n_static].iter().filter(|&&c| c).count();
        let collisions_dynamic = touching[n_static..].iter().filter(|&&c| c).count();
        Self { min_static, min_dynamic, touching, n_static, collisions_static, collisions_dynamic }
    }

    /// Measures a robot at `p` at time `t_s`: a contact that starts is an episode.
    fn measure(&mut self, world: &World, p: Point2, t_s: Real) {
        let (map_d, shapes_d, dyn_d) = distances(world, p, t_s);
        for d in std::iter::once(map_d).chain(shapes_d.iter().copied()) {
            self.min_static = self.min_static.min(d);
        }
        for &d in &dyn_d {
            self.min_dynamic = Some(self.min_dynamic.map_or(d, |m| m.min(d)));
        }
        let now = std::iter::once(map_d).chain(shapes_d).chain(dyn_d);
        for (i, (state, d)) in self.touching.iter_mut().zip(now).enumerate() {
            let now = d < 0.0;
            if now && !*state {
                if i < self.n_static {
                    self.collisions_static += 1;
                } else {
                    self.collisions_dynamic += 1;
                }
            }
            *state = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn clip_respects_speed_and_acceleration() {
        let limits = RobotLimits::default();
        let dt = 0.1;
        let c = clip_command(
            VelocityCommand { v_mps: 10.0, w_radps: -10.0 },
            VelocityCommand::default(),
            &limits,
            dt,
        );
        assert_abs_diff_eq!(c.v_mps, limits.max_accel_mps2 * dt, epsilon = 1e-12);
        assert_abs_diff_eq!(c.w_radps, -limits.max_yaw_accel_radps2 * dt, epsilon = 1e-12);
        let c = clip_command(
            VelocityCommand { v_mps: -1.0, w_radps: 0.0 },
            VelocityCommand { v_mps: 0.5, w_radps: 0.0 },
            &limits,
            dt,
        );
        assert_abs_diff_eq!(c.v_mps, 0.5 - limits.max_brake_mps2 * dt, epsilon = 1e-12);
        let c = clip_command(
            VelocityCommand { v_mps: 2.0, w_radps: Real::NAN },
            VelocityCommand { v_mps: 0.48, w_radps: 0.0 },
            &limits,
            dt,
        );
        assert_abs_diff_eq!(c.v_mps, limits.max_speed_mps, epsilon = 1e-12);
        assert_abs_diff_eq!(c.w_radps, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn integration_follows_the_arc() {
        // A quarter circle of radius 2 from the origin heading +x ends at (2, 2) heading +y.
        let (v, w) = (1.0, 0.5);
        let steps = 100;
        let dt = std::f64::consts::FRAC_PI_2 / w / steps as Real;
        let mut pose = Pose::default();
        for _ in 0..steps {
            pose = integrate(pose, VelocityCommand { v_mps: v, w_radps: w }, dt);
        }
        assert_abs_diff_eq!(pose.x, 2.0, epsilon = 1e-9);
        assert_abs_diff_eq!(pose.y, 2.0, epsilon = 1e-9);
        assert_abs_diff_eq!(pose.theta, std::f64::consts::FRAC_PI_2, epsilon = 1e-9);
    }
}

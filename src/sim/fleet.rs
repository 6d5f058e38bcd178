//! Fleet runs: several navigators on one floor, stepped together, each seeing the others
//! through the same [`Fleet`] the service's sessions share ([`run_fleet`]).
//!
//! Each step, every robot still driving observes (the world's sensor and walkers, and its
//! peers as the fleet announced them at the end of the last step), steps its navigator, and
//! has its command clipped; then all robots move at once and announce their new pose and
//! command, and share what they sensed off the map (the fleet's remembered obstacles, which
//! each robot is given near itself before its next step). Robots that arrived or failed
//! stand where they are and stay in the fleet.

use std::sync::Arc;

use super::world::World;
use super::{EndReason, ModeCounts, clip_command, integrate, sensor};
use crate::fleet::{Announcement, Fleet, obstacle_window};
use crate::geom::{Pose, Real};
use crate::local::{
    Controller, Goal, Mode, Navigator, NavigatorConfig, Observation, TrackObservation, VelocityCommand,
};
use crate::map::SensedCells;
use crate::plan::PlanError;

/// A robot of a fleet run has made no progress towards its goal for this long: deadlocked.
pub const DEADLOCK_AFTER_S: Real = 30.0;

/// Progress shorter than this does not count against a deadlock, metres.
const PROGRESS_M: Real = 0.1;

/// One robot of a fleet world.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetRobot {
    /// Its id (unique in the world).
    pub id: String,
    /// Where it starts.
    pub start: Pose,
    /// Where it must go.
    pub goal: Goal,
    /// Its right-of-way priority.
    pub priority: i32,
}

/// How the robots of a fleet run see each other.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "service", derive(clap::ValueEnum))]
pub enum Sharing {
    /// Through the fleet: each sees the others' announced poses and arcs, with the right of
    /// way between them ([`Fleet::peers_of`]), and the obstacles off the map they sensed
    /// ([`Fleet::obstacles_near`]).
    #[cfg_attr(
        feature = "service",
        value(help = "Through the fleet: announced poses and arcs, right of way")
    )]
    #[default]
    Fleet,
    /// Only as sensed tracks without velocity (what a client could send of the others
    /// before the fleet; the ablation): the navigators guess at constant velocity, know no
    /// right of way, and each remembers only the obstacles it sensed itself.
    #[cfg_attr(feature = "service", value(help = "Only as sensed tracks without velocity (the ablation)"))]
    Tracks,
}

/// A floor with several robots: the world gives the map, the walkers, the unknown static
/// obstacles, the robots' limits, the sensor, the clock and the time limit (its own start
/// and goal are unused).
#[derive(Clone, Debug)]
pub struct FleetWorld {
    /// The shared floor.
    pub world: World,
    /// The robots.
    pub robots: Vec<FleetRobot>,
}

/// What became of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotRun {
    /// Its id.
    pub id: String,
    /// Whether it arrived within the goal tolerance.
    pub reached: bool,
    /// Why its run ended.
    pub end: EndReason,
    /// When it ended (arrived or failed) or the run's end, seconds.
    pub time_s: Real,
    /// Distance driven, metres.
    pub path_length_m: Real,
    /// Whether it went [`DEADLOCK_AFTER_S`] without progress towards its goal.
    pub deadlocked: bool,
    /// Steps in each mode.
    pub modes: ModeCounts,
    /// Its pose at every step, for pictures.
    pub poses: Vec<Pose>,
}

/// What a fleet run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetOutcome {
    /// Each robot, in the world's order.
    pub robots: Vec<RobotRun>,
    /// Robot-to-robot contact episodes (a pair starts touching).
    pub robot_contacts: usize,
    /// Robot-to-walker contact episodes.
    pub walker_contacts: usize,
    /// Robot-to-wall contact episodes (the map and the unknown obstacles).
    pub static_contacts: usize,
    /// Smallest surface gap between two robots over the run, metres.
    pub min_robot_gap_m: Real,
    /// Robots that deadlocked.
    pub deadlocks: usize,
    /// Robots that arrived.
    pub arrivals: usize,
    /// How long the run took, seconds.
    pub time_s: Real,
}

/// A robot while the run goes on.
struct Driving {
    navigator: Navigator,
    pose: Pose,
    velocity: VelocityCommand,
    mode: Mode,
    waiting_for: Option<String>,
    done: Option<EndReason>,
    /// What its last step's sensing did to its remembered obstacles, for the fleet.
    sensed: SensedCells,
    best_to_goal_m: Real,
    best_at_s: Real,
    run: RobotRun,
}

/// Runs the fleet world with every robot on `config` (its priority and id from the world).
/// The error names the robot whose first plan failed.
pub fn run_fleet(
    world: &FleetWorld,
    config: NavigatorConfig,
    sharing: Sharing,
) -> Result<FleetOutcome, (String, PlanError)> {
    let base = &world.world;
    let mut robots = Vec::with_capacity(world.robots.len());
    for r in &world.robots {
        let navigator =
            Navigator::new(Arc::clone(&base.map), r.start, r.goal, config).map_err(|e| (r.id.clone(), e))?;
        robots.push(Driving {
            navigator,
            pose: r.start,
            velocity: VelocityCommand::default(),
            mode: Mode::Track,
            waiting_for: None,
            done: None,
            sensed: SensedCells::default(),
            best_to_goal_m: (r.goal.position - r.start.position()).norm(),
            best_at_s: 0.0,
            run: RobotRun {
                id: r.id.clone(),
                reached: false,
                end: EndReason::Timeout,
                time_s: 0.0,
                path_length_m: 0.0,
                deadlocked: false,
                modes: ModeCounts::default(),
                poses: vec![r.start],
            },
        });
    }
    let mut fleet = Fleet::with_obstacle_ttl(config.replan.obstacle_ttl_s);
    announce(&mut fleet, world, &mut robots, 0.0);
    let mut contacts = FleetContacts::new(world.robots.len(), base.dynamic.len());
    let dt = base.dt_s;
    let max_steps = (base.max_time_s / dt).ceil().max(0.0) as usize;
    let mut t = 0.0;
    for k in 0..max_steps {
        t = k as Real * dt;
        for (i, robot) in robots.iter_mut().enumerate() {
            if robot.done.is_none() {
                step_robot(robot, &world.robots[i], base, &fleet, sharing, t);
            }
        }
        t = (k + 1) as Real * dt;
        for robot in robots.iter_mut() {
            if robot.done.is_none() {
                let next = integrate(robot.pose, robot.velocity, dt);
                robot.run.path_length_m += robot.velocity.v_mps.abs() * dt;
                robot.pose = next;
                robot.run.poses.push(next);
                note_progress(robot, &world.robots, t);
            }
        }
        announce(&mut fleet, world, &mut robots, t);
        contacts.measure(base, &robots, t);
        if robots.iter().all(|r| r.done.is_some()) {
            break;
        }
    }
    let runs: Vec<RobotRun> = robots
        .into_iter()
        .map(|r| RobotRun { time_s: if r.done.is_some() { r.run.time_s } else { t }, ..r.run })
        .collect();
    Ok(FleetOutcome {
        deadlocks: runs.iter().filter(|r| r.deadlocked).count(),
        arrivals: runs.iter().filter(|r| r.reached).count(),
        robots: runs,
        robot_contacts: contacts.robot_contacts,
        walker_contacts: contacts.walker_contacts,
        static_contacts: contacts.static_contacts,
        min_robot_gap_m: contacts.min_robot_gap_m,
        time_s: t,
    })
}

/// One robot's control step at `t`: observe, step, clip.
fn step_robot(
    robot: &mut Driving,
    spec: &FleetRobot,
    base: &World,
    fleet: &Fleet,
    sharing: Sharing,
    t: Real,
) {
    let pose = robot.pose;
    let mut peers = fleet.peers_of(&spec.id, spec.priority, pose.position(), base.sensor.range_m);
    let mut tracks = sensor::tracks(base, &pose, t);
    let mut obstacles = Vec::new();
    if sharing == Sharing::Fleet {
        let (near, range) = obstacle_window(base.map.grid(), pose.position());
        obstacles = fleet.obstacles_near(near, range, t);
    }
    if sharing == Sharing::Tracks {
        tracks.extend(peers.drain(..).map(|p| TrackObservation {
            id: p.id,
            position: p.pose.position(),
            radius_m: p.radius_m,
            velocity: None,
        }));
    }
    let observation = Observation {
        dt_s: base.dt_s,
        pose,
        velocity: robot.velocity,
        points: sensor::scan(base, &pose),
        tracks,
        peers,
        obstacles,
    };
    let output = robot.navigator.step_inline(&observation);
    if sharing == Sharing::Fleet {
        robot.sensed = output.sensed.clone();
    }
    let mode = output.mode();
    robot.run.modes.add(mode);
    robot.mode = mode;
    robot.waiting_for = match &output.behaviour {
        crate::local::Behaviour::Waiting { track, .. } => track.clone(),
        _ => None,
    };
    if matches!(mode, Mode::Arrived | Mode::Failed) {
        let reached =
            mode == Mode::Arrived && (pose.position() - spec.goal.position).norm() <= base.goal_tolerance_m;
        robot.done = Some(if mode == Mode::Arrived { EndReason::Arrived } else { EndReason::Failed });
        robot.run.end = robot.done.unwrap_or(EndReason::Timeout);
        robot.run.reached = reached;
        robot.run.time_s = t;
        robot.velocity = VelocityCommand::default();
    } else {
        robot.velocity = clip_command(output.command, robot.velocity, &base.robot, base.dt_s);
    }
}

/// Deadlock watch: progress is getting [`PROGRESS_M`] nearer the goal than ever before.
fn note_progress(robot: &mut Driving, specs: &[FleetRobot], t: Real) {
    let Some(spec) = specs.iter().find(|s| s.id == robot.run.id) else { return };
    let to_goal = (spec.goal.position - robot.pose.position()).norm();
    if to_goal < robot.best_to_goal_m - PROGRESS_M {
        robot.best_to_goal_m = to_goal;
        robot.best_at_s = t;
    } else if t - robot.best_at_s > DEADLOCK_AFTER_S {
        robot.run.deadlocked = true;
    }
}

/// Every robot announces its pose and command (a robot that is done stands), and shares
/// what its last step sensed, at `t_s`.
fn announce(fleet: &mut Fleet, world: &FleetWorld, robots: &mut [Driving], t_s: Real) {
    for (spec, robot) in world.robots.iter().zip(robots) {
        fleet.sense(&std::mem::take(&mut robot.sensed), t_s);
        fleet.announce(Announcement {
            id: spec.id.clone(),
            pose: robot.pose,
            command: robot.velocity,
            radius_m: world.world.robot.radius_m,
            priority: spec.priority,
            mode: robot.mode,
            waiting_for: robot.waiting_for.clone(),
            goal: spec.goal.position,
        });
    }
}

/// Contact episodes of a fleet run and the smallest robot-to-robot gap.
struct FleetContacts {
    /// Touching now: robot pairs (i < j, row-major), robot-walker pairs, robot-wall.
    pairs: Vec<bool>,
    walkers: Vec<bool>,
    walls: Vec<bool>,
    robot_contacts: usize,
    walker_contacts: usize,
    static_contacts: usize,
    min_robot_gap_m: Real,
    n: usize,
}

impl FleetContacts {
    fn new(n: usize, walkers: usize) -> Self {
        Self {
            pairs: vec![false; n * n],
            walkers: vec![false; n * walkers],
            walls: vec![false; n],
            robot_contacts: 0,
            walker_contacts: 0,
            static_contacts: 0,
            min_robot_gap_m: Real::INFINITY,
            n,
        }
    }

    /// Measures every robot at time `t_s`: a contact that starts is an episode.
    fn measure(&mut self, world: &World, robots: &[Driving], t_s: Real) {
        let r = world.robot.radius_m;
        let count = |state: &mut bool, touching: bool, episodes: &mut usize| {
            if touching && !*state {
                *episodes += 1;
            }
            *state = touching;
        };
        for (i, a) in robots.iter().enumerate() {
            let p = a.pose.position();
            for (j, b) in robots.iter().enumerate().skip(i + 1) {
                let gap = (b.pose.position() - p).norm() - 2.0 * r;
                self.min_robot_gap_m = self.min_robot_gap_m.min(gap);
                count(&mut self.pairs[i * self.n + j], gap < 0.0, &mut self.robot_contacts);
            }
            for (w, o) in world.dynamic.iter().enumerate() {
                let gap = (o.position(t_s) - p).norm() - o.radius_m - r;
                count(&mut self.walkers[i * world.dynamic.len() + w], gap < 0.0, &mut self.walker_contacts);
            }
            count(&mut self.walls[i], world.static_distance(p, r) < 0.0, &mut self.static_contacts);
        }
    }
}

//! Black-box tests of the closed-loop simulator: the simulator itself with small test-only
//! controllers (kinematics, clipping, collision counting, the sensor, determinism), and the
//! named scenarios.

use std::sync::Arc;

use approx::assert_abs_diff_eq;
use fusion_nav::geom::{Point2, Pose, Real, Vector2};
use fusion_nav::local::{
    Behaviour, Controller, Goal, Navigator, Observation, PlanOutcome, RobotLimits, Step, StepOutput,
    VelocityCommand,
};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::PlanningMap;
use fusion_nav::sim::{self, DynamicObstacle, EndReason, Motion, PathEnd, SensorConfig, Shape, World};

/// Sends the same command every step, forever.
struct Constant {
    command: VelocityCommand,
    seen: Vec<Observation>,
}

impl Constant {
    fn new(v_mps: Real, w_radps: Real) -> Self {
        Self { command: VelocityCommand { v_mps, w_radps }, seen: Vec::new() }
    }
}

impl Controller for Constant {
    fn global_path(&self) -> &[Point2] {
        &[]
    }
    fn step(&mut self, observation: &Observation) -> Step {
        Step::Command(self.output(observation))
    }
}

impl Constant {
    fn output(&mut self, observation: &Observation) -> StepOutput {
        self.seen.push(observation.clone());
        StepOutput {
            command: self.command,
            behaviour: Behaviour::Tracking,
            local_goal: Point2::origin(),
            replanned: None,
            dwa: None,
            sensed: Default::default(),
        }
    }
}

/// Pure pursuit along the straight line from start to goal, blind to obstacles; says
/// `arrived` within 0.2 m of the goal.
struct Pursuit {
    path: Vec<Point2>,
    speed_mps: Real,
}

impl Pursuit {
    fn new(world: &World) -> Self {
        Self { path: vec![world.start.position(), world.goal.position], speed_mps: world.robot.max_speed_mps }
    }
}

impl Controller for Pursuit {
    fn global_path(&self) -> &[Point2] {
        &self.path
    }
    fn step(&mut self, observation: &Observation) -> Step {
        Step::Command(self.output(observation))
    }
}

impl Pursuit {
    fn output(&mut self, observation: &Observation) -> StepOutput {
        let goal = self.path[1];
        let to_goal = goal - observation.pose.position();
        if to_goal.norm() < 0.2 {
            return StepOutput {
                command: VelocityCommand::default(),
                behaviour: Behaviour::Arrived,
                local_goal: goal,
                replanned: None,
                dwa: None,
                sensed: Default::default(),
            };
        }
        let bearing = to_goal.y.atan2(to_goal.x);
        let error = fusion_nav::geom::normalize_angle(bearing - observation.pose.theta);
        let v = if error.abs() < 0.5 { self.speed_mps.min(to_goal.norm()) } else { 0.0 };
        StepOutput {
            command: VelocityCommand { v_mps: v, w_radps: 2.0 * error },
            behaviour: Behaviour::Tracking,
            local_goal: goal,
            replanned: None,
            dwa: None,
            sensed: Default::default(),
        }
    }
}

/// An open 20 x 20 m world (lower-left corner at (-10, -10)), robot at the origin heading +x.
fn open_world() -> World {
    let grid = OccupancyGrid::free(200, 200, 0.1, Point2::new(-10.0, -10.0));
    World {
        name: "test".into(),
        map: Arc::new(PlanningMap::new(grid)),
        unknown_static: Vec::new(),
        dynamic: Vec::new(),
        start: Pose::new(0.0, 0.0, 0.0),
        goal: Goal { position: Point2::new(8.0, 0.0), theta: None },
        robot: RobotLimits::default(),
        sensor: SensorConfig::default(),
        dt_s: 0.1,
        max_time_s: 10.0,
        goal_tolerance_m: 0.5,
    }
}

#[test]
fn straight_drive_follows_the_acceleration_ramp() {
    let world = open_world();
    let limits = world.robot;
    let outcome = sim::run(&world, &mut Constant::new(10.0, 0.0));
    let m = outcome.metrics;
    assert_eq!(m.end, EndReason::Timeout);
    assert!(!m.reached);
    assert_eq!(m.steps, 100);
    assert_abs_diff_eq!(m.time_s, 10.0, epsilon = 1e-9);
    // v ramps by accel * dt per step up to the top speed, then holds.
    let expected: Real = (0..100)
        .map(|k| ((k + 1) as Real * limits.max_accel_mps2 * 0.1).min(limits.max_speed_mps) * 0.1)
        .sum();
    assert_abs_diff_eq!(m.path_length_m, expected, epsilon = 1e-9);
    let last = outcome.trace.samples.last().unwrap();
    assert_abs_diff_eq!(last.pose.x, expected, epsilon = 1e-9);
    assert_abs_diff_eq!(last.pose.y, 0.0, epsilon = 1e-12);
    assert_abs_diff_eq!(m.heading_change_deg, 0.0, epsilon = 1e-9);
    assert_eq!(m.modes.track, 100);
    for pair in outcome.trace.samples.windows(2).take(99) {
        let dv = pair[1].command.v_mps - pair[0].command.v_mps;
        assert!(dv <= limits.max_accel_mps2 * 0.1 + 1e-12);
        assert!(pair[1].command.v_mps <= limits.max_speed_mps + 1e-12);
    }
}

#[test]
fn turning_in_place_is_clipped_to_the_yaw_limits() {
    let mut world = open_world();
    world.max_time_s = 2.0;
    let limits = world.robot;
    let outcome = sim::run(&world, &mut Constant::new(0.0, -10.0));
    // The yaw rate ramps by yaw_accel * dt per step up to the yaw-rate limit.
    let expected_rad: Real = (0..20)
        .map(|k| ((k + 1) as Real * limits.max_yaw_accel_radps2 * 0.1).min(limits.max_yaw_rate_radps) * 0.1)
        .sum();
    assert_abs_diff_eq!(outcome.metrics.heading_change_deg, expected_rad.to_degrees(), epsilon = 1e-6);
    assert_abs_diff_eq!(outcome.metrics.path_length_m, 0.0, epsilon = 1e-12);
    let last = outcome.trace.samples.last().unwrap();
    assert_abs_diff_eq!(last.pose.theta, fusion_nav::geom::normalize_angle(-expected_rad), epsilon = 1e-9);
}

#[test]
fn a_circle_comes_back_to_its_start() {
    // 0.25 m/s at 0.5 rad/s: a circle of radius 0.5 m; after the short ramp the robot drives
    // whole circles, so its positions over one period (4 pi s) repeat.
    let mut world = open_world();
    world.max_time_s = 40.0;
    let outcome = sim::run(&world, &mut Constant::new(0.25, 0.5));
    let samples = &outcome.trace.samples;
    let centre = {
        let s = &samples[10];
        Point2::new(s.pose.x - 0.5 * s.pose.theta.sin(), s.pose.y + 0.5 * s.pose.theta.cos())
    };
    for s in &samples[10..] {
        assert_abs_diff_eq!((s.pose.position() - centre).norm(), 0.5, epsilon = 1e-9);
    }
    assert!(samples.len() > 300);
    assert_abs_diff_eq!(
        outcome.metrics.path_length_m,
        samples.iter().map(|s| s.command.v_mps * 0.1).sum::<Real>(),
        epsilon = 1e-9
    );
}

#[test]
fn an_obstacle_walking_through_a_still_robot_is_one_collision_per_pass() {
    let mut world = open_world();
    world.max_time_s = 30.0;
    world.dynamic = vec![DynamicObstacle {
        id: "walker".into(),
        radius_m: 0.3,
        motion: Motion::Waypoints {
            points: vec![Point2::new(0.0, -4.0), Point2::new(0.0, 4.0)],
            speed_mps: 1.0,
            delay_s: 0.0,
            end: PathEnd::Reverse,
        },
    }];
    // 30 s at 1 m/s over an 8 m segment: passes at t = 4, 12, 20 and 28 s.
    let m = sim::run(&world, &mut Constant::new(0.0, 0.0)).metrics;
    assert_eq!(m.collisions, 4);
    assert_eq!((m.collisions_static, m.collisions_dynamic), (0, 4));
    assert_abs_diff_eq!(m.min_distance_dynamic_m.unwrap(), -0.5, epsilon = 1e-9);
    // The map's edge is 10 m away.
    assert_abs_diff_eq!(m.min_clearance_static_m, 10.0 - 0.2, epsilon = 0.11);
}

#[test]
fn driving_through_an_unknown_box_is_one_collision_and_a_wall_another() {
    let mut world = open_world();
    world.unknown_static = vec![Shape::rect(4.0, 0.0, 1.0, 1.0)];
    world.max_time_s = 60.0;
    let m = sim::run(&world, &mut Constant::new(0.5, 0.0)).metrics;
    // Through the box (x 3.5 to 4.5), then into the map's edge at x = 10.
    assert_eq!(m.collisions, 2);
    assert_eq!((m.collisions_static, m.collisions_dynamic), (2, 0));
    assert!(m.min_clearance_static_m < -0.2);
    assert!(m.min_distance_dynamic_m.is_none());
}

#[test]
fn the_sensor_sees_unknown_obstacles_within_range_and_line_of_sight() {
    let mut world = open_world();
    let pose = Pose::new(0.0, 0.0, 0.3);
    world.unknown_static = vec![Shape::circle(6.0, 0.0, 0.5)]; // surface 5.5 m away
    assert!(sim::sensor::scan(&world, &pose).is_empty());
    world.unknown_static = vec![Shape::circle(4.0, 0.0, 0.5), Shape::rect(0.0, -3.0, 2.0, 0.4)];
    let points = sim::sensor::scan(&world, &pose);
    assert!(points.len() > 10);
    for p in &points {
        assert!(p.coords.norm() <= world.sensor.range_m + 1e-9);
        let d = world.unknown_static.iter().map(|s| s.signed_distance(*p)).fold(Real::INFINITY, Real::min);
        assert_abs_diff_eq!(d, 0.0, epsilon = 1e-9);
        // Only the faces turned towards the robot are seen.
        if (p - Point2::new(4.0, 0.0)).norm() < 0.6 {
            assert!((p - Point2::new(4.0, 0.0)).dot(&(Point2::origin() - p)) >= -1e-9);
        } else {
            assert_abs_diff_eq!(p.y, -2.8, epsilon = 1e-9);
        }
    }
    // A wall of the map hides a circle behind it.
    let mut grid = OccupancyGrid::free(200, 200, 0.1, Point2::new(-10.0, -10.0));
    for y in 90..110 {
        grid.set(fusion_nav::map::Cell::new(120, y), fusion_nav::map::CellState::Occupied);
    }
    world.map = Arc::new(PlanningMap::new(grid));
    world.unknown_static = vec![Shape::circle(4.0, 0.0, 0.5)];
    assert!(sim::sensor::scan(&world, &pose).is_empty());
    world.sensor.report_map_hits = true;
    let walls = sim::sensor::scan(&world, &pose);
    assert!(!walls.is_empty());
    assert!(walls.iter().all(|p| (p.x - 2.0).abs() < 1e-9));
}

#[test]
fn tracks_are_reported_within_range_with_velocity_only_when_known() {
    let mut world = open_world();
    let walker = |id: &str, x: Real| DynamicObstacle {
        id: id.into(),
        radius_m: 0.5,
        motion: Motion::Constant { start: Point2::new(x, 0.0), velocity: Vector2::new(0.0, 0.3) },
    };
    world.dynamic = vec![walker("near", 4.0), walker("far", 6.0)];
    let pose = Pose::default();
    let tracks = sim::sensor::tracks(&world, &pose, 0.0);
    assert_eq!(tracks.len(), 1);
    assert_eq!(tracks[0].id, "near");
    assert!(tracks[0].velocity.is_none());
    world.sensor.velocity_known = true;
    let tracks = sim::sensor::tracks(&world, &pose, 2.0);
    assert_abs_diff_eq!(tracks[0].position.y, 0.6, epsilon = 1e-12);
    assert_abs_diff_eq!(tracks[0].velocity.unwrap().y, 0.3, epsilon = 1e-12);
    // The controller is handed exactly these observations.
    let mut controller = Constant::new(0.0, 0.0);
    world.max_time_s = 0.3;
    sim::run(&world, &mut controller);
    assert_eq!(controller.seen.len(), 3);
    assert_abs_diff_eq!(controller.seen[2].tracks[0].position.y, 0.06, epsilon = 1e-12);
    assert_abs_diff_eq!(controller.seen[2].dt_s, 0.1, epsilon = 1e-12);
}

#[test]
fn pursuit_reaches_an_open_goal() {
    let mut world = open_world();
    world.max_time_s = 30.0;
    let m = sim::run(&world, &mut Pursuit::new(&world)).metrics;
    assert!(m.reached);
    assert_eq!(m.end, EndReason::Arrived);
    assert_eq!(m.collisions, 0);
    assert_eq!(m.modes.arrived, 1);
    assert!(m.path_length_m > 7.7 && m.path_length_m < 8.0);
}

#[test]
fn the_same_seed_gives_the_same_run() {
    for seed in [1, 7] {
        let (a, b) = (sim::scenario("random", seed).unwrap(), sim::scenario("random", seed).unwrap());
        assert_eq!(a.start, b.start);
        assert_eq!(a.unknown_static, b.unknown_static);
        assert_eq!(a.dynamic, b.dynamic);
        let ra = sim::run(&a, &mut Pursuit::new(&a));
        let rb = sim::run(&b, &mut Pursuit::new(&b));
        assert_eq!(ra, rb);
    }
    let (a, b) = (sim::scenario("random", 1).unwrap(), sim::scenario("random", 2).unwrap());
    assert_ne!(a.start, b.start);
}

#[test]
fn every_scenario_is_well_formed() {
    use fusion_nav::plan::{PlanRequest, PlannerKind, plan};
    let mut worlds: Vec<World> = ["paper-fig8", "head-on", "opposite", "same", "crossing"]
        .iter()
        .map(|n| sim::scenario(n, 0).unwrap())
        .collect();
    worlds.extend(sim::random_worlds(100, 10));
    for world in &worlds {
        let r = world.robot.radius_m;
        let (start, goal) = (world.start.position(), world.goal.position);
        // Start and goal are clear of everything at t = 0, and the planner's map connects them.
        assert!(world.static_distance(start, r) > 0.3, "{}: start too close", world.name);
        assert!(world.static_distance(goal, r) > 0.3, "{}: goal too close", world.name);
        for o in &world.dynamic {
            assert!(
                (o.position(0.0) - start).norm() - o.radius_m - r > 1.0,
                "{}: {} on the start",
                world.name,
                o.id
            );
        }
        let mut request = PlanRequest::new(start, goal);
        request.planner = PlannerKind::Classic;
        request.robot_radius_m = r;
        assert!(plan(&world.map, &request).is_ok(), "{}: no global path", world.name);
    }
}

// The named scenarios with the optimized controller.

/// The gap the control period makes unavoidable: between two observations the robot and an
/// obstacle close in by at most their top speeds times `dt`.
fn control_period_margin_m(world: &World) -> Real {
    let fastest = world
        .dynamic
        .iter()
        .map(|o| match &o.motion {
            Motion::Constant { velocity, .. } => velocity.norm(),
            Motion::Waypoints { speed_mps, .. } => *speed_mps,
        })
        .fold(0.0, Real::max);
    (world.robot.max_speed_mps + fastest) * world.dt_s
}

/// Runs a named scenario with the optimized controller and checks the outcomes issue 3 asks
/// for: reached, no collision, the safety distance kept to moving obstacles (less the
/// control-period margin).
fn check_scenario(name: &str) -> sim::Metrics {
    let world = sim::scenario(name, 0).unwrap();
    let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
    let m = sim::run_navigator(&world, config).unwrap().metrics;
    let d = config.behaviours.safety_distance_m;
    let margin = control_period_margin_m(&world);
    assert!(m.reached, "{name}: not reached: {m:?}");
    assert_eq!(m.collisions, 0, "{name}: collisions: {m:?}");
    let gap = m.min_distance_dynamic_m.unwrap();
    assert!(
        gap >= d - margin,
        "{name}: closest gap {gap:.3} m < safety distance {d} m - margin {margin:.3} m"
    );
    m
}

#[test]
fn paper_fig8_is_reached_safely() {
    check_scenario("paper-fig8");
}

#[test]
fn head_on_is_reached_safely() {
    check_scenario("head-on");
}

#[test]
fn opposite_is_reached_safely_and_waits() {
    let m = check_scenario("opposite");
    assert!(m.modes.wait > 0, "{m:?}");
}

#[test]
fn same_is_reached_safely_and_follows() {
    let m = check_scenario("same");
    assert!(m.modes.follow > 0, "{m:?}");
}

#[test]
fn crossing_is_reached_safely() {
    check_scenario("crossing");
}

/// The classic controller is the same DWA with the same constant-velocity prediction of the
/// tracks, without the behaviours: it steers clear of the head-on pedestrian, but only by
/// the static margin (the safety distance is the behaviours' doing), and it turns more
/// than the optimized controller's step aside and back (the paper's Figure 11).
#[test]
fn classic_predicts_the_head_on_walker_but_passes_it_within_d() {
    let world = sim::scenario("head-on", 0).unwrap();
    let run = |kind| {
        let config = sim::navigator_config(&world, kind);
        (sim::run_navigator(&world, config).unwrap().metrics, config.behaviours.safety_distance_m)
    };
    let (classic, d) = run(sim::ControllerKind::Classic);
    let (optimized, _) = run(sim::ControllerKind::Optimized);
    assert!(classic.reached && classic.collisions == 0, "{classic:?}");
    let gap = classic.min_distance_dynamic_m.unwrap();
    assert!(gap < 0.5 * d, "classic kept {gap:.3} m from the walker: {classic:?}");
    assert!(
        optimized.heading_change_deg < classic.heading_change_deg,
        "optimized {:.1} deg, classic {:.1} deg",
        optimized.heading_change_deg,
        classic.heading_change_deg
    );
}

/// The ablation of the behaviours alone: classic with `classic_keeps_d` keeps the same d
/// from the predicted tracks in its DWA but has no wait, follow or evade. Keeping d by
/// swerving alone turns the robot far more where the paper says waiting and following
/// save steering (opposite 701 vs 124 deg, same 95 vs 0 at d = 0.3), and on head-on as well.
#[test]
fn at_the_same_safety_distance_the_behaviours_turn_less_than_the_plain_dwa() {
    for name in ["opposite", "same", "head-on"] {
        let world = sim::scenario(name, 0).unwrap();
        let optimized = sim::navigator_config(&world, sim::ControllerKind::Optimized);
        let mut classic = sim::navigator_config(&world, sim::ControllerKind::Classic);
        classic.behaviours.classic_keeps_d = true;
        let heading = |config| sim::run_navigator(&world, config).unwrap().metrics.heading_change_deg;
        let (with, without) = (heading(optimized), heading(classic));
        assert!(with + 50.0 < without, "{name}: optimized {with:.1} deg, classic at d {without:.1} deg");
    }
}

#[test]
fn a_small_random_batch_succeeds() {
    let worlds = sim::random_worlds(0, 10);
    let mut failures = Vec::new();
    for (i, world) in worlds.iter().enumerate() {
        let config = sim::navigator_config(world, sim::ControllerKind::Optimized);
        let m = sim::run_navigator(world, config).unwrap().metrics;
        if !m.reached || m.collisions > 0 {
            failures.push((i, m.reached, m.collisions));
        }
    }
    assert!(failures.is_empty(), "worlds (index, reached, collisions) that failed: {failures:?}");
}

/// Classic is the optimized controller with the behaviours off and nothing else: without
/// moving obstacles the behaviours never engage, so the two drive the very same steps
/// (random worlds with their walkers dropped, as `sim --static-only` does).
#[test]
fn without_moving_obstacles_the_two_controllers_drive_alike() {
    for mut world in sim::random_worlds(0, 4) {
        world.dynamic.clear();
        let run = |kind| sim::run_navigator(&world, sim::navigator_config(&world, kind)).unwrap();
        let optimized = run(sim::ControllerKind::Optimized);
        let classic = run(sim::ControllerKind::Classic);
        assert!(optimized.metrics.reached, "{:?}", optimized.metrics.end);
        assert_eq!(optimized, classic);
    }
}

/// The random worlds the regression tests below were written for, each with a fingerprint
/// of what makes it (start, goal, unknown shapes, walkers). `random_world` draws its start
/// and goal through the planner, so a change to the planner or to the random generator can
/// reshuffle the worlds; a test would then go on passing on a world that no longer holds
/// its situation. The fingerprint makes such a change fail here instead: find the situation
/// again (or build it by hand) and update the table.
const PINNED_WORLDS: [(u64, u64); 13] = [
    (59, 0xe1bdc46baa138e0a),
    (77, 0x06794edceb94fa88),
    (98, 0x5b33ee851104347e),
    (716, 0xe091aa718833c3d4),
    (1012, 0x6cc12b062661bdc3),
    (3507, 0x50a0ac091178bf37),
    (612, 0xaef7383e90b7ccd6),
    (3593, 0xc3b3ae83f1d261a3),
    (3803, 0x3b5ea1c80865174b),
    (5239, 0x4a6bc1e0890f103f),
    (758, 0x0a2dbcc19848a541),
    (779, 0xc02d18e4d5293a53),
    (2628, 0xb8a105b466008658),
];

/// Random world `seed`, checked against its fingerprint in [`PINNED_WORLDS`].
fn pinned_world(seed: u64) -> sim::World {
    let world = sim::random_worlds(seed, 1).remove(0);
    let text = format!("{:?}|{:?}|{:?}|{:?}", world.start, world.goal, world.unknown_static, world.dynamic);
    // FNV-1a: stable across Rust releases, unlike the standard library's hashers.
    let fingerprint =
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    let pinned = PINNED_WORLDS.iter().find(|(s, _)| *s == seed).expect("a pinned world").1;
    assert_eq!(
        fingerprint, pinned,
        "world {seed} changed: check that it still holds the situation its test guards"
    );
    world
}

#[test]
fn the_pinned_worlds_still_hold_their_situations() {
    // 59, 77 and 98 start facing more than 100 degrees away from their global path.
    for seed in [59, 77, 98] {
        let world = pinned_world(seed);
        let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
        let nav = Navigator::new(world.map.clone(), world.start, world.goal, config).unwrap();
        let path = nav.global_path();
        let ahead = path.iter().find(|p| (**p - path[0]).norm() > 0.3).expect("a path longer than 0.3 m");
        let bearing = (ahead.y - path[0].y).atan2(ahead.x - path[0].x);
        let off = fusion_nav::geom::normalize_angle(bearing - world.start.theta).abs().to_degrees();
        assert!(off > 100.0, "world {seed} starts only {off:.0} degrees off its path");
    }
    // 716, 1012 and 3507 press the robot to within the DWA's static margin (3 cm) of a shelf.
    for (seed, walkers) in [(716, true), (1012, true), (3507, false)] {
        let mut world = pinned_world(seed);
        if !walkers {
            world.dynamic.clear();
        }
        let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
        let margin = config.dwa.static_margin_m;
        let m = sim::run_navigator(&world, config).unwrap().metrics;
        assert!(
            m.min_clearance_static_m < margin + 0.005,
            "world {seed}: closest {:.3} m",
            m.min_clearance_static_m
        );
    }
    // The walker worlds have walkers: 5239 a fast one (0.4 m/s or more).
    for seed in [612, 3593, 3803, 758, 779, 2628] {
        assert!(!pinned_world(seed).dynamic.is_empty(), "world {seed} has no walker");
    }
    let fast = |o: &DynamicObstacle| match &o.motion {
        Motion::Waypoints { speed_mps, .. } => *speed_mps >= 0.4,
        Motion::Constant { velocity, .. } => velocity.norm() >= 0.4,
    };
    assert!(pinned_world(5239).dynamic.iter().any(fast), "world 5239 has no fast walker");
}

/// Worlds 59, 77 and 98 start facing 120-140 degrees away from the path beside a shelf:
/// setting off along the DWA's arcs pinned the robot against the shelf's corner until its
/// recoveries ran out. Turning on the spot first, both controllers arrive.
#[test]
fn worlds_that_start_facing_away_from_the_path_are_reached() {
    for seed in [59, 77, 98] {
        let world = pinned_world(seed);
        for kind in [sim::ControllerKind::Optimized, sim::ControllerKind::Classic] {
            let config = sim::navigator_config(&world, kind);
            let m = sim::run_navigator(&world, config).unwrap().metrics;
            assert!(m.reached, "world {seed}, {kind:?}: {:?}", m.end);
        }
    }
}

/// Worlds 716 and 1012 (with their walkers) and 3507 (without them, so for both
/// controllers alike): the robot ends up a millimetre inside the DWA's static margin at a
/// shelf's corner with its local goal along the shelf. The escape rule admitted only arcs
/// whose first step climbs the clearance gradient, and the first step runs along the
/// present heading whatever the turn rate: every forward arc was refused, the robot stood
/// and its recoveries ran out (`failed`). Judged by the chord of the arc's first second,
/// it turns away while it drives off.
#[test]
fn a_robot_pressed_into_the_margin_at_a_shelf_corner_drives_off() {
    let cases = [(716, true, false), (1012, true, false), (3507, false, true)];
    for (seed, walkers, classic_too) in cases {
        let mut world = pinned_world(seed);
        if !walkers {
            world.dynamic.clear();
        }
        let mut kinds = vec![sim::ControllerKind::Optimized];
        if classic_too {
            kinds.push(sim::ControllerKind::Classic);
        }
        for kind in kinds {
            let m = sim::run_navigator(&world, sim::navigator_config(&world, kind)).unwrap().metrics;
            assert!(m.reached && m.collisions == 0, "world {seed}, {kind:?}: {m:?}");
        }
    }
}

/// Worlds 3593 and 3803: after passing a walker the robot came back to the path along the
/// way back's reference, whose look-ahead point was taken without a line-of-sight check;
/// the straight line to it cut a shelf's corner, the robot stood at the corner facing it,
/// every forward arc inside the margin, until its recoveries ran out. World 612: off the
/// path beside a shelf with no path point ahead in sight, the local goal was one it could
/// not reach either. Now the way back's points must be in sight like the path's, and with
/// none ahead in sight the robot first heads for the point abreast of it.
#[test]
fn the_local_goal_is_a_point_in_sight_on_the_way_back_to_the_path() {
    for seed in [612, 3593, 3803] {
        let world = pinned_world(seed);
        let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
        let m = sim::run_navigator(&world, config).unwrap().metrics;
        assert!(m.reached && m.collisions == 0, "world {seed}: {m:?}");
    }
}

/// World 5239: the robot braked to wait for a walker ahead that would cross the corridor,
/// while a faster one (0.41 m/s) was crossing behind it, which the robot cleared only by
/// going on; stopped, it stood in that one's way, no arc kept d from standing speed, and it
/// was run into (-0.135 m). Waiting now gives way to the DWA's avoidance while any track
/// passes behind the robot only as it goes on.
#[test]
fn a_robot_does_not_stop_in_the_way_of_a_walker_crossing_behind_it() {
    reaches_random_world_keeping_d(5239);
}

/// Random world `seed` with the optimized controller: reached, no contact, and no walker
/// closer than d less the control period's margin.
fn reaches_random_world_keeping_d(seed: u64) {
    let world = pinned_world(seed);
    let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
    let d = config.behaviours.safety_distance_m;
    let margin = control_period_margin_m(&world);
    let m = sim::run_navigator(&world, config).unwrap().metrics;
    assert!(m.reached && m.collisions == 0, "world {seed}: {m:?}");
    let gap = m.min_distance_dynamic_m.unwrap();
    assert!(gap >= d - margin, "world {seed}: closest gap {gap:.3} m");
}

/// Worlds 758 and 779: the robot trails a walker along an aisle, the walker turns back at
/// the end of its segment and walks at it from about a metre away, faster than the robot
/// reverses. The DWA's arcs found no way past that kept d and the robot backed into contact
/// (-0.055 and -0.105 m); now it steps aside, checked to keep d, and lets it pass. World
/// 2628: the walker ahead was 2 m off, followed by the DWA's own speed choice rather than
/// trailed; when it turned back the DWA's best way past was reversing at -0.1 m/s against
/// its 0.19 m/s (contact, -0.153 m); reversing from an evaded walker now starts the step
/// aside too.
#[test]
fn a_walker_ahead_that_turns_back_is_let_past_at_d() {
    for seed in [758, 779, 2628] {
        reaches_random_world_keeping_d(seed);
    }
}

// The split step (what the service runs inline and what it hands to the blocking pool).

/// Drives a navigator the way the service does: `step` first, the plan it asks for run
/// here and handed to `resume`. Counts the steps and the searches each half ran.
struct SplitSteps {
    navigator: Navigator,
    inline_steps: usize,
    stopped_steps: usize,
    inline_searches: usize,
    stopped_without_search: usize,
}

impl Controller for SplitSteps {
    fn global_path(&self) -> &[Point2] {
        self.navigator.global_path()
    }

    fn step(&mut self, observation: &Observation) -> Step {
        let before = self.navigator.searches();
        let step = self.navigator.step(observation);
        self.inline_searches += self.navigator.searches() - before;
        match &step {
            Step::Command(_) => self.inline_steps += 1,
            Step::Plan(_) => self.stopped_steps += 1,
        }
        step
    }

    fn resume(&mut self, observation: &Observation, outcome: PlanOutcome) -> Step {
        let before = self.navigator.searches();
        let step = self.navigator.resume(observation, outcome);
        if self.navigator.searches() == before {
            self.stopped_without_search += 1;
        }
        step
    }
}

#[test]
fn in_every_scenario_the_inline_half_of_a_step_never_searches_and_the_split_is_the_step() {
    let mut stopped = 0;
    for name in sim::SCENARIOS {
        let world = sim::scenario(name, 0).unwrap();
        let config = sim::navigator_config(&world, sim::ControllerKind::Optimized);
        let whole = sim::run_navigator(&world, config).unwrap();
        let navigator = Navigator::new(world.map.clone(), world.start, world.goal, config).unwrap();
        let mut split = SplitSteps {
            navigator,
            inline_steps: 0,
            stopped_steps: 0,
            inline_searches: 0,
            stopped_without_search: 0,
        };
        let outcome = sim::run(&world, &mut split);
        assert_eq!(split.inline_searches, 0, "{name}: a step searched before asking");
        assert_eq!(split.stopped_without_search, 0, "{name}: a stopped step did not search");
        // Exactly one search per stopped step (a failed replan reports no path).
        assert_eq!(split.stopped_steps, split.navigator.searches() - 1, "{name}");
        assert!(outcome.trace.global_paths.len() - 1 <= split.stopped_steps, "{name}");
        assert!(outcome == whole, "{name}: the split steps drove differently from step");
        assert!(
            split.inline_steps > 10 * split.stopped_steps,
            "{name}: {} inline, {} stopped",
            split.inline_steps,
            split.stopped_steps
        );
        stopped += split.stopped_steps;
    }
    assert!(stopped > 0, "no scenario replanned: the test checks nothing");
}

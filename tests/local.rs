//! Black-box tests of the local planner: the dynamic window, the admissibility rule, the
//! limits every command respects, and each safety-distance behaviour in a hand-made world
//! driven in a short closed loop.

use std::sync::Arc;

use approx::assert_abs_diff_eq;
use fusion_nav::geom::{Point2, Pose, Real, Vector2};
use fusion_nav::local::{
    Behaviour, Controller, DynamicWindow, Goal, Mode, Navigator, NavigatorConfig, Observation, PlanOutcome,
    RobotLimits, Step, StepOutput, TrackObservation, VelocityCommand, is_admissible,
};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::PlanningMap;
use proptest::prelude::*;

const DT: Real = 0.1;

/// An open floor of `w` x `h` metres at 0.1 m cells, origin (0, 0).
fn open_floor(w: Real, h: Real) -> Arc<PlanningMap> {
    Arc::new(PlanningMap::new(OccupancyGrid::free(
        (w / 0.1) as usize,
        (h / 0.1) as usize,
        0.1,
        Point2::origin(),
    )))
}

fn goal(x: Real, y: Real) -> Goal {
    Goal { position: Point2::new(x, y), theta: None }
}

/// A scripted moving obstacle of radius 0.25 m: standing at its start until `starts_s`,
/// then at constant velocity, and from `turns_s` back the way it came at the same speed.
#[derive(Clone, Copy)]
struct Walker {
    start: Point2,
    velocity: Vector2,
    radius_m: Real,
    starts_s: Real,
    turns_s: Real,
}

impl Walker {
    /// Walking from `start` at `velocity` from the first step on, never turning.
    fn new(start: Point2, velocity: Vector2) -> Self {
        Self { start, velocity, radius_m: 0.25, starts_s: 0.0, turns_s: Real::INFINITY }
    }

    fn at(&self, t: Real) -> Point2 {
        let walked = (t - self.starts_s).max(0.0);
        let back = (t - self.turns_s).max(0.0);
        self.start + self.velocity * (walked - 2.0 * back)
    }
}

/// What a closed-loop run saw.
#[derive(Default)]
struct Run {
    modes: Vec<Mode>,
    behaviours: Vec<Behaviour>,
    commands: Vec<VelocityCommand>,
    poses: Vec<Pose>,
    /// Smallest surface gap robot to walker over the run, metres.
    min_gap_m: Real,
    arrived: bool,
    /// Mean speed over the steps in `follow`, m/s.
    follow_speed_mps: Option<Real>,
}

/// Drives `nav` for `steps` control periods: the robot follows each command exactly
/// (unicycle), walkers move at constant velocity and are reported without velocity, so the
/// navigator has to estimate it.
fn run(nav: &mut Navigator, start: Pose, walkers: &[Walker], steps: usize) -> Run {
    run_seeing(nav, start, walkers, steps, false)
}

/// [`run`], and with `bodies` the walkers are also sensed as points: 16 on the half of each
/// one's outline that faces the robot, as a lidar sees a person.
fn run_seeing(nav: &mut Navigator, start: Pose, walkers: &[Walker], steps: usize, bodies: bool) -> Run {
    let radius = nav.config().robot.radius_m;
    let mut pose = start;
    let mut velocity = VelocityCommand::default();
    let mut out = Run { min_gap_m: Real::INFINITY, ..Run::default() };
    let mut follow = Vec::new();
    for k in 0..steps {
        let t = k as Real * DT;
        let tracks = walkers
            .iter()
            .enumerate()
            .map(|(i, w)| TrackObservation {
                id: format!("w{i}"),
                position: w.at(t),
                radius_m: w.radius_m,
                velocity: None,
            })
            .collect();
        let points = if bodies {
            let outline = |w: &Walker| {
                let (c, r) = (w.at(t), w.radius_m);
                let facing = (pose.y - c.y).atan2(pose.x - c.x);
                (0..16).map(move |i| {
                    let a = facing + std::f64::consts::PI * (i as Real / 15.0 - 0.5);
                    c + Vector2::new(a.cos(), a.sin()) * r
                })
            };
            walkers.iter().flat_map(outline).collect()
        } else {
            Vec::new()
        };
        let observation = Observation {
            dt_s: DT,
            pose,
            velocity,
            points,
            tracks,
            peers: Vec::new(),
            obstacles: Vec::new(),
        };
        let step = nav.step_inline(&observation);
        out.modes.push(step.mode());
        out.behaviours.push(step.behaviour.clone());
        out.commands.push(step.command);
        out.poses.push(pose);
        if step.mode() == Mode::Follow {
            follow.push(step.command.v_mps);
        }
        if step.mode() == Mode::Arrived {
            out.arrived = true;
            break;
        }
        velocity = step.command;
        pose.x += velocity.v_mps * pose.theta.cos() * DT;
        pose.y += velocity.v_mps * pose.theta.sin() * DT;
        pose.theta += velocity.w_radps * DT;
        for w in walkers {
            let gap = (w.at(t + DT) - pose.position()).norm() - w.radius_m - radius;
            out.min_gap_m = out.min_gap_m.min(gap);
        }
    }
    if !follow.is_empty() {
        out.follow_speed_mps = Some(follow.iter().sum::<Real>() / follow.len() as Real);
    }
    out
}

fn count(modes: &[Mode], mode: Mode) -> usize {
    modes.iter().filter(|&&m| m == mode).count()
}

#[test]
fn window_is_the_limits_cut_by_one_period_of_acceleration() {
    let limits = RobotLimits::default(); // accel 0.5, brake 1.0, yaw accel 3.0
    let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 0.3, w_radps: 0.5 }, 0.1);
    assert_abs_diff_eq!(w.v_max_mps, 0.35, epsilon = 1e-9);
    assert_abs_diff_eq!(w.v_min_mps, 0.2, epsilon = 1e-9); // braking is faster than speeding up
    assert_abs_diff_eq!(w.w_max_radps, 0.8, epsilon = 1e-9);
    assert_abs_diff_eq!(w.w_min_radps, 0.2, epsilon = 1e-9);
    // Near the limits the window is clipped to them.
    let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 0.48, w_radps: -1.4 }, 0.1);
    assert_abs_diff_eq!(w.v_max_mps, 0.5, epsilon = 1e-9);
    assert_abs_diff_eq!(w.w_min_radps, -1.5, epsilon = 1e-9);
    // Standing still, the smallest speed is the reversing limit reached at the accel rate.
    let w = DynamicWindow::new(&limits, VelocityCommand::default(), 0.1);
    assert_abs_diff_eq!(w.v_min_mps, -0.05, epsilon = 1e-9);
}

#[test]
fn admissible_velocities_can_stop_before_the_obstacle() {
    let limits = RobotLimits::default(); // brake 1.0 m/s^2, yaw brake 3.0 rad/s^2
    // v <= sqrt(2 d b): 0.5 m/s needs 0.125 m.
    assert!(is_admissible(0.5, 0.0, 0.125, &limits));
    assert!(!is_admissible(0.5, 0.0, 0.12, &limits));
    // |w| <= sqrt(2 d w_b): 1.0 rad/s needs 1/6 m.
    assert!(is_admissible(0.0, 1.0, 0.17, &limits));
    assert!(!is_admissible(0.0, 1.0, 0.16, &limits));
    assert!(is_admissible(0.5, 1.5, Real::INFINITY, &limits));
}

#[test]
fn drives_to_the_goal_on_an_open_floor_and_stops() {
    let map = open_floor(8.0, 8.0);
    let start = Pose::new(1.0, 1.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(6.5, 5.0), NavigatorConfig::default()).unwrap();
    let r = run(&mut nav, start, &[], 400);
    assert!(r.arrived, "modes: {:?}", &r.modes[r.modes.len().saturating_sub(5)..]);
    let last = r.poses.last().unwrap();
    assert!((last.position() - Point2::new(6.5, 5.0)).norm() <= nav.config().arrival_tolerance_m + 1e-9);
    assert_eq!(nav.mode(), Mode::Arrived);
}

/// Facing away from a new path, the robot turns on the spot towards it before it drives;
/// with `align_heading_rad: None` it sets off along arcs at once.
#[test]
fn a_robot_facing_away_from_its_path_turns_on_the_spot_first() {
    let start = Pose::new(2.0, 3.0, 3.0);
    let run_with = |align: Option<Real>| {
        let config = NavigatorConfig { align_heading_rad: align, ..NavigatorConfig::default() };
        let mut nav = Navigator::new(open_floor(12.0, 6.0), start, goal(10.0, 3.0), config).unwrap();
        run(&mut nav, start, &[], 600)
    };
    let aligned = run_with(NavigatorConfig::default().align_heading_rad);
    assert!(aligned.arrived);
    let turning = aligned
        .poses
        .iter()
        .take_while(|p| fusion_nav::geom::normalize_angle(p.theta).abs() > fusion_nav::local::ALIGNED_RAD)
        .count();
    assert!(turning > 10, "turned for {turning} steps");
    for (k, c) in aligned.commands.iter().take(turning).enumerate() {
        assert!(c.v_mps.abs() < 1e-9, "drove at {} m/s at step {k} while turning", c.v_mps);
    }
    assert!((aligned.poses[turning].position() - start.position()).norm() < 1e-9);
    let arcs = run_with(None);
    assert!(arcs.commands.iter().take(turning).any(|c| c.v_mps.abs() > 0.05), "no arc without alignment");
}

#[test]
fn an_obstacle_crossing_the_path_ahead_makes_it_wait() {
    let map = open_floor(12.0, 6.0);
    let start = Pose::new(1.0, 3.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(11.0, 3.0), NavigatorConfig::default()).unwrap();
    // Crosses the path at x = 4 from below at 0.4 m/s, reaching it about when the robot would.
    let walker = Walker::new(Point2::new(4.0, 0.6), Vector2::new(0.0, 0.4));
    let r = run(&mut nav, start, &[walker], 600);
    assert!(count(&r.modes, Mode::Wait) > 0, "never waited: {:?}", r.modes);
    let waits = r.behaviours.iter().filter(|b| b.mode() == Mode::Wait);
    assert!(
        waits.clone().all(|b| matches!(b, Behaviour::Waiting { track: Some(w), .. } if w == "w0")),
        "a wait names the walker: {:?}",
        waits.collect::<Vec<_>>()
    );
    assert!(r.arrived);
    assert!(r.min_gap_m >= nav.config().behaviours.safety_distance_m - 0.05, "gap {}", r.min_gap_m);
}

/// One that starts across the path just behind the robot as the robot goes on is no reason
/// to stop or step aside: the robot is already past its way, and drives on.
#[test]
fn an_obstacle_crossing_the_path_behind_the_moving_robot_does_not_stop_it() {
    let map = open_floor(14.0, 6.0);
    let start = Pose::new(1.0, 3.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(13.0, 3.0), NavigatorConfig::default()).unwrap();
    // Stands 1.6 m beside the path at x = 4 and walks across it at 0.4 m/s from t = 10 s,
    // when the robot is about 0.2 m past x = 4: standing still there the robot would be in
    // its way.
    let walker = Walker { starts_s: 10.0, ..Walker::new(Point2::new(4.0, 1.4), Vector2::new(0.0, 0.4)) };
    let r = run(&mut nav, start, &[walker], 600);
    assert!(r.poses[100].x > 4.1, "the robot is at x = {} when the walker sets off", r.poses[100].x);
    let steps: Vec<Mode> = r.modes.iter().copied().filter(|&m| m != Mode::Arrived).collect();
    assert!(steps.iter().all(|&m| m == Mode::Track), "modes: {steps:?}");
    assert!(turned_deg(&r) < 1.0, "turned {} deg", turned_deg(&r));
    assert!(r.arrived);
    assert!(r.min_gap_m >= nav.config().behaviours.safety_distance_m - 0.05, "gap {}", r.min_gap_m);
}

/// A walker coming straight down the path is evaded (`evade`), not avoided: the robot
/// passes beside it while it is still ahead, and only afterwards, off its path on the way
/// back, is the mode the ordinary `avoid`.
#[test]
fn an_obstacle_coming_head_on_along_the_path_is_evaded() {
    let (r, config) = head_on_pass(open_floor(14.0, 6.0), 3.0, config_ramp());
    let evading = count(&r.modes, Mode::Evade);
    assert!(evading > 10, "never evaded: {:?}", r.modes);
    // The first behaviour it engages is the evasion, not the plain DWA's avoidance.
    let first = r.modes.iter().position(|&m| m != Mode::Track).expect("a behaviour engages");
    assert_eq!(r.modes[first], Mode::Evade, "modes: {:?}", r.modes);
    // Every evading step is before the walker has been passed, at the latest while the two
    // are abreast (it walks from (9, 3) at -0.5 m/s).
    let walker = Walker::new(Point2::new(9.0, 3.0), Vector2::new(-0.5, 0.0));
    let abreast_m = walker.radius_m + config.robot.radius_m;
    for (k, _) in r.modes.iter().enumerate().filter(|(_, m)| **m == Mode::Evade) {
        let ahead_m = walker.at(k as Real * DT).x - r.poses[k].x;
        assert!(ahead_m > -abreast_m, "evading at step {k} with the walker {ahead_m:.2} m behind");
        assert!(
            matches!(&r.behaviours[k], Behaviour::Evading { track, .. } if track == "w0"),
            "step {k} evades the walker: {:?}",
            r.behaviours[k]
        );
    }
    assert!(r.arrived);
    assert!(r.min_gap_m >= config.behaviours.safety_distance_m - 0.05, "gap {}", r.min_gap_m);
    assert_eq!(Mode::Evade.name(), "evade");
}

/// A walker that cuts across the path ahead at a shallow angle (40 degrees, going the
/// robot's way more slowly) is neither waited for nor evaded: the robot's DWA avoids it
/// (`avoid`), the counterpart of the head-on evasion above.
#[test]
fn an_obstacle_crossing_the_path_at_a_shallow_angle_is_avoided_not_evaded() {
    let map = open_floor(14.0, 6.0);
    let start = Pose::new(1.0, 3.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(13.0, 3.0), NavigatorConfig::default()).unwrap();
    let walker = Walker::new(Point2::new(4.0, 2.2), Vector2::new(0.12, 0.1));
    let r = run(&mut nav, start, &[walker], 600);
    assert!(count(&r.modes, Mode::Avoid) > 10, "never avoided: {:?}", r.modes);
    assert_eq!(count(&r.modes, Mode::Evade), 0, "evaded a crossing walker: {:?}", r.modes);
    assert_eq!(count(&r.modes, Mode::Wait), 0, "waited: {:?}", r.modes);
    assert!(r.arrived);
    assert!(r.min_gap_m >= nav.config().behaviours.safety_distance_m - 0.05, "gap {}", r.min_gap_m);
}

/// Total heading change of a run, degrees.
fn turned_deg(r: &Run) -> Real {
    r.poses
        .windows(2)
        .map(|p| fusion_nav::geom::normalize_angle(p[1].theta - p[0].theta).abs())
        .sum::<Real>()
        .to_degrees()
}

/// A head-on pass on an open floor, with the given way back (`return_ramp_m`, 0: straight
/// for the look-ahead point).
fn head_on_pass(map: Arc<PlanningMap>, y: Real, return_ramp_m: Real) -> (Run, NavigatorConfig) {
    let start = Pose::new(1.0, y, 0.0);
    let mut config = NavigatorConfig::default();
    config.behaviours.return_ramp_m = return_ramp_m;
    let mut nav = Navigator::new(map, start, goal(13.0, y), config).unwrap();
    let walker = Walker::new(Point2::new(9.0, y), Vector2::new(-0.5, 0.0));
    (run(&mut nav, start, &[walker], 600), config)
}

/// Once the walker has been passed the robot comes back to the path along a long ramp
/// where there is room for it, turning a good deal less than heading straight for the
/// look-ahead point, and as safely.
#[test]
fn after_a_pass_the_robot_returns_to_the_path_gently_where_there_is_room() {
    let (ramp, config) = head_on_pass(open_floor(14.0, 6.0), 3.0, config_ramp());
    let (plain, _) = head_on_pass(open_floor(14.0, 6.0), 3.0, 0.0);
    assert!(ramp.arrived && plain.arrived);
    let d = config.behaviours.safety_distance_m;
    assert!(
        ramp.min_gap_m >= d - 0.05 && plain.min_gap_m >= d - 0.05,
        "gaps {} {}",
        ramp.min_gap_m,
        plain.min_gap_m
    );
    assert!(ramp.behaviours.contains(&Behaviour::Returning), "never on a way back");
    assert!(!plain.behaviours.contains(&Behaviour::Returning), "a way back without a ramp");
    let (gentle, straight) = (turned_deg(&ramp), turned_deg(&plain));
    assert!(gentle < 0.85 * straight, "turned {gentle:.0} deg with the ramp, {straight:.0} without");
}

/// Where the way back would run close to a wall, there is no ramp: the same commands as
/// without one.
#[test]
fn no_return_ramp_where_a_wall_is_in_its_way() {
    // A 2.6 m wide corridor, the path along its middle: a 0.95 m sidestep leaves the body
    // less than the ramp's margin from a wall.
    let mut grid = OccupancyGrid::free(140, 26, 0.1, Point2::origin());
    for x in 0..140 {
        grid.set(fusion_nav::map::Cell::new(x, 0), fusion_nav::map::CellState::Occupied);
        grid.set(fusion_nav::map::Cell::new(x, 25), fusion_nav::map::CellState::Occupied);
    }
    let map = Arc::new(PlanningMap::new(grid));
    let (ramp, _) = head_on_pass(map.clone(), 1.3, config_ramp());
    let (plain, _) = head_on_pass(map, 1.3, 0.0);
    assert!(count(&ramp.modes, Mode::Evade) > 0, "never passed: {:?}", ramp.modes);
    assert_eq!(ramp.commands, plain.commands);
}

/// The default way back.
fn config_ramp() -> Real {
    NavigatorConfig::default().behaviours.return_ramp_m
}

#[test]
fn an_obstacle_that_would_pass_too_close_to_the_stopped_robot_makes_it_back_off_and_wait() {
    let map = open_floor(12.0, 10.0);
    let start = Pose::new(2.0, 5.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(11.0, 5.0), NavigatorConfig::default()).unwrap();
    // Crosses the path 0.55 m ahead of the robot: standing still it would pass at a gap of
    // 0.1 m, less than d; backing off 0.25 m or more keeps d.
    let walker = Walker::new(Point2::new(2.55, 3.3), Vector2::new(0.0, 0.3));
    let r = run(&mut nav, start, &[walker], 600);
    let d = nav.config().behaviours.safety_distance_m;
    let backing = r.modes.iter().zip(&r.commands).filter(|(m, c)| **m == Mode::Wait && c.v_mps < 0.0).count();
    assert!(backing > 10, "backed off {backing} steps: {:?}", r.modes);
    // Until the walker has passed (y > 5.6 after 7.7 s) the robot only backs off and waits:
    // it does not turn away.
    let passed = (7.7 / DT) as usize;
    for (k, pose) in r.poses.iter().take(passed).enumerate() {
        assert!(pose.theta.abs() < 2f64.to_radians(), "turned to {} at step {k}", pose.theta);
        assert!(pose.x < 2.0 + 0.05, "moved towards the walker to x = {} at step {k}", pose.x);
    }
    assert!(r.arrived);
    assert!(r.min_gap_m >= d - 0.05, "gap {}", r.min_gap_m);
}

#[test]
fn an_obstacle_ahead_moving_the_same_way_is_followed_at_its_speed() {
    let map = open_floor(16.0, 6.0);
    let start = Pose::new(1.0, 3.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(15.0, 3.0), NavigatorConfig::default()).unwrap();
    let walker = Walker::new(Point2::new(2.6, 3.0), Vector2::new(0.25, 0.0));
    let r = run(&mut nav, start, &[walker], 300);
    assert!(
        count(&r.modes, Mode::Follow) > 50,
        "followed {} steps: {:?}",
        count(&r.modes, Mode::Follow),
        r.modes
    );
    let leaders: Vec<_> =
        r.behaviours.iter().filter(|b| b.mode() == Mode::Follow).map(|b| b.track()).collect();
    assert!(leaders.iter().all(|l| l.is_none_or(|l| l == "w0")), "{leaders:?}");
    assert!(
        leaders.iter().filter(|l| l.is_some()).count() > 50,
        "the walker is named as the leader: {leaders:?}"
    );
    let v = r.follow_speed_mps.unwrap();
    assert!((v - 0.25).abs() < 0.08, "follow speed {v}");
    assert!(r.min_gap_m >= nav.config().behaviours.safety_distance_m - 0.05, "gap {}", r.min_gap_m);
}

/// A leader that turns back and walks at the robot (it does not yield) finds it far
/// enough behind to get out of its way with d to spare.
#[test]
fn a_followed_obstacle_that_turns_back_is_still_kept_at_d() {
    for speed in [0.2, 0.3] {
        let map = open_floor(20.0, 6.0);
        let start = Pose::new(1.0, 3.0, 0.0);
        let mut nav = Navigator::new(map, start, goal(19.0, 3.0), NavigatorConfig::default()).unwrap();
        let walker = Walker { turns_s: 12.0, ..Walker::new(Point2::new(2.6, 3.0), Vector2::new(speed, 0.0)) };
        let r = run(&mut nav, start, &[walker], 900);
        let followed = count(&r.modes[..120], Mode::Follow);
        assert!(followed > 40, "followed {followed} steps before the turn at {speed} m/s");
        assert!(r.arrived, "at {speed} m/s");
        let d = nav.config().behaviours.safety_distance_m;
        assert!(r.min_gap_m >= d - 0.05, "gap {} at {speed} m/s", r.min_gap_m);
    }
}

/// The trailing gap is d plus the larger of `follow_extra_gap_m` and the leader's speed
/// times `follow_headway_s`: 0.3 + max(0.8, 3 x 0.2) = 1.1 m behind a leader at 0.2 m/s,
/// 0.3 + 3 x 0.3 = 1.2 m behind one at 0.3 m/s.
#[test]
fn the_trailing_gap_grows_with_the_leaders_speed() {
    for (speed, expected) in [(0.2, 1.1), (0.3, 1.2)] {
        let map = open_floor(30.0, 6.0);
        let start = Pose::new(1.0, 3.0, 0.0);
        let config = NavigatorConfig::default();
        let mut nav = Navigator::new(map, start, goal(29.0, 3.0), config).unwrap();
        let walker = Walker::new(Point2::new(2.6, 3.0), Vector2::new(speed, 0.0));
        let r = run(&mut nav, start, &[walker], 500);
        // Steady state: the follow steps after the first 15 s.
        let gaps: Vec<Real> = (150..r.poses.len())
            .filter(|&k| r.modes[k] == Mode::Follow)
            .map(|k| {
                (walker.at(k as Real * DT) - r.poses[k].position()).norm()
                    - walker.radius_m
                    - config.robot.radius_m
            })
            .collect();
        assert!(gaps.len() > 200, "followed {} steady steps at {speed} m/s", gaps.len());
        let mean = gaps.iter().sum::<Real>() / gaps.len() as Real;
        assert!(
            (mean - expected).abs() < 0.03,
            "trailed at {mean:.3} m, expected {expected} m at {speed} m/s"
        );
    }
}

/// One step through the plan-asking API, as the service runs it: `step` never searches; a
/// step that asks for a plan gets it run here and resumes with it, once. The bool: whether
/// it asked.
fn split_step(nav: &mut Navigator, observation: &Observation) -> (StepOutput, bool) {
    let before = nav.searches();
    match nav.step(observation) {
        Step::Command(output) => {
            assert_eq!(nav.searches(), before, "a step that asked for no plan counted one");
            (output, false)
        }
        Step::Plan(request) => {
            assert_eq!(nav.searches(), before, "a step that asked for a plan counted it");
            let Step::Command(output) = nav.resume(observation, PlanOutcome::Planned(request.run())) else {
                panic!("a second plan in one step")
            };
            assert_eq!(nav.searches(), before + 1, "a stopped step runs exactly one search");
            (output, true)
        }
    }
}

fn at_rest(pose: Pose) -> Observation {
    Observation { dt_s: DT, pose, ..Observation::default() }
}

#[test]
fn a_robot_far_off_its_path_stops_the_step_for_a_replan_then_steps_inline_in_the_cooldown() {
    let map = open_floor(10.0, 10.0);
    let start = Pose::new(1.0, 1.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(9.0, 1.0), NavigatorConfig::default()).unwrap();
    assert_eq!(nav.searches(), 1);
    let (output, stopped) = split_step(&mut nav, &at_rest(start));
    assert!(!stopped && output.replanned.is_none());
    // 4 m off the path (more than the 2 m deviation that triggers a replan).
    let away = Pose::new(3.0, 5.0, 0.0);
    let (output, stopped) = split_step(&mut nav, &at_rest(away));
    assert!(stopped, "an off-path step searches");
    let path = output.replanned.expect("the new path is reported");
    assert!((path[0] - away.position()).norm() < 0.2, "replanned from the robot: {:?}", path[0]);
    // On the new path now, and within the cooldown anyway: inline steps.
    for _ in 0..5 {
        let (output, stopped) = split_step(&mut nav, &at_rest(away));
        assert!(!stopped && output.replanned.is_none());
    }
}

#[test]
fn a_recovery_that_ends_stops_the_step_for_its_replan() {
    let map = open_floor(10.0, 10.0);
    let start = Pose::new(1.0, 1.0, 0.0);
    let mut nav = Navigator::new(map, start, goal(9.0, 1.0), NavigatorConfig::default()).unwrap();
    // The robot never moves (as if held): stuck, it rotates and backs off (in vain), and
    // the recovery ends with a replan from where it stands.
    let mut modes = Vec::new();
    let mut stopped_after = None;
    for k in 0..300 {
        let (output, stopped) = split_step(&mut nav, &at_rest(start));
        if stopped {
            stopped_after = Some((k, modes.last().copied()));
            assert!(output.replanned.is_some(), "the recovery's replan reports its path");
            break;
        }
        modes.push(output.mode());
    }
    let (k, previous) = stopped_after.expect("the recovery ends with a replan");
    assert_eq!(previous, Some(Mode::Recover), "stopped after {k} steps, modes {modes:?}");
}

/// A random 8 m x 8 m floor at 0.1 m cells with `blocks` square obstacles of 0.3 to 0.8 m.
fn cluttered_floor(blocks: &[(Real, Real, Real)]) -> OccupancyGrid {
    let mut grid = OccupancyGrid::free(80, 80, 0.1, Point2::origin());
    for &(bx, by, size) in blocks {
        let (x0, y0, n) = ((bx / 0.1) as i32, (by / 0.1) as i32, (size / 0.1) as i32);
        for dy in 0..n {
            for dx in 0..n {
                grid.set(fusion_nav::map::Cell::new(x0 + dx, y0 + dy), fusion_nav::map::CellState::Occupied);
            }
        }
    }
    grid
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Whatever it sees, in a closed loop on a cluttered floor (the pose and velocity move
    /// with each command, integrated exactly along the unicycle arc), every command is
    /// inside the velocity limits and reachable from the current velocity within one
    /// control period.
    #[test]
    fn commands_stay_inside_velocity_and_acceleration_limits(
        blocks in proptest::collection::vec((0.5..7.0f64, 0.5..7.0f64, 0.3..0.8f64), 0..8),
        x in 0.6..7.4f64, y in 0.6..7.4f64, theta in -3.2..3.2f64,
        v in -0.1..0.5f64, w in -1.5..1.5f64, dt in 0.05..0.3f64,
        points in proptest::collection::vec((0.0..8.0f64, 0.0..8.0f64), 0..60),
        walkers in proptest::collection::vec((0.0..8.0f64, 0.0..8.0f64, -1.0..1.0f64, -1.0..1.0f64), 0..4),
        classic in any::<bool>(),
    ) {
        let map = Arc::new(PlanningMap::new(cluttered_floor(&blocks)));
        let config = if classic { NavigatorConfig::default().classic() } else { NavigatorConfig::default() };
        let limits = config.robot;
        let mut pose = Pose::new(x, y, theta);
        // Start and goal must be free for the robot; otherwise there is nothing to drive.
        let nav = Navigator::new(map, pose, goal(7.5, 7.5), config);
        prop_assume!(nav.is_ok());
        let mut nav = nav.unwrap();
        let mut velocity = VelocityCommand { v_mps: v, w_radps: w };
        let points: Vec<Point2> = points.iter().map(|&(px, py)| Point2::new(px, py)).collect();
        for k in 0..30 {
            let t = k as Real * dt;
            let tracks = walkers
                .iter()
                .enumerate()
                .map(|(i, &(ox, oy, vx, vy))| TrackObservation {
                    id: i.to_string(),
                    position: Point2::new(ox + vx * t, oy + vy * t),
                    radius_m: 0.25,
                    velocity: None,
                })
                .collect();
            let observation = Observation { dt_s: dt, pose, velocity, points: points.clone(), tracks, peers: Vec::new(), obstacles: Vec::new() };
            let c = nav.step_inline(&observation).command;
            prop_assert!(DynamicWindow::new(&limits, velocity, dt).contains(c), "step {k}: {c:?} from {velocity:?}");
            prop_assert!(c.v_mps <= limits.max_speed_mps + 1e-9 && c.v_mps >= limits.min_speed_mps - 1e-9);
            prop_assert!(c.w_radps.abs() <= limits.max_yaw_rate_radps + 1e-9);
            // The robot does what it is told: the exact arc of (v, w) over dt.
            let (s, th) = (c.v_mps * dt, pose.theta);
            let (dx, dy) = if c.w_radps.abs() < 1e-9 {
                (s * th.cos(), s * th.sin())
            } else {
                let r = c.v_mps / c.w_radps;
                (r * ((th + c.w_radps * dt).sin() - th.sin()), -r * ((th + c.w_radps * dt).cos() - th.cos()))
            };
            pose = Pose::new(pose.x + dx, pose.y + dy, th + c.w_radps * dt);
            velocity = c;
        }
    }
}

/// Drives `nav` from `start` with no obstacles, the robot following each command exactly;
/// returns each step's pose and local goal, up to arrival.
fn local_goals(nav: &mut Navigator, start: Pose, steps: usize) -> Vec<(Pose, Point2)> {
    let (mut pose, mut velocity) = (start, VelocityCommand::default());
    let mut seen = Vec::new();
    for _ in 0..steps {
        let step = nav.step_inline(&Observation { dt_s: DT, pose, velocity, ..Observation::default() });
        seen.push((pose, step.local_goal));
        if step.mode() == Mode::Arrived {
            break;
        }
        velocity = step.command;
        pose.x += velocity.v_mps * pose.theta.cos() * DT;
        pose.y += velocity.v_mps * pose.theta.sin() * DT;
        pose.theta += velocity.w_radps * DT;
    }
    seen
}

/// On a straight path in the open the local goal is the path's point `lookahead_m` ahead of
/// the robot, exactly (the path is interpolated between its samples, not snapped to them).
#[test]
fn on_a_straight_path_the_local_goal_is_the_point_lookahead_ahead() {
    let start = Pose::new(1.0, 3.0, 0.0);
    let config = NavigatorConfig::default();
    let mut nav = Navigator::new(open_floor(14.0, 6.0), start, goal(13.0, 3.0), config).unwrap();
    let seen = local_goals(&mut nav, start, 40);
    assert!(seen.last().unwrap().0.x > start.x + 0.5, "it drives");
    for (k, (pose, local_goal)) in seen.iter().enumerate() {
        assert_abs_diff_eq!(pose.y, 3.0, epsilon = 1e-9);
        assert_abs_diff_eq!(local_goal.y, 3.0, epsilon = 1e-9);
        assert!(
            (local_goal.x - pose.x - config.lookahead_m).abs() < 1e-6,
            "step {k}: the local goal is {:.6} m ahead",
            local_goal.x - pose.x
        );
    }
}

/// Where the point `lookahead_m` ahead is hidden round a corner, the local goal steps back
/// along the path to the farthest point in sight: nearer than the look-ahead, but never
/// the point 0.2 m ahead or abreast that is the last resort.
#[test]
fn at_a_corner_the_local_goal_is_the_farthest_point_of_the_path_in_sight() {
    // An L-bend: a block fills x < 4 m, y > 2 m of a 6 m x 6 m floor.
    let mut grid = OccupancyGrid::free(60, 60, 0.1, Point2::origin());
    for x in 0..40 {
        for y in 20..60 {
            grid.set(fusion_nav::map::Cell::new(x, y), fusion_nav::map::CellState::Occupied);
        }
    }
    let start = Pose::new(1.0, 1.0, 0.0);
    let config = NavigatorConfig::default();
    let map = Arc::new(PlanningMap::new(grid));
    let mut nav = Navigator::new(map, start, goal(5.0, 5.0), config).unwrap();
    let seen = local_goals(&mut nav, start, 600);
    assert_eq!(nav.mode(), Mode::Arrived);
    let far: Vec<Real> = seen
        .iter()
        .filter(|(pose, _)| (Point2::new(5.0, 5.0) - pose.position()).norm() > config.lookahead_m + 0.2)
        .map(|(pose, local_goal)| (local_goal - pose.position()).norm())
        .collect();
    let hidden = far.iter().filter(|&&d| d < 0.9 * config.lookahead_m).count();
    assert!(hidden > 5, "the look-ahead point was never hidden: {far:?}");
    let nearest = far.iter().copied().fold(Real::INFINITY, Real::min);
    assert!(nearest >= 0.4, "a local goal only {nearest:.3} m ahead");
}

/// The counterpart of the walker crossing behind the moving robot: one that sets off across
/// the path right beside the robot (0.7-0.8 m off, at the robot's x), so that it would come
/// within d of the robot before it is behind it, does not pass behind: it is a conflict, and
/// the robot avoids it instead of tracking on as if it had gone by.
#[test]
fn a_walker_crossing_right_beside_the_moving_robot_is_not_taken_to_pass_behind() {
    for (x, off, vy) in [(4.0, 0.8, 0.5), (3.9, 0.7, 0.4)] {
        let map = open_floor(14.0, 6.0);
        let start = Pose::new(1.0, 3.0, 0.0);
        let mut nav = Navigator::new(map, start, goal(13.0, 3.0), NavigatorConfig::default()).unwrap();
        let walker =
            Walker { starts_s: 10.0, ..Walker::new(Point2::new(x, 3.0 - off), Vector2::new(0.0, vy)) };
        let r = run(&mut nav, start, &[walker], 600);
        assert!(r.poses[100].x > x, "the robot is at x = {} when the walker sets off", r.poses[100].x);
        let first = r.modes.iter().position(|&m| m != Mode::Track).expect("a behaviour engages");
        assert_eq!(r.modes[first], Mode::Avoid, "walker at x = {x}: {:?}", r.modes);
        assert!((100..110).contains(&first), "walker at x = {x}: it engaged at step {first}");
        assert!(r.arrived);
    }
}

/// A corridor 1.2 m wide between walls the map knows, 8 m long, at 0.05 m cells.
fn corridor() -> Arc<PlanningMap> {
    let mut grid = OccupancyGrid::free(200, 60, 0.05, Point2::origin());
    for x in 0..200 {
        for y in (0..18).chain(42..60) {
            grid.set(fusion_nav::map::Cell::new(x, y), fusion_nav::map::CellState::Occupied);
        }
    }
    Arc::new(PlanningMap::new(grid))
}

/// The commands of a closed loop down the corridor, each step sensing `sense(pose)`.
fn corridor_commands(sense: impl Fn(&Pose) -> Vec<Point2>) -> Vec<VelocityCommand> {
    let map = corridor();
    let start = Pose::new(0.5, 1.5, 0.0);
    let mut nav = Navigator::new(map, start, goal(9.0, 1.5), NavigatorConfig::default()).unwrap();
    let (mut pose, mut velocity, mut commands) = (start, VelocityCommand::default(), Vec::new());
    for _ in 0..120 {
        let points = sense(&pose);
        let observation = Observation {
            dt_s: DT,
            pose,
            velocity,
            points,
            tracks: vec![],
            peers: vec![],
            obstacles: vec![],
        };
        velocity = nav.step_inline(&observation).command;
        commands.push(velocity);
        let (v, w) = (velocity.v_mps, velocity.w_radps);
        pose = Pose::new(
            pose.x + v * pose.theta.cos() * DT,
            pose.y + v * pose.theta.sin() * DT,
            pose.theta + w * DT,
        );
    }
    commands
}

#[test]
fn sensed_points_on_walls_the_map_knows_change_no_command_and_others_do() {
    let map = corridor();
    let walls = |pose: &Pose| -> Vec<Point2> {
        (0..180)
            .filter_map(|i| {
                let a = pose.theta + std::f64::consts::TAU * i as Real / 180.0;
                let dir = Vector2::new(a.cos(), a.sin());
                fusion_nav::map::cast_ray(map.grid(), pose.position(), dir, 8.0)
                    .map(|t| pose.position() + dir * t)
            })
            .collect()
    };
    let blind = corridor_commands(|_| Vec::new());
    let scanned = corridor_commands(walls);
    assert!(walls(&Pose::new(2.0, 1.5, 0.0)).len() > 100, "the scan sees the walls");
    assert_eq!(scanned, blind, "the map already holds every point of the scan");
    // A box the map lacks, 0.3 m wide, on the corridor's centre line 3 m ahead.
    let pallet = |_: &Pose| (0..7).map(|i| Point2::new(3.0, 1.35 + 0.05 * i as Real)).collect();
    assert_ne!(corridor_commands(pallet), blind, "points the map lacks are obstacles");
}

#[test]
fn a_walker_seen_by_the_lidar_too_is_still_followed_as_a_track() {
    // A walker ahead going the same way, slower: followed, whether or not the scan also
    // returns points on its body (those are the track's, not a wall where it stands).
    let map = open_floor(20.0, 6.0);
    let start = Pose::new(1.0, 3.0, 0.0);
    let walker = Walker::new(Point2::new(3.0, 3.0), Vector2::new(0.2, 0.0));
    let drive = |bodies: bool| {
        let mut nav =
            Navigator::new(map.clone(), start, goal(18.0, 3.0), NavigatorConfig::default()).unwrap();
        run_seeing(&mut nav, start, &[walker], 150, bodies)
    };
    let (tracked, seen) = (drive(false), drive(true));
    assert!(count(&tracked.modes, Mode::Follow) > 50, "{:?}", tracked.modes);
    assert_eq!(seen.commands, tracked.commands, "the points on the walker change nothing");
}

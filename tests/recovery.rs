//! The navigator's recovery, step by step: a robot held in place (every observation the
//! same pose, whatever it commands) is stuck; it rotates towards its local goal, backs off
//! straight, replans, and after the last recovery reports `failed`; and it never starts a
//! recovery, which turns and backs up blind to moving obstacles, while one is close.

use std::sync::Arc;

use fusion_nav::geom::{Point2, Pose, Real, Vector2};
use fusion_nav::local::{
    Behaviour, Controller, Goal, Mode, Navigator, NavigatorConfig, Observation, RecoveryPhase, StepOutput,
    TrackObservation,
};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::PlanningMap;

const DT: Real = 0.1;

fn navigator(start: Pose) -> Navigator {
    navigator_on(OccupancyGrid::free(100, 100, 0.1, Point2::origin()), start)
}

fn navigator_on(grid: OccupancyGrid, start: Pose) -> Navigator {
    let goal = Goal { position: Point2::new(9.0, 1.0), theta: None };
    Navigator::new(Arc::new(PlanningMap::new(grid)), start, goal, NavigatorConfig::default())
        .expect("a path on an open floor")
}

/// What a recovery step commands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// On the spot, turning.
    Rotate,
    /// Straight back.
    BackOff,
}

fn phase(output: &StepOutput) -> Phase {
    let c = output.command;
    if c.v_mps.abs() < 1e-9 && c.w_radps.abs() > 1e-3 {
        Phase::Rotate
    } else if c.v_mps < 0.0 && c.w_radps.abs() < 1e-9 {
        Phase::BackOff
    } else {
        panic!("a recovery step neither rotates nor backs off: {c:?}")
    }
}

/// The phases of one run of recovery steps, each with its length in steps.
fn phases(outputs: &[StepOutput]) -> Vec<(Phase, usize)> {
    let mut phases: Vec<(Phase, usize)> = Vec::new();
    for output in outputs {
        let p = phase(output);
        match phases.last_mut() {
            Some((q, n)) if *q == p => *n += 1,
            _ => phases.push((p, 1)),
        }
    }
    phases
}

/// Steps a robot held at `pose` for `steps` periods; `tracks(k)` is what it senses at step k.
fn held(
    nav: &mut Navigator,
    pose: Pose,
    steps: usize,
    tracks: impl Fn(usize) -> Vec<TrackObservation>,
) -> Vec<StepOutput> {
    (0..steps)
        .map(|k| {
            nav.step_inline(&Observation { dt_s: DT, pose, tracks: tracks(k), ..Observation::default() })
        })
        .collect()
}

/// The runs of equal modes: (mode, first step, length).
fn runs(outputs: &[StepOutput]) -> Vec<(Mode, usize, usize)> {
    let mut runs: Vec<(Mode, usize, usize)> = Vec::new();
    for (k, output) in outputs.iter().enumerate() {
        match runs.last_mut() {
            Some((mode, _, len)) if *mode == output.mode() => *len += 1,
            _ => runs.push((output.mode(), k, 1)),
        }
    }
    runs
}

#[test]
fn a_held_robot_rotates_then_backs_off_then_replans() {
    let defaults = NavigatorConfig::default().recovery;
    // 0.6 rad off the goal's bearing: too little for the turn on the spot onto a new path
    // (45 degrees), enough for the recovery's rotation (which ends within 0.3 rad).
    let pose = Pose::new(1.0, 1.0, 0.6);
    let mut nav = navigator(pose);
    let searches = nav.searches();
    let outputs = held(&mut nav, pose, 140, |_| Vec::new());
    let first = outputs.iter().position(|o| o.mode() == Mode::Recover).expect("a held robot recovers");
    // Stuck only after the stuck window without progress.
    assert!(first as Real * DT >= defaults.stuck_window_s - DT, "recovery began at step {first}");
    let recovering: Vec<&StepOutput> =
        outputs[first..].iter().take_while(|o| o.mode() == Mode::Recover).collect();
    // First the rotation: on the spot, towards the goal (counter-clockwise or clockwise, but
    // turning), for at most rotate_s (the pose never turns, so all of it).
    let rotating = recovering.iter().take_while(|o| o.command.v_mps.abs() < 1e-9).count();
    assert!(
        rotating > 0 && recovering[..rotating].iter().all(|o| o.command.w_radps.abs() > 1e-3),
        "{rotating}"
    );
    assert!(rotating as Real * DT <= defaults.rotate_s + 2.0 * DT, "rotated {rotating} steps");
    let phase = |o: &StepOutput| match o.behaviour {
        Behaviour::Recovering { phase: RecoveryPhase::Rotate { .. } } => "rotate",
        Behaviour::Recovering { phase: RecoveryPhase::BackOff { .. } } => "back off",
        _ => "other",
    };
    let phases: Vec<&str> = recovering.iter().map(|o| phase(o)).collect();
    assert!(phases[..rotating].iter().all(|&p| p == "rotate"), "{phases:?}");
    assert!(phases[rotating..].iter().all(|&p| p == "back off"), "{phases:?}");
    // Then the back-off: straight back at the lowest speed the window allows, for back_off_s.
    let backing: Vec<&&StepOutput> = recovering[rotating..].iter().collect();
    assert!(!backing.is_empty(), "the rotation is followed by a back-off");
    assert!(backing.iter().all(|o| o.command.v_mps < 0.0 && o.command.w_radps.abs() < 1e-9));
    assert!(
        (backing.len() as Real * DT - defaults.back_off_s).abs() <= 2.0 * DT,
        "backed off {} steps",
        backing.len()
    );
    // Then a replan from where it stands, and tracking again.
    assert!(nav.searches() > searches, "the recovery ends with a replan");
    let after = &outputs[first + recovering.len()];
    assert_ne!(after.mode(), Mode::Recover);
}

#[test]
fn after_the_last_recovery_a_held_robot_reports_failed_and_stays_stopped() {
    let defaults = NavigatorConfig::default().recovery;
    let pose = Pose::new(1.0, 1.0, 0.0);
    let mut nav = navigator(pose);
    // Each round: the stuck window, the rotation and the back-off, at most.
    let round = ((defaults.stuck_window_s + defaults.rotate_s + defaults.back_off_s) / DT) as usize + 10;
    let outputs = held(&mut nav, pose, round * (defaults.max_recoveries + 2), |_| Vec::new());
    let recoveries = runs(&outputs).iter().filter(|(mode, _, _)| *mode == Mode::Recover).count();
    assert_eq!(recoveries, defaults.max_recoveries, "{:?}", runs(&outputs));
    let failed = outputs.iter().position(|o| o.mode() == Mode::Failed).expect("it gives up");
    assert!(outputs[failed..].iter().all(|o| o.mode() == Mode::Failed), "failed is final");
    assert!(outputs[failed..].iter().all(|o| o.command.v_mps.abs() < 0.06), "it brakes to a stand");
    // In order: a stuck window of tracking, a recovery, and so on max_recoveries times,
    // then a last stuck window and `failed`.
    let runs = runs(&outputs);
    let modes: Vec<Mode> = runs.iter().map(|(mode, _, _)| *mode).collect();
    let mut expected = [Mode::Track, Mode::Recover].repeat(defaults.max_recoveries);
    expected.extend([Mode::Track, Mode::Failed]);
    assert_eq!(modes, expected, "{runs:?}");
    let window = (defaults.stuck_window_s / DT).round() as usize;
    for &(mode, first, len) in &runs {
        match mode {
            // The stuck window (the first one from the first step; the others from the
            // replan that ended the previous recovery).
            Mode::Track => assert!(len.abs_diff(window) <= 2, "tracked {len} steps from step {first}"),
            // Facing the goal already, each recovery is a back-off only, of back_off_s.
            Mode::Recover => {
                let seen = phases(&outputs[first..first + len]);
                assert_eq!(seen.len(), 1, "{seen:?}");
                assert_eq!(seen[0].0, Phase::BackOff, "{seen:?}");
                assert!((len as Real * DT - defaults.back_off_s).abs() <= 2.0 * DT, "backed off {len} steps");
            }
            _ => {}
        }
    }
}

/// Rotation, then back-off, in that order and nothing else, when the robot is off the goal's
/// bearing; with a wall right behind it, no back-off: the rotation, then the replan.
#[test]
fn a_recovery_rotates_then_backs_off_and_skips_the_back_off_against_a_wall() {
    let defaults = NavigatorConfig::default().recovery;
    let pose = Pose::new(1.0, 1.0, 0.6);
    let first_recovery = |nav: &mut Navigator| -> Vec<Phase> {
        let outputs = held(nav, pose, 120, |_| Vec::new());
        let (_, first, len) =
            *runs(&outputs).iter().find(|(mode, _, _)| *mode == Mode::Recover).expect("it recovers");
        phases(&outputs[first..first + len]).into_iter().map(|(p, _)| p).collect()
    };
    assert_eq!(first_recovery(&mut navigator(pose)), vec![Phase::Rotate, Phase::BackOff]);
    // A wall 0.4 m behind the robot's centre (x < 0.6): the point 0.3 m behind it lies 0.15 m
    // from the wall, inside the body and its margin, so backing off is unsafe.
    let mut grid = OccupancyGrid::free(100, 100, 0.1, Point2::origin());
    for y in 0..20 {
        grid.set(fusion_nav::map::Cell::new(5, y), fusion_nav::map::CellState::Occupied);
    }
    let mut nav = navigator_on(grid, pose);
    let searches = nav.searches();
    assert_eq!(first_recovery(&mut nav), vec![Phase::Rotate]);
    assert!(nav.searches() > searches, "the rotation is followed by the replan");
    assert!(defaults.back_off_s > 0.0);
}

/// A recovery under way stops as soon as a moving obstacle comes close (it turns and backs
/// up blind to it), and once the obstacle has gone the next recovery starts from its
/// beginning, the rotation, not where the interrupted one was.
#[test]
fn a_recovery_under_way_stops_when_a_walker_comes_close_and_starts_over_after() {
    let pose = Pose::new(1.0, 1.0, 0.6);
    let mut nav = navigator(pose);
    let quiet = held(&mut nav, pose, 200, |_| Vec::new());
    let first = quiet.iter().position(|o| o.mode() == Mode::Recover).expect("it recovers");
    // The same robot again, with a walker passing 0.6 m beside it from 5 steps into the
    // rotation to 25 steps later.
    let (arrives, leaves) = (first + 5, first + 30);
    let walker = move |k: usize| {
        if (arrives..leaves).contains(&k) {
            vec![TrackObservation {
                id: "walker".into(),
                position: Point2::new(0.6 + 0.03 * (k - arrives) as Real, 1.75),
                radius_m: 0.25,
                velocity: Some(Vector2::new(0.3, 0.0)),
            }]
        } else {
            Vec::new()
        }
    };
    let mut nav = navigator(pose);
    let outputs = held(&mut nav, pose, 200, walker);
    assert_eq!(outputs[..arrives], quiet[..arrives], "the same run until the walker comes");
    assert!(phases(&outputs[first..arrives]).iter().all(|(p, _)| *p == Phase::Rotate));
    assert!(
        outputs[arrives..leaves].iter().all(|o| o.mode() != Mode::Recover),
        "recovering with a walker close: {:?}",
        runs(&outputs[arrives..leaves])
    );
    let again = arrives
        + outputs[arrives..].iter().position(|o| o.mode() == Mode::Recover).expect("it recovers again");
    assert!(again >= leaves, "recovered again at step {again}, the walker left at {leaves}");
    let len = outputs[again..].iter().take_while(|o| o.mode() == Mode::Recover).count();
    let seen: Vec<Phase> = phases(&outputs[again..again + len]).into_iter().map(|(p, _)| p).collect();
    assert_eq!(seen, vec![Phase::Rotate, Phase::BackOff], "the interrupted recovery starts over");
}

#[test]
fn no_recovery_starts_while_a_moving_obstacle_is_close() {
    let pose = Pose::new(1.0, 1.0, 0.0);
    // A walker pacing back and forth 0.6 m beside the held robot, 0.3 m/s.
    let walker = |k: usize| {
        let t = k as Real * DT;
        let phase = (t / 2.0).fract();
        let along = if phase < 0.5 { phase } else { 1.0 - phase } * 0.6;
        vec![TrackObservation {
            id: "walker".into(),
            position: Point2::new(0.7 + along, 1.75),
            radius_m: 0.25,
            velocity: Some(Vector2::new(if phase < 0.5 { 0.3 } else { -0.3 }, 0.0)),
        }]
    };
    let mut nav = navigator(pose);
    let crowded = held(&mut nav, pose, 250, walker);
    // It tracks all along (the walker neither crosses nor leads), so only the closeness
    // rule keeps the stuck robot from recovering.
    assert!(crowded.iter().all(|o| o.mode() == Mode::Track), "{:?}", runs(&crowded));
    assert!(crowded.iter().all(|o| o.mode() != Mode::Recover), "{:?}", runs(&crowded));
    // The same robot without the walker: the control, it does recover.
    let mut nav = navigator(pose);
    let alone = held(&mut nav, pose, 250, |_| Vec::new());
    assert!(alone.iter().any(|o| o.mode() == Mode::Recover));
}

#[test]
fn a_robot_held_while_turning_onto_its_path_recovers_too() {
    // Facing away from the path: it turns on the spot first, but it is held and never turns.
    let pose = Pose::new(1.0, 1.0, std::f64::consts::PI);
    let mut nav = navigator(pose);
    let outputs = held(&mut nav, pose, 300, |_| Vec::new());
    assert_eq!(outputs[0].behaviour, Behaviour::Aligning, "it starts by turning on the spot");
    assert!(outputs[0].command.v_mps.abs() < 1e-9 && outputs[0].command.w_radps.abs() > 1e-3);
    // Turning counts as progress for one stuck window, then stuck detection takes over.
    let first =
        outputs.iter().position(|o| o.mode() == Mode::Recover).expect("a robot held while turning recovers");
    let window = NavigatorConfig::default().recovery.stuck_window_s;
    assert!((first as Real * DT) < 2.0 * window + 1.0, "recovery began only at step {first}");
}

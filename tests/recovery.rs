//! The navigator's recovery, step by step: a robot held in place (every observation the
//! same pose, whatever it commands) is stuck; it rotates towards its local goal, backs off
//! straight, replans, and after the last recovery reports `failed`; and it never starts a
//! recovery, which turns and backs up blind to moving obstacles, while one is close.

use std::sync::Arc;

use fusion_nav::geom::{Point2, Pose, Real, Vector2};
use fusion_nav::local::{
    Controller, Goal, Mode, Navigator, NavigatorConfig, Observation, StepOutput, TrackObservation,
};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::PlanningMap;

const DT: Real = 0.1;

fn navigator(start: Pose) -> Navigator {
    let map = Arc::new(PlanningMap::new(OccupancyGrid::free(100, 100, 0.1, Point2::origin())));
    let goal = Goal { position: Point2::new(9.0, 1.0), theta: None };
    Navigator::new(map, start, goal, NavigatorConfig::default()).expect("a path on an open floor")
}

/// Steps a robot held at `pose` for `steps` periods; `tracks(k)` is what it senses at step k.
fn held(
    nav: &mut Navigator,
    pose: Pose,
    steps: usize,
    tracks: impl Fn(usize) -> Vec<TrackObservation>,
) -> Vec<StepOutput> {
    (0..steps)
        .map(|k| nav.step(&Observation { dt_s: DT, pose, tracks: tracks(k), ..Observation::default() }))
        .collect()
}

/// The runs of equal modes: (mode, first step, length).
fn runs(outputs: &[StepOutput]) -> Vec<(Mode, usize, usize)> {
    let mut runs: Vec<(Mode, usize, usize)> = Vec::new();
    for (k, output) in outputs.iter().enumerate() {
        match runs.last_mut() {
            Some((mode, _, len)) if *mode == output.mode => *len += 1,
            _ => runs.push((output.mode, k, 1)),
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
    let first = outputs.iter().position(|o| o.mode == Mode::Recover).expect("a held robot recovers");
    // Stuck only after the stuck window without progress.
    assert!(first as Real * DT >= defaults.stuck_window_s - DT, "recovery began at step {first}");
    let recovering: Vec<&StepOutput> =
        outputs[first..].iter().take_while(|o| o.mode == Mode::Recover).collect();
    // First the rotation: on the spot, towards the goal (counter-clockwise or clockwise, but
    // turning), for at most rotate_s (the pose never turns, so all of it).
    let rotating = recovering.iter().take_while(|o| o.command.v_mps.abs() < 1e-9).count();
    assert!(
        rotating > 0 && recovering[..rotating].iter().all(|o| o.command.w_radps.abs() > 1e-3),
        "{rotating}"
    );
    assert!(rotating as Real * DT <= defaults.rotate_s + 2.0 * DT, "rotated {rotating} steps");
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
    assert_ne!(after.mode, Mode::Recover);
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
    let failed = outputs.iter().position(|o| o.mode == Mode::Failed).expect("it gives up");
    assert!(outputs[failed..].iter().all(|o| o.mode == Mode::Failed), "failed is final");
    assert!(outputs[failed..].iter().all(|o| o.command.v_mps.abs() < 0.06), "it brakes to a stand");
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
    assert!(crowded.iter().all(|o| o.mode == Mode::Track), "{:?}", runs(&crowded));
    assert!(crowded.iter().all(|o| o.mode != Mode::Recover), "{:?}", runs(&crowded));
    // The same robot without the walker: the control, it does recover.
    let mut nav = navigator(pose);
    let alone = held(&mut nav, pose, 250, |_| Vec::new());
    assert!(alone.iter().any(|o| o.mode == Mode::Recover));
}

#[test]
fn a_robot_held_while_turning_onto_its_path_recovers_too() {
    // Facing away from the path: it turns on the spot first, but it is held and never turns.
    let pose = Pose::new(1.0, 1.0, std::f64::consts::PI);
    let mut nav = navigator(pose);
    let outputs = held(&mut nav, pose, 300, |_| Vec::new());
    assert_eq!(outputs[0].mode, Mode::Track, "it starts by turning on the spot");
    assert!(outputs[0].command.v_mps.abs() < 1e-9 && outputs[0].command.w_radps.abs() > 1e-3);
    // Turning counts as progress for one stuck window, then stuck detection takes over.
    let first =
        outputs.iter().position(|o| o.mode == Mode::Recover).expect("a robot held while turning recovers");
    let window = NavigatorConfig::default().recovery.stuck_window_s;
    assert!((first as Real * DT) < 2.0 * window + 1.0, "recovery began only at step {first}");
}

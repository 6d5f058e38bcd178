//! Fleets in the simulator: robots that see each other through the shared fleet state meet
//! head-on in a corridor, cross at a junction and share a warehouse with walkers.

use std::sync::Arc;

use fusion_nav::fleet::{Fleet, obstacle_window};
use fusion_nav::geom::{Point2, Pose, Real};
use fusion_nav::local::{Controller, Goal, Navigator, NavigatorConfig, Observation, PlanOutcome, Step};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::PlanningMap;
use fusion_nav::sim::{FleetOutcome, Sharing, fleet_scenario, run_fleet};

fn run(name: &str, robots: usize, seed: u64, sharing: Sharing) -> FleetOutcome {
    let world = fleet_scenario(name, Some(robots), seed).expect("a fleet scenario");
    let config = NavigatorConfig { robot: world.world.robot, ..NavigatorConfig::default() };
    run_fleet(&world, config, sharing).expect("every robot has a first plan")
}

fn report(name: &str, o: &FleetOutcome) -> String {
    let robots: Vec<String> = o
        .robots
        .iter()
        .map(|r| format!("{} {:?} {:.1} s deadlocked {}", r.id, r.end, r.time_s, r.deadlocked))
        .collect();
    format!(
        "{name}: contacts robot {} walker {} static {}, min gap {:.2} m, deadlocks {}: {}",
        o.robot_contacts,
        o.walker_contacts,
        o.static_contacts,
        o.min_robot_gap_m,
        o.deadlocks,
        robots.join(", ")
    )
}

#[test]
fn small_fleets_meet_head_on_and_cross_without_contact_or_deadlock() {
    for name in ["fleet-corridor", "fleet-crossing"] {
        for robots in [2, 4] {
            let o = run(name, robots, 0, Sharing::Fleet);
            assert_eq!((o.robot_contacts, o.static_contacts, o.deadlocks), (0, 0, 0), "{}", report(name, &o));
            assert_eq!(o.arrivals, robots, "{}", report(name, &o));
            assert!(o.min_robot_gap_m > 0.2, "{}", report(name, &o));
        }
    }
}

#[test]
fn robots_never_touch_each_other_and_share_the_floor_better_than_guessing() {
    // Seeded batches of every scenario: through the fleet no two robots ever touch, and
    // there are fewer deadlocks than when each robot only senses the others as tracks.
    let mut batch: Vec<(&str, usize, u64)> = (0..12).map(|seed| ("fleet-random", 6, seed)).collect();
    batch.extend([("fleet-corridor", 6, 0), ("fleet-crossing", 6, 0), ("fleet-crossing", 8, 0)]);
    let (mut deadlocks_fleet, mut deadlocks_tracks) = (0, 0);
    for &(name, robots, seed) in &batch {
        let fleet = run(name, robots, seed, Sharing::Fleet);
        assert_eq!(
            (fleet.robot_contacts, fleet.static_contacts),
            (0, 0),
            "seed {seed}: {}",
            report(name, &fleet)
        );
        deadlocks_fleet += fleet.deadlocks;
        deadlocks_tracks += run(name, robots, seed, Sharing::Tracks).deadlocks;
    }
    assert!(
        deadlocks_fleet < deadlocks_tracks,
        "deadlocks: fleet {deadlocks_fleet}, tracks {deadlocks_tracks}"
    );
}

#[test]
fn a_fleet_run_is_deterministic() {
    let a = run("fleet-random", 6, 4, Sharing::Fleet);
    let b = run("fleet-random", 6, 4, Sharing::Fleet);
    assert_eq!(a, b);
}

/// The smallest distance from the polyline `path` (sampled every 2 cm) to any of `points`.
fn clearance(path: &[Point2], points: &[Point2]) -> Real {
    let mut closest = Real::INFINITY;
    for w in path.windows(2) {
        let n = ((w[1] - w[0]).norm() / 0.02).ceil().max(1.0) as usize;
        for i in 0..=n {
            let q = w[0] + (w[1] - w[0]) * (i as Real / n as Real);
            closest = points.iter().map(|p| (p - q).norm()).fold(closest, Real::min);
        }
    }
    closest
}

#[test]
fn a_pallet_one_robot_senses_makes_another_replan_around_it_before_it_can_sense_it() {
    // An open floor 20 m x 5 m at 5 cm. Robot B drives along y = 2.5 from x = 5; a pallet
    // stands across its path at x = 11.8, 6.8 m ahead (beyond a 5 m lidar). Robot A, passing
    // beside the pallet, senses its face.
    let map = Arc::new(PlanningMap::new(OccupancyGrid::free(400, 100, 0.05, Point2::origin())));
    let config = NavigatorConfig::default();
    let goal = |x, y| Goal { position: Point2::new(x, y), theta: None };
    let mut a = Navigator::new(map.clone(), Pose::new(10.0, 4.5, 0.0), goal(18.0, 4.5), config).unwrap();
    let b_start = Pose::new(5.0, 2.5, 0.0);
    let new_b = || Navigator::new(map.clone(), b_start, goal(19.0, 2.5), config).unwrap();
    let pallet: Vec<Point2> = (0..=10).map(|i| Point2::new(11.8, 2.0 + 0.1 * i as Real)).collect();
    let seen_by_a = Observation {
        dt_s: 0.1,
        pose: Pose::new(10.0, 4.5, 0.0),
        points: pallet.clone(),
        ..Observation::default()
    };
    let sensed = a.step_inline(&seen_by_a).sensed;
    assert!(!sensed.marked.is_empty(), "A remembers the pallet: {sensed:?}");
    let mut fleet = Fleet::new();
    fleet.sense(&sensed, 0.1);

    let (near, range) = obstacle_window(map.grid(), b_start.position());
    let blind = Observation { dt_s: 0.1, pose: b_start, ..Observation::default() };
    let shared = Observation { obstacles: fleet.obstacles_near(near, range, 0.2), ..blind.clone() };
    assert!(!shared.obstacles.is_empty(), "B is given the pallet's cells");

    // Without sharing B sees nothing and drives on.
    let mut alone = new_b();
    assert!(matches!(alone.step(&blind), Step::Command(_)), "no replan without sharing");
    // With sharing it replans at once, around the pallet.
    let mut b = new_b();
    let Step::Plan(request) = b.step(&shared) else { panic!("B does not replan around the shared pallet") };
    let Step::Command(output) = b.resume(&shared, PlanOutcome::Planned(request.run())) else {
        panic!("one replan")
    };
    let path = output.replanned.expect("a new path");
    let radius = config.robot.radius_m;
    assert!(
        clearance(&path, &pallet) > radius,
        "the new path keeps clear: {:.2} m",
        clearance(&path, &pallet)
    );
    assert!(clearance(alone.global_path(), &pallet) < radius, "the old one ran through it");
}

fn fusion_nav(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_fusion-nav")).args(args).output().expect("the binary runs")
}

#[test]
fn the_sim_command_runs_a_fleet_and_draws_it() {
    let dir = std::env::temp_dir().join(format!("fusion-nav-fleet-{}", std::process::id()));
    let out = fusion_nav(&[
        "sim",
        "--scenario",
        "fleet-crossing",
        "--robots",
        "2",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(
        (v["scenario"].as_str(), v["robots"].as_u64(), v["sharing"].as_str()),
        (Some("fleet-crossing"), Some(2), Some("fleet"))
    );
    assert_eq!(
        (v["arrivals"].as_u64(), v["deadlocks"].as_u64(), v["robot_contacts"].as_u64()),
        (Some(2), Some(0), Some(0))
    );
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.iter().map(|r| r["id"].as_str().unwrap()).collect::<Vec<_>>(), ["r1", "r2"]);
    assert!(runs.iter().all(|r| r["reached"] == true && r["path_length_m"].as_f64().unwrap() > 17.0));
    let svg = std::fs::read_to_string(dir.join("fleet-crossing-fleet.svg")).expect("the picture");
    assert!(svg.contains("r1") && svg.contains("r2") && svg.contains("2 arrived"));
    std::fs::remove_dir_all(&dir).unwrap();

    for (args, message) in [
        (vec!["sim", "--scenario", "fleet-random", "--robots", "17"], "--robots must be 1 to 16, got 17"),
        (vec!["sim", "--scenario", "fleet-nowhere"], "unknown fleet scenario `fleet-nowhere`"),
        (vec!["sim", "--scenario", "head-on", "--robots", "2"], "--robots is for the fleet scenarios"),
    ] {
        let out = fusion_nav(&args);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
}

//! Fleets in the simulator: robots that see each other through the shared fleet state meet
//! head-on in a corridor, cross at a junction and share a warehouse with walkers.

use fusion_nav::local::NavigatorConfig;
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

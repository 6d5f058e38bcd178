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

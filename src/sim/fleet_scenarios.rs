//! The fleet scenarios of `fusion-nav sim` ([`fleet_scenario`]): robots that meet head-on
//! in a corridor, cross at a junction, and share a warehouse floor with walkers.
//!
//! Every robot is the default one (radius 0.2 m, 0.5 m/s) with priority 0 (the right of
//! way then falls to the smaller id), a 0.1 s control period and the scenarios' lidar.
//!
//! | name | floor | robots (default count) | walkers |
//! |---|---|---|---|
//! | `fleet-corridor` | corridor 30 x 2.6 m (free), walls 0.5 m | half from each end, meeting head-on in pairs, in two lanes (4) | 1 walking the corridor at 0.3 m/s |
//! | `fleet-crossing` | two 3 m corridors crossing in a 20 x 20 m room | from each arm to the opposite one, queued 2 m apart on each arm (4) | none |
//! | `fleet-random` | the `random` worlds' warehouse | random starts and goals, >= 8 m apart, starts and goals >= 1.5 m from each other (6) | 2 random walkers |

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fleet::{FleetRobot, FleetWorld};
use super::scenario::{WalkerRules, fill_box, place_walkers, room, walker, warehouse_grid, world};
use super::world::PathEnd;
use crate::geom::{Point2, Pose, Real};
use crate::local::Goal;

/// The fleet scenario names [`fleet_scenario`] knows.
pub const FLEET_SCENARIOS: [&str; 3] = ["fleet-corridor", "fleet-crossing", "fleet-random"];

/// The most robots a fleet scenario takes.
pub const MAX_FLEET_ROBOTS: usize = 16;

/// The fleet scenario `name` with `robots` robots (`None`: its default count), drawn from
/// `seed` where it is random; `None` for an unknown name. `robots` is clamped to
/// 1..=[`MAX_FLEET_ROBOTS`].
pub fn fleet_scenario(name: &str, robots: Option<usize>, seed: u64) -> Option<FleetWorld> {
    let n = |default: usize| robots.unwrap_or(default).clamp(1, MAX_FLEET_ROBOTS);
    match name {
        "fleet-corridor" => Some(corridor(n(4))),
        "fleet-crossing" => Some(crossing(n(4))),
        "fleet-random" => Some(random(n(6), seed)),
        _ => None,
    }
}

fn robot(i: usize, start: Pose, goal: Point2) -> FleetRobot {
    FleetRobot { id: format!("r{}", i + 1), start, goal: Goal { position: goal, theta: None }, priority: 0 }
}

/// `fleet-corridor`: robot i starts at the left end (even i) heading right, or the right
/// end (odd i) heading left, in the lane `y = +-0.55` of its pair (the two of a pair meet
/// head-on), each pair 1.5 m nearer the middle than the last, and drives to the other end;
/// the robots of one end keep their order, so none stops in the way of one behind it.
fn corridor(n: usize) -> FleetWorld {
    let grid = room(Point2::new(-0.5, -1.8), Point2::new(30.5, 1.8), 0.1, 0.5);
    let mut w = world("fleet-corridor", grid, Pose::new(1.0, 0.0, 0.0), Point2::new(29.0, 0.0));
    w.dynamic = vec![walker("walker", &[(8.0, -0.7), (22.0, -0.7)], 0.3, 0.0, PathEnd::Reverse)];
    w.max_time_s = 240.0;
    let last = 1.5 * ((n - 1) / 2) as Real;
    let robots = (0..n)
        .map(|i| {
            let ahead = 1.5 * (i / 2) as Real;
            let lane = if (i / 2) % 2 == 0 { 0.55 } else { -0.55 };
            let (start, goal) = (1.0 + ahead, 29.0 - (last - ahead));
            if i % 2 == 0 {
                robot(i, Pose::new(start, lane, 0.0), Point2::new(goal, lane))
            } else {
                robot(i, Pose::new(30.0 - start, lane, std::f64::consts::PI), Point2::new(30.0 - goal, lane))
            }
        })
        .collect();
    FleetWorld { world: w, robots }
}

/// `fleet-crossing`: a 20 x 20 m room whose four corners are blocks, leaving two corridors
/// 3 m wide that cross at (10, 10). Robot i comes from arm i % 4 (west, south, east, north)
/// in its right-hand lane and drives to the opposite arm's end; the robots of one arm queue
/// 2 m apart and keep their order, so none stops in the way of one behind it.
fn crossing(n: usize) -> FleetWorld {
    let mut grid = room(Point2::origin(), Point2::new(20.0, 20.0), 0.1, 0.3);
    let blocks = [
        ((0.0, 0.0), (8.5, 8.5)),
        ((11.5, 0.0), (20.0, 8.5)),
        ((0.0, 11.5), (8.5, 20.0)),
        ((11.5, 11.5), (20.0, 20.0)),
    ];
    for (lo, hi) in blocks {
        fill_box(&mut grid, Point2::new(lo.0, lo.1), Point2::new(hi.0, hi.1));
    }
    let mut w = world("fleet-crossing", grid, Pose::new(1.0, 10.0, 0.0), Point2::new(19.0, 10.0));
    w.max_time_s = 240.0;
    let half = std::f64::consts::FRAC_PI_2;
    let last = 2.0 * ((n - 1) / 4) as Real;
    let robots = (0..n)
        .map(|i| {
            let ahead = 2.0 * (i / 4) as Real;
            let (from, to) = (1.0 + ahead, 19.0 - (last - ahead));
            let (s, g, theta) = match i % 4 {
                0 => ((from, 10.6), (to, 10.6), 0.0),
                1 => ((9.4, from), (9.4, to), half),
                2 => ((20.0 - from, 9.4), (20.0 - to, 9.4), 2.0 * half),
                _ => ((10.6, 20.0 - from), (10.6, 20.0 - to), -half),
            };
            robot(i, Pose::new(s.0, s.1, theta), Point2::new(g.0, g.1))
        })
        .collect();
    FleetWorld { world: w, robots }
}

/// `fleet-random`: the warehouse of the `random` worlds, starts and goals drawn from `seed`
/// on free space with 0.6 m clearance, each start >= 8 m from its goal and >= 1.5 m from the
/// other starts (goals alike), and 2 walkers.
fn random(n: usize, seed: u64) -> FleetWorld {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let grid = warehouse_grid();
    let (lo, hi) = grid.bounds();
    let mut w = world("fleet-random", grid, Pose::new(1.0, 1.0, 0.0), Point2::new(2.0, 2.0));
    w.max_time_s = 240.0;
    let clearance = w.map.clearance(false);
    let draw = |rng: &mut ChaCha8Rng, taken: &[Point2]| {
        for _ in 0..10_000 {
            let p = Point2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
            if clearance.clearance_at(p) >= 0.6 && taken.iter().all(|q| (p - q).norm() >= 1.5) {
                return Some(p);
            }
        }
        None
    };
    let (mut starts, mut goals) = (Vec::new(), Vec::new());
    let mut robots = Vec::new();
    while robots.len() < n {
        let (Some(s), Some(g)) = (draw(&mut rng, &starts), draw(&mut rng, &goals)) else { break };
        if (s - g).norm() < 8.0 {
            continue;
        }
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        starts.push(s);
        goals.push(g);
        robots.push(robot(robots.len(), Pose::new(s.x, s.y, theta), g));
    }
    let (first_start, first_goal) = (starts.first().copied(), goals.first().copied());
    if let (Some(s), Some(g)) = (first_start, first_goal) {
        w.dynamic = place_walkers(&mut rng, &w.map, WalkerRules::RANDOM, 2, 2_000, s, g);
    }
    FleetWorld { world: w, robots }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fleet_scenario_puts_its_robots_on_free_space_apart() {
        for name in FLEET_SCENARIOS {
            for robots in [1, 4, 9] {
                let fw = fleet_scenario(name, Some(robots), 3).unwrap();
                assert_eq!(fw.robots.len(), robots, "{name}");
                let clearance = fw.world.map.clearance(false);
                for r in &fw.robots {
                    for p in [r.start.position(), r.goal.position] {
                        assert!(clearance.clearance_at(p) >= 0.4, "{name}: {} at {p:?}", r.id);
                    }
                }
                for (i, a) in fw.robots.iter().enumerate() {
                    for b in &fw.robots[i + 1..] {
                        assert!(
                            (a.start.position() - b.start.position()).norm() >= 1.0,
                            "{name}: {} {}",
                            a.id,
                            b.id
                        );
                    }
                }
            }
        }
        assert!(fleet_scenario("fleet-nowhere", None, 0).is_none());
        assert_eq!(fleet_scenario("fleet-corridor", Some(99), 0).unwrap().robots.len(), MAX_FLEET_ROBOTS);
    }
}

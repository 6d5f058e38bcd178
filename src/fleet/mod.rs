//! Robots on one map as a fleet: each announces where it is and what it has chosen to do
//! ([`Announcement`]), and each sees the others as cooperative peers ([`Fleet::peers_of`])
//! with the right of way between them settled by one rule ([`has_right_of_way`]) and
//! waiting cycles broken by one robot ([`Fleet::cycle_breakers`]). The robots also share
//! what they sense off the map: one layer of remembered obstacles ([`ObstacleLayer`]) that
//! each robot's sensing marks and clears ([`Fleet::sense`]) and each sees near itself
//! ([`Fleet::obstacles_near`]), so a pallet one robot finds makes the others replan.
//!
//! This is the state the simulator's fleet scenarios and the service's sessions share, so
//! both run the same rules. It is pure data: the service keeps one [`Fleet`] per map behind
//! its own interface and lock, the simulator steps its robots in a fixed order.

use std::collections::BTreeMap;

use crate::geom::{Point2, Pose, Real};
use crate::local::{Mode, Peer, VelocityCommand};
use crate::map::{Cell, DEFAULT_OBSTACLE_TTL_S, ObstacleLayer, OccupancyGrid, SensedCells};

/// A robot sees at most this many peers, the nearest (the cost of a control step grows with
/// the robots it weighs; 16 is a crowd around one robot).
pub const MAX_PEERS: usize = 16;

/// A robot is given the fleet's remembered obstacles within this of itself along both axes
/// (more than [`crate::local::ReplanParams::obstacle_horizon_m`]'s default, so the path
/// within that horizon is covered), metres.
pub const OBSTACLE_RANGE_M: Real = 10.0;

/// The cell of `here` on `grid` and [`OBSTACLE_RANGE_M`] in cells: the window of
/// [`Fleet::obstacles_near`] a robot at `here` is given.
pub fn obstacle_window(grid: &OccupancyGrid, here: Point2) -> (Cell, i32) {
    let range = (OBSTACLE_RANGE_M / grid.resolution_m()).ceil().min(i32::MAX as Real) as i32;
    (grid.world_to_cell(here), range)
}

/// What one robot tells the others on its map after each control step.
#[derive(Clone, Debug, PartialEq)]
pub struct Announcement {
    /// The robot's id, unique on its map (the service uses the session id).
    pub id: String,
    /// Its pose.
    pub pose: Pose,
    /// The command it has chosen: its trajectory over the horizon is this arc from `pose`.
    pub command: VelocityCommand,
    /// Its radius, metres.
    pub radius_m: Real,
    /// Its right-of-way priority: a higher one goes first.
    pub priority: i32,
    /// What it is doing.
    pub mode: Mode,
    /// The robot it waits for, when it waits for one.
    pub waiting_for: Option<String>,
    /// Its goal.
    pub goal: Point2,
}

/// Whether robot `a` has the right of way over robot `b`: the higher priority, then on a
/// tie the smaller id (ids are unique on a map, so exactly one of the two has it).
pub fn has_right_of_way(a: (&str, i32), b: (&str, i32)) -> bool {
    (a.1, std::cmp::Reverse(a.0)) > (b.1, std::cmp::Reverse(b.0))
}

/// The robots on one map, by id, and the obstacles off the map they remember together.
#[derive(Clone, Debug)]
pub struct Fleet {
    members: BTreeMap<String, Announcement>,
    obstacles: ObstacleLayer,
    obstacle_ttl_s: Real,
    /// When the layer last forgot its stale cells, seconds.
    decayed_s: Real,
}

/// The fleet's layer forgets its stale cells at most this often (they are not given out
/// once stale anyway; this bounds the cost of many robots sensing), seconds.
const DECAY_PERIOD_S: Real = 1.0;

impl Default for Fleet {
    fn default() -> Self {
        Self::with_obstacle_ttl(DEFAULT_OBSTACLE_TTL_S)
    }
}

impl Fleet {
    /// An empty fleet whose remembered obstacles last [`DEFAULT_OBSTACLE_TTL_S`] unseen.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty fleet whose remembered obstacles last `ttl_s` unseen, seconds.
    pub fn with_obstacle_ttl(ttl_s: Real) -> Self {
        Self {
            members: BTreeMap::new(),
            obstacles: ObstacleLayer::default(),
            obstacle_ttl_s: ttl_s,
            decayed_s: Real::NEG_INFINITY,
        }
    }

    /// Does what one robot's sensing at `now_s` did ([`crate::local::StepOutput::sensed`]):
    /// clears the cells its rays saw through, marks those its points landed on, and
    /// forgets the cells unseen for longer than the time to live (at most once a second).
    /// Robots' steps apply in the order they arrive; the layer keeps at most
    /// [`crate::map::MAX_OBSTACLE_CELLS`], the longest unseen going first.
    pub fn sense(&mut self, sensed: &SensedCells, now_s: Real) {
        self.obstacles.apply(sensed, now_s);
        if now_s - self.decayed_s >= DECAY_PERIOD_S {
            self.obstacles.decay(now_s, self.obstacle_ttl_s);
            self.decayed_s = now_s;
        }
    }

    /// The remembered obstacle cells within `range` cells of `near` along both axes that
    /// are not stale at `now_s` (seen within the time to live), in cell order
    /// ([`crate::local::Observation::obstacles`]).
    pub fn obstacles_near(&self, near: Cell, range: i32, now_s: Real) -> Vec<Cell> {
        self.obstacles.near(near, range, now_s - self.obstacle_ttl_s)
    }

    /// Records a robot's announcement (replacing its last one).
    pub fn announce(&mut self, announcement: Announcement) {
        self.members.insert(announcement.id.clone(), announcement);
    }

    /// Removes a robot (its session ended).
    pub fn leave(&mut self, id: &str) -> Option<Announcement> {
        self.members.remove(id)
    }

    /// The robots, by id.
    pub fn members(&self) -> impl Iterator<Item = &Announcement> {
        self.members.values()
    }

    /// How many robots there are.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The other robots within `range_m` of `here` (at most the [`MAX_PEERS`] nearest) as
    /// robot `id` (of priority `priority`) sees them, in id order, each with whether `id` has
    /// the right of way over it, and whether `id` breaks a waiting cycle it is in by treating
    /// it as an obstacle ([`Self::cycle_breakers`]). Cost: one pass over the fleet, and the
    /// cycle search.
    pub fn peers_of(&self, id: &str, priority: i32, here: Point2, range_m: Real) -> Vec<Peer> {
        let breaking = self.cycle_breakers();
        let cycle = breaking.iter().find(|(breaker, _)| breaker == id).map(|(_, cycle)| cycle);
        let gap = |a: &Announcement| (a.pose.position() - here).norm() - a.radius_m;
        let mut near: Vec<&Announcement> =
            self.members.values().filter(|a| a.id != id && gap(a) <= range_m).collect();
        if near.len() > MAX_PEERS {
            near.sort_by(|a, b| gap(a).total_cmp(&gap(b)).then_with(|| a.id.cmp(&b.id)));
            near.truncate(MAX_PEERS);
            near.sort_by(|a, b| a.id.cmp(&b.id));
        }
        near.into_iter()
            .map(|a| Peer {
                id: a.id.clone(),
                pose: a.pose,
                command: a.command,
                radius_m: a.radius_m,
                right_of_way: has_right_of_way((id, priority), (&a.id, a.priority)),
                obstacle: cycle.is_some_and(|c| c.contains(&a.id)),
            })
            .collect()
    }

    /// The waiting cycles (each robot of one waits for the next, the last for the first),
    /// each with the robot that breaks it: the one without the right of way over any other
    /// of the cycle. Robots that only wait into a cycle are not in it. Cost: a walk along
    /// the waits from each robot, O(robots x longest chain).
    pub fn cycle_breakers(&self) -> Vec<(String, Vec<String>)> {
        let mut found: Vec<(String, Vec<String>)> = Vec::new();
        for start in self.members.keys() {
            let mut chain: Vec<&str> = vec![start];
            let mut at = start.as_str();
            while let Some(next) = self.members.get(at).and_then(|a| a.waiting_for.as_deref()) {
                if !self.members.contains_key(next) {
                    break;
                }
                if let Some(i) = chain.iter().position(|&c| c == next) {
                    let cycle: Vec<String> = chain[i..].iter().map(|s| s.to_string()).collect();
                    // Each cycle once: found from its smallest id.
                    if cycle.iter().min().is_some_and(|m| m == start) {
                        let breaker = self.lowest(&cycle);
                        found.push((breaker, cycle));
                    }
                    break;
                }
                chain.push(next);
                at = next;
            }
        }
        found
    }

    /// The robot of `ids` that has the right of way over none of the others.
    fn lowest(&self, ids: &[String]) -> String {
        let priority = |id: &str| self.members.get(id).map_or(0, |a| a.priority);
        let mut lowest = ids.first().map_or("", String::as_str);
        for id in ids {
            if has_right_of_way((lowest, priority(lowest)), (id, priority(id))) {
                lowest = id;
            }
        }
        lowest.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(id: &str, priority: i32, waiting_for: Option<&str>) -> Announcement {
        Announcement {
            id: id.into(),
            pose: Pose::new(0.0, 0.0, 0.0),
            command: VelocityCommand::default(),
            radius_m: 0.2,
            priority,
            mode: if waiting_for.is_some() { Mode::Wait } else { Mode::Track },
            waiting_for: waiting_for.map(Into::into),
            goal: Point2::origin(),
        }
    }

    #[test]
    fn the_right_of_way_goes_to_the_higher_priority_then_the_smaller_id() {
        assert!(has_right_of_way(("b", 2), ("a", 1)));
        assert!(!has_right_of_way(("a", 1), ("b", 2)));
        assert!(has_right_of_way(("a", 0), ("b", 0)));
        assert!(!has_right_of_way(("b", 0), ("a", 0)));
        assert!(!has_right_of_way(("a", 0), ("a", 0)), "never over itself");
    }

    #[test]
    fn each_robot_sees_the_others_with_the_right_of_way_from_its_side() {
        let mut fleet = Fleet::new();
        for (id, p) in [("r1", 0), ("r2", 0), ("r3", 5)] {
            fleet.announce(robot(id, p, None));
        }
        let seen = |fleet: &Fleet, id: &str, p: i32| -> Vec<(String, bool)> {
            fleet
                .peers_of(id, p, Point2::origin(), 10.0)
                .into_iter()
                .map(|peer| (peer.id, peer.right_of_way))
                .collect()
        };
        assert_eq!(seen(&fleet, "r1", 0), [("r2".into(), true), ("r3".into(), false)]);
        assert_eq!(seen(&fleet, "r2", 0), [("r1".into(), false), ("r3".into(), false)]);
        assert_eq!(seen(&fleet, "r3", 5), [("r1".into(), true), ("r2".into(), true)]);
        fleet.leave("r2");
        assert_eq!(seen(&fleet, "r1", 0), [("r3".into(), false)]);
        let mut far = robot("r4", 0, None);
        far.pose = Pose::new(50.0, 0.0, 0.0);
        fleet.announce(far);
        assert_eq!(seen(&fleet, "r1", 0), [("r3".into(), false)], "out of range");
        let mut crowd = Fleet::new();
        for i in 0..40 {
            let mut r = robot(&format!("c{i:02}"), 0, None);
            r.pose = Pose::new(0.1 * i as Real, 0.0, 0.0);
            crowd.announce(r);
        }
        let nearest: Vec<String> =
            crowd.peers_of("c00", 0, Point2::origin(), 10.0).into_iter().map(|p| p.id).collect();
        let expected: Vec<String> = (1..=MAX_PEERS).map(|i| format!("c{i:02}")).collect();
        assert_eq!(nearest, expected, "the nearest, in id order");
    }

    #[test]
    fn a_waiting_cycle_is_broken_by_its_lowest_robot_and_only_it() {
        let mut fleet = Fleet::new();
        // r1 -> r2 -> r3 -> r1 is a cycle; r4 waits into it; r5 waits for one who left.
        fleet.announce(robot("r1", 1, Some("r2")));
        fleet.announce(robot("r2", 0, Some("r3")));
        fleet.announce(robot("r3", 0, Some("r1")));
        fleet.announce(robot("r4", -1, Some("r1")));
        fleet.announce(robot("r5", 0, Some("gone")));
        let cycles = fleet.cycle_breakers();
        assert_eq!(cycles, [("r3".to_string(), vec!["r1".to_string(), "r2".into(), "r3".into()])]);
        let obstacles = |id: &str, p: i32| -> Vec<String> {
            fleet
                .peers_of(id, p, Point2::origin(), 10.0)
                .into_iter()
                .filter(|peer| peer.obstacle)
                .map(|peer| peer.id)
                .collect()
        };
        assert_eq!(obstacles("r3", 0), ["r1", "r2"], "the breaker treats the cycle as obstacles");
        assert!(obstacles("r1", 1).is_empty() && obstacles("r4", -1).is_empty());
        fleet.announce(robot("r3", 0, None));
        assert!(fleet.cycle_breakers().is_empty(), "no cycle once one stops waiting");
    }

    #[test]
    fn obstacles_one_robot_senses_are_seen_by_all_until_seen_through_or_stale() {
        let mut fleet = Fleet::with_obstacle_ttl(10.0);
        let pallet = [Cell::new(50, 50), Cell::new(51, 50)];
        fleet.sense(&SensedCells { marked: pallet.to_vec(), cleared: vec![] }, 1.0);
        assert_eq!(fleet.obstacles_near(Cell::new(40, 50), 20, 2.0), pallet);
        assert!(fleet.obstacles_near(Cell::new(0, 0), 20, 2.0).is_empty(), "out of range");
        fleet.sense(&SensedCells { marked: vec![], cleared: vec![Cell::new(50, 50)] }, 3.0);
        assert_eq!(fleet.obstacles_near(Cell::new(40, 50), 20, 3.0), [Cell::new(51, 50)]);
        assert_eq!(fleet.obstacles_near(Cell::new(40, 50), 20, 11.0), [Cell::new(51, 50)], "at the ttl");
        assert!(fleet.obstacles_near(Cell::new(40, 50), 20, 11.5).is_empty(), "stale");
    }

    #[test]
    fn two_robots_waiting_for_each_other_are_a_cycle() {
        let mut fleet = Fleet::new();
        fleet.announce(robot("a", 0, Some("b")));
        fleet.announce(robot("b", 0, Some("a")));
        assert_eq!(fleet.cycle_breakers(), [("b".to_string(), vec!["a".to_string(), "b".into()])]);
    }
}

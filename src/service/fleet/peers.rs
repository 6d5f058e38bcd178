//! The robots of each map as a fleet: every session announces its robot after each control
//! step and sees the others before the next ([`crate::fleet::Fleet`]).
//!
//! The fleet state of all maps is behind one interface ([`FleetBus`]) so that a message
//! broker can carry it between replicas later; [`LocalFleets`] keeps it in this process.
//! Each session holds a [`FleetMember`], which leaves the fleet when the session ends
//! however it ends. Locks are held for one map lookup and never across an await.
//!
//! The robots of a map also share the obstacles off the map they sense: each session's
//! step marks and clears the map's layer, and each sees the layer near its robot before its
//! next step. The layer's clock is this process's, in seconds since the [`LocalFleets`]
//! began; it outlives the robots (a map's fleet is dropped when its last robot leaves).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::fleet::{Announcement, Fleet, obstacle_window};
use crate::geom::{Point2, Pose, Real};
use crate::local::{Behaviour, Peer, StepOutput};
use crate::map::{Cell, DEFAULT_OBSTACLE_TTL_S, OccupancyGrid, SensedCells};

/// A session sees the robots whose surface is within this of its own centre, metres.
pub const PEER_RANGE_M: Real = 10.0;

/// Where the fleets of all maps live.
pub trait FleetBus: Send + Sync {
    /// Records robot `announcement.id`'s announcement on map `map_id`.
    fn announce(&self, map_id: &str, announcement: Announcement);
    /// The other robots of map `map_id` near `here` as robot `id` (of `priority`) sees them.
    fn peers_of(&self, map_id: &str, id: &str, priority: i32, here: Point2) -> Vec<Peer>;
    /// Robot `id` leaves map `map_id`'s fleet.
    fn leave(&self, map_id: &str, id: &str);
    /// Does what a robot's step sensed to map `map_id`'s remembered obstacles.
    fn sense(&self, map_id: &str, sensed: &SensedCells);
    /// Map `map_id`'s remembered obstacles within `range` cells of `near` along both axes.
    fn obstacles_near(&self, map_id: &str, near: Cell, range: i32) -> Vec<Cell>;
}

/// The fleets of this process, by map id.
#[derive(Debug)]
pub struct LocalFleets {
    maps: Mutex<HashMap<String, Fleet>>,
    obstacle_ttl_s: Real,
    started: Instant,
}

impl Default for LocalFleets {
    fn default() -> Self {
        Self::with_obstacle_ttl(DEFAULT_OBSTACLE_TTL_S)
    }
}

impl LocalFleets {
    /// No robot on any map; remembered obstacles last [`DEFAULT_OBSTACLE_TTL_S`] unseen.
    pub fn new() -> Self {
        Self::default()
    }

    /// No robot on any map; remembered obstacles last `ttl_s` unseen, seconds.
    pub fn with_obstacle_ttl(ttl_s: Real) -> Self {
        Self { maps: Mutex::new(HashMap::new()), obstacle_ttl_s: ttl_s, started: Instant::now() }
    }

    fn now_s(&self) -> Real {
        self.started.elapsed().as_secs_f64()
    }

    fn with<T>(&self, f: impl FnOnce(&mut HashMap<String, Fleet>) -> T) -> T {
        // A panic elsewhere while holding the lock leaves plain data: go on with it.
        let mut maps = self.maps.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut maps)
    }
}

impl FleetBus for LocalFleets {
    fn sense(&self, map_id: &str, sensed: &SensedCells) {
        let now = self.now_s();
        self.with(|maps| {
            if let Some(fleet) = maps.get_mut(map_id) {
                fleet.sense(sensed, now);
            }
        });
    }

    fn obstacles_near(&self, map_id: &str, near: Cell, range: i32) -> Vec<Cell> {
        let now = self.now_s();
        self.with(|maps| maps.get(map_id).map(|f| f.obstacles_near(near, range, now)).unwrap_or_default())
    }

    fn announce(&self, map_id: &str, announcement: Announcement) {
        let ttl = self.obstacle_ttl_s;
        self.with(|maps| {
            let fleet = maps.entry(map_id.to_string()).or_insert_with(|| Fleet::with_obstacle_ttl(ttl));
            fleet.announce(announcement)
        });
    }

    fn peers_of(&self, map_id: &str, id: &str, priority: i32, here: Point2) -> Vec<Peer> {
        self.with(|maps| {
            maps.get(map_id).map(|f| f.peers_of(id, priority, here, PEER_RANGE_M)).unwrap_or_default()
        })
    }

    fn leave(&self, map_id: &str, id: &str) {
        self.with(|maps| {
            if let Some(fleet) = maps.get_mut(map_id) {
                fleet.leave(id);
                if fleet.is_empty() {
                    maps.remove(map_id);
                }
            }
        });
    }
}

/// One session's place in its map's fleet; it leaves when dropped.
pub struct FleetMember {
    bus: Arc<dyn FleetBus>,
    map_id: String,
    id: String,
    priority: i32,
    radius_m: Real,
    goal: Point2,
}

impl FleetMember {
    /// Session `id`'s robot (of radius `radius_m`, right-of-way `priority`, going to `goal`)
    /// joins map `map_id`'s fleet, standing at `pose`.
    pub fn join(
        bus: Arc<dyn FleetBus>,
        map_id: &str,
        id: &str,
        (priority, radius_m): (i32, Real),
        pose: Pose,
        goal: Point2,
    ) -> Self {
        let member = Self { bus, map_id: map_id.to_string(), id: id.to_string(), priority, radius_m, goal };
        let standing = Announcement {
            id: member.id.clone(),
            pose,
            command: Default::default(),
            radius_m,
            priority,
            mode: Default::default(),
            waiting_for: None,
            goal,
        };
        member.bus.announce(&member.map_id, standing);
        member
    }

    /// The other robots near `pose`.
    pub fn peers(&self, pose: Pose) -> Vec<Peer> {
        self.bus.peers_of(&self.map_id, &self.id, self.priority, pose.position())
    }

    /// The obstacles off the map its fleet remembers near `here` on `grid` (the map's).
    pub fn obstacles(&self, grid: &OccupancyGrid, here: Point2) -> Vec<Cell> {
        let (near, range) = obstacle_window(grid, here);
        self.bus.obstacles_near(&self.map_id, near, range)
    }

    /// Announces the robot at `pose` after the step `output`, and shares what it sensed.
    pub fn announce(&self, pose: Pose, output: &StepOutput) {
        // Every step, empty or not: the fleet's layer decays as robots step.
        self.bus.sense(&self.map_id, &output.sensed);
        let waiting_for = match &output.behaviour {
            Behaviour::Waiting { track, .. } => track.clone(),
            _ => None,
        };
        self.bus.announce(
            &self.map_id,
            Announcement {
                id: self.id.clone(),
                pose,
                command: output.command,
                radius_m: self.radius_m,
                priority: self.priority,
                mode: output.mode(),
                waiting_for,
                goal: self.goal,
            },
        );
    }

    /// The goal changed.
    pub fn set_goal(&mut self, goal: Point2) {
        self.goal = goal;
    }
}

impl Drop for FleetMember {
    fn drop(&mut self) {
        self.bus.leave(&self.map_id, &self.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::VelocityCommand;

    #[test]
    fn members_see_each_other_on_their_map_only_and_leave_when_dropped() {
        let bus: Arc<dyn FleetBus> = Arc::new(LocalFleets::new());
        let at = |x: Real| Pose::new(x, 0.0, 0.0);
        let a = FleetMember::join(bus.clone(), "warehouse", "a", (0, 0.2), at(0.0), Point2::new(9.0, 0.0));
        let b = FleetMember::join(bus.clone(), "warehouse", "b", (5, 0.3), at(2.0), Point2::new(0.0, 0.0));
        let elsewhere = FleetMember::join(bus.clone(), "hall", "c", (0, 0.2), at(1.0), Point2::origin());
        let output = StepOutput {
            command: VelocityCommand { v_mps: 0.4, w_radps: 0.1 },
            behaviour: Behaviour::Waiting { track: Some("a".into()), since_s: 1.0 },
            local_goal: Point2::origin(),
            replanned: None,
            dwa: None,
            sensed: Default::default(),
        };
        b.announce(at(1.5), &output);
        let seen = a.peers(at(0.0));
        assert_eq!(seen.len(), 1, "{seen:?}");
        assert_eq!((seen[0].id.as_str(), seen[0].pose, seen[0].command), ("b", at(1.5), output.command));
        assert!(!seen[0].right_of_way, "b has the higher priority");
        assert!(a.peers(at(PEER_RANGE_M + 5.0)).is_empty(), "out of range");
        assert!(elsewhere.peers(at(1.0)).is_empty(), "another map");
        drop(b);
        assert!(a.peers(at(0.0)).is_empty(), "b left with its session");
    }
}

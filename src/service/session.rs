//! Robot sessions: the controller each session drives, the factory that builds it, and
//! the registry behind `GET /v1/sessions`, `GET /v1/sessions/{id}` and
//! `DELETE /v1/sessions/{id}`, which publishes every change to the map's fleet hub.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use tokio_util::sync::CancellationToken;

use super::fleet::{FleetHub, HubMember};
use crate::geom::Pose;
use crate::local::{Controller, Goal, Navigator, NavigatorConfig, RobotLimits};
use crate::plan::{PlanError, PlanLimits, PlannerKind, PlanningMap};
use crate::wire::{EndReason, PathPoints, PathReason, RobotState, SessionDetail, SessionInfo};

/// A controller a session can drive: a [`Controller`] whose goal can change.
pub trait SessionController: Controller + Send {
    /// Sets a new goal, replanning from `from`; on error the old goal stays.
    fn set_goal(&mut self, from: Pose, goal: Goal) -> Result<(), PlanError>;

    /// Drives on `map` from now on (the map with other keep-out zones), replanning from
    /// `from` when the global path no longer keeps out of what it blocks: `Ok(true)` then.
    /// Searches, so the service runs it on its planning workers.
    fn change_map(&mut self, map: Arc<PlanningMap>, from: Pose) -> Result<bool, PlanError>;
}

impl SessionController for Navigator {
    fn set_goal(&mut self, from: Pose, goal: Goal) -> Result<(), PlanError> {
        Navigator::set_goal(self, from, goal)
    }

    fn change_map(&mut self, map: Arc<PlanningMap>, from: Pose) -> Result<bool, PlanError> {
        Navigator::change_map(self, map, from)
    }
}

/// What a session's controller is built from.
#[derive(Clone, Debug)]
pub struct ControllerSpec {
    /// The map, with the keep-out zones in force at the start.
    pub map: Arc<PlanningMap>,
    /// The robot's pose at start.
    pub start: Pose,
    /// The goal.
    pub goal: Goal,
    /// The robot.
    pub robot: RobotLimits,
    /// The global planner.
    pub planner: PlannerKind,
    /// Limits of each global plan.
    pub limits: PlanLimits,
    /// How close the heading must come to the goal's, when it has one, before arrival, rad.
    pub heading_tolerance_rad: f64,
    /// Whether unknown map cells are traversable.
    pub unknown_is_free: bool,
    /// How long obstacles sensed off the map are remembered unseen, seconds.
    pub obstacle_ttl_s: f64,
}

impl ControllerSpec {
    /// The fusion [`Navigator`] this spec describes: the session's robot, planner and plan
    /// limits (its first plan, new goals and replans all carry them) and the time its
    /// remembered obstacles last over [`NavigatorConfig::default`]. Plans the first path.
    pub fn navigator(self) -> Result<Navigator, PlanError> {
        let mut config = NavigatorConfig {
            robot: self.robot,
            planner: self.planner,
            plan_limits: self.limits,
            arrival_heading_tolerance_rad: Some(self.heading_tolerance_rad),
            unknown_is_free: self.unknown_is_free,
            ..NavigatorConfig::default()
        };
        config.replan.obstacle_ttl_s = self.obstacle_ttl_s;
        Navigator::new(self.map, self.start, self.goal, config)
    }
}

/// Builds a session's controller (plans the first path, so it runs on the blocking pool).
pub type ControllerFactory =
    Arc<dyn Fn(ControllerSpec) -> Result<Box<dyn SessionController>, PlanError> + Send + Sync>;

/// The default factory: [`ControllerSpec::navigator`].
pub fn default_factory() -> ControllerFactory {
    Arc::new(|spec: ControllerSpec| Ok(Box::new(spec.navigator()?) as Box<dyn SessionController>))
}

struct Entry {
    info: SessionInfo,
    path: Arc<PathPoints>,
    end: CancellationToken,
    member: Arc<dyn HubMember>,
}

/// The open sessions: the one place a session's state changes, and every change is
/// published to its map's fleet hub, after the registry's lock is released (so a
/// session never waits on another session's publishing, nor a watcher).
pub struct Sessions {
    entries: Mutex<BTreeMap<String, Entry>>,
    next_id: std::sync::atomic::AtomicU64,
    fleet: Arc<dyn FleetHub>,
}

impl std::fmt::Debug for Sessions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sessions").field("open", &self.len()).finish_non_exhaustive()
    }
}

impl Sessions {
    /// No session yet; changes are published to `fleet`.
    pub fn new(fleet: Arc<dyn FleetHub>) -> Self {
        Self { entries: Mutex::default(), next_id: Default::default(), fleet }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Entry>> {
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new session id.
    pub fn fresh_id(&self) -> String {
        let n = self.next_id.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        use std::hash::{BuildHasher, Hasher};
        let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
        hasher.write_u64(n);
        format!("s{n}-{:08x}", hasher.finish() as u32)
    }

    /// Registers a session with its first global path and joins it to its map's fleet;
    /// the token ends it.
    pub fn insert(&self, info: SessionInfo, path: PathPoints, end: CancellationToken) {
        let path = Arc::new(path);
        let member = self.fleet.join(&info.map_id, RobotState::from(&info), path.clone());
        self.lock().insert(info.id.clone(), Entry { info, path, end, member });
    }

    /// Updates a session's pose, goal, mode, velocity, command and count, and publishes
    /// its state.
    pub fn update(&self, id: &str, f: impl FnOnce(&mut SessionInfo)) {
        let published = self.lock().get_mut(id).map(|entry| {
            f(&mut entry.info);
            (entry.member.clone(), RobotState::from(&entry.info))
        });
        if let Some((member, robot)) = published {
            member.update(robot);
        }
    }

    /// Sets a session's global path, and publishes it with its reason.
    pub fn set_path(&self, id: &str, path: PathPoints, reason: PathReason) {
        let path = Arc::new(path);
        let member = self.lock().get_mut(id).map(|entry| {
            entry.path = path.clone();
            entry.member.clone()
        });
        if let Some(member) = member {
            member.path(path, reason);
        }
    }

    /// Forgets a session, and publishes its end.
    pub fn remove(&self, id: &str, reason: EndReason) {
        let removed = self.lock().remove(id);
        if let Some(entry) = removed {
            entry.member.leave(reason);
        }
    }

    /// Asks a session to end; false if there is none with this id.
    pub fn end(&self, id: &str) -> bool {
        match self.lock().get(id) {
            Some(entry) => {
                entry.end.cancel();
                true
            }
            None => false,
        }
    }

    /// Every open session.
    pub fn list(&self) -> Vec<SessionInfo> {
        self.lock().values().map(|e| e.info.clone()).collect()
    }

    /// One open session, with its current global path.
    pub fn get(&self, id: &str) -> Option<SessionDetail> {
        let (session, path) = self.lock().get(id).map(|e| (e.info.clone(), e.path.clone()))?;
        Some(SessionDetail { session, path: path.as_ref().clone() })
    }

    /// How many are open.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether none is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

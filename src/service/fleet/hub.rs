//! The per-map event hub behind the fleet stream: sessions publish, watchers subscribe.
//!
//! [`FleetHub`] is the seam: a session joins its map's fleet ([`FleetHub::join`]) and
//! publishes through the [`HubMember`] it gets; a watcher subscribes
//! ([`FleetHub::watch`]) and reads a [`FleetFeed`]. [`LocalHub`], the default, keeps one
//! [`MapChannel`] per map in the process. A hub carried by a message broker between
//! replicas would publish to the broker and relay what it receives into the same local
//! `MapChannel`s, so the stream itself does not change.
//!
//! A map's channel holds two things, and neither queues without bound:
//!
//! - the robots' latest state, a `tokio::sync::watch` of every session's [`RobotState`]:
//!   publishing replaces a value (a map insert under the watch's lock, never across an
//!   await); a watcher that reads slowly sees only the latest state;
//! - a `tokio::sync::broadcast` of the map's events (`path`, `ended`) holding at most
//!   [`HubLimits::event_buffer`] of them for all its watchers together. Sending never
//!   waits: when the buffer is full the oldest event is dropped, and a watcher that had
//!   not read it is told it lagged ([`FleetFeed::resync`] then skips to the newest event
//!   and the stream sends a fresh snapshot in place of what was lost).
//!
//! So a session's update path never waits for a watcher: publishing takes the watch's
//! lock for one insert, the paths' lock for one insert, and the broadcast's for one send;
//! a watcher holds the watch's lock only while it copies the states and never across an
//! await.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::sync::{broadcast, watch};

use crate::wire::{EndReason, FleetMessage, FleetRobot, PathPoints, PathReason, RobotState, ZoneInfo};

/// The hub's limits, from the configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HubLimits {
    /// Watchers at once in all.
    pub max_watchers: usize,
    /// Watchers at once of one map.
    pub max_watchers_per_map: usize,
    /// Events a map's channel retains for its slowest watcher.
    pub event_buffer: usize,
}

/// Why a watcher was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WatchRefused {
    /// Every watcher slot of the service is taken.
    #[error("{0} fleet watchers are connected, the limit (--fleet-max-watchers); retry later")]
    Full(usize),
    /// Every watcher slot of the map is taken.
    #[error(
        "{limit} fleet watchers of map `{map_id}` are connected, the limit (--fleet-max-watchers-per-map); retry later"
    )]
    MapFull {
        /// The map.
        map_id: String,
        /// The limit.
        limit: usize,
    },
}

/// The per-map event hub (see the module's header).
pub trait FleetHub: Send + Sync {
    /// A session joins `map_id`'s fleet with its first state and path: the path is
    /// published as a `path` event (reason `start`), then the state. The member publishes
    /// the session's later changes and its end.
    fn join(&self, map_id: &str, robot: RobotState, path: Arc<PathPoints>) -> Arc<dyn HubMember>;

    /// A watcher of `map_id`, refused when a watcher limit is reached. Its events start
    /// now: those published before its snapshot is taken may repeat what the snapshot
    /// shows.
    fn watch(&self, map_id: &str) -> Result<FleetFeed, WatchRefused>;

    /// Events `map_id`'s channel retains for its slowest watcher: at most
    /// [`HubLimits::event_buffer`].
    fn queued(&self, map_id: &str) -> usize;

    /// The hub's limits.
    fn limits(&self) -> HubLimits;
}

/// A session's place in its map's fleet: every change of the session goes through it.
pub trait HubMember: Send + Sync {
    /// The session's state changed (latest wins).
    fn update(&self, robot: RobotState);
    /// The session's global path changed.
    fn path(&self, path: Arc<PathPoints>, reason: PathReason);
    /// The session ended: it leaves the robots, and an `ended` event is published. Later
    /// calls do nothing.
    fn leave(&self, reason: EndReason);
}

/// The robots' latest states, by session id.
type Robots = BTreeMap<String, RobotState>;

/// One map's channel: the robots' latest states, their paths, and the events.
#[derive(Debug)]
pub struct MapChannel {
    robots: watch::Sender<Robots>,
    paths: Mutex<BTreeMap<String, Arc<PathPoints>>>,
    events: broadcast::Sender<Arc<FleetMessage>>,
}

impl MapChannel {
    fn new(event_buffer: usize) -> Self {
        Self {
            robots: watch::Sender::new(Robots::new()),
            paths: Mutex::default(),
            events: broadcast::Sender::new(event_buffer.max(1)),
        }
    }

    fn paths(&self) -> MutexGuard<'_, BTreeMap<String, Arc<PathPoints>>> {
        self.paths.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn publish(&self, event: FleetMessage) {
        // An error only says that no watcher is subscribed.
        let _ = self.events.send(Arc::new(event));
    }

    fn publish_path(&self, session_id: &str, path: Arc<PathPoints>, reason: PathReason) {
        self.paths().insert(session_id.to_owned(), path.clone());
        let PathPoints { points, headings } = path.as_ref().clone();
        self.publish(FleetMessage::Path { session_id: session_id.to_owned(), reason, points, headings });
    }
}

/// What a watcher reads: the map's robots and events (see the module's header).
#[derive(Debug)]
pub struct FleetFeed {
    channel: Arc<MapChannel>,
    pub(super) robots: watch::Receiver<Robots>,
    pub(super) events: broadcast::Receiver<Arc<FleetMessage>>,
    _slot: WatcherSlot,
}

impl FleetFeed {
    /// A `snapshot` of the map as it is now, with `map_revision` and `zones`; the robots'
    /// state is marked seen.
    pub fn snapshot(&mut self, map_revision: u64, zones: Vec<ZoneInfo>) -> FleetMessage {
        let states: Vec<RobotState> = self.robots.borrow_and_update().values().cloned().collect();
        let paths = self.channel.paths();
        let robots = states
            .into_iter()
            .map(|state| {
                let path = paths.get(&state.session_id).map_or_else(Default::default, |p| p.as_ref().clone());
                FleetRobot { state, path }
            })
            .collect();
        FleetMessage::Snapshot { map_revision, robots, zones }
    }

    /// A `robots` message of the latest states, marked seen.
    pub fn robots(&mut self) -> FleetMessage {
        FleetMessage::Robots { robots: self.robots.borrow_and_update().values().cloned().collect() }
    }

    /// After a lag: skips to the newest event (the next snapshot shows what was lost).
    pub fn resync(&mut self) {
        self.events = self.events.resubscribe();
    }
}

/// The in-process hub, the default.
#[derive(Debug)]
pub struct LocalHub {
    limits: HubLimits,
    maps: Arc<Mutex<Maps>>,
}

#[derive(Debug, Default)]
struct Maps {
    channels: HashMap<String, Slot>,
    watchers: usize,
}

/// A map's channel while it has members or watchers (then it is dropped).
#[derive(Debug)]
struct Slot {
    channel: Arc<MapChannel>,
    members: usize,
    watchers: usize,
}

impl Maps {
    fn slot(&mut self, map_id: &str, event_buffer: usize) -> &mut Slot {
        self.channels.entry(map_id.to_owned()).or_insert_with(|| Slot {
            channel: Arc::new(MapChannel::new(event_buffer)),
            members: 0,
            watchers: 0,
        })
    }

    /// Drops `map_id`'s channel when nobody uses it.
    fn release(&mut self, map_id: &str) {
        if self.channels.get(map_id).is_some_and(|s| s.members == 0 && s.watchers == 0) {
            self.channels.remove(map_id);
        }
    }
}

fn lock(maps: &Mutex<Maps>) -> MutexGuard<'_, Maps> {
    maps.lock().unwrap_or_else(|e| e.into_inner())
}

impl LocalHub {
    /// An empty hub with `limits`.
    pub fn new(limits: HubLimits) -> Self {
        Self { limits, maps: Arc::default() }
    }
}

impl FleetHub for LocalHub {
    fn join(&self, map_id: &str, robot: RobotState, path: Arc<PathPoints>) -> Arc<dyn HubMember> {
        let channel = {
            let mut maps = lock(&self.maps);
            let slot = maps.slot(map_id, self.limits.event_buffer);
            slot.members += 1;
            slot.channel.clone()
        };
        let session_id = robot.session_id.clone();
        // The path first: a watcher reads events before states, so it never sees a robot
        // before that robot's path.
        channel.publish_path(&session_id, path, PathReason::Start);
        channel.robots.send_modify(|robots| {
            robots.insert(session_id.clone(), robot);
        });
        Arc::new(LocalMember {
            map_id: map_id.to_owned(),
            session_id,
            channel,
            maps: self.maps.clone(),
            left: AtomicBool::new(false),
        })
    }

    fn watch(&self, map_id: &str) -> Result<FleetFeed, WatchRefused> {
        let mut maps = lock(&self.maps);
        if maps.watchers >= self.limits.max_watchers {
            return Err(WatchRefused::Full(self.limits.max_watchers));
        }
        let slot = maps.slot(map_id, self.limits.event_buffer);
        if slot.watchers >= self.limits.max_watchers_per_map {
            let limit = self.limits.max_watchers_per_map;
            maps.release(map_id);
            return Err(WatchRefused::MapFull { map_id: map_id.to_owned(), limit });
        }
        slot.watchers += 1;
        let channel = slot.channel.clone();
        maps.watchers += 1;
        Ok(FleetFeed {
            robots: channel.robots.subscribe(),
            events: channel.events.subscribe(),
            channel,
            _slot: WatcherSlot { map_id: map_id.to_owned(), maps: self.maps.clone() },
        })
    }

    fn queued(&self, map_id: &str) -> usize {
        lock(&self.maps).channels.get(map_id).map_or(0, |slot| slot.channel.events.len())
    }

    fn limits(&self) -> HubLimits {
        self.limits
    }
}

/// A watcher's hold on its slot: given back when the feed is dropped.
#[derive(Debug)]
struct WatcherSlot {
    map_id: String,
    maps: Arc<Mutex<Maps>>,
}

impl Drop for WatcherSlot {
    fn drop(&mut self) {
        let mut maps = lock(&self.maps);
        maps.watchers = maps.watchers.saturating_sub(1);
        if let Some(slot) = maps.channels.get_mut(&self.map_id) {
            slot.watchers = slot.watchers.saturating_sub(1);
        }
        maps.release(&self.map_id);
    }
}

/// A session in a [`LocalHub`].
struct LocalMember {
    map_id: String,
    session_id: String,
    channel: Arc<MapChannel>,
    maps: Arc<Mutex<Maps>>,
    left: AtomicBool,
}

impl HubMember for LocalMember {
    fn update(&self, robot: RobotState) {
        if self.left.load(Ordering::Acquire) {
            return;
        }
        self.channel.robots.send_modify(|robots| {
            if let Some(state) = robots.get_mut(&self.session_id) {
                *state = robot;
            }
        });
    }

    fn path(&self, path: Arc<PathPoints>, reason: PathReason) {
        if !self.left.load(Ordering::Acquire) {
            self.channel.publish_path(&self.session_id, path, reason);
        }
    }

    fn leave(&self, reason: EndReason) {
        if self.left.swap(true, Ordering::AcqRel) {
            return;
        }
        // Out of the robots first: no `robots` message after `ended` shows the session.
        self.channel.robots.send_modify(|robots| {
            robots.remove(&self.session_id);
        });
        self.channel.paths().remove(&self.session_id);
        self.channel.publish(FleetMessage::Ended { session_id: self.session_id.clone(), reason });
        let mut maps = lock(&self.maps);
        if let Some(slot) = maps.channels.get_mut(&self.map_id) {
            slot.members = slot.members.saturating_sub(1);
        }
        maps.release(&self.map_id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::Mode;
    use crate::wire::{PoseBody, VelocityBody};
    use tokio::sync::broadcast::error::TryRecvError;

    const LIMITS: HubLimits = HubLimits { max_watchers: 3, max_watchers_per_map: 2, event_buffer: 4 };

    fn robot(id: &str, x: f64) -> RobotState {
        RobotState {
            session_id: id.into(),
            pose: PoseBody { x, y: 1.0, theta: 0.0 },
            velocity: VelocityBody::default(),
            mode: Mode::Track,
            local_goal: None,
            radius: 0.2,
        }
    }

    fn path(x: f64) -> Arc<PathPoints> {
        Arc::new(PathPoints { points: vec![[x, 1.0], [5.0, 1.0]], headings: vec![0.0, 0.0] })
    }

    fn kind(message: &FleetMessage) -> &'static str {
        match message {
            FleetMessage::Snapshot { .. } => "snapshot",
            FleetMessage::Robots { .. } => "robots",
            FleetMessage::Path { .. } => "path",
            FleetMessage::Zones { .. } => "zones",
            FleetMessage::Ended { .. } => "ended",
        }
    }

    #[test]
    fn a_watcher_sees_the_path_then_the_state_then_the_end() {
        let hub = LocalHub::new(LIMITS);
        let mut feed = hub.watch("m").unwrap();
        let member = hub.join("m", robot("s1", 1.0), path(1.0));
        let first = feed.events.try_recv().unwrap();
        assert!(matches!(first.as_ref(), FleetMessage::Path { reason: PathReason::Start, .. }), "{first:?}");
        assert!(feed.robots.has_changed().unwrap());
        member.update(robot("s1", 2.0));
        let FleetMessage::Robots { robots } = feed.robots() else { panic!() };
        assert_eq!(robots, [robot("s1", 2.0)]);
        member.leave(EndReason::Deleted);
        member.leave(EndReason::Closed);
        member.update(robot("s1", 3.0));
        let ended = feed.events.try_recv().unwrap();
        assert!(
            matches!(ended.as_ref(), FleetMessage::Ended { reason: EndReason::Deleted, session_id } if session_id == "s1"),
            "{ended:?}"
        );
        assert_eq!(feed.events.try_recv().unwrap_err(), TryRecvError::Empty, "one `ended`");
        let FleetMessage::Robots { robots } = feed.robots() else { panic!() };
        assert!(robots.is_empty(), "{robots:?}");
    }

    #[test]
    fn a_lagging_watcher_is_told_and_resyncs_from_a_snapshot() {
        let hub = LocalHub::new(LIMITS);
        let mut feed = hub.watch("m").unwrap();
        let member = hub.join("m", robot("s1", 1.0), path(1.0));
        for i in 0..100 {
            member.path(path(f64::from(i)), PathReason::Replan);
            assert!(hub.queued("m") <= LIMITS.event_buffer, "the queue is bounded");
        }
        assert_eq!(hub.queued("m"), LIMITS.event_buffer);
        assert!(matches!(feed.events.try_recv(), Err(TryRecvError::Lagged(_))));
        feed.resync();
        assert_eq!(feed.events.try_recv().unwrap_err(), TryRecvError::Empty);
        let FleetMessage::Snapshot { robots, map_revision: 0, .. } = feed.snapshot(0, Vec::new()) else {
            panic!()
        };
        assert_eq!(robots.len(), 1);
        assert_eq!(robots[0].path.points[0], [99.0, 1.0], "the latest path");
        member.path(path(7.0), PathReason::Goal);
        assert_eq!(kind(&feed.events.try_recv().unwrap()), "path", "events go on after the resync");
    }

    #[test]
    fn watchers_are_limited_per_map_and_in_all_and_idle_channels_are_dropped() {
        let hub = LocalHub::new(LIMITS);
        let a = hub.watch("a").unwrap();
        let _a2 = hub.watch("a").unwrap();
        let refused = hub.watch("a").unwrap_err();
        assert_eq!(refused, WatchRefused::MapFull { map_id: "a".into(), limit: 2 });
        assert!(refused.to_string().contains("--fleet-max-watchers-per-map"), "{refused}");
        let _b = hub.watch("b").unwrap();
        assert_eq!(hub.watch("c").unwrap_err(), WatchRefused::Full(3));
        assert!(!lock(&hub.maps).channels.contains_key("c"), "a refused watcher leaves no channel");
        drop(a);
        let _c = hub.watch("c").unwrap();
        let member = hub.join("d", robot("s1", 1.0), path(1.0));
        assert_eq!(lock(&hub.maps).channels.len(), 4);
        member.leave(EndReason::Stopped);
        assert_eq!(lock(&hub.maps).channels.len(), 3, "d has no member and no watcher");
        assert_eq!(lock(&hub.maps).watchers, 3);
    }
}

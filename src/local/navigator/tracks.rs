//! Tracked obstacles: velocity estimates, forgetting, and the sensed points that are not on a track.

use super::*;
use crate::geom::{Point2, Real, Vector2};
use crate::local::{PEER_TRACK_MARGIN_M, Peer, TrackObservation};

/// The class a track was in last step, for hysteresis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum TrackClass {
    /// Followed.
    Follow,
    /// Waited for.
    Wait,
    /// Passed beside, on `side` (left +1, right -1), kept while it has room.
    Evade {
        /// The side passed on.
        side: Real,
    },
    /// Left to the DWA.
    Avoid,
}

#[derive(Clone, Debug)]
pub(super) struct TrackState {
    pub(super) position: Point2,
    pub(super) velocity: Vector2,
    pub(super) radius_m: Real,
    pub(super) last_seen_s: Real,
    pub(super) observations: usize,
    pub(super) class: Option<TrackClass>,
    /// Whether the robot trails it (it was followed, or trailed while avoided, and has
    /// had a class since).
    pub(super) trailed: bool,
    /// The rate its velocity turns at, rad/s (a peer's announced arc; 0 for sensed tracks).
    pub(super) yaw_rate_radps: Real,
    /// When it is another robot of the fleet: how the two share the way.
    pub(super) peer: Option<PeerRole>,
}

/// How this robot and a peer share the way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct PeerRole {
    /// Whether this robot has the right of way over it.
    pub(super) right_of_way: bool,
    /// Its heading, radians.
    pub(super) heading_rad: Real,
}

impl Navigator {
    /// Updates the track states: given velocities are used, others are a low-pass
    /// filtered finite difference of successive positions. Peers are tracks with their
    /// announced velocity and turn; a sensed track that is a peer (its id, or within
    /// [`PEER_TRACK_MARGIN_M`] of one) is dropped, and a peer no longer announced is gone.
    pub(super) fn update_tracks(&mut self, observed: &[TrackObservation], peers: &[Peer]) {
        let gain = self.config.behaviours.velocity_filter_gain.clamp(0.0, 1.0);
        let now = self.time_s;
        let is_peer = |t: &TrackObservation| {
            peers.iter().any(|p| {
                p.id == t.id || (t.position - p.pose.position()).norm() < p.radius_m + PEER_TRACK_MARGIN_M
            })
        };
        for t in observed.iter().filter(|t| !is_peer(t)) {
            match self.tracks.get_mut(&t.id) {
                Some(state) => {
                    let elapsed = now - state.last_seen_s;
                    let velocity = match t.velocity {
                        Some(v) => v,
                        None if elapsed > 1e-6 => {
                            let raw = (t.position - state.position) / elapsed;
                            if state.observations < 2 {
                                raw
                            } else {
                                state.velocity + (raw - state.velocity) * gain
                            }
                        }
                        None => state.velocity,
                    };
                    state.velocity = velocity;
                    state.position = t.position;
                    state.radius_m = t.radius_m;
                    state.last_seen_s = now;
                    state.observations += 1;
                }
                None => {
                    self.tracks.insert(
                        t.id.clone(),
                        TrackState {
                            position: t.position,
                            velocity: t.velocity.unwrap_or_else(Vector2::zeros),
                            radius_m: t.radius_m,
                            last_seen_s: now,
                            observations: 1,
                            class: None,
                            trailed: false,
                            yaw_rate_radps: 0.0,
                            peer: None,
                        },
                    );
                }
            }
        }
        self.update_peers(peers);
        let timeout = self.config.behaviours.track_timeout_s;
        self.tracks.retain(|_, t| now - t.last_seen_s <= timeout);
        self.forget_stalest_tracks();
    }

    /// Peers as tracks: each at its announced pose and velocity, turning at its announced
    /// rate, keeping its class (hysteresis); a peer to treat as an obstacle is not a track.
    fn update_peers(&mut self, peers: &[Peer]) {
        let now = self.time_s;
        self.tracks.retain(|id, t| t.peer.is_none() || peers.iter().any(|p| &p.id == id && !p.obstacle));
        for p in peers.iter().filter(|p| !p.obstacle) {
            let theta = p.pose.theta;
            let velocity = Vector2::new(theta.cos(), theta.sin()) * p.command.v_mps;
            let role = PeerRole { right_of_way: p.right_of_way, heading_rad: theta };
            let state = self.tracks.entry(p.id.clone()).or_insert_with(|| TrackState {
                position: p.pose.position(),
                velocity,
                radius_m: p.radius_m,
                last_seen_s: now,
                observations: 0,
                class: None,
                trailed: false,
                yaw_rate_radps: 0.0,
                peer: None,
            });
            state.position = p.pose.position();
            state.velocity = velocity;
            state.radius_m = p.radius_m;
            state.last_seen_s = now;
            state.observations += 1;
            state.yaw_rate_radps = p.command.w_radps;
            state.peer = Some(role);
        }
    }

    /// Keeps at most `max_tracks` tracks: the longest unseen (then the greatest ids) go.
    pub(super) fn forget_stalest_tracks(&mut self) {
        let cap = self.config.behaviours.max_tracks;
        if self.tracks.len() <= cap {
            return;
        }
        let mut by_age: Vec<(Real, String)> =
            self.tracks.iter().map(|(id, t)| (t.last_seen_s, id.clone())).collect();
        by_age.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| b.1.cmp(&a.1)));
        let excess = self.tracks.len() - cap;
        for (_, id) in by_age.into_iter().take(excess) {
            self.tracks.remove(&id);
        }
    }

    /// Sensed points that are not known to the map and not on a track: unknown static
    /// obstacles.
    pub(super) fn novel_points<'a>(&'a self, points: &'a [Point2]) -> impl Iterator<Item = &'a Point2> + 'a {
        let clearance = self.map.clearance(self.config.unknown_is_free);
        let res = self.map.grid().resolution_m();
        points.iter().filter(move |p| {
            clearance.clearance_at(**p) > res
                && self
                    .tracks
                    .values()
                    .all(|t| (t.position - **p).norm() > t.radius_m + self.config.replan.track_point_margin_m)
        })
    }
}

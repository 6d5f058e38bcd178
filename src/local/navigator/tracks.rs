//! Tracked obstacles: velocity estimates, forgetting, and the sensed points that are not on a track.

use super::*;
use crate::geom::{Point2, Real, Vector2};
use crate::local::TrackObservation;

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
}

impl Navigator {
    /// Updates the track states: given velocities are used, others are a low-pass
    /// filtered finite difference of successive positions.
    pub(super) fn update_tracks(&mut self, observed: &[TrackObservation]) {
        let gain = self.config.behaviours.velocity_filter_gain.clamp(0.0, 1.0);
        let now = self.time_s;
        for t in observed {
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
                        },
                    );
                }
            }
        }
        let timeout = self.config.behaviours.track_timeout_s;
        self.tracks.retain(|_, t| now - t.last_seen_s <= timeout);
        self.forget_stalest_tracks();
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

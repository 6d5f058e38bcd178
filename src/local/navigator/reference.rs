//! The reference the DWA follows: the path (or the way back to it), the look-ahead point in sight, and room checks.

use super::*;
use crate::geom::{Point2, Real, Vector2};
use crate::local::dwa::PointIndex;
use crate::map::{CLEARANCE_BAND_CELLS, CLEARANCE_OVER_CELLS};

impl Navigator {
    /// The local goal: the look-ahead point on the reference (the path, or the way back to
    /// it after a pass, [`Navigator::reference_at`]), or the farthest reference point short
    /// of it that the robot sees along a straight line with room for its body (so a corner
    /// between the robot and the look-ahead point does not pull it into the corner); the
    /// final goal near the end. With no point ahead in sight (the robot off the path beside
    /// an obstacle) the reference point abreast of the robot, when that is in sight and more
    /// than 0.1 m off (on the path it would be the robot itself): back to the path first,
    /// rather than facing a point across a corner it cannot drive past; else the reference
    /// 0.2 m ahead.
    pub(super) fn visible_lookahead(&self, here: Point2, points: &PointIndex) -> Point2 {
        let robot = self.config.robot;
        let clearance = self.map.clearance(self.config.unknown_is_free);
        let exact = self.map.square_distance(self.config.unknown_is_free);
        let res = self.map.grid().resolution_m();
        let room = robot.radius_m + self.config.dwa.static_margin_m;
        // The per-cell value less its bias is a lower bound; where it says no, the exact
        // distance decides (on a 1 m grid the bound alone hid nearly every path point, and
        // the local goal, 0.2 m ahead, made the DWA creep so as not to overshoot it).
        let map_clear = |q: Point2| {
            let lower = clearance.clearance_at(q) - CLEARANCE_OVER_CELLS * res;
            lower >= room || (lower + CLEARANCE_BAND_CELLS * res >= room && exact.distance_m(q, room) >= room)
        };
        let clear = |q: Point2| map_clear(q) && points.distance_m(q) >= room;
        let visible = |target: Point2| {
            let d = (target - here).norm();
            let n = ((d / SIGHT_STEP_M).ceil() as usize).min(MAX_SIGHT_SAMPLES);
            (1..=n).all(|i| clear(here + (target - here) * (i as Real / n as Real)))
        };
        let end = self.path.length_m();
        let mut s = (self.robot_s + self.config.lookahead_m).min(end);
        let mut budget = MAX_PATH_SAMPLES;
        while s > self.robot_s + LOOKAHEAD_STEP_M && budget > 0 {
            let q = if s >= end { self.goal.position } else { self.reference_at(s) };
            if visible(q) {
                return q;
            }
            s -= LOOKAHEAD_STEP_M;
            budget -= 1;
        }
        if self.robot_s + self.config.lookahead_m >= end {
            return self.goal.position;
        }
        let abreast = self.reference_at(self.robot_s);
        if (abreast - here).norm() > PATH_STEP_M && visible(abreast) {
            return abreast;
        }
        self.reference_at((self.robot_s + LOOKAHEAD_STEP_M).min(end))
    }

    /// The resampled path near the robot, for the DWA's fusion terms.
    pub(super) fn update_window(&mut self) {
        let ahead = self.config.dwa.reach_m(&self.config.robot) + self.config.lookahead_m;
        let (lo, hi) = ((self.robot_s - 0.5).max(0.0), (self.robot_s + ahead).min(self.path.length_m()));
        self.window.points.clear();
        self.window.s_m.clear();
        let n = (((hi - lo) / PATH_STEP_M).ceil() as usize).clamp(1, MAX_PATH_SAMPLES);
        for i in 0..=n {
            let s = lo + (hi - lo) * i as Real / n as Real;
            self.window.points.push(self.reference_at(s));
            self.window.s_m.push(s);
        }
    }

    /// The reference path at arc length `s`: the global path, shifted sideways on the way
    /// back after a pass.
    pub(super) fn reference_at(&self, s: Real) -> Point2 {
        match &self.behaviour.way_back {
            Some(back) => self.shifted(back, s),
            None => self.path.point_at(s),
        }
    }

    /// The path point at arc length `s`, shifted sideways as `back` says there.
    pub(super) fn shifted(&self, back: &Return, s: Real) -> Point2 {
        let t = self.path.tangent_at(s);
        self.path.point_at(s) + Vector2::new(-t.y, t.x) * back.shift_at(s)
    }

    /// The room the robot's body needs to stand somewhere: its radius and the DWA's static
    /// margin, metres.
    pub(super) fn body_m(&self) -> Real {
        self.config.robot.radius_m + self.config.dwa.static_margin_m
    }

    /// Whether `q` is at least `room_m` from the map (its clearance less
    /// [`CLEARANCE_OVER_CELLS`], the most the per-cell value can read over the exact distance) and from the sensed points.
    pub(super) fn has_room(&self, q: Point2, room_m: Real, points: &PointIndex) -> bool {
        let cell_bias = CLEARANCE_OVER_CELLS * self.map.grid().resolution_m();
        self.map.clearance(self.config.unknown_is_free).clearance_at(q) - cell_bias >= room_m
            && points.distance_m(q) >= room_m
    }

    /// A way back from `offset_m` at `from_s` whose reference keeps the robot's body a
    /// margin clear of the map and the sensed points along its whole length (every
    /// [`PATH_STEP_M`]).
    pub(super) fn free_return(&self, offset_m: Real, from_s: Real, points: &PointIndex) -> Option<Return> {
        let ramp_m = self.config.behaviours.return_ramp_m;
        if ramp_m <= 0.0 || from_s + ramp_m > self.path.length_m() {
            return None;
        }
        let back = Return { offset_m, from_s, ramp_m };
        let room = self.body_m() + self.config.behaviours.return_margin_m;
        let n = (ramp_m / PATH_STEP_M).ceil() as usize;
        (0..=n)
            .map(|i| from_s + ramp_m * i as Real / n as Real)
            .map(|s| self.shifted(&back, s))
            .all(|q| self.has_room(q, room, points))
            .then_some(back)
    }
}

//! The load test's walkers (`--tracks M`): M discs shared by the whole fleet, placed on the
//! map's free space from a seed, walking straight at a constant speed and bouncing off
//! walls (each axis of the velocity reverses when a step along it would touch a blocked
//! cell). They never yield to the robots.
//!
//! The motion is a pure function of the map, the seed and the step number: the walkers
//! advance in fixed steps of [`STEP_S`], so every run with the same seed walks them the
//! same way. Sessions read them at their own update times, which depend on the machine,
//! so which positions each robot sees is not reproducible, only the walk itself.

use std::collections::VecDeque;
use std::sync::Mutex;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geom::{Point2, Real, Vector2};
use crate::map::{Cell, OccupancyGrid};

/// The walkers' fixed time step, seconds.
pub const STEP_S: Real = 0.05;
/// A walker's radius, metres (a person).
pub const RADIUS_M: Real = 0.3;
/// The walkers' speed range, m/s (each draws one).
pub const SPEED_MPS: (Real, Real) = (0.3, 1.0);
/// How far from the route's start and goal a walker is placed at least, metres, so that
/// the robots can set off and arrive.
pub const KEEP_AWAY_M: Real = 1.5;
/// Steps of positions kept for sessions that read a little late (5 s).
const HISTORY: usize = 100;
/// Placement attempts per walker before giving up on it.
const ATTEMPTS: usize = 2_000;

/// One walker at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Walker {
    /// Centre, world metres.
    pub position: Point2,
    /// Velocity, m/s.
    pub velocity: Vector2,
}

/// The fleet's walkers, stepped on demand and shared by the sessions.
#[derive(Debug)]
pub struct Walkers {
    grid: OccupancyGrid,
    /// The step numbers and positions of the last [`HISTORY`] steps, oldest first.
    history: Mutex<VecDeque<(u64, Vec<Walker>)>>,
}

impl Walkers {
    /// Places up to `count` walkers on `grid`'s free space, drawn from `seed`: each where a
    /// disc of [`RADIUS_M`] touches no blocked cell, at least [`KEEP_AWAY_M`] from every
    /// point of `keep_away`, heading anywhere at a speed within [`SPEED_MPS`]. A map too
    /// tight for all of them gets fewer ([`Self::count`]).
    pub fn place(grid: OccupancyGrid, count: usize, seed: u64, keep_away: &[Point2]) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (min, max) = grid.bounds();
        let mut walkers = Vec::with_capacity(count);
        for _ in 0..count {
            let placed = (0..ATTEMPTS).find_map(|_| {
                let p = Point2::new(rng.random_range(min.x..max.x), rng.random_range(min.y..max.y));
                let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let speed = rng.random_range(SPEED_MPS.0..SPEED_MPS.1);
                let away = keep_away.iter().all(|k| (k - p).norm() >= KEEP_AWAY_M);
                (away && disc_is_free(&grid, p, RADIUS_M)).then(|| Walker {
                    position: p,
                    velocity: Vector2::new(heading.cos(), heading.sin()) * speed,
                })
            });
            walkers.extend(placed);
        }
        Self { grid, history: Mutex::new(VecDeque::from([(0, walkers)])) }
    }

    /// How many walkers were placed.
    pub fn count(&self) -> usize {
        self.history.lock().map(|h| h.back().map_or(0, |(_, w)| w.len())).unwrap_or(0)
    }

    /// The walkers `t_s` seconds after the fleet set off (step `t_s / STEP_S`, rounded
    /// down), stepping them on if no session has asked that far yet. A time older than the
    /// history gets the oldest step kept.
    pub fn at(&self, t_s: Real) -> Vec<Walker> {
        let step = (t_s.max(0.0) / STEP_S).floor() as u64;
        let Ok(mut history) = self.history.lock() else { return Vec::new() };
        while let Some((s, last)) = history.back().filter(|&&(s, _)| s < step) {
            let next = (s + 1, last.iter().map(|w| advance(&self.grid, *w)).collect());
            history.push_back(next);
            if history.len() > HISTORY {
                history.pop_front();
            }
        }
        let kept = history.iter().find(|&&(s, _)| s >= step).or(history.back());
        kept.map(|(_, w)| w.clone()).unwrap_or_default()
    }
}

/// One step of a walker: along each axis in turn, the move is made when the disc stays
/// clear of blocked cells, else that axis of the velocity reverses and the walker stays.
fn advance(grid: &OccupancyGrid, mut walker: Walker) -> Walker {
    let dx = Vector2::new(walker.velocity.x * STEP_S, 0.0);
    if disc_is_free(grid, walker.position + dx, RADIUS_M) {
        walker.position += dx;
    } else {
        walker.velocity.x = -walker.velocity.x;
    }
    let dy = Vector2::new(0.0, walker.velocity.y * STEP_S);
    if disc_is_free(grid, walker.position + dy, RADIUS_M) {
        walker.position += dy;
    } else {
        walker.velocity.y = -walker.velocity.y;
    }
    walker
}

/// Whether a disc touches no blocked cell (unknown cells and the space off the grid block):
/// every cell square within `radius_m` of `center` is free.
pub fn disc_is_free(grid: &OccupancyGrid, center: Point2, radius_m: Real) -> bool {
    let lo = grid.world_to_cell(center - Vector2::new(radius_m, radius_m));
    let hi = grid.world_to_cell(center + Vector2::new(radius_m, radius_m));
    let res = grid.resolution_m();
    let origin = grid.origin();
    (lo.y..=hi.y).all(|y| {
        (lo.x..=hi.x).all(|x| {
            let cell = Cell::new(x, y);
            if !grid.is_blocked(cell, false) {
                return true;
            }
            let x0 = origin.x + x as Real * res;
            let y0 = origin.y + y as Real * res;
            let nearest = Point2::new(center.x.clamp(x0, x0 + res), center.y.clamp(y0, y0 + res));
            (nearest - center).norm() >= radius_m
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> OccupancyGrid {
        crate::map::load(std::path::Path::new("maps/warehouse.yaml")).expect("the bundled warehouse")
    }

    #[test]
    fn walkers_are_reproducible_stay_on_free_space_and_keep_away_from_the_route() {
        let start = Point2::new(2.0, 1.0);
        let a = Walkers::place(grid(), 8, 7, &[start]);
        let b = Walkers::place(grid(), 8, 7, &[start]);
        assert_eq!(a.count(), 8);
        let first = a.at(0.0);
        assert!(first.iter().all(|w| (w.position - start).norm() >= KEEP_AWAY_M));
        // 60 s of walking: the same seed walks the same way, on free space all along.
        for k in 0..1200 {
            let t = k as Real * STEP_S;
            let (wa, wb) = (a.at(t), b.at(t));
            assert_eq!(wa, wb);
            for w in &wa {
                assert!(disc_is_free(&a.grid, w.position, RADIUS_M), "step {k}: {w:?}");
                let speed = w.velocity.norm();
                assert!((SPEED_MPS.0..SPEED_MPS.1).contains(&speed), "{speed}");
            }
        }
        // They moved, and asking again for an earlier step gives the same positions.
        assert_ne!(a.at(60.0), first);
        assert_eq!(a.at(59.0), b.at(59.0));
        assert_ne!(Walkers::place(grid(), 8, 8, &[start]).at(0.0), first);
    }

    #[test]
    fn a_walker_bounces_off_a_wall() {
        // Free from x = 1 m to 5 m, three rows tall (off the grid blocks).
        let grid = OccupancyGrid::from_ascii(&["#....#"; 3], 1.0);
        let mut w = Walker { position: Point2::new(3.0, 1.5), velocity: Vector2::new(1.0, 0.0) };
        let mut turned = false;
        for _ in 0..100 {
            w = advance(&grid, w);
            assert!(disc_is_free(&grid, w.position, RADIUS_M));
            turned |= w.velocity.x < 0.0;
        }
        assert!(turned);
        assert!(w.position.x > 1.0 + RADIUS_M - 1e-9 && w.position.x < 5.0 - RADIUS_M + 1e-9);
    }
}

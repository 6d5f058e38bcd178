//! What a load-test robot senses: a lidar scan ray-cast at its pose through the map
//! ([`crate::map::cast_ray`]), which also hits the other robots of the fleet and the
//! walkers as discs ([`crate::sim::Shape::ray_hit`]), and the walkers in range as tracks.
//!
//! A scan costs one grid traversal per beam, stopped at the first blocked cell, the
//! beam's disc hit or the range, plus a few ray-disc tests per disc within range (those of
//! the beams in its angular shadow); `benches/scan.rs` measures it on the warehouse map.

use std::sync::atomic::{AtomicU64, Ordering};

use super::walkers::{RADIUS_M as WALKER_RADIUS_M, Walkers};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::map::{OccupancyGrid, cast_ray};
use crate::sim::Shape;
use crate::wire::{ObstaclesBody, TrackBody};

/// Everything the fleet senses with: the map (as the client read it), the lidar (none
/// without `--scan-beams`), the walkers (none without `--tracks`) and the robots' positions.
#[derive(Debug)]
pub struct Sensors {
    /// The map the beams are cast through.
    pub grid: OccupancyGrid,
    /// The lidar, when scanning.
    pub lidar: Option<Lidar>,
    /// How far the robots see walkers as tracks, metres (the lidar's range).
    pub range_m: Real,
    /// The walkers, when there are any.
    pub walkers: Option<Walkers>,
    /// Where the robots are.
    pub fleet: Fleet,
}

impl Sensors {
    /// What robot `index` at `pose` senses `t_s` seconds after the fleet set off: the scan
    /// (at most one point per beam) and the walkers whose surface is within range, as
    /// tracks with their ids and true velocities. Records the robot's position first.
    pub fn observe(&self, index: usize, pose: &Pose, t_s: Real) -> ObstaclesBody {
        let origin = pose.position();
        self.fleet.set(index, origin);
        let walkers = self.walkers.as_ref().map(|w| w.at(t_s)).unwrap_or_default();
        let mut obstacles = ObstaclesBody::default();
        if let Some(lidar) = &self.lidar {
            let mut discs: Vec<Shape> =
                walkers.iter().map(|w| Shape::circle(w.position.x, w.position.y, WALKER_RADIUS_M)).collect();
            // A walker over the robot (walkers never yield) is in its tracks, not its scan.
            discs.retain(|d| d.signed_distance(origin) > 0.0);
            self.fleet.others(index, origin, &mut discs);
            obstacles.points.reserve(lidar.beams());
            lidar.scan(&self.grid, pose, &discs, &mut obstacles.points);
        }
        obstacles.tracks = walkers
            .iter()
            .enumerate()
            .filter(|(_, w)| (w.position - origin).norm() - WALKER_RADIUS_M <= self.range_m)
            .map(|(i, w)| TrackBody {
                id: format!("walker-{i}"),
                x: w.position.x,
                y: w.position.y,
                radius: WALKER_RADIUS_M,
                vx: Some(w.velocity.x),
                vy: Some(w.velocity.y),
            })
            .collect();
        obstacles
    }
}

/// A 360-degree lidar: `beams` rays evenly spaced from the robot's heading, each reporting
/// its first hit within `range_m`.
#[derive(Clone, Debug)]
pub struct Lidar {
    range_m: Real,
    /// The beams' directions in the robot's frame, as (cos, sin).
    directions: Vec<(Real, Real)>,
}

impl Lidar {
    /// A lidar of `beams` rays (beam i at i / `beams` of a turn from the heading) seeing
    /// `range_m` metres.
    pub fn new(beams: usize, range_m: Real) -> Self {
        let directions = (0..beams)
            .map(|i| {
                let a = std::f64::consts::TAU * i as Real / beams as Real;
                (a.cos(), a.sin())
            })
            .collect();
        Self { range_m, directions }
    }

    /// Number of beams: the most points one scan reports.
    pub fn beams(&self) -> usize {
        self.directions.len()
    }

    /// Range, metres.
    pub fn range_m(&self) -> Real {
        self.range_m
    }

    /// The scan from `pose` on `grid` among `discs`, appended to `points` (world metres):
    /// for each beam, the nearest of its first blocked cell and its first disc, when one is
    /// within range; a beam that hits nothing adds nothing. A disc holding the sensor is
    /// hit at distance 0 by every beam: callers leave out the discs the robot is inside.
    ///
    /// Each disc within range is tested only against the beams inside its angular shadow
    /// (its bearing plus or minus asin(radius / distance), widened by a beam each side),
    /// and each beam's grid traversal stops at its disc hit, so discs cost a few ray-disc
    /// tests each rather than one per beam.
    pub fn scan(&self, grid: &OccupancyGrid, pose: &Pose, discs: &[Shape], points: &mut Vec<[Real; 2]>) {
        let beams = self.directions.len();
        let origin = pose.position();
        let (sin, cos) = pose.theta.sin_cos();
        let direction = |k: usize| {
            let (c, s) = self.directions[k];
            Vector2::new(cos * c - sin * s, sin * c + cos * s)
        };
        let mut disc_hit = vec![Real::INFINITY; beams];
        for disc in discs {
            for k in self.shadow(pose, disc).map(|k| k.rem_euclid(beams as i64) as usize) {
                if let Some(t) = disc.ray_hit(origin, direction(k), self.range_m) {
                    disc_hit[k] = disc_hit[k].min(t);
                }
            }
        }
        for (k, &disc) in disc_hit.iter().enumerate() {
            let dir = direction(k);
            let hit = match cast_ray(grid, origin, dir, disc.min(self.range_m)) {
                Some(wall) if wall < disc => Some(wall),
                _ => disc.is_finite().then_some(disc),
            };
            if let Some(t) = hit {
                let p = origin + dir * t;
                points.push([p.x, p.y]);
            }
        }
    }

    /// The beams that can hit `shape` from `pose`, as beam numbers to take modulo the
    /// beam count: none when its surface is out of range, every beam when the sensor is
    /// inside or the shape is not a disc, else the beams within its angular shadow and one
    /// more each side.
    fn shadow(&self, pose: &Pose, shape: &Shape) -> std::ops::Range<i64> {
        let beams = self.directions.len() as i64;
        let origin = pose.position();
        if beams == 0 || shape.signed_distance(origin) > self.range_m {
            return 0..0;
        }
        let Shape::Circle { center, radius_m } = *shape else { return 0..beams };
        let to = center - origin;
        let distance = to.norm();
        if distance <= radius_m {
            return 0..beams;
        }
        let step = std::f64::consts::TAU / beams as Real;
        let bearing = to.y.atan2(to.x) - pose.theta;
        let half = (radius_m / distance).asin();
        let lo = ((bearing - half) / step).floor() as i64 - 1;
        let hi = ((bearing + half) / step).ceil() as i64 + 1;
        if hi - lo + 1 >= beams { 0..beams } else { lo..hi + 1 }
    }
}

/// Where every robot of the load test is, shared by the session tasks: each writes its own
/// position after every update and reads the others' for its scan. A robot that has not
/// set off (or never started) is absent.
#[derive(Debug)]
pub struct Fleet {
    /// Per robot, x and y as `f64` bits; NaN when absent.
    positions: Vec<[AtomicU64; 2]>,
    radius_m: Real,
}

impl Fleet {
    /// `robots` absent robots, each a disc of `radius_m`.
    pub fn new(robots: usize, radius_m: Real) -> Self {
        let nan = Real::NAN.to_bits();
        Self {
            positions: (0..robots).map(|_| [AtomicU64::new(nan), AtomicU64::new(nan)]).collect(),
            radius_m,
        }
    }

    /// Records robot `index` at `position`.
    pub fn set(&self, index: usize, position: Point2) {
        if let Some([x, y]) = self.positions.get(index) {
            x.store(position.x.to_bits(), Ordering::Relaxed);
            y.store(position.y.to_bits(), Ordering::Relaxed);
        }
    }

    /// The other robots as discs, appended to `discs`, leaving out robot `index` itself and
    /// every robot whose body overlaps its own (the fleet's robots start on one spot and
    /// drive one route, and overlapping bodies would only fill the scan with points inside
    /// the robot).
    pub fn others(&self, index: usize, position: Point2, discs: &mut Vec<Shape>) {
        let apart = 2.0 * self.radius_m;
        for (i, [x, y]) in self.positions.iter().enumerate() {
            let other = Point2::new(
                Real::from_bits(x.load(Ordering::Relaxed)),
                Real::from_bits(y.load(Ordering::Relaxed)),
            );
            // NaN (absent) compares false, so absent robots are left out here too.
            if i != index && (other - position).norm() >= apart {
                discs.push(Shape::circle(other.x, other.y, self.radius_m));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    /// A 10 m x 10 m room at 0.1 m per cell with a one-cell wall all round.
    fn room() -> OccupancyGrid {
        let wall = "#".repeat(100);
        let inside = format!("#{}#", ".".repeat(98));
        let mut rows = vec![wall.as_str()];
        rows.extend(std::iter::repeat_n(inside.as_str(), 98));
        rows.push(wall.as_str());
        OccupancyGrid::from_ascii(&rows, 0.1)
    }

    #[test]
    fn beams_hit_the_walls_within_range_and_nothing_beyond() {
        let grid = room();
        let lidar = Lidar::new(4, 8.0);
        let mut points = Vec::new();
        lidar.scan(&grid, &Pose::new(2.0, 5.0, 0.0), &[], &mut points);
        // Forward (+x) the wall's inner face at 9.9 m is 7.9 m away; up and down it is 4.9 m;
        // backwards 1.9 m.
        let expect = [[9.9, 5.0], [2.0, 9.9], [0.1, 5.0], [2.0, 0.1]];
        assert_eq!(points.len(), 4);
        for (p, e) in points.iter().zip(expect) {
            assert_abs_diff_eq!(p[0], e[0], epsilon = 1e-9);
            assert_abs_diff_eq!(p[1], e[1], epsilon = 1e-9);
        }
        points.clear();
        Lidar::new(4, 5.0).scan(&grid, &Pose::new(2.0, 5.0, 0.0), &[], &mut points);
        assert_eq!(points.len(), 3, "the forward wall is out of range: {points:?}");
    }

    #[test]
    fn a_disc_in_front_of_the_wall_takes_the_beam() {
        let grid = room();
        let lidar = Lidar::new(8, 8.0);
        let mut points = Vec::new();
        // Heading +y: beam 0 points up, at a disc of radius 0.5 centred 3 m above.
        let pose = Pose::new(5.0, 2.0, std::f64::consts::FRAC_PI_2);
        lidar.scan(&grid, &pose, &[Shape::circle(5.0, 5.0, 0.5), Shape::circle(5.0, 9.5, 0.2)], &mut points);
        assert_eq!(points.len(), 8);
        assert_abs_diff_eq!(points[0][0], 5.0, epsilon = 1e-9);
        assert_abs_diff_eq!(points[0][1], 4.5, epsilon = 1e-9);
    }

    #[test]
    fn the_scan_sees_the_other_robots_as_discs() {
        let sensors = Sensors {
            grid: room(),
            lidar: Some(Lidar::new(4, 8.0)),
            range_m: 8.0,
            walkers: None,
            fleet: Fleet::new(2, 0.2),
        };
        // Robot 1 stands 2 m ahead of robot 0: beam 0 stops on its near side.
        sensors.fleet.set(1, Point2::new(4.0, 5.0));
        let seen = sensors.observe(0, &Pose::new(2.0, 5.0, 0.0), 0.0);
        assert_eq!(seen.points.len(), 4);
        assert_abs_diff_eq!(seen.points[0][0], 3.8, epsilon = 1e-9);
        assert!(seen.tracks.is_empty());
        // And robot 1, once it has observed, sees robot 0 behind it (beam 2).
        let seen = sensors.observe(1, &Pose::new(4.0, 5.0, 0.0), 0.0);
        assert_abs_diff_eq!(seen.points[2][0], 2.2, epsilon = 1e-9);
    }

    /// The scan as the plain rule says it: every beam cast through the map and tested
    /// against every disc.
    fn scan_every_disc(lidar: &Lidar, grid: &OccupancyGrid, pose: &Pose, discs: &[Shape]) -> Vec<[Real; 2]> {
        let origin = pose.position();
        let mut points = Vec::new();
        for &(c, s) in &lidar.directions {
            let (sin, cos) = pose.theta.sin_cos();
            let dir = Vector2::new(cos * c - sin * s, sin * c + cos * s);
            let wall = cast_ray(grid, origin, dir, lidar.range_m);
            let limit = wall.unwrap_or(lidar.range_m);
            let disc = discs.iter().filter_map(|d| d.ray_hit(origin, dir, limit)).reduce(Real::min);
            if let Some(t) = disc.or(wall) {
                let p = origin + dir * t;
                points.push([p.x, p.y]);
            }
        }
        points
    }

    #[test]
    fn testing_discs_only_in_their_shadow_scans_what_testing_every_beam_does() {
        use rand::{Rng, SeedableRng};
        let grid = room();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for beams in [1, 7, 180, 360] {
            let lidar = Lidar::new(beams, 6.0);
            for _ in 0..50 {
                let pose = Pose::new(
                    rng.random_range(1.0..9.0),
                    rng.random_range(1.0..9.0),
                    rng.random_range(-4.0..4.0),
                );
                let discs: Vec<Shape> = (0..12)
                    .map(|_| {
                        let (x, y) = (rng.random_range(0.0..10.0), rng.random_range(0.0..10.0));
                        Shape::circle(x, y, rng.random_range(0.05..1.0))
                    })
                    .filter(|d| d.signed_distance(pose.position()) > 0.0)
                    .collect();
                let mut points = Vec::new();
                lidar.scan(&grid, &pose, &discs, &mut points);
                assert_eq!(
                    points,
                    scan_every_disc(&lidar, &grid, &pose, &discs),
                    "{beams} beams at {pose:?}"
                );
            }
        }
    }

    #[test]
    fn the_fleet_leaves_out_the_robot_itself_absent_robots_and_overlapping_bodies() {
        let fleet = Fleet::new(4, 0.2);
        fleet.set(0, Point2::new(1.0, 1.0));
        fleet.set(1, Point2::new(1.3, 1.0));
        fleet.set(2, Point2::new(3.0, 1.0));
        let mut discs = Vec::new();
        fleet.others(0, Point2::new(1.0, 1.0), &mut discs);
        assert_eq!(discs, vec![Shape::circle(3.0, 1.0, 0.2)]);
    }
}

//! What a load-test robot senses: a lidar scan ray-cast at its pose through the map
//! ([`crate::map::cast_ray`]), which also hits the other robots of the fleet and the
//! walkers as discs ([`crate::sim::Shape::ray_hit`]), and the walkers in range as tracks.
//!
//! A scan costs one grid traversal per beam, stopped at the first blocked cell or at the
//! range, plus one ray-disc test per beam for each disc whose surface is within range
//! (`benches/scan.rs` measures it on the warehouse map).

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
    /// within range; a beam that hits nothing adds nothing. Discs whose surface lies beyond
    /// the range are skipped before any beam is cast. A disc holding the sensor is hit at
    /// distance 0 by every beam: callers leave out the discs the robot is inside.
    pub fn scan(&self, grid: &OccupancyGrid, pose: &Pose, discs: &[Shape], points: &mut Vec<[Real; 2]>) {
        let origin = pose.position();
        let range = self.range_m;
        let near: Vec<&Shape> = discs.iter().filter(|d| d.signed_distance(origin) <= range).collect();
        let (sin, cos) = pose.theta.sin_cos();
        for &(c, s) in &self.directions {
            let dir = Vector2::new(cos * c - sin * s, sin * c + cos * s);
            let wall = cast_ray(grid, origin, dir, range);
            let limit = wall.unwrap_or(range);
            let disc = near.iter().filter_map(|d| d.ray_hit(origin, dir, limit)).reduce(Real::min);
            if let Some(t) = disc.or(wall) {
                let hit = origin + dir * t;
                points.push([hit.x, hit.y]);
            }
        }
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

//! The named scenarios of `fusion-nav sim`: the experiments of the paper's section 5.2
//! (Figure 8) and 5.3 (Figure 10A and 10B), three more that isolate one behaviour each, and
//! seeded random worlds.
//!
//! Every scenario uses the default robot ([`RobotLimits::default`]: radius 0.2 m, 0.5 m/s),
//! a 0.1 s control period, a 5 m, 360-ray lidar and tracks without velocities (the
//! controller estimates them, as the paper's robot does). Moving obstacles are discs that
//! never yield. Coordinates are metres, map frame (x right, y up).
//!
//! | name | map | robot | unknown static | moving |
//! |---|---|---|---|---|
//! | `paper-fig8` | free 14 x 14 m, corner (-1.5, -1.5) | (0, 0) to (10, 10) | 11 discs r 0.3 from the MATLAB DWA demo's obstacle list | 3 discs r 0.3: one crossing ahead early, one crossing mid-way back and forth, one that approaches the goal and turns away |
//! | `head-on` | corridor 22 x 4 m | (0, 0) to (20, 0) | none | 1 pedestrian r 0.3 walking the centre line at 0.4 m/s straight at the robot |
//! | `opposite` | room 23 x 9 m | (0, 0) to (20, 0) | 3 (discs and a box) near the path | 3 discs r 0.3 at 0.3 m/s crossing the path ahead, heading 135 degrees off the robot's (against it) |
//! | `same` | room 23 x 9 m | (0, 0) to (20, 0) | 3 beside the path | 3 discs r 0.3 at 0.15 m/s ahead on the path, moving the same way, each turning off it after a while |
//! | `crossing` | room 23 x 9 m | (0, 0) to (20, 0) | none | 3 discs r 0.3 at 0.4 m/s walking back and forth across the path, perpendicular to it |
//! | `random` | generated warehouse 20 x 14 m | random, >= 8 m apart, with a global path | 2 to 5 random discs and boxes, never on the start or goal, never cutting the goal off | 2 to 4 discs walking back and forth on random open segments |

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{DynamicObstacle, Motion, PathEnd, SensorConfig, Shape, World};
use crate::geom::{Point2, Pose, Real, Vector2};
use crate::local::{Goal, RobotLimits};
use crate::map::{Cell, CellState, OccupancyGrid};
use crate::plan::{PlanRequest, PlannerKind, PlanningMap, plan};

/// The scenario names [`scenario()`] knows.
pub const SCENARIOS: [&str; 6] = ["paper-fig8", "head-on", "opposite", "same", "crossing", "random"];

/// Why a scenario could not be built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ScenarioError {
    /// No scenario has that name.
    #[error("unknown scenario {0:?} (known: paper-fig8, head-on, opposite, same, crossing, random)")]
    Unknown(String),
}

/// Builds a named scenario. `seed` only matters for `random`, which builds one world from it
/// (see [`random_worlds`] for a batch).
///
/// ```
/// let world = fusion_nav::sim::scenario("head-on", 0).unwrap();
/// assert_eq!(world.dynamic.len(), 1);
/// assert!(fusion_nav::sim::scenario("nope", 0).is_err());
/// ```
pub fn scenario(name: &str, seed: u64) -> Result<World, ScenarioError> {
    Ok(match name {
        "paper-fig8" => paper_fig8(),
        "head-on" => head_on(),
        "opposite" => opposite(),
        "same" => same(),
        "crossing" => crossing(),
        "random" => random_world(seed),
        _ => return Err(ScenarioError::Unknown(name.to_string())),
    })
}

/// `n` random worlds, the i-th built from `seed + i`.
pub fn random_worlds(seed: u64, n: usize) -> Vec<World> {
    (0..n as u64).map(|i| random_world(seed.wrapping_add(i))).collect()
}

/// A world with the defaults every scenario shares.
pub(super) fn world(name: &str, grid: OccupancyGrid, start: Pose, goal: Point2) -> World {
    World {
        name: name.to_string(),
        map: Arc::new(PlanningMap::new(grid)),
        unknown_static: Vec::new(),
        dynamic: Vec::new(),
        start,
        goal: Goal { position: goal, theta: None },
        robot: RobotLimits::default(),
        sensor: SensorConfig::default(),
        dt_s: 0.1,
        max_time_s: 180.0,
        goal_tolerance_m: 0.5,
    }
}

/// A free grid covering `[min, max]` at `res`.
fn free_grid(min: Point2, max: Point2, res: Real) -> OccupancyGrid {
    let w = ((max.x - min.x) / res).round() as usize;
    let h = ((max.y - min.y) / res).round() as usize;
    OccupancyGrid::free(w, h, res, min)
}

/// Marks every cell whose centre lies in the axis-aligned box `[lo, hi]` occupied.
pub(super) fn fill_box(grid: &mut OccupancyGrid, lo: Point2, hi: Point2) {
    let (a, b) = (grid.world_to_cell(lo), grid.world_to_cell(hi));
    for y in a.y..=b.y {
        for x in a.x..=b.x {
            let c = Cell::new(x, y);
            let p = grid.cell_center(c);
            if p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y {
                grid.set(c, CellState::Occupied);
            }
        }
    }
}

/// A room: a free grid with walls `wall_m` thick inside its border.
pub(super) fn room(min: Point2, max: Point2, res: Real, wall_m: Real) -> OccupancyGrid {
    let mut grid = free_grid(min, max, res);
    fill_box(&mut grid, min, Point2::new(max.x, min.y + wall_m));
    fill_box(&mut grid, Point2::new(min.x, max.y - wall_m), max);
    fill_box(&mut grid, min, Point2::new(min.x + wall_m, max.y));
    fill_box(&mut grid, Point2::new(max.x - wall_m, min.y), max);
    grid
}

/// A moving disc of radius 0.3 m.
pub(super) fn walker(
    id: &str,
    points: &[(Real, Real)],
    speed_mps: Real,
    delay_s: Real,
    end: PathEnd,
) -> DynamicObstacle {
    DynamicObstacle {
        id: id.to_string(),
        radius_m: 0.3,
        motion: Motion::Waypoints {
            points: points.iter().map(|&(x, y)| Point2::new(x, y)).collect(),
            speed_mps,
            delay_s,
            end,
        },
    }
}

/// `paper-fig8`: the paper's Figure 8 and the MATLAB DWA demo it follows. A free map
/// 14 x 14 m with its lower-left corner at (-1.5, -1.5); start (0, 0) heading +x, goal
/// (10, 10). Unknown static discs of radius 0.3 at eleven of the demo's obstacle points
/// ((0,2) (4,2) (4,4) (6,3) (7,4) (5,9) (6,8) (7,9) (8,8) (9,6) (9,11)); two sit on the
/// straight global path. Three moving discs (r 0.3): `d1` crosses the path ahead early
/// ((4.5, 0.5) to (0, 5) at 0.35 m/s, crossing near (2.5, 2.5)); `d2` walks back and forth
/// across the path mid-way ((8.6, 3.8) to (3.8, 8.6) at 0.3 m/s); `d3` sets off at 20 s
/// from (11.8, 7) towards the path near the goal, reaches (9.8, 8.6) and turns away to
/// (11.8, 9.8).
pub fn paper_fig8() -> World {
    let grid = free_grid(Point2::new(-1.5, -1.5), Point2::new(12.5, 12.5), 0.1);
    let mut w = world("paper-fig8", grid, Pose::new(0.0, 0.0, 0.0), Point2::new(10.0, 10.0));
    let demo = [
        (0.0, 2.0),
        (4.0, 2.0),
        (4.0, 4.0),
        (6.0, 3.0),
        (7.0, 4.0),
        (5.0, 9.0),
        (6.0, 8.0),
        (7.0, 9.0),
        (8.0, 8.0),
        (9.0, 6.0),
        (9.0, 11.0),
    ];
    w.unknown_static = demo.iter().map(|&(x, y)| Shape::circle(x, y, 0.3)).collect();
    w.dynamic = vec![
        walker("d1", &[(4.5, 0.5), (0.0, 5.0)], 0.35, 0.0, PathEnd::Stop),
        walker("d2", &[(8.6, 3.8), (3.8, 8.6)], 0.3, 0.0, PathEnd::Reverse),
        walker("d3", &[(11.8, 7.0), (9.8, 8.6), (11.8, 9.8)], 0.3, 20.0, PathEnd::Stop),
    ];
    w
}

/// `head-on`: a corridor with 4 m of free width (walls 1 m thick; free space x in [-1, 21],
/// y in [-2, 2]); start (0, 0) heading +x, goal (20, 0). One pedestrian (r 0.3) walks the
/// centre line from (18, 0) to (-0.5, 0) at 0.4 m/s, straight at the robot, and stops
/// there. Waiting is wrong here: the robot must step aside (there is room: 1.7 m beside
/// the pedestrian on either side).
pub fn head_on() -> World {
    let grid = room(Point2::new(-2.0, -3.0), Point2::new(22.0, 3.0), 0.1, 1.0);
    let mut w = world("head-on", grid, Pose::new(0.0, 0.0, 0.0), Point2::new(20.0, 0.0));
    w.dynamic = vec![walker("pedestrian", &[(18.0, 0.0), (-0.5, 0.0)], 0.4, 0.0, PathEnd::Stop)];
    w
}

/// The room of `opposite`, `same` and `crossing`: 24 x 10 m with its lower-left corner at
/// (-2, -5) and 0.5 m walls (free x in [-1.5, 21.5], y in [-4.5, 4.5]); start (0, 0) heading
/// +x, goal (20, 0): the global path is the line y = 0.
fn hall(name: &str) -> World {
    let grid = room(Point2::new(-2.0, -5.0), Point2::new(22.0, 5.0), 0.1, 0.5);
    world(name, grid, Pose::new(0.0, 0.0, 0.0), Point2::new(20.0, 0.0))
}

/// `opposite` (Figure 10A): the hall, three unknown static obstacles near the path (a disc
/// r 0.4 at (3.5, 0.3), a 0.8 m box at (9, -0.4), a disc r 0.4 at (14, 0.3)), and three
/// moving discs (r 0.3, 0.3 m/s) that walk from upper right to lower left at 135 degrees to
/// the robot's heading (against it), crossing the path ahead of it at x = 6, 11.5 and 16.5
/// and stopping as far beyond it as they started before it: `o1` starts 4.2 m before the
/// path at 2 s, `o2` and `o3` 5.7 m before it at 19 s and 40 s, so that each reaches the path
/// when a robot cruising at about 0.3 m/s, waiting for the one before, is a couple of metres
/// short of the crossing; each takes about 9 s to cross the 2.8 m band around the path.
pub fn opposite() -> World {
    let mut w = hall("opposite");
    w.unknown_static =
        vec![Shape::circle(3.5, 0.3, 0.4), Shape::rect(9.0, -0.4, 0.8, 0.8), Shape::circle(14.0, 0.3, 0.4)];
    let cross = |id: &str, x: Real, a: Real, delay_s: Real| {
        walker(id, &[(x + a, a), (x - a, -a)], 0.3, delay_s, PathEnd::Stop)
    };
    w.dynamic = vec![cross("o1", 6.0, 3.0, 2.0), cross("o2", 11.5, 4.0, 19.0), cross("o3", 16.5, 4.0, 40.0)];
    w
}

/// `same` (Figure 10B): the hall, three unknown static obstacles beside the path (discs r
/// 0.4 at (4, -1.3) and (9.5, 1.3), a 0.8 m box at (15.5, -1.3)), and three moving discs
/// (r 0.3, 0.15 m/s, well under the robot's speed) on the path ahead of it, moving the same
/// way (+x): they start at x = 2.5, 5.5 and 8.5 and each turns off the path (to (7.8, 3.5),
/// (13.8, -3.5) and (18.8, 3.5)) after reaching x = 7, 13 and 18, so the robot catches up
/// with each and follows it in turn.
pub fn same() -> World {
    let mut w = hall("same");
    w.unknown_static =
        vec![Shape::circle(4.0, -1.3, 0.4), Shape::circle(9.5, 1.3, 0.4), Shape::rect(15.5, -1.3, 0.8, 0.8)];
    w.dynamic = vec![
        walker("s1", &[(2.5, 0.0), (7.0, 0.0), (7.8, 3.5)], 0.15, 0.0, PathEnd::Stop),
        walker("s2", &[(5.5, 0.0), (13.0, 0.0), (13.8, -3.5)], 0.15, 0.0, PathEnd::Stop),
        walker("s3", &[(8.5, 0.0), (18.0, 0.0), (18.8, 3.5)], 0.15, 0.0, PathEnd::Stop),
    ];
    w.max_time_s = 240.0;
    w
}

/// `crossing`: the hall with three moving discs (r 0.3, 0.4 m/s) walking back and forth
/// across the path, perpendicular to it, between y = -3.5 and y = 3.5 at x = 5, 10 and 15,
/// in different phases (the first starts below the path walking up, the second above
/// walking down, the third at y = -1.5 walking up).
pub fn crossing() -> World {
    let mut w = hall("crossing");
    w.dynamic = vec![
        walker("c1", &[(5.0, -3.5), (5.0, 3.5)], 0.4, 0.0, PathEnd::Reverse),
        walker("c2", &[(10.0, 3.5), (10.0, -3.5)], 0.4, 0.0, PathEnd::Reverse),
        walker("c3", &[(15.0, -1.5), (15.0, 3.5), (15.0, -3.5), (15.0, -1.5)], 0.4, 0.0, PathEnd::Loop),
    ];
    w
}

/// The map of the `random` worlds: a 20 x 14 m warehouse (lower-left corner at the
/// origin, 0.1 m cells, 0.3 m outer walls) with two rows of three shelves (3 x 1.2 m)
/// and a pillar; aisles are at least 2.4 m wide.
pub fn warehouse_grid() -> OccupancyGrid {
    let mut grid = room(Point2::origin(), Point2::new(20.0, 14.0), 0.1, 0.3);
    for &y in &[4.0, 9.2] {
        for &x in &[3.0, 8.5, 14.0] {
            fill_box(&mut grid, Point2::new(x, y), Point2::new(x + 3.0, y + 1.2));
        }
    }
    fill_box(&mut grid, Point2::new(9.6, 6.9), Point2::new(10.4, 7.3));
    grid
}

/// One random world from `seed` on [`warehouse_grid`]. Start and goal: free points with at
/// least 0.6 m clearance, at least 8 m apart, with a global path for the robot (the
/// classic planner with a 0.3 m radius). Unknown static: 2 to 5 discs (r 0.2 to 0.4) and
/// boxes (0.4 to 0.8 m sides), each at least 1.5 m from the start and goal and 0.8 m from
/// the walls, kept only if the goal stays reachable with them (0.3 m radius). Moving: 2 to 4
/// discs (r 0.25 to 0.35, 0.2 to 0.5 m/s) walking back and forth on straight segments 3 to
/// 10 m long with at least 0.8 m of clearance to walls and unknown obstacles on either side
/// (room for the robot to pass keeping a 0.3 m gap), that stay 1.5 m from the start and 1 m
/// from the goal.
pub fn random_world(seed: u64) -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let grid = warehouse_grid();
    let map = PlanningMap::new(grid.clone());
    let (lo, hi) = grid.bounds();
    let clearance_of = |m: &PlanningMap, p: Point2| m.clearance(false).clearance_at(p);
    let sample =
        |rng: &mut ChaCha8Rng| Point2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
    let reachable = |m: &PlanningMap, a: Point2, b: Point2| {
        let mut request = PlanRequest::new(a, b);
        request.planner = PlannerKind::Classic;
        request.robot_radius_m = 0.3;
        plan(m, &request).is_ok()
    };

    // Start and goal.
    let (start, goal) = loop {
        let (a, b) = (sample(&mut rng), sample(&mut rng));
        if clearance_of(&map, a) >= 0.6
            && clearance_of(&map, b) >= 0.6
            && (a - b).norm() >= 8.0
            && reachable(&map, a, b)
        {
            break (a, b);
        }
    };
    let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);

    // Unknown static obstacles, each kept only if the goal stays reachable.
    let mut shapes: Vec<Shape> = Vec::new();
    let n_static = rng.random_range(2..=5);
    let mut tries = 0;
    while shapes.len() < n_static && tries < 200 {
        tries += 1;
        let c = sample(&mut rng);
        let shape = if rng.random_bool(0.5) {
            Shape::circle(c.x, c.y, rng.random_range(0.2..0.4))
        } else {
            Shape::Rect {
                center: c,
                half_extents_m: Vector2::new(rng.random_range(0.2..0.4), rng.random_range(0.2..0.4)),
                angle_rad: rng.random_range(0.0..std::f64::consts::PI),
            }
        };
        let size = match shape {
            Shape::Circle { radius_m, .. } => radius_m,
            Shape::Rect { half_extents_m, .. } => half_extents_m.norm(),
        };
        if clearance_of(&map, c) < size + 0.8
            || shape.signed_distance(start) < 1.5
            || shape.signed_distance(goal) < 1.5
        {
            continue;
        }
        let mut with = shapes.clone();
        with.push(shape);
        if reachable(&PlanningMap::new(rasterize(&grid, &with)), start, goal) {
            shapes = with;
        }
    }
    let truth = PlanningMap::new(rasterize(&grid, &shapes));

    // Moving obstacles on open segments.
    let n_dynamic = rng.random_range(2..=4);
    let dynamic = place_walkers(&mut rng, &truth, WalkerRules::RANDOM, n_dynamic, 2000, start, goal);

    let mut w = world("random", grid, Pose::new(start.x, start.y, theta), goal);
    w.unknown_static = shapes;
    w.dynamic = dynamic;
    w
}

/// How [`place_walkers`] picks walkers' segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct WalkerRules {
    /// Clearance every point of a segment needs beyond the walker's radius, metres (room
    /// for the robot to pass beside it).
    pub side_room_m: Real,
    /// Distance a segment keeps from the start beyond the walker's radius, metres.
    pub start_room_m: Real,
    /// Distance a segment keeps from the goal beyond the walker's radius, metres.
    pub goal_room_m: Real,
}

impl WalkerRules {
    /// The rules of the `random` worlds.
    pub const RANDOM: Self = Self { side_room_m: 0.8, start_room_m: 1.5, goal_room_m: 1.0 };
}

/// Up to `n` walkers drawn from `rng` on `truth`'s free space within at most `tries`
/// draws: discs (r 0.25 to 0.35, 0.2 to 0.5 m/s) walking back and forth on straight
/// segments 3 to 10 m long that keep `rules`' room, ids `m1`, `m2`, ...
pub(super) fn place_walkers(
    rng: &mut ChaCha8Rng,
    truth: &PlanningMap,
    rules: WalkerRules,
    n: usize,
    tries: usize,
    start: Point2,
    goal: Point2,
) -> Vec<DynamicObstacle> {
    let (lo, hi) = truth.grid().bounds();
    let clearance = truth.clearance(false);
    let mut dynamic = Vec::new();
    let mut tried = 0;
    while dynamic.len() < n && tried < tries {
        tried += 1;
        let radius_m = rng.random_range(0.25..0.35);
        let a = Point2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
        let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let len = rng.random_range(3.0..10.0);
        let b = a + Vector2::new(heading.cos(), heading.sin()) * len;
        let samples = (len / 0.1).ceil() as usize;
        let open = (0..=samples).all(|i| {
            let p = a + (b - a) * (i as Real / samples as Real);
            clearance.clearance_at(p) >= radius_m + rules.side_room_m
        });
        if !open
            || segment_distance(start, a, b) < radius_m + rules.start_room_m
            || segment_distance(goal, a, b) < radius_m + rules.goal_room_m
        {
            continue;
        }
        let (a, b) = if rng.random_bool(0.5) { (a, b) } else { (b, a) };
        dynamic.push(DynamicObstacle {
            id: format!("m{}", dynamic.len() + 1),
            radius_m,
            motion: Motion::Waypoints {
                points: vec![a, b],
                speed_mps: rng.random_range(0.2..0.5),
                delay_s: 0.0,
                end: PathEnd::Reverse,
            },
        });
    }
    dynamic
}

/// The grid with the shapes burnt in (cells whose centre is inside or within half a cell).
fn rasterize(grid: &OccupancyGrid, shapes: &[Shape]) -> OccupancyGrid {
    let mut out = grid.clone();
    let half = 0.5 * grid.resolution_m();
    for i in 0..grid.len() {
        let c = grid.cell_of(i);
        let p = grid.cell_center(c);
        if shapes.iter().any(|s| s.signed_distance(p) <= half) {
            out.set(c, CellState::Occupied);
        }
    }
    out
}

/// Distance from `p` to the segment `ab`.
fn segment_distance(p: Point2, a: Point2, b: Point2) -> Real {
    let ab = b - a;
    let t =
        if ab.norm_squared() > 0.0 { ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

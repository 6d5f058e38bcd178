//! A world on a user's map (`fusion-nav sim --map FILE`): the map as the planner knows it,
//! no unknown static obstacles, and seeded random walkers on its free space.
//!
//! The walkers are placed as in the `random` worlds ([`scenario`](mod@super::scenario)): discs of radius
//! 0.25 to 0.35 m walking back and forth at 0.2 to 0.5 m/s on straight segments 3 to 10 m
//! long, but they only need 0.5 m of clearance beyond their radius along the segment (room
//! for the default robot, 0.4 m wide, to pass with a gap), 1.5 m from the start and 1 m
//! from the goal. A map too tight for that gets fewer walkers than asked for
//! ([`MapWorld::walkers_placed`]). Everything is a pure function of the grid, the poses,
//! the count and the seed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::World;
use super::scenario::{WalkerRules, place_walkers, world};
use crate::geom::{Point2, Pose, Real};
use crate::local::NavigatorConfig;
use crate::map::OccupancyGrid;
use crate::plan::{PlanError, PlanRequest, PlannerKind, plan};

/// The room walkers keep on a user's map.
const MAP_WALKERS: WalkerRules = WalkerRules { side_room_m: 0.5, start_room_m: 1.5, goal_room_m: 1.0 };

/// Draws per walker asked for before [`map_world`] settles for fewer.
const TRIES_PER_WALKER: usize = 2000;

/// Most walkers one world may ask for.
pub const MAX_WALKERS: usize = 64;

/// A world built on a user's map, and what was placed in it.
#[derive(Clone, Debug)]
pub struct MapWorld {
    /// The world.
    pub world: World,
    /// How many walkers could be placed (at most the number asked for).
    pub walkers_placed: usize,
}

/// Why a world cannot be built on a map.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MapWorldError {
    /// The default robot has no global path from the start to the goal on the map (the
    /// planner's reason: outside the map, occupied, unknown, too close, unreachable...).
    #[error(
        "no global path for the robot (radius {radius_m:.2} m plus its {margin_m:.2} m margin): {reason}"
    )]
    NoPath {
        /// Why.
        reason: PlanError,
        /// The robot radius, metres.
        radius_m: Real,
        /// The planner's margin beyond it, metres.
        margin_m: Real,
    },
    /// More walkers than [`MAX_WALKERS`] were asked for.
    #[error("at most {MAX_WALKERS} walkers, got {0}")]
    TooManyWalkers(usize),
}

/// A world named `name` on `grid`: the default robot from `start` to `goal` (heading
/// `goal_theta` there when given), `walkers` random walkers drawn from `seed`, a 0.1 s
/// control period and a time limit of 180 s or 10 s per metre of the global path, whichever
/// is longer. Fails when the robot has no global path.
///
/// ```
/// use fusion_nav::geom::{Point2, Pose};
/// use fusion_nav::map::OccupancyGrid;
/// use fusion_nav::sim::map_world;
/// let grid = OccupancyGrid::free(200, 100, 0.1, Point2::origin());
/// let built = map_world("open", grid.clone(), Pose::new(1.0, 5.0, 0.0), Point2::new(19.0, 5.0), None, 2, 7).unwrap();
/// assert_eq!(built.world.dynamic.len(), built.walkers_placed);
/// let again = map_world("open", grid, Pose::new(1.0, 5.0, 0.0), Point2::new(19.0, 5.0), None, 2, 7).unwrap();
/// assert_eq!(format!("{:?}", built.world.dynamic), format!("{:?}", again.world.dynamic));
/// ```
pub fn map_world(
    name: &str,
    grid: OccupancyGrid,
    start: Pose,
    goal: Point2,
    goal_theta: Option<Real>,
    walkers: usize,
    seed: u64,
) -> Result<MapWorld, MapWorldError> {
    if walkers > MAX_WALKERS {
        return Err(MapWorldError::TooManyWalkers(walkers));
    }
    let mut world = world(name, grid, start, goal);
    world.goal.theta = goal_theta;
    let navigator = NavigatorConfig::default();
    let (radius_m, margin_m) = (world.robot.radius_m, navigator.plan_margin_m);
    let mut request = PlanRequest::new(start.position(), goal);
    request.planner = PlannerKind::Classic;
    request.robot_radius_m = radius_m + margin_m;
    let path =
        plan(&world.map, &request).map_err(|reason| MapWorldError::NoPath { reason, radius_m, margin_m })?;
    world.max_time_s = world.max_time_s.max(10.0 * path.smoothed.length_m);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    world.dynamic = place_walkers(
        &mut rng,
        &world.map,
        MAP_WALKERS,
        walkers,
        TRIES_PER_WALKER * walkers,
        start.position(),
        goal,
    );
    let walkers_placed = world.dynamic.len();
    Ok(MapWorld { world, walkers_placed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walkers_keep_their_room_and_an_unreachable_goal_is_refused() {
        let grid = OccupancyGrid::free(200, 100, 0.1, Point2::origin());
        let (start, goal) = (Pose::new(1.0, 5.0, 0.0), Point2::new(19.0, 5.0));
        let built = map_world("open", grid.clone(), start, goal, Some(1.0), 4, 3).unwrap();
        assert_eq!(built.walkers_placed, 4);
        assert_eq!(built.world.goal.theta, Some(1.0));
        for walker in &built.world.dynamic {
            let super::super::Motion::Waypoints { points, .. } = &walker.motion else { panic!("waypoints") };
            for p in points {
                let room = built.world.map.clearance(false).clearance_at(*p);
                assert!(room >= walker.radius_m + 0.5, "{p:?} has {room} m");
            }
        }
        let other_seed = map_world("open", grid.clone(), start, goal, None, 4, 4).unwrap();
        assert_ne!(format!("{:?}", built.world.dynamic), format!("{:?}", other_seed.world.dynamic));

        let walled = OccupancyGrid::from_ascii(&["....#....", "....#....", "....#....", "....#...."], 1.0);
        let error = map_world("walled", walled, Pose::new(1.5, 1.5, 0.0), Point2::new(7.5, 1.5), None, 1, 0);
        assert!(matches!(
            error,
            Err(MapWorldError::NoPath { reason: PlanError::GoalUnreachable { .. }, .. })
        ));
        assert!(matches!(
            map_world("open", grid, start, goal, None, MAX_WALKERS + 1, 0),
            Err(MapWorldError::TooManyWalkers(_))
        ));
    }
}

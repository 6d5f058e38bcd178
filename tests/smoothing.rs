//! Black-box tests of post-processing and smoothing through `plan()`, and of the
//! `plan --json` object ([`fusion_nav::wire::PlanResponse`]).

use fusion_nav::geom::{Point2, Real};
use fusion_nav::map::{Cell, CellState, ClearanceMap, OccupancyGrid};
use fusion_nav::plan::postprocess::segment_is_free;
use fusion_nav::plan::smooth::CornerOutcome;
use fusion_nav::plan::{Plan, PlanRequest, PlannerKind, PlanningMap, SmoothOptions, plan};
use fusion_nav::wire::PlanResponse;
use proptest::prelude::*;
use proptest::strategy::ValueTree;

/// Curvature of the circle through three points (Menger curvature), 1/m.
fn three_point_curvature(a: Point2, b: Point2, c: Point2) -> Real {
    let (ab, bc, ca) = ((b - a).norm(), (c - b).norm(), (a - c).norm());
    let cross = (b - a).x * (c - a).y - (b - a).y * (c - a).x;
    if ab * bc * ca <= 1e-15 {
        return 0.0;
    }
    2.0 * cross.abs() / (ab * bc * ca)
}

/// The collision oracle, independent of `ClearanceMap` and `segment_is_free`: the path is
/// sampled every tenth of a cell, and at every sample
/// - the cell holding it has clearance >= r by brute force: its centre is at least
///   r + res/2 from every blocked cell's centre (cells off the grid block), the contract of
///   the inflated map;
/// - the robot's disc overlaps no blocked cell's square by more than res (sqrt 2 - 1/2),
///   the geometric consequence of that contract (a point lies within res sqrt 2 / 2 of its
///   cell's centre, and a square reaches as far from its own), measured exactly.
///
/// Returns the first sample that breaks either, with what broke.
fn collision(grid: &OccupancyGrid, points: &[Point2], radius_m: Real) -> Option<String> {
    let res = grid.resolution_m();
    let reach = ((radius_m + res) / res).ceil() as i32 + 1;
    let blocked = |c: Cell| grid.state(c).is_none_or(|s| s != CellState::Free);
    let slack = res * (std::f64::consts::SQRT_2 - 0.5);
    for w in points.windows(2) {
        let n = (((w[1] - w[0]).norm() / (res / 10.0)).ceil() as usize).max(1);
        for i in 0..=n {
            let p = w[0] + (w[1] - w[0]) * (i as Real / n as Real);
            let cell = grid.world_to_cell(p);
            let centre = grid.cell_center(cell);
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let b = Cell::new(cell.x + dx, cell.y + dy);
                    if !blocked(b) {
                        continue;
                    }
                    let bc = grid.cell_center(b);
                    if (bc - centre).norm() < radius_m + res / 2.0 - 1e-9 {
                        return Some(format!("sample {p:?}: its cell {cell:?} is within r of blocked {b:?}"));
                    }
                    let gap = ((p.x - bc.x).abs() - res / 2.0)
                        .max(0.0)
                        .hypot(((p.y - bc.y).abs() - res / 2.0).max(0.0));
                    if gap < radius_m - slack - 1e-9 {
                        return Some(format!(
                            "sample {p:?} is {gap} m from blocked {b:?}, radius {radius_m}"
                        ));
                    }
                }
            }
        }
    }
    None
}

/// The largest curvature of the sampled path between samples `range`, measured from the
/// samples themselves (three-point circles), 1/m.
fn sampled_peak_curvature(points: &[Point2], range: std::ops::Range<usize>) -> Real {
    let (lo, hi) = (range.start.max(1), range.end.min(points.len().saturating_sub(1)));
    (lo..hi).map(|i| three_point_curvature(points[i - 1], points[i], points[i + 1])).fold(0.0, Real::max)
}

/// Checks every property the smoothing promises on one plan.
fn check_plan(plan: &Plan, request: &PlanRequest, grid: &OccupancyGrid) -> Result<(), TestCaseError> {
    let r = request.robot_radius_m;
    for (name, path) in [("simplified", &plan.simplified), ("smoothed", &plan.smoothed)] {
        if let Some(what) = collision(grid, &path.points, r) {
            return Err(TestCaseError::fail(format!("{name}: {what}")));
        }
        prop_assert!((path.points[0] - request.start).norm() < 1e-9, "{name} does not start at the start");
        prop_assert!(
            (path.points[path.points.len() - 1] - request.goal).norm() < 1e-9,
            "{name} misses the goal"
        );
    }
    // Samples where the curve is not full size (tightened, shrunk to fit, or a sharp
    // corner) are exempt from the curvature limit.
    let points = &plan.smoothed.points;
    let mut exempt = vec![false; points.len()];
    for corner in &plan.smoothing.corners {
        let full = corner.outcome == CornerOutcome::Smoothed && !corner.limited_by_segments;
        if !full {
            for e in &mut exempt[corner.samples.clone()] {
                *e = true;
            }
        }
    }
    let kappa = request.smooth.max_curvature;
    for i in 1..points.len().saturating_sub(1) {
        if exempt[i - 1] || exempt[i] || exempt[i + 1] {
            continue;
        }
        let k = three_point_curvature(points[i - 1], points[i], points[i + 1]);
        prop_assert!(k <= kappa * 1.05 + 1e-9, "sample {i}: curvature {k} over the limit {kappa}");
    }
    // A full-size corner peaks at the limit: measured on the samples, which straddle the
    // joint where the peak is (a sampled circle reads a little under it).
    for corner in &plan.smoothing.corners {
        if corner.outcome == CornerOutcome::Smoothed
            && !corner.limited_by_segments
            && corner.samples.len() >= 5
        {
            let peak = sampled_peak_curvature(points, corner.samples.clone());
            prop_assert!(
                peak >= kappa * 0.9 && peak <= kappa * 1.05 + 1e-9,
                "corner {:?}: sampled peak {peak}",
                corner
            );
        }
    }
    // The report agrees with itself.
    let s = &plan.smoothing;
    prop_assert_eq!(s.smoothed + s.tightened + s.kept_sharp, s.corners.len());
    prop_assert_eq!(plan.smoothed.turning_points, s.corners.len());
    Ok(())
}

/// A random grid with a random free start and goal (cell centres).
fn scenario() -> impl Strategy<Value = (OccupancyGrid, Cell, Cell, Real, Real)> {
    (
        8usize..28,
        8usize..28,
        prop::sample::select(vec![0.05, 0.1, 1.0]),
        0.0..0.35f64,
        any::<u64>(),
        0usize..3,
        0.1..1.0f64,
    )
        .prop_map(|(w, h, res, density, seed, radius_cells, kappa_cells)| {
            // A small deterministic generator, so the case is reproducible from the seed.
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state
            };
            let cells: Vec<CellState> = (0..w * h)
                .map(|_| {
                    if (next() % 1000) as f64 / 1000.0 < density {
                        CellState::Occupied
                    } else {
                        CellState::Free
                    }
                })
                .collect();
            let mut grid =
                OccupancyGrid::try_new(w, h, res, Point2::new(-1.0, 2.0), cells).expect("well-formed");
            // Start and goal at least two cells from any obstacle and the map edge, so that
            // every radius drawn below fits there.
            let mut pick =
                || Cell::new(2 + (next() % (w as u64 - 4)) as i32, 2 + (next() % (h as u64 - 4)) as i32);
            let (start, goal) = (pick(), pick());
            for c in [start, goal] {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        grid.set(Cell::new(c.x + dx, c.y + dy), CellState::Free);
                    }
                }
            }
            let radius = radius_cells as Real * 0.5 * res;
            (grid, start, goal, radius, kappa_cells / res)
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn simplified_and_smoothed_paths_are_collision_free_and_curvature_bounded(
        (grid, start, goal, radius, kappa) in scenario(),
        classic in any::<bool>(),
    ) {
        let mut request = PlanRequest::new(grid.cell_center(start), grid.cell_center(goal));
        request.planner = if classic { PlannerKind::Classic } else { PlannerKind::Improved };
        request.robot_radius_m = radius;
        request.smooth = SmoothOptions { max_curvature: kappa, sample_spacing_m: grid.resolution_m() / 5.0 };
        let reachable = reachable_by_brute_force(&grid, start, goal, radius);
        let map = PlanningMap::new(grid.clone());
        match plan(&map, &request) {
            Ok(plan) => {
                prop_assert!(reachable, "a plan where the oracle finds no way");
                check_plan(&plan, &request, &grid)?;
            }
            Err(error) => {
                prop_assert!(!reachable, "no plan ({error}) where the oracle finds a way");
                prop_assert!(matches!(error, fusion_nav::plan::PlanError::GoalUnreachable { .. }), "{error}");
            }
        }
    }
}

#[test]
fn the_property_test_checks_plans_not_only_failures() {
    // The property test asserts a plan exactly where the oracle finds a way; here the same
    // strategy, drawn with a fixed seed, must give a way in most cases, so that the test
    // checks plans and not only refusals.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let (mut found, mut total) = (0, 0);
    for _ in 0..100 {
        let (grid, start, goal, radius, _) = scenario().new_tree(&mut runner).unwrap().current();
        total += 1;
        found += usize::from(reachable_by_brute_force(&grid, start, goal, radius));
    }
    assert!(found * 2 >= total, "{found} of {total} drawn cases have a way: the strategy is too dense");
}

/// The reachability oracle: breadth-first search over the cells whose brute-force clearance
/// is >= r, 8-connected, a diagonal only when both orthogonal neighbours are passable.
fn reachable_by_brute_force(grid: &OccupancyGrid, start: Cell, goal: Cell, radius_m: Real) -> bool {
    let res = grid.resolution_m();
    let reach = ((radius_m + res) / res).ceil() as i32 + 1;
    let blocked = |c: Cell| grid.state(c).is_none_or(|s| s != CellState::Free);
    let passable = |c: Cell| {
        grid.contains(c)
            && !blocked(c)
            && (-reach..=reach).all(|dy| {
                (-reach..=reach).all(|dx| {
                    let b = Cell::new(c.x + dx, c.y + dy);
                    !blocked(b)
                        || (grid.cell_center(b) - grid.cell_center(c)).norm() >= radius_m + res / 2.0 - 1e-9
                })
            })
    };
    let mut seen = std::collections::HashSet::from([start]);
    let mut queue = std::collections::VecDeque::from([start]);
    while let Some(c) = queue.pop_front() {
        if c == goal {
            return true;
        }
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let n = Cell::new(c.x + dx, c.y + dy);
            let diagonal_ok = dx == 0
                || dy == 0
                || (passable(Cell::new(c.x + dx, c.y)) && passable(Cell::new(c.x, c.y + dy)));
            if diagonal_ok && passable(n) && seen.insert(n) {
                queue.push_back(n);
            }
        }
    }
    false
}

/// A winding map with long segments: most corners get full-size curves.
fn open_map() -> OccupancyGrid {
    OccupancyGrid::from_ascii(
        &[
            "..............................",
            "..............................",
            "..........#########...........",
            "..........#########...........",
            "..............................",
            "..............................",
            "#######################.......",
            "..............................",
            "..............................",
            "..............................",
            "..........##########..........",
            "..........##########..........",
            "..............................",
            "..............................",
        ],
        0.5,
    )
}

#[test]
fn corners_on_an_open_map_are_rounded_at_the_limit() {
    let map = PlanningMap::new(open_map());
    let mut request = PlanRequest::new(Point2::new(0.25, 0.25), Point2::new(0.25, 6.75));
    request.planner = PlannerKind::Classic;
    request.robot_radius_m = 0.25;
    request.smooth = SmoothOptions { max_curvature: 0.8, sample_spacing_m: 0.05 };
    let plan = plan(&map, &request).expect("a path exists");
    assert!(plan.smoothing.corners.len() >= 2, "{:?}", plan.smoothing);
    assert!(plan.smoothing.smoothed >= 1, "{:?}", plan.smoothing);
    assert!(plan.smoothed.length_m <= plan.simplified.length_m + 1e-9);
    assert!(plan.simplified.length_m <= plan.raw.length_m + 1e-9);
    assert!(plan.simplified.turning_points <= plan.raw.turning_points);
    check_plan(&plan, &request, &open_map()).expect("properties hold");
}

#[test]
fn plan_json_has_the_contract_keys() {
    let map = PlanningMap::new(open_map());
    let mut request = PlanRequest::new(Point2::new(0.25, 0.25), Point2::new(14.75, 6.75));
    request.planner = PlannerKind::Classic;
    let plan = plan(&map, &request).expect("a path exists");
    let value = serde_json::to_value(PlanResponse::from(&plan)).expect("serialises");
    for key in ["found", "planner", "fallback", "search", "paths"] {
        assert!(value.get(key).is_some(), "missing {key}");
    }
    assert_eq!(value["found"], true);
    assert_eq!(value["planner"], "classic");
    for key in ["expanded", "opened", "time_ms"] {
        assert!(value["search"][key].is_number(), "search.{key}");
    }
    for kind in ["raw", "simplified", "smoothed"] {
        let path = &value["paths"][kind];
        for key in ["length_m", "turning_angle_deg"] {
            assert!(path[key].is_f64(), "paths.{kind}.{key}");
        }
        assert!(path["turning_points"].is_u64(), "paths.{kind}.turning_points");
        let points = path["points"].as_array().expect("points is an array");
        assert!(points.len() >= 2);
        assert!(points.iter().all(|p| p.as_array().is_some_and(|xy| xy.len() == 2 && xy[0].is_f64())));
    }
    let first = &value["paths"]["smoothed"]["points"][0];
    assert!((first[0].as_f64().unwrap() - 0.25).abs() < 1e-6);
    // Round trip: the service's clients can read it back.
    let back: PlanResponse = serde_json::from_value(value).expect("deserialises");
    assert_eq!(back, PlanResponse::from(&plan));
}

#[test]
fn turtlebot_world_plan_smooths_within_the_map() {
    let grid = fusion_nav::map::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/maps/ros/turtlebot3_world/map.yaml"
    )))
    .expect("the TurtleBot3 ROS map loads");
    let map = PlanningMap::new(grid);
    for planner in [PlannerKind::Classic, PlannerKind::Improved] {
        let mut request = PlanRequest::new(Point2::new(-1.9, -0.5), Point2::new(1.9, 0.5));
        request.planner = planner;
        request.robot_radius_m = 0.1;
        let plan = plan(&map, &request).expect("a path exists");
        assert_eq!(collision(map.grid(), &plan.smoothed.points, 0.1), None);
        assert!((plan.smoothed.points[0] - request.start).norm() < 1e-9);
        // The limit is met wherever the report says so, measured on the samples.
        let report = &plan.smoothing;
        let over =
            report.corners.iter().filter(|c| c.curvature_per_m.is_some_and(|k| k > 2.0 + 1e-9)).count();
        assert_eq!(over, report.over_limit, "{report:?}");
        for corner in report.corners.iter().filter(|c| c.curvature_per_m.is_some_and(|k| k <= 2.0 + 1e-9)) {
            let peak = sampled_peak_curvature(&plan.smoothed.points, corner.samples.clone());
            assert!(peak <= 2.0 * 1.05, "corner {corner:?}: sampled peak {peak}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// `smooth()` alone on random polylines whose segments are free: any corner angle,
    /// short and long segments, obstacles close to the corners (tightened and sharp cases).
    #[test]
    fn smoothing_any_free_polyline_stays_free(
        seed in any::<u64>(),
        density in 0.0..0.3f64,
        kappa in 0.2..3.0f64,
        radius_cells in 0usize..2,
    ) {
        let mut state = seed | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (w, h) = (24usize, 24usize);
        let cells: Vec<CellState> = (0..w * h)
            .map(|_| if (next() % 1000) as f64 / 1000.0 < density { CellState::Occupied } else { CellState::Free })
            .collect();
        let grid = OccupancyGrid::try_new(w, h, 0.5, Point2::origin(), cells).expect("well-formed");
        let clearance = ClearanceMap::new(&grid, false);
        let radius = radius_cells as Real * 0.25;
        let mut path: Vec<Point2> = Vec::new();
        for _ in 0..200 {
            let c = Cell::new((next() % w as u64) as i32, (next() % h as u64) as i32);
            if !clearance.is_traversable(c, radius) {
                continue;
            }
            let p = grid.cell_center(c);
            if path.last().is_none_or(|&q| q != p && segment_is_free(q, p, &clearance, radius)) {
                path.push(p);
            }
            if path.len() == 8 {
                break;
            }
        }
        prop_assume!(path.len() >= 2);
        let options = SmoothOptions { max_curvature: kappa, sample_spacing_m: 0.05 };
        let out = fusion_nav::plan::smooth::smooth(&path, &clearance, radius, &options);
        prop_assert_eq!(out.points.first(), path.first());
        prop_assert_eq!(out.points.last(), path.last());
        if let Some(what) = collision(&grid, &out.points, radius) {
            return Err(TestCaseError::fail(what));
        }
        // Curvature measured on the samples, not from the corner formula: a full-size curve
        // peaks at the limit, and no curve is gentler than the limit (a shrunk one is
        // tighter). Curves of fewer than five samples are too short to measure.
        for corner in &out.report.corners {
            if corner.curvature_per_m.is_none() || corner.samples.len() < 5 {
                continue;
            }
            let peak = sampled_peak_curvature(&out.points, corner.samples.clone());
            let full = corner.outcome == CornerOutcome::Smoothed && !corner.limited_by_segments;
            prop_assert!(!full || peak <= kappa * 1.05, "full corner {:?}: sampled peak {}", corner, peak);
            prop_assert!(peak >= kappa * 0.9, "a curve is never gentler than the limit: {:?}, peak {}", corner, peak);
        }
    }
}

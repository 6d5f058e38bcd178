//! Black-box tests of the global search: optimality of classic A* on a sample of every
//! MovingAI scenario file, completeness of the improved search, and property tests on
//! random grids against a plain Dijkstra oracle.

use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use fusion_nav::geom::Point2;
use fusion_nav::map::{self, Cell, CellState, OccupancyGrid};
use fusion_nav::plan::{
    Heuristic, ImprovedOptions, PassableGrid, PlanError, PlanRequest, PlannerKind, PlanningMap, SearchQuery,
    SearchState, plan,
};
use proptest::prelude::*;

const MOVINGAI: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/benchmarks/movingai");
/// About how many scenarios of each file the sample takes (evenly spread, so every
/// bucket range is covered); the `bench` command runs them all.
const SAMPLE_PER_FILE: usize = 60;

fn scen_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(MOVINGAI)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "scen"))
        .collect();
    files.sort();
    files
}

#[test]
fn classic_matches_the_benchmark_optimum_and_improved_finds_every_sampled_path() {
    let files = scen_files();
    assert_eq!(files.len(), 7);
    let mut state = SearchState::new();
    let mut checked = 0;
    for file in files {
        let scenarios = map::load_scen(&file).unwrap();
        let name = scenarios[0].map_file_name().to_string();
        let grid = map::load_movingai(&Path::new(MOVINGAI).join(&name), 1.0).unwrap();
        let planning = PlanningMap::new(grid);
        let passable = planning.passable(0.0, false);
        let grid = planning.grid();
        let every = (scenarios.len() / SAMPLE_PER_FILE).max(1);
        for (k, s) in scenarios.iter().enumerate().filter(|(k, _)| k % every == 0) {
            assert_eq!((s.width, s.height), (grid.width(), grid.height()), "{name}");
            let start = grid.file_cell_to_cell(s.start.0, s.start.1);
            let goal = grid.file_cell_to_cell(s.goal.0, s.goal.1);
            for heuristic in [Heuristic::Chebyshev, Heuristic::Octile, Heuristic::Euclidean] {
                let found = state.search(&passable, &SearchQuery::classic(start, goal, heuristic)).unwrap();
                assert!(
                    (found.cost_cells - s.optimal).abs() <= s.tolerance(),
                    "{name} #{k} {heuristic:?}: {} vs optimal {}",
                    found.cost_cells,
                    s.optimal_text
                );
            }
            let improved =
                SearchQuery::improved(start, goal, Heuristic::Chebyshev, ImprovedOptions::default());
            let found = state.search(&passable, &improved).unwrap();
            assert!(found.cost_cells >= s.optimal - s.tolerance(), "{name} #{k}: improved beats the optimum");
            checked += 1;
        }
    }
    assert!(checked > 400, "{checked}");
}

#[test]
fn plan_reports_the_benchmark_length_in_metres() {
    // arena at 0.5 m per cell: the classic raw path is the optimum times the resolution.
    let scenarios = map::load_scen(&Path::new(MOVINGAI).join("arena.map.scen")).unwrap();
    let grid = map::load_movingai(&Path::new(MOVINGAI).join("arena.map"), 0.5).unwrap();
    let planning = PlanningMap::new(grid);
    let grid = planning.grid();
    for s in scenarios.iter().step_by(7) {
        let start = grid.cell_center(grid.file_cell_to_cell(s.start.0, s.start.1));
        let goal = grid.cell_center(grid.file_cell_to_cell(s.goal.0, s.goal.1));
        let mut request = PlanRequest::new(start, goal);
        request.planner = PlannerKind::Classic;
        let found = plan(&planning, &request).unwrap();
        assert!((found.raw.length_m - 0.5 * s.optimal).abs() <= 0.5 * s.tolerance(), "{s:?}");
        assert_eq!(found.raw.points.first(), Some(&start));
        assert_eq!(found.raw.points.last(), Some(&goal));
        assert!(!found.search.fallback);
    }
}

#[test]
fn plan_keeps_the_exact_start_and_goal_and_names_the_bad_end() {
    let planning = PlanningMap::new(OccupancyGrid::from_ascii(&["......", ".####.", "......"], 1.0));
    let request = PlanRequest::new(Point2::new(0.2, 0.7), Point2::new(5.9, 2.1));
    let found = plan(&planning, &request).unwrap();
    assert_eq!(found.raw.points[0], Point2::new(0.2, 0.7));
    assert_eq!(*found.raw.points.last().unwrap(), Point2::new(5.9, 2.1));

    let off = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(50.0, 0.5));
    assert!(matches!(
        plan(&planning, &off),
        Err(PlanError::OutsideMap(fusion_nav::plan::Endpoint::Goal, ..))
    ));
    let occupied = PlanRequest::new(Point2::new(1.5, 1.5), Point2::new(0.5, 0.5));
    assert!(matches!(
        plan(&planning, &occupied),
        Err(PlanError::Occupied(fusion_nav::plan::Endpoint::Start, ..))
    ));
    let mut close = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(2.5, 0.5));
    close.robot_radius_m = 0.8;
    assert!(matches!(plan(&planning, &close), Err(PlanError::TooClose { .. })));
}

#[test]
fn walled_off_goal_is_unreachable_for_both_planners_before_any_search() {
    let planning = PlanningMap::new(OccupancyGrid::from_ascii(&["..#..", "..#..", "..#.."], 1.0));
    for planner in [PlannerKind::Classic, PlannerKind::Improved] {
        let mut request = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(4.5, 2.5));
        request.planner = planner;
        // A budget of one expansion: the answer comes from the components, not the search.
        request.limits.max_expansions = Some(1);
        assert_eq!(
            plan(&planning, &request),
            Err(PlanError::GoalUnreachable { goal_x: 4.5, goal_y: 2.5, radius_m: 0.0 })
        );
    }
}

#[test]
fn a_goal_reachable_only_for_a_smaller_robot_is_unreachable_for_a_larger_one() {
    // A 1-cell gap in a wall at 0.1 m cells: a point robot passes, a 0.2 m one does not.
    let mut rows = vec!["....................".to_string(); 9];
    rows.push("#########.##########".into());
    rows.extend(vec!["....................".to_string(); 9]);
    let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
    let planning = PlanningMap::new(OccupancyGrid::from_ascii(&rows, 0.1));
    let mut request = PlanRequest::new(Point2::new(1.0, 0.35), Point2::new(1.0, 1.55));
    assert!(plan(&planning, &request).is_ok());
    request.robot_radius_m = 0.2;
    assert!(matches!(plan(&planning, &request), Err(PlanError::GoalUnreachable { .. })));
    assert_eq!(planning.components(0.2, false).count(), 2);
}

#[test]
fn unknown_start_or_goal_is_told_apart_from_occupied() {
    let planning = PlanningMap::new(OccupancyGrid::from_ascii(&["..?..", ".....", "..#.."], 1.0));
    let unknown = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(2.5, 2.5));
    let error = plan(&planning, &unknown).unwrap_err();
    assert!(matches!(error, PlanError::Unknown(fusion_nav::plan::Endpoint::Goal, ..)), "{error}");
    assert!(error.to_string().contains("unknown_is_free"), "{error}");
    let from_unknown = PlanRequest::new(Point2::new(2.5, 2.5), Point2::new(0.5, 0.5));
    assert!(matches!(
        plan(&planning, &from_unknown),
        Err(PlanError::Unknown(fusion_nav::plan::Endpoint::Start, ..))
    ));
    let occupied = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(2.5, 0.5));
    assert!(matches!(
        plan(&planning, &occupied),
        Err(PlanError::Occupied(fusion_nav::plan::Endpoint::Goal, ..))
    ));
    let mut through = unknown.clone();
    through.unknown_is_free = true;
    assert!(plan(&planning, &through).is_ok());
}

#[test]
fn same_cell_start_and_goal_is_a_two_point_path() {
    let planning = PlanningMap::new(OccupancyGrid::free(3, 3, 1.0, Point2::origin()));
    let found = plan(&planning, &PlanRequest::new(Point2::new(1.2, 1.2), Point2::new(1.7, 1.6))).unwrap();
    assert_eq!(found.raw.points, vec![Point2::new(1.2, 1.2), Point2::new(1.7, 1.6)]);
    assert_eq!(found.raw_cells, vec![Cell::new(1, 1)]);
}

#[test]
fn improved_expands_fewer_nodes_than_classic_on_an_open_map() {
    let planning = PlanningMap::new(OccupancyGrid::free(60, 60, 1.0, Point2::origin()));
    let mut request = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(59.5, 30.5));
    request.planner = PlannerKind::Classic;
    let classic = plan(&planning, &request).unwrap();
    request.planner = PlannerKind::Improved;
    let improved = plan(&planning, &request).unwrap();
    assert!(improved.search.expanded <= classic.search.expanded);
    assert!(improved.search.opened < classic.search.opened);
}

/// Plain Dijkstra over the same moves: the oracle. Returns the cost in cells.
fn dijkstra(width: usize, height: usize, passable: &[bool], start: Cell, goal: Cell) -> Option<f64> {
    let free = |x: i32, y: i32| {
        x >= 0
            && y >= 0
            && (x as usize) < width
            && (y as usize) < height
            && passable[y as usize * width + x as usize]
    };
    let mut dist = vec![f64::INFINITY; width * height];
    let mut heap = BinaryHeap::new();
    let idx = |c: Cell| c.y as usize * width + c.x as usize;
    dist[idx(start)] = 0.0;
    heap.push((std::cmp::Reverse(OrderedCost(0.0)), start));
    while let Some((std::cmp::Reverse(OrderedCost(d)), c)) = heap.pop() {
        if d > dist[idx(c)] {
            continue;
        }
        if c == goal {
            return Some(d);
        }
        for dx in -1..=1 {
            for dy in -1..=1 {
                if (dx == 0 && dy == 0) || !free(c.x + dx, c.y + dy) {
                    continue;
                }
                if dx != 0 && dy != 0 && !(free(c.x + dx, c.y) && free(c.x, c.y + dy)) {
                    continue;
                }
                let n = Cell::new(c.x + dx, c.y + dy);
                let nd = d + if dx != 0 && dy != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
                if nd < dist[idx(n)] {
                    dist[idx(n)] = nd;
                    heap.push((std::cmp::Reverse(OrderedCost(nd)), n));
                }
            }
        }
    }
    None
}

#[derive(PartialEq, Clone, Copy)]
struct OrderedCost(f64);
impl Eq for OrderedCost {}
impl Ord for OrderedCost {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}
impl PartialOrd for OrderedCost {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// Cells reachable from `start` by legal moves (breadth-first): the oracle of how many
/// nodes a complete search that closes each node once may expand.
fn component_size(passable: &PassableGrid, start: Cell) -> usize {
    let (w, h) = (passable.width(), passable.height());
    let mut seen = vec![false; w * h];
    let mut stack = vec![start];
    seen[start.y as usize * w + start.x as usize] = true;
    let mut count = 0;
    while let Some(c) = stack.pop() {
        count += 1;
        for (dx, dy) in [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)] {
            let n = Cell::new(c.x + dx, c.y + dy);
            if passable.can_step(c, n) && !seen[n.y as usize * w + n.x as usize] {
                seen[n.y as usize * w + n.x as usize] = true;
                stack.push(n);
            }
        }
    }
    count
}

/// A random grid with its resolution and a start and goal cell.
fn arb_case() -> impl Strategy<Value = (OccupancyGrid, Cell, Cell)> {
    (2usize..14, 2usize..14, 0.0f64..0.45, prop::sample::select(vec![1.0, 0.5, 0.1]))
        .prop_flat_map(|(w, h, density, res)| {
            (
                prop::collection::vec(prop::bool::weighted(density), w * h),
                0..w as i32,
                0..h as i32,
                0..w as i32,
                0..h as i32,
                Just((w, h, res)),
            )
        })
        .prop_map(|(blocked, sx, sy, gx, gy, (w, h, res))| {
            let cells =
                blocked.into_iter().map(|b| if b { CellState::Occupied } else { CellState::Free }).collect();
            let grid = OccupancyGrid::try_new(w, h, res, Point2::new(-1.0, 2.0), cells).unwrap();
            (grid, Cell::new(sx, sy), Cell::new(gx, gy))
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn classic_equals_dijkstra_and_improved_is_complete(
        (grid, start, goal) in arb_case(),
        radius_cells in prop::sample::select(vec![0.0, 0.5, 1.0]),
        heuristic in prop::sample::select(vec![Heuristic::Chebyshev, Heuristic::Octile, Heuristic::Euclidean]),
        pruning in any::<bool>(),
        weight in any::<bool>(),
    ) {
        let res = grid.resolution_m();
        let radius_m = radius_cells * res;
        let planning = PlanningMap::new(grid);
        let grid = planning.grid();
        let mask = planning.clearance(false).traversable_mask(radius_m);
        let passable = PassableGrid::from_mask(grid.width(), grid.height(), &mask);
        let cell_ok = |c: Cell| mask[grid.index(c).unwrap()];
        let mut request = PlanRequest::new(grid.cell_center(start), grid.cell_center(goal));
        request.robot_radius_m = radius_m;
        request.heuristic = heuristic;
        request.planner = PlannerKind::Classic;
        let classic = plan(&planning, &request);
        if !cell_ok(start) || !cell_ok(goal) {
            let refused =
                matches!(classic, Err(PlanError::Occupied(..) | PlanError::Unknown(..) | PlanError::TooClose { .. }));
            prop_assert!(refused, "{classic:?}");
            return Ok(());
        }
        let oracle = dijkstra(grid.width(), grid.height(), &mask, start, goal);
        request.planner = PlannerKind::Improved;
        request.improved = ImprovedOptions { direction_pruning: pruning, dynamic_weight: weight, p_min: None };
        let improved = plan(&planning, &request);
        // The fallback goes on from where the pruned search stopped: no node is expanded
        // twice, and an exhausted search has expanded the start's whole component.
        let component = component_size(&passable, start);
        let mut state = SearchState::new();
        let query = SearchQuery::improved(start, goal, heuristic, request.improved);
        let searched = state.search(&passable, &query);
        prop_assert_eq!(searched.is_ok(), improved.is_ok());
        let stats = state.last_stats();
        prop_assert!(stats.expanded <= component, "{} > {component}", stats.expanded);
        prop_assert!(stats.opened <= component, "{} > {component}", stats.opened);
        match oracle {
            None => {
                // Told from the components before any search, for both planners alike.
                prop_assert!(matches!(classic, Err(PlanError::GoalUnreachable { .. })), "{:?}", classic);
                prop_assert!(matches!(improved, Err(PlanError::GoalUnreachable { .. })), "{:?}", improved);
                // The search itself, asked anyway, exhausts the start's whole component.
                prop_assert_eq!(stats.expanded, component);
            }
            Some(cost) => {
                let classic = classic.unwrap();
                let improved = improved.unwrap();
                assert_abs_diff_eq!(classic.raw.length_m, cost * res, epsilon = 1e-9);
                prop_assert!(classic.search.expanded <= classic.search.opened);
                prop_assert!(improved.raw.length_m >= cost * res - 1e-9);
                for found in [&classic, &improved] {
                    let cells = &found.raw_cells;
                    prop_assert_eq!(cells[0], start);
                    prop_assert_eq!(*cells.last().unwrap(), goal);
                    let mut sum = 0.0;
                    for w in cells.windows(2) {
                        prop_assert!(passable.can_step(w[0], w[1]), "{:?} -> {:?}", w[0], w[1]);
                        prop_assert!(cell_ok(w[1]));
                        sum += res * if w[0].x != w[1].x && w[0].y != w[1].y { std::f64::consts::SQRT_2 } else { 1.0 };
                    }
                    assert_abs_diff_eq!(found.raw.length_m, sum, epsilon = 1e-9);
                }
                // Pruning only falls back when it has to: a found path means no fallback
                // without pruning.
                if !pruning {
                    prop_assert!(!improved.search.fallback);
                }
            }
        }
    }

    #[test]
    fn search_state_reuse_gives_the_same_answers(
        cases in prop::collection::vec(arb_case(), 1..6),
    ) {
        let mut shared = SearchState::new();
        for (grid, start, goal) in &cases {
            let mask: Vec<bool> = grid.cells().iter().map(|c| *c == CellState::Free).collect();
            let passable = PassableGrid::from_mask(grid.width(), grid.height(), &mask);
            let query = SearchQuery::classic(*start, *goal, Heuristic::Chebyshev);
            let reused = shared.search(&passable, &query);
            let fresh = SearchState::new().search(&passable, &query);
            prop_assert_eq!(&reused, &fresh);
        }
    }
}

#[test]
fn bench_compare_runs_both_pipelines_on_the_same_queries() {
    // The command behind docs/benchmarks.md's pipeline table, on one small file.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fusion-nav"))
        .args(["bench", "--compare", "--sample", "8", "--reps", "1", "--json", "--scen"])
        .arg(Path::new(MOVINGAI).join("arena.map.scen"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "--json is quiet: {}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let maps = report["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 1);
    let arena = &maps[0];
    assert_eq!(arena["map"], "arena.map.scen");
    assert_eq!(arena["queries"], 8);
    // The improved search expands fewer nodes on this open map, and its smoothed paths
    // are no longer than classic's raw ones.
    let expanded = arena["expanded_ratio"].as_f64().unwrap();
    assert!(expanded > 0.0 && expanded < 1.0, "{expanded}");
    let length = arena["length_ratio"].as_f64().unwrap();
    assert!(length > 0.8 && length <= 1.0, "{length}");
    for key in ["pipeline_ratio", "search_ratio", "classic_ns_per_node", "improved_ns_per_node"] {
        assert!(arena[key].as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{key}: {}", arena[key]);
    }
}

#[test]
fn strict_curvature_fails_exactly_when_a_corner_breaks_the_limit_and_names_the_first() {
    let planning =
        PlanningMap::new(OccupancyGrid::from_ascii(&["......", ".####.", "......", "####..", "......"], 1.0));
    for kappa in [0.05, 0.3, 1.0, 2.0, 50.0] {
        let mut request = PlanRequest::new(Point2::new(0.5, 4.5), Point2::new(0.5, 0.5));
        request.smooth.max_curvature = kappa;
        let lenient = plan(&planning, &request).expect("report-only plans succeed");
        let first = lenient
            .smoothing
            .corners
            .iter()
            .find(|c| c.curvature_per_m.is_none_or(|k| k > kappa * (1.0 + 1e-9)));
        request.strict_curvature = true;
        match (plan(&planning, &request), first) {
            (Ok(strict), None) => assert_eq!(strict.smoothed, lenient.smoothed),
            (Err(PlanError::CurvatureUnmet { vertex, x, y, curvature_per_m, limit_per_m }), Some(corner)) => {
                assert_eq!(vertex, corner.vertex);
                assert_eq!(Point2::new(x, y), lenient.simplified.points[vertex]);
                assert_eq!(curvature_per_m, corner.curvature_per_m);
                assert_abs_diff_eq!(limit_per_m, kappa);
            }
            (strict, first) => panic!("kappa {kappa}: strict {strict:?}, first unmet corner {first:?}"),
        }
    }
}

#[test]
fn the_smoothed_path_has_one_heading_per_point_ending_on_the_goal_theta() {
    let planning = PlanningMap::new(OccupancyGrid::from_ascii(&["....", ".##.", "...."], 1.0));
    let mut request = PlanRequest::new(Point2::new(0.5, 0.5), Point2::new(3.5, 2.5));
    let free = plan(&planning, &request).unwrap();
    assert_eq!(free.headings.len(), free.smoothed.points.len());
    let n = free.smoothed.points.len();
    let tangent = free.smoothed.points[n - 1] - free.smoothed.points[n - 2];
    assert_abs_diff_eq!(free.headings[n - 1], tangent.y.atan2(tangent.x), epsilon = 1e-12);
    request.goal_theta = Some(-7.0);
    let facing = plan(&planning, &request).unwrap();
    assert_abs_diff_eq!(facing.headings[n - 1], fusion_nav::geom::normalize_angle(-7.0), epsilon = 1e-12);
    assert_eq!(facing.headings[..n - 1], free.headings[..n - 1], "only the last heading follows theta");
    request.goal_theta = Some(f64::NAN);
    assert!(matches!(plan(&planning, &request), Err(PlanError::InvalidRequest(_))));
}

/// The obstacle ratio's floor (eq. 11): on a floor where no rectangle towards the goal
/// holds an obstacle, every cell opened has its ratio raised to the floor, and counted
/// once; with obstacles in the way, only some.
#[test]
fn the_obstacle_ratio_floor_is_counted_once_per_cell_it_raises() {
    let open = OccupancyGrid::free(40, 40, 1.0, Point2::origin());
    let mut walled = open.clone();
    for y in 5..35 {
        walled.set(Cell::new(20, y), CellState::Occupied);
    }
    for (grid, all) in [(open, true), (walled, false)] {
        let free = |i: i32| grid.state(Cell::new(i % 40, i / 40)) == Some(CellState::Free);
        let mask: Vec<bool> = (0..40 * 40).map(free).collect();
        let passable = PassableGrid::from_mask(40, 40, &mask);
        for p_min in [None, Some(0.02)] {
            let options = ImprovedOptions { direction_pruning: false, dynamic_weight: true, p_min };
            let query =
                SearchQuery::improved(Cell::new(2, 20), Cell::new(37, 20), Heuristic::Euclidean, options);
            let mut state = SearchState::new();
            state.search(&passable, &query).expect("a path");
            let stats = state.last_stats();
            assert!(stats.weight_clamped > 0 && stats.weight_clamped <= stats.opened, "{p_min:?}: {stats:?}");
            assert_eq!(stats.weight_clamped == stats.opened, all, "{p_min:?}: {stats:?}");
        }
    }
}

//! Classic A* against the crates.io `pathfinding` crate's `astar`, and improved against
//! classic, on samples of the MovingAI benchmark scenarios.
//!
//! Both A*s use the same moves (8-connected, no corner cutting), the octile heuristic
//! and the same costs: ours in `f64` (1 and sqrt 2), `pathfinding` in integers scaled by
//! 1e9 (1e9 and 1 414 213 562), fine enough that both find paths of identical length
//! (checked, from the step counts, before timing). `pathfinding`'s successor function
//! returns an iterator over a fixed array, so it allocates nothing per node either.
//!
//! `cargo bench --bench astar` prints, before criterion's own report, the per-query
//! ratio pathfinding / ours on each map (thread CPU time, so that other processes on a
//! shared machine count less) and the improved-vs-classic comparison.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use fusion_nav::map::{self, Cell};
use fusion_nav::plan::{
    Heuristic, ImprovedOptions, PassableGrid, PlanRequest, PlannerKind, PlanningMap, SearchQuery,
    SearchState, plan,
};

const MOVINGAI: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/benchmarks/movingai");
/// Every benchmark map, its scenario file and how many of its queries to sample (evenly
/// over the file).
const MAPS: [(&str, &str, usize); 7] = [
    ("arena.map", "arena.map.scen", 40),
    ("lak303d.map", "lak303d.map.scen", 40),
    ("random512-10-0.map", "random512-10-0.map.scen", 30),
    ("maze512-1-0.map", "maze512-1-0.map.scen", 12),
    ("8room_000.map", "8room_000.map.scen", 30),
    ("Berlin_0_256.map", "Berlin_0_256.map.scen", 30),
    ("warehouse-10-20-10-2-1.map", "warehouse-10-20-10-2-1-random-1.scen", 40),
];
const SCALE: u64 = 1_000_000_000;
const DIAGONAL: u64 = 1_414_213_562;
const STEPS: [(i32, i32); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

struct Bench {
    name: &'static str,
    passable: std::sync::Arc<PassableGrid>,
    mask: Vec<bool>,
    width: i32,
    height: i32,
    queries: Vec<(Cell, Cell)>,
}

fn load() -> Vec<Bench> {
    MAPS.iter()
        .map(|&(name, scen, count)| {
            let dir = Path::new(MOVINGAI);
            let scenarios = map::load_scen(&dir.join(scen)).unwrap();
            let planning = PlanningMap::new(map::load_movingai(&dir.join(name), 1.0).unwrap());
            let grid = planning.grid();
            let every = (scenarios.len() / count).max(1);
            let queries = scenarios
                .iter()
                .step_by(every)
                .take(count)
                .map(|s| {
                    (grid.file_cell_to_cell(s.start.0, s.start.1), grid.file_cell_to_cell(s.goal.0, s.goal.1))
                })
                .collect();
            let passable = planning.passable(0.0, false);
            let mask: Vec<bool> = (0..grid.len()).map(|i| passable.is_passable(grid.cell_of(i))).collect();
            Bench { name, passable, mask, width: grid.width() as i32, height: grid.height() as i32, queries }
        })
        .collect()
}

/// The `pathfinding` crate's A* on the same grid, moves and (scaled) costs.
fn pathfinding_astar(b: &Bench, start: Cell, goal: Cell) -> Option<(Vec<(i32, i32)>, u64)> {
    let (w, h) = (b.width, b.height);
    let free = |x: i32, y: i32| x >= 0 && y >= 0 && x < w && y < h && b.mask[(y * w + x) as usize];
    pathfinding::directed::astar::astar(
        &(start.x, start.y),
        |&(x, y)| {
            STEPS.iter().filter_map(move |&(dx, dy)| {
                let (nx, ny) = (x + dx, y + dy);
                if !free(nx, ny) {
                    return None;
                }
                if dx != 0 && dy != 0 {
                    (free(x + dx, y) && free(x, y + dy)).then_some(((nx, ny), DIAGONAL))
                } else {
                    Some(((nx, ny), SCALE))
                }
            })
        },
        |&(x, y)| {
            let (dx, dy) = ((x - goal.x).unsigned_abs() as u64, (y - goal.y).unsigned_abs() as u64);
            dx.max(dy) * SCALE + dx.min(dy) * (DIAGONAL - SCALE)
        },
        |&(x, y)| x == goal.x && y == goal.y,
    )
}

/// Exact length of a cell path from its step counts.
fn exact_length(cells: impl Iterator<Item = (i32, i32)>) -> f64 {
    let cells: Vec<(i32, i32)> = cells.collect();
    cells
        .windows(2)
        .map(|w| if w[0].0 != w[1].0 && w[0].1 != w[1].1 { std::f64::consts::SQRT_2 } else { 1.0 })
        .sum()
}

/// CPU time this thread has run (`CLOCK_THREAD_CPUTIME_ID`): the machine is shared, so
/// wall time would count the time other processes hold the core.
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// CPU seconds per query of `f` over all queries, best of `reps` passes.
fn time_per_query(b: &Bench, reps: usize, mut f: impl FnMut(Cell, Cell)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = thread_cpu_seconds();
        for &(s, g) in &b.queries {
            f(s, g);
        }
        best = best.min((thread_cpu_seconds() - t) / b.queries.len() as f64);
    }
    best
}

/// Repetitions of each query in [`compare_per_query`].
const REPS: usize = 7;

/// Mean over the queries of each query's best CPU time of `reps` runs, for `a` and `b`
/// run alternately on each query so that both see the same machine load. A run of a
/// short query repeats it enough times to take about 100 us (the CPU clock is a syscall).
fn compare_per_query(
    bench: &Bench,
    reps: usize,
    mut a: impl FnMut(Cell, Cell),
    mut b: impl FnMut(Cell, Cell),
) -> (f64, f64) {
    let (mut total_a, mut total_b) = (0.0, 0.0);
    for &(s, g) in &bench.queries {
        let t = thread_cpu_seconds();
        a(s, g);
        let repeat = (1e-4 / (thread_cpu_seconds() - t).max(1e-7)).clamp(1.0, 1000.0) as usize;
        let (mut best_a, mut best_b) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..reps {
            let t = thread_cpu_seconds();
            (0..repeat).for_each(|_| a(s, g));
            best_a = best_a.min((thread_cpu_seconds() - t) / repeat as f64);
            let t = thread_cpu_seconds();
            (0..repeat).for_each(|_| b(s, g));
            best_b = best_b.min((thread_cpu_seconds() - t) / repeat as f64);
        }
        total_a += best_a;
        total_b += best_b;
    }
    let n = bench.queries.len() as f64;
    (total_a / n, total_b / n)
}

fn summary(benches: &[Bench]) {
    let mut state = SearchState::new();
    println!("per-query thread CPU times (each query's best of {REPS} runs, alternating), octile heuristic:");
    for b in benches {
        state.reserve_for(&b.passable);
        let mut expanded = 0;
        for &(s, g) in &b.queries {
            let ours = state.search(&b.passable, &SearchQuery::classic(s, g, Heuristic::Octile)).unwrap();
            expanded += state.last_stats().expanded;
            let (theirs, cost) = pathfinding_astar(b, s, g).unwrap();
            let (lo, lt) =
                (exact_length(ours.cells.iter().map(|c| (c.x, c.y))), exact_length(theirs.into_iter()));
            assert!(
                (lo - lt).abs() < 1e-9 && (lo - ours.cost_cells).abs() < 1e-9,
                "{}: {lo} vs {lt}",
                b.name
            );
            assert!((cost as f64 / SCALE as f64 - lo).abs() < 1e-6);
        }
        let (ours, theirs) = compare_per_query(
            b,
            REPS,
            |s, g| {
                black_box(state.search(&b.passable, &SearchQuery::classic(s, g, Heuristic::Octile)).unwrap());
            },
            |s, g| {
                black_box(pathfinding_astar(b, s, g).unwrap());
            },
        );
        println!(
            "  {:<20} {:>3} queries, {:>6} expanded/query: ours {:>9.1} us, pathfinding {:>9.1} us, ratio {:.2}x (identical lengths)",
            b.name,
            b.queries.len(),
            expanded / b.queries.len(),
            ours * 1e6,
            theirs * 1e6,
            theirs / ours
        );
    }
    println!("improved vs classic (Chebyshev, the paper's heuristic), sums over each sample:");
    for b in benches {
        let mut line = Vec::new();
        let mut classic_expanded = 0;
        let mut classic_len = 0.0;
        for &(s, g) in &b.queries {
            let p = state.search(&b.passable, &SearchQuery::classic(s, g, Heuristic::Chebyshev)).unwrap();
            classic_expanded += state.last_stats().expanded;
            classic_len += p.cost_cells;
        }
        let classic_t = time_per_query(b, 3, |s, g| {
            black_box(state.search(&b.passable, &SearchQuery::classic(s, g, Heuristic::Chebyshev)).unwrap());
        });
        for (label, pruning, weight) in
            [("pruning+weight", true, true), ("pruning", true, false), ("weight", false, true)]
        {
            let options = ImprovedOptions { direction_pruning: pruning, dynamic_weight: weight, p_min: None };
            let (mut expanded, mut len, mut fallbacks) = (0, 0.0, 0);
            for &(s, g) in &b.queries {
                let p = state
                    .search(&b.passable, &SearchQuery::improved(s, g, Heuristic::Chebyshev, options))
                    .unwrap();
                expanded += state.last_stats().expanded;
                fallbacks += usize::from(state.last_stats().fallback);
                len += p.cost_cells;
            }
            let t = time_per_query(b, 3, |s, g| {
                black_box(
                    state
                        .search(&b.passable, &SearchQuery::improved(s, g, Heuristic::Chebyshev, options))
                        .unwrap(),
                );
            });
            line.push(format!(
                "{label}: expanded {:+.0}%, time {:+.0}%, length {:+.1}%, fallbacks {fallbacks}",
                100.0 * (expanded as f64 / classic_expanded as f64 - 1.0),
                100.0 * (t / classic_t - 1.0),
                100.0 * (len / classic_len - 1.0)
            ));
        }
        println!("  {:<20} classic {:>9.1} us/query; {}", b.name, classic_t * 1e6, line.join("; "));
    }
}

/// Improved against classic through `plan()` on the bundled paper-like maps (Figure 7
/// A and D), best search time of 20 runs.
fn bundled_summary() {
    println!("bundled maps through plan() (Chebyshev; best of 20 runs):");
    for file in ["fig7-a.json", "fig7-d.json"] {
        let path = Path::new("maps").join(file);
        let spec = map::load_grid_spec(&path).unwrap();
        let planning = PlanningMap::new(spec.to_grid(file).unwrap());
        let mut request = PlanRequest::new(spec.start_point().unwrap(), spec.goal_point().unwrap());
        let mut row = Vec::new();
        for planner in [PlannerKind::Classic, PlannerKind::Improved] {
            request.planner = planner;
            let found = plan(&planning, &request).unwrap();
            let best = (0..20)
                .map(|_| black_box(plan(&planning, &request).unwrap()).search.time_ms * 1e-3)
                .fold(f64::INFINITY, f64::min);
            row.push(format!(
                "{} expanded {} opened {} raw length {:.3} m, search {:.1} us",
                planner.name(),
                found.search.expanded,
                found.search.opened,
                found.raw.length_m,
                best * 1e6
            ));
        }
        println!("  {file}: {}", row.join("; "));
    }
}

fn benches(c: &mut Criterion) {
    let benches = load();
    summary(&benches);
    bundled_summary();
    let mut state = SearchState::new();
    for b in &benches {
        let mut group = c.benchmark_group(b.name);
        group.sample_size(10);
        group.bench_function("ours classic octile", |bench| {
            bench.iter(|| {
                for &(s, g) in &b.queries {
                    black_box(
                        state.search(&b.passable, &SearchQuery::classic(s, g, Heuristic::Octile)).unwrap(),
                    );
                }
            })
        });
        group.bench_function("pathfinding astar octile", |bench| {
            bench.iter(|| {
                for &(s, g) in &b.queries {
                    black_box(pathfinding_astar(b, s, g).unwrap());
                }
            })
        });
        group.bench_function("ours classic chebyshev", |bench| {
            bench.iter(|| {
                for &(s, g) in &b.queries {
                    let q = SearchQuery::classic(s, g, Heuristic::Chebyshev);
                    black_box(state.search(&b.passable, &q).unwrap());
                }
            })
        });
        group.bench_function("ours improved chebyshev", |bench| {
            bench.iter(|| {
                for &(s, g) in &b.queries {
                    let q = SearchQuery::improved(s, g, Heuristic::Chebyshev, ImprovedOptions::default());
                    black_box(state.search(&b.passable, &q).unwrap());
                }
            })
        });
        group.finish();
    }
}

criterion_group!(astar, benches);
criterion_main!(astar);

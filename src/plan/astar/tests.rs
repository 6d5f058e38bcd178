use super::direction::bearing_sector;
use super::queue::OpenList;
use super::*;

fn set(dirs: &[Direction]) -> DirectionSet {
    DirectionSet(dirs.iter().fold(0, |m, d| m | (1 << d.angle_index())))
}

#[test]
fn pruning_keeps_the_five_directions_facing_the_goal() {
    use Direction::*;
    // Goal east: the example of docs/paper.md, section 1.2.
    assert_eq!(kept_directions(7, 0), set(&[S, E, N, SE, NE]));
    assert_eq!(kept_directions(7, -2), set(&[S, E, N, SE, NE]));
    // Goal north-east.
    assert_eq!(kept_directions(5, 4), set(&[E, N, NE, SE, NW]));
    // Goal north.
    assert_eq!(kept_directions(1, 9), set(&[E, N, W, NE, NW]));
    // Goal west, south-west, south, south-east, north-west.
    assert_eq!(kept_directions(-3, 1), set(&[S, N, W, NW, SW]));
    assert_eq!(kept_directions(-3, -3), set(&[S, W, SE, NW, SW]));
    assert_eq!(kept_directions(0, -1), set(&[S, E, W, SE, SW]));
    assert_eq!(kept_directions(2, -2), set(&[S, E, SE, NE, SW]));
    assert_eq!(kept_directions(-2, 2), set(&[N, W, NE, NW, SW]));
    assert_eq!(kept_directions(0, 0), DirectionSet::ALL);
}

#[test]
fn sector_borders_sit_at_22_5_degrees() {
    // atan(2/5) = 21.8 degrees: still east; atan(5/12) = 22.6 degrees: north-east.
    assert_eq!(bearing_sector(5, 2), 0);
    assert_eq!(bearing_sector(12, 5), 1);
    assert_eq!(bearing_sector(-12, -5), 5);
    assert_eq!(bearing_sector(-5, -2), 4);
}

#[test]
fn every_pruned_set_has_five_directions_none_opposite_the_goal() {
    for dx in -6..=6 {
        for dy in -6..=6 {
            if dx == 0 && dy == 0 {
                continue;
            }
            let kept = kept_directions(dx, dy);
            assert_eq!(kept.len(), 5);
            for d in Direction::ALL {
                let (sx, sy) = d.step();
                // A kept direction never points more than 112.5 degrees from the bearing.
                if kept.contains(d) {
                    let cos = f64::from(sx * dx + sy * dy)
                        / (f64::from(sx * sx + sy * sy).sqrt() * f64::from(dx * dx + dy * dy).sqrt());
                    assert!(cos > (112.5f64).to_radians().cos() - 1e-9, "{dx},{dy} {d:?}");
                }
            }
        }
    }
}

#[test]
fn heap_order_is_lower_f_then_higher_g_then_lower_index() {
    let mut heap = OpenList::default();
    heap.push(Entry::new(5 * UNIT, UNIT, 3));
    heap.push(Entry::new(5 * UNIT, 2 * UNIT, 9));
    heap.push(Entry::new(4 * UNIT, 0, 7));
    heap.push(Entry::new(5 * UNIT, 2 * UNIT, 4));
    let order: Vec<usize> = std::iter::from_fn(|| heap.pop().map(Entry::index)).collect();
    assert_eq!(order, vec![7, 4, 9, 3]);
}

#[test]
fn bucket_queue_pops_in_the_same_order() {
    // As A* pushes: the start, then successors no better in f; one f only 2^-32
    // cells above the last popped, so in the same bucket.
    let mut queue = BucketQueue::default();
    queue.reset(Entry::new(4 * UNIT, 0, 7));
    assert_eq!(queue.pop().map(Entry::index), Some(7));
    for entry in [
        Entry::new(5 * UNIT, UNIT, 3),
        Entry::new(4 * UNIT + 1, 3 * UNIT, 6),
        Entry::new(5 * UNIT, 2 * UNIT, 9),
        Entry::new(4 * UNIT, UNIT, 5),
        Entry::new(5 * UNIT, 2 * UNIT, 4),
        Entry::new(4 * UNIT, 2 * UNIT, 8),
    ] {
        queue.push(entry);
    }
    queue.end_expansion();
    let order: Vec<usize> = std::iter::from_fn(|| queue.pop().map(Entry::index)).collect();
    assert_eq!(order, vec![8, 5, 6, 4, 9, 3]);
}

#[test]
fn bucket_queue_and_4_ary_heap_searches_agree() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (w, h) = (40, 30);
    let mut fallbacks = 0;
    for _ in 0..20 {
        let mask: Vec<bool> = (0..w * h).map(|_| rng.random::<f64>() > 0.25).collect();
        let g = PassableGrid::from_mask(w, h, &mask);
        let free: Vec<usize> = (0..w * h).filter(|&i| mask[i]).collect();
        let (mut buckets, mut heap) = (SearchState::new(), SearchState::new());
        heap.force_heap = true;
        for _ in 0..10 {
            let (a, b) = (free[rng.random_range(0..free.len())], free[rng.random_range(0..free.len())]);
            let (start, goal) =
                (Cell::new((a % w) as i32, (a / w) as i32), Cell::new((b % w) as i32, (b / w) as i32));
            for heuristic in [Heuristic::Octile, Heuristic::Chebyshev, Heuristic::Euclidean] {
                let mut queries = vec![SearchQuery::classic(start, goal, heuristic)];
                for (direction_pruning, dynamic_weight) in [(true, true), (true, false), (false, true)] {
                    let options = ImprovedOptions { direction_pruning, dynamic_weight, p_min: None };
                    queries.push(SearchQuery::improved(start, goal, heuristic, options));
                }
                for q in queries {
                    let (b, h) = (buckets.search(&g, &q), heap.search(&g, &q));
                    let (bs, hs) = (buckets.last_stats(), heap.last_stats());
                    if hs.fallback {
                        // The bucket queue raises the re-admitted keys below the last popped f.
                        assert_eq!(b.is_ok(), h.is_ok());
                        assert!(bs.fallback);
                        fallbacks += 1;
                    } else {
                        assert_eq!(b, h);
                        assert_eq!(bs, SearchStats { time_ms: bs.time_ms, ..hs });
                    }
                }
            }
        }
    }
    assert!(fallbacks > 0, "no query exercised the fallback");
}

#[test]
fn heuristics_in_cells() {
    assert_eq!(Heuristic::Chebyshev.estimate_cells(3, 4), 4.0);
    assert!((Heuristic::Octile.estimate_cells(3, 4) - (4.0 + 3.0 * (SQRT_2 - 1.0))).abs() < 1e-12);
    assert!((Heuristic::Euclidean.estimate_cells(3, 4) - 5.0).abs() < 1e-12);
}

fn grid(rows: &[&str]) -> PassableGrid {
    // Top row first, like OccupancyGrid::from_ascii.
    let (w, h) = (rows[0].len(), rows.len());
    let mut mask = vec![false; w * h];
    for (r, row) in rows.iter().enumerate() {
        for (x, c) in row.chars().enumerate() {
            mask[(h - 1 - r) * w + x] = c != '#';
        }
    }
    PassableGrid::from_mask(w, h, &mask)
}

#[test]
fn state_is_reused_across_queries_and_grids() {
    let mut state = SearchState::new();
    let big = grid(&["......", "..##..", "......"]);
    let small = grid(&["..", ".."]);
    for _ in 0..3 {
        let p =
            state.search(&big, &SearchQuery::classic(Cell::new(0, 1), Cell::new(5, 1), Heuristic::Octile));
        assert!((p.unwrap().cost_cells - (3.0 + 2.0 * SQRT_2)).abs() < 1e-9);
        let p =
            state.search(&small, &SearchQuery::classic(Cell::new(0, 0), Cell::new(1, 1), Heuristic::Octile));
        assert!((p.unwrap().cost_cells - SQRT_2).abs() < 1e-12);
    }
}

#[test]
fn generation_wrap_resets_the_stamps() {
    let mut state = SearchState::new();
    let g = grid(&["...", "...", "..."]);
    let q = SearchQuery::classic(Cell::new(0, 0), Cell::new(2, 0), Heuristic::Chebyshev);
    state.search(&g, &q).unwrap();
    state.open_stamp = u32::MAX - 4;
    assert_eq!(state.search(&g, &q).unwrap().cost_cells, 2.0);
    assert_eq!(state.search(&g, &q).unwrap().cost_cells, 2.0);
}

#[test]
fn pruned_search_behind_a_u_falls_back_and_says_so() {
    // The goal sits east of a U open to the west; the start is inside the U, so every
    // pruned move (towards the goal) is walled in.
    let g = grid(&[".........", ".####....", "....#..G.", ".####....", "........."]);
    let mut state = SearchState::new();
    let options = ImprovedOptions { direction_pruning: true, dynamic_weight: false, p_min: None };
    let q = SearchQuery::improved(Cell::new(2, 2), Cell::new(7, 2), Heuristic::Chebyshev, options);
    let path = state.search(&g, &q).unwrap();
    assert!(state.last_stats().fallback);
    // The fallback went on from where the pruned search stopped: no cell twice.
    let passable = (0..9 * 5).filter(|&i| g.is_passable(Cell::new(i % 9, i / 9))).count();
    assert!(state.last_stats().expanded <= passable);
    assert_eq!(path.cells.first(), Some(&Cell::new(2, 2)));
    assert_eq!(path.cells.last(), Some(&Cell::new(7, 2)));
}

#[test]
fn limits_are_distinct_outcomes() {
    let g = grid(&["........", "........", "........"]);
    let mut state = SearchState::new();
    let mut q = SearchQuery::classic(Cell::new(0, 0), Cell::new(7, 2), Heuristic::Chebyshev);
    q.limits.max_expansions = Some(2);
    assert_eq!(state.search(&g, &q), Err(PlanError::ExpansionLimit(2)));
    assert_eq!(state.last_stats().expanded, 2);
    q.limits = PlanLimits { max_expansions: None, timeout: Some(Duration::ZERO) };
    // A zero budget still finds short paths before the first clock reading.
    assert!(state.search(&g, &q).is_ok());
}

#[test]
fn timeout_stops_a_long_search() {
    let w = 300;
    let mask = vec![true; w * w];
    let g = PassableGrid::from_mask(w, w, &mask);
    let mut state = SearchState::new();
    let mut q = SearchQuery::classic(Cell::new(0, 0), Cell::new(299, 299), Heuristic::Chebyshev);
    q.limits.timeout = Some(Duration::ZERO);
    assert_eq!(state.search(&g, &q), Err(PlanError::Timeout(Duration::ZERO)));
}

#[test]
fn opened_cells_are_recorded_once_each() {
    let g = grid(&["....", ".##.", "...."]);
    let mut state = SearchState::new();
    let mut q = SearchQuery::classic(Cell::new(0, 0), Cell::new(3, 2), Heuristic::Chebyshev);
    q.record_opened = true;
    state.search(&g, &q).unwrap();
    let mut cells = state.opened_cells().to_vec();
    assert_eq!(cells.len(), state.last_stats().opened);
    cells.sort_unstable();
    cells.dedup();
    assert_eq!(cells.len(), state.last_stats().opened);
    assert!(cells.iter().all(|&i| i < 12 && i != 5 && i != 6));
}

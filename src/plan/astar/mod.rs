//! A* on the 8-connected grid: the paper's classic baseline (section 2.2, the
//! "traditional A*" of Table 2) and the improved search of section 2.4 (direction
//! pruning, Table 1; the dynamic weighted heuristic, equations 4-6), as
//! `docs/paper.md` reads them (sections 1.1-1.3).
//!
//! Moves and costs: 8 neighbours, a straight move costs 1 cell and a diagonal one
//! sqrt(2); a diagonal move needs both orthogonal neighbours traversable (no corner
//! cutting, the MovingAI rule). The search works in cell units; callers scale by the
//! resolution. Reported lengths are exact: counted from the path's straight and
//! diagonal steps.
//!
//! Costs are fixed-point integers (2^32 units per cell), so f is exact and ties are
//! real. Tie-breaking is deterministic: the open list pops the lowest f, then the
//! highest g (at 2^-16 cell precision), then the lowest cell index (row-major, row 0 at the
//! bottom). A node is closed when first popped and never reopened: with the classic
//! heuristics (all consistent) the first pop is optimal; with the inadmissible dynamic
//! weight this keeps every node to at most one expansion, at the price of optimality
//! (which the weight gives up anyway).
//!
//! Performance: the grid is padded with a blocked border so a neighbour is one offset;
//! each cell's legal moves (no corner cutting included) are precomputed as a byte mask,
//! and the moves that cannot lower a g (back towards the parent's neighbourhood) are
//! masked out from a table; per-cell state lives in flat arrays reused across queries
//! (4-byte stamps apart from g and the 1-byte parent direction), invalidated by a
//! generation counter instead of being cleared; the open list is a bucket queue on the
//! integer f when f never decreases along a move (classic A*, and the improved search
//! without the dynamic weight), else a 4-ary heap of 16-byte entries; both pop in the
//! same order (a fallback's re-admitted moves aside). The dynamic
//! weight is computed once per cell and kept. Nothing is allocated per expanded node.

mod direction;
mod grid;
mod queue;
#[cfg(test)]
mod tests;
mod weight;

use std::time::{Duration, Instant};

use super::{Heuristic, ImprovedOptions, PlanError, PlanLimits, SearchStats};
use crate::geom::Real;
use crate::map::Cell;
pub use direction::{Direction, DirectionSet, kept_directions};
use direction::{REDUNDANT, STEPS};
pub use grid::PassableGrid;
use queue::{BucketQueue, Entry, HandOffHeap, OpenQueue};
use weight::Weight;

const SQRT_2: f64 = std::f64::consts::SQRT_2;
/// Fixed-point scale of path costs: one cell = 2^32 units. Integer costs make f
/// exact, so ties between equally good nodes are real ties and the tie-breaking rule
/// (higher g first) works; with floats, rounding noise decides them and A* expands
/// every node of a tie plateau.
const UNIT: u64 = 1 << 32;
/// sqrt(2) cells, rounded to the nearest unit (error 1.1e-11 cells per diagonal; the
/// closest distinct path costs on the benchmark maps differ by about 1e-4 cells).
const DIAGONAL: u64 = 6_074_001_000;
/// The clock is read once per this many expansions.
const CLOCK_EVERY: usize = 256;

impl Heuristic {
    /// The estimate in fixed-point units: exact for Chebyshev and octile (consistent with
    /// the integer step costs), rounded down for Euclidean (so it stays admissible).
    #[inline]
    fn estimate_units(self, dx: u32, dy: u32) -> u64 {
        let (max, min) = (u64::from(dx.max(dy)), u64::from(dx.min(dy)));
        match self {
            Heuristic::Chebyshev => max * UNIT,
            Heuristic::Octile => max * UNIT + min * (DIAGONAL - UNIT),
            Heuristic::Euclidean => (f64::from(dx).hypot(f64::from(dy)) * UNIT as f64) as u64,
        }
    }

    /// The estimate for a goal |dx|, |dy| cells away, in cells.
    #[inline]
    pub fn estimate_cells(self, dx: u32, dy: u32) -> f64 {
        let (dx, dy) = (dx as f64, dy as f64);
        match self {
            Heuristic::Chebyshev => dx.max(dy),
            Heuristic::Octile => dx.max(dy) + (SQRT_2 - 1.0) * dx.min(dy),
            Heuristic::Euclidean => (dx * dx + dy * dy).sqrt(),
        }
    }

    /// The name used on the command line and the wire.
    pub fn name(self) -> &'static str {
        match self {
            Heuristic::Chebyshev => "chebyshev",
            Heuristic::Octile => "octile",
            Heuristic::Euclidean => "euclidean",
        }
    }
}

/// What one search is asked: where, how, and within which limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchQuery {
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// h(n).
    pub heuristic: Heuristic,
    /// `None`: classic A*. `Some`: the improved search with these switches.
    pub improved: Option<ImprovedOptions>,
    /// Work bounds.
    pub limits: PlanLimits,
    /// Whether to record the opened cells ([`SearchState::opened_cells`]).
    pub record_opened: bool,
}

impl SearchQuery {
    /// Classic A* from `start` to `goal`, no limits, nothing recorded.
    pub fn classic(start: Cell, goal: Cell, heuristic: Heuristic) -> Self {
        Self { start, goal, heuristic, improved: None, limits: PlanLimits::default(), record_opened: false }
    }

    /// The improved search with `options`.
    pub fn improved(start: Cell, goal: Cell, heuristic: Heuristic, options: ImprovedOptions) -> Self {
        Self { improved: Some(options), ..Self::classic(start, goal, heuristic) }
    }
}

/// A found path.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchPath {
    /// The cells from start to goal, both included.
    pub cells: Vec<Cell>,
    /// Its length in cells (sum of 1 and sqrt(2) steps).
    pub cost_cells: f64,
}

/// [`SearchState::parents`] of the start.
const NO_PARENT: u8 = 8;

/// Generation wrap: stamps are reset when the open stamp gets this close to the top.
const STAMP_LIMIT: u32 = u32::MAX - 3;

/// Reusable search memory: per-cell arrays and the open list, kept between queries and
/// invalidated by a generation counter rather than cleared. One per thread (`plan()`
/// keeps a thread-local one); `bench` keeps one for a whole scenario file.
#[derive(Debug, Default)]
pub struct SearchState {
    /// Per padded cell: `open_stamp` when open in this search, `open_stamp + 1` when
    /// closed, anything else unseen. Kept apart from `g` and `parents` so that the test
    /// most neighbours end at (closed?) reads 4 bytes a cell: a 512 x 512 grid's stamps
    /// fit in L2.
    stamps: Vec<u32>,
    /// Cost from the start per padded cell, in units of 2^-32 cells (valid when seen).
    g: Vec<u64>,
    /// Per padded cell, the direction (counter-clockwise index) of the move that reached
    /// it from its parent; [`NO_PARENT`] at the start.
    parents: Vec<u8>,
    /// The dynamically weighted h per padded cell, computed when the cell is first
    /// opened (valid when seen; weighted searches only).
    h: Vec<u64>,
    /// The nodes a pruned search expanded with some legal move pruned: on fallback,
    /// those moves are tried from each of them.
    deferred: Vec<u32>,
    /// The open list of the searches whose f may decrease or that may fall back.
    heap: HandOffHeap,
    /// The open list of the others (classic A* among them).
    buckets: BucketQueue,
    open_stamp: u32,
    opened_cells: Vec<usize>,
    stats: SearchStats,
    /// Tests: run every search on the 4-ary heap, to compare it with the bucket queue.
    #[cfg(test)]
    force_heap: bool,
}

/// Per-query constants of the inner loop.
struct Ctx<'a> {
    grid: &'a PassableGrid,
    /// The grid's stride, and 2^32 / stride rounded down, for [`Ctx::coordinates`].
    stride: u64,
    stride_inverse: u64,
    goal: usize,
    goal_x: i32,
    goal_y: i32,
    heuristic: Heuristic,
    /// The dynamic weight's tables and per-query constants.
    weight: Option<Weight<'a>>,
    max_expansions: Option<usize>,
    deadline: Option<(Instant, Duration)>,
    record_opened: bool,
    /// Whether the search starts with Table 1's pruning.
    prune: bool,
}

impl Ctx<'_> {
    /// Padded (x, y) of padded index `i`, by a multiplication instead of a division.
    #[inline]
    fn coordinates(&self, i: usize) -> (i32, i32) {
        let i = i as u64;
        // For i < 2^32 the estimate is the row or the one below it.
        let mut y = (i * self.stride_inverse) >> 32;
        let mut x = i - y * self.stride;
        if x >= self.stride {
            y += 1;
            x -= self.stride;
        }
        debug_assert!(x < self.stride && y * self.stride + x == i);
        (x as i32, y as i32)
    }

    /// h at padded (x, y), without the dynamic weight.
    #[inline]
    fn h_plain(&self, x: i32, y: i32) -> u64 {
        self.heuristic.estimate_units((x - self.goal_x).unsigned_abs(), (y - self.goal_y).unsigned_abs())
    }
}

impl SearchState {
    /// Empty state; arrays grow to the largest grid searched.
    pub fn new() -> Self {
        Self::default()
    }

    /// Grows the arrays to fit `grid`, so that the first search on it allocates nothing
    /// (benchmarks call this outside the timed region).
    pub fn reserve_for(&mut self, grid: &PassableGrid) {
        self.load(grid);
    }

    /// Cells the arrays currently hold (the padded size of the largest grid searched).
    pub fn capacity_cells(&self) -> usize {
        self.stamps.len()
    }

    /// Statistics of the last search (also after a failed one). `time_ms` covers the
    /// whole search, fallback included.
    pub fn last_stats(&self) -> SearchStats {
        self.stats
    }

    /// Grid indices (row-major, row 0 at the bottom) of the cells the last search opened,
    /// in order, when the query asked for them; each cell once.
    pub fn opened_cells(&self) -> &[usize] {
        &self.opened_cells
    }

    /// Runs one search. `start` and `goal` must be passable (else [`PlanError::Occupied`]
    /// or [`PlanError::OutsideMap`], in cell coordinates). Time O(N log N) and memory O(N)
    /// for N cells; no allocation once the arrays have grown to the grid.
    ///
    /// ```
    /// use fusion_nav::map::Cell;
    /// use fusion_nav::plan::{Heuristic, PassableGrid, SearchQuery, SearchState};
    /// let grid = PassableGrid::from_mask(3, 3, &[true, true, true, true, false, true, true, true, true]);
    /// let mut state = SearchState::new();
    /// let path = state.search(&grid, &SearchQuery::classic(Cell::new(0, 0), Cell::new(2, 2), Heuristic::Octile)).unwrap();
    /// assert_eq!(path.cost_cells, 4.0); // around the centre: no corner cutting
    /// ```
    pub fn search(&mut self, grid: &PassableGrid, query: &SearchQuery) -> Result<SearchPath, PlanError> {
        // The weight's tables are the grid's, built on its first weighted search: that
        // is map preparation, like the traversability mask, and stays out of the time.
        if query.improved.is_some_and(|o| o.dynamic_weight) {
            grid.weight_tables();
        }
        let started = Instant::now();
        self.stats = SearchStats::default();
        self.opened_cells.clear();
        for (cell, endpoint) in [(query.start, super::Endpoint::Start), (query.goal, super::Endpoint::Goal)] {
            match grid.padded(cell) {
                None => return Err(PlanError::OutsideMap(endpoint, cell.x as Real, cell.y as Real)),
                Some(i) if !grid.passable[i] => {
                    return Err(PlanError::Occupied(endpoint, cell.x as Real, cell.y as Real));
                }
                Some(_) => {}
            }
        }
        if grid.passable.len() > u32::MAX as usize {
            return Err(PlanError::InvalidRequest("grid too large for 32-bit cell indices".into()));
        }
        self.load(grid);
        if self.heap.heap.data.capacity() == 0 {
            self.heap.heap.data.reserve(1024);
        }
        let start = grid.padded(query.start).expect("checked above");
        let goal = grid.padded(query.goal).expect("checked above");
        let (dx, dy) = ((query.goal.x - query.start.x) as f64, (query.goal.y - query.start.y) as f64);
        let weight = query.improved.filter(|o| o.dynamic_weight).map(|o| {
            Weight::new(
                grid.weight_tables(),
                (dx * dx + dy * dy).sqrt(),
                o.p_min,
                (query.goal.x, query.goal.y),
            )
        });
        let ctx = Ctx {
            grid,
            stride: grid.stride as u64,
            stride_inverse: (1u64 << 32) / grid.stride as u64,
            goal,
            goal_x: query.goal.x + 1,
            goal_y: query.goal.y + 1,
            heuristic: query.heuristic,
            weight,
            max_expansions: query.limits.max_expansions,
            deadline: query.limits.timeout.and_then(|t| started.checked_add(t).map(|d| (d, t))),
            record_opened: query.record_opened,
            prune: query.improved.is_some_and(|o| o.direction_pruning),
        };
        let outcome = self.run_on_queue(&ctx, start);
        self.stats.time_ms = started.elapsed().as_secs_f64() * 1e3;
        match outcome? {
            false => Err(PlanError::NoPath),
            true => {
                let mut cells = Vec::new();
                let mut i = goal;
                loop {
                    cells.push(Cell::new((i % grid.stride) as i32 - 1, (i / grid.stride) as i32 - 1));
                    let d = self.parents[i];
                    if d == NO_PARENT {
                        break;
                    }
                    let (dx, dy) = STEPS[usize::from(d)];
                    i = (i as isize - dy as isize * grid.stride as isize - dx as isize) as usize;
                }
                cells.reverse();
                // The exact length from the step counts, not the fixed-point sum.
                let diagonals = cells.windows(2).filter(|w| w[0].x != w[1].x && w[0].y != w[1].y).count();
                let straights = cells.len().saturating_sub(1) - diagonals;
                Ok(SearchPath { cells, cost_cells: straights as f64 + diagonals as f64 * SQRT_2 })
            }
        }
    }

    /// Grows the arrays to the grid. Blocked cells need no marking (the grid's move
    /// masks never lead into one), so a new grid costs nothing once the arrays fit.
    fn load(&mut self, grid: &PassableGrid) {
        let len = grid.passable.len();
        if self.stamps.len() < len {
            self.stamps.resize(len, 0);
            self.g.resize(len, 0);
            self.parents.resize(len, NO_PARENT);
            self.h.resize(len, 0);
        }
    }

    /// The heuristic term of a node at padded (x, y): h, or the dynamically weighted h
    /// (counting clamped obstacle ratios in `stats`).
    #[inline(always)]
    fn h_term(ctx: &Ctx<'_>, stats: &mut SearchStats, x: i32, y: i32) -> u64 {
        let h = ctx.h_plain(x, y);
        let Some(weight) = &ctx.weight else { return h };
        let offsets = ((x - ctx.goal_x).unsigned_abs(), (y - ctx.goal_y).unsigned_abs());
        let (weighted, clamped) = weight.weigh((x - 1) as u32, (y - 1) as u32, offsets, h);
        stats.weight_clamped += usize::from(clamped);
        weighted
    }

    /// Runs the search from `start` on the open list it calls for: the bucket queue when f
    /// never decreases along a move (no dynamic weight), else the 4-ary heap; both pop in
    /// the same order, but for the moves a fallback re-admits, whose keys the bucket queue
    /// raises to the last popped f. `Ok(true)` when the goal was reached.
    fn run_on_queue(&mut self, ctx: &Ctx<'_>, start: usize) -> Result<bool, PlanError> {
        #[cfg(test)]
        let use_heap = ctx.weight.is_some() || self.force_heap;
        #[cfg(not(test))]
        let use_heap = ctx.weight.is_some();
        if use_heap {
            let mut queue = std::mem::take(&mut self.heap);
            let outcome = match ctx.weight {
                Some(_) => self.run::<HandOffHeap, true>(ctx, start, &mut queue),
                None => self.run::<HandOffHeap, false>(ctx, start, &mut queue),
            };
            self.heap = queue;
            outcome
        } else {
            let mut queue = std::mem::take(&mut self.buckets);
            let outcome = self.run::<BucketQueue, false>(ctx, start, &mut queue);
            self.buckets = queue;
            outcome
        }
    }

    /// The search loop over open list `Q`; `WEIGHTED` applies the dynamic weight.
    ///
    /// A pruned search that exhausts its open list falls back without starting again:
    /// every node it expanded with a legal move pruned tries those moves now, and the
    /// search goes on unpruned from where it stopped. Every closed node then has tried
    /// all its legal moves, so the search is complete: it exhausts only once the
    /// start's component is closed.
    fn run<Q: OpenQueue, const WEIGHTED: bool>(
        &mut self,
        ctx: &Ctx<'_>,
        start: usize,
        queue: &mut Q,
    ) -> Result<bool, PlanError> {
        if self.open_stamp >= STAMP_LIMIT {
            self.stamps.fill(0);
            self.open_stamp = 0;
        }
        self.open_stamp += 2;
        let len = ctx.grid.passable.len();
        let Self { stamps, g, parents, h: weighted_h, deferred, opened_cells, stats, .. } = self;
        // Disjoint borrows, sliced to the grid, so the loop keeps them in registers.
        let mut nodes = Nodes {
            stamps: &mut stamps[..len],
            g: &mut g[..len],
            parents: &mut parents[..len],
            h: &mut weighted_h[..len],
            open: self.open_stamp,
            closed: self.open_stamp + 1,
            opened_cells,
            stats,
        };
        let legal = &ctx.grid.moves[..len];
        let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dy as isize * ctx.grid.stride as isize + dx as isize);
        let (sx, sy) = ctx.coordinates(start);
        let h = Self::h_term(ctx, nodes.stats, sx, sy);
        (nodes.stamps[start], nodes.g[start], nodes.parents[start]) = (nodes.open, 0, NO_PARENT);
        nodes.touch(ctx, start);
        queue.reset(Entry::new(h, 0, start as u32));
        deferred.clear();
        let mut prune = ctx.prune;
        loop {
            while let Some(entry) = queue.pop() {
                let i = entry.index();
                if nodes.stamps[i] == nodes.closed {
                    continue;
                }
                nodes.stamps[i] = nodes.closed;
                if i == ctx.goal {
                    return Ok(true);
                }
                if let Some(max) = ctx.max_expansions {
                    if nodes.stats.expanded >= max {
                        return Err(PlanError::ExpansionLimit(max));
                    }
                }
                nodes.stats.expanded += 1;
                if let Some((deadline, budget)) = ctx.deadline {
                    if nodes.stats.expanded % CLOCK_EVERY == 0 && Instant::now() >= deadline {
                        return Err(PlanError::Timeout(budget));
                    }
                }
                let (x, y) = ctx.coordinates(i);
                let mut moves = legal[i];
                let from = nodes.parents[i];
                if prune {
                    let kept = kept_directions(ctx.goal_x - x, ctx.goal_y - y).0;
                    if moves & !kept != 0 {
                        deferred.push(i as u32);
                    }
                    moves &= kept;
                } else if from != NO_PARENT {
                    // Moves that cannot improve anything (see `REDUNDANT`). The parent has
                    // tried all its moves: it was expanded unpruned, or on fallback.
                    let parent = (i as isize - offsets[usize::from(from & 7)]) as usize;
                    moves &= !REDUNDANT[usize::from(from & 7)][usize::from(legal[parent])];
                }
                nodes.relax::<Q, WEIGHTED>(ctx, queue, &offsets, i, (x, y), moves);
                queue.end_expansion();
            }
            if !prune || deferred.is_empty() {
                return Ok(false);
            }
            prune = false;
            nodes.stats.fallback = true;
            for &i in deferred.iter() {
                let i = i as usize;
                let (x, y) = ctx.coordinates(i);
                let pruned = legal[i] & !kept_directions(ctx.goal_x - x, ctx.goal_y - y).0;
                nodes.relax::<Q, WEIGHTED>(ctx, queue, &offsets, i, (x, y), pruned);
            }
            deferred.clear();
            queue.end_expansion();
        }
    }
}

/// The per-cell arrays of one search, sliced to the grid, with this search's stamps.
struct Nodes<'s> {
    stamps: &'s mut [u32],
    g: &'s mut [u64],
    parents: &'s mut [u8],
    h: &'s mut [u64],
    open: u32,
    closed: u32,
    opened_cells: &'s mut Vec<usize>,
    stats: &'s mut SearchStats,
}

impl Nodes<'_> {
    /// Counts (and records) a cell opened for the first time in this search.
    #[inline(always)]
    fn touch(&mut self, ctx: &Ctx<'_>, padded: usize) {
        self.stats.opened += 1;
        if ctx.record_opened {
            let stride = ctx.stride as usize;
            self.opened_cells.push((padded / stride - 1) * ctx.grid.width + padded % stride - 1);
        }
    }

    /// Tries `moves` out of closed node `i` at padded (x, y): each neighbour not closed
    /// whose g it lowers gets this node as parent and goes into the open list.
    #[inline(always)]
    fn relax<Q: OpenQueue, const WEIGHTED: bool>(
        &mut self,
        ctx: &Ctx<'_>,
        queue: &mut Q,
        offsets: &[isize; 8],
        i: usize,
        (x, y): (i32, i32),
        mut moves: u8,
    ) {
        let g = self.g[i];
        while moves != 0 {
            let d = moves.trailing_zeros() as usize & 7;
            moves &= moves - 1;
            let j = (i as isize + offsets[d]) as usize;
            let stamp = self.stamps[j];
            if stamp == self.closed {
                continue;
            }
            let ng = g + if d % 2 == 1 { DIAGONAL } else { UNIT };
            let (nx, ny) = (x + STEPS[d].0, y + STEPS[d].1);
            let h = if stamp == self.open {
                if ng >= self.g[j] {
                    continue;
                }
                if WEIGHTED { self.h[j] } else { ctx.h_plain(nx, ny) }
            } else {
                self.stamps[j] = self.open;
                self.touch(ctx, j);
                if WEIGHTED {
                    let h = SearchState::h_term(ctx, self.stats, nx, ny);
                    self.h[j] = h;
                    h
                } else {
                    ctx.h_plain(nx, ny)
                }
            };
            (self.g[j], self.parents[j]) = (ng, d as u8);
            queue.push(Entry::new(ng + h, ng, j as u32));
        }
    }
}

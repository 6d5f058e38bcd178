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
//! integer f whenever f cannot decrease (classic A*, and the improved search
//! without the dynamic weight), else a 4-ary heap of 16-byte entries; both pop in the
//! same order. Nothing is allocated per expanded node.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use super::sat::SummedAreaTable;
use super::{Heuristic, ImprovedOptions, PlanError, PlanLimits, SearchStats};
use crate::geom::Real;
use crate::map::{Cell, ClearanceMap};

const SQRT_2: f64 = std::f64::consts::SQRT_2;
/// tan(22.5 degrees): the border between a straight and a diagonal bearing sector.
const TAN_22_5: f64 = SQRT_2 - 1.0;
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

/// One of the 8 moves. The discriminants are the paper's Table 1 numbering
/// (docs/paper.md, section 1.2: 1 = S, 2 = E, 3 = N, 4 = W, 5 = SE, 6 = NE, 7 = NW, 8 = SW; y up).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// South, (0, -1).
    S = 1,
    /// East, (1, 0).
    E = 2,
    /// North, (0, 1).
    N = 3,
    /// West, (-1, 0).
    W = 4,
    /// South-east, (1, -1).
    SE = 5,
    /// North-east, (1, 1).
    NE = 6,
    /// North-west, (-1, 1).
    NW = 7,
    /// South-west, (-1, -1).
    SW = 8,
}

/// The directions in counter-clockwise order from east: index k points at k x 45 degrees.
const BY_ANGLE: [Direction; 8] = [
    Direction::E,
    Direction::NE,
    Direction::N,
    Direction::NW,
    Direction::W,
    Direction::SW,
    Direction::S,
    Direction::SE,
];
/// Column and row steps of `BY_ANGLE`.
const STEPS: [(i32, i32); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

impl Direction {
    /// Every direction, counter-clockwise from east.
    pub const ALL: [Direction; 8] = BY_ANGLE;

    /// Column and row step (y up).
    pub fn step(self) -> (i32, i32) {
        STEPS[self.angle_index()]
    }

    /// Angle from +x in multiples of 45 degrees, 0..8.
    fn angle_index(self) -> usize {
        BY_ANGLE.iter().position(|&d| d == self).expect("every direction is listed")
    }
}

/// A set of directions, as a bit mask over the counter-clockwise order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirectionSet(u8);

impl DirectionSet {
    /// All 8 directions.
    pub const ALL: DirectionSet = DirectionSet(0xFF);

    /// Whether `direction` is in the set.
    pub fn contains(self, direction: Direction) -> bool {
        self.0 & (1 << direction.angle_index()) != 0
    }

    /// Number of directions in the set.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// The 45-degree sector (0 = east, counter-clockwise) the bearing of (dx, dy) falls in;
/// sector k covers [k x 45 - 22.5, k x 45 + 22.5) degrees. Integer offsets never fall
/// on a border (tan 22.5 degrees is irrational).
#[inline]
fn bearing_sector(dx: i32, dy: i32) -> usize {
    let (ax, ay) = ((dx as f64).abs(), (dy as f64).abs());
    if ay < ax * TAN_22_5 {
        if dx > 0 { 0 } else { 4 }
    } else if ax < ay * TAN_22_5 {
        if dy > 0 { 2 } else { 6 }
    } else {
        match (dx > 0, dy > 0) {
            (true, true) => 1,
            (false, true) => 3,
            (false, false) => 5,
            (true, false) => 7,
        }
    }
}

/// Mask of the 5 directions within 90 degrees of sector `k`.
const fn sector_mask(k: usize) -> u8 {
    let mut mask = 0u8;
    let mut i = 0;
    while i < 5 {
        mask |= 1 << ((k + 6 + i) % 8);
        i += 1;
    }
    mask
}
const SECTOR_MASKS: [u8; 8] = [
    sector_mask(0),
    sector_mask(1),
    sector_mask(2),
    sector_mask(3),
    sector_mask(4),
    sector_mask(5),
    sector_mask(6),
    sector_mask(7),
];

/// Table 1 as docs/paper.md (section 1.2) reads it: the directions kept at a node whose goal lies at
/// offset (dx, dy) cells (y up). The bearing alpha falls in one 45-degree sector; the 5
/// directions within 90 degrees of that sector's direction are kept, the 3 pointing
/// away dropped. At the goal itself (0, 0) every direction is kept.
///
/// ```
/// use fusion_nav::plan::{kept_directions, Direction};
/// let kept = kept_directions(10, 1); // goal to the east
/// for d in [Direction::S, Direction::E, Direction::N, Direction::SE, Direction::NE] {
///     assert!(kept.contains(d));
/// }
/// assert!(!kept.contains(Direction::W) && kept.len() == 5);
/// ```
pub fn kept_directions(dx: i32, dy: i32) -> DirectionSet {
    if dx == 0 && dy == 0 {
        return DirectionSet::ALL;
    }
    DirectionSet(SECTOR_MASKS[bearing_sector(dx, dy)])
}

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

/// The traversable cells for one robot radius, with a one-cell blocked border so the
/// search needs no bounds checks. Built once per (map, radius); [`super::PlanningMap`]
/// caches it. The summed-area table of its blocked cells (for the dynamic weight) is
/// built on first use.
#[derive(Debug)]
pub struct PassableGrid {
    width: usize,
    height: usize,
    /// `width + 2`.
    stride: usize,
    /// (width + 2) x (height + 2), row-major, row 0 the bottom padding row.
    passable: Vec<bool>,
    /// Per padded cell, the legal moves out of it as a mask over the counter-clockwise
    /// order (bit k: direction k x 45 degrees): the neighbour traversable and, for a
    /// diagonal, both orthogonal neighbours too. 0 for a blocked cell.
    moves: Vec<u8>,
    blocked_table: OnceLock<SummedAreaTable>,
}

impl PassableGrid {
    /// The cells with `clearance >= radius_m`. O(cells).
    pub fn new(clearance: &ClearanceMap, radius_m: Real) -> Self {
        Self::from_mask(clearance.width(), clearance.height(), &clearance.traversable_mask(radius_m))
    }

    /// From a row-major mask (row 0 at the bottom), `true` = traversable.
    /// `mask.len()` must be `width x height`.
    pub fn from_mask(width: usize, height: usize, mask: &[bool]) -> Self {
        assert_eq!(mask.len(), width * height, "mask size");
        Self::from_fn(width, height, |i| mask[i])
    }

    fn from_fn(width: usize, height: usize, passable_at: impl Fn(usize) -> bool) -> Self {
        let stride = width + 2;
        let mut passable = vec![false; stride * (height + 2)];
        for y in 0..height {
            let row = &mut passable[(y + 1) * stride + 1..(y + 1) * stride + 1 + width];
            for (x, p) in row.iter_mut().enumerate() {
                *p = passable_at(y * width + x);
            }
        }
        let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dy as isize * stride as isize + dx as isize);
        let mut moves = vec![0u8; passable.len()];
        for y in 1..=height {
            for x in 1..=width {
                let i = y * stride + x;
                if !passable[i] {
                    continue;
                }
                let mut blocked = 0u8;
                for (d, &offset) in offsets.iter().enumerate() {
                    blocked |= u8::from(!passable[(i as isize + offset) as usize]) << d;
                }
                // A diagonal (odd bit) is also ruled out by a blocked neighbour on either side.
                let cut = (blocked.rotate_left(1) | blocked.rotate_right(1)) & 0xAA;
                moves[i] = !(blocked | cut);
            }
        }
        Self { width, height, stride, passable, moves, blocked_table: OnceLock::new() }
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether the cell is on the grid and traversable.
    pub fn is_passable(&self, cell: Cell) -> bool {
        self.padded(cell).is_some_and(|i| self.passable[i])
    }

    /// Whether a single move from `from` to the neighbour `to` is legal: `to` traversable
    /// and, for a diagonal, both orthogonal neighbours too.
    pub fn can_step(&self, from: Cell, to: Cell) -> bool {
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        if dx.abs() > 1 || dy.abs() > 1 || (dx == 0 && dy == 0) || !self.is_passable(to) {
            return false;
        }
        dx == 0
            || dy == 0
            || (self.is_passable(Cell::new(from.x + dx, from.y))
                && self.is_passable(Cell::new(from.x, from.y + dy)))
    }

    /// The summed-area table of the blocked cells (built on first call, O(cells)).
    pub fn blocked_table(&self) -> &SummedAreaTable {
        self.blocked_table.get_or_init(|| {
            let (w, stride) = (self.width, self.stride);
            SummedAreaTable::new(self.width, self.height, |i| {
                !self.passable[(i / w + 1) * stride + i % w + 1]
            })
        })
    }

    fn padded(&self, cell: Cell) -> Option<usize> {
        (cell.x >= 0 && cell.y >= 0 && (cell.x as usize) < self.width && (cell.y as usize) < self.height)
            .then(|| (cell.y as usize + 1) * self.stride + cell.x as usize + 1)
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

/// The counter-clockwise index of the step (dx, dy), or 8 for (0, 0).
const fn direction_of(dx: i32, dy: i32) -> usize {
    let mut k = 0;
    while k < 8 {
        if STEPS[k].0 == dx && STEPS[k].1 == dy {
            return k;
        }
        k += 1;
    }
    8
}

/// `REDUNDANT[d][m]`: for a node reached by move d from a parent whose legal moves are
/// m, the moves that cannot lower a g: back to the parent, or to a cell next to the
/// parent that the parent reaches in one legal move (cost at most sqrt 2, against at
/// least 2 through the node). When the parent was expanded it either closed that cell
/// or gave it a g at most its own + sqrt 2, so the skipped relaxations would all fail:
/// skipping them changes nothing but the work (neighbour pruning as in jump point
/// search, without the jumps).
static REDUNDANT: [[u8; 256]; 8] = {
    let mut table = [[0u8; 256]; 8];
    let mut d = 0;
    while d < 8 {
        let mut m = 0;
        while m < 256 {
            let mut skip = 0u8;
            let mut e = 0;
            while e < 8 {
                // The cell reached by move e, relative to the parent.
                let (x, y) = (STEPS[d].0 + STEPS[e].0, STEPS[d].1 + STEPS[e].1);
                let back = x == 0 && y == 0;
                if back || (x.abs() <= 1 && y.abs() <= 1 && m & (1 << direction_of(x, y)) != 0) {
                    skip |= 1 << e;
                }
                e += 1;
            }
            table[d][m] = skip;
            m += 1;
        }
        d += 1;
    }
    table
};

/// Generation wrap: stamps are reset when the open stamp gets this close to the top.
const STAMP_LIMIT: u32 = u32::MAX - 3;

/// A heap entry as one 128-bit key, so that the smallest key is the lowest f, then the
/// highest g, then the lowest index: f (fixed point) on top, then `!(g >> 16)` (g at
/// 2^-16 cell precision, saturated at 32 bits), then the padded cell index.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
struct Entry(u128);

impl Entry {
    #[inline]
    fn new(f: u64, g: u64, index: u32) -> Self {
        let g_key = (g >> 16).min(u64::from(u32::MAX)) as u32;
        Self((u128::from(f) << 64) | (u128::from(!g_key) << 32) | u128::from(index))
    }
    #[inline]
    fn index(self) -> usize {
        (self.0 & 0xFFFF_FFFF) as usize
    }
    #[inline]
    fn f(self) -> u64 {
        (self.0 >> 64) as u64
    }
    /// The same entry with f raised to at least `floor`.
    #[inline]
    fn with_f_at_least(self, floor: u64) -> Self {
        if self.f() >= floor {
            self
        } else {
            Self((u128::from(floor) << 64) | (self.0 & u128::from(u64::MAX)))
        }
    }
}

/// A 4-ary min-heap of entries: half the depth of a binary heap, and the four children
/// of a node share one or two cache lines, which is what a large open list pays for.
#[derive(Debug, Default)]
struct OpenList {
    data: Vec<Entry>,
}

impl OpenList {
    #[inline]
    fn clear(&mut self) {
        self.data.clear();
    }

    #[inline]
    fn peek(&self) -> Option<Entry> {
        self.data.first().copied()
    }

    #[inline]
    fn push(&mut self, entry: Entry) {
        let mut i = self.data.len();
        self.data.push(entry);
        while i > 0 {
            let parent = (i - 1) / 4;
            if self.data[parent] <= entry {
                break;
            }
            self.data[i] = self.data[parent];
            i = parent;
        }
        self.data[i] = entry;
    }

    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        let last = self.data.pop()?;
        let n = self.data.len();
        if n == 0 {
            return Some(last);
        }
        let top = self.data[0];
        let mut i = 0;
        loop {
            let first = 4 * i + 1;
            if first >= n {
                break;
            }
            let end = (first + 4).min(n);
            let mut best = first;
            for c in first + 1..end {
                if self.data[c] < self.data[best] {
                    best = c;
                }
            }
            if self.data[best] >= last {
                break;
            }
            self.data[i] = self.data[best];
            i = best;
        }
        self.data[i] = last;
        Some(top)
    }
}

/// The open list as the inner loop sees it: entries go in during an expansion, and
/// the best one comes out. Both implementations pop the lowest f, then the highest g
/// (at 2^-16 cell precision), then the lowest index.
trait OpenQueue {
    /// Empties the queue and puts the start entry in.
    fn reset(&mut self, start: Entry);
    /// Adds a successor of the node being expanded.
    fn push(&mut self, entry: Entry);
    /// Called once after each expansion's pushes.
    fn end_expansion(&mut self);
    /// Takes out the best entry.
    fn pop(&mut self) -> Option<Entry>;
}

/// The 4-ary heap plus a direct hand-off of the node to expand next when a successor
/// beats the whole open list: taking it directly saves a push and a pop and gives
/// exactly the order the heap would. Any key order works, so the improved search (whose
/// dynamic weight makes f non-monotone) uses this one.
#[derive(Debug, Default)]
struct HandOffHeap {
    heap: OpenList,
    queued: Option<Entry>,
}

impl OpenQueue for HandOffHeap {
    #[inline]
    fn reset(&mut self, start: Entry) {
        self.heap.clear();
        self.queued = Some(start);
    }

    #[inline]
    fn push(&mut self, entry: Entry) {
        match self.queued {
            Some(best) if best <= entry => self.heap.push(entry),
            Some(best) => {
                self.heap.push(best);
                self.queued = Some(entry);
            }
            None => self.queued = Some(entry),
        }
    }

    #[inline]
    fn end_expansion(&mut self) {
        if let Some(best) = self.queued {
            if self.heap.peek().is_some_and(|top| top < best) {
                self.heap.push(best);
                self.queued = None;
            }
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        self.queued.take().or_else(|| self.heap.pop())
    }
}

/// Sorts worst first, so that the best ends on top of a stack: insertion sort for the
/// few entries a tie usually has.
#[inline]
fn sort_worst_first(entries: &mut [Entry]) {
    if entries.len() > 16 {
        entries.sort_unstable_by(|a, b| b.cmp(a));
        return;
    }
    for k in 1..entries.len() {
        let entry = entries[k];
        let mut m = k;
        while m > 0 && entries[m - 1] < entry {
            entries[m] = entries[m - 1];
            m -= 1;
        }
        entries[m] = entry;
    }
}

/// log2 of the f range of one [`BucketQueue`] bucket, in fixed-point units: 1/64 cell.
const BUCKET_SHIFT: u32 = 26;
/// Buckets in the ring: 4 cells of f, more than the 2 sqrt 2 by which a successor's f
/// can exceed its parent's (a move changes a consistent h by at most its cost).
const BUCKETS: usize = 256;

/// A bucket queue on f for searches whose f never decreases along a move (A* with a
/// consistent heuristic and no dynamic weight): a ring of buckets 1/64 cell of f wide,
/// and `current`, the bucket being drained, as a stack sorted so that its top is the
/// best entry (lowest f, then highest g, then lowest index). Each entry is put into a
/// bucket once; a bucket is sorted once, when it becomes current. A successor with the
/// f of the node just popped goes on top (sorted among that expansion's successors)
/// without a search: its g is higher than every entry left with that f, because its
/// parent was the best of them and a move costs at least one cell. A successor with a
/// higher f in the current bucket (two f within 1/64 cell: rare) is inserted in order.
/// So the pop order is exactly the 4-ary heap's (up to g saturating at 65 536 cells).
/// All three heuristics are consistent, exactly in fixed point for Chebyshev and octile,
/// and for the rounded-down Euclidean up to the rounding of one `f64` product; a key
/// below the last popped f is raised to it.
#[derive(Debug, Default)]
struct BucketQueue {
    current: Vec<Entry>,
    ring: Vec<Vec<Entry>>,
    /// Bit b set when ring bucket b is not empty.
    occupied: [u64; BUCKETS / 64],
    /// f >> BUCKET_SHIFT of `current` (not wrapped).
    current_key: u64,
    /// f of the last popped entry.
    last: u64,
    /// `current.len()` after the last pop: the successors pushed since sit above it.
    mark: usize,
}

impl BucketQueue {
    /// The first occupied ring bucket at or after `from`, circularly.
    #[inline]
    fn next_occupied(&self, from: usize) -> Option<usize> {
        let words = BUCKETS / 64;
        for step in 0..=words {
            let w = (from / 64 + step) % words;
            let mut bits = self.occupied[w];
            if step == 0 {
                bits &= u64::MAX << (from % 64);
            }
            if bits != 0 {
                return Some(w * 64 + bits.trailing_zeros() as usize);
            }
        }
        None
    }
}

impl OpenQueue for BucketQueue {
    fn reset(&mut self, start: Entry) {
        if self.ring.is_empty() {
            self.ring = (0..BUCKETS).map(|_| Vec::with_capacity(64)).collect();
            self.current.reserve(1024);
        }
        for w in 0..BUCKETS / 64 {
            while self.occupied[w] != 0 {
                self.ring[w * 64 + self.occupied[w].trailing_zeros() as usize].clear();
                self.occupied[w] &= self.occupied[w] - 1;
            }
        }
        self.current.clear();
        self.current.push(start);
        self.last = start.f();
        self.current_key = start.f() >> BUCKET_SHIFT;
        self.mark = 0;
    }

    #[inline]
    fn push(&mut self, entry: Entry) {
        let entry = entry.with_f_at_least(self.last);
        let f = entry.f();
        let key = f >> BUCKET_SHIFT;
        if key != self.current_key {
            let b = (key as usize) % BUCKETS;
            self.ring[b].push(entry);
            self.occupied[b / 64] |= 1 << (b % 64);
        } else if f == self.last {
            self.current.push(entry);
        } else {
            // Below this expansion's successors (all with f == last, so better), in order.
            let at = self.current[..self.mark].partition_point(|e| *e > entry);
            self.current.insert(at, entry);
            self.mark += 1;
        }
    }

    #[inline]
    fn end_expansion(&mut self) {
        let mark = self.mark;
        if self.current.len() > mark + 1 {
            sort_worst_first(&mut self.current[mark..]);
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        if self.current.is_empty() {
            let from = (self.current_key as usize + 1) % BUCKETS;
            let b = self.next_occupied(from)?;
            self.current_key += 1 + ((b + BUCKETS - from) % BUCKETS) as u64;
            self.occupied[b / 64] &= !(1 << (b % 64));
            std::mem::swap(&mut self.current, &mut self.ring[b]);
            sort_worst_first(&mut self.current);
        }
        let top = self.current.pop()?;
        self.last = top.f();
        self.mark = self.current.len();
        Some(top)
    }
}

/// How one phase ended.
enum Phase {
    Found,
    Exhausted,
}

/// Reusable search memory: per-cell arrays and the open list, kept between queries and
/// invalidated by generation counters rather than cleared. One per thread (`plan()`
/// keeps a thread-local one); `bench` keeps one for a whole scenario file.
#[derive(Debug, Default)]
pub struct SearchState {
    /// Per padded cell: `open_stamp` when open this phase, `open_stamp + 1` when closed,
    /// anything else unseen. Kept apart from `g` and `parents` so that the test most
    /// neighbours end at (closed?) reads 4 bytes a cell: a 512 x 512 grid's stamps fit
    /// in L2.
    stamps: Vec<u32>,
    /// Cost from the start per padded cell, in units of 2^-32 cells (valid when seen).
    g: Vec<u64>,
    /// Per padded cell, the direction (counter-clockwise index) of the move that reached
    /// it from its parent; [`NO_PARENT`] at the start.
    parents: Vec<u8>,
    /// Query stamp per cell, for counting distinct opened cells over both phases.
    touched: Vec<u32>,
    /// The open list of the improved search.
    heap: HandOffHeap,
    /// The open list of classic A* and the unweighted improved search.
    buckets: BucketQueue,
    open_stamp: u32,
    query_stamp: u32,
    opened_cells: Vec<usize>,
    stats: SearchStats,
    /// Tests: run every phase on the 4-ary heap, to compare it with the bucket queue.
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
    /// Dynamic weight: the table, R (cells) and the P floor (`None` = 1/A).
    weight: Option<(&'a SummedAreaTable, f64, Option<f64>)>,
    max_expansions: Option<usize>,
    deadline: Option<(Instant, Duration)>,
    record_opened: bool,
    /// Whether the search prunes, so that a fallback phase may follow.
    two_phases: bool,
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
        self.next_query();
        let start = grid.padded(query.start).expect("checked above");
        let goal = grid.padded(query.goal).expect("checked above");
        let (dx, dy) = ((query.goal.x - query.start.x) as f64, (query.goal.y - query.start.y) as f64);
        let mut ctx = Ctx {
            grid,
            stride: grid.stride as u64,
            stride_inverse: (1u64 << 32) / grid.stride as u64,
            goal,
            goal_x: query.goal.x + 1,
            goal_y: query.goal.y + 1,
            heuristic: query.heuristic,
            weight: None,
            max_expansions: query.limits.max_expansions,
            deadline: query.limits.timeout.and_then(|t| started.checked_add(t).map(|d| (d, t))),
            record_opened: query.record_opened,
            two_phases: query.improved.is_some_and(|o| o.direction_pruning),
        };
        let mut prune = false;
        if let Some(options) = query.improved {
            prune = options.direction_pruning;
            if options.dynamic_weight {
                ctx.weight = Some((grid.blocked_table(), (dx * dx + dy * dy).sqrt(), options.p_min));
            }
        }
        let mut outcome = self.phase(&ctx, start, prune);
        if matches!(outcome, Ok(Phase::Exhausted)) && prune {
            self.stats.fallback = true;
            outcome = self.phase(&ctx, start, false);
        }
        self.stats.time_ms = started.elapsed().as_secs_f64() * 1e3;
        match outcome? {
            Phase::Exhausted => Err(PlanError::NoPath),
            Phase::Found => {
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
            self.touched.resize(len, 0);
        }
        if self.heap.heap.data.capacity() == 0 {
            self.heap.heap.data.reserve(1024);
        }
    }

    /// Starts a new query generation.
    fn next_query(&mut self) {
        if self.query_stamp >= u32::MAX - 1 {
            self.touched.iter_mut().for_each(|t| *t = 0);
            self.query_stamp = 0;
        }
        self.query_stamp += 1;
    }

    /// The heuristic term of a node at padded (x, y): h, or the dynamically weighted h
    /// (counting clamped obstacle ratios in `stats`).
    #[inline]
    fn h_term(ctx: &Ctx<'_>, stats: &mut SearchStats, x: i32, y: i32) -> u64 {
        let h = ctx.h_plain(x, y);
        let (adx, ady) = ((x - ctx.goal_x).unsigned_abs(), (y - ctx.goal_y).unsigned_abs());
        let Some((table, big_r, p_min)) = ctx.weight else { return h };
        // Equations 4-6: A = cells of the rectangle spanned by n and the goal, B = blocked
        // cells in it, P = B / A floored at p_min (default 1/A), r and R Euclidean in cells.
        let area = f64::from(adx + 1) * f64::from(ady + 1);
        let blocked = table.count(
            (x - 1) as usize,
            (y - 1) as usize,
            (ctx.goal_x - 1) as usize,
            (ctx.goal_y - 1) as usize,
        );
        let floor = p_min.unwrap_or(1.0 / area);
        let mut p = f64::from(blocked) / area;
        if p < floor {
            p = floor;
            stats.weight_clamped += 1;
        }
        let r = f64::from(adx).hypot(f64::from(ady));
        let ratio = if big_r > 0.0 { r / big_r } else { 0.0 };
        ((1.0 + ratio - p.log10()) * h as f64) as u64
    }

    /// One A* run from `start`; `prune` applies Table 1. Classic A* (no dynamic weight,
    /// so f never decreases along a move) runs on the bucket queue, the rest on the 4-ary
    /// heap; both pop in the same order.
    fn phase(&mut self, ctx: &Ctx<'_>, start: usize, prune: bool) -> Result<Phase, PlanError> {
        #[cfg(test)]
        let use_heap = ctx.weight.is_some() || self.force_heap;
        #[cfg(not(test))]
        let use_heap = ctx.weight.is_some();
        if use_heap {
            let mut queue = std::mem::take(&mut self.heap);
            let outcome = self.run::<HandOffHeap, true>(ctx, start, prune, &mut queue);
            self.heap = queue;
            outcome
        } else {
            let mut queue = std::mem::take(&mut self.buckets);
            let outcome = self.run::<BucketQueue, false>(ctx, start, prune, &mut queue);
            self.buckets = queue;
            outcome
        }
    }

    /// The search loop over open list `Q`; `WEIGHTED` applies the dynamic weight.
    fn run<Q: OpenQueue, const WEIGHTED: bool>(
        &mut self,
        ctx: &Ctx<'_>,
        start: usize,
        prune: bool,
        queue: &mut Q,
    ) -> Result<Phase, PlanError> {
        if self.open_stamp >= STAMP_LIMIT {
            self.stamps.fill(0);
            self.open_stamp = 0;
        }
        self.open_stamp += 2;
        let (open, closed) = (self.open_stamp, self.open_stamp + 1);
        let stride = ctx.grid.stride;
        let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dy as isize * stride as isize + dx as isize);
        let costs: [u64; 8] = std::array::from_fn(|d| if d % 2 == 1 { DIAGONAL } else { UNIT });

        let (sx, sy) = ((start % stride) as i32, (start / stride) as i32);
        // Disjoint borrows, sliced to the grid, so the loop keeps them in registers.
        let len = ctx.grid.passable.len();
        let Self { stamps, g: costs_from_start, parents, touched, query_stamp, opened_cells, stats, .. } =
            self;
        let (stamps, gs, parents) = (&mut stamps[..len], &mut costs_from_start[..len], &mut parents[..len]);
        let legal = &ctx.grid.moves[..len];
        let query_stamp = *query_stamp;
        // Counts (and records) a cell seen for the first time in this query. Without
        // pruning there is one phase, which sees each cell once; only a pruned search
        // (which may fall back to a second phase) needs the per-query stamps.
        let mut touch = |stats: &mut SearchStats, padded: usize| {
            if !ctx.two_phases || touched[padded] != query_stamp {
                if ctx.two_phases {
                    touched[padded] = query_stamp;
                }
                stats.opened += 1;
                if ctx.record_opened {
                    opened_cells.push((padded / stride - 1) * ctx.grid.width + padded % stride - 1);
                }
            }
        };
        let h = Self::h_term(ctx, stats, sx, sy);
        (stamps[start], gs[start], parents[start]) = (open, 0, NO_PARENT);
        touch(stats, start);
        queue.reset(Entry::new(h, 0, start as u32));

        while let Some(entry) = queue.pop() {
            let i = entry.index();
            if stamps[i] == closed {
                continue;
            }
            stamps[i] = closed;
            if i == ctx.goal {
                return Ok(Phase::Found);
            }
            let g = gs[i];
            if let Some(max) = ctx.max_expansions {
                if stats.expanded >= max {
                    return Err(PlanError::ExpansionLimit(max));
                }
            }
            stats.expanded += 1;
            if let Some((deadline, budget)) = ctx.deadline {
                if stats.expanded % CLOCK_EVERY == 0 && Instant::now() >= deadline {
                    return Err(PlanError::Timeout(budget));
                }
            }
            let (x, y) = ctx.coordinates(i);
            let mask = if prune { kept_directions(ctx.goal_x - x, ctx.goal_y - y).0 } else { 0xFF };
            let mut moves = mask & legal[i];
            let from = parents[i];
            if !prune && from != NO_PARENT {
                // Moves that cannot improve anything (see `REDUNDANT`); a pruned phase
                // may not have tried them from the parent, so only the full one skips.
                let parent = (i as isize - offsets[usize::from(from & 7)]) as usize;
                moves &= !REDUNDANT[usize::from(from & 7)][usize::from(legal[parent])];
            }
            while moves != 0 {
                let d = moves.trailing_zeros() as usize & 7;
                moves &= moves - 1;
                let j = (i as isize + offsets[d]) as usize;
                let stamp = stamps[j];
                if stamp == closed {
                    continue;
                }
                let ng = g + costs[d];
                if stamp == open {
                    if ng >= gs[j] {
                        continue;
                    }
                } else {
                    stamps[j] = open;
                    touch(stats, j);
                }
                let (nx, ny) = (x + STEPS[d].0, y + STEPS[d].1);
                let h = if WEIGHTED { Self::h_term(ctx, stats, nx, ny) } else { ctx.h_plain(nx, ny) };
                (gs[j], parents[j]) = (ng, d as u8);
                queue.push(Entry::new(ng + h, ng, j as u32));
            }
            queue.end_expansion();
        }
        Ok(Phase::Exhausted)
    }
}

#[cfg(test)]
mod tests {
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
                    let q = SearchQuery::classic(start, goal, heuristic);
                    assert_eq!(buckets.search(&g, &q), heap.search(&g, &q));
                    assert_eq!(buckets.last_stats().expanded, heap.last_stats().expanded);
                    assert_eq!(buckets.last_stats().opened, heap.last_stats().opened);
                }
            }
        }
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
            let p = state
                .search(&big, &SearchQuery::classic(Cell::new(0, 1), Cell::new(5, 1), Heuristic::Octile));
            assert!((p.unwrap().cost_cells - (3.0 + 2.0 * SQRT_2)).abs() < 1e-9);
            let p = state
                .search(&small, &SearchQuery::classic(Cell::new(0, 0), Cell::new(1, 1), Heuristic::Octile));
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
        state.query_stamp = u32::MAX - 1;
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
}

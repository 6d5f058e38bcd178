//! The 8 moves in counter-clockwise order, Table 1's direction pruning (docs/paper.md,
//! section 1.2), and the table of moves that cannot lower a g.

use super::SQRT_2;

/// tan(22.5 degrees): the border between a straight and a diagonal bearing sector.
const TAN_22_5: f64 = SQRT_2 - 1.0;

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
pub(super) const STEPS: [(i32, i32); 8] =
    [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

impl Direction {
    /// Every direction, counter-clockwise from east.
    pub const ALL: [Direction; 8] = BY_ANGLE;

    /// Column and row step (y up).
    pub fn step(self) -> (i32, i32) {
        STEPS[self.angle_index()]
    }

    /// Angle from +x in multiples of 45 degrees, 0..8.
    pub(super) fn angle_index(self) -> usize {
        BY_ANGLE.iter().position(|&d| d == self).expect("every direction is listed")
    }
}

/// A set of directions, as a bit mask over the counter-clockwise order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirectionSet(pub(super) u8);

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
pub(super) fn bearing_sector(dx: i32, dy: i32) -> usize {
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
pub(super) static REDUNDANT: [[u8; 256]; 8] = {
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

//! The traversable cells of one (map, radius), padded and with precomputed move masks.

use std::sync::OnceLock;

use super::STEPS;
use super::weight::WeightTables;
use crate::geom::Real;
use crate::map::{Cell, ClearanceMap};
use crate::plan::sat::SummedAreaTable;

/// The traversable cells for one robot radius, with a one-cell blocked border so the
/// search needs no bounds checks. Built once per (map, radius); [`crate::plan::PlanningMap`]
/// caches it. The tables of the dynamic weight (the summed-area table of its blocked
/// cells and a table of logarithms) are built on first use.
#[derive(Debug)]
pub struct PassableGrid {
    pub(super) width: usize,
    pub(super) height: usize,
    /// `width + 2`.
    pub(super) stride: usize,
    /// (width + 2) x (height + 2), row-major, row 0 the bottom padding row.
    pub(super) passable: Vec<bool>,
    /// Per padded cell, the legal moves out of it as a mask over the counter-clockwise
    /// order (bit k: direction k x 45 degrees): the neighbour traversable and, for a
    /// diagonal, both orthogonal neighbours too. 0 for a blocked cell.
    pub(super) moves: Vec<u8>,
    weight_tables: OnceLock<WeightTables>,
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
        Self { width, height, stride, passable, moves, weight_tables: OnceLock::new() }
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
        &self.weight_tables().blocked
    }

    /// The tables of the dynamic weight (built on first call, O(cells)).
    pub(super) fn weight_tables(&self) -> &WeightTables {
        self.weight_tables.get_or_init(|| {
            let (w, stride) = (self.width, self.stride);
            WeightTables::new(self.width, self.height, |i| !self.passable[(i / w + 1) * stride + i % w + 1])
        })
    }

    pub(super) fn padded(&self, cell: Cell) -> Option<usize> {
        (cell.x >= 0 && cell.y >= 0 && (cell.x as usize) < self.width && (cell.y as usize) < self.height)
            .then(|| (cell.y as usize + 1) * self.stride + cell.x as usize + 1)
    }
}

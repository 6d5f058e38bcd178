//! The dynamic weighted heuristic (paper section 2.4.2, equations 4-6; docs/paper.md,
//! section 1.3), with what can be computed once per grid and once per query taken out of
//! the per-node work.
//!
//! Per node the weight needs B (the blocked cells of the rectangle spanned by the node
//! and the goal), A (that rectangle's cells), r (the node's distance to the goal) and
//! lg P = lg (B / A). B comes from the grid's summed-area table in four lookups. A is a
//! product of two side lengths, so lg A is the sum of two logarithms, and B is an integer
//! no larger than the grid's blocked cells: both logarithms come from one table of
//! log10(k) built with the grid, instead of a `log10` call per node (which took about a
//! third of the weighted search's instructions). R, its inverse and lg of the P floor are
//! per query.

use super::super::sat::SummedAreaTable;

/// Largest B whose logarithm is tabled (8 MB of table): the rare larger counts, on maps
/// with more than a million blocked cells, call `log10`.
const LOG_TABLE_MAX: usize = 1 << 20;

/// What the dynamic weight needs of one grid: the summed-area table of its blocked cells
/// and log10(k) for every count k the weight can meet (up to [`LOG_TABLE_MAX`]).
#[derive(Debug)]
pub(super) struct WeightTables {
    pub(super) blocked: SummedAreaTable,
    /// `log10[k]` = log10(k) for k >= 1 (entry 0 unused): the side lengths of A, at most
    /// max(width, height), and the counts B, at most the blocked cells.
    log10: Vec<f64>,
}

impl WeightTables {
    /// Tables of a `width` x `height` grid whose flat cell `i` is blocked when
    /// `is_blocked(i)`. O(cells).
    pub(super) fn new(width: usize, height: usize, is_blocked: impl Fn(usize) -> bool) -> Self {
        let blocked = SummedAreaTable::new(width, height, is_blocked);
        let total =
            if width == 0 || height == 0 { 0 } else { blocked.count(0, 0, width - 1, height - 1) as usize };
        let len = width.max(height).max(total.min(LOG_TABLE_MAX)) + 1;
        let log10 = (0..len).map(|k| (k as f64).log10()).collect();
        Self { blocked, log10 }
    }

    /// log10(k) for k >= 1.
    #[inline]
    fn log10(&self, k: u32) -> f64 {
        match self.log10.get(k as usize) {
            Some(&lg) => lg,
            None => f64::from(k).log10(),
        }
    }
}

/// The per-query constants of the weight.
#[derive(Clone, Copy, Debug)]
pub(super) struct Weight<'a> {
    tables: &'a WeightTables,
    /// 1 / R, R the start's Euclidean distance to the goal in cells (0 when R = 0).
    inverse_big_r: f64,
    /// The P floor and its log10; `None`: 1 / A.
    p_min: Option<(f64, f64)>,
    /// The goal, unpadded.
    goal_x: u32,
    goal_y: u32,
}

impl<'a> Weight<'a> {
    /// The weight of a search towards `goal` from `big_r` cells away.
    pub(super) fn new(tables: &'a WeightTables, big_r: f64, p_min: Option<f64>, goal: (i32, i32)) -> Self {
        Self {
            tables,
            inverse_big_r: if big_r > 0.0 { 1.0 / big_r } else { 0.0 },
            p_min: p_min.map(|p| (p, p.log10())),
            goal_x: goal.0 as u32,
            goal_y: goal.1 as u32,
        }
    }

    /// The weighted h of a node at unpadded (x, y), |dx|, |dy| cells from the goal, whose
    /// unweighted h is `h` (fixed point): (1 + r/R - lg P) h, P = B / A floored at
    /// `p_min` (default 1 / A). Also whether P was raised to its floor.
    #[inline(always)]
    pub(super) fn weigh(&self, x: u32, y: u32, (adx, ady): (u32, u32), h: u64) -> (u64, bool) {
        let tables = self.tables;
        let blocked =
            tables.blocked.count(x as usize, y as usize, self.goal_x as usize, self.goal_y as usize);
        let lg_area = tables.log10(adx + 1) + tables.log10(ady + 1);
        let (lg_p, clamped) = match self.p_min {
            None if blocked == 0 => (-lg_area, true),
            None => (tables.log10(blocked) - lg_area, false),
            Some((floor, lg_floor)) => {
                // The comparison on P itself, so that the clamped count is exact.
                let area = f64::from(adx + 1) * f64::from(ady + 1);
                if f64::from(blocked) / area < floor {
                    (lg_floor, true)
                } else {
                    (tables.log10(blocked) - lg_area, false)
                }
            }
        };
        // Exact squares (below 2^53), so the root is the correctly rounded distance.
        let (fx, fy) = (f64::from(adx), f64::from(ady));
        let ratio = (fx * fx + fy * fy).sqrt() * self.inverse_big_r;
        // Through i64, whose conversions are single instructions (those of u64 are not): h
        // and the weighted h stay far below 2^63, and the weight is at least 1.
        (((1.0 + ratio - lg_p) * h as i64 as f64) as i64 as u64, clamped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The formula as the paper writes it, with `log10` and a division.
    fn direct(blocked: u32, (adx, ady): (u32, u32), big_r: f64, p_min: Option<f64>, h: f64) -> f64 {
        let area = f64::from(adx + 1) * f64::from(ady + 1);
        let p = (f64::from(blocked) / area).max(p_min.unwrap_or(1.0 / area));
        let r = f64::from(adx).hypot(f64::from(ady));
        (1.0 + r / big_r - p.log10()) * h
    }

    #[test]
    fn weight_matches_the_formula() {
        // A 6 x 4 grid with its left column blocked.
        let tables = WeightTables::new(6, 4, |i| i % 6 == 0);
        let h = 5u64 << 32;
        for p_min in [None, Some(0.01), Some(0.5)] {
            let weight = Weight::new(&tables, 5.0, p_min, (5, 3));
            for (x, y) in [(0, 0), (1, 0), (0, 3), (5, 3), (2, 1)] {
                let (adx, ady) = (5 - x, 3 - y);
                let blocked = tables.blocked.count(x as usize, y as usize, 5, 3);
                let (w, clamped) = weight.weigh(x, y, (adx, ady), h);
                let expected = direct(blocked, (adx, ady), 5.0, p_min, h as f64);
                assert!((w as f64 - expected).abs() <= expected * 1e-14 + 1.0, "({x}, {y}) {p_min:?}");
                let p = f64::from(blocked) / f64::from((adx + 1) * (ady + 1));
                assert_eq!(
                    clamped,
                    p < p_min.unwrap_or(1.0 / f64::from((adx + 1) * (ady + 1))) || blocked == 0
                );
            }
        }
    }

    #[test]
    fn counts_beyond_the_table_call_log10() {
        let tables = WeightTables::new(3, 3, |_| true);
        assert_eq!(tables.log10(9), 9f64.log10());
        assert_eq!(tables.log10(1_000_000_007), 1_000_000_007f64.log10());
    }
}

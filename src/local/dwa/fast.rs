//! The DWA's only `unsafe` code, behind safe wrappers: an SSE clamp and an unchecked
//! lookup into the map's padded clearance grid, and an unchecked float-to-integer
//! truncation of a skip count. Each is on the hottest loop of a control step, where the
//! checked forms cost a branch or a dozen instructions per call; each wrapper checks (or
//! establishes) what its `unsafe` block needs, so it is sound for every input.

use crate::geom::Real;
use crate::map::ClearanceMap;

/// `f` clamped into [0, last], a NaN `f` to 0 (for a `last` that is not NaN): on x86-64 one
/// `maxsd` and one `minsd` (plain comparisons compile to branches there, on the DWA's
/// hottest line).
#[inline(always)]
pub(super) fn clamp_cell(f: Real, last: Real) -> Real {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvtsd_f64, _mm_max_sd, _mm_min_sd, _mm_set_sd, _mm_setzero_pd};
        // `maxsd a, b` is `a > b ? a : b`: b when a is NaN.
        // SAFETY: SSE2 is part of the x86-64 baseline, so these are always available.
        unsafe { _mm_cvtsd_f64(_mm_min_sd(_mm_max_sd(_mm_set_sd(f), _mm_setzero_pd()), _mm_set_sd(last))) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let f = if f > 0.0 { f } else { 0.0 };
        if f < last { f } else { last }
    }
}

/// A [`ClearanceMap`]'s padded values (one obstacle cell on every side), looked up at
/// fractional padded-cell coordinates clamped into the padded grid.
#[derive(Clone, Copy, Debug)]
pub(super) struct PaddedCells<'a> {
    /// [`ClearanceMap::padded_values`].
    values: &'a [f32],
    /// Width plus two.
    stride: usize,
    /// The largest padded column and row (width and height plus one).
    last: [Real; 2],
}

impl<'a> PaddedCells<'a> {
    /// The padded grid of `map`.
    pub(super) fn new(map: &'a ClearanceMap) -> Self {
        let (width, height) = (map.width(), map.height());
        let values = map.padded_values();
        // What `value_at` relies on: every clamped cell is inside `values`, and the largest
        // padded column and row fit a u32.
        assert_eq!(values.len(), (width + 2) * (height + 2), "a clearance map's padded grid");
        assert!(width < u32::MAX as usize && height < u32::MAX as usize, "a clearance map's size");
        Self { values, stride: width + 2, last: [width as Real + 1.0, height as Real + 1.0] }
    }

    /// The value of the padded cell containing (fx, fy), both clamped into the grid first
    /// (a NaN to 0).
    #[inline]
    pub(super) fn value_at(&self, fx: Real, fy: Real) -> f32 {
        let fx = clamp_cell(fx, self.last[0]);
        let fy = clamp_cell(fy, self.last[1]);
        // SAFETY: both are finite and in [0, last] (clamped just above; `last` is a width or
        // height plus one, below u32::MAX, checked in `new`), so truncation to u32 is defined
        // (the floor), and the index is at most (height + 1) * stride + width + 1, the last
        // element of the padded grid (its length is checked in `new`).
        unsafe {
            let (cx, cy) = (fx.to_int_unchecked::<u32>() as usize, fy.to_int_unchecked::<u32>() as usize);
            *self.values.get_unchecked(cy * self.stride + cx)
        }
    }
}

/// `x` truncated towards zero when it lies in [0, `bound`), else `None` (NaN included).
#[inline(always)]
pub(super) fn truncate_below(x: Real, bound: u32) -> Option<u32> {
    if x >= 0.0 && x < Real::from(bound) {
        // SAFETY: x is in [0, bound) (checked just above, so not NaN), whose truncation
        // fits a u32.
        Some(unsafe { x.to_int_unchecked::<u32>() })
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Point2;
    use crate::map::{CellState, OccupancyGrid};

    /// Values around every edge the wrappers care about.
    fn probes(last: Real) -> Vec<Real> {
        let mut out = vec![Real::NAN, Real::INFINITY, Real::NEG_INFINITY, -0.0, 0.0, last, -last];
        for i in -40..=40 {
            let x = i as Real * 0.37;
            out.extend([x, x.next_up(), x.next_down(), last + x, (last + x).next_down()]);
        }
        out
    }

    #[test]
    fn clamp_cell_is_the_plain_clamp_with_nan_to_zero() {
        for last in [1.0, 3.0, 7.5, 101.0] {
            for f in probes(last) {
                let plain = if f > 0.0 { f } else { 0.0 };
                let plain = if plain < last { plain } else { last };
                assert_eq!(clamp_cell(f, last).to_bits(), plain.to_bits(), "{f} into [0, {last}]");
            }
        }
    }

    #[test]
    fn padded_lookups_are_checked_lookups_of_the_clamped_cell() {
        let mut grid = OccupancyGrid::free(5, 3, 0.5, Point2::new(-1.0, 2.0));
        grid.set(crate::map::Cell::new(2, 1), CellState::Occupied);
        let map = ClearanceMap::new(&grid, false);
        let cells = PaddedCells::new(&map);
        let (stride, last) = (map.width() + 2, [map.width() as Real + 1.0, map.height() as Real + 1.0]);
        for fx in probes(last[0]) {
            for fy in probes(last[1]) {
                let clamp = |f: Real, last: Real| if f.is_nan() { 0.0 } else { f.clamp(0.0, last) };
                let (cx, cy) = (clamp(fx, last[0]) as usize, clamp(fy, last[1]) as usize);
                let want = map.padded_values()[cy * stride + cx];
                assert_eq!(cells.value_at(fx, fy).to_bits(), want.to_bits(), "({fx}, {fy})");
            }
        }
    }

    #[test]
    fn truncate_below_is_the_checked_truncation() {
        for bound in [0, 1, 30, 1000] {
            for x in probes(bound as Real) {
                let want = (x >= 0.0 && x < bound as Real).then(|| x.trunc() as u32);
                assert_eq!(truncate_below(x, bound), want, "{x} below {bound}");
            }
        }
        assert_eq!(truncate_below((u32::MAX as Real).next_down(), u32::MAX), Some(u32::MAX - 1));
    }
}

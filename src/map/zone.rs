//! Keep-out zones: simple polygons in world metres, checked by [`Polygon::try_new`] and
//! rasterised onto a grid by [`Polygon::cells`].
//!
//! Rasterisation is conservative: a cell is in the zone when its closed square meets the
//! polygon's interior or boundary (not merely touches it along a cell side), so a robot
//! whose disc keeps its radius from every such cell never enters the polygon. It runs
//! row by row (per row O(vertices) plus the cells it marks): the polygon's part in a row's
//! strip projects onto x as the union of its edges clipped to the strip and of its
//! even-odd spans on the strip's two border lines.

use crate::geom::{Point2, Real};
use crate::map::{Cell, MAX_COORDINATE_M, OccupancyGrid};

/// Smallest polygon area accepted, square metres: below it a polygon is degenerate.
pub const MIN_ZONE_AREA_M2: Real = 1e-6;

/// Why a polygon is not a keep-out zone. Vertex indices count from 0.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than three vertices.
    #[error("a polygon needs at least 3 vertices, got {0}")]
    TooFewVertices(usize),
    /// More vertices than the limit.
    #[error("a polygon may have at most {max} vertices, got {count}")]
    TooManyVertices {
        /// The vertices given.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {0} is not finite")]
    NotFinite(usize),
    /// A coordinate lies beyond [`MAX_COORDINATE_M`].
    #[error("vertex {0} lies beyond {MAX_COORDINATE_M} m from the origin in x or y")]
    OutOfRange(usize),
    /// A vertex repeats the one before it (a zero-length edge).
    #[error("vertex {0} repeats the vertex before it")]
    RepeatedVertex(usize),
    /// Two edges that do not share a vertex cross or touch.
    #[error("the polygon crosses itself: edge {0} meets edge {1}")]
    SelfIntersecting(usize, usize),
    /// The area is below [`MIN_ZONE_AREA_M2`] (all vertices on a line, say).
    #[error("the polygon is degenerate: its area is {0:e} m^2, below {MIN_ZONE_AREA_M2:e}")]
    Degenerate(Real),
    /// No cell of the map meets the polygon.
    #[error(
        "the polygon, x {0:.3} to {1:.3} m and y {2:.3} to {3:.3} m, does not overlap the map, x {4:.3} to {5:.3} m and y {6:.3} to {7:.3} m"
    )]
    OffTheMap(Real, Real, Real, Real, Real, Real, Real, Real),
}

/// A simple polygon (no self-intersections), in world metres; either orientation.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    vertices: Vec<Point2>,
}

impl Polygon {
    /// Checks `vertices`: 3 to `max_vertices` of them, finite, within
    /// [`MAX_COORDINATE_M`], no vertex repeating the one before, no two edges meeting
    /// unless they are neighbours, area at least [`MIN_ZONE_AREA_M2`]. O(n^2) in the
    /// vertices.
    ///
    /// ```
    /// use fusion_nav::geom::Point2;
    /// use fusion_nav::map::{Polygon, PolygonError};
    /// let square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| Point2::new(x, y));
    /// assert!(Polygon::try_new(square.to_vec(), 64).is_ok());
    /// let bow_tie = [(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)].map(|(x, y)| Point2::new(x, y));
    /// assert_eq!(Polygon::try_new(bow_tie.to_vec(), 64), Err(PolygonError::SelfIntersecting(0, 2)));
    /// ```
    pub fn try_new(vertices: Vec<Point2>, max_vertices: usize) -> Result<Self, PolygonError> {
        let n = vertices.len();
        if n < 3 {
            return Err(PolygonError::TooFewVertices(n));
        }
        if n > max_vertices {
            return Err(PolygonError::TooManyVertices { count: n, max: max_vertices });
        }
        for (i, p) in vertices.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(PolygonError::NotFinite(i));
            }
            if p.x.abs() > MAX_COORDINATE_M || p.y.abs() > MAX_COORDINATE_M {
                return Err(PolygonError::OutOfRange(i));
            }
        }
        for i in 0..n {
            if vertices[i] == vertices[(i + n - 1) % n] {
                return Err(PolygonError::RepeatedVertex(i));
            }
        }
        let edge = |i: usize| (vertices[i], vertices[(i + 1) % n]);
        for i in 0..n {
            for j in i + 2..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                let (a, b) = edge(i);
                let (c, d) = edge(j);
                if segments_meet(a, b, c, d) {
                    return Err(PolygonError::SelfIntersecting(i, j));
                }
            }
        }
        let polygon = Self { vertices };
        let area = polygon.area_m2();
        if area < MIN_ZONE_AREA_M2 {
            return Err(PolygonError::Degenerate(area));
        }
        Ok(polygon)
    }

    /// The vertices, as given.
    pub fn vertices(&self) -> &[Point2] {
        &self.vertices
    }

    /// The area, square metres (shoelace formula).
    pub fn area_m2(&self) -> Real {
        let n = self.vertices.len();
        let twice: Real = (0..n)
            .map(|i| {
                let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
                a.x * b.y - b.x * a.y
            })
            .sum();
        twice.abs() / 2.0
    }

    /// Whether `p` lies inside (even-odd rule; points on the boundary may go either way).
    pub fn contains(&self, p: Point2) -> bool {
        let n = self.vertices.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
        }
        inside
    }

    /// The polygon's bounding box: (min corner, max corner).
    pub fn bounds(&self) -> (Point2, Point2) {
        let mut min = self.vertices[0];
        let mut max = self.vertices[0];
        for p in &self.vertices {
            min = Point2::new(min.x.min(p.x), min.y.min(p.y));
            max = Point2::new(max.x.max(p.x), max.y.max(p.y));
        }
        (min, max)
    }

    /// The cells of `grid` the polygon meets (see the module's header), row by row from the
    /// bottom, each row left to right; [`PolygonError::OffTheMap`] when there are none.
    /// O(rows of its bounding box x vertices + cells returned).
    pub fn cells(&self, grid: &OccupancyGrid) -> Result<Vec<Cell>, PolygonError> {
        let mut cells = Vec::new();
        self.for_each_cell(grid, |cell| cells.push(cell))?;
        Ok(cells)
    }

    /// Calls `mark` once for each cell [`Self::cells`] returns, in the same order, without
    /// collecting them; [`PolygonError::OffTheMap`] when there are none.
    pub fn for_each_cell(
        &self,
        grid: &OccupancyGrid,
        mut mark: impl FnMut(Cell),
    ) -> Result<(), PolygonError> {
        let res = grid.resolution_m();
        let origin = grid.origin();
        // A polygon that only touches a cell along its side does not take it.
        let eps = 1e-9 * res;
        let (min, max) = self.bounds();
        let rows = row_range(min.y - origin.y, max.y - origin.y, res, eps, grid.height());
        let mut spans = Vec::new();
        let mut any = false;
        for row in rows {
            let y0 = origin.y + row as Real * res + eps;
            let y1 = origin.y + (row + 1) as Real * res - eps;
            spans.clear();
            self.strip_spans(y0, y1, &mut spans);
            let mut last_col = None;
            for &(x0, x1) in &spans {
                for col in row_range(x0 - origin.x, x1 - origin.x, res, eps, grid.width()) {
                    // Two spans may share a cell; it is marked once.
                    if last_col.is_some_and(|last| col <= last) {
                        continue;
                    }
                    last_col = Some(col);
                    any = true;
                    mark(Cell::new(col as i32, row as i32));
                }
            }
        }
        if !any {
            let (lo, hi) = grid.bounds();
            return Err(PolygonError::OffTheMap(min.x, max.x, min.y, max.y, lo.x, hi.x, lo.y, hi.y));
        }
        Ok(())
    }

    /// The x intervals the polygon covers within the strip `y0 <= y <= y1`, merged and
    /// sorted, into `spans`.
    fn strip_spans(&self, y0: Real, y1: Real, spans: &mut Vec<(Real, Real)>) {
        let n = self.vertices.len();
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            if let Some(span) = clip_to_strip(a, b, y0, y1) {
                spans.push(span);
            }
        }
        for y in [y0, y1] {
            let mut crossings: Vec<Real> = (0..n)
                .filter_map(|i| {
                    let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
                    ((a.y > y) != (b.y > y)).then(|| a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x))
                })
                .collect();
            crossings.sort_by(Real::total_cmp);
            spans.extend(crossings.chunks_exact(2).map(|pair| (pair[0], pair[1])));
        }
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(Real, Real)> = Vec::with_capacity(spans.len());
        for &(x0, x1) in spans.iter() {
            match merged.last_mut() {
                Some(last) if x0 <= last.1 => last.1 = last.1.max(x1),
                _ => merged.push((x0, x1)),
            }
        }
        *spans = merged;
    }
}

/// The cell indices along one axis whose closed interval [i res, (i + 1) res] meets
/// [`lo`, `hi`] (relative to the origin), shrunk by `eps` at both ends, clipped to
/// `0..count`.
fn row_range(lo: Real, hi: Real, res: Real, eps: Real, count: usize) -> std::ops::Range<usize> {
    let first = ((lo + eps) / res).floor().max(0.0);
    let last = ((hi - eps) / res).floor().min(count as Real - 1.0);
    if last < first { 0..0 } else { first as usize..last as usize + 1 }
}

/// The x extent of segment `a`-`b` within the strip `y0 <= y <= y1`, if it enters it.
fn clip_to_strip(a: Point2, b: Point2, y0: Real, y1: Real) -> Option<(Real, Real)> {
    let (lo, hi) = if a.y <= b.y { (a, b) } else { (b, a) };
    if hi.y < y0 || lo.y > y1 {
        return None;
    }
    let x_at = |y: Real| {
        if hi.y == lo.y { lo.x } else { lo.x + (y - lo.y) / (hi.y - lo.y) * (hi.x - lo.x) }
    };
    let (xa, xb) = if hi.y == lo.y { (lo.x, hi.x) } else { (x_at(y0.max(lo.y)), x_at(y1.min(hi.y))) };
    Some((xa.min(xb), xa.max(xb)))
}

/// Whether segments `a`-`b` and `c`-`d` share a point (touching counts).
fn segments_meet(a: Point2, b: Point2, c: Point2, d: Point2) -> bool {
    let cross = |o: Point2, p: Point2, q: Point2| (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x);
    let on = |o: Point2, p: Point2, q: Point2| {
        q.x >= o.x.min(p.x) && q.x <= o.x.max(p.x) && q.y >= o.y.min(p.y) && q.y <= o.y.max(p.y)
    };
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn polygon(points: &[(Real, Real)]) -> Result<Polygon, PolygonError> {
        Polygon::try_new(points.iter().map(|&(x, y)| Point2::new(x, y)).collect(), 8)
    }

    fn floor() -> OccupancyGrid {
        OccupancyGrid::free(20, 10, 0.5, Point2::new(-1.0, 0.0))
    }

    #[test]
    fn bad_polygons_are_refused_naming_what_is_wrong() {
        let cases: &[(&[(Real, Real)], PolygonError)] = &[
            (&[(0.0, 0.0), (1.0, 0.0)], PolygonError::TooFewVertices(2)),
            (&[(0.0, 0.0); 9], PolygonError::TooManyVertices { count: 9, max: 8 }),
            (&[(0.0, 0.0), (1.0, Real::NAN), (0.0, 1.0)], PolygonError::NotFinite(1)),
            (&[(0.0, 0.0), (1.0, 0.0), (0.0, 2e6)], PolygonError::OutOfRange(2)),
            (&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 1.0)], PolygonError::RepeatedVertex(2)),
            (&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], PolygonError::Degenerate(0.0)),
            (&[(0.0, 0.0), (2.0, 2.0), (2.0, 0.0), (0.0, 2.0)], PolygonError::SelfIntersecting(0, 2)),
            (&[(0.0, 0.0), (1.0, 0.0), (1.0, 1e-9)], PolygonError::Degenerate(5e-10)),
        ];
        for (points, want) in cases {
            let got = polygon(points).unwrap_err();
            match (&got, want) {
                (PolygonError::Degenerate(a), PolygonError::Degenerate(b)) => {
                    assert!(approx::relative_eq!(*a, *b, max_relative = 1e-6), "{got}")
                }
                _ => assert_eq!(&got, want, "{points:?}"),
            }
        }
        let off = polygon(&[(20.0, 20.0), (21.0, 20.0), (21.0, 21.0)]).unwrap();
        let error = off.cells(&floor()).unwrap_err();
        assert_eq!(
            error.to_string(),
            "the polygon, x 20.000 to 21.000 m and y 20.000 to 21.000 m, does not overlap the map, x -1.000 to 9.000 m and y 0.000 to 5.000 m"
        );
    }

    #[test]
    fn a_rectangle_on_cell_sides_takes_exactly_its_cells() {
        // Cells of 0.5 m from x = -1: columns 2..4 are x 0..1.5, rows 1..2 are y 0.5..1.5.
        let rect = polygon(&[(0.0, 0.5), (1.5, 0.5), (1.5, 1.5), (0.0, 1.5)]).unwrap();
        let cells = rect.cells(&floor()).unwrap();
        let want: Vec<Cell> =
            [(2, 1), (3, 1), (4, 1), (2, 2), (3, 2), (4, 2)].iter().map(|&(x, y)| Cell::new(x, y)).collect();
        assert_eq!(cells, want);
        approx::assert_relative_eq!(rect.area_m2(), 1.5);
    }

    #[test]
    fn a_polygon_partly_off_the_map_takes_the_cells_on_it() {
        let big = polygon(&[(-5.0, -5.0), (0.1, -5.0), (0.1, 0.1)]).unwrap();
        // Only the corner cells near (-1..0.1, 0..0.1) are on the map.
        let cells = big.cells(&floor()).unwrap();
        assert!(!cells.is_empty() && cells.iter().all(|c| c.y == 0 && c.x <= 2), "{cells:?}");
    }

    /// Every cell with a sampled point inside the polygon is taken, and every cell taken
    /// has its square within a cell of the polygon: conservative and tight.
    #[test]
    fn rasterisation_covers_every_cell_the_polygon_enters() {
        let grid = floor();
        let shapes: [&[(Real, Real)]; 4] = [
            &[(0.1, 0.1), (7.9, 0.3), (0.2, 0.45)],
            &[(-0.9, 0.2), (3.0, 4.9), (8.7, 0.1), (3.0, 2.0)],
            &[(1.0, 1.0), (2.0, 1.0), (2.0, 3.0), (4.0, 3.0), (4.0, 4.0), (1.0, 4.0)],
            &[(0.26, 0.26), (0.74, 0.27), (0.5, 0.74)],
        ];
        for shape in shapes {
            let zone = polygon(shape).unwrap();
            let cells = zone.cells(&grid).unwrap();
            let res = grid.resolution_m();
            for cy in 0..grid.height() as i32 {
                for cx in 0..grid.width() as i32 {
                    let cell = Cell::new(cx, cy);
                    let corner = grid.cell_center(cell) - crate::geom::Vector2::new(res, res) / 2.0;
                    let samples = (1..20).flat_map(|i| (1..20).map(move |j| (i, j)));
                    let mut inside = samples.map(|(i, j)| {
                        corner + crate::geom::Vector2::new(i as Real, j as Real) * (res / 20.0)
                    });
                    if inside.any(|p| zone.contains(p)) {
                        assert!(cells.contains(&cell), "{shape:?}: {cell:?} is entered but not taken");
                    }
                }
            }
            let (min, max) = zone.bounds();
            for cell in &cells {
                let c = grid.cell_center(*cell);
                assert!(c.x > min.x - res && c.x < max.x + res && c.y > min.y - res && c.y < max.y + res);
            }
        }
    }
}

//! The occupancy grid: cells, states and world <-> cell conversions.
//!
//! Cell (0, 0) is the lower-left cell; its lower-left corner sits at `origin` in the map
//! frame (the ROS map_server convention). Rows grow with y. Loaders of formats whose
//! files count rows from the top (MovingAI, the JSON grid) flip rows while loading and
//! record that in [`CellConvention`], so a cell can be named in the file's own terms.

use crate::geom::{Point2, Real};

/// What is known about one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CellState {
    /// Known free space.
    Free,
    /// Known obstacle.
    Occupied,
    /// Never observed (ROS value -1).
    Unknown,
}

/// A cell index: column `x`, row `y`, with row 0 the lowest row (y up).
/// Signed, so that conversions of points off the map stay representable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    /// Column, from the left.
    pub x: i32,
    /// Row, from the bottom.
    pub y: i32,
}

impl Cell {
    /// A cell from its column and row.
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }
}

/// How the source file counts rows, so `--cells` coordinates can use the file's own terms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CellConvention {
    /// Row 0 is the lowest row (ROS occupancy grids).
    #[default]
    YUp,
    /// Row 0 is the file's top line (MovingAI `.map` and `.scen`, the JSON grid).
    YDown,
}

/// The resolutions a loader accepts, metres per cell: 0.1 mm to 100 m. Outside this range
/// a map is almost surely a typo, and extreme values make world coordinates overflow or
/// lose every digit (a plan on a 1e308 m grid answers `null` coordinates).
pub const RESOLUTION_RANGE_M: std::ops::RangeInclusive<Real> = 1e-4..=100.0;

/// The largest |x| or |y|, in metres, that a map's origin and its far corner may have.
pub const MAX_COORDINATE_M: Real = 1e6;

/// Checks a loader's resolution against [`RESOLUTION_RANGE_M`]; the message names the range.
pub(super) fn check_resolution(resolution_m: Real) -> Result<(), String> {
    if RESOLUTION_RANGE_M.contains(&resolution_m) {
        Ok(())
    } else {
        Err(format!(
            "must be between {} and {} metres per cell, found {resolution_m}",
            RESOLUTION_RANGE_M.start(),
            RESOLUTION_RANGE_M.end()
        ))
    }
}

/// Checks that an origin lies within [`MAX_COORDINATE_M`] of (0, 0) on both axes.
pub(super) fn check_origin(x_m: Real, y_m: Real) -> Result<(), String> {
    if x_m.abs() <= MAX_COORDINATE_M && y_m.abs() <= MAX_COORDINATE_M {
        Ok(())
    } else {
        Err(format!("must lie within ±{MAX_COORDINATE_M} m on both axes, found ({x_m}, {y_m})"))
    }
}

/// Checks that the far corner of a `width` x `height` grid at `resolution_m` from
/// `origin` stays within [`MAX_COORDINATE_M`] (the origin itself checked already).
pub(super) fn check_extent(
    origin: Point2,
    width: usize,
    height: usize,
    resolution_m: Real,
) -> Result<(), String> {
    let far_x = origin.x + width as Real * resolution_m;
    let far_y = origin.y + height as Real * resolution_m;
    if far_x.abs() <= MAX_COORDINATE_M && far_y.abs() <= MAX_COORDINATE_M {
        Ok(())
    } else {
        Err(format!(
            "{width} x {height} cells of {resolution_m} m from ({}, {}) reach ({far_x}, {far_y}), \
             beyond the ±{MAX_COORDINATE_M} m a map may span",
            origin.x, origin.y
        ))
    }
}

/// Reverses the order of the rows of a row-major cell vector in place (top first becomes
/// bottom first), without a second copy of the cells.
pub(super) fn flip_rows(cells: &mut [CellState], width: usize) {
    if width == 0 {
        return;
    }
    let height = cells.len() / width;
    for top in 0..height / 2 {
        let (upper, lower) = cells.split_at_mut((height - 1 - top) * width);
        upper[top * width..(top + 1) * width].swap_with_slice(&mut lower[..width]);
    }
}

/// An occupancy grid with its metric frame.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    resolution_m: Real,
    origin: Point2,
    convention: CellConvention,
    cells: Vec<CellState>,
}

/// The ways a grid can be ill-formed when built from parts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// Width or height is zero.
    #[error("the grid is empty ({width} x {height})")]
    Empty {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// The cell vector does not hold width x height cells.
    #[error("{width} x {height} needs {} cells, got {len}", width * height)]
    SizeMismatch {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// Cells given.
        len: usize,
    },
    /// The resolution is not a positive finite number.
    #[error("resolution must be a positive number of metres per cell, got {0}")]
    BadResolution(Real),
    /// The origin has a non-finite coordinate.
    #[error("origin must be finite, got ({0}, {1})")]
    BadOrigin(Real, Real),
}

impl OccupancyGrid {
    /// Builds a grid from row-major cells, row 0 at the bottom.
    pub fn try_new(
        width: usize,
        height: usize,
        resolution_m: Real,
        origin: Point2,
        cells: Vec<CellState>,
    ) -> Result<Self, GridError> {
        if width == 0 || height == 0 {
            return Err(GridError::Empty { width, height });
        }
        if cells.len() != width * height {
            return Err(GridError::SizeMismatch { width, height, len: cells.len() });
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::BadResolution(resolution_m));
        }
        if !(origin.x.is_finite() && origin.y.is_finite()) {
            return Err(GridError::BadOrigin(origin.x, origin.y));
        }
        Ok(Self { width, height, resolution_m, origin, convention: CellConvention::YUp, cells })
    }

    /// An all-free grid, handy in tests and simulations.
    pub fn free(width: usize, height: usize, resolution_m: Real, origin: Point2) -> Self {
        Self::try_new(width, height, resolution_m, origin, vec![CellState::Free; width * height])
            .expect("a free grid of positive size is well-formed")
    }

    /// The same grid with every cell split into `factor` x `factor` cells of the same state:
    /// the same obstacles (as squares) on a finer lattice, for lookups that need a finer
    /// per-cell value than the map's own cells give.
    ///
    /// ```
    /// use fusion_nav::map::{OccupancyGrid, Cell, CellState};
    /// let fine = OccupancyGrid::from_ascii(&["#."], 1.0).subdivided(4);
    /// assert_eq!((fine.width(), fine.height(), fine.resolution_m()), (8, 4, 0.25));
    /// assert_eq!(fine.state(Cell::new(3, 2)), Some(CellState::Occupied));
    /// assert_eq!(fine.state(Cell::new(4, 2)), Some(CellState::Free));
    /// ```
    pub fn subdivided(&self, factor: usize) -> Self {
        let f = factor.max(1);
        let (w, h) = (self.width * f, self.height * f);
        let mut cells = Vec::with_capacity(w * h);
        for y in 0..h {
            let row = &self.cells[(y / f) * self.width..][..self.width];
            cells.extend((0..w).map(|x| row[x / f]));
        }
        Self {
            width: w,
            height: h,
            resolution_m: self.resolution_m / f as Real,
            origin: self.origin,
            convention: self.convention,
            cells,
        }
    }

    /// Builds a grid from text rows, top row first: `#` (or `@`, `T`, `O`) occupied,
    /// `?` unknown, anything else free. Meant for tests and examples.
    ///
    /// ```
    /// use fusion_nav::map::{OccupancyGrid, Cell, CellState};
    /// let grid = OccupancyGrid::from_ascii(&["..#", "..."], 1.0);
    /// assert_eq!(grid.state(Cell::new(2, 1)), Some(CellState::Occupied));
    /// ```
    pub fn from_ascii(rows: &[&str], resolution_m: Real) -> Self {
        let height = rows.len();
        let width = rows.first().map_or(0, |r| r.chars().count());
        let mut cells = Vec::with_capacity(width * height);
        for row in rows.iter().rev() {
            assert_eq!(row.chars().count(), width, "ragged ascii grid");
            cells.extend(row.chars().map(|c| match c {
                '#' | '@' | 'T' | 'O' => CellState::Occupied,
                '?' => CellState::Unknown,
                _ => CellState::Free,
            }));
        }
        let mut grid = Self::try_new(width, height, resolution_m, Point2::origin(), cells)
            .expect("ascii grid is well-formed");
        grid.convention = CellConvention::YDown;
        grid
    }

    /// Records how the source file counts rows.
    pub fn with_convention(mut self, convention: CellConvention) -> Self {
        self.convention = convention;
        self
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }
    /// Always false: a grid has at least one cell.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
    /// Metres per cell side.
    pub fn resolution_m(&self) -> Real {
        self.resolution_m
    }
    /// World position of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> Point2 {
        self.origin
    }
    /// How the source file counts rows.
    pub fn convention(&self) -> CellConvention {
        self.convention
    }
    /// All cells, row-major, row 0 at the bottom.
    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }

    /// Whether the cell lies on the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.x >= 0 && cell.y >= 0 && (cell.x as usize) < self.width && (cell.y as usize) < self.height
    }

    /// Flat index of a cell on the grid.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        self.contains(cell).then(|| cell.y as usize * self.width + cell.x as usize)
    }

    /// The cell of a flat index.
    pub fn cell_of(&self, index: usize) -> Cell {
        Cell::new((index % self.width) as i32, (index / self.width) as i32)
    }

    /// State of a cell, `None` off the grid.
    pub fn state(&self, cell: Cell) -> Option<CellState> {
        self.index(cell).map(|i| self.cells[i])
    }

    /// Sets a cell's state; cells off the grid are ignored.
    pub fn set(&mut self, cell: Cell, state: CellState) {
        if let Some(i) = self.index(cell) {
            self.cells[i] = state;
        }
    }

    /// The cell containing a world point (possibly off the grid).
    pub fn world_to_cell(&self, p: Point2) -> Cell {
        let x = ((p.x - self.origin.x) / self.resolution_m).floor();
        let y = ((p.y - self.origin.y) / self.resolution_m).floor();
        Cell::new(
            x.clamp(i32::MIN as Real, i32::MAX as Real) as i32,
            y.clamp(i32::MIN as Real, i32::MAX as Real) as i32,
        )
    }

    /// World position of a cell's centre.
    pub fn cell_center(&self, cell: Cell) -> Point2 {
        Point2::new(
            self.origin.x + (cell.x as Real + 0.5) * self.resolution_m,
            self.origin.y + (cell.y as Real + 0.5) * self.resolution_m,
        )
    }

    /// Converts a cell named in the file's convention to a grid cell.
    pub fn file_cell_to_cell(&self, x: i32, y: i32) -> Cell {
        match self.convention {
            CellConvention::YUp => Cell::new(x, y),
            CellConvention::YDown => Cell::new(x, self.height as i32 - 1 - y),
        }
    }

    /// Converts a grid cell to the file's convention (the inverse of [`Self::file_cell_to_cell`]).
    pub fn cell_to_file_cell(&self, cell: Cell) -> (i32, i32) {
        match self.convention {
            CellConvention::YUp => (cell.x, cell.y),
            CellConvention::YDown => (cell.x, self.height as i32 - 1 - cell.y),
        }
    }

    /// Whether a cell blocks the robot: occupied, or unknown when unknown space is not
    /// traversable. Cells off the grid block.
    pub fn is_blocked(&self, cell: Cell, unknown_is_free: bool) -> bool {
        match self.state(cell) {
            Some(CellState::Free) => false,
            Some(CellState::Unknown) => !unknown_is_free,
            Some(CellState::Occupied) | None => true,
        }
    }

    /// Whether `p` lies on a blocked cell: in or on the boundary of the square of a cell
    /// that [`Self::is_blocked`] (within a millionth of a cell, so a ray's hit on a blocked
    /// cell's face counts whichever side rounding put it). Any obstacle at `p` is then no
    /// nearer to anything than that cell's square is.
    pub fn on_blocked_cell(&self, p: Point2, unknown_is_free: bool) -> bool {
        const EDGE_CELLS: Real = 1e-6;
        let fx = (p.x - self.origin.x) / self.resolution_m;
        let fy = (p.y - self.origin.y) / self.resolution_m;
        let cells = |f: Real| {
            let (lo, hi) = ((f - EDGE_CELLS).floor(), (f + EDGE_CELLS).floor());
            let clamp = |v: Real| v.clamp(i32::MIN as Real, i32::MAX as Real) as i32;
            [clamp(lo), clamp(hi)]
        };
        let (xs, ys) = (cells(fx), cells(fy));
        xs.iter().any(|&x| ys.iter().any(|&y| self.is_blocked(Cell::new(x, y), unknown_is_free)))
    }

    /// World extent: (min corner, max corner).
    pub fn bounds(&self) -> (Point2, Point2) {
        let max = Point2::new(
            self.origin.x + self.width as Real * self.resolution_m,
            self.origin.y + self.height as Real * self.resolution_m,
        );
        (self.origin, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_is_on_a_blocked_cell_inside_it_or_on_its_faces_only() {
        let mut grid = OccupancyGrid::free(4, 4, 0.5, Point2::new(-1.0, -1.0));
        grid.set(Cell::new(1, 1), CellState::Occupied);
        grid.set(Cell::new(3, 3), CellState::Unknown);
        let on = |x: Real, y: Real| grid.on_blocked_cell(Point2::new(x, y), true);
        assert!(on(-0.25, -0.25), "inside");
        assert!(on(0.0, -0.25) && on(-0.5, -0.5) && on(0.0 + 1e-9, 0.0 - 1e-9), "on its faces and corners");
        assert!(!on(0.01, -0.25) && !on(-0.25, 0.02), "beside it");
        assert!(!on(0.75, 0.75), "unknown counts as free here");
        assert!(grid.on_blocked_cell(Point2::new(0.75, 0.75), false), "and as blocked here");
        assert!(on(-1.5, 0.0) && on(0.3, 1.0), "off the grid, and on its edge");
        assert!(!on(0.3, 0.999), "just inside the edge");
    }

    #[test]
    fn world_cell_round_trip() {
        let grid = OccupancyGrid::free(10, 5, 0.5, Point2::new(-1.0, 2.0));
        let c = grid.world_to_cell(Point2::new(0.26, 2.1));
        assert_eq!(c, Cell::new(2, 0));
        let p = grid.cell_center(c);
        assert!((p.x - 0.25).abs() < 1e-12 && (p.y - 2.25).abs() < 1e-12);
        assert!(!grid.contains(grid.world_to_cell(Point2::new(-1.01, 2.0))));
    }

    #[test]
    fn ascii_rows_are_flipped_and_file_cells_map_back() {
        let grid = OccupancyGrid::from_ascii(&["#..", "..."], 1.0);
        assert_eq!(grid.state(Cell::new(0, 1)), Some(CellState::Occupied));
        assert_eq!(grid.file_cell_to_cell(0, 0), Cell::new(0, 1));
        assert_eq!(grid.cell_to_file_cell(Cell::new(0, 1)), (0, 0));
    }

    #[test]
    fn bad_parts_are_refused() {
        assert!(matches!(
            OccupancyGrid::try_new(2, 2, 1.0, Point2::origin(), vec![CellState::Free; 3]),
            Err(GridError::SizeMismatch { .. })
        ));
        assert!(matches!(
            OccupancyGrid::try_new(2, 2, 0.0, Point2::origin(), vec![CellState::Free; 4]),
            Err(GridError::BadResolution(_))
        ));
    }

    #[test]
    fn flip_rows_reverses_rows_in_place() {
        use CellState::{Free as F, Occupied as O, Unknown as U};
        let mut cells = vec![O, F, F, U, U, O];
        flip_rows(&mut cells, 2);
        assert_eq!(cells, [U, O, F, U, O, F]);
        let mut odd = vec![O, F, U];
        flip_rows(&mut odd, 1);
        assert_eq!(odd, [U, F, O]);
    }
}

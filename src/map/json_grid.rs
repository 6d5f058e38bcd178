//! The plain JSON grid format: a hand-editable map for tests, examples and the service
//! (the bundled Figure 7 style environments of the paper's Section 4 use it).
//!
//! ```json
//! {"resolution": 1.0, "origin": [0.0, 0.0], "rows": ["..#", ".?."]}
//! ```
//!
//! `rows[0]` is the TOP of the map (highest y); `#` is occupied, `.` free, `?` unknown,
//! and any other character is an error naming its row and column (both counted from 0,
//! row 0 at the top, which is the grid's [`CellConvention::YDown`] file convention).
//! `resolution` (metres per cell) defaults to 1.0 and `origin` (metres, the lower-left
//! corner of the bottom-left cell) to [0, 0] when absent; the resolution must lie in
//! [`RESOLUTION_RANGE_M`](super::RESOLUTION_RANGE_M) and the origin and the far corner
//! within [`MAX_COORDINATE_M`](super::MAX_COORDINATE_M). Rows are read straight into
//! cells ([`GridRows`]), about one byte per cell. Optional `start` and `goal`
//! (metres) name a suggested query; `name` and `description` are free text. Unknown
//! keys are rejected, so a misspelt `resolution` cannot silently fall back to 1.0.
//!
//! This file is the format's data and its conversion to a grid, through serde's traits
//! alone; reading and writing JSON text with serde_json is in [`text`], behind the
//! `json` feature, so the core builds without serde_json.

#[cfg(feature = "json")]
mod text;

use serde::de::{DeserializeSeed, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::geom::Point2;

use super::error::MapError;
use super::grid::{
    Cell, CellConvention, CellState, OccupancyGrid, check_extent, check_origin, check_resolution, flip_rows,
};

/// A JSON grid as written in a file or sent to the service.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Metres per cell side (default 1.0), within [`RESOLUTION_RANGE_M`](super::RESOLUTION_RANGE_M).
    #[serde(default = "default_resolution")]
    pub resolution: f64,
    /// World position in metres of the lower-left corner of the bottom-left cell (default
    /// [0, 0]), within [`MAX_COORDINATE_M`](super::MAX_COORDINATE_M), as is the far corner.
    #[serde(default)]
    pub origin: [f64; 2],
    /// The rows, top row first: `#` occupied, `.` free, `?` unknown.
    pub rows: GridRows,
    /// A suggested start, world metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<[f64; 2]>,
    /// A suggested goal, world metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<[f64; 2]>,
    /// A short name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Free text: what the map is and where it comes from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
}

fn default_resolution() -> f64 {
    1.0
}

/// The rows of a JSON grid, held as cells (one byte each) in file order, top row first.
///
/// It deserializes straight from the JSON list of strings, without a `String` per row, so
/// reading a grid costs about one byte per cell however short its rows are. The first
/// malformed row (a character other than `#`, `.`, `?`, an empty first row, or a row
/// whose length differs from the first) is remembered, its cells dropped, and reported by
/// [`GridSpec::to_grid`] as the field `rows[r]`; the rest of the JSON is still read, so a
/// syntax error anywhere is reported first.
///
/// ```
/// use fusion_nav::map::GridRows;
/// let rows = GridRows::from_strs(&["#.?", "..."]);
/// assert_eq!((rows.width(), rows.height()), (3, 2));
/// assert_eq!(rows.to_strings(), ["#.?", "..."]);
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GridRows {
    width: usize,
    height: usize,
    cells: Vec<CellState>,
    problem: Option<(usize, String)>,
}

impl GridRows {
    /// Rows from their text, top row first.
    pub fn from_strs<S: AsRef<str>>(rows: &[S]) -> Self {
        let mut out = Self::default();
        for row in rows {
            out.push(row.as_ref());
        }
        out
    }

    /// Appends one row below the others. After the first malformed row, later rows are
    /// only counted.
    pub fn push(&mut self, row: &str) {
        let r = self.height;
        self.height += 1;
        if self.problem.is_some() {
            return;
        }
        let before = self.cells.len();
        for (c, ch) in row.chars().enumerate() {
            let state = match ch {
                '#' => CellState::Occupied,
                '.' => CellState::Free,
                '?' => CellState::Unknown,
                other => {
                    return self.fail(
                        r,
                        format!("column {c}: unexpected character {other:?} (expected '#', '.' or '?')"),
                    );
                }
            };
            self.cells.push(state);
        }
        let len = self.cells.len() - before;
        if r == 0 && len == 0 {
            self.fail(r, "empty row: a grid needs at least one column".into());
        } else if r == 0 {
            self.width = len;
        } else if len != self.width {
            self.fail(r, format!("has {len} cells, rows[0] has {}", self.width));
        }
    }

    /// Remembers the first problem and frees the cells read so far.
    fn fail(&mut self, row: usize, message: String) {
        self.problem = Some((row, message));
        self.cells = Vec::new();
    }

    /// Cells per row (those of the first row).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The first malformed row and what is wrong with it, if any.
    pub fn problem(&self) -> Option<(usize, &str)> {
        self.problem.as_ref().map(|(row, message)| (*row, message.as_str()))
    }

    /// The text of row `r` (top first); empty past the rows kept.
    fn row_text(&self, r: usize) -> String {
        let start = (r * self.width).min(self.cells.len());
        let end = ((r + 1) * self.width).min(self.cells.len());
        self.cells[start..end].iter().map(|&state| state_char(state)).collect()
    }

    /// The rows as text, top first (rows after a malformed one are empty).
    pub fn to_strings(&self) -> Vec<String> {
        (0..self.height).map(|r| self.row_text(r)).collect()
    }
}

/// The character of a cell state in a JSON grid.
fn state_char(state: CellState) -> char {
    match state {
        CellState::Free => '.',
        CellState::Unknown => '?',
        CellState::Occupied => '#',
    }
}

impl Serialize for GridRows {
    /// A list of strings, one row at a time (no copy of the whole grid as text).
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(self.height))?;
        for r in 0..self.height {
            seq.serialize_element(&self.row_text(r))?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for GridRows {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_seq(RowsVisitor)
    }
}

/// Reads the list of rows.
struct RowsVisitor;

impl<'de> Visitor<'de> for RowsVisitor {
    type Value = GridRows;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a list of rows, each a string of '#', '.' and '?'")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<GridRows, A::Error> {
        let mut rows = GridRows::default();
        while seq.next_element_seed(RowSeed(&mut rows))?.is_some() {}
        Ok(rows)
    }
}

/// Reads one row straight into the cells: the string is borrowed (or in the parser's
/// scratch buffer when it has escapes), never copied into a `String`.
struct RowSeed<'a>(&'a mut GridRows);

impl<'de> DeserializeSeed<'de> for RowSeed<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_str(self)
    }
}

impl Visitor<'_> for RowSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a row: a string of '#', '.' and '?'")
    }

    fn visit_str<E: serde::de::Error>(self, row: &str) -> Result<(), E> {
        self.0.push(row);
        Ok(())
    }
}

impl GridSpec {
    /// Builds the grid (rows flipped so row 0 is the bottom, convention
    /// [`CellConvention::YDown`]). `file` names the source in errors.
    ///
    /// ```
    /// use fusion_nav::map::{GridRows, GridSpec, CellState};
    /// let spec = GridSpec { rows: GridRows::from_strs(&["#.", ".?"]), ..GridSpec::default() };
    /// let grid = spec.to_grid("example").unwrap();
    /// assert_eq!(grid.state(grid.file_cell_to_cell(0, 0)), Some(CellState::Occupied));
    /// assert_eq!(grid.state(grid.file_cell_to_cell(1, 1)), Some(CellState::Unknown));
    /// ```
    pub fn to_grid(&self, file: &str) -> Result<OccupancyGrid, MapError> {
        self.check(file)?;
        let mut cells = self.rows.cells.clone();
        flip_rows(&mut cells, self.rows.width);
        self.finish(cells, file)
    }

    /// [`Self::to_grid`] without a copy of the cells: they move into the grid.
    pub fn into_grid(mut self, file: &str) -> Result<OccupancyGrid, MapError> {
        self.check(file)?;
        let mut cells = std::mem::take(&mut self.rows.cells);
        flip_rows(&mut cells, self.rows.width);
        self.finish(cells, file)
    }

    /// Checks the frame and the rows before the grid is built.
    fn check(&self, file: &str) -> Result<(), MapError> {
        let field_err =
            |field: String, message: String| MapError::Field { file: file.to_string(), field, message };
        check_resolution(self.resolution).map_err(|m| field_err("resolution".into(), m))?;
        check_origin(self.origin[0], self.origin[1]).map_err(|m| field_err("origin".into(), m))?;
        if let Some((row, message)) = self.rows.problem() {
            return Err(field_err(format!("rows[{row}]"), message.to_string()));
        }
        if self.rows.height == 0 {
            return Err(field_err("rows".into(), "no rows: a grid needs at least one".into()));
        }
        let origin = Point2::new(self.origin[0], self.origin[1]);
        check_extent(origin, self.rows.width, self.rows.height, self.resolution)
            .map_err(|m| field_err("resolution".into(), m))
    }

    /// Builds the grid from bottom-first cells and checks the suggested start and goal.
    fn finish(&self, cells: Vec<CellState>, file: &str) -> Result<OccupancyGrid, MapError> {
        let grid = OccupancyGrid::try_new(
            self.rows.width,
            self.rows.height,
            self.resolution,
            Point2::new(self.origin[0], self.origin[1]),
            cells,
        )
        .map_err(|source| MapError::Grid { file: file.to_string(), source })?
        .with_convention(CellConvention::YDown);
        for (key, point) in [("start", self.start), ("goal", self.goal)] {
            let Some([x, y]) = point else { continue };
            if !(x.is_finite() && y.is_finite() && grid.contains(grid.world_to_cell(Point2::new(x, y)))) {
                return Err(MapError::Field {
                    file: file.to_string(),
                    field: key.into(),
                    message: format!("({x}, {y}) is not on the map"),
                });
            }
        }
        Ok(grid)
    }

    /// The spec of a grid (rows top first; start, goal, name and description empty).
    pub fn from_grid(grid: &OccupancyGrid) -> Self {
        let mut cells = Vec::with_capacity(grid.len());
        for y in (0..grid.height() as i32).rev() {
            cells.extend(
                (0..grid.width() as i32).map(|x| grid.state(Cell::new(x, y)).unwrap_or(CellState::Occupied)),
            );
        }
        let rows = GridRows { width: grid.width(), height: grid.height(), cells, problem: None };
        Self {
            resolution: grid.resolution_m(),
            origin: [grid.origin().x, grid.origin().y],
            rows,
            ..Self::default()
        }
    }

    /// The suggested start as a point, if any.
    pub fn start_point(&self) -> Option<Point2> {
        self.start.map(|[x, y]| Point2::new(x, y))
    }

    /// The suggested goal as a point, if any.
    pub fn goal_point(&self) -> Option<Point2> {
        self.goal.map(|[x, y]| Point2::new(x, y))
    }
}

impl Default for GridSpec {
    /// No rows, resolution 1 m, origin (0, 0).
    fn default() -> Self {
        Self {
            resolution: default_resolution(),
            origin: [0.0; 2],
            rows: GridRows::default(),
            start: None,
            goal: None,
            name: None,
            description: None,
        }
    }
}

#[cfg(feature = "json")]
pub use text::{parse_grid_spec, parse_json_grid, write_json_grid};

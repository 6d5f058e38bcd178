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
//! corner of the bottom-left cell) to [0, 0] when absent. Optional `start` and `goal`
//! (metres) name a suggested query; `name` and `description` are free text. Unknown
//! keys are rejected, so a misspelt `resolution` cannot silently fall back to 1.0.

use serde::{Deserialize, Serialize};

use crate::geom::Point2;

use super::error::MapError;
use super::grid::{Cell, CellConvention, CellState, OccupancyGrid};

/// A JSON grid as written in a file or sent to the service.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Metres per cell side (default 1.0).
    #[serde(default = "default_resolution")]
    pub resolution: f64,
    /// World position in metres of the lower-left corner of the bottom-left cell (default [0, 0]).
    #[serde(default)]
    pub origin: [f64; 2],
    /// The rows, top row first: `#` occupied, `.` free, `?` unknown.
    pub rows: Vec<String>,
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

impl GridSpec {
    /// Builds the grid (rows flipped so row 0 is the bottom, convention
    /// [`CellConvention::YDown`]). `file` names the source in errors.
    ///
    /// ```
    /// use fusion_nav::map::{GridSpec, CellState};
    /// let spec = GridSpec { rows: vec!["#.".into(), ".?".into()], ..GridSpec::default() };
    /// let grid = spec.to_grid("example").unwrap();
    /// assert_eq!(grid.state(grid.file_cell_to_cell(0, 0)), Some(CellState::Occupied));
    /// assert_eq!(grid.state(grid.file_cell_to_cell(1, 1)), Some(CellState::Unknown));
    /// ```
    pub fn to_grid(&self, file: &str) -> Result<OccupancyGrid, MapError> {
        let field_err =
            |field: String, message: String| MapError::Field { file: file.to_string(), field, message };
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(field_err(
                "resolution".into(),
                format!("must be a positive number of metres per cell, found {}", self.resolution),
            ));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(field_err("origin".into(), "must be two finite numbers".into()));
        }
        let Some(first) = self.rows.first() else {
            return Err(field_err("rows".into(), "no rows: a grid needs at least one".into()));
        };
        let width = first.chars().count();
        if width == 0 {
            return Err(field_err("rows[0]".into(), "empty row: a grid needs at least one column".into()));
        }
        let height = self.rows.len();
        let mut cells = Vec::with_capacity(width * height);
        for (r, row) in self.rows.iter().enumerate().rev() {
            let before = cells.len();
            for (c, ch) in row.chars().enumerate() {
                cells.push(match ch {
                    '#' => CellState::Occupied,
                    '.' => CellState::Free,
                    '?' => CellState::Unknown,
                    other => {
                        return Err(field_err(
                            format!("rows[{r}]"),
                            format!("column {c}: unexpected character {other:?} (expected '#', '.' or '?')"),
                        ));
                    }
                });
            }
            let len = cells.len() - before;
            if len != width {
                return Err(field_err(format!("rows[{r}]"), format!("has {len} cells, rows[0] has {width}")));
            }
        }
        let grid = OccupancyGrid::try_new(
            width,
            height,
            self.resolution,
            Point2::new(self.origin[0], self.origin[1]),
            cells,
        )
        .map_err(|source| MapError::Grid { file: file.to_string(), source })?
        .with_convention(CellConvention::YDown);
        for (key, point) in [("start", self.start), ("goal", self.goal)] {
            let Some([x, y]) = point else { continue };
            if !(x.is_finite() && y.is_finite() && grid.contains(grid.world_to_cell(Point2::new(x, y)))) {
                return Err(field_err(key.into(), format!("({x}, {y}) is not on the map")));
            }
        }
        Ok(grid)
    }

    /// The spec of a grid (rows top first; start, goal, name and description empty).
    pub fn from_grid(grid: &OccupancyGrid) -> Self {
        let rows = (0..grid.height() as i32)
            .rev()
            .map(|y| {
                (0..grid.width() as i32)
                    .map(|x| match grid.state(Cell::new(x, y)) {
                        Some(CellState::Free) => '.',
                        Some(CellState::Unknown) => '?',
                        _ => '#',
                    })
                    .collect()
            })
            .collect();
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
            rows: Vec::new(),
            start: None,
            goal: None,
            name: None,
            description: None,
        }
    }
}

/// Parses the JSON text of a grid file into its spec; syntax errors name the line.
pub fn parse_grid_spec(text: &str, file: &str) -> Result<GridSpec, MapError> {
    serde_json::from_str(text).map_err(|e| {
        let full = e.to_string();
        let position = format!(" at line {} column {}", e.line(), e.column());
        let reason = full.strip_suffix(&position).unwrap_or(&full);
        MapError::Line {
            file: file.to_string(),
            line: e.line().max(1),
            message: format!("bad JSON grid: {reason} (column {})", e.column()),
        }
    })
}

/// Parses the JSON text of a grid file into a grid. `file` names it in errors.
///
/// ```
/// use fusion_nav::map::{parse_json_grid, Cell, CellState};
/// let grid = parse_json_grid(r##"{"resolution": 0.5, "origin": [1, 2], "rows": ["#.", ".."]}"##, "g.json").unwrap();
/// assert_eq!(grid.state(Cell::new(0, 1)), Some(CellState::Occupied));
/// assert_eq!(grid.origin().x, 1.0);
/// ```
pub fn parse_json_grid(text: &str, file: &str) -> Result<OccupancyGrid, MapError> {
    parse_grid_spec(text, file)?.to_grid(file)
}

/// The JSON text of a spec, one row per line so the file stays readable and diffable.
pub fn write_json_grid(spec: &GridSpec) -> String {
    let mut out = String::from("{\n");
    if let Some(name) = &spec.name {
        out += &format!("  \"name\": {},\n", json(name));
    }
    if let Some(description) = &spec.description {
        out += &format!("  \"description\": {},\n", json(description));
    }
    out += &format!("  \"resolution\": {},\n", json(&spec.resolution));
    out += &format!("  \"origin\": {},\n", json(&spec.origin));
    if let Some(start) = &spec.start {
        out += &format!("  \"start\": {},\n", json(start));
    }
    if let Some(goal) = &spec.goal {
        out += &format!("  \"goal\": {},\n", json(goal));
    }
    out += "  \"rows\": [\n";
    let rows: Vec<String> = spec.rows.iter().map(|r| format!("    {}", json(r))).collect();
    out += &rows.join(",\n");
    out += "\n  ]\n}\n";
    out
}

/// One value as compact JSON (strings escaped, numbers in their shortest form).
fn json<T: Serialize + ?Sized>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_flip_and_defaults_apply() {
        let grid = parse_json_grid(r##"{"rows": ["#..", "..?"]}"##, "g").unwrap();
        assert_eq!(grid.state(Cell::new(0, 1)), Some(CellState::Occupied));
        assert_eq!(grid.state(Cell::new(2, 0)), Some(CellState::Unknown));
        assert!((grid.resolution_m() - 1.0).abs() < 1e-12);
        assert_eq!(grid.origin(), Point2::origin());
        assert_eq!(grid.convention(), CellConvention::YDown);
    }

    #[test]
    fn spec_round_trips_through_text_and_grid() {
        let spec = GridSpec {
            resolution: 0.25,
            origin: [-1.0, 2.5],
            rows: vec!["#.?".into(), "...".into()],
            start: Some([-0.9, 2.6]),
            goal: Some([-0.3, 2.9]),
            name: Some("t".into()),
            description: Some("a \"quoted\" note".into()),
        };
        let text = write_json_grid(&spec);
        assert_eq!(parse_grid_spec(&text, "t").unwrap(), spec);
        let grid = spec.to_grid("t").unwrap();
        assert_eq!(GridSpec::from_grid(&grid).rows, spec.rows);
    }

    #[test]
    fn errors_name_the_field_row_and_column() {
        for (text, want) in [
            (r##"{"rows": ["#..", ".."]}"##, "field `rows[1]`: has 2 cells"),
            (r##"{"rows": ["#..", ".x."]}"##, "field `rows[1]`: column 1"),
            (r##"{"rows": []}"##, "field `rows`"),
            (r##"{"rows": [""]}"##, "field `rows[0]`"),
            (r##"{"resolution": 0, "rows": ["."]}"##, "field `resolution`"),
            (r##"{"resolution": 1}"##, "missing field `rows`"),
            (r##"{"resoluton": 1, "rows": ["."]}"##, "unknown field `resoluton`"),
            ("{\n\"rows\": [\".\",\n]}", "line 3: bad JSON grid: trailing comma (column 1)"),
            (r##"{"rows": ["."], "start": [5, 0]}"##, "field `start`"),
        ] {
            let err = parse_json_grid(text, "g.json").unwrap_err().to_string();
            assert!(err.starts_with("g.json: ") && err.contains(want), "{err} should contain {want}");
        }
    }
}

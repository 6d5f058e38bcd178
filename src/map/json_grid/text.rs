//! JSON grid text: [`GridSpec`] parsed from and written as JSON with serde_json (the
//! `json` feature). Syntax errors name the line and column; the grid's own checks are
//! [`GridSpec::to_grid`]'s.

use serde::Serialize;

use super::GridSpec;
use crate::map::error::MapError;
use crate::map::grid::OccupancyGrid;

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
    let rows: Vec<String> = spec.rows.to_strings().iter().map(|r| format!("    {}", json(r))).collect();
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
    use crate::geom::Point2;
    use crate::map::GridRows;
    use crate::map::grid::{Cell, CellConvention, CellState};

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
            rows: GridRows::from_strs(&["#.?", "..."]),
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

    #[test]
    fn resolution_origin_and_far_corner_are_range_checked() {
        for (text, want) in [
            (
                r##"{"resolution": 1e308, "rows": ["."]}"##,
                "field `resolution`: must be between 0.0001 and 100",
            ),
            (
                r##"{"resolution": 1e-320, "rows": ["."]}"##,
                "field `resolution`: must be between 0.0001 and 100",
            ),
            (r##"{"origin": [1e308, -1e308], "rows": ["."]}"##, "field `origin`: must lie within ±1000000 m"),
            (
                r##"{"resolution": 100, "origin": [999950, 0], "rows": [".."]}"##,
                "field `resolution`: 2 x 1 cells",
            ),
        ] {
            let err = parse_json_grid(text, "g.json").unwrap_err().to_string();
            assert!(err.starts_with("g.json: ") && err.contains(want), "{err} should contain {want}");
        }
        assert!(
            parse_json_grid(r##"{"resolution": 100, "origin": [999800, -1e6], "rows": [".."]}"##, "g")
                .is_ok()
        );
    }

    #[test]
    fn rows_are_read_into_cells_and_the_first_bad_row_is_kept() {
        let spec = parse_grid_spec(r##"{"rows": ["#.", "\u003f.", "x", ".."]}"##, "g").unwrap();
        assert_eq!((spec.rows.width(), spec.rows.height()), (2, 4));
        assert_eq!(spec.rows.problem().map(|(row, _)| row), Some(2));
        let spec = parse_grid_spec(r##"{"rows": ["#.", "?."]}"##, "g").unwrap();
        assert_eq!(spec.rows.problem(), None);
        assert_eq!(spec.rows.to_strings(), ["#.", "?."]);
        assert_eq!(spec.clone().into_grid("g").unwrap(), spec.to_grid("g").unwrap());
        let err = parse_json_grid(r##"{"rows": [".", 5]}"##, "g.json").unwrap_err().to_string();
        assert!(err.contains("line 1: bad JSON grid: invalid type: integer `5`, expected a row"), "{err}");
    }
}

//! The MovingAI `.map` loader (Sturtevant 2012 grid benchmarks), used for the paper's
//! Section 4 style comparisons on public benchmark maps.
//!
//! Format: `type octile`, `height H`, `width W`, `map`, then H lines of W characters.
//! `.`, `G` and `S` are passable; every other character is blocked. The file's first map
//! line is the top row; the grid flips rows (row 0 at the bottom) and records
//! [`CellConvention::YDown`], so MovingAI cell (x, y) is `grid.file_cell_to_cell(x, y)`.
//! CRLF line endings and a missing final newline are accepted.

use crate::geom::{Point2, Real};

use super::error::MapError;
use super::grid::{CellConvention, CellState, OccupancyGrid, check_extent, check_resolution, flip_rows};

/// Parses the text of a MovingAI `.map` file into a grid of `resolution_m` metres per cell
/// with its origin at (0, 0). `file` names the source in error messages; a resolution
/// outside [`RESOLUTION_RANGE_M`](super::RESOLUTION_RANGE_M), or a map whose far corner
/// lies beyond [`MAX_COORDINATE_M`](super::MAX_COORDINATE_M), is an error naming the field
/// `resolution`.
///
/// ```
/// use fusion_nav::map::{parse_movingai, CellState};
/// let text = "type octile\nheight 2\nwidth 3\nmap\n..@\nT.G\n";
/// let grid = parse_movingai(text, "tiny.map", 1.0).unwrap();
/// assert_eq!((grid.width(), grid.height()), (3, 2));
/// // MovingAI (2, 0) is the top-right '@'.
/// assert_eq!(grid.state(grid.file_cell_to_cell(2, 0)), Some(CellState::Occupied));
/// assert_eq!(grid.state(grid.file_cell_to_cell(0, 1)), Some(CellState::Occupied));
/// ```
pub fn parse_movingai(text: &str, file: &str, resolution_m: Real) -> Result<OccupancyGrid, MapError> {
    let line_err = |line: usize, message: String| MapError::Line { file: file.to_string(), line, message };
    let resolution_err =
        |message: String| MapError::Field { file: file.to_string(), field: "resolution".into(), message };
    check_resolution(resolution_m).map_err(resolution_err)?;
    // `lines()` splits on '\n' and strips one trailing '\r'; a missing final newline is fine.
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)));
    let end_line = text.lines().count() + 1;

    let mut header = |key: &str| -> Result<(usize, String), MapError> {
        let Some((n, line)) = lines.next() else {
            return Err(line_err(end_line, format!("unexpected end of file: expected `{key}`")));
        };
        let mut words = line.split_whitespace();
        if words.next() != Some(key) {
            return Err(line_err(n, format!("expected `{key} ...`, found `{}`", truncate(line))));
        }
        let value: Vec<&str> = words.collect();
        Ok((n, value.join(" ")))
    };

    let (n, kind) = header("type")?;
    if kind != "octile" {
        return Err(line_err(n, format!("expected `type octile`, found type `{}`", truncate(&kind))));
    }
    let height = parse_dim(header("height")?, "height", file)?;
    let width = parse_dim(header("width")?, "width", file)?;
    let (n, rest) = header("map")?;
    if !rest.is_empty() {
        return Err(line_err(n, format!("expected `map`, found `map {}`", truncate(&rest))));
    }
    let map_start = n + 1;
    check_extent(Point2::origin(), width, height, resolution_m).map_err(resolution_err)?;

    // Rows are read top first into one flat vector, then flipped in place (bottom first).
    let mut cells: Vec<CellState> = Vec::with_capacity(width.saturating_mul(height).min(text.len()));
    let mut n_rows = 0;
    for (n, line) in lines.by_ref() {
        if n_rows == height {
            if line.trim().is_empty() {
                continue;
            }
            return Err(line_err(n, format!("more than the {height} map rows the header declares")));
        }
        let before = cells.len();
        cells.extend(line.chars().map(|c| match c {
            '.' | 'G' | 'S' => CellState::Free,
            _ => CellState::Occupied,
        }));
        let len = cells.len() - before;
        if len != width {
            return Err(line_err(n, format!("map row has {len} cells, the header declares width {width}")));
        }
        n_rows += 1;
    }
    if n_rows != height {
        return Err(line_err(
            map_start + n_rows,
            format!("file ends after {n_rows} map rows, the header declares height {height}"),
        ));
    }
    flip_rows(&mut cells, width);
    OccupancyGrid::try_new(width, height, resolution_m, Point2::origin(), cells)
        .map(|g| g.with_convention(CellConvention::YDown))
        .map_err(|source| MapError::Grid { file: file.to_string(), source })
}

fn parse_dim((line, value): (usize, String), key: &str, file: &str) -> Result<usize, MapError> {
    match value.parse::<usize>() {
        Ok(v) if v > 0 && v <= 1 << 15 => Ok(v),
        _ => Err(MapError::Line {
            file: file.to_string(),
            line,
            message: format!(
                "`{key}` must be a whole number between 1 and 32768, found `{}`",
                truncate(&value)
            ),
        }),
    }
}

/// Shortens text quoted in an error message.
pub(super) fn truncate(s: &str) -> String {
    const MAX: usize = 40;
    if s.chars().count() <= MAX {
        s.to_string()
    } else {
        format!("{}...", s.chars().take(MAX).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Cell;

    const TINY: &str = "type octile\nheight 2\nwidth 3\nmap\n..@\nT.G\n";

    #[test]
    fn rows_flip_and_file_cells_map_back() {
        let grid = parse_movingai(TINY, "t", 0.5).unwrap();
        assert_eq!(grid.state(Cell::new(2, 1)), Some(CellState::Occupied));
        assert_eq!(grid.state(Cell::new(0, 0)), Some(CellState::Occupied));
        assert_eq!(grid.state(Cell::new(2, 0)), Some(CellState::Free));
        assert_eq!(grid.convention(), CellConvention::YDown);
        assert_eq!(grid.cell_to_file_cell(Cell::new(0, 0)), (0, 1));
        assert!((grid.resolution_m() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn crlf_and_missing_final_newline_are_accepted() {
        let crlf = TINY.replace('\n', "\r\n");
        let a = parse_movingai(&crlf, "t", 1.0).unwrap();
        let b = parse_movingai(TINY.trim_end(), "t", 1.0).unwrap();
        assert_eq!(a, parse_movingai(TINY, "t", 1.0).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("type grid\nheight 2\nwidth 3\nmap\n...\n...\n", "line 1"),
            ("type octile\nwidth 3\nheight 2\nmap\n...\n...\n", "line 2"),
            ("type octile\nheight x\nwidth 3\nmap\n...\n...\n", "line 2"),
            ("type octile\nheight 2\nwidth 3\nmap\n...\n....\n", "line 6"),
            ("type octile\nheight 2\nwidth 3\nmap\n...\n", "line 6"),
            ("type octile\nheight 2\nwidth 3\nmap\n...\n...\n...\n", "line 7"),
            ("type octile\nheight 2\n", "end of file"),
        ];
        for (text, want) in cases {
            let err = parse_movingai(text, "bad.map", 1.0).unwrap_err().to_string();
            assert!(err.starts_with("bad.map: "), "{err}");
            assert!(err.contains(want), "{err} should contain {want}");
        }
    }

    #[test]
    fn resolution_is_range_checked() {
        for resolution in [1e308, 1e-320, 0.0, -1.0, f64::NAN] {
            let err = parse_movingai(TINY, "t.map", resolution).unwrap_err().to_string();
            assert!(err.starts_with("t.map: field `resolution`: must be between 0.0001 and 100"), "{err}");
        }
        let wide = format!("type octile\nheight 1\nwidth 20000\nmap\n{}\n", ".".repeat(20000));
        let err = parse_movingai(&wide, "w.map", 100.0).unwrap_err().to_string();
        assert!(err.contains("field `resolution`: 20000 x 1 cells of 100 m"), "{err}");
        assert!(parse_movingai(&wide, "w.map", 50.0).is_ok());
    }
}

//! MovingAI scenario files (`.scen`, "version 1"): the benchmark queries with their
//! optimal lengths (Sturtevant 2012), used to check that classic A* is optimal.
//!
//! Each line after the header holds 9 tab-separated fields: bucket, map, map width,
//! map height, start x, start y, goal x, goal y, optimal length. Coordinates count
//! rows from the map file's top line. CRLF line endings, blank lines and a missing
//! final newline are accepted.

use std::path::Path;

use super::MapError;

/// One benchmark query.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// floor(optimal / 4) in the grid sets; uneven in the MAPF files.
    pub bucket: u32,
    /// The map field as written (it may carry a folder: match by basename).
    pub map: String,
    /// Map columns.
    pub width: usize,
    /// Map rows.
    pub height: usize,
    /// Start (column, row from the top line).
    pub start: (i32, i32),
    /// Goal (column, row from the top line).
    pub goal: (i32, i32),
    /// Optimal length in cells (straight 1, diagonal sqrt(2), no corner cutting).
    pub optimal: f64,
    /// The optimal length exactly as printed.
    pub optimal_text: String,
}

impl Scenario {
    /// Decimals printed in the optimal length.
    pub fn optimal_decimals(&self) -> usize {
        self.optimal_text.split_once('.').map_or(0, |(_, frac)| frac.len())
    }

    /// How far a found length may be from `optimal`, in cells: one unit in the last
    /// printed digit (the files do not always round correctly) plus 1 % of that unit for
    /// floating-point noise, but at least 1e-9 of the length. The floor is needed by the
    /// files printed with 8 decimals (city and warehouse): their optima were computed
    /// with a sqrt(2) about 5.5e-10 too small, so they fall short of the exact
    /// a + b sqrt(2) by up to 7.4 units of the 8th decimal on long Berlin paths (measured
    /// over every query). Distinct path costs on these maps differ by far more than 1e-9
    /// of the length (the closest pairs differ by about 1e-4), so the check stays sharp.
    ///
    /// ```
    /// use fusion_nav::map::parse_scen;
    /// let s = &parse_scen("version 1\n0\tarena.map\t49\t49\t1\t3\t3\t1\t3.41421\n", "x.scen").unwrap()[0];
    /// assert!((s.tolerance() - 1.01e-5).abs() < 1e-12);
    /// ```
    pub fn tolerance(&self) -> f64 {
        (10f64.powi(-(self.optimal_decimals() as i32)) * 1.01).max(self.optimal * 1e-9)
    }

    /// The file name of the map field (the part after the last `/` or `\`).
    pub fn map_file_name(&self) -> &str {
        self.map.rsplit(['/', '\\']).next().unwrap_or(&self.map)
    }
}

/// Parses the text of a `.scen` file; `file` names it in errors (which give the line).
///
/// ```
/// use fusion_nav::map::parse_scen;
/// let text = "version 1\r\n0\tmaps/dao/arena.map\t49\t49\t1\t11\t1\t12\t1";
/// let scenarios = parse_scen(text, "arena.map.scen").unwrap();
/// assert_eq!(scenarios[0].map_file_name(), "arena.map");
/// assert_eq!(scenarios[0].goal, (1, 12));
/// ```
pub fn parse_scen(text: &str, file: &str) -> Result<Vec<Scenario>, MapError> {
    let err = |line: usize, message: String| MapError::Line { file: file.to_string(), line, message };
    let mut lines = text.split('\n').enumerate().map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)));
    match lines.next() {
        Some((_, header)) if header.split_whitespace().collect::<Vec<_>>() == ["version", "1"] => {}
        Some((n, header)) => {
            return Err(err(n, format!("expected the header `version 1`, found `{header}`")));
        }
        None => return Err(err(1, "empty file; expected the header `version 1`".into())),
    }
    let mut scenarios = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split('\t').map(str::trim).collect();
        if fields.len() != 9 {
            return Err(err(n, format!("expected 9 tab-separated fields, found {}", fields.len())));
        }
        fn num<T: std::str::FromStr>(s: &str, what: &str) -> Result<T, String> {
            s.parse().map_err(|_| format!("{what} `{s}` is not a valid number"))
        }
        let parsed = (|| -> Result<Scenario, String> {
            let optimal: f64 = num(fields[8], "optimal length")?;
            if !(optimal.is_finite() && optimal >= 0.0) {
                return Err(format!("optimal length `{}` must be finite and >= 0", fields[8]));
            }
            let scenario = Scenario {
                bucket: num(fields[0], "bucket")?,
                map: fields[1].to_string(),
                width: num(fields[2], "map width")?,
                height: num(fields[3], "map height")?,
                start: (num(fields[4], "start x")?, num(fields[5], "start y")?),
                goal: (num(fields[6], "goal x")?, num(fields[7], "goal y")?),
                optimal,
                optimal_text: fields[8].to_string(),
            };
            if scenario.map.is_empty() {
                return Err("empty map field".into());
            }
            for (what, (x, y)) in [("start", scenario.start), ("goal", scenario.goal)] {
                if x < 0 || y < 0 || x as usize >= scenario.width || y as usize >= scenario.height {
                    return Err(format!(
                        "{what} ({x}, {y}) lies outside the {} x {} map",
                        scenario.width, scenario.height
                    ));
                }
            }
            Ok(scenario)
        })();
        scenarios.push(parsed.map_err(|message| err(n, message))?);
    }
    Ok(scenarios)
}

/// Reads and parses a `.scen` file.
pub fn load_scen(path: &Path) -> Result<Vec<Scenario>, MapError> {
    let text = super::read_text(path)?;
    parse_scen(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lf_crlf_and_no_final_newline() {
        let text = "version 1\n0\tmaps/dao/arena.map\t49\t49\t1\t11\t1\t12\t1\n\
                    3\tBerlin_0_256.map\t256\t256\t10\t20\t30\t40\t12.24264069\r\n\
                    7\tx.map\t5\t6\t0\t0\t4\t5\t28";
        let s = parse_scen(text, "t.scen").unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!(s[1].map_file_name(), "Berlin_0_256.map");
        assert_eq!((s[1].width, s[1].height, s[1].start, s[1].goal), (256, 256, (10, 20), (30, 40)));
        assert_eq!(s[1].optimal_decimals(), 8);
        assert_eq!(s[2].optimal_decimals(), 0);
        assert!((s[2].tolerance() - 1.01).abs() < 1e-12);
        assert_eq!(s[2].bucket, 7);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("version 2\n", 1, "header"),
            ("", 1, "header"),
            ("version 1\n0\ta.map\t5\t5\t0\t0\t1\t1\n", 2, "9 tab-separated"),
            ("version 1\n\n0\ta.map\t5\t5\t0\t0\t1\t1\tx\n", 3, "optimal"),
            ("version 1\n0\ta.map\t5\t5\t0\t0\t5\t1\t4\n", 2, "outside"),
            ("version 1\n0\ta.map\t5\t5\t-1\t0\t1\t1\t4\n", 2, "outside"),
        ];
        for (text, line, needle) in cases {
            match parse_scen(text, "bad.scen") {
                Err(MapError::Line { file, line: l, message }) => {
                    assert_eq!((file.as_str(), l), ("bad.scen", line), "{text:?}");
                    assert!(message.contains(needle), "{message}");
                }
                other => panic!("{text:?}: expected a line error, got {other:?}"),
            }
        }
    }

    #[test]
    fn loads_every_benchmark_scenario_file() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/maps/benchmarks/movingai"));
        let mut total = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "scen") {
                let s = load_scen(&path).unwrap();
                assert!(!s.is_empty(), "{}", path.display());
                total += s.len();
            }
        }
        assert_eq!(total, 18_720);
    }
}

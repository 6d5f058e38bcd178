//! The YAML side of a ROS map: the shape check run before anything is loaded, and a
//! reader of the metadata's fields that names the field in every error.

use yaml_rust2::parser::{Event, Parser};
use yaml_rust2::scanner::{Marker, ScanError};
use yaml_rust2::{Yaml, YamlLoader};

use super::RosMapMode;
use crate::geom::Real;
use crate::map::error::MapError;
use crate::map::grid::{check_origin, check_resolution};

/// The largest map YAML text, bytes. map_server's files are a few hundred bytes.
pub const MAX_YAML_BYTES: usize = 64 << 10;

/// The deepest nesting of mappings and sequences a map YAML may have. A map_server file
/// nests two levels (the top mapping and the `origin` list).
pub const MAX_YAML_DEPTH: usize = 8;

/// Checks the shape of a map YAML before it is loaded: at most [`MAX_YAML_BYTES`], no
/// anchor (`&a`) or alias (`*a`), nesting at most [`MAX_YAML_DEPTH`] deep. It reads the
/// parser's events one by one (yaml-rust2's event parser keeps its state on the heap), so
/// its stack use does not depend on the input; syntax errors are reported as the loader
/// would. `file` names the text in errors.
///
/// ```
/// use fusion_nav::map::check_yaml_shape;
/// assert!(check_yaml_shape("resolution: 0.05\norigin: [0, 0, 0]\n", "m.yaml").is_ok());
/// let bomb = "a: &a [1, 1]\nb: &b [*a, *a]\n";
/// assert!(check_yaml_shape(bomb, "m.yaml").unwrap_err().to_string().contains("anchor"));
/// let deep = format!("deep:\n{}x", "- ".repeat(100));
/// assert!(check_yaml_shape(&deep, "m.yaml").unwrap_err().to_string().contains("deeper"));
/// ```
pub fn check_yaml_shape(yaml_text: &str, file: &str) -> Result<(), MapError> {
    let line_err = |mark: Marker, message: String| MapError::Line {
        file: file.to_string(),
        line: mark.line().max(1),
        message: format!("{message} (column {})", mark.col() + 1),
    };
    if yaml_text.len() > MAX_YAML_BYTES {
        return Err(MapError::Field {
            file: file.to_string(),
            field: "(document)".into(),
            message: format!(
                "the YAML text is {} bytes, more than the {MAX_YAML_BYTES} a map YAML may have",
                yaml_text.len()
            ),
        });
    }
    let mut parser = Parser::new_from_str(yaml_text);
    let mut depth = 0usize;
    loop {
        let (event, mark) = parser.next_token().map_err(|e| yaml_syntax_error(&e, file))?;
        let anchor = match event {
            Event::StreamEnd => return Ok(()),
            Event::Alias(_) => {
                return Err(line_err(mark, "aliases (`*name`) are not allowed in a map YAML".into()));
            }
            Event::SequenceStart(anchor, _) | Event::MappingStart(anchor, _) => {
                depth += 1;
                if depth > MAX_YAML_DEPTH {
                    return Err(line_err(
                        mark,
                        format!("lists and mappings nest deeper than the {MAX_YAML_DEPTH} levels allowed"),
                    ));
                }
                anchor
            }
            Event::SequenceEnd | Event::MappingEnd => {
                depth = depth.saturating_sub(1);
                0
            }
            Event::Scalar(_, _, anchor, _) => anchor,
            _ => 0,
        };
        // yaml-rust2 numbers anchors from 1; 0 means none.
        if anchor != 0 {
            return Err(line_err(mark, "anchors (`&name`) are not allowed in a map YAML".into()));
        }
    }
}

/// A YAML syntax error as a line error naming the file.
fn yaml_syntax_error(error: &ScanError, file: &str) -> MapError {
    MapError::Line {
        file: file.to_string(),
        line: error.marker().line().max(1),
        message: format!("bad YAML: {} (column {})", error.info(), error.marker().col() + 1),
    }
}

/// The top-level mapping of a map YAML, read field by field; every error names `file` and
/// the field.
pub(super) struct Fields<'a> {
    file: &'a str,
    doc: Yaml,
}

impl<'a> Fields<'a> {
    /// Checks the text's shape ([`check_yaml_shape`]) and loads its one mapping.
    pub(super) fn load(yaml_text: &str, file: &'a str) -> Result<Self, MapError> {
        check_yaml_shape(yaml_text, file)?;
        let mut docs = YamlLoader::load_from_str(yaml_text).map_err(|e| yaml_syntax_error(&e, file))?;
        let fields = Self { file, doc: Yaml::Null };
        match docs.first() {
            Some(Yaml::Hash(_)) => Ok(Self { doc: docs.swap_remove(0), ..fields }),
            Some(_) => Err(fields.err("(document)", "expected a mapping of keys to values".into())),
            None => Err(fields.err("(document)", "the YAML file is empty".into())),
        }
    }

    fn err(&self, field: &str, message: String) -> MapError {
        MapError::Field { file: self.file.to_string(), field: field.to_string(), message }
    }

    fn get(&self, key: &str) -> Option<&Yaml> {
        match &self.doc[key] {
            Yaml::BadValue => None,
            value => Some(value),
        }
    }

    fn require(&self, key: &str) -> Result<&Yaml, MapError> {
        self.get(key).ok_or_else(|| self.err(key, "missing".into()))
    }

    fn number(&self, key: &str, value: &Yaml) -> Result<Real, MapError> {
        match as_real(value) {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err(self.err(key, format!("expected a number, found {}", describe(value)))),
        }
    }

    /// `image`: a file name, or `None` when absent.
    pub(super) fn image(&self) -> Result<Option<String>, MapError> {
        match self.get("image") {
            None => Ok(None),
            Some(Yaml::String(s)) if !s.is_empty() => Ok(Some(s.clone())),
            Some(other) => Err(self.err("image", format!("expected a file name, found {}", describe(other)))),
        }
    }

    /// `resolution`, metres per pixel, range-checked.
    pub(super) fn resolution_m(&self) -> Result<Real, MapError> {
        let resolution_m = self.number("resolution", self.require("resolution")?)?;
        check_resolution(resolution_m).map_err(|m| self.err("resolution", m))?;
        Ok(resolution_m)
    }

    /// `origin`: `[x, y, yaw]`, the position range-checked.
    pub(super) fn origin(&self) -> Result<[Real; 3], MapError> {
        match self.require("origin")? {
            Yaml::Array(items) if items.len() == 3 => {
                let mut origin = [0.0; 3];
                for (i, item) in items.iter().enumerate() {
                    origin[i] = self.number(&format!("origin[{i}]"), item)?;
                }
                check_origin(origin[0], origin[1]).map_err(|m| self.err("origin", m))?;
                Ok(origin)
            }
            Yaml::Array(items) => {
                Err(self.err("origin", format!("expected [x, y, yaw], found {} elements", items.len())))
            }
            other => Err(self.err("origin", format!("expected [x, y, yaw], found {}", describe(other)))),
        }
    }

    /// `negate`: 0, 1, true or false.
    pub(super) fn negate(&self) -> Result<bool, MapError> {
        match self.require("negate")? {
            Yaml::Integer(i) => Ok(*i != 0),
            Yaml::Boolean(b) => Ok(*b),
            other => {
                Err(self.err("negate", format!("expected 0, 1, true or false, found {}", describe(other))))
            }
        }
    }

    /// `(occupied_thresh, free_thresh)`: each in [0, 1], free at most occupied.
    pub(super) fn thresholds(&self) -> Result<(Real, Real), MapError> {
        let occupied_thresh = self.number("occupied_thresh", self.require("occupied_thresh")?)?;
        let free_thresh = self.number("free_thresh", self.require("free_thresh")?)?;
        for (key, v) in [("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(self.err(key, format!("must lie in [0, 1], found {v}")));
            }
        }
        if free_thresh > occupied_thresh {
            return Err(self.err(
                "free_thresh",
                format!("must not exceed occupied_thresh ({free_thresh} > {occupied_thresh})"),
            ));
        }
        Ok((occupied_thresh, free_thresh))
    }

    /// `mode`: trinary (the default when absent), scale or raw.
    pub(super) fn mode(&self) -> Result<RosMapMode, MapError> {
        let expected = "expected trinary, scale or raw, found";
        match self.get("mode") {
            None => Ok(RosMapMode::Trinary),
            Some(Yaml::String(s)) => match s.as_str() {
                "trinary" => Ok(RosMapMode::Trinary),
                "scale" => Ok(RosMapMode::Scale),
                "raw" => Ok(RosMapMode::Raw),
                other => Err(self.err("mode", format!("{expected} `{other}`"))),
            },
            Some(other) => Err(self.err("mode", format!("{expected} {}", describe(other)))),
        }
    }
}

fn as_real(value: &Yaml) -> Option<Real> {
    match value {
        Yaml::Real(_) => value.as_f64(),
        Yaml::Integer(i) => Some(*i as Real),
        _ => None,
    }
}

fn describe(value: &Yaml) -> String {
    match value {
        Yaml::Real(s) => format!("`{s}`"),
        Yaml::Integer(i) => format!("`{i}`"),
        Yaml::String(s) => format!("the string `{}`", crate::map::movingai::truncate(s)),
        Yaml::Boolean(b) => format!("`{b}`"),
        Yaml::Array(_) => "a list".into(),
        Yaml::Hash(_) => "a mapping".into(),
        Yaml::Alias(_) => "an alias".into(),
        Yaml::Null => "null".into(),
        Yaml::BadValue => "nothing".into(),
    }
}

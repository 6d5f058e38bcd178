//! The ROS map_server loader: a YAML metadata file plus a PGM or PNG image, thresholded
//! exactly as `nav2_map_server`'s `map_io.cpp` does (the environment format of the
//! paper's Section 4 experiments when run on ROS maps).
//!
//! For each pixel, map_server averages the colour channels (R, G, B; a gray image has
//! R = G = B) into a shade in [0, 1]; in trinary mode an alpha channel is averaged in too.
//! The occupancy is `p = 1 - shade` (`(255 - v) / 255` for 8-bit gray), or `p = shade`
//! with `negate`. Then:
//! - trinary: occupied if `p > occupied_thresh`, free if `p < free_thresh`, else unknown;
//! - scale: unknown if the pixel is not fully opaque, else as trinary, except that values
//!   in between become 1..99;
//! - raw: the value `round(shade * 255)` (negate ignored), 0..=100 kept, anything else unknown.
//!
//! The grid holds only free / occupied / unknown, so the ROS value is read as Nav2's
//! static costmap layer does with its defaults (`trinary_costmap: true`,
//! `lethal_cost_threshold: 100`): -1 unknown, 100 occupied, 0..=99 free.
//!
//! The image's top row is the map's highest y. `origin` is `[x, y, yaw]`; a non-zero yaw
//! is accepted and ignored (the grid stays axis-aligned), as Nav2's costmap does.
//! `negate`, `occupied_thresh` and `free_thresh` are required, as map_server requires
//! them; `mode` defaults to trinary. `resolution` must lie in
//! [`RESOLUTION_RANGE_M`](super::RESOLUTION_RANGE_M), and the origin and the map's far
//! corner within [`MAX_COORDINATE_M`](super::MAX_COORDINATE_M).
//!
//! Before anything is built from the YAML, its events are checked by [`check_yaml_shape`]:
//! at most [`MAX_YAML_BYTES`] of text, no anchors or aliases (an alias bomb expands a few
//! hundred bytes into gigabytes) and no nesting deeper than [`MAX_YAML_DEPTH`] (yaml-rust2's
//! loader and the `Drop` of its `Yaml` tree recurse once per level, so 6000 nested block
//! sequences overflow the stack). A map_server file needs none of these.

use std::path::{Path, PathBuf};

use yaml_rust2::parser::{Event, Parser};
use yaml_rust2::scanner::{Marker, ScanError};
use yaml_rust2::{Yaml, YamlLoader};

use crate::geom::{Point2, Real};

use super::error::MapError;
use super::grid::{CellConvention, CellState, OccupancyGrid, check_extent, check_origin, check_resolution};
use super::image::{RasterImage, decode_image};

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

/// How map_server turns pixel shades into occupancy values (the YAML's `mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RosMapMode {
    /// Occupied, free or unknown by the two thresholds (the default).
    #[default]
    Trinary,
    /// Like trinary, but values between the thresholds scale to 1..99 and
    /// non-opaque pixels are unknown.
    Scale,
    /// The pixel value itself is the occupancy value (0..=100, else unknown).
    Raw,
}

/// The metadata of a ROS map YAML file.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMapMeta {
    /// The `image` field as written (relative paths are relative to the YAML's folder);
    /// `None` when absent.
    pub image: Option<String>,
    /// Metres per pixel.
    pub resolution_m: Real,
    /// `[x_m, y_m, yaw_rad]` of the lower-left pixel; the yaw is ignored by the grid.
    pub origin: [Real; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy above which a pixel is occupied, in [0, 1].
    pub occupied_thresh: Real,
    /// Occupancy below which a pixel is free, in [0, 1].
    pub free_thresh: Real,
    /// Thresholding mode.
    pub mode: RosMapMode,
}

impl Default for RosMapMeta {
    /// ROS 1 map_saver's values: 0.05 m/pixel, origin 0, thresholds 0.65 / 0.196, trinary.
    /// (Nav2's saver writes free_thresh 0.25, which reads its own unknown level 205,
    /// p = 0.196, back as free; 0.196 keeps 205 unknown.)
    fn default() -> Self {
        Self {
            image: None,
            resolution_m: 0.05,
            origin: [0.0; 3],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: RosMapMode::Trinary,
        }
    }
}

impl RosMapMeta {
    /// Parses the YAML text of a map, after [`check_yaml_shape`]. `file` names it in errors.
    pub fn parse(yaml_text: &str, file: &str) -> Result<Self, MapError> {
        let field_err = |field: &str, message: String| MapError::Field {
            file: file.to_string(),
            field: field.to_string(),
            message,
        };
        check_yaml_shape(yaml_text, file)?;
        let docs = YamlLoader::load_from_str(yaml_text).map_err(|e| yaml_syntax_error(&e, file))?;
        let doc = match docs.first() {
            Some(doc @ Yaml::Hash(_)) => doc,
            Some(_) => return Err(field_err("(document)", "expected a mapping of keys to values".into())),
            None => return Err(field_err("(document)", "the YAML file is empty".into())),
        };
        let get = |key: &str| -> Option<&Yaml> {
            match &doc[key] {
                Yaml::BadValue => None,
                value => Some(value),
            }
        };
        let require = |key: &str| get(key).ok_or_else(|| field_err(key, "missing".into()));
        let number = |key: &str, value: &Yaml| -> Result<Real, MapError> {
            match as_real(value) {
                Some(v) if v.is_finite() => Ok(v),
                _ => Err(field_err(key, format!("expected a number, found {}", describe(value)))),
            }
        };

        let image = match get("image") {
            None => None,
            Some(Yaml::String(s)) if !s.is_empty() => Some(s.clone()),
            Some(other) => {
                return Err(field_err("image", format!("expected a file name, found {}", describe(other))));
            }
        };
        let resolution_m = number("resolution", require("resolution")?)?;
        check_resolution(resolution_m).map_err(|m| field_err("resolution", m))?;
        let origin = match require("origin")? {
            Yaml::Array(items) if items.len() == 3 => {
                let mut origin = [0.0; 3];
                for (i, item) in items.iter().enumerate() {
                    origin[i] = number(&format!("origin[{i}]"), item)?;
                }
                check_origin(origin[0], origin[1]).map_err(|m| field_err("origin", m))?;
                origin
            }
            Yaml::Array(items) => {
                return Err(field_err(
                    "origin",
                    format!("expected [x, y, yaw], found {} elements", items.len()),
                ));
            }
            other => {
                return Err(field_err("origin", format!("expected [x, y, yaw], found {}", describe(other))));
            }
        };
        let negate = match require("negate")? {
            Yaml::Integer(i) => *i != 0,
            Yaml::Boolean(b) => *b,
            other => {
                return Err(field_err(
                    "negate",
                    format!("expected 0, 1, true or false, found {}", describe(other)),
                ));
            }
        };
        let occupied_thresh = number("occupied_thresh", require("occupied_thresh")?)?;
        let free_thresh = number("free_thresh", require("free_thresh")?)?;
        for (key, v) in [("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(field_err(key, format!("must lie in [0, 1], found {v}")));
            }
        }
        if free_thresh > occupied_thresh {
            return Err(field_err(
                "free_thresh",
                format!("must not exceed occupied_thresh ({free_thresh} > {occupied_thresh})"),
            ));
        }
        let mode = match get("mode") {
            None => RosMapMode::Trinary,
            Some(Yaml::String(s)) => match s.as_str() {
                "trinary" => RosMapMode::Trinary,
                "scale" => RosMapMode::Scale,
                "raw" => RosMapMode::Raw,
                other => {
                    return Err(field_err(
                        "mode",
                        format!("expected trinary, scale or raw, found `{other}`"),
                    ));
                }
            },
            Some(other) => {
                return Err(field_err(
                    "mode",
                    format!("expected trinary, scale or raw, found {}", describe(other)),
                ));
            }
        };
        Ok(Self { image, resolution_m, origin, negate, occupied_thresh, free_thresh, mode })
    }

    /// The metadata map_saver would write for `grid` saved as `image` (a file name next
    /// to the YAML): its resolution and origin (yaw 0), the default thresholds, trinary.
    ///
    /// ```
    /// use fusion_nav::map::{encode_pgm, parse_ros, OccupancyGrid, RosMapMeta};
    /// let grid = OccupancyGrid::from_ascii(&["#.?", "..."], 0.1);
    /// let yaml = RosMapMeta::for_grid(&grid, "g.pgm").to_yaml();
    /// let back = parse_ros(&yaml, &encode_pgm(&grid), "g.yaml").unwrap();
    /// assert_eq!(back.cells(), grid.cells());
    /// ```
    pub fn for_grid(grid: &OccupancyGrid, image: &str) -> Self {
        Self {
            image: Some(image.to_string()),
            resolution_m: grid.resolution_m(),
            origin: [grid.origin().x, grid.origin().y, 0.0],
            ..Self::default()
        }
    }

    /// The YAML text of this metadata, as map_saver writes it.
    pub fn to_yaml(&self) -> String {
        let mode = match self.mode {
            RosMapMode::Trinary => "trinary",
            RosMapMode::Scale => "scale",
            RosMapMode::Raw => "raw",
        };
        format!(
            "image: {}\nmode: {mode}\nresolution: {}\norigin: [{}, {}, {}]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\n",
            self.image.as_deref().unwrap_or("map.pgm"),
            yaml_real(self.resolution_m),
            yaml_real(self.origin[0]),
            yaml_real(self.origin[1]),
            yaml_real(self.origin[2]),
            u8::from(self.negate),
            yaml_real(self.occupied_thresh),
            yaml_real(self.free_thresh),
        )
    }

    /// The ROS occupancy value (-1 unknown, 0..=100) of one pixel's samples, exactly as
    /// map_server computes it. `maxval` is the image's largest sample value.
    pub fn occupancy_value(&self, samples: &[u16], has_alpha: bool, maxval: u16) -> i8 {
        let max = Real::from(maxval);
        let (color, alpha) = match (samples.len(), has_alpha) {
            (1, _) | (2, true) => (&samples[..1], samples.get(1).copied()),
            (_, true) => (&samples[..3], samples.get(3).copied()),
            _ => (&samples[..3.min(samples.len())], None),
        };
        // A gray sample stands for R = G = B, so averaging it alone is the same mean.
        let mut sum: Real = if color.len() == 1 {
            3.0 * Real::from(color[0])
        } else {
            color.iter().map(|&c| Real::from(c)).sum()
        };
        let mut count = 3.0;
        if let (RosMapMode::Trinary, Some(a)) = (self.mode, alpha) {
            sum += Real::from(a);
            count += 1.0;
        }
        let shade = sum / count / max;
        let occ = if self.negate { shade } else { 1.0 - shade };
        match self.mode {
            RosMapMode::Trinary => self.threshold(occ).unwrap_or(-1),
            RosMapMode::Scale => {
                if alpha.is_some_and(|a| a != maxval) {
                    -1
                } else {
                    self.threshold(occ).unwrap_or_else(|| {
                        ((occ - self.free_thresh) / (self.occupied_thresh - self.free_thresh) * 100.0)
                            .round_ties_even() as i8
                    })
                }
            }
            RosMapMode::Raw => {
                let value = (shade * 255.0).round();
                if (0.0..=100.0).contains(&value) { value as i8 } else { -1 }
            }
        }
    }

    /// 100 above the occupied threshold, 0 below the free one, `None` in between.
    fn threshold(&self, occ: Real) -> Option<i8> {
        if self.occupied_thresh < occ {
            Some(100)
        } else if occ < self.free_thresh {
            Some(0)
        } else {
            None
        }
    }
}

/// Reads a ROS occupancy value as a cell state, as Nav2's static layer does by default:
/// -1 unknown, 100 (or more) occupied, anything else free.
pub fn ros_value_to_state(value: i8) -> CellState {
    match value {
        v if v < 0 => CellState::Unknown,
        v if v >= 100 => CellState::Occupied,
        _ => CellState::Free,
    }
}

/// Builds the grid from the YAML's metadata and a decoded image.
fn grid_from_image(meta: &RosMapMeta, image: &RasterImage, file: &str) -> Result<OccupancyGrid, MapError> {
    let (width, height) = (image.width, image.height);
    let origin = Point2::new(meta.origin[0], meta.origin[1]);
    check_extent(origin, width, height, meta.resolution_m).map_err(|message| MapError::Field {
        file: file.to_string(),
        field: "resolution".into(),
        message,
    })?;
    let mut cells = vec![CellState::Unknown; width * height];
    let has_alpha = image.has_alpha();
    for y in 0..height {
        // Image row y (from the top) is grid row height - 1 - y (from the bottom).
        let row = (height - 1 - y) * width;
        for x in 0..width {
            cells[row + x] =
                ros_value_to_state(meta.occupancy_value(image.pixel(x, y), has_alpha, image.maxval));
        }
    }
    OccupancyGrid::try_new(width, height, meta.resolution_m, origin, cells)
        .map(|grid| grid.with_convention(CellConvention::YUp))
        .map_err(|source| MapError::Grid { file: file.to_string(), source })
}

/// Parses a ROS map from its YAML text and image bytes (PGM or PNG, told apart by magic
/// bytes). The YAML's `image` path is ignored. `file` names the map in errors; image
/// errors name it as `"<file> (image)"`.
///
/// ```
/// use fusion_nav::map::{parse_ros, Cell, CellState};
/// let yaml = "image: x.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\n\
///             occupied_thresh: 0.65\nfree_thresh: 0.196\n";
/// let pgm = b"P2 2 2 255\n0 254\n205 254\n";
/// let grid = parse_ros(yaml, pgm, "upload").unwrap();
/// // The image's top-left pixel (0, black) is the highest row.
/// assert_eq!(grid.state(Cell::new(0, 1)), Some(CellState::Occupied));
/// assert_eq!(grid.state(Cell::new(0, 0)), Some(CellState::Unknown));
/// assert_eq!(grid.state(Cell::new(1, 0)), Some(CellState::Free));
/// ```
pub fn parse_ros(yaml_text: &str, image_bytes: &[u8], file: &str) -> Result<OccupancyGrid, MapError> {
    let meta = RosMapMeta::parse(yaml_text, file)?;
    let image = decode_image(image_bytes, &format!("{file} (image)"))?;
    grid_from_image(&meta, &image, file)
}

/// Loads a ROS map from its YAML file; the image path is relative to the YAML's folder
/// unless absolute.
pub fn load_ros(yaml_path: &Path) -> Result<OccupancyGrid, MapError> {
    let file = yaml_path.display().to_string();
    let text = super::read_text(yaml_path)?;
    let meta = RosMapMeta::parse(&text, &file)?;
    let Some(image) = meta.image.as_deref() else {
        return Err(MapError::Field { file, field: "image".into(), message: "missing".into() });
    };
    let image_path = resolve_image(yaml_path, image);
    let bytes =
        std::fs::read(&image_path).map_err(|source| MapError::Io { path: image_path.clone(), source })?;
    let raster = decode_image(&bytes, &image_path.display().to_string())?;
    grid_from_image(&meta, &raster, &file)
}

/// The image path named by a YAML file: absolute as given, else relative to its folder.
fn resolve_image(yaml_path: &Path, image: &str) -> PathBuf {
    let image = Path::new(image);
    if image.is_absolute() {
        image.to_path_buf()
    } else {
        yaml_path.parent().map_or_else(|| image.to_path_buf(), |dir| dir.join(image))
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
        Yaml::String(s) => format!("the string `{}`", super::movingai::truncate(s)),
        Yaml::Boolean(b) => format!("`{b}`"),
        Yaml::Array(_) => "a list".into(),
        Yaml::Hash(_) => "a mapping".into(),
        Yaml::Alias(_) => "an alias".into(),
        Yaml::Null => "null".into(),
        Yaml::BadValue => "nothing".into(),
    }
}

/// A number for YAML output that always reads back as a real (`1` becomes `1.0`).
fn yaml_real(v: Real) -> String {
    let s = format!("{v}");
    if s.contains(['.', 'e', 'E', 'i', 'N']) { s } else { format!("{s}.0") }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(mode: RosMapMode, negate: bool) -> RosMapMeta {
        RosMapMeta { mode, negate, free_thresh: 0.196, occupied_thresh: 0.65, ..RosMapMeta::default() }
    }

    #[test]
    fn trinary_thresholds_follow_map_server() {
        let m = meta(RosMapMode::Trinary, false);
        // p = (255 - v) / 255: 0 -> 1.0 occupied, 254 -> 0.004 free, 205 -> 0.196 unknown.
        assert_eq!(m.occupancy_value(&[0], false, 255), 100);
        assert_eq!(m.occupancy_value(&[254], false, 255), 0);
        assert_eq!(m.occupancy_value(&[205], false, 255), -1);
        // 89 -> p = 0.651 > 0.65 occupied; 90 -> p = 0.647 unknown.
        assert_eq!(m.occupancy_value(&[89], false, 255), 100);
        assert_eq!(m.occupancy_value(&[90], false, 255), -1);
        // 206 -> p = 0.192 < 0.196 free.
        assert_eq!(m.occupancy_value(&[206], false, 255), 0);
        let n = meta(RosMapMode::Trinary, true);
        assert_eq!(n.occupancy_value(&[0], false, 255), 0);
        assert_eq!(n.occupancy_value(&[255], false, 255), 100);
    }

    #[test]
    fn colour_is_averaged_and_alpha_joins_in_trinary() {
        let m = meta(RosMapMode::Trinary, false);
        // (255 + 0 + 0) / 3 = 85 -> p = 0.667 occupied.
        assert_eq!(m.occupancy_value(&[255, 0, 0], false, 255), 100);
        // Gray 254 with alpha 0 averages to (3 * 254 + 0) / 4 = 190.5 -> p = 0.253: unknown.
        assert_eq!(m.occupancy_value(&[254, 0], true, 255), -1);
        assert_eq!(m.occupancy_value(&[254, 254, 254, 255], true, 255), 0);
    }

    #[test]
    fn scale_mode_maps_between_thresholds_and_transparent_is_unknown() {
        let m = RosMapMeta {
            mode: RosMapMode::Scale,
            free_thresh: 0.25,
            occupied_thresh: 0.65,
            ..Default::default()
        };
        // v = 153: p = 0.4 -> (0.4 - 0.25) / 0.4 * 100 = 37.5 -> 38.
        assert_eq!(m.occupancy_value(&[153], false, 255), 38);
        assert_eq!(m.occupancy_value(&[153, 255], true, 255), 38);
        assert_eq!(m.occupancy_value(&[0, 254], true, 255), -1);
        assert_eq!(m.occupancy_value(&[0], false, 255), 100);
    }

    #[test]
    fn raw_mode_keeps_values_up_to_100() {
        let m = meta(RosMapMode::Raw, true);
        assert_eq!(m.occupancy_value(&[0], false, 255), 0);
        assert_eq!(m.occupancy_value(&[100], false, 255), 100);
        assert_eq!(m.occupancy_value(&[101], false, 255), -1);
        assert_eq!(m.occupancy_value(&[40, 50, 60], false, 255), 50);
    }

    #[test]
    fn saver_levels_read_back_with_the_default_thresholds() {
        let m = RosMapMeta::default();
        assert_eq!(m.occupancy_value(&[254], false, 255), 0);
        assert_eq!(m.occupancy_value(&[205], false, 255), -1);
        assert_eq!(m.occupancy_value(&[0], false, 255), 100);
    }

    #[test]
    fn yaml_fields_are_checked_by_name() {
        let good = "image: m.pgm\nresolution: 0.05\norigin: [-10.0, -10, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        let m = RosMapMeta::parse(good, "m.yaml").unwrap();
        assert_eq!(m.origin, [-10.0, -10.0, 0.0]);
        assert_eq!(m.mode, RosMapMode::Trinary);
        assert_eq!(RosMapMeta::parse(&m.to_yaml(), "again").unwrap(), m);
        for (text, want) in [
            (good.replace("resolution: 0.05\n", ""), "field `resolution`: missing"),
            (good.replace("0.05", "fast"), "field `resolution`: expected a number"),
            (good.replace("[-10.0, -10, 0.0]", "[1, 2]"), "field `origin`"),
            (good.replace("negate: 0", "negate: maybe"), "field `negate`"),
            (good.replace("0.196", "0.9"), "field `free_thresh`"),
            (format!("{good}mode: fuzzy\n"), "field `mode`"),
            (good.replace("origin: [", "origin: [[").to_string(), "line"),
            ("- 1\n- 2\n".to_string(), "field `(document)`"),
        ] {
            let err = RosMapMeta::parse(&text, "m.yaml").unwrap_err().to_string();
            assert!(err.starts_with("m.yaml: ") && err.contains(want), "{err} should contain {want}");
        }
    }

    /// The alias bomb of issue 15: each anchor a list of ten aliases of the one before.
    fn alias_bomb(levels: usize) -> String {
        let mut text = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n".to_string();
        for i in 1..=levels {
            let aliases = vec![format!("*a{}", i - 1); 10].join(", ");
            text += &format!("a{i}: &a{i} [{aliases}]\n");
        }
        text
    }

    /// Runs `check` on a thread with a 128 KiB stack, so a check whose stack grows with
    /// the input overflows here instead of passing.
    fn on_small_stack(text: String) -> Result<(), String> {
        std::thread::Builder::new()
            .stack_size(128 << 10)
            .spawn(move || check_yaml_shape(&text, "m.yaml").map_err(|e| e.to_string()))
            .expect("thread starts")
            .join()
            .expect("the shape check does not panic")
    }

    #[test]
    fn deep_block_sequences_are_refused_on_a_small_stack() {
        // 6000 nested block sequences (12 KB) overflow yaml-rust2's recursive loader.
        let deep = format!("deep:\n{}x\n", "- ".repeat(6000));
        let err = on_small_stack(deep).unwrap_err();
        assert!(err.starts_with("m.yaml: line 2: ") && err.contains("deeper than the 8 levels"), "{err}");
        // Flow style is refused too (the scanner's own limit of 255 flow levels may
        // answer before the depth check does).
        let flow = format!("deep: {}x{}\n", "[".repeat(6000), "]".repeat(6000));
        assert!(on_small_stack(flow).unwrap_err().starts_with("m.yaml: line 1: "));
        let mappings: String = (0..300).map(|i| format!("{}k:\n", " ".repeat(i))).collect();
        assert!(on_small_stack(mappings).unwrap_err().contains("deeper than the 8 levels"));
    }

    #[test]
    fn nesting_up_to_the_bound_is_accepted() {
        // The top mapping is level 1, so seven lists inside it make eight.
        let ok = format!("k: {}x{}\n", "[".repeat(7), "]".repeat(7));
        assert_eq!(on_small_stack(ok), Ok(()));
        let over = format!("k: {}x{}\n", "[".repeat(8), "]".repeat(8));
        assert!(on_small_stack(over).is_err());
    }

    #[test]
    fn anchors_and_aliases_are_refused_before_expansion() {
        let bomb = alias_bomb(7);
        assert!(bomb.len() < 600, "{} bytes", bomb.len());
        let err = RosMapMeta::parse(&bomb, "m.yaml").unwrap_err().to_string();
        assert!(err.starts_with("m.yaml: line 1: ") && err.contains("anchors (`&name`)"), "{err}");
        // An alias needs an anchor before it (else the parser refuses it), so the anchor
        // is what is refused.
        let err = check_yaml_shape("r: &r 0.05\nresolution: *r\n", "m.yaml").unwrap_err().to_string();
        assert!(err.starts_with("m.yaml: line 1: ") && err.contains("anchors"), "{err}");
        let err = check_yaml_shape("resolution: *r\n", "m.yaml").unwrap_err().to_string();
        assert!(err.starts_with("m.yaml: line 1: ") && err.contains("unknown anchor"), "{err}");
        let anchored_scalar = "resolution: &r 0.05\n";
        assert!(check_yaml_shape(anchored_scalar, "m.yaml").unwrap_err().to_string().contains("anchors"));
    }

    #[test]
    fn oversized_yaml_is_refused_by_size() {
        let big = format!("image: m.pgm\n#{}\n", "x".repeat(MAX_YAML_BYTES));
        let err = check_yaml_shape(&big, "m.yaml").unwrap_err().to_string();
        assert!(err.contains("field `(document)`") && err.contains("more than the 65536"), "{err}");
    }

    #[test]
    fn map_server_files_pass_the_shape_check() {
        let saved = RosMapMeta::for_grid(&OccupancyGrid::from_ascii(&["#."], 0.05), "m.pgm").to_yaml();
        assert_eq!(check_yaml_shape(&saved, "m.yaml").map_err(|e| e.to_string()), Ok(()));
        let block_origin = "image: m.pgm\norigin:\n  - -10.0\n  - -10.0\n  - 0.0\n";
        assert_eq!(check_yaml_shape(block_origin, "m.yaml").map_err(|e| e.to_string()), Ok(()));
        // Syntax errors keep the loader's wording and line.
        let err = check_yaml_shape("a: [1, 2\nb: 3\n", "m.yaml").unwrap_err().to_string();
        assert!(err.starts_with("m.yaml: line ") && err.contains("bad YAML"), "{err}");
    }

    #[test]
    fn resolution_and_origin_are_range_checked() {
        let good = RosMapMeta::default().to_yaml();
        for (text, field, want) in [
            (good.replace("resolution: 0.05", "resolution: 1e308"), "resolution", "between 0.0001 and 100"),
            (good.replace("resolution: 0.05", "resolution: 1e-320"), "resolution", "between 0.0001 and 100"),
            (good.replace("origin: [0.0, 0.0, 0.0]", "origin: [1e308, -1e308, 0.0]"), "origin", "±1000000 m"),
        ] {
            let err = RosMapMeta::parse(&text, "m.yaml").unwrap_err().to_string();
            assert!(err.starts_with(&format!("m.yaml: field `{field}`: ")) && err.contains(want), "{err}");
        }
        // The far corner: 1000 pixels of 100 m from 999 000 m reach 1 099 000 m.
        let far =
            good.replace("resolution: 0.05", "resolution: 100.0").replace("[0.0, 0.0", "[999000.0, 0.0");
        let pgm = [b"P5 1000 1 255\n".as_slice(), &[254u8; 1000]].concat();
        let err = parse_ros(&far, &pgm, "m.yaml").unwrap_err().to_string();
        assert!(err.contains("field `resolution`") && err.contains("beyond the ±1000000 m"), "{err}");
    }
}

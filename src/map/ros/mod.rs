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

#[cfg(test)]
mod tests;
mod yaml;

use std::path::{Path, PathBuf};

use crate::geom::{Point2, Real};

use super::error::MapError;
use super::grid::{CellConvention, CellState, OccupancyGrid, check_extent};
use super::image::{RasterImage, decode_image};
use yaml::Fields;
pub use yaml::{MAX_YAML_BYTES, MAX_YAML_DEPTH, check_yaml_shape};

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
        let fields = Fields::load(yaml_text, file)?;
        let image = fields.image()?;
        let resolution_m = fields.resolution_m()?;
        let origin = fields.origin()?;
        let negate = fields.negate()?;
        let (occupied_thresh, free_thresh) = fields.thresholds()?;
        let mode = fields.mode()?;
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

/// A number for YAML output that always reads back as a real (`1` becomes `1.0`).
fn yaml_real(v: Real) -> String {
    let s = format!("{v}");
    if s.contains(['.', 'e', 'E', 'i', 'N']) { s } else { format!("{s}.0") }
}

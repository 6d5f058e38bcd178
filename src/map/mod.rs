//! Maps: the occupancy grid, its clearance (inflation) and the file loaders.
//!
//! [`load`] picks a loader from the file extension: `.map` (MovingAI, 1 m per cell),
//! `.yaml`/`.yml` (ROS map_server), `.json` (the plain JSON grid, read with the `json`
//! feature, on by default: the core alone has [`GridSpec`] but no JSON parser). Keep-out
//! zones are [`Polygon`]s, rasterised onto a grid conservatively.

mod clearance;
mod error;
mod grid;
mod image;
mod json_grid;
mod movingai;
mod obstacle_layer;
mod raycast;
mod ros;
mod scen;
mod square_distance;
mod zone;

use std::path::Path;

use crate::geom::Real;

pub use clearance::{CLEARANCE_BAND_CELLS, CLEARANCE_OVER_CELLS, CLEARANCE_UNDER_CELLS, ClearanceMap};
pub use error::MapError;
pub use grid::{
    Cell, CellConvention, CellState, GridError, MAX_COORDINATE_M, OccupancyGrid, RESOLUTION_RANGE_M,
};
pub use image::{encode_pgm, encode_png, image_size};
pub use json_grid::{GridRows, GridSpec};
#[cfg(feature = "json")]
pub use json_grid::{parse_grid_spec, parse_json_grid, write_json_grid};
pub use movingai::parse_movingai;
pub use obstacle_layer::{
    DEFAULT_OBSTACLE_TTL_S, MAX_OBSTACLE_CELLS, ObstacleLayer, SensedCells, seen_through,
};
pub use raycast::cast_ray;
pub use ros::{
    MAX_YAML_BYTES, MAX_YAML_DEPTH, RosMapMeta, RosMapMode, check_yaml_shape, load_ros, parse_ros,
    ros_value_to_state,
};
pub use scen::{Scenario, load_scen, parse_scen};
pub use square_distance::SquareDistance;
pub use zone::{MIN_ZONE_AREA_M2, Polygon, PolygonError};

/// Loads a map file, choosing the format from its extension: `.map` is MovingAI at
/// 1 m per cell, `.yaml`/`.yml` a ROS map_server map, `.json` a JSON grid. Any other
/// extension is [`MapError::UnsupportedFormat`], as is `.json` without the `json` feature.
pub fn load(path: &Path) -> Result<OccupancyGrid, MapError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("map") => load_movingai(path, 1.0),
        Some("yaml" | "yml") => load_ros(path),
        #[cfg(feature = "json")]
        Some("json") => load_json_grid(path),
        #[cfg(not(feature = "json"))]
        Some("json") => Err(MapError::UnsupportedFormat {
            file: path.display().to_string(),
            message: "`.json` grids need fusion-nav's `json` feature".to_string(),
        }),
        other => Err(MapError::UnsupportedFormat {
            file: path.display().to_string(),
            message: match other {
                Some(e) => format!("extension `.{e}`; expected .map, .yaml, .yml or .json"),
                None => "no extension; expected .map, .yaml, .yml or .json".to_string(),
            },
        }),
    }
}

/// Loads a MovingAI `.map` file at `resolution_m` metres per cell (origin (0, 0)).
pub fn load_movingai(path: &Path, resolution_m: Real) -> Result<OccupancyGrid, MapError> {
    let text = read_text(path)?;
    parse_movingai(&text, &path.display().to_string(), resolution_m)
}

/// Loads a JSON grid file.
#[cfg(feature = "json")]
pub fn load_json_grid(path: &Path) -> Result<OccupancyGrid, MapError> {
    parse_json_grid(&read_text(path)?, &path.display().to_string())
}

/// Loads a JSON grid file's spec, with its optional suggested start and goal.
#[cfg(feature = "json")]
pub fn load_grid_spec(path: &Path) -> Result<GridSpec, MapError> {
    parse_grid_spec(&read_text(path)?, &path.display().to_string())
}

/// Reads a whole file as UTF-8 text, naming the file on failure.
pub(crate) fn read_text(path: &Path) -> Result<String, MapError> {
    let bytes = std::fs::read(path).map_err(|source| MapError::Io { path: path.to_path_buf(), source })?;
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..valid].iter().filter(|&&b| b == b'\n').count() + 1;
        MapError::Line {
            file: path.display().to_string(),
            line,
            message: format!("not UTF-8 text (invalid byte at offset {valid})"),
        }
    })
}

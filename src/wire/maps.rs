//! Maps on the wire: the upload body (`POST /v1/maps`, read key by key by `wire/upload.rs`)
//! and its decoding into a grid, and the descriptions `GET /v1/maps` lists.

use base64::Engine;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::map::{GridSpec, MapError, OccupancyGrid};

/// A map upload: a name and the map in one of three formats.
///
/// Its `Deserialize` is written out (`wire/upload.rs`) so a large body is read
/// straight into its typed fields: serde's derive for a flattened, internally tagged
/// enum would first buffer the whole body as a tree of `Content` values. Keys may come in
/// any order; an unknown key, or a key of another format, is refused, naming it.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct MapUpload {
    /// A human-readable name (need not be unique).
    #[schema(example = "warehouse")]
    pub name: String,
    /// The map itself.
    #[serde(flatten)]
    pub source: MapSource,
}

/// The formats a map can be uploaded in, selected by `format`.
#[derive(Clone, Debug, Serialize, ToSchema)]
#[serde(tag = "format", rename_all = "lowercase")]
pub enum MapSource {
    /// A ROS map_server map: the YAML text and the base64 of its PGM or PNG image.
    Ros {
        /// The YAML text (its `image` field is ignored: the image travels in `image`). At
        /// most 64 KiB, without anchors, aliases or nesting deeper than 8 levels.
        yaml: String,
        /// Base64 (standard alphabet) of the PGM or PNG image.
        image: String,
    },
    /// A MovingAI `.map` file.
    Movingai {
        /// The `.map` text.
        text: String,
        /// Metres per cell (default 1), between 1e-4 and 100.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[schema(minimum = 1e-4, maximum = 100.0)]
        resolution: Option<f64>,
    },
    /// The JSON grid of the planner: rows of `#` blocked, `.` free, `?` unknown, top row first.
    Grid {
        /// The grid; only `rows` is required.
        #[schema(value_type = GridBody)]
        grid: GridSpec,
    },
}

// The schema of `GridSpec`, which lives in the core and knows no OpenAPI; the body is
// read straight into `GridSpec`, this struct only describes it (`default` marks the
// fields that are not required, `deny_unknown_fields` the closed set of keys).
/// The JSON grid of an upload. Numbers are JSON numbers: `1` and `1.0` are the same
/// resolution. Keys other than these are refused.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
pub struct GridBody {
    /// Metres per cell side, between 1e-4 and 100 (default 1).
    #[serde(default)]
    #[schema(minimum = 1e-4, maximum = 100.0, default = 1.0)]
    resolution: f64,
    /// World position in metres of the lower-left corner of the bottom-left cell (default
    /// [0, 0]); it and the map's far corner must lie within ±1e6 m.
    #[serde(default)]
    #[schema(min_items = 2, max_items = 2)]
    origin: [f64; 2],
    /// The rows, top row first, all of the same length: `#` occupied, `.` free, `?` unknown.
    #[schema(example = json!(["#####", "#..?#", "#####"]))]
    rows: Vec<String>,
    /// A suggested start, world metres.
    #[serde(default)]
    #[schema(min_items = 2, max_items = 2)]
    start: Option<[f64; 2]>,
    /// A suggested goal, world metres.
    #[serde(default)]
    #[schema(min_items = 2, max_items = 2)]
    goal: Option<[f64; 2]>,
    /// A short name.
    #[serde(default)]
    name: Option<String>,
    /// Free text.
    #[serde(default)]
    description: Option<String>,
}

impl MapUpload {
    /// Parses an upload body from JSON bytes, as the server does.
    pub fn from_json(bytes: &[u8]) -> Result<Self, serde_json::Error> {
        serde_json::from_slice(bytes)
    }
}

impl MapSource {
    /// The format's name on the wire.
    pub fn format(&self) -> &'static str {
        match self {
            Self::Ros { .. } => "ros",
            Self::Movingai { .. } => "movingai",
            Self::Grid { .. } => "grid",
        }
    }

    /// Decodes the upload into a grid of at most `max_cells` cells (else
    /// [`MapError::TooLarge`]; an image is refused by its header's size before its
    /// pixels are decoded). `file` names it in error messages.
    pub fn decode(&self, file: &str, max_cells: usize) -> Result<OccupancyGrid, MapError> {
        let too_large = |message: String| MapError::TooLarge { file: file.to_owned(), message };
        let grid = match self {
            Self::Ros { yaml, image } => {
                // The YAML is checked before the image is decoded, so a refused YAML costs nothing.
                crate::map::check_yaml_shape(yaml, file)?;
                let image = base64::engine::general_purpose::STANDARD.decode(image.trim()).map_err(|e| {
                    MapError::Field {
                        file: file.to_owned(),
                        field: "image".into(),
                        message: format!("not base64: {e}"),
                    }
                })?;
                let (width, height) = crate::map::image_size(&image).unwrap_or((0, 0));
                if width.saturating_mul(height) > max_cells {
                    return Err(too_large(format!(
                        "image is {width} x {height} pixels, more than the limit of {max_cells} cells"
                    )));
                }
                crate::map::parse_ros(yaml, &image, file)?
            }
            Self::Movingai { text, resolution } => {
                crate::map::parse_movingai(text, file, resolution.unwrap_or(1.0))?
            }
            Self::Grid { grid } => grid.to_grid(file)?,
        };
        if grid.len() > max_cells {
            return Err(too_large(format!(
                "map is {} x {} = {} cells, more than the limit of {max_cells}",
                grid.width(),
                grid.height(),
                grid.len()
            )));
        }
        Ok(grid)
    }
}

/// Where a map came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MapKind {
    /// Loaded from the maps folder at start; read-only.
    Bundled,
    /// Uploaded through the API; persisted in the data folder.
    Uploaded,
}

/// A stored map, described.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct MapInfo {
    /// Its id.
    pub id: String,
    /// Its name.
    pub name: String,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// World position of the lower-left corner of cell (0, 0), metres.
    pub origin: [f64; 2],
    /// Where it came from (bundled maps are read-only).
    pub kind: MapKind,
    /// The format it was read from.
    pub format: String,
    /// Its revision: 0 while its keep-out zones never changed, one more with every zone
    /// added, deleted or expired (`/v1/maps/{id}/zones`).
    #[serde(default)]
    pub map_revision: u64,
    /// How many keep-out zones are in force.
    #[serde(default)]
    pub zones: usize,
}

/// `GET /v1/maps`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct MapList {
    /// Every map, by id.
    pub maps: Vec<MapInfo>,
}

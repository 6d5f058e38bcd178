//! One function per fuzz target: each feeds its bytes to a loader the way the CLI or the
//! server does and asserts what must hold for every input: no panic, and a grid that
//! loads lies within the loaders' limits and survives its own encoding. Shared by the
//! cargo-fuzz targets (`fuzz_targets/*.rs`) and `tests/fuzz_corpora.rs`, which replays
//! the committed corpora on stable.

use std::borrow::Cow;

use fusion_nav::map::{self, MAX_COORDINATE_M, OccupancyGrid, RESOLUTION_RANGE_M, RosMapMeta};
use fusion_nav::wire::MapUpload;

/// A valid map_server YAML, for the targets that fuzz the image alone.
pub const YAML: &str = "image: m.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\n\
                        occupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// The server's default limit of cells per map (`--max-map-cells`).
const MAX_CELLS: usize = 4096 * 4096;

/// The check of one target: it panics when the input breaks an invariant.
pub type Check = fn(&[u8]);

/// Every target with its function, by the name of its corpus folder.
pub const TARGETS: &[(&str, Check)] = &[
    ("ros_yaml", ros_yaml),
    ("ros_map", ros_map),
    ("pgm", pgm),
    ("png", png),
    ("movingai", movingai),
    ("json_grid", json_grid),
    ("scen", scen),
    ("upload_body", upload_body),
];

/// The input as text, as a loader that was handed bytes would see it.
fn text(data: &[u8]) -> Cow<'_, str> {
    String::from_utf8_lossy(data)
}

/// What every loaded grid satisfies: a resolution and an extent within the limits.
fn check_grid(grid: &OccupancyGrid) {
    assert!(RESOLUTION_RANGE_M.contains(&grid.resolution_m()), "resolution {}", grid.resolution_m());
    let (min, max) = grid.bounds();
    for v in [min.x, min.y, max.x, max.y] {
        assert!(v.abs() <= MAX_COORDINATE_M, "corner coordinate {v}");
    }
    assert_eq!(grid.len(), grid.width() * grid.height());
}

/// The ROS YAML alone: a parsed file reads back the same from its own YAML.
pub fn ros_yaml(data: &[u8]) {
    let Ok(meta) = RosMapMeta::parse(&text(data), "fuzz.yaml") else { return };
    assert!(RESOLUTION_RANGE_M.contains(&meta.resolution_m));
    assert!(meta.free_thresh <= meta.occupied_thresh);
    // The image name is written verbatim, so only a plain one is expected to read back.
    let plain = RosMapMeta { image: Some("m.pgm".into()), ..meta };
    let again = RosMapMeta::parse(&plain.to_yaml(), "again.yaml").expect("written YAML parses");
    assert_eq!(again, plain);
}

/// A ROS map: the YAML up to the first NUL byte, the image after it.
pub fn ros_map(data: &[u8]) {
    let (yaml, image) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(grid) = map::parse_ros(&text(yaml), image, "fuzz") {
        check_grid(&grid);
    }
}

/// Loads `image` under [`YAML`]; a grid that loads has a cell per pixel and reloads the
/// same from map_saver's PGM.
fn image(image: &[u8]) {
    let Ok(grid) = map::parse_ros(YAML, image, "fuzz") else { return };
    check_grid(&grid);
    let again = map::parse_ros(YAML, &map::encode_pgm(&grid), "again").expect("encoded PGM loads");
    assert_eq!(again.cells(), grid.cells());
}

/// A PGM image (`P5` is put in front unless the input starts with `P2` or `P5`).
pub fn pgm(data: &[u8]) {
    if data.starts_with(b"P2") || data.starts_with(b"P5") {
        image(data);
    } else {
        image(&[b"P5", data].concat());
    }
}

/// A PNG image (the signature is put in front unless the input starts with it).
pub fn png(data: &[u8]) {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if data.starts_with(SIGNATURE) {
        image(data);
    } else {
        image(&[SIGNATURE, data].concat());
    }
}

/// A MovingAI `.map` at 1 m per cell: only free and occupied cells.
pub fn movingai(data: &[u8]) {
    let Ok(grid) = map::parse_movingai(&text(data), "fuzz.map", 1.0) else { return };
    check_grid(&grid);
    assert!(!grid.cells().contains(&map::CellState::Unknown));
}

/// A JSON grid file: a grid that loads writes back to text that loads the same.
pub fn json_grid(data: &[u8]) {
    let Ok(grid) = map::parse_json_grid(&text(data), "fuzz.json") else { return };
    check_grid(&grid);
    let written = map::write_json_grid(&map::GridSpec::from_grid(&grid));
    let again = map::parse_json_grid(&written, "again.json").expect("written grid loads");
    assert_eq!(again, grid);
}

/// A MovingAI `.scen` file: every query lies on its map and has a finite optimum.
pub fn scen(data: &[u8]) {
    let Ok(scenarios) = map::parse_scen(&text(data), "fuzz.scen") else { return };
    for s in scenarios {
        assert!(s.start.0 >= 0 && (s.start.0 as usize) < s.width && (s.start.1 as usize) < s.height);
        assert!(s.goal.0 >= 0 && (s.goal.0 as usize) < s.width && (s.goal.1 as usize) < s.height);
        assert!(s.optimal.is_finite() && s.optimal >= 0.0);
    }
}

/// A `POST /v1/maps` body, parsed and decoded as the server does; an upload that decodes
/// is persisted as its serialization, which must reload to the same grid.
pub fn upload_body(data: &[u8]) {
    let Ok(upload) = MapUpload::from_json(data) else { return };
    let Ok(grid) = upload.source.decode("fuzz upload", MAX_CELLS) else { return };
    check_grid(&grid);
    let stored = serde_json::to_vec(&upload).expect("an upload serializes");
    let again = MapUpload::from_json(&stored).expect("a stored upload parses");
    assert_eq!(again.source.decode("stored", MAX_CELLS).expect("a stored upload decodes"), grid);
}

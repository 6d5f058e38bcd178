//! Loader tests on the real map files in `maps/benchmarks/` and `maps/ros/`, and on broken files.

use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use fusion_nav::geom::Point2;
use fusion_nav::map::{self, Cell, CellConvention, CellState, MapError, OccupancyGrid};
use fusion_nav::plan::{PlanRequest, PlannerKind, PlanningMap, plan};
use proptest::prelude::*;

const MOVINGAI: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/benchmarks/movingai");

fn count(grid: &OccupancyGrid, state: CellState) -> usize {
    grid.cells().iter().filter(|&&c| c == state).count()
}

/// Reads `height H` / `width W` from a .map header independently of the loader.
fn header_size(path: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let value = |key: &str| {
        text.lines().find_map(|l| l.trim_end().strip_prefix(key)).unwrap().trim().parse::<usize>().unwrap()
    };
    (value("width "), value("height "))
}

#[test]
fn every_movingai_benchmark_map_loads_with_its_header_size() {
    let mut maps: Vec<PathBuf> = std::fs::read_dir(MOVINGAI)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "map"))
        .collect();
    maps.sort();
    assert_eq!(maps.len(), 7);
    for path in maps {
        let grid = map::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((grid.width(), grid.height()), header_size(&path), "{}", path.display());
        assert!(count(&grid, CellState::Free) > 0);
        assert_eq!(count(&grid, CellState::Unknown), 0);
    }
}

#[test]
fn movingai_passable_counts_match_the_benchmark_readme() {
    for (name, passable) in [("arena.map", 2054), ("Berlin_0_256.map", 48147), ("lak303d.map", 14784)] {
        let grid = map::load(&Path::new(MOVINGAI).join(name)).unwrap();
        assert_eq!(count(&grid, CellState::Free), passable, "{name}");
    }
}

#[test]
fn berlin_crlf_file_loads_and_scen_cells_are_free() {
    let path = Path::new(MOVINGAI).join("Berlin_0_256.map");
    assert!(std::fs::read(&path).unwrap().windows(2).any(|w| w == b"\r\n"));
    let grid = map::load_movingai(&path, 1.0).unwrap();
    assert_eq!((grid.width(), grid.height()), (256, 256));
    // Every start and goal of the scenario file is passable when read in the file's convention.
    let scen = std::fs::read_to_string(Path::new(MOVINGAI).join("Berlin_0_256.map.scen")).unwrap();
    for line in scen.lines().skip(1) {
        let f: Vec<&str> = line.split('\t').collect();
        let n = |i: usize| f[i].trim().parse::<i32>().unwrap();
        for (x, y) in [(n(4), n(5)), (n(6), n(7))] {
            assert_eq!(grid.state(grid.file_cell_to_cell(x, y)), Some(CellState::Free), "{line}");
        }
    }
}

#[test]
fn movingai_text_row_order_matches_file_cells() {
    let path = Path::new(MOVINGAI).join("arena.map");
    let text = std::fs::read_to_string(&path).unwrap();
    let grid = map::load(&path).unwrap();
    for (y, line) in text.lines().skip(4).enumerate() {
        for (x, ch) in line.chars().enumerate() {
            let want = if matches!(ch, '.' | 'G' | 'S') { CellState::Free } else { CellState::Occupied };
            assert_eq!(grid.state(grid.file_cell_to_cell(x as i32, y as i32)), Some(want));
        }
    }
}

#[test]
fn unknown_extension_is_unsupported() {
    let err = map::load(Path::new("maps/thing.bmp")).unwrap_err();
    assert!(matches!(err, MapError::UnsupportedFormat { .. }), "{err}");
    assert!(err.to_string().contains("thing.bmp"));
}

const TURTLEBOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/ros/turtlebot3_world/map.yaml");
const TURTLEBOT_PGM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/ros/turtlebot3_world/map.pgm");

#[test]
fn turtlebot3_world_loads_with_the_documented_size_frame_and_counts() {
    let grid = map::load(Path::new(TURTLEBOT)).unwrap();
    assert_eq!((grid.width(), grid.height()), (384, 384));
    assert!((grid.resolution_m() - 0.05).abs() < 1e-12);
    assert!((grid.origin().x + 10.0).abs() < 1e-12 && (grid.origin().y + 10.0).abs() < 1e-12);
    assert_eq!(grid.convention(), CellConvention::YUp);
    assert_eq!(count(&grid, CellState::Free), 7939);
    assert_eq!(count(&grid, CellState::Occupied), 795);
    assert_eq!(count(&grid, CellState::Unknown), 138_722);
}

#[test]
fn turtlebot3_world_top_image_row_is_the_highest_y() {
    let grid = map::load_ros(Path::new(TURTLEBOT)).unwrap();
    // The first black pixel of the image is column 184, image row 132 (counted from the top),
    // so it is grid row 383 - 132 = 251; image row 251 at that column is unknown (205).
    assert_eq!(grid.state(Cell::new(184, 251)), Some(CellState::Occupied));
    assert_eq!(grid.state(Cell::new(184, 132)), Some(CellState::Unknown));
    let centre = grid.cell_center(Cell::new(184, 251));
    assert_abs_diff_eq!(centre.x, -0.775, epsilon = 1e-9);
    assert_abs_diff_eq!(centre.y, 2.575, epsilon = 1e-9);
    assert_eq!(grid.world_to_cell(centre), Cell::new(184, 251));
}

#[test]
fn turtlebot3_world_matches_an_independent_reading_of_every_pixel() {
    let bytes = std::fs::read(TURTLEBOT_PGM).unwrap();
    let start = bytes.windows(4).position(|w| w == b"255\n").unwrap() + 4;
    let pixels = &bytes[start..];
    let grid = map::load(Path::new(TURTLEBOT)).unwrap();
    assert_eq!(pixels.len(), 384 * 384);
    for (i, &v) in pixels.iter().enumerate() {
        let (x, row_from_top) = ((i % 384) as i32, (i / 384) as i32);
        let p = (255.0 - f64::from(v)) / 255.0;
        let want = if p > 0.65 {
            CellState::Occupied
        } else if p < 0.196 {
            CellState::Free
        } else {
            CellState::Unknown
        };
        assert_eq!(grid.state(Cell::new(x, 383 - row_from_top)), Some(want));
    }
}

#[test]
fn parse_ros_ignores_the_yaml_image_path_and_matches_load_ros() {
    let yaml = std::fs::read_to_string(TURTLEBOT).unwrap().replace("map.pgm", "/nowhere/else.pgm");
    let image = std::fs::read(TURTLEBOT_PGM).unwrap();
    let uploaded = map::parse_ros(&yaml, &image, "upload").unwrap();
    assert_eq!(uploaded, map::load_ros(Path::new(TURTLEBOT)).unwrap());
}

#[test]
fn encoded_pgm_and_png_reload_to_the_same_grid() {
    let grid = map::load(Path::new(TURTLEBOT)).unwrap();
    let yaml = std::fs::read_to_string(TURTLEBOT).unwrap();
    assert_eq!(map::parse_ros(&yaml, &map::encode_pgm(&grid), "pgm").unwrap(), grid);
    assert_eq!(map::parse_ros(&yaml, &map::encode_png(&grid), "png").unwrap(), grid);
    // map_saver's own output is byte-for-byte what we write, apart from the comment line.
    let original = std::fs::read(TURTLEBOT_PGM).unwrap();
    let ours = map::encode_pgm(&grid);
    assert_eq!(original[original.len() - 384 * 384..], ours[ours.len() - 384 * 384..]);
}

/// Classic A* (exact) from the spec's own start to its goal on a bundled JSON map.
fn bundled_classic_length(file: &str) -> (OccupancyGrid, f64) {
    let path = Path::new("maps").join(file);
    let spec = map::load_grid_spec(&path).unwrap();
    let grid = spec.to_grid(file).unwrap();
    assert_eq!(grid, map::load(&path).unwrap());
    let mut request = PlanRequest::new(spec.start_point().unwrap(), spec.goal_point().unwrap());
    request.planner = PlannerKind::Classic;
    let found = plan(&PlanningMap::new(grid.clone()), &request).unwrap();
    (grid, found.raw.length_m)
}

#[test]
fn bundled_fig7_a_is_50_by_50_with_a_45_m_classic_path() {
    let (grid, length_m) = bundled_classic_length("fig7-a.json");
    assert_eq!((grid.width(), grid.height()), (50, 50));
    assert_abs_diff_eq!(length_m, 24.0 + 15.0 * std::f64::consts::SQRT_2, epsilon = 1e-9);
    assert_abs_diff_eq!(length_m, 45.213, epsilon = 1e-3);
}

#[test]
fn bundled_fig7_d_is_50_by_50_with_a_75_m_classic_path() {
    let (grid, length_m) = bundled_classic_length("fig7-d.json");
    assert_eq!((grid.width(), grid.height()), (50, 50));
    assert_abs_diff_eq!(length_m, 54.0 + 15.0 * std::f64::consts::SQRT_2, epsilon = 1e-9);
    assert_abs_diff_eq!(length_m, 75.213, epsilon = 1e-3);
}

#[test]
fn bundled_warehouse_loads_and_is_crossable_by_a_robot() {
    let grid = map::load(Path::new("maps/warehouse.yaml")).unwrap();
    assert_eq!((grid.width(), grid.height()), (400, 300));
    assert!((grid.resolution_m() - 0.05).abs() < 1e-12);
    assert_eq!(count(&grid, CellState::Free), 94_437);
    assert_eq!(count(&grid, CellState::Occupied), 22_107);
    assert_eq!(count(&grid, CellState::Unknown), 3_456);
    let mut request = PlanRequest::new(Point2::new(2.0, 1.0), Point2::new(17.0, 13.0));
    request.planner = PlannerKind::Classic;
    request.robot_radius_m = 0.25;
    let found = plan(&PlanningMap::new(grid), &request).unwrap();
    // The cell-path cost, which ties between equally short paths cannot change (the metric
    // length of the raw path can, by a few mm, since its ends are the exact start and goal).
    let cost_m: f64 = found
        .raw_cells
        .windows(2)
        .map(|w| if w[0].x != w[1].x && w[0].y != w[1].y { std::f64::consts::SQRT_2 } else { 1.0 })
        .sum::<f64>()
        * 0.05;
    assert_abs_diff_eq!(cost_m, 23.3095, epsilon = 1e-3);
    assert_abs_diff_eq!(found.raw.length_m, cost_m, epsilon = 0.05);
}

#[test]
fn bundled_arena_is_the_benchmark_copy() {
    assert_eq!(
        std::fs::read("maps/arena.map").unwrap(),
        std::fs::read(Path::new(MOVINGAI).join("arena.map")).unwrap()
    );
    let grid = map::load(Path::new("maps/arena.map")).unwrap();
    assert_eq!((grid.width(), grid.height(), count(&grid, CellState::Free)), (49, 49, 2054));
}

// ---- Broken files: each gives an error naming the file and the line or field, never a panic.

/// A fresh folder under the system temp dir, unique to this process and test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fusion-nav-maps-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const GOOD_YAML: &str = "image: map.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\n\
                         occupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// Writes `files` into a scratch folder, loads `load` from it, and returns the error text.
fn load_err(test: &str, files: &[(&str, &[u8])], load: &str) -> String {
    let dir = scratch(test);
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let err = map::load(&dir.join(load)).expect_err("a broken map must not load").to_string();
    let _ = std::fs::remove_dir_all(&dir);
    err
}

fn assert_names(err: &str, file: &str, what: &str) {
    assert!(err.contains(file), "`{err}` should name the file {file}");
    assert!(err.contains(what), "`{err}` should say {what}");
}

#[test]
fn truncated_pgm_is_an_error_naming_the_image() {
    let mut pgm = b"P5\n4 3\n255\n".to_vec();
    pgm.extend([254; 7]);
    let err = load_err("truncated", &[("m.yaml", GOOD_YAML.as_bytes()), ("map.pgm", &pgm)], "m.yaml");
    assert_names(&err, "map.pgm", "truncated");
    assert_names(&err, "map.pgm", "needs 12 bytes");
}

#[test]
fn pgm_with_a_bad_header_is_an_error() {
    let err = load_err(
        "pgmheader",
        &[("m.yaml", GOOD_YAML.as_bytes()), ("map.pgm", b"P5\n4 # c\nx 255\n")],
        "m.yaml",
    );
    assert_names(&err, "map.pgm", "line 3: expected the height");
}

#[test]
fn bad_yaml_is_an_error_naming_the_line() {
    let yaml = "image: map.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0\nnegate: 0\n";
    let err = load_err("badyaml", &[("m.yaml", yaml.as_bytes())], "m.yaml");
    assert_names(&err, "m.yaml", "line ");
    assert_names(&err, "m.yaml", "bad YAML");
}

#[test]
fn missing_yaml_fields_are_errors_naming_the_field() {
    for field in ["resolution", "origin", "negate", "occupied_thresh", "free_thresh", "image"] {
        let yaml: String =
            GOOD_YAML.lines().filter(|l| !l.starts_with(field)).map(|l| format!("{l}\n")).collect();
        let err = load_err(&format!("missing-{field}"), &[("m.yaml", yaml.as_bytes())], "m.yaml");
        assert_names(&err, "m.yaml", &format!("field `{field}`: missing"));
    }
}

#[test]
fn missing_image_file_is_an_io_error_naming_it() {
    let err = load_err("noimage", &[("m.yaml", GOOD_YAML.as_bytes())], "m.yaml");
    // The image's path, then the OS's reason (ENOENT).
    assert_names(&err, "map.pgm: ", &std::io::Error::from_raw_os_error(libc::ENOENT).to_string());
}

#[test]
fn png_garbage_is_an_error_naming_the_image() {
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(b"this is not a PNG stream at all, just text");
    let yaml = GOOD_YAML.replace("map.pgm", "map.png");
    let err = load_err("pnggarbage", &[("m.yaml", yaml.as_bytes()), ("map.png", &png)], "m.yaml");
    assert_names(&err, "map.png", "PNG");
    // A truncated but otherwise real PNG.
    let good = map::encode_png(&OccupancyGrid::from_ascii(&["#..", "..."], 1.0));
    let err =
        load_err("pngtrunc", &[("m.yaml", yaml.as_bytes()), ("map.png", &good[..good.len() / 2])], "m.yaml");
    assert_names(&err, "map.png", "PNG");
}

#[test]
fn unknown_image_bytes_are_an_unsupported_format() {
    let err = load_err("bmp", &[("m.yaml", GOOD_YAML.as_bytes()), ("map.pgm", b"BM\x00\x00junk")], "m.yaml");
    assert_names(&err, "map.pgm", "unsupported map format");
    let err = load_err("empty", &[("m.yaml", GOOD_YAML.as_bytes()), ("map.pgm", b"")], "m.yaml");
    assert_names(&err, "map.pgm", "empty image");
}

#[test]
fn movingai_wrong_header_is_an_error_naming_the_line() {
    let err = load_err("mhdr", &[("x.map", b"type octile\nwidth 3\nheight 2\nmap\n...\n...\n")], "x.map");
    assert_names(&err, "x.map", "line 2: expected `height");
    let err = load_err("mtype", &[("x.map", b"type hex\nheight 2\nwidth 3\nmap\n...\n...\n")], "x.map");
    assert_names(&err, "x.map", "line 1");
}

#[test]
fn movingai_mismatched_sizes_are_errors_naming_the_line() {
    let err = load_err("mrows", &[("x.map", b"type octile\nheight 3\nwidth 3\nmap\n...\n...\n")], "x.map");
    assert_names(&err, "x.map", "line 7: file ends after 2 map rows");
    let err = load_err(
        "mcols",
        &[("x.map", b"type octile\r\nheight 2\r\nwidth 3\r\nmap\r\n...\r\n..\r\n")],
        "x.map",
    );
    assert_names(&err, "x.map", "line 6: map row has 2 cells");
    let err = load_err("mbin", &[("x.map", b"type octile\nheight 1\nwidth 2\nmap\n.\xff\n")], "x.map");
    assert_names(&err, "x.map", "line 5");
}

#[test]
fn json_grid_ragged_rows_are_an_error_naming_the_row() {
    let err =
        load_err("ragged", &[("g.json", br#"{"resolution": 0.5, "rows": ["...", "..", "..."]}"#)], "g.json");
    assert_names(&err, "g.json", "field `rows[1]`: has 2 cells, rows[0] has 3");
    let err = load_err("badchar", &[("g.json", br#"{"rows": ["...", "..x"]}"#)], "g.json");
    assert_names(&err, "g.json", "field `rows[1]`: column 2");
    let err = load_err("badjson", &[("g.json", b"{\n  \"rows\": [\"...\"\n")], "g.json");
    assert_names(&err, "g.json", "line 3");
}

#[test]
fn ros_yaml_sizes_and_values_are_checked() {
    let yaml = GOOD_YAML.replace("resolution: 0.05", "resolution: -0.05");
    let err = load_err("negres", &[("m.yaml", yaml.as_bytes()), ("map.pgm", b"P2 1 1 255 0")], "m.yaml");
    assert_names(&err, "m.yaml", "field `resolution`");
    let yaml = GOOD_YAML.replace("[-1.0, -2.0, 0.0]", "[-1.0, -2.0]");
    let err = load_err("origin2", &[("m.yaml", yaml.as_bytes())], "m.yaml");
    assert_names(&err, "m.yaml", "field `origin`: expected [x, y, yaw], found 2 elements");
}

// ---- PNG colour types, all through map_server's rules.

fn png_bytes(width: u32, height: u32, color: png::ColorType, depth: png::BitDepth, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    if color == png::ColorType::Indexed {
        // Palette: 0 black, 1 white, 2 map_saver's unknown grey.
        encoder.set_palette(vec![0, 0, 0, 255, 255, 255, 205, 205, 205]);
    }
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(data).unwrap();
    writer.finish().unwrap();
    out
}

fn states(grid: &OccupancyGrid) -> Vec<CellState> {
    // Top row first, as the image stores them.
    (0..grid.height() as i32)
        .rev()
        .flat_map(|y| (0..grid.width() as i32).map(move |x| (x, y)))
        .map(|(x, y)| grid.state(Cell::new(x, y)).unwrap())
        .collect()
}

#[test]
fn png_colour_types_follow_map_server() {
    use CellState::{Free, Occupied, Unknown};
    use png::{BitDepth, ColorType};
    let yaml = GOOD_YAML;
    let cases: Vec<(&str, Vec<u8>, Vec<CellState>)> = vec![
        (
            "gray",
            png_bytes(3, 1, ColorType::Grayscale, BitDepth::Eight, &[0, 254, 205]),
            vec![Occupied, Free, Unknown],
        ),
        // Gray + alpha in trinary mode: alpha joins the average; a transparent white pixel
        // averages to (3 * 255 + 0) / 4 = 191, p = 0.25: unknown.
        (
            "gray+alpha",
            png_bytes(3, 1, ColorType::GrayscaleAlpha, BitDepth::Eight, &[0, 255, 254, 255, 255, 0]),
            vec![Occupied, Free, Unknown],
        ),
        // RGB is averaged: (255 + 0 + 0) / 3 = 85, p = 0.67: occupied.
        (
            "rgb",
            png_bytes(3, 1, ColorType::Rgb, BitDepth::Eight, &[255, 0, 0, 254, 254, 254, 205, 205, 205]),
            vec![Occupied, Free, Unknown],
        ),
        (
            "rgba",
            png_bytes(2, 1, ColorType::Rgba, BitDepth::Eight, &[0, 0, 0, 255, 254, 254, 254, 255]),
            vec![Occupied, Free],
        ),
        (
            "palette",
            png_bytes(3, 1, ColorType::Indexed, BitDepth::Eight, &[0, 1, 2]),
            vec![Occupied, Free, Unknown],
        ),
        ("1-bit", png_bytes(8, 1, ColorType::Grayscale, BitDepth::One, &[0b1010_0000]), {
            let mut v = vec![Free, Occupied, Free];
            v.extend([Occupied; 5]);
            v
        }),
        (
            "16-bit",
            png_bytes(2, 1, ColorType::Grayscale, BitDepth::Sixteen, &[0, 0, 0xff, 0x00]),
            vec![Occupied, Free],
        ),
    ];
    for (name, bytes, want) in cases {
        let grid = map::parse_ros(yaml, &bytes, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(states(&grid), want, "{name}");
    }
}

#[test]
fn two_row_png_keeps_map_server_row_order() {
    let bytes = png_bytes(1, 2, png::ColorType::Grayscale, png::BitDepth::Eight, &[0, 254]);
    let grid = map::parse_ros(GOOD_YAML, &bytes, "rows").unwrap();
    assert_eq!(grid.state(Cell::new(0, 1)), Some(CellState::Occupied));
    assert_eq!(grid.state(Cell::new(0, 0)), Some(CellState::Free));
}

// ---- Properties: encoders and decoders agree, and no input makes a loader panic.

fn arb_grid() -> impl Strategy<Value = OccupancyGrid> {
    (1usize..12, 1usize..12).prop_flat_map(|(w, h)| {
        proptest::collection::vec(
            prop_oneof![Just(CellState::Free), Just(CellState::Occupied), Just(CellState::Unknown)],
            w * h,
        )
        .prop_map(move |cells| OccupancyGrid::try_new(w, h, 0.05, Point2::new(-1.0, 2.0), cells).unwrap())
    })
}

proptest! {
    #[test]
    fn pgm_and_png_encodings_round_trip(grid in arb_grid()) {
        let yaml = map::RosMapMeta { origin: [-1.0, 2.0, 0.0], ..Default::default() }.to_yaml();
        prop_assert_eq!(&map::parse_ros(&yaml, &map::encode_pgm(&grid), "pgm").unwrap(), &grid);
        prop_assert_eq!(&map::parse_ros(&yaml, &map::encode_png(&grid), "png").unwrap(), &grid);
    }

    #[test]
    fn json_grid_round_trips(grid in arb_grid()) {
        let text = map::write_json_grid(&map::GridSpec::from_grid(&grid));
        let back = map::parse_json_grid(&text, "g").unwrap();
        prop_assert_eq!(back.cells(), grid.cells());
        prop_assert_eq!((back.width(), back.height()), (grid.width(), grid.height()));
    }

    #[test]
    fn arbitrary_bytes_never_panic_a_loader(bytes in proptest::collection::vec(any::<u8>(), 0..200), cut in 0usize..64) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = map::parse_movingai(&text, "fuzz.map", 1.0);
        let _ = map::parse_json_grid(&text, "fuzz.json");
        let _ = map::parse_ros(&text, &bytes, "fuzz");
        let _ = map::parse_ros(GOOD_YAML, &bytes, "fuzz");
        // Valid headers with random or cut-short bodies.
        let mut pgm = b"P5\n5 4\n255\n".to_vec();
        pgm.extend(&bytes);
        let _ = map::parse_ros(GOOD_YAML, &pgm, "fuzz.pgm");
        let mut p2 = b"P2\n3 3\n9\n".to_vec();
        p2.extend(&bytes);
        let _ = map::parse_ros(GOOD_YAML, &p2, "fuzz.pgm");
        let png = map::encode_png(&OccupancyGrid::from_ascii(&["#.?#", "..#."], 1.0));
        let mut broken = png[..cut.min(png.len())].to_vec();
        broken.extend(&bytes);
        let _ = map::parse_ros(GOOD_YAML, &broken, "fuzz.png");
        let header = format!("type octile\nheight 2\nwidth 3\nmap\n{text}");
        let _ = map::parse_movingai(&header, "fuzz.map", 1.0);
    }
}

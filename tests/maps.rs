//! Loader tests on the real map files in `../shared/` and on broken files.

use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use fusion_nav::geom::Point2;
use fusion_nav::map::{self, Cell, CellConvention, CellState, MapError, OccupancyGrid};
use fusion_nav::plan::{PlanRequest, PlannerKind, PlanningMap, plan};

const MOVINGAI: &str = "../shared/benchmarks/movingai";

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

const TURTLEBOT: &str = "../shared/maps-ros/turtlebot3_world/map.yaml";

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
    let bytes = std::fs::read("../shared/maps-ros/turtlebot3_world/map.pgm").unwrap();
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
    let image = std::fs::read("../shared/maps-ros/turtlebot3_world/map.pgm").unwrap();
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
    let original = std::fs::read("../shared/maps-ros/turtlebot3_world/map.pgm").unwrap();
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

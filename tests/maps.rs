//! Loader tests on the real map files in `../shared/` and on broken files.

use std::path::{Path, PathBuf};

use fusion_nav::map::{self, CellState, MapError, OccupancyGrid};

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

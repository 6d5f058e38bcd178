//! `sim --map`: the closed loop on a map file with seeded random walkers (issue 18), through
//! the library and through the binary, on the bundled maps.

use std::path::PathBuf;
use std::process::Command;

use fusion_nav::geom::{Point2, Pose};
use fusion_nav::map::CellState;
use fusion_nav::plan::PlanError;
use fusion_nav::sim::{self, ControllerKind, MapWorldError, Motion, map_world};
use serde_json::Value;

fn maps(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("maps").join(path)
}

fn fusion_nav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fusion-nav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs")
}

#[test]
fn walkers_stand_on_free_space_and_a_seed_gives_the_same_world() {
    let grid = fusion_nav::map::load(&maps("warehouse.yaml")).unwrap();
    let build = |seed| {
        map_world("warehouse", grid.clone(), Pose::new(2.0, 1.0, 0.0), Point2::new(17.0, 13.0), None, 4, seed)
            .unwrap()
    };
    let world = build(5);
    assert_eq!(world.walkers_placed, 4);
    for walker in &world.world.dynamic {
        let Motion::Waypoints { points, .. } = &walker.motion else { panic!("a walker walks waypoints") };
        for &p in points {
            let cell = grid.world_to_cell(p);
            assert_eq!(grid.state(cell), Some(CellState::Free), "{} at {p:?}", walker.id);
        }
    }
    assert_eq!(format!("{:?}", world.world.dynamic), format!("{:?}", build(5).world.dynamic));
    assert_ne!(format!("{:?}", world.world.dynamic), format!("{:?}", build(6).world.dynamic));
    let run =
        sim::run_navigator(&world.world, sim::navigator_config(&world.world, ControllerKind::Optimized))
            .unwrap();
    assert!(run.metrics.reached, "{:?}", run.metrics);
}

#[test]
fn a_goal_on_unknown_space_is_refused_with_the_planners_reason() {
    let grid = fusion_nav::map::load(&maps("warehouse.yaml")).unwrap();
    // The warehouse's top-left corner is unknown (grey in its picture).
    let error = map_world("warehouse", grid, Pose::new(2.0, 1.0, 0.0), Point2::new(1.5, 13.5), None, 1, 0)
        .unwrap_err();
    assert!(matches!(error, MapWorldError::NoPath { reason: PlanError::Unknown(..), .. }), "{error}");
}

#[test]
fn the_binary_runs_on_a_map_file_deterministically_with_the_scenarios_json() {
    let args = [
        "sim",
        "--map",
        "maps/fig7-d.json",
        "--start",
        "2.5,2.5",
        "--goal",
        "42.5,36.5",
        "--walkers",
        "3",
        "--seed",
        "4",
        "--json",
    ];
    let first = fusion_nav(&args);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    assert_eq!(first.stdout, fusion_nav(&args).stdout, "a seed gives the same run");
    let on_map: Value = serde_json::from_slice(&first.stdout).unwrap();
    let scenario = fusion_nav(&["sim", "--scenario", "head-on", "--json"]);
    let scenario: Value = serde_json::from_slice(&scenario.stdout).unwrap();
    for key in scenario.as_object().unwrap().keys() {
        assert!(on_map.get(key).is_some(), "`{key}` missing from {on_map}");
    }
    assert_eq!(on_map["scenario"], "fig7-d");
    assert_eq!(on_map["walkers"], 3);
    assert!(on_map["walkers_placed"].as_u64().unwrap() <= 3);

    // Another seed places other walkers.
    let mut other = args;
    other[10] = "5";
    assert_ne!(fusion_nav(&other).stdout, first.stdout);
}

#[test]
fn the_binary_names_what_is_wrong_with_a_map_run() {
    let outside = fusion_nav(&["sim", "--map", "maps/fig7-d.json", "--start", "1.5,1.5", "--goal", "99,1"]);
    assert!(!outside.status.success());
    let stderr = String::from_utf8_lossy(&outside.stderr);
    assert!(
        stderr.contains("fig7-d.json") && stderr.contains("goal (99.000, 1.000) is outside the map"),
        "{stderr}"
    );
    let no_goal = fusion_nav(&["sim", "--map", "maps/fig7-d.json", "--start", "1.5,1.5"]);
    assert!(!no_goal.status.success());
    assert!(String::from_utf8_lossy(&no_goal.stderr).contains("--goal"));
    let both = fusion_nav(&[
        "sim",
        "--map",
        "maps/fig7-d.json",
        "--scenario",
        "head-on",
        "--start",
        "1,1",
        "--goal",
        "2,2",
    ]);
    assert!(!both.status.success());
    let bad = fusion_nav(&["sim", "--map", "maps/fig7-d.json", "--start", "1,x", "--goal", "2,2"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("`x` is not a number"));
}

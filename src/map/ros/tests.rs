//! Tests of the ROS map loader: thresholds, modes, field checks and the YAML shape check.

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
    let far = good.replace("resolution: 0.05", "resolution: 100.0").replace("[0.0, 0.0", "[999000.0, 0.0");
    let pgm = [b"P5 1000 1 255\n".as_slice(), &[254u8; 1000]].concat();
    let err = parse_ros(&far, &pgm, "m.yaml").unwrap_err().to_string();
    assert!(err.contains("field `resolution`") && err.contains("beyond the ±1000000 m"), "{err}");
}

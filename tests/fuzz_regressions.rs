//! Inputs that fuzzing (`fuzz/`, see `docs/hardening.md`) found to panic a loader, each
//! now an error naming the file and the problem. The crashing inputs are committed under
//! `fuzz/regressions/<target>/`.

use fusion_nav::map;

const YAML: &str = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n\
                    occupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// A 3 x 1 palette PNG whose PLTE chunk holds `palette` (written by the png encoder as is).
fn palette_png(palette: Vec<u8>) -> Vec<u8> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, 3, 1);
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(palette);
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&[0, 1, 0]).unwrap();
    writer.finish().unwrap();
    out
}

#[test]
fn png_palette_of_a_partial_entry_is_an_error_not_a_panic() {
    // The fuzzer's input (target `png`, `plte-not-a-multiple-of-3.png`) has a 104-byte
    // PLTE, 34 entries and 2 bytes over, and panicked png 0.18 while expanding it. Fuzz
    // builds skip png's CRC checks, so the same palette is committed with valid CRCs.
    let found = include_bytes!("../fuzz/regressions/png/plte-104-bytes-valid-crc.png");
    let err = map::parse_ros(YAML, found, "fuzz.png").unwrap_err().to_string();
    assert!(err.starts_with("fuzz.png (image): PNG: the palette (PLTE) has 104 bytes"), "{err}");
    let original = include_bytes!("../fuzz/regressions/png/plte-not-a-multiple-of-3.png");
    assert!(map::parse_ros(YAML, original, "fuzz.png").is_err());
    // The same with a palette of one entry and one byte.
    let err = map::parse_ros(YAML, &palette_png(vec![0, 0, 0, 255]), "p.png").unwrap_err().to_string();
    assert!(err.contains("the palette (PLTE) has 4 bytes, not a whole number of RGB entries"), "{err}");
    // Whole entries still load.
    let grid = map::parse_ros(YAML, &palette_png(vec![0, 0, 0, 255, 255, 255]), "p.png").unwrap();
    assert_eq!(grid.width(), 3);
}

#[test]
fn json_grid_resolution_of_many_digits_reloads_bit_for_bit() {
    // Found by the `json_grid` target: without serde_json's `float_roundtrip`, 82 digits
    // parsed to 1.1666666666666663 and the written shortest form to 1.1666666666666665,
    // so a stored grid did not reload to the same resolution.
    let found = include_str!("../fuzz/regressions/json_grid/resolution-82-digits.json");
    let grid = map::parse_json_grid(found, "fuzz.json").unwrap();
    assert_eq!(grid.resolution_m().to_bits(), 1.1666666666666667_f64.to_bits());
    let written = map::write_json_grid(&map::GridSpec::from_grid(&grid));
    assert_eq!(map::parse_json_grid(&written, "again.json").unwrap(), grid);
}

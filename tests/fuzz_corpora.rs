//! Replays every committed fuzz corpus file (`fuzz/corpus/<target>/`) through the same
//! checks the cargo-fuzz targets run, on the stable toolchain: no input panics a loader,
//! and a grid that loads stays within the limits and survives its own encoding.

use std::path::{Path, PathBuf};

#[path = "../fuzz/src/targets.rs"]
mod targets;

/// The files of `fuzz/corpus/<target>`, sorted (none when the folder is missing).
fn inputs(target: &str) -> Vec<PathBuf> {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&folder) {
        Ok(entries) => entries.map(|e| e.expect("a corpus entry").path()).filter(|p| p.is_file()).collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    files
}

/// Runs `check` on every corpus file of `target`, naming the file that panics.
fn replay(target: &str, check: fn(&[u8])) -> usize {
    let files = inputs(target);
    for path in &files {
        let data = std::fs::read(path).expect("a readable corpus file");
        if std::panic::catch_unwind(|| check(&data)).is_err() {
            panic!("{} panics the {target} checks", path.display());
        }
    }
    files.len()
}

#[test]
fn every_corpus_file_replays_without_a_panic() {
    let mut total = 0;
    for &(target, check) in targets::TARGETS {
        let n = replay(target, check);
        assert!(n >= 5, "fuzz/corpus/{target} holds {n} files; the committed corpus has at least 5");
        total += n;
    }
    assert!(total >= 100, "only {total} corpus files replayed");
}

//! The checks the fuzz targets run, one function per target. They live in `targets.rs`
//! so that the stable replay test `tests/fuzz_corpora.rs` can include the same file.

mod targets;

pub use targets::*;

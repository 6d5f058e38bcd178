//! Map loading errors: each names the file, line or field at fault.

use std::path::PathBuf;

use super::grid::GridError;

/// Why a map could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A line of a text format is malformed.
    #[error("{file}: line {line}: {message}")]
    Line {
        /// The file (or a description such as "uploaded .map").
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A field of a structured format (YAML, JSON) is missing or invalid.
    #[error("{file}: field `{field}`: {message}")]
    Field {
        /// The file.
        file: String,
        /// The field's name or path.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An image (PGM, PNG) is malformed.
    #[error("{file}: {message}")]
    Image {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The file's extension or content names no supported format.
    #[error("{file}: unsupported map format ({message})")]
    UnsupportedFormat {
        /// The file.
        file: String,
        /// What was found.
        message: String,
    },
    /// The map has more cells than the caller allows.
    #[error("{file}: {message}")]
    TooLarge {
        /// The file.
        file: String,
        /// The size found and the limit.
        message: String,
    },
    /// The decoded parts do not make a grid.
    #[error("{file}: {source}")]
    Grid {
        /// The file.
        file: String,
        /// What is wrong.
        #[source]
        source: GridError,
    },
}

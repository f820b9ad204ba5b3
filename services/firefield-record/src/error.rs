//! [`RecordError`]: every failure of the recorder, one line naming the file or key.

use std::path::PathBuf;

/// What went wrong, with the file (or key expression) it concerns.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output file could not be created or its header written.
    #[error("cannot create {}: {reason}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// Why, on one line.
        reason: String,
    },
    /// Writing a record, flushing a chunk or finishing the file failed.
    #[error("cannot write {}: {reason}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why, on one line.
        reason: String,
    },
    /// The input file could not be opened or read at all.
    #[error("cannot read {}: {reason}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why, on one line.
        reason: String,
    },
    /// The Zenoh subscriber could not be declared.
    #[error("cannot subscribe {key}: {reason}")]
    Subscribe {
        /// The key expression.
        key: String,
        /// Why, on one line.
        reason: String,
    },
    /// The writer thread ended without reporting (it panicked).
    #[error("the recorder writing {} stopped abnormally", path.display())]
    Aborted {
        /// The file.
        path: PathBuf,
    },
}

/// `e` on one line (Zenoh and I/O errors may span several).
pub(crate) fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

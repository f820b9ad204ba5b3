//! [`IoError`]: a format error or an OS error, tied to the file it happened on.

use std::path::{Path, PathBuf};

use crate::camera_info::CameraInfoError;
use crate::image::ImageError;
use crate::npy::NpyError;
use crate::ply::PlyError;

/// An error reading or writing a file, displayed as `{path}: {what went wrong}`.
///
/// The inner error is part of the message, so it is deliberately not also returned by
/// [`std::error::Error::source`] (an `anyhow` chain would print it twice); take it from the
/// variant instead.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{}: cannot read: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: cannot write: {error}", path.display())]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: {error}", path.display())]
    Ply { path: PathBuf, error: PlyError },
    #[error("{}: {error}", path.display())]
    Npy { path: PathBuf, error: NpyError },
    #[error("{}: {error}", path.display())]
    CameraInfo {
        path: PathBuf,
        error: CameraInfoError,
    },
    #[error("{}: {error}", path.display())]
    Image { path: PathBuf, error: ImageError },
}

impl IoError {
    /// The file the error happened on.
    #[must_use]
    pub fn path(&self) -> &Path {
        match self {
            Self::Read { path, .. }
            | Self::Write { path, .. }
            | Self::Ply { path, .. }
            | Self::Npy { path, .. }
            | Self::CameraInfo { path, .. }
            | Self::Image { path, .. } => path,
        }
    }
}

/// Reads a whole file.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    std::fs::read(path).map_err(|error| IoError::Read {
        path: path.to_path_buf(),
        error,
    })
}

/// Writes a whole file, replacing it.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    std::fs::write(path, bytes).map_err(|error| IoError::Write {
        path: path.to_path_buf(),
        error,
    })
}

//! Reading and writing the command's files, each error naming the file.

use std::path::Path;

use anyhow::{Context, Result, bail};
use firefield_io::{NpyArray, NpyData, NpyElement, PlyCloud};

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
const NPY_MAGIC: &[u8] = b"\x93NUMPY";

/// What a file holds, from its first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Ply,
    Png,
    Npy,
}

pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))
}

/// Reads a file and tells PLY, PNG and NPY apart by their magic bytes.
pub fn read_sniffed(path: &Path, allowed: &[Kind]) -> Result<(Kind, Vec<u8>)> {
    let bytes = read(path)?;
    let kind = if bytes.starts_with(b"ply") {
        Some(Kind::Ply)
    } else if bytes.starts_with(PNG_SIGNATURE) {
        Some(Kind::Png)
    } else if bytes.starts_with(NPY_MAGIC) {
        Some(Kind::Npy)
    } else {
        None
    };
    match kind {
        Some(k) if allowed.contains(&k) => Ok((k, bytes)),
        _ => {
            let names: Vec<&str> = allowed
                .iter()
                .map(|k| match k {
                    Kind::Ply => "a PLY cloud",
                    Kind::Png => "a 16-bit PNG",
                    Kind::Npy => "a NumPy .npy array",
                })
                .collect();
            bail!("{}: not {}", path.display(), names.join(" or "))
        }
    }
}

pub fn read_ply(path: &Path) -> Result<PlyCloud> {
    Ok(firefield_io::read_ply(path)?)
}

pub fn parse_ply(path: &Path, bytes: &[u8]) -> Result<PlyCloud> {
    firefield_io::parse_ply(bytes).with_context(|| path.display().to_string())
}

/// A 2-D array of numbers as `(rows, cols, values)`.
pub fn read_grid_npy(path: &Path) -> Result<(usize, usize, NpyArray)> {
    let array = firefield_io::read_npy(path)?;
    let [rows, cols] = array.shape[..] else {
        bail!(
            "{}: expected a 2-D array, found shape {:?}",
            path.display(),
            array.shape
        );
    };
    if matches!(array.data, NpyData::Bool(_)) {
        bail!("{}: expected numbers, found booleans", path.display());
    }
    Ok((rows, cols, array))
}

pub fn write_npy<T: NpyElement>(path: &Path, shape: &[usize], data: &[T]) -> Result<()> {
    Ok(firefield_io::write_npy(path, shape, data)?)
}

pub fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path)
        .with_context(|| format!("{}: cannot create directory", path.display()))
}

pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("{}: cannot write", path.display()))
}

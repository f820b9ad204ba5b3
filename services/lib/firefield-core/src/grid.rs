//! Grid geometry (docs/method.md, "Grid conventions"): `origin` is the map position of the outer
//! corner of cell (0, 0); cell `(row, col)` covers `x ∈ [origin_x + col·res, origin_x +
//! (col+1)·res)` and likewise `y` with `row`; rows go up in `y`; data is row-major.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// Largest grid accepted, in cells (5000 × 5000: a 500 m map at 0.1 m). Guards every
/// allocation made from a size that came from outside: the field and the planner keep a few
/// dozen bytes per cell.
pub const MAX_CELLS: usize = 25_000_000;

/// Why a grid specification is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("grid resolution must be a positive finite number of metres, got {0}")]
    BadResolution(f64),
    #[error("grid size must be a positive finite number of metres, got {0}")]
    BadSize(f64),
    #[error("grid origin must be finite, got ({0}, {1})")]
    BadOrigin(f64, f64),
    #[error("grid of {width} × {height} cells is empty")]
    Empty { width: usize, height: usize },
    #[error("grid of {width} × {height} cells is larger than the limit of {MAX_CELLS} cells")]
    TooLarge { width: usize, height: usize },
    #[error("grid data has {len} cells, expected {width} × {height}")]
    DataLength {
        len: usize,
        width: usize,
        height: usize,
    },
}

/// The geometry of a grid: its size in cells, cell size and origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    width: usize,
    height: usize,
    resolution_m: f64,
    origin_x_m: f64,
    origin_y_m: f64,
}

/// A cell index `(row, col)`.
pub type Cell = (usize, usize);

impl GridSpec {
    /// A grid of `width × height` cells of `resolution_m`, its cell (0, 0) corner at the origin.
    pub fn new(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_x_m: f64,
        origin_y_m: f64,
    ) -> Result<Self, GridError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::BadResolution(resolution_m));
        }
        if !(origin_x_m.is_finite() && origin_y_m.is_finite()) {
            return Err(GridError::BadOrigin(origin_x_m, origin_y_m));
        }
        if width == 0 || height == 0 {
            return Err(GridError::Empty { width, height });
        }
        if width.checked_mul(height).is_none_or(|n| n > MAX_CELLS) {
            return Err(GridError::TooLarge { width, height });
        }
        Ok(Self {
            width,
            height,
            resolution_m,
            origin_x_m,
            origin_y_m,
        })
    }

    /// A square map `size_m` across at `resolution_m` (`round(size / res)` cells a side), with
    /// its corner at `origin`, or centred on (0, 0) when no origin is given.
    pub fn square(
        size_m: f64,
        resolution_m: f64,
        origin: Option<Point2<f64>>,
    ) -> Result<Self, GridError> {
        if !(size_m.is_finite() && size_m > 0.0) {
            return Err(GridError::BadSize(size_m));
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::BadResolution(resolution_m));
        }
        let cells = (size_m / resolution_m).round();
        if cells < 1.0 {
            return Err(GridError::Empty {
                width: 0,
                height: 0,
            });
        }
        if cells * cells > MAX_CELLS as f64 {
            let n = cells.min(1e12) as usize;
            return Err(GridError::TooLarge {
                width: n,
                height: n,
            });
        }
        let n = cells as usize;
        let origin = origin.unwrap_or(Point2::new(-size_m / 2.0, -size_m / 2.0));
        Self::new(n, n, resolution_m, origin.x, origin.y)
    }

    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Never true: a spec has at least one cell. Present for clippy's `len_without_is_empty`.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    #[must_use]
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    #[must_use]
    pub fn origin_x_m(&self) -> f64 {
        self.origin_x_m
    }

    #[must_use]
    pub fn origin_y_m(&self) -> f64 {
        self.origin_y_m
    }

    /// The cell containing map point `(x, y)`, or `None` outside the grid (or not finite).
    #[must_use]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<Cell> {
        let col = (x_m - self.origin_x_m) / self.resolution_m;
        let row = (y_m - self.origin_y_m) / self.resolution_m;
        // For a quotient q ≥ 0, floor(q) ≥ 0 and floor(q) < n (an integer) exactly when q ≥ 0
        // and q < n, and floor(q) is the truncation `q as usize`, which costs no call to
        // `floor` (without SSE4.1 it is a library call, on the hot path of every LiDAR point).
        // NaN fails the comparisons.
        if col >= 0.0 && row >= 0.0 && col < self.width as f64 && row < self.height as f64 {
            Some((row as usize, col as usize))
        } else {
            None
        }
    }

    /// Map coordinates of the centre of cell `(row, col)`.
    #[must_use]
    pub fn centre(&self, (row, col): Cell) -> Point2<f64> {
        Point2::new(
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Row-major index of a cell.
    #[must_use]
    pub fn index(&self, (row, col): Cell) -> usize {
        row * self.width + col
    }

    /// The cell of a row-major index.
    #[must_use]
    pub fn cell(&self, index: usize) -> Cell {
        (index / self.width, index % self.width)
    }

    /// Whether two specs describe the same cells (same size, resolution and origin).
    #[must_use]
    pub fn same_geometry(&self, other: &Self) -> bool {
        self == other
    }

    /// Checks that `len` values fit this grid.
    pub fn check_len(&self, len: usize) -> Result<(), GridError> {
        if len == self.len() {
            Ok(())
        } else {
            Err(GridError::DataLength {
                len,
                width: self.width,
                height: self.height,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_map_is_centred_on_the_origin() {
        let g = GridSpec::square(20.0, 0.1, None).unwrap();
        assert_eq!((g.width(), g.height()), (200, 200));
        assert_eq!((g.origin_x_m(), g.origin_y_m()), (-10.0, -10.0));
        assert_eq!(g.cell_of(0.0, 0.0), Some((100, 100)));
        assert_eq!(g.cell_of(-10.0, -10.0), Some((0, 0)));
        assert_eq!(g.cell_of(10.0, 0.0), None);
        assert_eq!(g.cell_of(f64::NAN, 0.0), None);
        // Rows go up in y.
        assert_eq!(g.cell_of(-9.95, 9.95), Some((199, 0)));
        let c = g.centre((199, 0));
        assert!((c.x + 9.95).abs() < 1e-12 && (c.y - 9.95).abs() < 1e-12);
    }

    #[test]
    fn the_conformance_robot_lands_in_its_cell() {
        let g = GridSpec::square(20.0, 0.1, Some(Point2::new(-10.0, -10.0))).unwrap();
        assert_eq!(
            g.cell_of(-7.852_593_326_197_369, -8.688_338_736_708_477),
            Some((13, 21))
        );
    }

    #[test]
    fn bad_specs_are_refused() {
        assert!(GridSpec::square(20.0, 0.0, None).is_err());
        assert!(GridSpec::square(20.0, f64::NAN, None).is_err());
        assert!(GridSpec::square(-1.0, 0.1, None).is_err());
        assert!(GridSpec::square(1e9, 0.001, None).is_err());
        assert!(GridSpec::square(0.01, 0.1, None).is_err());
        assert!(GridSpec::new(10, 10, 0.1, f64::INFINITY, 0.0).is_err());
        assert!(GridSpec::new(usize::MAX, 2, 0.1, 0.0, 0.0).is_err());
    }

    #[test]
    fn index_and_cell_are_inverse() {
        let g = GridSpec::new(7, 5, 0.5, 1.0, 2.0).unwrap();
        for i in 0..g.len() {
            assert_eq!(g.index(g.cell(i)), i);
        }
    }
}

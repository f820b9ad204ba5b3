//! `field/occupancy_update` and `field/heat_flux_update`: the changed window of a grid, sent
//! instead of the full grid when it is much smaller (as Nav2's `costmap_updates`).

use serde::{Deserialize, Serialize};

use super::grid::{GridEncoding, GridSpec};
use super::impl_stamped;
use crate::ProtoError;
use crate::lenient;
use crate::validate::{self, Limits, Validate};

/// A rectangle of cells of a grid: columns `col .. col + width`, rows `row .. row + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Window {
    /// First column.
    pub col: u32,
    /// First row.
    pub row: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl Window {
    /// `width × height`.
    #[must_use]
    pub fn cells(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// Non-empty, and inside a `grid_width × grid_height` grid.
    #[must_use]
    pub fn fits(&self, grid_width: u32, grid_height: u32) -> bool {
        self.width > 0
            && self.height > 0
            && u64::from(self.col) + u64::from(self.width) <= u64::from(grid_width)
            && u64::from(self.row) + u64::from(self.height) <= u64::from(grid_height)
    }
}

/// The bounding window of cells found row by row, in increasing rows: each row adds the span
/// of its changed columns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WindowBounds(Option<(usize, usize, usize, usize)>);

impl WindowBounds {
    /// Row `row` has changed cells in columns `first ..= last`; rows come in increasing order.
    pub fn add_row(&mut self, row: usize, first: usize, last: usize) {
        self.0 = Some(match self.0 {
            None => (row, row, first, last),
            Some((r0, _, c0, c1)) => (r0, row, c0.min(first), c1.max(last)),
        });
    }

    /// The window, `None` when no row was added (or it would not fit in `u32`s).
    #[must_use]
    pub fn window(self) -> Option<Window> {
        let (r0, r1, c0, c1) = self.0?;
        Some(Window {
            col: u32::try_from(c0).ok()?,
            row: u32::try_from(r0).ok()?,
            width: u32::try_from(c1 - c0 + 1).ok()?,
            height: u32::try_from(r1 - r0 + 1).ok()?,
        })
    }
}

/// The cells of one window of a grid, to apply on top of the full grid state stamped
/// `base_stamp_ns` (the grid published last, in full or assembled from updates). The result
/// is the grid stamped `stamp_ns`; its other cells are the base's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridUpdate {
    /// See [`super::Header::stamp_ns`]: the stamp of the grid this update gives.
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Columns of the full grid.
    pub width: u32,
    /// Rows of the full grid.
    pub height: u32,
    /// Cell side, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub resolution_m: f64,
    /// Map x of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_x_m: f64,
    /// Map y of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_y_m: f64,
    /// How `data` holds the cells (that of the full grid).
    pub encoding: GridEncoding,
    /// `stamp_ns` of the full grid state this update applies on top of.
    pub base_stamp_ns: u64,
    /// First column of the window.
    pub col: u32,
    /// First row of the window.
    pub row: u32,
    /// Columns of the window.
    pub window_width: u32,
    /// Rows of the window.
    pub window_height: u32,
    /// The window's cells, row-major, rows going up in y; a CBOR byte string.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl GridUpdate {
    /// The full grid's geometry.
    #[must_use]
    pub fn spec(&self) -> GridSpec {
        GridSpec {
            width: self.width,
            height: self.height,
            resolution_m: self.resolution_m,
            origin_x_m: self.origin_x_m,
            origin_y_m: self.origin_y_m,
        }
    }

    /// The window.
    #[must_use]
    pub fn window(&self) -> Window {
        Window {
            col: self.col,
            row: self.row,
            width: self.window_width,
            height: self.window_height,
        }
    }

    /// Checks the geometry, the window and the data length against `max_cells`.
    pub fn check_layout(&self, max_cells: u64) -> Result<(), ProtoError> {
        self.spec().check(max_cells)?;
        let window = self.window();
        let cells = validate::dims("grid window", window.width, window.height, max_cells)?;
        if !window.fits(self.width, self.height) {
            return Err(ProtoError::Invalid {
                field: "col".to_owned(),
                reason: format!(
                    "window of {} × {} cells at column {}, row {} is outside the {} × {} grid",
                    window.width, window.height, window.col, window.row, self.width, self.height
                ),
            });
        }
        validate::data_len(
            "grid update",
            self.data.len(),
            cells,
            self.encoding.cell_bytes(),
            || format!("{} × {} {}", window.width, window.height, self.encoding),
        )
    }
}

impl Validate for GridUpdate {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        self.check_layout(limits.max_cells)?;
        match self.encoding {
            GridEncoding::OccupancyU8 => Ok(()),
            GridEncoding::F32Le => validate::f32_le_finite("data", &self.data),
        }
    }
}

impl_stamped!(GridUpdate);

//! The field node's wire grids, kept up to date in place: an update converts and compares only
//! the cells the field says may have changed ([`Changed`]) and reports the window of those
//! whose bytes did, so that a change far from the fires costs what it changes, not the map.

use std::fmt;
use std::sync::{Arc, PoisonError, RwLock, RwLockReadGuard};

use firefield_core::incremental::{CellWindow, Changed};
use firefield_proto::ProtoError;
use firefield_proto::msg::{self, Grid, GridEncoding, Header, Window, WindowBounds};

/// A wire grid the field node patches in place at each update, shared with whoever publishes
/// it (the field service answers late joiners from it). Read it briefly: the node's next update
/// waits for the readers; take a [`SharedGrid::snapshot`] to keep one state.
#[derive(Clone)]
pub struct SharedGrid(Arc<RwLock<Grid>>);

impl SharedGrid {
    fn new(grid: Grid) -> Self {
        Self(Arc::new(RwLock::new(grid)))
    }

    /// The current grid. A panic of another holder does not leave a grid half written (the
    /// node writes only whole cells), so a poisoned lock is read as it is.
    pub fn read(&self) -> RwLockReadGuard<'_, Grid> {
        self.0.read().unwrap_or_else(PoisonError::into_inner)
    }

    /// A copy of the current grid.
    #[must_use]
    pub fn snapshot(&self) -> Grid {
        self.read().clone()
    }
}

impl PartialEq for SharedGrid {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || *self.read() == *other.read()
    }
}

impl fmt::Debug for SharedGrid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let grid = self.read();
        f.debug_struct("SharedGrid")
            .field("stamp_ns", &grid.stamp_ns)
            .field("width", &grid.width)
            .field("height", &grid.height)
            .field("encoding", &grid.encoding)
            .finish_non_exhaustive()
    }
}

/// A grid the field node publishes: the grid, and the window of the cells whose bytes changed
/// since its last output (exactly their bounding box; `None`: the whole grid is new).
#[derive(Debug, Clone, PartialEq)]
pub struct GridChange {
    /// Patched in place by the node's next update: snapshot it to keep this state.
    pub grid: SharedGrid,
    pub changed: Option<Window>,
}

impl GridChange {
    /// A copy of the grid as it is now.
    #[must_use]
    pub fn snapshot(&self) -> Grid {
        self.grid.snapshot()
    }
}

/// One wire grid of the node: none before the first update.
#[derive(Debug, Default)]
pub(crate) struct WireGrid {
    grid: Option<SharedGrid>,
}

impl WireGrid {
    /// Forgets the grid: the next update builds it in full (after a failed update, whose
    /// changes the grid missed).
    pub(crate) fn reset(&mut self) {
        self.grid = None;
    }

    /// Brings the grid to `values` (row-major, the cells of `spec`) in `encoding`, looking only
    /// at the cells of `changed` (every other cell must hold the value it had at the last
    /// update); the change, stamped with `header`, when some cell's bytes changed.
    pub(crate) fn update(
        &mut self,
        header: &Header,
        spec: msg::GridSpec,
        encoding: GridEncoding,
        values: &[f32],
        changed: Changed,
    ) -> Result<Option<GridChange>, ProtoError> {
        match encoding {
            GridEncoding::OccupancyU8 => self.update_with(
                header,
                (spec, encoding),
                values,
                changed,
                || Grid::occupancy_from_f32(header.clone(), spec, values),
                |o| [msg::occupancy_byte(o)],
            ),
            GridEncoding::F32Le => {
                let (width, height) = (spec.width as usize, spec.height as usize);
                if let Some(window) = window_of(changed, width, height) {
                    check_finite(values, width, window)?;
                }
                self.update_with(
                    header,
                    (spec, encoding),
                    values,
                    changed,
                    || Grid::heat_flux_from_f32(header.clone(), spec, values),
                    f32::to_le_bytes,
                )
            }
        }
    }

    /// [`WireGrid::update`] of a mask: an `occupancy_u8` grid, lethal (254) where `mask` is set
    /// and free (0) elsewhere (the obstacle grid).
    pub(crate) fn update_mask(
        &mut self,
        header: &Header,
        spec: msg::GridSpec,
        mask: &[bool],
        changed: Changed,
    ) -> Result<Option<GridChange>, ProtoError> {
        let byte = |set: bool| if set { msg::OCCUPANCY_LETHAL } else { 0 };
        self.update_with(
            header,
            (spec, GridEncoding::OccupancyU8),
            mask,
            changed,
            || {
                Grid::occupancy_from_u8(
                    header.clone(),
                    spec,
                    mask.iter().map(|&m| byte(m)).collect(),
                )
            },
            |m| [byte(m)],
        )
    }

    fn update_with<T: Copy, const N: usize>(
        &mut self,
        header: &Header,
        (spec, encoding): (msg::GridSpec, GridEncoding),
        values: &[T],
        changed: Changed,
        full: impl FnOnce() -> Result<Grid, ProtoError>,
        bytes: impl Fn(T) -> [u8; N],
    ) -> Result<Option<GridChange>, ProtoError> {
        let (width, height) = (spec.width as usize, spec.height as usize);
        let fits = |grid: &Grid| {
            grid.spec() == spec && grid.encoding == encoding && values.len() == width * height
        };
        let Some(shared) = self.grid.as_ref().filter(|g| fits(&g.read())) else {
            let grid = SharedGrid::new(full()?);
            self.grid = Some(grid.clone());
            return Ok(Some(GridChange {
                grid,
                changed: None,
            }));
        };
        let Some(window) = window_of(changed, width, height) else {
            return Ok(None);
        };
        let mut grid = shared.0.write().unwrap_or_else(PoisonError::into_inner);
        let Some(window) = patch(&mut grid.data, width, window, values, bytes) else {
            return Ok(None);
        };
        grid.stamp_ns = header.stamp_ns;
        grid.frame_id.clone_from(&header.frame_id);
        grid.robot_id.clone_from(&header.robot_id);
        drop(grid);
        Ok(Some(GridChange {
            grid: shared.clone(),
            changed: Some(window),
        }))
    }
}

/// The cells of `changed` on a `width × height` grid (`None`: nothing changed).
fn window_of(changed: Changed, width: usize, height: usize) -> Option<CellWindow> {
    match changed {
        Changed::Nothing => None,
        Changed::Everything => Some(CellWindow {
            row_start: 0,
            row_end: height,
            col_start: 0,
            col_end: width,
        }),
        Changed::Window(w) => Some(CellWindow {
            row_start: w.row_start.min(height),
            row_end: w.row_end.min(height),
            col_start: w.col_start.min(width),
            col_end: w.col_end.min(width),
        }),
    }
}

/// Every value of `window` finite, as [`Grid::heat_flux_from_f32`] requires (checked before
/// anything is written, so that a refused update leaves the grid as it was).
fn check_finite(values: &[f32], width: usize, window: CellWindow) -> Result<(), ProtoError> {
    for row in window.row_start..window.row_end {
        let start = row * width + window.col_start;
        let cells = values
            .get(start..row * width + window.col_end)
            .unwrap_or(&[]);
        // A fold that vectorises; the position only once something is wrong.
        if cells.iter().fold(true, |all, q| all & q.is_finite()) {
            continue;
        }
        if let Some(k) = cells.iter().position(|q| !q.is_finite()) {
            let value = cells.get(k).copied().unwrap_or(f32::NAN);
            return Err(ProtoError::NotFinite {
                field: format!("heat_flux_w_m2[{}]", start + k),
                value: f64::from(value),
            });
        }
    }
    Ok(())
}

/// Writes the `N` bytes of each value of `window` into `data` (row-major, `width` cells a row)
/// where they differ; the bounding box of the cells written. Row by row: the row's bytes are
/// built apart and compared at once (most rows of a large window are unchanged), the cells
/// looked at one by one only in a row that differs.
fn patch<T: Copy, const N: usize>(
    data: &mut [u8],
    width: usize,
    window: CellWindow,
    values: &[T],
    bytes: impl Fn(T) -> [u8; N],
) -> Option<Window> {
    let mut found = WindowBounds::default();
    let mut row_bytes: Vec<u8> = Vec::new();
    for row in window.row_start..window.row_end {
        let (start, end) = (row * width + window.col_start, row * width + window.col_end);
        let (Some(values), Some(cells)) =
            (values.get(start..end), data.get_mut(start * N..end * N))
        else {
            continue;
        };
        // Written in place (a loop that vectorises), not pushed.
        row_bytes.resize(values.len() * N, 0);
        for (out, &value) in row_bytes.chunks_exact_mut(N).zip(values) {
            out.copy_from_slice(&bytes(value));
        }
        if *cells == row_bytes[..] {
            continue;
        }
        let differs = |(a, b): (&[u8], &[u8])| a != b;
        let pairs = || cells.chunks_exact(N).zip(row_bytes.chunks_exact(N));
        let first = pairs().position(differs).unwrap_or(0);
        let last = pairs().rposition(differs).unwrap_or(first);
        cells.copy_from_slice(&row_bytes);
        found.add_row(row, window.col_start + first, window.col_start + last);
    }
    found.window()
}

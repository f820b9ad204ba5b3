//! Windowed grid updates (issue 6, as Nav2's `costmap` + `costmap_updates`): a grid whose
//! change fits a small window goes out as a [`GridUpdate`] of that window on
//! `field/occupancy_update` / `field/heat_flux_update`, and subscribers assemble the full grid.
//! The full-grid keys keep carrying full [`Grid`]s: the first one, every one whose change is
//! not small, and the periodic republish (which resynchronises a subscriber that missed an
//! update); their late-joiner answer is always the current full grid. Between two republishes
//! in full, a large grid's heartbeat ([`WindowEncoder::heartbeat`]) on the update key tells a
//! subscriber whether it holds the current grid.
//!
//! - [`GridEncoder`] (the publisher's side): full or update, for each new grid.
//! - [`GridAssembler`] (a subscriber's side): the current full grid, from full grids and the
//!   updates that apply on top of it.
//!
//! Pure: no Zenoh, no clock.
//!
//! ```
//! use firefield_proto::msg::{Grid, GridSpec, Header};
//! use firefield_proto::updates::{Encoded, GridAssembler, GridEncoder};
//! use firefield_proto::RobotId;
//! let spot = RobotId::new("spot1")?;
//! let spec = GridSpec { width: 1024, height: 1024, resolution_m: 0.1, origin_x_m: 0.0, origin_y_m: 0.0 };
//! let mut cells = vec![0_u8; 1024 * 1024];
//! let first = Grid::occupancy_from_u8(Header::map(1, &spot), spec, cells.clone())?;
//! cells[5000] = 254;
//! let second = Grid::occupancy_from_u8(Header::map(2, &spot), spec, cells)?;
//!
//! let mut encoder = GridEncoder::default();
//! assert!(matches!(encoder.encode(first.clone()), Encoded::Full));
//! let Encoded::Update(update) = encoder.encode(second.clone()) else { panic!("one cell changed") };
//! assert_eq!((update.window_width, update.window_height), (1, 1));
//!
//! let mut assembler = GridAssembler::default();
//! assembler.apply_full(first);
//! assert_eq!(assembler.apply_update(&update)?, &second);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::msg::{Grid, GridUpdate, Window, WindowBounds};

/// A grid smaller than this (bytes of `data`) always goes out in full: the paper's 200 × 200
/// grids (40 kB of occupancy, 160 kB of heat flux) never take the update path.
pub const WINDOW_MIN_BYTES: usize = 256 * 1024;

/// The bounding window of the cells whose bytes differ between `prev` and `next`; `None` when
/// none does, or when the two grids differ in geometry or encoding (no window then: the whole
/// grid is new).
#[must_use]
pub fn changed_window(prev: &Grid, next: &Grid) -> Option<Window> {
    if prev.spec() != next.spec() || prev.encoding != next.encoding {
        return None;
    }
    let cell_bytes = next.encoding.cell_bytes() as usize;
    let row_bytes = next.width as usize * cell_bytes;
    if row_bytes == 0 || prev.data.len() != next.data.len() {
        return None;
    }
    let rows = prev
        .data
        .chunks_exact(row_bytes)
        .zip(next.data.chunks_exact(row_bytes));
    let mut found = WindowBounds::default();
    for (r, (a, b)) in rows.enumerate() {
        if a == b {
            continue;
        }
        let cells = || a.chunks_exact(cell_bytes).zip(b.chunks_exact(cell_bytes));
        let first = cells().position(|(x, y)| x != y).unwrap_or(0);
        let last = cells().rposition(|(x, y)| x != y).unwrap_or(first);
        found.add_row(r, first, last);
    }
    found.window()
}

/// The update giving `next` from `prev` when it is worth sending: `next` is at least
/// [`WINDOW_MIN_BYTES`] and the changed window's bytes are less than half of `next`'s. `None`
/// when the full grid should go (or nothing changed: see [`changed_window`]).
#[must_use]
pub fn window_update(prev: &Grid, next: &Grid) -> Option<GridUpdate> {
    if next.data.len() < WINDOW_MIN_BYTES {
        return None;
    }
    let window = changed_window(prev, next)?;
    update_of_window(prev.stamp_ns, next, window)
}

/// The update of `window` of `next` on the grid stamped `base_stamp_ns`, when it is worth
/// sending (as [`window_update`] decides); `None` when the full grid should go, or the window
/// does not fit `next`. The caller vouches that every cell outside `window` is the base's.
#[must_use]
pub fn update_of_window(base_stamp_ns: u64, next: &Grid, window: Window) -> Option<GridUpdate> {
    if next.data.len() < WINDOW_MIN_BYTES || !window.fits(next.width, next.height) {
        return None;
    }
    let cell_bytes = next.encoding.cell_bytes() as usize;
    let window_bytes = window.cells() as usize * cell_bytes;
    if window_bytes.saturating_mul(2) >= next.data.len() {
        return None;
    }
    let row_bytes = next.width as usize * cell_bytes;
    let (c0, w) = (
        window.col as usize * cell_bytes,
        window.width as usize * cell_bytes,
    );
    let mut data = Vec::with_capacity(window_bytes);
    for r in window.row as usize..(window.row + window.height) as usize {
        data.extend_from_slice(next.data.get(r * row_bytes + c0..r * row_bytes + c0 + w)?);
    }
    Some(GridUpdate {
        stamp_ns: next.stamp_ns,
        frame_id: next.frame_id.clone(),
        robot_id: next.robot_id.clone(),
        width: next.width,
        height: next.height,
        resolution_m: next.resolution_m,
        origin_x_m: next.origin_x_m,
        origin_y_m: next.origin_y_m,
        encoding: next.encoding,
        base_stamp_ns,
        col: window.col,
        row: window.row,
        window_width: window.width,
        window_height: window.height,
        data,
    })
}

/// The update on `grid` itself that changes nothing: `base_stamp_ns` is its `stamp_ns`, and its
/// one cell, the first, holds the value it has. `None` for a grid too small for updates
/// ([`update_of_window`]). Sent only by a publisher sure that `grid`'s stamp names no other state
/// it sent ([`WindowEncoder::heartbeat`] checks).
#[must_use]
pub fn heartbeat_of(grid: &Grid) -> Option<GridUpdate> {
    let first_cell = Window {
        col: 0,
        row: 0,
        width: 1,
        height: 1,
    };
    update_of_window(grid.stamp_ns, grid, first_cell)
}

/// How [`GridEncoder::encode`] says to send a new grid.
#[derive(Debug, Clone, PartialEq)]
pub enum Encoded {
    /// The full grid ([`GridEncoder::last`]) on the grid's key.
    Full,
    /// This update on the update key; the full grid ([`GridEncoder::last`]) only becomes the
    /// late-joiner answer.
    Update(GridUpdate),
}

/// The publisher's side: keeps the last grid sent and decides, for each new one, whether an
/// update of its changed window goes instead of the full grid.
///
/// An update names its base by stamp, so a base must be the only state ever sent with its
/// stamp: an update goes only when the new grid's stamp is later than every stamp sent before,
/// and its base's was too. A grid whose stamp is not later goes in full, and so does the one
/// after it.
///
/// The decisions are [`WindowEncoder`]'s (one rule for every publisher), on the window found by
/// comparing each grid with the last.
#[derive(Debug, Clone, Default)]
pub struct GridEncoder {
    last: Option<Grid>,
    window: WindowEncoder,
}

/// The stamps sent, to tell whether a grid may be the base of an update.
#[derive(Debug, Clone, Copy, Default)]
struct Stamps {
    /// The last grid's stamp is later than every stamp sent before it.
    last_unique: bool,
    /// The latest stamp sent.
    max_stamp_ns: Option<u64>,
}

impl Stamps {
    /// Takes `stamp_ns` as sent; whether an update on the last grid may carry it (both it and
    /// the last stamp are later than every stamp sent before them).
    fn take(&mut self, stamp_ns: u64) -> bool {
        let unique = self.max_stamp_ns.is_none_or(|max| stamp_ns > max);
        let on_unique_base = unique && self.last_unique;
        self.max_stamp_ns = Some(self.max_stamp_ns.map_or(stamp_ns, |m| m.max(stamp_ns)));
        self.last_unique = unique;
        on_unique_base
    }
}

impl GridEncoder {
    /// Takes `next` as the grid sent and says how to send it.
    pub fn encode(&mut self, next: Grid) -> Encoded {
        // A grid too small for updates is not compared at all.
        let changed = match &self.last {
            Some(prev) if next.data.len() >= WINDOW_MIN_BYTES => changed_window(prev, &next),
            _ => None,
        };
        let encoded = self.window.encode(&next, changed);
        self.last = Some(next);
        encoded
    }

    /// The last grid taken: the current full grid.
    #[must_use]
    pub fn last(&self) -> Option<&Grid> {
        self.last.as_ref()
    }
}

/// The publisher's side when the producer keeps the full grid itself and knows which cells
/// changed (a grid patched in place): [`GridEncoder`]'s decisions, from the new grid and the
/// window of the cells that differ from the last grid given, without keeping or comparing any
/// grid. The work is the window's, not the grid's.
#[derive(Debug, Clone, Default)]
pub struct WindowEncoder {
    /// The last grid's stamp, geometry and encoding.
    last: Option<(u64, crate::msg::GridSpec, crate::msg::GridEncoding)>,
    stamps: Stamps,
}

impl WindowEncoder {
    /// Takes `next` as the grid sent and says how to send it. `changed` must hold every cell
    /// of `next` that differs from the last grid given (`None`: any may); the update sent is
    /// that window, so the exact bounding box of the changes gives [`GridEncoder`]'s updates.
    pub fn encode(&mut self, next: &Grid, changed: Option<Window>) -> Encoded {
        let may_update = self.stamps.take(next.stamp_ns);
        let update = match (self.last, changed) {
            (Some((base, spec, encoding)), Some(window))
                if may_update && spec == next.spec() && encoding == next.encoding =>
            {
                update_of_window(base, next, window)
            }
            _ => None,
        };
        self.last = Some((next.stamp_ns, next.spec(), next.encoding));
        update.map_or(Encoded::Full, Encoded::Update)
    }

    /// The heartbeat of `grid`, the last grid given, unchanged since: an update that changes
    /// nothing, on `grid` itself (its `base_stamp_ns` is its `stamp_ns`; its one cell, the first,
    /// holds the value it has). A publisher sends it instead of the full grid again to say
    /// "this is still the grid": a subscriber holding `grid` applies it and so knows its grid
    /// current, and one behind (it missed an update) refuses it and so knows it is behind,
    /// for the price of one cell. `None` when `grid` is not the last grid given, when its
    /// stamp may name another state too (it was not later than every stamp before it), or when
    /// updates are not worth it for it ([`update_of_window`]): then the full grid goes.
    #[must_use]
    pub fn heartbeat(&self, grid: &Grid) -> Option<GridUpdate> {
        let (stamp_ns, spec, encoding) = self.last?;
        let last = stamp_ns == grid.stamp_ns && spec == grid.spec() && encoding == grid.encoding;
        if !last || !self.stamps.last_unique {
            return None;
        }
        heartbeat_of(grid)
    }
}

/// Why [`GridAssembler::apply_update`] did not apply an update; the assembled grid is
/// unchanged, and the next full grid resynchronises.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AssembleError {
    /// No full grid yet to apply the update on.
    #[error("no full grid yet")]
    NoBase,
    /// The update applies on another state than the current grid (an update was missed).
    #[error(
        "update on the grid stamped {base_stamp_ns}, the current one is stamped {current_stamp_ns}"
    )]
    WrongBase {
        /// The update's `base_stamp_ns`.
        base_stamp_ns: u64,
        /// The current grid's `stamp_ns`.
        current_stamp_ns: u64,
    },
    /// The update is for a grid of another geometry, encoding, frame or robot.
    #[error("update for another grid: {0}")]
    OtherGrid(String),
    /// The window is outside the grid or its data does not fill it (an unvalidated update).
    #[error("window does not fit the grid or its data")]
    BadWindow,
}

/// A subscriber's side: the current full grid, from full grids and the updates on top.
#[derive(Debug, Clone, Default)]
pub struct GridAssembler {
    grid: Option<Grid>,
}

impl GridAssembler {
    /// The current full grid, if any.
    #[must_use]
    pub fn grid(&self) -> Option<&Grid> {
        self.grid.as_ref()
    }

    /// A full grid replaces whatever was assembled.
    pub fn apply_full(&mut self, grid: Grid) -> &Grid {
        self.grid.insert(grid)
    }

    /// Applies `update` on the current grid; refuses it, changing nothing, when there is no
    /// current grid, when the update's base is not the current grid, or when it is for a grid
    /// of another geometry, encoding, frame or robot.
    pub fn apply_update(&mut self, update: &GridUpdate) -> Result<&Grid, AssembleError> {
        let Some(grid) = self.grid.as_mut() else {
            return Err(AssembleError::NoBase);
        };
        if update.base_stamp_ns != grid.stamp_ns {
            return Err(AssembleError::WrongBase {
                base_stamp_ns: update.base_stamp_ns,
                current_stamp_ns: grid.stamp_ns,
            });
        }
        if update.spec() != grid.spec() || update.encoding != grid.encoding {
            return Err(AssembleError::OtherGrid(format!(
                "{} × {} {} at {} m, the current one is {} × {} {} at {} m",
                update.width,
                update.height,
                update.encoding,
                update.resolution_m,
                grid.width,
                grid.height,
                grid.encoding,
                grid.resolution_m
            )));
        }
        if update.robot_id != grid.robot_id || update.frame_id != grid.frame_id {
            return Err(AssembleError::OtherGrid(format!(
                "robot {:?} in frame {:?}, the current one is robot {:?} in frame {:?}",
                update.robot_id, update.frame_id, grid.robot_id, grid.frame_id
            )));
        }
        let window = update.window();
        let cell_bytes = grid.encoding.cell_bytes() as usize;
        let row_bytes = grid.width as usize * cell_bytes;
        let w = window.width as usize * cell_bytes;
        if !window.fits(grid.width, grid.height)
            || update.data.len() as u64 != window.cells() * cell_bytes as u64
            || grid.data.len() != row_bytes * grid.height as usize
        {
            return Err(AssembleError::BadWindow);
        }
        let c0 = window.col as usize * cell_bytes;
        for (k, src) in update.data.chunks_exact(w).enumerate() {
            let start = (window.row as usize + k) * row_bytes + c0;
            let Some(dst) = grid.data.get_mut(start..start + w) else {
                return Err(AssembleError::BadWindow);
            };
            dst.copy_from_slice(src);
        }
        grid.stamp_ns = update.stamp_ns;
        Ok(grid)
    }
}

#[cfg(test)]
mod tests;

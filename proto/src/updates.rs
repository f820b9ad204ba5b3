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
mod tests {
    use super::*;
    use crate::msg::{GridSpec, Header};
    use crate::{RobotId, Validate};

    fn spec(width: u32, height: u32) -> GridSpec {
        GridSpec {
            width,
            height,
            resolution_m: 0.1,
            origin_x_m: -5.0,
            origin_y_m: 2.5,
        }
    }

    fn occupancy(stamp_ns: u64, width: u32, height: u32, cells: Vec<u8>) -> Grid {
        let spot = RobotId::new("spot1").unwrap();
        Grid::occupancy_from_u8(Header::map(stamp_ns, &spot), spec(width, height), cells).unwrap()
    }

    fn flux(stamp_ns: u64, width: u32, height: u32, values: &[f32]) -> Grid {
        let spot = RobotId::new("spot1").unwrap();
        Grid::heat_flux_from_f32(Header::map(stamp_ns, &spot), spec(width, height), values).unwrap()
    }

    /// 1024 × 1024 occupancy (1 MiB), all free.
    fn big(stamp_ns: u64) -> Grid {
        occupancy(stamp_ns, 1024, 1024, vec![0; 1024 * 1024])
    }

    fn set(grid: &mut Grid, stamp_ns: u64, cells: &[(usize, usize, u8)]) {
        grid.stamp_ns = stamp_ns;
        for &(row, col, value) in cells {
            grid.data[row * grid.width as usize + col] = value;
        }
    }

    #[test]
    fn the_window_bounds_every_changed_cell_and_nothing_more() {
        let a = occupancy(1, 6, 5, vec![0; 30]);
        let mut b = a.clone();
        assert_eq!(changed_window(&a, &b), None);
        set(&mut b, 2, &[(1, 4, 9), (3, 2, 7)]);
        assert_eq!(
            changed_window(&a, &b),
            Some(Window {
                col: 2,
                row: 1,
                width: 3,
                height: 3
            })
        );
        // f32 cells: compared four bytes at a time, in cells.
        let mut values = vec![0.5_f32; 12];
        let f = flux(1, 4, 3, &values);
        values[7] = 1.5; // row 1, col 3
        let g = flux(2, 4, 3, &values);
        assert_eq!(
            changed_window(&f, &g),
            Some(Window {
                col: 3,
                row: 1,
                width: 1,
                height: 1
            })
        );
        // Another geometry: no window, the grid is new.
        let other = occupancy(2, 5, 6, vec![0; 30]);
        assert_eq!(changed_window(&a, &other), None);
    }

    #[test]
    fn small_grids_and_large_changes_go_in_full() {
        // The paper's 200 × 200 heat flux: 160 kB, under the threshold.
        let values = vec![1.0_f32; 200 * 200];
        let a = flux(1, 200, 200, &values);
        let mut changed = values.clone();
        changed[0] = 2.0;
        assert!(window_update(&a, &flux(2, 200, 200, &changed)).is_none());
        // A change over half the grid.
        let a = big(1);
        let mut b = a.clone();
        set(&mut b, 2, &[(0, 0, 1), (600, 1023, 1)]);
        assert!(window_update(&a, &b).is_none());
        // Under half: an update.
        let mut c = a.clone();
        set(&mut c, 2, &[(0, 0, 1), (400, 1023, 1)]);
        let update = window_update(&a, &c).unwrap();
        assert_eq!(
            update.window(),
            Window {
                col: 0,
                row: 0,
                width: 1024,
                height: 401
            }
        );
        assert_eq!(update.base_stamp_ns, 1);
        update.validate().unwrap();
    }

    #[test]
    fn the_encoder_sends_updates_only_on_a_unique_later_base() {
        let mut encoder = GridEncoder::default();
        let a = big(10);
        assert_eq!(encoder.encode(a.clone()), Encoded::Full);
        let mut b = a.clone();
        set(&mut b, 11, &[(5, 5, 254)]);
        let Encoded::Update(u) = encoder.encode(b.clone()) else {
            panic!("one cell changed")
        };
        assert_eq!(
            (u.base_stamp_ns, u.stamp_ns, u.data.as_slice()),
            (10, 11, &[254_u8][..])
        );
        assert_eq!(encoder.last(), Some(&b));
        // The same stamp again: in full, and the next one too (its base's stamp is not unique).
        let mut c = b.clone();
        set(&mut c, 11, &[(6, 6, 254)]);
        assert_eq!(encoder.encode(c.clone()), Encoded::Full);
        let mut d = c.clone();
        set(&mut d, 12, &[(7, 7, 254)]);
        assert_eq!(encoder.encode(d.clone()), Encoded::Full);
        let mut e = d.clone();
        set(&mut e, 13, &[(8, 8, 254)]);
        assert!(matches!(encoder.encode(e), Encoded::Update(_)));
        // A stamp that goes back: in full.
        let mut f = d;
        set(&mut f, 5, &[(9, 9, 254)]);
        assert_eq!(encoder.encode(f), Encoded::Full);
    }

    #[test]
    fn the_window_encoder_decides_as_the_grid_encoder_from_the_changed_window() {
        // The same grids through both: the same decisions and updates, the window encoder
        // told only the changed cells' bounding box.
        type Cells = &'static [(usize, usize, u8)];
        let mut grids = vec![big(10)];
        let changes: [(u64, Cells); 6] = [
            (11, &[(5, 5, 254)]),
            (11, &[(6, 6, 254)]),
            (12, &[(7, 7, 254), (300, 9, 3)]),
            (13, &[(0, 0, 1), (600, 1023, 1)]),
            (14, &[(8, 8, 254)]),
            (5, &[(9, 9, 254)]),
        ];
        for (stamp, cells) in changes {
            let mut next = grids.last().unwrap().clone();
            set(&mut next, stamp, cells);
            grids.push(next);
        }
        let mut by_grid = GridEncoder::default();
        let mut by_window = WindowEncoder::default();
        let mut updates = 0;
        for (k, grid) in grids.iter().enumerate() {
            let changed = k
                .checked_sub(1)
                .and_then(|p| changed_window(&grids[p], grid));
            let want = by_grid.encode(grid.clone());
            updates += usize::from(matches!(want, Encoded::Update(_)));
            assert_eq!(by_window.encode(grid, changed), want, "grid {k}");
        }
        assert_eq!(updates, 2);
        // A superset of the changed cells is sent as given; no window, or another geometry,
        // goes in full.
        let (a, mut b) = (big(20), big(21));
        set(&mut b, 21, &[(5, 5, 254)]);
        let mut encoder = WindowEncoder::default();
        assert_eq!(encoder.encode(&a, None), Encoded::Full);
        let wider = Window {
            col: 4,
            row: 5,
            width: 3,
            height: 2,
        };
        let Encoded::Update(u) = encoder.encode(&b, Some(wider)) else {
            panic!("a small window")
        };
        assert_eq!((u.window(), u.base_stamp_ns), (wider, 20));
        let mut assembler = GridAssembler::default();
        assembler.apply_full(a);
        assert_eq!(assembler.apply_update(&u).unwrap(), &b);
        let mut c = b.clone();
        set(&mut c, 22, &[(6, 6, 254)]);
        assert_eq!(encoder.encode(&c, None), Encoded::Full);
        let other = occupancy(23, 5, 6, vec![0; 30]);
        assert_eq!(encoder.encode(&other, Some(wider)), Encoded::Full);
    }

    #[test]
    fn a_heartbeat_applies_on_the_grid_it_names_and_is_refused_by_one_behind() {
        let (a, mut b) = (big(1), big(2));
        set(&mut b, 2, &[(0, 0, 7), (40, 40, 254)]);
        let mut encoder = WindowEncoder::default();
        assert_eq!(encoder.heartbeat(&a), None, "nothing given yet");
        assert_eq!(encoder.encode(&a, None), Encoded::Full);
        let Encoded::Update(ab) = encoder.encode(&b, changed_window(&a, &b)) else {
            panic!("a small change")
        };
        assert_eq!(encoder.heartbeat(&a), None, "a is no longer the last grid");
        let beat = encoder
            .heartbeat(&b)
            .expect("b is the last grid, its stamp unique");
        beat.validate().unwrap();
        assert_eq!((beat.stamp_ns, beat.base_stamp_ns), (2, 2));
        assert_eq!(
            (beat.window_width, beat.window_height, beat.data.as_slice()),
            (1, 1, &[7][..])
        );

        let mut current = GridAssembler::default();
        current.apply_full(a.clone());
        current.apply_update(&ab).unwrap();
        assert_eq!(
            current.apply_update(&beat).unwrap(),
            &b,
            "the grid held, unchanged"
        );
        let mut behind = GridAssembler::default();
        behind.apply_full(a.clone());
        assert_eq!(
            behind.apply_update(&beat),
            Err(AssembleError::WrongBase {
                base_stamp_ns: 2,
                current_stamp_ns: 1
            })
        );
        assert_eq!(behind.grid(), Some(&a));

        // A stamp not later than one sent before may name two states: no heartbeat on it.
        let mut c = b.clone();
        set(&mut c, 2, &[(9, 9, 254)]);
        assert_eq!(encoder.encode(&c, changed_window(&b, &c)), Encoded::Full);
        assert_eq!(encoder.heartbeat(&c), None);
        // Nor on a grid too small for updates: its full republish is cheap.
        let small = occupancy(3, 6, 5, vec![0; 30]);
        let mut encoder = WindowEncoder::default();
        encoder.encode(&small, None);
        assert_eq!(encoder.heartbeat(&small), None);
    }

    #[test]
    fn the_assembler_applies_updates_on_their_base_only() {
        let a = big(1);
        let mut b = a.clone();
        set(&mut b, 2, &[(3, 4, 100), (10, 20, 254)]);
        let mut c = b.clone();
        set(&mut c, 3, &[(500, 500, 255)]);
        let ab = window_update(&a, &b).unwrap();
        let bc = window_update(&b, &c).unwrap();

        let mut assembler = GridAssembler::default();
        assert_eq!(assembler.apply_update(&ab), Err(AssembleError::NoBase));
        assembler.apply_full(a.clone());
        // An update on a state it does not hold (ab missed): refused, nothing changes.
        assert!(matches!(
            assembler.apply_update(&bc),
            Err(AssembleError::WrongBase {
                base_stamp_ns: 2,
                current_stamp_ns: 1
            })
        ));
        assert_eq!(assembler.grid(), Some(&a));
        assert_eq!(assembler.apply_update(&ab).unwrap(), &b);
        assert_eq!(assembler.apply_update(&bc).unwrap(), &c);
        // Applied twice: its base is gone.
        assert!(assembler.apply_update(&bc).is_err());

        // Another geometry, robot, or a window that does not fit: refused.
        let mut other = bc.clone();
        other.base_stamp_ns = 3;
        other.width = 1000;
        assert!(matches!(
            assembler.apply_update(&other),
            Err(AssembleError::OtherGrid(_))
        ));
        let mut robot = bc.clone();
        robot.base_stamp_ns = 3;
        robot.robot_id = "spot2".to_owned();
        assert!(matches!(
            assembler.apply_update(&robot),
            Err(AssembleError::OtherGrid(_))
        ));
        let mut outside = bc.clone();
        outside.base_stamp_ns = 3;
        outside.col = 1024;
        assert_eq!(
            assembler.apply_update(&outside),
            Err(AssembleError::BadWindow)
        );
        let mut short = bc;
        short.base_stamp_ns = 3;
        short.data.clear();
        assert_eq!(
            assembler.apply_update(&short),
            Err(AssembleError::BadWindow)
        );
        assert_eq!(assembler.grid(), Some(&c));
        // A full grid resynchronises.
        assert_eq!(assembler.apply_full(a.clone()), &a);
    }

    #[test]
    fn f32_updates_assemble_the_heat_flux_bit_for_bit() {
        let n = 300 * 300;
        let mut values: Vec<f32> = (0..n).map(|i| i as f32 * 0.25).collect();
        let a = flux(1, 300, 300, &values);
        for v in &mut values[300 * 100 + 50..300 * 100 + 80] {
            *v = -0.0;
        }
        let b = flux(2, 300, 300, &values);
        let update = window_update(&a, &b).unwrap();
        assert_eq!(
            update.window(),
            Window {
                col: 50,
                row: 100,
                width: 30,
                height: 1
            }
        );
        assert_eq!(update.data.len(), 120);
        let mut assembler = GridAssembler::default();
        assembler.apply_full(a);
        assert_eq!(assembler.apply_update(&update).unwrap(), &b);
    }
}

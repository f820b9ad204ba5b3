//! [`Returns`]: up to [`RETURNS_PER_CELL`] distinct heights per cell, in chunks that exist only
//! where the LiDAR has seen something.

use super::{
    CLEAR_ABOVE_FLOOR_M, EMPTY, HEIGHT_QUANTUM_M, RETURNS_PER_CELL, Slot, height_of, quantise,
};

/// Cells per chunk of [`Returns`]' storage: a run of cells of one row (row-major), stored only
/// once one of them has a return.
pub(super) const CHUNK_CELLS: usize = 64;

/// A chunk with no storage: none of its cells has a return.
const NO_CHUNK: u32 = u32::MAX;

/// The returns of a cell that has none.
pub(super) const EMPTY_SLOT: Slot = [EMPTY; RETURNS_PER_CELL];

/// Per cell, up to [`RETURNS_PER_CELL`] distinct quantised heights, ascending (the module's
/// description): 16 bytes a cell for the cells of the chunks of `CHUNK_CELLS` that hold a
/// return, and 4 bytes per chunk. Memory follows what the LiDAR has seen, not the map: a
/// 2000 × 2000 map keeps 0.25 MB for its chunks until the robot has seen it.
#[derive(Debug, Clone)]
pub struct Returns {
    len: usize,
    /// Per chunk, its index in `slots` (in chunks), or [`NO_CHUNK`].
    chunk: Vec<u32>,
    slots: Vec<Slot>,
}

impl PartialEq for Returns {
    /// The same returns in every cell, however their chunks came to be stored.
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && (0..self.len).all(|i| self.slot(i) == other.slot(i))
    }
}

impl Eq for Returns {}

impl Returns {
    pub(crate) fn new(len: usize) -> Self {
        Self {
            len,
            chunk: vec![NO_CHUNK; len.div_ceil(CHUNK_CELLS)],
            slots: Vec::new(),
        }
    }

    /// One return per observed cell, at its height (what a paper height grid knows).
    pub(crate) fn from_heights(heights_m: &[f32]) -> Self {
        let mut returns = Self::new(heights_m.len());
        for (i, &h) in heights_m.iter().enumerate() {
            if h.is_finite() {
                if let Some(slot) = returns.slot_stored(i) {
                    *slot = single(h);
                }
            }
        }
        returns
    }

    /// The heights kept for cell `index`, m, ascending.
    #[must_use]
    pub fn heights_m(&self, index: usize) -> Vec<f64> {
        self.slot(index).map_or_else(Vec::new, |slot| {
            values(slot).iter().map(|&q| height_of(q)).collect()
        })
    }

    /// The lowest return of cell `index` (its floor), m.
    #[must_use]
    pub fn floor_m(&self, index: usize) -> Option<f64> {
        self.slot(index).and_then(floor).map(height_of)
    }

    /// Cell `index`'s returns (`None` outside the grid).
    #[inline]
    pub(crate) fn slot(&self, index: usize) -> Option<&Slot> {
        if index >= self.len {
            return None;
        }
        match self.chunk.get(index / CHUNK_CELLS) {
            Some(&NO_CHUNK) | None => Some(&EMPTY_SLOT),
            Some(&c) => self
                .slots
                .get(c as usize * CHUNK_CELLS + index % CHUNK_CELLS),
        }
    }

    /// Cell `index`'s returns to change, if its chunk is stored (a cell with no return has
    /// nothing to clear).
    #[inline]
    pub(super) fn slot_mut(&mut self, index: usize) -> Option<&mut Slot> {
        if index >= self.len {
            return None;
        }
        match self.chunk.get(index / CHUNK_CELLS) {
            Some(&NO_CHUNK) | None => None,
            Some(&c) => self
                .slots
                .get_mut(c as usize * CHUNK_CELLS + index % CHUNK_CELLS),
        }
    }

    /// Cell `index`'s returns to change, its chunk stored first if it is not.
    pub(super) fn slot_stored(&mut self, index: usize) -> Option<&mut Slot> {
        if index >= self.len {
            return None;
        }
        let entry = self.chunk.get_mut(index / CHUNK_CELLS)?;
        if *entry == NO_CHUNK {
            let next = u32::try_from(self.slots.len() / CHUNK_CELLS)
                .ok()
                .filter(|&n| n != NO_CHUNK)?;
            self.slots
                .resize(self.slots.len() + CHUNK_CELLS, EMPTY_SLOT);
            *entry = next;
        }
        let c = *entry as usize;
        self.slots.get_mut(c * CHUNK_CELLS + index % CHUNK_CELLS)
    }

    /// Which cells of chunk `k` (cells `k · CHUNK_CELLS ..`, one bit each, bit `i % 64` for cell
    /// `i`) have a floor and are [`clearable`], the chunk's 64 slots tested in one loop. 0 for a chunk
    /// with no storage (or past the grid).
    pub(super) fn clearable_bits(&self, k: usize) -> u64 {
        let stored = match self.chunk.get(k) {
            Some(&NO_CHUNK) | None => None,
            Some(&c) => {
                let start = c as usize * CHUNK_CELLS;
                self.slots.get(start..start + CHUNK_CELLS)
            }
        };
        let Some(slots) = stored else {
            return 0;
        };
        slots.iter().enumerate().fold(0, |bits, (j, slot)| {
            let yes = floor(slot).is_some_and(|floor_q| clearable(slot, floor_q));
            bits | (u64::from(yes) << j)
        })
    }

    /// Adds a return at `z_m` to cell `index`; whether the cell's returns changed.
    pub(crate) fn add(&mut self, index: usize, z_m: f64) -> bool {
        let q = quantise(z_m);
        // A return already kept changes nothing, and stores no chunk.
        if self
            .slot(index)
            .is_some_and(|slot| values(slot).binary_search(&q).is_ok())
        {
            return false;
        }
        self.slot_stored(index).is_some_and(|slot| add(slot, q))
    }
}

/// The cell of a paper height: one return, or none.
pub(super) fn single(h: f32) -> [i16; RETURNS_PER_CELL] {
    let mut slot = [EMPTY; RETURNS_PER_CELL];
    if h.is_finite() {
        slot[0] = quantise(f64::from(h));
    }
    slot
}

#[inline]
pub(super) fn values(slot: &[i16; RETURNS_PER_CELL]) -> &[i16] {
    let len = slot
        .iter()
        .position(|&v| v == EMPTY)
        .unwrap_or(RETURNS_PER_CELL);
    slot.get(..len).unwrap_or(&[])
}

#[inline]
pub(super) fn floor(slot: &[i16; RETURNS_PER_CELL]) -> Option<i16> {
    slot.first().copied().filter(|&v| v != EMPTY)
}

/// Adds `q` to a cell's sorted returns (merging the nearest two when full); whether it changed.
pub(super) fn add(slot: &mut [i16; RETURNS_PER_CELL], q: i16) -> bool {
    let kept = values(slot);
    let len = kept.len();
    let Err(pos) = kept.binary_search(&q) else {
        return false;
    };
    let mut all = [EMPTY; RETURNS_PER_CELL + 1];
    for (k, v) in all.iter_mut().enumerate() {
        *v = match k.cmp(&pos) {
            std::cmp::Ordering::Less => slot[k],
            std::cmp::Ordering::Equal => q,
            std::cmp::Ordering::Greater => slot.get(k - 1).copied().unwrap_or(EMPTY),
        };
    }
    let drop = if len < RETURNS_PER_CELL {
        // Room for it: nothing dropped (the last slot of `all` is empty).
        RETURNS_PER_CELL
    } else {
        // The value between the floor and the top whose removal leaves the narrowest gap (the
        // lowest of equals): the heights kept stay spread over the cell's extent.
        (1..RETURNS_PER_CELL)
            .min_by_key(|&k| i32::from(all[k + 1]) - i32::from(all[k - 1]))
            .unwrap_or(1)
    };
    if drop < all.len() && all[drop] == q {
        return false;
    }
    let mut out = all.iter().enumerate().filter(|&(k, _)| k != drop);
    for v in slot.iter_mut() {
        *v = out.next().map_or(EMPTY, |(_, &v)| v);
    }
    true
}

/// [`CLEAR_ABOVE_FLOOR_M`] in quanta: the floor's own band, which [`clear`] keeps.
fn clear_band() -> i16 {
    (CLEAR_ABOVE_FLOOR_M / HEIGHT_QUANTUM_M).round() as i16
}

/// Whether [`clear`] would change a cell of floor `floor_q`: it holds a return above the floor's
/// band. The returns ascend and `EMPTY` is below every height, so the top one is the largest (an
/// empty slot's is `EMPTY`, above no floor): a maximum, without a branch, where a search for the
/// last return took one per cell.
#[inline]
pub(super) fn clearable(slot: &Slot, floor_q: i16) -> bool {
    let top = slot.iter().copied().max().unwrap_or(EMPTY);
    i32::from(top) - i32::from(floor_q) >= i32::from(clear_band())
}

/// Drops every return of a cell but its floor; whether it changed.
pub(super) fn clear(slot: &mut Slot) -> bool {
    let Some(floor_q) = floor(slot) else {
        return false;
    };
    // The floor's own band (its noise) stays: a beam above it says nothing of it, and dropping
    // it would have the next scan put it back, a change of the cell every scan.
    let band = i32::from(clear_band());
    let kept = values(slot)
        .iter()
        .take_while(|&&v| i32::from(v) - i32::from(floor_q) < band)
        .count();
    match slot.get_mut(kept..) {
        Some(rest) if rest.first().is_some_and(|&v| v != EMPTY) => {
            rest.fill(EMPTY);
            true
        }
        _ => false,
    }
}

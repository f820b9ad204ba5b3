//! Free-space clearing: the cells a beam passed through before its return.

use super::returns::CHUNK_CELLS;
use super::{
    CLEAR_ABOVE_FLOOR_M, MAX_CLEAR_RANGE_M, Returns, Slot, clear, clearable, floor, height_of,
};
use crate::grid::GridSpec;
use crate::los;
use nalgebra::Point3;

/// The signed cell `(row, col)` of a map point (outside the grid too).
pub(super) fn signed_cell(spec: &GridSpec, x_m: f64, y_m: f64) -> Option<(i64, i64)> {
    let col = ((x_m - spec.origin_x_m()) / spec.resolution_m()).floor();
    let row = ((y_m - spec.origin_y_m()) / spec.resolution_m()).floor();
    // 2^40 cells: far beyond any grid, and exact as an i64.
    let limit = 2f64.powi(40);
    (col.abs() < limit && row.abs() < limit).then_some((row as i64, col as i64))
}

/// Free-space clearing of the beams from `origin` to each of `points` (the module's
/// description); pushes each cell it changed onto `cleared`, once, with its returns before.
pub(crate) fn clear_beams<'a>(
    spec: &GridSpec,
    returns: &mut Returns,
    origin: Point3<f64>,
    points: impl IntoIterator<Item = &'a Point3<f64>> + Clone,
    max_obstacle_height_m: f64,
    cleared: &mut Vec<(usize, Slot)>,
) {
    if !(origin.x.is_finite() && origin.y.is_finite() && origin.z.is_finite()) {
        return;
    }
    let Some(from) = signed_cell(spec, origin.x, origin.y) else {
        return;
    };
    let (protected, span) = protected_cells(spec, returns, from, points.clone());
    let Some(candidates) = Candidates::new(spec, returns, protected, span) else {
        // No cell the scan's lines cross has anything a beam could clear.
        return;
    };
    // Consecutive beams that end in the same cell (a ring's neighbouring beams near the robot,
    // the rings' returns on one wall) cross the same cells: their line is walked once.
    let walk = |to, beams: &[Beam], returns: &mut Returns, cleared: &mut Vec<(usize, Slot)>| {
        let line = Line { spec, from, to };
        line.walk(beams, returns, &candidates, max_obstacle_height_m, cleared);
    };
    let mut group: Vec<Beam> = Vec::new();
    let mut group_to = None;
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let (dx, dy) = (p.x - origin.x, p.y - origin.y);
        let len2 = dx * dx + dy * dy;
        if !(len2 > 0.0) {
            continue;
        }
        // Out to the clearing range only.
        let scale = (MAX_CLEAR_RANGE_M / len2.sqrt()).min(1.0);
        let Some(to) = signed_cell(spec, origin.x + dx * scale, origin.y + dy * scale) else {
            continue;
        };
        if group_to != Some(to) {
            if let Some(end) = group_to {
                walk(end, &group, returns, cleared);
            }
            group.clear();
            group_to = Some(to);
        }
        group.push(Beam {
            origin,
            to: *p,
            dx,
            dy,
            len2,
        });
    }
    if let Some(end) = group_to {
        walk(end, &group, returns, cleared);
    }
}

/// The rows and the columns (first and last) of the grid that a scan's lines may cross.
#[derive(Debug, Clone, Copy)]
struct Span {
    rows: (usize, usize),
    cols: (usize, usize),
}

/// The cells a beam of the scan may clear, a bit per cell (bit `i % 64` of word `i / 64`, as
/// the chunks of the returns' storage): those of the scan's [`Span`] with a floor and
/// something above its band ([`clearable`]) that are not protected. Most cells a beam crosses
/// hold their floor alone; with these bits a walk costs a bit test a cell, not a search of its
/// returns.
struct Candidates {
    words: Vec<u64>,
}

// A chunk's cells are the bits of one word.
const _: () = assert!(CHUNK_CELLS == u64::BITS as usize);

impl Candidates {
    /// The candidates among the cells of `span` (none outside it, where no line goes), in the
    /// words of `protected` (its bits, a word at a time, become the candidates'); `None` when
    /// there is none at all.
    fn new(
        spec: &GridSpec,
        returns: &Returns,
        protected: Vec<u64>,
        span: Option<Span>,
    ) -> Option<Self> {
        let span = span?;
        let w = spec.width();
        let mut words = protected;
        let mut any = 0;
        // The words before `next` are done: a chunk that spans two rows of the span is turned
        // once.
        let mut next = 0;
        for row in span.rows.0..=span.rows.1 {
            let first = (row * w + span.cols.0) / CHUNK_CELLS;
            let last = (row * w + span.cols.1) / CHUNK_CELLS;
            if let Some(outside) = words.get_mut(next..first) {
                outside.fill(0);
            }
            for k in first.max(next)..=last {
                if let Some(word) = words.get_mut(k) {
                    *word = returns.clearable_bits(k) & !*word;
                    any |= *word;
                }
            }
            next = next.max(last + 1);
        }
        if let Some(outside) = words.get_mut(next..) {
            outside.fill(0);
        }
        (any != 0).then_some(Self { words })
    }

    /// Whether cell `i` was a candidate when the scan began. A cell cleared since still is;
    /// the walk tests the cell itself.
    #[inline]
    fn contains(&self, i: usize) -> bool {
        self.words
            .get(i / CHUNK_CELLS)
            .is_some_and(|word| word & (1 << (i % CHUNK_CELLS)) != 0)
    }
}

/// The cells of a Bresenham line from the beams' origin cell `from` to their end cell `to`.
struct Line<'s> {
    spec: &'s GridSpec,
    from: (i64, i64),
    to: (i64, i64),
}

impl Line<'_> {
    /// Clears the cells strictly between the ends that one of `beams` (all ending in `to`)
    /// crosses between [`CLEAR_ABOVE_FLOOR_M`] and `max_obstacle_height_m` over their floor,
    /// among `candidates`; pushes each cell changed onto `cleared` with its returns before.
    fn walk(
        &self,
        beams: &[Beam],
        returns: &mut Returns,
        candidates: &Candidates,
        max_obstacle_height_m: f64,
        cleared: &mut Vec<(usize, Slot)>,
    ) {
        let (spec, from, to) = (self.spec, self.from, self.to);
        // The visit is inlined into the line's loop: called, it took 15 % more instructions
        // (callgrind), in pushes, pops and moves of its captures at every cell.
        los::interior_in_grid(
            from,
            to,
            (spec.width(), spec.height()),
            #[inline(always)]
            |row, col| {
                let i = spec.index((row, col));
                // Most cells a beam crosses hold their floor alone: nothing to clear, no height to
                // work out.
                if !candidates.contains(i) {
                    return;
                }
                let Some(slot) = returns.slot_mut(i) else {
                    return;
                };
                let Some(floor_q) = floor(slot) else {
                    return;
                };
                // Cleared by an earlier line of the scan: nothing left to clear.
                if !clearable(slot, floor_q) {
                    return;
                }
                let band = (CLEAR_ABOVE_FLOOR_M, max_obstacle_height_m);
                if beams
                    .iter()
                    .any(|beam| beam.sees_free(spec, (row, col), floor_q, band))
                {
                    let before = *slot;
                    // Once cleared, a cell has nothing more to drop: each is pushed once.
                    if clear(slot) {
                        cleared.push((i, before));
                    }
                }
            },
        );
    }
}

/// A beam from `origin` to its return `to`, `(dx, dy)` apart in the plane (`len2` = dx² + dy²).
struct Beam {
    origin: Point3<f64>,
    to: Point3<f64>,
    dx: f64,
    dy: f64,
    len2: f64,
}

impl Beam {
    /// Whether the beam crosses the cell `(row, col)`, of floor `floor_q`, within `band` (m,
    /// lowest and highest) over its floor: free space where an obstacle would stand. Out of
    /// line, so that the walk's loop stays small.
    #[inline(never)]
    fn sees_free(
        &self,
        spec: &GridSpec,
        (row, col): (usize, usize),
        floor_q: i16,
        (lowest, highest): (f64, f64),
    ) -> bool {
        let (origin, p) = (self.origin, self.to);
        // The beam's height over the cell centre's projection onto it.
        let c = spec.centre((row, col));
        let t =
            (((c.x - origin.x) * self.dx + (c.y - origin.y) * self.dy) / self.len2).clamp(0.0, 1.0);
        let z = origin.z + t * (p.z - origin.z);
        let above = z - height_of(floor_q);
        above >= lowest && above <= highest
    }
}

/// The cells no beam of a scan from cell `from` may clear (the module's description), a bit
/// per cell: those within one cell of a return of the scan standing [`CLEAR_ABOVE_FLOOR_M`] or
/// more above its cell's floor before the scan, or in a cell with no floor yet. And the
/// [`Span`] of the grid the scan's lines may cross (`None` when they miss it): a line ends on
/// the segment from the origin to its return, out to [`MAX_CLEAR_RANGE_M`], so its cells lie in
/// the box of `from` and the return's cell, and in range of `from`.
fn protected_cells<'a>(
    spec: &GridSpec,
    returns: &Returns,
    from: (i64, i64),
    points: impl IntoIterator<Item = &'a Point3<f64>>,
) -> (Vec<u64>, Option<Span>) {
    let mut bits = vec![0u64; spec.len().div_ceil(64)];
    let (w, h) = (spec.width(), spec.height());
    // The returns' cells as `signed_cell` finds them, before its `floor`: the box of these
    // floors is the floor of their box.
    let (mut low, mut high) = (
        (from.0 as f64, from.1 as f64),
        (from.0 as f64, from.1 as f64),
    );
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let row = (p.y - spec.origin_y_m()) / spec.resolution_m();
        let col = (p.x - spec.origin_x_m()) / spec.resolution_m();
        (low, high) = (
            (low.0.min(row), low.1.min(col)),
            (high.0.max(row), high.1.max(col)),
        );
        let Some((row, col)) = spec.cell_of(p.x, p.y) else {
            continue;
        };
        // A return in a cell not seen before may stand on anything: it protects too.
        let floor_m = returns
            .slot(spec.index((row, col)))
            .and_then(floor)
            .map(height_of);
        if floor_m.is_some_and(|f| p.z - f < CLEAR_ABOVE_FLOOR_M) {
            continue;
        }
        for r in row.saturating_sub(1)..=(row + 1).min(h - 1) {
            for c in col.saturating_sub(1)..=(col + 1).min(w - 1) {
                let i = r * w + c;
                if let Some(word) = bits.get_mut(i / 64) {
                    *word |= 1u64 << (i % 64);
                }
            }
        }
    }
    // A cell more on each side: a line's end is worked out from the origin and a fraction of
    // the way to its return, which may round past the return by an ulp. Two more cells than the
    // range: the range's ends round either way too.
    let reach = (MAX_CLEAR_RANGE_M / spec.resolution_m()).ceil() + 2.0;
    let rows = (from.0 as f64 - reach, from.0 as f64 + reach);
    let cols = (from.1 as f64 - reach, from.1 as f64 + reach);
    let clip = |(a, b): (f64, f64), (near, far): (f64, f64), n: usize| {
        // `max` and `min` first: an infinite quotient (a return far off the map) is clamped.
        let a = (a.floor() - 1.0).max(near).max(0.0);
        let b = (b.floor() + 1.0).min(far).min(n as f64 - 1.0);
        (a <= b).then_some((a as usize, b as usize))
    };
    let span = clip((low.0, high.0), rows, h)
        .zip(clip((low.1, high.1), cols, w))
        .map(|(rows, cols)| Span { rows, cols });
    (bits, span)
}

//! Line of sight on the grid: the Bresenham line between two cells, exactly as scikit-image's
//! `skimage.draw.line` draws it (the reference the conformance cases use), excluding both end
//! cells; and [`visibility`], a sweep that decides line of sight from one source to every cell in
//! time linear in the cells, equal to the Bresenham definition except along shadow edges.

use nalgebra::Point2;

use crate::grid::{Cell, GridSpec};

mod shadow;
#[cfg(test)]
mod tests;

pub use shadow::*;

/// Visits the cells of the Bresenham line from `from` to `to` (signed cell coordinates
/// `(row, col)`), both ends included, in order; stops early when `visit` returns `false`.
/// Returns `false` when it was stopped.
pub fn bresenham(
    from: (i64, i64),
    to: (i64, i64),
    mut visit: impl FnMut(i64, i64) -> bool,
) -> bool {
    let (r0, c0) = from;
    let (r1, c1) = to;
    let (mut r, mut c) = (r0, c0);
    let mut dr = (r1 - r0).abs();
    let mut dc = (c1 - c0).abs();
    let mut sc = if c1 - c > 0 { 1 } else { -1 };
    let mut sr = if r1 - r > 0 { 1 } else { -1 };
    let steep = dr > dc;
    if steep {
        std::mem::swap(&mut c, &mut r);
        std::mem::swap(&mut dc, &mut dr);
        std::mem::swap(&mut sc, &mut sr);
    }
    let mut d = 2 * dr - dc;
    for _ in 0..dc {
        let keep_going = if steep { visit(c, r) } else { visit(r, c) };
        if !keep_going {
            return false;
        }
        while d >= 0 {
            r += sr;
            d -= 2 * dc;
        }
        c += sc;
        d += 2 * dr;
    }
    visit(r1, c1)
}

/// Visits the cells strictly between `from` and `to` on their [`bresenham`] line, in order, as
/// `visit(row, col)`, until it returns `false`; returns `false` when it was stopped. The same
/// cells as [`bresenham`] but the ends (`interior_in_grid_visits_the_lines_cells`), stepped
/// without a call or a branch on the minor axis.
// Always inlined, with `visit`: called, a walk's captures were pushed and popped at every cell.
#[allow(clippy::inline_always)]
#[inline(always)]
fn interior(from: (i64, i64), to: (i64, i64), mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let (r0, c0) = from;
    let (r1, c1) = to;
    let dr = (r1 - r0).abs();
    let dc = (c1 - c0).abs();
    let sr = if r1 - r0 > 0 { 1 } else { -1 };
    let sc = if c1 - c0 > 0 { 1 } else { -1 };
    // skimage's loop: emit, move along the minor axis while d ≥ 0 (at most once, as
    // d < 2 · minor ≤ 2 · major before), then one major step. After k steps it is at the k-th
    // cell; the interior is k = 1 .. major − 1.
    let (major, minor, s_major, s_minor, steep) = if dr > dc {
        (dr, dc, sr, sc, true)
    } else {
        (dc, dr, sc, sr, false)
    };
    let (mut a, mut b) = if steep { (r0, c0) } else { (c0, r0) };
    let mut d = 2 * minor - major;
    for _ in 1..major {
        let up = i64::from(d >= 0);
        b += up * s_minor;
        d += 2 * minor - up * 2 * major;
        a += s_major;
        let (r, c) = if steep { (a, b) } else { (b, a) };
        if !visit(r, c) {
            return false;
        }
    }
    true
}

/// Visits the cells strictly between `from` and `to` on their [`bresenham`] line that lie in a
/// grid of `(width, height)` cells, in order, as `visit(row, col)`; the visits end where the
/// line leaves the grid after it has been in it (`from` counts): a Bresenham line moves
/// monotonically along both axes and does not come back.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn interior_in_grid(
    from: (i64, i64),
    to: (i64, i64),
    (width, height): (usize, usize),
    mut visit: impl FnMut(usize, usize),
) {
    let in_grid = |r: i64, c: i64| (r as u64) < height as u64 && (c as u64) < width as u64;
    let mut entered = in_grid(from.0, from.1);
    interior(
        from,
        to,
        #[inline(always)]
        |r, c| {
            if in_grid(r, c) {
                entered = true;
                visit(r as usize, c as usize);
                true
            } else {
                !entered
            }
        },
    );
}

/// Whether no obstacle cell lies strictly between `from` and `to` on the Bresenham line from
/// `from` to `to`. Cells of the line outside the grid count as free.
#[must_use]
pub fn clear_signed(spec: &GridSpec, obstacle: &[bool], from: (i64, i64), to: Cell) -> bool {
    let to = (to.0 as i64, to.1 as i64);
    let (w, h) = (spec.width() as i64, spec.height() as i64);
    bresenham(from, to, |r, c| {
        if (r, c) == from || (r, c) == to || r < 0 || c < 0 || r >= h || c >= w {
            return true;
        }
        !obstacle[(r * w + c) as usize]
    })
}

/// [`clear_signed`] between two cells of the grid.
#[must_use]
pub fn clear(spec: &GridSpec, obstacle: &[bool], from: Cell, to: Cell) -> bool {
    clear_signed(spec, obstacle, (from.0 as i64, from.1 as i64), to)
}

/// The (signed) cell `(row, col)` holding map point `source_xy_m`, which may lie off the grid;
/// `None` when it lies more than four map sizes away (or is not finite): such a source is taken
/// as visible from every cell.
fn source_cell(spec: &GridSpec, source_xy_m: Point2<f64>) -> Option<(i64, i64)> {
    let res = spec.resolution_m();
    let col = ((source_xy_m.x - spec.origin_x_m()) / res).floor();
    let row = ((source_xy_m.y - spec.origin_y_m()) / res).floor();
    let span = 4.0 * spec.width().max(spec.height()) as f64;
    (col.abs() <= span && row.abs() <= span).then_some((row as i64, col as i64))
}

/// Line of sight from the cell holding map point `source_xy_m` to every cell of the grid, in
/// time linear in the cells: `true` where no obstacle cell lies strictly between the source's
/// cell and the cell on the Bresenham line from the source to it, exactly as [`Rays::clear`]
/// decides it. `obstacle` is row-major (cells beyond its end count as free). The source may lie
/// off the grid; more than four map sizes away it is visible everywhere, as for [`Rays`].
///
/// For several sources over the same obstacles, build [`Occluders`] once.
#[must_use]
pub fn visibility(spec: &GridSpec, obstacle: &[bool], source_xy_m: Point2<f64>) -> Vec<bool> {
    Occluders::new(spec, obstacle).visibility(source_xy_m)
}

/// Grids of at least this many cells are processed on several threads (never smaller ones:
/// there the threads would cost more than they save). Results do not depend on it.
pub const PARALLEL_MIN_CELLS: usize = 1 << 16;

/// Line of sight from one source cell to every cell of a grid, as [`clear_signed`] decides it,
/// made fast for the per-cell rays of the field: a summed-area table of the obstacles answers in
/// O(1) when no obstacle lies in the ray's bounding box (the usual case), and otherwise the
/// interior of the Bresenham line is walked with an early exit.
#[derive(Debug)]
pub struct Rays<'a> {
    obstacle: &'a [bool],
    /// Inclusive prefix sums, `(h + 1) × (w + 1)`.
    sums: Vec<u32>,
    width: i64,
    height: i64,
    from: (i64, i64),
    /// The source is so far off the grid that it is taken as visible everywhere.
    far: bool,
}

impl<'a> Rays<'a> {
    /// Rays from the cell holding map point `source_xy_m`, which may lie off the grid (then
    /// traced from its virtual cell; more than four map sizes away it is taken as visible).
    #[must_use]
    pub fn new(spec: &GridSpec, obstacle: &'a [bool], source_xy_m: Point2<f64>) -> Self {
        let source = source_cell(spec, source_xy_m);
        let far = source.is_none();
        let (w, h) = (spec.width(), spec.height());
        let mut sums = vec![0u32; (w + 1) * (h + 1)];
        for r in 0..h {
            let mut run = 0u32;
            for c in 0..w {
                run += u32::from(obstacle[r * w + c]);
                sums[(r + 1) * (w + 1) + c + 1] = sums[r * (w + 1) + c + 1] + run;
            }
        }
        Self {
            obstacle,
            sums,
            width: w as i64,
            height: h as i64,
            from: source.unwrap_or((0, 0)),
            far,
        }
    }

    fn is_obstacle(&self, r: i64, c: i64) -> bool {
        r >= 0
            && c >= 0
            && r < self.height
            && c < self.width
            && self.obstacle[(r * self.width + c) as usize]
    }

    /// Obstacle cells in rows `r0..=r1`, columns `c0..=c1`, clipped to the grid.
    fn count(&self, r0: i64, r1: i64, c0: i64, c1: i64) -> u32 {
        let (r0, c0) = (r0.max(0), c0.max(0));
        let (r1, c1) = (r1.min(self.height - 1), c1.min(self.width - 1));
        if r0 > r1 || c0 > c1 {
            return 0;
        }
        let w1 = self.width + 1;
        let at = |r: i64, c: i64| self.sums[(r * w1 + c) as usize];
        at(r1 + 1, c1 + 1) + at(r0, c0) - at(r0, c1 + 1) - at(r1 + 1, c0)
    }

    /// Whether no obstacle lies strictly between the source and `to` on the Bresenham line.
    #[must_use]
    pub fn clear(&self, to: Cell) -> bool {
        if self.far {
            return true;
        }
        let (r0, c0) = self.from;
        let (r1, c1) = (to.0 as i64, to.1 as i64);
        let in_box = self.count(r0.min(r1), r0.max(r1), c0.min(c1), c0.max(c1));
        let ends = u32::from(self.is_obstacle(r0, c0)) + u32::from(self.is_obstacle(r1, c1));
        if in_box == ends {
            return true;
        }
        interior(self.from, (r1, c1), |r, c| !self.is_obstacle(r, c))
    }
}

//! Line of sight on the grid: the Bresenham line between two cells, exactly as scikit-image's
//! `skimage.draw.line` draws it (the reference the conformance cases use), excluding both end
//! cells; and [`visibility`], a sweep that decides line of sight from one source to every cell in
//! time linear in the cells, equal to the Bresenham definition except along shadow edges.

use crate::grid::{Cell, GridSpec};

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
fn source_cell(spec: &GridSpec, source_xy_m: (f64, f64)) -> Option<(i64, i64)> {
    let res = spec.resolution_m();
    let col = ((source_xy_m.0 - spec.origin_x_m()) / res).floor();
    let row = ((source_xy_m.1 - spec.origin_y_m()) / res).floor();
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
pub fn visibility(spec: &GridSpec, obstacle: &[bool], source_xy_m: (f64, f64)) -> Vec<bool> {
    Occluders::new(spec, obstacle).visibility(source_xy_m)
}

/// Grids of at least this many cells are processed on several threads (never smaller ones:
/// there the threads would cost more than they save). Results do not depend on it.
pub const PARALLEL_MIN_CELLS: usize = 1 << 16;

/// The obstacle cells of a grid as runs along every row and every column, for [`visibility`]
/// from any number of sources.
///
/// Shadow casting, made exact for skimage's line: in an octant, with `k` the distance along the
/// major axis and `j` along the minor one, the line to a cell of slope `m = j / k` passes at
/// step `k'` through the cell `j' = floor(k'·m + 1/2)`. An obstacle at `(k', j')` therefore hides
/// exactly the slopes `m ∈ [(2j' − 1) / 2k', (2j' + 1) / 2k')`; each octant is swept outwards
/// keeping the union of the hidden slope intervals (exact rationals), and a cell is visible when
/// its slope is outside it. The work is one write per visible cell plus a few operations per
/// obstacle run and column: linear in the cells.
#[derive(Debug, Clone)]
pub struct Occluders {
    spec: GridSpec,
    width: i64,
    height: i64,
    /// Per row, the obstacle runs `[first, last]` of columns, in order.
    row_runs: Vec<Vec<(i64, i64)>>,
    /// Per column, the obstacle runs `[first, last]` of rows, in order.
    col_runs: Vec<Vec<(i64, i64)>>,
}

impl Occluders {
    /// The runs of `obstacle` (row-major; cells beyond its end count as free).
    #[must_use]
    pub fn new(spec: &GridSpec, obstacle: &[bool]) -> Self {
        // Cells are looked at one by one only in the stretches of 64 columns where this row or
        // the one before it has an obstacle (most of a map has none).
        const STRETCH: usize = 64;
        let (w, h) = (spec.width(), spec.height());
        let mut row_runs = vec![Vec::new(); h];
        let mut col_runs = vec![Vec::new(); w];
        let mut open_col: Vec<Option<i64>> = vec![None; w];
        let mut previous: &[bool] = &[];
        for (r, runs) in row_runs.iter_mut().enumerate() {
            let row = obstacle.get(r * w..(r + 1) * w).unwrap_or(&[]);
            let mut open: Option<i64> = None;
            let mut c = 0;
            while c < w {
                if c % STRETCH == 0 && open.is_none() {
                    let end = (c + STRETCH).min(w);
                    let here = row.get(c..end).unwrap_or(&[]);
                    let before = previous.get(c..end).unwrap_or(&[]);
                    let any = |cells: &[bool]| cells.iter().fold(0u8, |a, &o| a | u8::from(o));
                    // Nothing here, nothing above: no run opens, and no column run is open
                    // (one is open exactly where the row before has an obstacle).
                    if any(here) | any(before) == 0 {
                        c = end;
                        continue;
                    }
                }
                let o = row.get(c).copied().unwrap_or(false);
                match (o, open) {
                    (true, None) => open = Some(c as i64),
                    (false, Some(first)) => {
                        runs.push((first, c as i64 - 1));
                        open = None;
                    }
                    _ => {}
                }
                if let (Some(slot), Some(col)) = (open_col.get_mut(c), col_runs.get_mut(c)) {
                    match (o, *slot) {
                        (true, None) => *slot = Some(r as i64),
                        (false, Some(first)) => {
                            col.push((first, r as i64 - 1));
                            *slot = None;
                        }
                        _ => {}
                    }
                }
                c += 1;
            }
            if let Some(first) = open {
                runs.push((first, w as i64 - 1));
            }
            previous = row;
        }
        for (slot, col) in open_col.iter().zip(col_runs.iter_mut()) {
            if let Some(first) = *slot {
                col.push((first, h as i64 - 1));
            }
        }
        Self {
            spec: *spec,
            width: w as i64,
            height: h as i64,
            row_runs,
            col_runs,
        }
    }

    /// [`visibility`] from the cell holding map point `source_xy_m`. Above
    /// [`PARALLEL_MIN_CELLS`] cells the two sides of the source's row are swept on two threads;
    /// the result does not depend on it.
    #[must_use]
    pub fn visibility(&self, source_xy_m: (f64, f64)) -> Vec<bool> {
        let mut visible = Vec::new();
        self.visibility_into(source_xy_m, &mut visible);
        visible
    }

    /// [`Self::visibility`] into `visible`, whose allocation is reused (a full field update
    /// that repeats does not fault in fresh pages for its masks).
    pub fn visibility_into(&self, source_xy_m: (f64, f64), visible: &mut Vec<bool>) {
        self.visibility_from_cell(source_cell(&self.spec, source_xy_m), visible);
    }

    fn visibility_from_cell(&self, source: Option<(i64, i64)>, visible: &mut Vec<bool>) {
        let (w, h) = (self.width as usize, self.height as usize);
        visible.clear();
        let Some((sr, sc)) = source else {
            visible.resize(w * h, true);
            return;
        };
        visible.resize(w * h, false);
        // Rows up to the source's (lower) and beyond it (upper): disjoint, so swept apart.
        let split = (sr + 1).clamp(0, self.height) as usize;
        let (lower, upper) = visible.split_at_mut(split * w);
        let lower_half = |out: &mut [bool]| {
            for (steep, major, minor) in [
                (true, -1, -1),
                (true, -1, 1),
                (false, -1, -1),
                (false, 1, -1),
            ] {
                let o = Octant {
                    steep,
                    major,
                    minor,
                };
                self.cast((sr, sc), o, out, 0, None);
            }
            // The source's own cell sees itself.
            if (0..self.height).contains(&sr) && (0..self.width).contains(&sc) {
                if let Some(cell) = out.get_mut(sr as usize * w + sc as usize) {
                    *cell = true;
                }
            }
        };
        let upper_half = |out: &mut [bool]| {
            for (steep, major, minor) in
                [(true, 1, -1), (true, 1, 1), (false, -1, 1), (false, 1, 1)]
            {
                let o = Octant {
                    steep,
                    major,
                    minor,
                };
                self.cast((sr, sc), o, out, split as i64, None);
            }
        };
        if w * h >= PARALLEL_MIN_CELLS {
            rayon::join(|| lower_half(lower), || upper_half(upper));
        } else {
            lower_half(lower);
            upper_half(upper);
        }
    }

    /// Marks the visible cells of octant `o` around `source` in `out`, the rows from `row0` on
    /// (cells of other rows are decided but not written); with `window`, only the cells whose
    /// slope lies in `[window.0, window.1)` (the others start hidden).
    fn cast(
        &self,
        (sr, sc): (i64, i64),
        o: Octant,
        out: &mut [bool],
        row0: i64,
        window: Option<((i64, i64), (i64, i64))>,
    ) {
        let (w, h) = (self.width, self.height);
        let row1 = row0 + out.len() as i64 / w;
        // The steps k whose major coordinate lies on the grid, and the minor steps j on it.
        let on_grid = |origin: i64, dir: i64, len: i64| {
            if dir > 0 {
                (-origin, len - 1 - origin)
            } else {
                (origin - (len - 1), origin)
            }
        };
        let (major_origin, minor_origin) = if o.steep { (sr, sc) } else { (sc, sr) };
        let ((k_lo, k_hi), (j_lo_grid, j_hi_grid)) = if o.steep {
            (on_grid(sr, o.major, h), on_grid(sc, o.minor, w))
        } else {
            (on_grid(sc, o.major, w), on_grid(sr, o.minor, h))
        };
        // Slopes of the octant are in [0, 1]; a window hides all but its own from the start.
        let mut hidden: Vec<Hidden> = match window {
            None => Vec::new(),
            Some((a, b)) => vec![Hidden { lo: (-1, 1), hi: a }, Hidden { lo: b, hi: (2, 1) }],
        };
        let mut merged: Vec<Hidden> = Vec::new();
        let mut fresh: Vec<Hidden> = Vec::new();
        // Minor coordinate of step j, and the step of a minor coordinate.
        let minor_at = |j: i64| minor_origin + o.minor * j;
        let mut mark = |line: i64, j0: i64, j1: i64| {
            let (m0, m1) = {
                let (a, b) = (minor_at(j0), minor_at(j1));
                (a.min(b), a.max(b))
            };
            if o.steep {
                // A run of one row.
                if (row0..row1).contains(&line) {
                    let base = (line - row0) * w;
                    if let Some(cells) = out.get_mut((base + m0) as usize..=(base + m1) as usize) {
                        cells.fill(true);
                    }
                }
            } else {
                // A run of one column: rows m0..=m1, clipped to the rows written.
                for r in m0.max(row0)..=m1.min(row1 - 1) {
                    if let Some(cell) = out.get_mut(((r - row0) * w + line) as usize) {
                        *cell = true;
                    }
                }
            }
        };
        for k in k_lo.max(1)..=k_hi {
            let (j_lo, j_hi) = (j_lo_grid.max(0), j_hi_grid.min(k));
            if j_lo > j_hi {
                continue;
            }
            let line = major_origin + o.major * k;
            // Visible: the cells of the column whose slope j / k no interval hides.
            let mut j = j_lo;
            for span in &hidden {
                let (from, to) = (ceil_times(k, span.lo), ceil_times(k, span.hi));
                if to <= j {
                    continue;
                }
                if from > j_hi {
                    break;
                }
                if from > j {
                    mark(line, j, from - 1);
                }
                j = to;
                if j > j_hi {
                    break;
                }
            }
            if j <= j_hi {
                mark(line, j, j_hi);
            }
            // The column's obstacles hide slopes from the next columns on.
            let runs = if o.steep {
                self.row_runs.get(line as usize)
            } else {
                self.col_runs.get(line as usize)
            }
            .map_or(&[][..], Vec::as_slice);
            if runs.is_empty() {
                continue;
            }
            let (m0, m1) = {
                let (a, b) = (minor_at(j_lo), minor_at(j_hi));
                (a.min(b), a.max(b))
            };
            hidden_by_runs(runs, (m0, m1), minor_origin, o.minor, k, &mut fresh);
            if fresh.is_empty() {
                continue;
            }
            merge_hidden(&hidden, &fresh, &mut merged);
            std::mem::swap(&mut hidden, &mut merged);
            // Every slope of the octant, [0, 1], hidden: nothing further is visible.
            if let [only] = hidden.as_slice() {
                if !less((0, 1), only.lo) && less((1, 1), only.hi) {
                    break;
                }
            }
        }
    }
}

/// The eight octants of [`Occluders::visibility_from_cell`], as `(steep, major, minor)`.
const OCTANTS: [(bool, i64, i64); 8] = [
    (true, -1, -1),
    (true, -1, 1),
    (false, -1, -1),
    (false, 1, -1),
    (true, 1, -1),
    (true, 1, 1),
    (false, -1, 1),
    (false, 1, 1),
];

impl Occluders {
    /// Takes the obstacle cells `changed` (row-major indices whose value in `obstacle` changed)
    /// into the runs: the runs of their rows and columns are rebuilt, nothing else.
    pub fn update(&mut self, obstacle: &[bool], changed: &[usize]) {
        let (w, h) = (self.width as usize, self.height as usize);
        let runs_of = |cells: &mut dyn Iterator<Item = bool>| {
            let mut runs = Vec::new();
            let mut open: Option<i64> = None;
            let mut n = 0i64;
            for o in cells {
                match (o, open) {
                    (true, None) => open = Some(n),
                    (false, Some(first)) => {
                        runs.push((first, n - 1));
                        open = None;
                    }
                    _ => {}
                }
                n += 1;
            }
            if let Some(first) = open {
                runs.push((first, n - 1));
            }
            runs
        };
        let mut rows: Vec<usize> = changed.iter().map(|&i| i / w).collect();
        let mut cols: Vec<usize> = changed.iter().map(|&i| i % w).collect();
        rows.sort_unstable();
        rows.dedup();
        cols.sort_unstable();
        cols.dedup();
        for r in rows {
            let row = obstacle.get(r * w..(r + 1) * w).unwrap_or(&[]);
            let mut cells = (0..w).map(|c| row.get(c).copied().unwrap_or(false));
            if let Some(runs) = self.row_runs.get_mut(r) {
                *runs = runs_of(&mut cells);
            }
        }
        for c in cols {
            let mut cells = (0..h).map(|r| obstacle.get(r * w + c).copied().unwrap_or(false));
            if let Some(runs) = self.col_runs.get_mut(c) {
                *runs = runs_of(&mut cells);
            }
        }
    }

    /// Brings `visible`, the [`Self::visibility`] from `source_xy_m` before the obstacle cells
    /// `changed` changed (these runs already hold the change, see [`Self::update`]), up to date,
    /// and returns the cells whose visibility changed (sorted).
    ///
    /// Only the cells a changed cell can shadow are swept again: in each octant, those whose
    /// slope from the source lies in the union of the slope intervals the changed cells hide
    /// (their shadow cone, out to the map's edge). The work is that cone's area, not the map's
    /// (a change next to the source has a cone of nearly everything).
    pub fn update_visibility(
        &self,
        source_xy_m: (f64, f64),
        visible: &mut [bool],
        changed: &[usize],
    ) -> Vec<usize> {
        let Some((sr, sc)) = source_cell(&self.spec, source_xy_m) else {
            return Vec::new();
        };
        let w = self.width;
        // (index, value before): the cells swept again.
        let mut before: Vec<(usize, bool)> = Vec::new();
        for (steep, major, minor) in OCTANTS {
            let o = Octant {
                steep,
                major,
                minor,
            };
            // The hull of the slope intervals the changed cells of this octant hide.
            let mut window: Option<((i64, i64), (i64, i64))> = None;
            for &i in changed {
                let (r, c) = ((i as i64) / w, (i as i64) % w);
                let (dmajor, dminor) = if steep {
                    (r - sr, c - sc)
                } else {
                    (c - sc, r - sr)
                };
                let (k, j) = (dmajor * major, dminor * minor);
                if k < 1 || j < 0 || j > k {
                    continue;
                }
                let (lo, hi) = ((2 * j - 1, 2 * k), (2 * j + 1, 2 * k));
                window = Some(match window {
                    None => (lo, hi),
                    Some((a, b)) => (
                        if less(lo, a) { lo } else { a },
                        if less(b, hi) { hi } else { b },
                    ),
                });
            }
            let Some((a, b)) = window else {
                continue;
            };
            // Clear the cone's cells, remembering them, then sweep the cone alone.
            self.for_each_in_cone((sr, sc), o, (a, b), |index| {
                if let Some(v) = visible.get_mut(index) {
                    before.push((index, *v));
                    *v = false;
                }
            });
            self.cast((sr, sc), o, visible, 0, Some((a, b)));
        }
        // The source's own cell sees itself (it is in no cone, but stay exact).
        if (0..self.height).contains(&sr) && (0..self.width).contains(&sc) {
            if let Some(cell) = visible.get_mut((sr * w + sc) as usize) {
                *cell = true;
            }
        }
        // A cell on an octant's edge may have been swept twice: its first value is the old one.
        before.sort_by_key(|&(index, _)| index);
        before.dedup_by_key(|&mut (index, _)| index);
        before
            .into_iter()
            .filter(|&(index, old)| visible.get(index).is_some_and(|&v| v != old))
            .map(|(index, _)| index)
            .collect()
    }

    /// Calls `f` with the index of every grid cell of octant `o` (steps k ≥ 1) whose slope lies
    /// in `[a, b)`.
    fn for_each_in_cone(
        &self,
        (sr, sc): (i64, i64),
        o: Octant,
        (a, b): ((i64, i64), (i64, i64)),
        mut f: impl FnMut(usize),
    ) {
        let (w, h) = (self.width, self.height);
        let on_grid = |origin: i64, dir: i64, len: i64| {
            if dir > 0 {
                (-origin, len - 1 - origin)
            } else {
                (origin - (len - 1), origin)
            }
        };
        let ((k_lo, k_hi), (j_lo_grid, j_hi_grid)) = if o.steep {
            (on_grid(sr, o.major, h), on_grid(sc, o.minor, w))
        } else {
            (on_grid(sc, o.major, w), on_grid(sr, o.minor, h))
        };
        for k in k_lo.max(1)..=k_hi {
            let j0 = j_lo_grid.max(0).max(ceil_times(k, a));
            let j1 = j_hi_grid.min(k).min(ceil_times(k, b) - 1);
            for j in j0..=j1 {
                let (r, c) = if o.steep {
                    (sr + o.major * k, sc + o.minor * j)
                } else {
                    (sr + o.minor * j, sc + o.major * k)
                };
                if (0..h).contains(&r) && (0..w).contains(&c) {
                    f((r * w + c) as usize);
                }
            }
        }
    }
}

/// One of the eight octants around the source: `steep` when rows are the major axis, `major` and
/// `minor` the directions (±1) of the two axes. Octant cell `(k, j)`, `0 ≤ j ≤ k`, is the grid
/// cell `k` steps along the major axis and `j` along the minor one.
#[derive(Debug, Clone, Copy)]
struct Octant {
    steep: bool,
    major: i64,
    minor: i64,
}

/// A half-open interval of hidden slopes `[lo.0 / lo.1, hi.0 / hi.1)`.
#[derive(Debug, Clone, Copy)]
struct Hidden {
    lo: (i64, i64),
    hi: (i64, i64),
}

/// `a/b < c/d` for positive denominators.
fn less(a: (i64, i64), c: (i64, i64)) -> bool {
    a.0 * c.1 < c.0 * a.1
}

/// The smallest integer `j` with `j ≥ k · n / d` (`d > 0`).
fn ceil_times(k: i64, (n, d): (i64, i64)) -> i64 {
    let x = n * k;
    x.div_euclid(d) + i64::from(x.rem_euclid(d) != 0)
}

/// Into `fresh` (sorted), the slope intervals hidden by the obstacle runs of the line at step
/// `k`, within minor coordinates `m0..=m1`; the minor axis starts at `minor_origin` and goes in
/// direction `minor`.
fn hidden_by_runs(
    runs: &[(i64, i64)],
    (m0, m1): (i64, i64),
    minor_origin: i64,
    minor: i64,
    k: i64,
    fresh: &mut Vec<Hidden>,
) {
    fresh.clear();
    let first = runs.partition_point(|&(_, last)| last < m0);
    for &(a, b) in runs.get(first..).unwrap_or(&[]) {
        if a > m1 {
            break;
        }
        let (a, b) = (a.max(m0), b.min(m1));
        let (j0, j1) = if minor > 0 {
            (a - minor_origin, b - minor_origin)
        } else {
            (minor_origin - b, minor_origin - a)
        };
        fresh.push(Hidden {
            lo: (2 * j0 - 1, 2 * k),
            hi: (2 * j1 + 1, 2 * k),
        });
    }
    if minor < 0 {
        fresh.reverse();
    }
}

/// The union of two sorted lists of hidden intervals into `merged` (sorted, disjoint).
fn merge_hidden(hidden: &[Hidden], fresh: &[Hidden], merged: &mut Vec<Hidden>) {
    merged.clear();
    let (mut a, mut b) = (hidden.iter().peekable(), fresh.iter().peekable());
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(x), Some(y)) => {
                if less(y.lo, x.lo) {
                    b.next()
                } else {
                    a.next()
                }
            }
            (Some(_), None) => a.next(),
            (None, Some(_)) => b.next(),
            (None, None) => break,
        };
        if let Some(&span) = next {
            push_merged(merged, span);
        }
    }
}

/// Appends `span` to `out` (sorted by `lo`), merging it with the last one when they touch.
fn push_merged(out: &mut Vec<Hidden>, span: Hidden) {
    if let Some(last) = out.last_mut() {
        if !less(last.hi, span.lo) {
            if less(last.hi, span.hi) {
                last.hi = span.hi;
            }
            return;
        }
    }
    out.push(span);
}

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
    pub fn new(spec: &GridSpec, obstacle: &'a [bool], source_xy_m: (f64, f64)) -> Self {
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
        let dr = (r1 - r0).abs();
        let dc = (c1 - c0).abs();
        let sr = if r1 - r0 > 0 { 1 } else { -1 };
        let sc = if c1 - c0 > 0 { 1 } else { -1 };
        // skimage's loop: emit, then move along the minor axis while d ≥ 0, then one major step.
        // Point k is the state after k steps; the interior is k = 1 .. major − 1.
        let (major, minor, s_major, s_minor, steep) = if dr > dc {
            (dr, dc, sr, sc, true)
        } else {
            (dc, dr, sc, sr, false)
        };
        let (mut a, mut b) = if steep { (r0, c0) } else { (c0, r0) };
        let mut d = 2 * minor - major;
        for _ in 1..major {
            while d >= 0 {
                b += s_minor;
                d -= 2 * major;
            }
            a += s_major;
            d += 2 * minor;
            let (r, c) = if steep { (a, b) } else { (b, a) };
            if self.is_obstacle(r, c) {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn line(from: (i64, i64), to: (i64, i64)) -> Vec<(i64, i64)> {
        let mut cells = Vec::new();
        bresenham(from, to, |r, c| {
            cells.push((r, c));
            true
        });
        cells
    }

    #[test]
    fn matches_skimage_draw_line() {
        // skimage.draw.line(0, 0, 3, 7) -> rr [0 0 1 1 2 2 3 3], cc [0 1 2 3 4 5 6 7]
        assert_eq!(
            line((0, 0), (3, 7)),
            vec![
                (0, 0),
                (0, 1),
                (1, 2),
                (1, 3),
                (2, 4),
                (2, 5),
                (3, 6),
                (3, 7)
            ]
        );
        // skimage.draw.line(5, 1, 0, 3) -> rr [5 4 3 2 1 0], cc [1 1 2 2 3 3]
        assert_eq!(
            line((5, 1), (0, 3)),
            vec![(5, 1), (4, 1), (3, 2), (2, 2), (1, 3), (0, 3)]
        );
        assert_eq!(line((2, 2), (2, 2)), vec![(2, 2)]);
    }

    #[test]
    fn the_line_is_not_symmetric() {
        // The reason the direction is fixed: from the fire to the cell.
        // skimage.draw.line(0, 0, 1, 2): rr [0 1 1]; line(1, 2, 0, 0): rr [1 0 0].
        assert_eq!(line((0, 0), (1, 2)), vec![(0, 0), (1, 1), (1, 2)]);
        assert_eq!(line((1, 2), (0, 0)), vec![(1, 2), (0, 1), (0, 0)]);
    }

    #[test]
    fn end_cells_do_not_block() {
        let spec = GridSpec::new(5, 1, 1.0, 0.0, 0.0).unwrap();
        let mut obstacle = vec![true, false, false, false, true];
        assert!(clear(&spec, &obstacle, (0, 0), (0, 4)));
        obstacle[2] = true;
        assert!(!clear(&spec, &obstacle, (0, 0), (0, 4)));
        assert!(clear(&spec, &obstacle, (0, 1), (0, 2)));
    }

    proptest::proptest! {
        /// The fast rays decide exactly as the plain Bresenham walk, from inside and outside.
        #[test]
        fn rays_equal_the_plain_walk(
            w in 1usize..30, h in 1usize..30,
            cells in proptest::collection::vec(proptest::bool::weighted(0.15), 900),
            sx in -40.0f64..70.0, sy in -40.0f64..70.0,
        ) {
            let spec = GridSpec::new(w, h, 1.0, 0.0, 0.0).unwrap();
            let obstacle = &cells[..w * h];
            let rays = Rays::new(&spec, obstacle, (sx, sy));
            let from = (sy.floor() as i64, sx.floor() as i64);
            // Beyond four map sizes a source is visible by definition.
            let far = from.0.abs().max(from.1.abs()) > 4 * w.max(h) as i64;
            for i in 0..spec.len() {
                let to = spec.cell(i);
                let want = far || clear_signed(&spec, obstacle, from, to);
                proptest::prop_assert_eq!(rays.clear(to), want, "to {:?}", to);
            }
        }
    }

    /// A map with `n_walls` straight walls (horizontal, vertical or diagonal, some with a door)
    /// and a few boxes, as a building seen from above.
    fn walled_map(rng: &mut SplitMix64, w: usize, h: usize, n_walls: usize) -> Vec<bool> {
        let mut obstacle = vec![false; w * h];
        let mark = |r: f64, c: f64, obstacle: &mut Vec<bool>| {
            if r >= 0.0 && c >= 0.0 && (r as usize) < h && (c as usize) < w {
                obstacle[r as usize * w + c as usize] = true;
            }
        };
        for k in 0..n_walls {
            let (r0, c0) = (rng.range(0.0, h as f64), rng.range(0.0, w as f64));
            let len = rng.range(0.05, 0.3) * w.max(h) as f64;
            let (dr, dc) = match k % 4 {
                0 => (0.0, 1.0),
                1 => (1.0, 0.0),
                2 => (rng.range(-1.0, 1.0), 1.0),
                _ => (1.0, rng.range(-1.0, 1.0)),
            };
            let norm = (dr * dr + dc * dc).sqrt();
            let door = rng.range(0.2, 0.8) * len;
            let mut t = 0.0;
            while t < len {
                if (t - door).abs() > 4.0 || k % 3 != 0 {
                    mark(r0 + t * dr / norm, c0 + t * dc / norm, &mut obstacle);
                }
                t += 0.5;
            }
        }
        for _ in 0..n_walls / 2 {
            let (r0, c0) = (rng.range(0.0, h as f64), rng.range(0.0, w as f64));
            let side = rng.range(2.0, 0.03 * w.max(h) as f64 + 3.0);
            for i in 0..side as usize {
                for j in 0..side as usize {
                    mark(r0 + i as f64, c0 + j as f64, &mut obstacle);
                }
            }
        }
        obstacle
    }

    /// Cells where the linear sweep and the per-cell Bresenham rays disagree.
    fn n_differing(spec: &GridSpec, obstacle: &[bool], source_xy_m: (f64, f64)) -> usize {
        let rays = Rays::new(spec, obstacle, source_xy_m);
        let swept = visibility(spec, obstacle, source_xy_m);
        (0..spec.len())
            .filter(|&i| swept[i] != rays.clear(spec.cell(i)))
            .count()
    }

    /// The issue allows the linear mode to differ from Bresenham on 1 % of the cells (shadow
    /// edges); the exact shadow casting differs on none.
    #[test]
    fn the_linear_sweep_equals_bresenham_on_walled_maps() {
        let mut rng = SplitMix64::new(0x5EED);
        for (w, h, n_walls, n_maps) in [(40, 30, 6, 20), (200, 200, 12, 10), (320, 150, 20, 4)] {
            for _ in 0..n_maps {
                let spec = GridSpec::new(w, h, 0.1, 0.0, 0.0).unwrap();
                let obstacle = walled_map(&mut rng, w, h, n_walls);
                for _ in 0..3 {
                    // Fires on the grid, and now and then beyond its edge.
                    let x = rng.range(-0.2, 1.2) * w as f64 * 0.1;
                    let y = rng.range(-0.2, 1.2) * h as f64 * 0.1;
                    let differing = n_differing(&spec, &obstacle, (x, y));
                    assert_eq!(differing, 0, "{w}x{h}, fire at ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn the_linear_sweep_equals_bresenham_on_a_2000_by_2000_map() {
        let mut rng = SplitMix64::new(2000);
        let spec = GridSpec::new(2000, 2000, 0.1, -100.0, -100.0).unwrap();
        let obstacle = walled_map(&mut rng, 2000, 2000, 40);
        assert!(obstacle.iter().filter(|&&o| o).count() > 20_000);
        assert_eq!(n_differing(&spec, &obstacle, (10.0, 5.0)), 0);
    }

    #[test]
    fn the_linear_sweep_is_right_in_the_open_and_along_rows_and_columns() {
        let spec = GridSpec::new(23, 17, 1.0, 0.0, 0.0).unwrap();
        let mut obstacle = vec![false; spec.len()];
        // No obstacle: every cell sees the source, wherever it is.
        for source in [(11.5, 8.5), (0.5, 0.5), (-3.0, 30.0), (1e9, 0.0)] {
            assert!(visibility(&spec, &obstacle, source).iter().all(|&v| v));
        }
        // An obstacle on the source's row and one on its column shadow exactly what lies behind
        // them on that row and column; the source's own cell never blocks.
        obstacle[spec.index((8, 15))] = true;
        obstacle[spec.index((3, 11))] = true;
        obstacle[spec.index((8, 11))] = true;
        let seen = visibility(&spec, &obstacle, (11.5, 8.5));
        for col in 0..23 {
            assert_eq!(seen[spec.index((8, col))], col <= 15, "row 8, col {col}");
        }
        for row in 0..17 {
            assert_eq!(seen[spec.index((row, 11))], row >= 3, "row {row}, col 11");
        }
        // Beyond four map sizes the source is visible everywhere, as for the rays.
        obstacle.fill(true);
        assert!(visibility(&spec, &obstacle, (1e4, 0.0)).iter().all(|&v| v));
        assert!(!visibility(&spec, &obstacle, (11.5, 8.5))[spec.index((8, 13))]);
    }

    proptest::proptest! {
        /// On random clutter (every cell a shadow edge), from inside and outside the grid, the
        /// sweep decides exactly as the per-cell Bresenham walk.
        #[test]
        fn the_linear_sweep_equals_the_plain_walk(
            w in 1usize..40, h in 1usize..40,
            cells in proptest::collection::vec(proptest::bool::weighted(0.2), 1600),
            sx in -60.0f64..100.0, sy in -60.0f64..100.0,
        ) {
            let spec = GridSpec::new(w, h, 1.0, 0.0, 0.0).unwrap();
            let obstacle = &cells[..w * h];
            let seen = visibility(&spec, obstacle, (sx, sy));
            let from = (sy.floor() as i64, sx.floor() as i64);
            let far = from.0.abs().max(from.1.abs()) > 4 * w.max(h) as i64;
            for (i, &got) in seen.iter().enumerate() {
                let to = spec.cell(i);
                let want = far || clear_signed(&spec, obstacle, from, to);
                proptest::prop_assert_eq!(got, want, "to {:?}", to);
            }
        }
    }

    #[test]
    fn a_source_outside_the_map_is_traced_from_outside() {
        let spec = GridSpec::new(5, 1, 1.0, 0.0, 0.0).unwrap();
        let obstacle = vec![false, false, true, false, false];
        let rays = Rays::new(&spec, &obstacle, (-3.5, 0.5));
        assert!(!rays.clear((0, 4)));
        assert!(rays.clear((0, 1)));
        // Far away: taken as visible.
        assert!(Rays::new(&spec, &obstacle, (1e9, 0.5)).clear((0, 4)));
    }
}

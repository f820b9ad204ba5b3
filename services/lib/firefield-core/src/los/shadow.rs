//! Exact shadow casting ([`Occluders`]): line of sight from one source to every cell, linear in the cells, equal to the Bresenham definition.

use nalgebra::Point2;

use super::{PARALLEL_MIN_CELLS, source_cell};
use crate::grid::GridSpec;

/// The obstacle cells of a grid as runs along every row and every column, for
/// [`visibility`](Self::visibility) from any number of sources.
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

    /// [`visibility`](super::visibility) from the cell holding map point `source_xy_m`. Above
    /// [`PARALLEL_MIN_CELLS`] cells the two sides of the source's row are swept on two threads;
    /// the result does not depend on it.
    #[must_use]
    pub fn visibility(&self, source_xy_m: Point2<f64>) -> Vec<bool> {
        let mut visible = Vec::new();
        self.visibility_into(source_xy_m, &mut visible);
        visible
    }

    /// [`Self::visibility`] into `visible`, whose allocation is reused (a full field update
    /// that repeats does not fault in fresh pages for its masks).
    pub fn visibility_into(&self, source_xy_m: Point2<f64>, visible: &mut Vec<bool>) {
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
        source_xy_m: Point2<f64>,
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

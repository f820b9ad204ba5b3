//! Line of sight on the grid: the Bresenham line between two cells, exactly as
//! scikit-image's `skimage.draw.line` draws it (SPEC's reference), excluding both end cells.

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

/// Line of sight from a source outside the grid (an operator's fire beyond the map edge) to a
/// cell: the line is traced from the source's virtual cell. A source more than four map sizes
/// away is taken as visible (its flux is negligible and the line would be long).
#[must_use]
pub fn clear_from_outside(
    spec: &GridSpec,
    obstacle: &[bool],
    source_xy_m: (f64, f64),
    to: Cell,
) -> bool {
    let res = spec.resolution_m();
    let col = ((source_xy_m.0 - spec.origin_x_m()) / res).floor();
    let row = ((source_xy_m.1 - spec.origin_y_m()) / res).floor();
    let span = 4.0 * spec.width().max(spec.height()) as f64;
    if !(col.abs() <= span && row.abs() <= span) {
        return true;
    }
    clear_signed(spec, obstacle, (row as i64, col as i64), to)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // The reason SPEC fixes the direction: from the fire to the cell.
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

    #[test]
    fn a_source_outside_the_map_is_traced_from_outside() {
        let spec = GridSpec::new(5, 1, 1.0, 0.0, 0.0).unwrap();
        let obstacle = vec![false, false, true, false, false];
        assert!(!clear_from_outside(&spec, &obstacle, (-3.5, 0.5), (0, 4)));
        assert!(clear_from_outside(&spec, &obstacle, (-3.5, 0.5), (0, 1)));
        assert!(clear_from_outside(&spec, &obstacle, (1e9, 0.5), (0, 0)));
    }
}

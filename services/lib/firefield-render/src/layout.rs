//! Where everything goes in the picture, and the one mapping from map coordinates to pixels.
//!
//! The map sits at the top left, north up: map `x` grows to the right and map `y` grows up the
//! image, so grid row 0 is the bottom row of the map area. The colour bar is to its right, the
//! scale bar below it, the title (when there is one) above it.

use firefield_core::grid::{Cell, GridSpec};
use nalgebra::Point2;

use crate::RenderError;
use crate::draw::Rect;
use crate::font;

/// The map area is at most this many pixels a side: a larger request is clamped (fewer pixels
/// per cell) and a grid with more cells a side than this is downsampled (several cells per
/// pixel, each pixel showing the worst of its block).
pub const MAX_MAP_SIDE_PX: u32 = 4096;
/// No picture is wider or taller than this, margins included.
pub const MAX_IMAGE_SIDE_PX: u32 = 8192;
/// [`crate::default_px_per_cell`] aims at a map area about this wide.
pub const TARGET_MAP_SIDE_PX: u32 = 800;

/// Characters reserved for a tick label of the colour bar ("0.833 danger" at caution 3).
const LABEL_CHARS: u32 = 13;
/// Characters of the widest legend heading ("heat flux").
const HEADING_CHARS: u32 = 9;

/// The geometry of one picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Image size, pixels.
    pub width: u32,
    pub height: u32,
    /// The map area: its top-left pixel and its size.
    pub map_left: u32,
    pub map_top: u32,
    pub map_width: u32,
    pub map_height: u32,
    /// Pixels a side per output cell (1 when downsampling).
    pub px_per_cell: u32,
    /// Grid cells a side per output cell: 1, or the block size when downsampling.
    pub cells_per_px: u32,
    /// Integer scale of the 5 × 7 font (and of line widths and margins).
    pub text_scale: u32,
    /// Columns and rows of output cells (the grid divided by `cells_per_px`, rounded up).
    pub out_cols: usize,
    pub out_rows: usize,
    spec: GridSpec,
    has_title: bool,
    /// Height of the band under the title where the map and the legend sit (≥ the map).
    body_height: u32,
}

impl Layout {
    /// The layout of a picture of grid `spec` at `px_per_cell` (clamped so that the map area
    /// stays within [`MAX_MAP_SIDE_PX`]; a grid with more cells a side than that is
    /// downsampled), with a title band when `with_title`.
    pub fn new(spec: &GridSpec, px_per_cell: u32, with_title: bool) -> Result<Self, RenderError> {
        if px_per_cell == 0 {
            return Err(RenderError::ZeroScale);
        }
        let side = spec.width().max(spec.height()) as u64;
        let fit = u64::from(MAX_MAP_SIDE_PX) / side;
        let (ppc, block) = if fit >= 1 {
            (u64::from(px_per_cell).min(fit), 1)
        } else {
            (1, side.div_ceil(u64::from(MAX_MAP_SIDE_PX)))
        };
        // Both fit in u32: ppc ≤ MAX_MAP_SIDE_PX, block ≤ side / MAX_MAP_SIDE_PX + 1 ≤ 2^27.
        let (ppc, block) = (ppc as u32, block as u32);
        let out_cols = spec.width().div_ceil(block as usize);
        let out_rows = spec.height().div_ceil(block as usize);
        // out_cols · ppc ≤ MAX_MAP_SIDE_PX by construction of ppc and block.
        let map_width = out_cols as u32 * ppc;
        let map_height = out_rows as u32 * ppc;

        let s = (1 + map_width.max(map_height) / 600).clamp(1, 4);
        let pad = 6 * s;
        let glyph_h = font::GLYPH_HEIGHT * s;
        let title_band = if with_title {
            font::GLYPH_HEIGHT * (s + 1) + pad
        } else {
            0
        };
        let map_left = pad;
        let map_top = pad + title_band;
        let legend = LegendGeometry::widths(s);
        let body_height = map_height.max(legend.min_height);
        let bottom_band = pad + glyph_h + pad;
        let width = map_left + map_width + legend.gap + legend.width + pad;
        let height = map_top + body_height + bottom_band;
        // Within MAX_IMAGE_SIDE_PX: the margins at the largest text scale are a few hundred
        // pixels (tested below).
        Ok(Self {
            width,
            height,
            map_left,
            map_top,
            map_width,
            map_height,
            px_per_cell: ppc,
            cells_per_px: block,
            text_scale: s,
            out_cols,
            out_rows,
            spec: *spec,
            has_title: with_title,
            body_height,
        })
    }

    /// The layout [`crate::render_map`] uses for these layers at `px_per_cell`.
    pub fn of(layers: &crate::MapLayers<'_>, px_per_cell: u32) -> Result<Self, RenderError> {
        Self::new(&layers.spec, px_per_cell, layers.title.is_some())
    }

    /// The grid this layout draws.
    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Whether a title band is reserved above the map.
    #[must_use]
    pub fn has_title(&self) -> bool {
        self.has_title
    }

    /// Pixels per metre of the map area.
    #[must_use]
    pub fn px_per_m(&self) -> f64 {
        f64::from(self.px_per_cell) / (f64::from(self.cells_per_px) * self.spec.resolution_m())
    }

    /// Continuous image coordinates (`x` right, `y` down) of map point `(x_m, y_m)`; pixel
    /// `(i, j)` covers `[i, i + 1) × [j, j + 1)`. Points off the map give coordinates off the map
    /// area; the result is not clamped.
    #[must_use]
    pub fn pixel_of(&self, x_m: f64, y_m: f64) -> Point2<f64> {
        let k = self.px_per_m();
        let u = (x_m - self.spec.origin_x_m()) * k;
        let v = (y_m - self.spec.origin_y_m()) * k;
        Point2::new(
            f64::from(self.map_left) + u,
            f64::from(self.map_top) + f64::from(self.map_height) - v,
        )
    }

    /// The pixel showing map point `(x_m, y_m)`, `None` off the grid. Agrees with
    /// [`GridSpec::cell_of`]: the pixel lies in the block of the point's cell.
    #[must_use]
    pub fn pixel_at(&self, x_m: f64, y_m: f64) -> Option<(u32, u32)> {
        let (row, col) = self.spec.cell_of(x_m, y_m)?;
        let res = self.spec.resolution_m();
        let ppc = f64::from(self.px_per_cell);
        let frac_x = (x_m - self.spec.origin_x_m()) / res - col as f64;
        let frac_y = (y_m - self.spec.origin_y_m()) / res - row as f64;
        let max_sub = f64::from(self.px_per_cell - 1);
        let sub_x = (frac_x * ppc).floor().clamp(0.0, max_sub) as u32;
        let sub_y = (frac_y * ppc).floor().clamp(0.0, max_sub) as u32;
        let (top, left) = self.cell_block_corner((row, col));
        Some((left + sub_x, top + self.px_per_cell - 1 - sub_y))
    }

    /// `(top, left)` pixel of the output cell holding grid cell `(row, col)`.
    fn cell_block_corner(&self, (row, col): Cell) -> (u32, u32) {
        let b = self.cells_per_px as usize;
        let out_row = row / b;
        let out_col = col / b;
        let top = self.map_top + (self.out_rows - 1 - out_row) as u32 * self.px_per_cell;
        let left = self.map_left + out_col as u32 * self.px_per_cell;
        (top, left)
    }

    /// The pixels of output cell `(out_row, out_col)` (row 0 at the bottom).
    pub(crate) fn out_cell_rect(&self, out_row: usize, out_col: usize) -> Rect {
        let ppc = i64::from(self.px_per_cell);
        let top = i64::from(self.map_top) + (self.out_rows - 1 - out_row) as i64 * ppc;
        let left = i64::from(self.map_left) + out_col as i64 * ppc;
        Rect::new(left, top, ppc, ppc)
    }

    /// The map area.
    #[must_use]
    pub fn map_rect(&self) -> Rect {
        Rect::new(
            i64::from(self.map_left),
            i64::from(self.map_top),
            i64::from(self.map_width),
            i64::from(self.map_height),
        )
    }

    pub(crate) fn legend(&self) -> LegendGeometry {
        let s = self.text_scale;
        let w = LegendGeometry::widths(s);
        let left = self.map_left + self.map_width + w.gap;
        let line = (font::GLYPH_HEIGHT + 2) * s;
        let bar_top = self.map_top + 2 * line + 3 * s;
        // Half a label below the bar stays inside the body.
        let bar_bottom = self.map_top + self.body_height - font::GLYPH_HEIGHT * s / 2 - 1;
        LegendGeometry {
            left,
            top: self.map_top,
            line_height: line,
            bar_left: left,
            bar_top,
            bar_bottom: bar_bottom.max(bar_top + 1),
            ..w
        }
    }

    /// Top of the band below the map and the legend (scale bar and notes).
    pub(crate) fn bottom_band_top(&self) -> u32 {
        self.map_top + self.body_height
    }

    /// Outer padding, pixels.
    pub(crate) fn pad(&self) -> u32 {
        6 * self.text_scale
    }
}

/// Where the colour bar and its labels go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LegendGeometry {
    /// Gap between the map and the legend (room for the danger pointer).
    pub gap: u32,
    pub width: u32,
    pub min_height: u32,
    pub left: u32,
    pub top: u32,
    pub line_height: u32,
    pub bar_left: u32,
    pub bar_width: u32,
    pub bar_top: u32,
    pub bar_bottom: u32,
    pub tick_length: u32,
}

impl LegendGeometry {
    fn widths(s: u32) -> Self {
        let bar_width = 5 * s + 6;
        let tick_length = 2 * s + 1;
        let labels = bar_width
            + tick_length
            + 2 * s
            + font::text_width_px("0", s) * LABEL_CHARS
            + (LABEL_CHARS - 1) * s;
        let heading = font::ADVANCE * s * HEADING_CHARS;
        Self {
            gap: 6 * s + 6,
            width: labels.max(heading),
            min_height: 130 * s,
            left: 0,
            top: 0,
            line_height: 0,
            bar_left: 0,
            bar_width,
            bar_top: 0,
            bar_bottom: 0,
            tick_length,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(w: usize, h: usize) -> GridSpec {
        match GridSpec::new(w, h, 0.1, -1.0, -2.0) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    fn layout(s: &GridSpec, ppc: u32) -> Layout {
        match Layout::new(s, ppc, true) {
            Ok(l) => l,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn every_cell_maps_into_its_own_block_north_up() {
        let s = spec(7, 5);
        let l = layout(&s, 3);
        for i in 0..s.len() {
            let (row, col) = s.cell(i);
            let centre = s.centre((row, col));
            let Some((px, py)) = l.pixel_at(centre.x, centre.y) else {
                panic!("cell {i} off the picture")
            };
            assert_eq!(px, l.map_left + col as u32 * 3 + 1);
            assert_eq!(py, l.map_top + (4 - row as u32) * 3 + 1);
            let f = l.pixel_of(centre.x, centre.y);
            assert_eq!((f.x.floor() as u32, f.y.floor() as u32), (px, py));
        }
        assert_eq!(l.pixel_at(100.0, 0.0), None);
    }

    #[test]
    fn large_requests_are_clamped_and_huge_grids_downsampled() {
        let l = layout(&spec(1000, 10), 100);
        assert_eq!((l.px_per_cell, l.cells_per_px), (4, 1));
        assert_eq!(l.map_width, 4000);
        let l = layout(&spec(9000, 20), 1);
        assert_eq!((l.px_per_cell, l.cells_per_px), (1, 3));
        assert_eq!((l.map_width, l.map_height), (3000, 7));
        assert!(l.width <= MAX_IMAGE_SIDE_PX && l.height <= MAX_IMAGE_SIDE_PX);
        // The last, partial block still holds its cells.
        let s = spec(9000, 20);
        let centre = s.centre((19, 8999));
        assert_eq!(
            l.pixel_at(centre.x, centre.y),
            Some((l.map_left + 2999, l.map_top))
        );
    }

    #[test]
    fn the_largest_grid_fits_the_image_cap() {
        // The longest grid the core accepts: 25 M cells in one long strip.
        let l = layout(&spec(25_000, 1000), u32::MAX);
        assert!(l.map_width <= MAX_MAP_SIDE_PX);
        assert!(l.width <= MAX_IMAGE_SIDE_PX && l.height <= MAX_IMAGE_SIDE_PX);
        let l = layout(&spec(4096, 4096), 1);
        assert_eq!(l.text_scale, 4);
        assert!(l.width <= MAX_IMAGE_SIDE_PX && l.height <= MAX_IMAGE_SIDE_PX);
    }

    #[test]
    fn zero_scale_is_refused() {
        assert!(matches!(
            Layout::new(&spec(3, 3), 0, false),
            Err(RenderError::ZeroScale)
        ));
    }

    #[test]
    fn a_tiny_map_still_gets_a_readable_legend() {
        let l = layout(&spec(4, 4), 2);
        let g = l.legend();
        assert!(g.bar_bottom - g.bar_top >= 80, "{g:?}");
        assert!(l.height >= l.map_top + l.map_height);
    }
}

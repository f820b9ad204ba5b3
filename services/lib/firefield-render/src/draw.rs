//! The drawing primitives, all on one RGB8 canvas and all clipped to its clip rectangle: pixel,
//! blended pixel, rectangle, disc, (dashed) ring, thick line, filled triangle and bitmap text.
//!
//! Coordinates are image pixels, x right and y down; pixel `(i, j)` covers
//! `[i, i + 1) × [j, j + 1)` so its centre is `(i + 0.5, j + 0.5)`. Shapes given in continuous
//! coordinates cover the pixels whose centres they contain. Every primitive visits only pixels
//! inside the clip rectangle, so a shape far off the image (a fire 1 km away, a path pose at
//! 1e12 m) costs nothing and cannot loop for long.

use nalgebra::Point2;

use crate::font;

/// An RGB8 colour.
pub type Rgb = [u8; 3];

/// A half-open pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: i64,
    pub y0: i64,
    pub x1: i64,
    pub y1: i64,
}

impl Rect {
    #[must_use]
    pub fn new(x: i64, y: i64, width: i64, height: i64) -> Self {
        Self {
            x0: x,
            y0: y,
            x1: x + width,
            y1: y + height,
        }
    }

    fn intersect(self, other: Self) -> Self {
        Self {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        }
    }

    fn contains(self, x: i64, y: i64) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

/// Rows `y` (clipped to `[y0, y1)`) whose pixel centres lie within `[lo, hi]`.
fn rows_between(lo: f64, hi: f64, clip: Rect) -> std::ops::Range<i64> {
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return 0..0;
    }
    // Centre y + 0.5 ≥ lo  ⇔  y ≥ lo − 0.5.
    let first = (lo - 0.5).ceil().max(clip.y0 as f64) as i64;
    let last = ((hi - 0.5).floor().min(clip.y1 as f64 - 1.0)) as i64;
    first..last + 1
}

/// An RGB8 image being drawn on, row-major, top row first.
#[derive(Debug, Clone)]
pub struct Canvas {
    width: u32,
    height: u32,
    data: Vec<u8>,
    clip: Rect,
}

impl Canvas {
    /// A canvas filled with `background`.
    #[must_use]
    pub fn new(width: u32, height: u32, background: Rgb) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(n * 3);
        for _ in 0..n {
            data.extend_from_slice(&background);
        }
        Self {
            width,
            height,
            data,
            clip: Self::full(width, height),
        }
    }

    fn full(width: u32, height: u32) -> Rect {
        Rect::new(0, 0, i64::from(width), i64::from(height))
    }

    #[must_use]
    pub fn width(&self) -> u32 {
        self.width
    }

    #[must_use]
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, RGB8 row-major, top row first.
    #[must_use]
    pub fn into_data(self) -> Vec<u8> {
        self.data
    }

    /// Restricts drawing to `rect` (within the canvas).
    pub fn set_clip(&mut self, rect: Rect) {
        self.clip = rect.intersect(Self::full(self.width, self.height));
    }

    /// Lets drawing reach the whole canvas again.
    pub fn reset_clip(&mut self) {
        self.clip = Self::full(self.width, self.height);
    }

    fn offset(&self, x: i64, y: i64) -> Option<usize> {
        if self.clip.contains(x, y) {
            // Inside the clip, which lies inside the canvas: both are non-negative.
            Some((y as usize * self.width as usize + x as usize) * 3)
        } else {
            None
        }
    }

    /// The colour of a pixel, `None` outside the canvas.
    #[cfg(test)]
    #[must_use]
    pub fn get(&self, x: i64, y: i64) -> Option<Rgb> {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        let p = self.data.get(i..i + 3)?;
        Some([p[0], p[1], p[2]])
    }

    /// Sets one pixel (ignored outside the clip).
    pub fn put(&mut self, x: i64, y: i64, colour: Rgb) {
        let Some(i) = self.offset(x, y) else { return };
        if let Some(p) = self.data.get_mut(i..i + 3) {
            p.copy_from_slice(&colour);
        }
    }

    /// Fills the pixel rectangle `rect`.
    pub fn fill_rect(&mut self, rect: Rect, colour: Rgb) {
        let r = rect.intersect(self.clip);
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.put(x, y, colour);
            }
        }
    }

    /// Outlines the pixel rectangle `rect` with a line `thickness` pixels wide, inside it.
    pub fn stroke_rect(&mut self, rect: Rect, thickness: i64, colour: Rgb) {
        let t = thickness.max(1);
        let w = rect.x1 - rect.x0;
        let h = rect.y1 - rect.y0;
        self.fill_rect(Rect::new(rect.x0, rect.y0, w, t), colour);
        self.fill_rect(Rect::new(rect.x0, rect.y1 - t, w, t), colour);
        self.fill_rect(Rect::new(rect.x0, rect.y0, t, h), colour);
        self.fill_rect(Rect::new(rect.x1 - t, rect.y0, t, h), colour);
    }

    /// Fills the pixels of row `y` whose centres lie within `[lo, hi]`, passing each `x` to
    /// `keep` first.
    fn span(&mut self, y: i64, lo: f64, hi: f64, colour: Rgb, keep: &impl Fn(i64) -> bool) {
        if !(lo.is_finite() && hi.is_finite()) || hi < lo {
            return;
        }
        let first = (lo - 0.5).ceil().max(self.clip.x0 as f64) as i64;
        let last = (hi - 0.5).floor().min(self.clip.x1 as f64 - 1.0) as i64;
        for x in first..=last {
            if keep(x) {
                self.put(x, y, colour);
            }
        }
    }

    /// A filled disc of radius `r` pixels centred on `(cx, cy)`.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, colour: Rgb) {
        self.annulus(cx, cy, 0.0, r, colour, None);
    }

    /// A ring between radii `r_in` and `r_out` pixels. With `dash = Some((on, off))` only arcs
    /// of `on` pixels (measured along the mid radius) alternating with gaps of `off` are drawn.
    pub fn annulus(
        &mut self,
        cx: f64,
        cy: f64,
        r_in: f64,
        r_out: f64,
        colour: Rgb,
        dash: Option<(f64, f64)>,
    ) {
        if !(cx.is_finite() && cy.is_finite() && r_out.is_finite() && r_out > 0.0) {
            return;
        }
        let r_in = if r_in.is_finite() { r_in.max(0.0) } else { 0.0 };
        let r_mid = 0.5 * (r_in + r_out);
        let keep = |x: i64, y: i64| match dash {
            Some((on, off)) if on > 0.0 && off > 0.0 => {
                let angle = (y as f64 + 0.5 - cy).atan2(x as f64 + 0.5 - cx);
                // Arc length from angle −π, so the pattern is the same wherever the ring is cut.
                let s = (angle + std::f64::consts::PI) * r_mid;
                s.rem_euclid(on + off) < on
            }
            _ => true,
        };
        for y in rows_between(cy - r_out, cy + r_out, self.clip) {
            let dy = y as f64 + 0.5 - cy;
            let outer = (r_out * r_out - dy * dy).max(0.0).sqrt();
            let keep_row = |x: i64| keep(x, y);
            if dy.abs() < r_in && r_in > 0.0 {
                let inner = (r_in * r_in - dy * dy).max(0.0).sqrt();
                // Two spans, each side of the hole; the hole's own edge is left out.
                self.span(y, cx - outer, cx - inner - 1e-9, colour, &keep_row);
                self.span(y, cx + inner + 1e-9, cx + outer, colour, &keep_row);
            } else {
                self.span(y, cx - outer, cx + outer, colour, &keep_row);
            }
        }
    }

    /// A line `width` pixels thick from `from` to `to`: Bresenham between the pixels holding the
    /// two ends, stamping a `width × width` square at every step. The pixel holding each end
    /// point is always covered.
    pub fn line(&mut self, from: Point2<f64>, to: Point2<f64>, width: u32, colour: Rgb) {
        let w = i64::from(width.max(1));
        let margin = w as f64 + 1.0;
        let clip = self.clip;
        let Some((a, b)) = clip_segment(
            from,
            to,
            Point2::new(clip.x0 as f64 - margin, clip.y0 as f64 - margin),
            Point2::new(clip.x1 as f64 + margin, clip.y1 as f64 + margin),
        ) else {
            return;
        };
        let (mut x, mut y) = (a.x.floor() as i64, a.y.floor() as i64);
        let (xe, ye) = (b.x.floor() as i64, b.y.floor() as i64);
        let dx = (xe - x).abs();
        let dy = -(ye - y).abs();
        let sx = if x < xe { 1 } else { -1 };
        let sy = if y < ye { 1 } else { -1 };
        let mut err = dx + dy;
        let lo = -(w / 2);
        let hi = w - w / 2;
        loop {
            self.fill_rect(Rect::new(x + lo, y + lo, hi - lo, hi - lo), colour);
            if x == xe && y == ye {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// A filled triangle (either winding): the pixels whose centres lie inside or on it.
    pub fn triangle(&mut self, a: Point2<f64>, b: Point2<f64>, c: Point2<f64>, colour: Rgb) {
        let pts = [a, b, c];
        if pts.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return;
        }
        let edge = |p: Point2<f64>, q: Point2<f64>, r: Point2<f64>| {
            (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x)
        };
        let area = edge(a, b, c);
        if area == 0.0 {
            return;
        }
        let min_x = a.x.min(b.x).min(c.x);
        let max_x = a.x.max(b.x).max(c.x);
        for y in rows_between(a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y), self.clip) {
            let first = (min_x - 0.5).ceil().max(self.clip.x0 as f64) as i64;
            let last = (max_x - 0.5).floor().min(self.clip.x1 as f64 - 1.0) as i64;
            for x in first..=last {
                let p = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
                let (e0, e1, e2) = (edge(a, b, p), edge(b, c, p), edge(c, a, p));
                let inside = if area > 0.0 {
                    e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0
                } else {
                    e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0
                };
                if inside {
                    self.put(x, y, colour);
                }
            }
        }
    }

    /// Draws `text` with its top-left corner at `(x, y)`, each font pixel a `scale × scale`
    /// square. Returns the width drawn, in pixels.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: u32, colour: Rgb) -> u32 {
        let s = i64::from(scale.max(1));
        let mut pen = x;
        for c in text.chars() {
            if pen >= self.clip.x1 {
                // The rest of the text is off the clip.
                break;
            }
            let (g, _) = font::glyph(c);
            let drop = i64::from(font::drop_rows(c)) * s;
            for gy in 0..font::GLYPH_HEIGHT {
                for gx in 0..font::GLYPH_WIDTH {
                    if font::is_set(g, gx, gy) {
                        let px = pen + i64::from(gx) * s;
                        let py = y + drop + i64::from(gy) * s;
                        self.fill_rect(Rect::new(px, py, s, s), colour);
                    }
                }
            }
            pen += i64::from(font::ADVANCE) * s;
        }
        font::text_width_px(text, scale.max(1))
    }

    /// Text with a one-pixel halo of `halo` around every stroke, readable over any background.
    pub fn text_with_halo(
        &mut self,
        x: i64,
        y: i64,
        text: &str,
        scale: u32,
        colour: Rgb,
        halo: Rgb,
    ) -> u32 {
        for (dx, dy) in [
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (1, 1),
            (-1, 1),
            (1, -1),
        ] {
            self.text(x + dx, y + dy, text, scale, halo);
        }
        self.text(x, y, text, scale, colour)
    }
}

/// `under` blended towards `over` by `alpha` (clamped to [0, 1]).
#[must_use]
pub fn mix(under: Rgb, over: Rgb, alpha: f64) -> Rgb {
    let a = if alpha.is_finite() {
        alpha.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let ch = |u: u8, o: u8| (f64::from(u) + (f64::from(o) - f64::from(u)) * a).round() as u8;
    [
        ch(under[0], over[0]),
        ch(under[1], over[1]),
        ch(under[2], over[2]),
    ]
}

/// Liang–Barsky: the part of segment `p–q` inside the box `[lo, hi]`, `None` when it misses the
/// box or an end is not finite.
fn clip_segment(
    p: Point2<f64>,
    q: Point2<f64>,
    lo: Point2<f64>,
    hi: Point2<f64>,
) -> Option<(Point2<f64>, Point2<f64>)> {
    if !(p.x.is_finite() && p.y.is_finite() && q.x.is_finite() && q.y.is_finite()) {
        return None;
    }
    let (dx, dy) = (q.x - p.x, q.y - p.y);
    let mut t0 = 0.0_f64;
    let mut t1 = 1.0_f64;
    for (denominator, numerator) in [
        (-dx, p.x - lo.x),
        (dx, hi.x - p.x),
        (-dy, p.y - lo.y),
        (dy, hi.y - p.y),
    ] {
        if denominator == 0.0 {
            if numerator < 0.0 {
                return None;
            }
        } else {
            let t = numerator / denominator;
            if denominator < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((
        Point2::new(p.x + t0 * dx, p.y + t0 * dy),
        Point2::new(p.x + t1 * dx, p.y + t1 * dy),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    const BLACK: Rgb = [0, 0, 0];
    const WHITE: Rgb = [255, 255, 255];

    fn count(canvas: &Canvas, colour: Rgb) -> usize {
        let mut n = 0;
        for y in 0..i64::from(canvas.height()) {
            for x in 0..i64::from(canvas.width()) {
                if canvas.get(x, y) == Some(colour) {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn a_disc_covers_about_pi_r_squared_pixels() {
        let mut c = Canvas::new(64, 64, WHITE);
        c.disc(32.0, 32.0, 10.0, BLACK);
        let n = count(&c, BLACK) as f64;
        assert!((n - std::f64::consts::PI * 100.0).abs() < 20.0, "{n}");
        assert_eq!(c.get(32, 32), Some(BLACK));
        assert_eq!(c.get(32, 20), Some(WHITE));
    }

    #[test]
    fn a_dashed_ring_is_about_half_a_ring() {
        let mut solid = Canvas::new(100, 100, WHITE);
        solid.annulus(50.0, 50.0, 30.0, 32.0, BLACK, None);
        let mut dashed = Canvas::new(100, 100, WHITE);
        dashed.annulus(50.0, 50.0, 30.0, 32.0, BLACK, Some((6.0, 6.0)));
        let (s, d) = (count(&solid, BLACK) as f64, count(&dashed, BLACK) as f64);
        assert!(
            (s - 2.0 * std::f64::consts::PI * 31.0 * 2.0).abs() < 40.0,
            "{s}"
        );
        assert!((d / s - 0.5).abs() < 0.1, "{d} of {s}");
        // The centre stays clear.
        assert_eq!(solid.get(50, 50), Some(WHITE));
    }

    #[test]
    fn a_line_covers_both_ends_and_is_as_thick_as_asked() {
        let mut c = Canvas::new(40, 40, WHITE);
        c.line(Point2::new(5.5, 10.5), Point2::new(30.5, 10.5), 2, BLACK);
        assert_eq!(c.get(5, 10), Some(BLACK));
        assert_eq!(c.get(30, 10), Some(BLACK));
        let column: Vec<_> = (0..40).filter(|&y| c.get(17, y) == Some(BLACK)).collect();
        assert_eq!(column, vec![9, 10]);
    }

    #[test]
    fn far_away_and_broken_lines_cost_nothing() {
        let mut c = Canvas::new(20, 20, WHITE);
        c.line(Point2::new(-1e15, 5.0), Point2::new(1e15, 5.0), 2, BLACK);
        assert_eq!(c.get(10, 5), Some(BLACK));
        c.line(Point2::new(f64::NAN, 0.0), Point2::new(5.0, 5.0), 2, BLACK);
        c.line(Point2::new(1e12, 1e12), Point2::new(2e12, 2e12), 2, BLACK);
        c.disc(1e12, 0.0, 1e13, BLACK);
        c.disc(f64::INFINITY, 0.0, 3.0, BLACK);
    }

    #[test]
    fn drawing_stays_inside_the_clip() {
        let mut c = Canvas::new(20, 20, WHITE);
        c.set_clip(Rect::new(5, 5, 10, 10));
        c.fill_rect(Rect::new(0, 0, 20, 20), BLACK);
        assert_eq!(count(&c, BLACK), 100);
        assert_eq!(c.get(4, 4), Some(WHITE));
        c.reset_clip();
        c.put(0, 0, BLACK);
        assert_eq!(c.get(0, 0), Some(BLACK));
    }

    #[test]
    fn a_triangle_fills_either_winding() {
        let (right, down) = (Point2::new(20.0, 0.0), Point2::new(0.0, 20.0));
        for (b, c) in [(right, down), (down, right)] {
            let mut canvas = Canvas::new(20, 20, WHITE);
            canvas.triangle(Point2::origin(), b, c, BLACK);
            assert_eq!(canvas.get(2, 2), Some(BLACK));
            assert_eq!(canvas.get(18, 18), Some(WHITE));
        }
    }

    #[test]
    fn text_draws_its_glyphs_at_scale() {
        let mut c = Canvas::new(20, 20, WHITE);
        let w = c.text(1, 1, "1", 2, BLACK);
        assert_eq!(w, 10);
        // The stem of the '1' is column 2 of the glyph: pixels 5 and 6 at scale 2.
        assert!((1..15).all(|y| c.get(5, y) == Some(BLACK)));
        assert_eq!(c.get(1, 1), Some(WHITE));
    }

    #[test]
    fn mixing_is_linear_and_clamped() {
        assert_eq!(mix(BLACK, WHITE, 0.5), [128, 128, 128]);
        assert_eq!(mix(BLACK, WHITE, 2.0), WHITE);
        assert_eq!(mix(BLACK, WHITE, f64::NAN), BLACK);
    }
}

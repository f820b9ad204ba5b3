//! The composition of one picture: cells, overlays, legend, scale bar, title.

use std::fmt::Write as _;

use nalgebra::{Point2, Vector2};

use crate::colour::{
    self, DANGER_MARK, FIRE, FIRE_EDGE, FREE, GOAL, HeatScale, INK, OBSTACLE, OUTLINE, PATH,
    PATH_EDGE, ROBOT, SAFE_RING, START, format_number,
};
use crate::draw::{Canvas, Rect, mix};
use crate::font;
use crate::layout::Layout;
use crate::{MapLayers, RgbImage};

/// Draws a validated set of layers (lengths checked, threshold positive) on its layout.
pub(crate) fn render(layers: &MapLayers<'_>, layout: &Layout) -> RgbImage {
    let max_flux = layers.heat_flux_w_m2.map_or(0.0, |q| {
        q.iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, f32::max)
    });
    let scale = HeatScale::new(layers.q_danger_w_m2, f64::from(max_flux));
    let mut canvas = Canvas::new(layout.width, layout.height, FREE);

    draw_cells(&mut canvas, layout, layers, &scale);
    let map = layout.map_rect();
    canvas.stroke_rect(
        Rect::new(
            map.x0 - 1,
            map.y0 - 1,
            map.x1 - map.x0 + 2,
            map.y1 - map.y0 + 2,
        ),
        1,
        INK,
    );

    canvas.set_clip(map);
    draw_fires(&mut canvas, layout, layers);
    draw_path(&mut canvas, layout, layers.path);
    if let Some(goal) = layers.goal {
        draw_goal(&mut canvas, layout, goal);
    }
    if let Some(start) = layers.start {
        draw_start(&mut canvas, layout, start);
    }
    if let Some((x, y, yaw)) = layers.robot {
        draw_robot(&mut canvas, layout, x, y, yaw);
    }
    canvas.reset_clip();

    draw_legend(&mut canvas, layout, &scale);
    draw_scale_bar(&mut canvas, layout);
    if let Some(title) = layers.title {
        let s = layout.text_scale + 1;
        canvas.text(
            i64::from(layout.map_left),
            i64::from(layout.pad()),
            title,
            s,
            INK,
        );
    }
    RgbImage {
        width: canvas.width(),
        height: canvas.height(),
        data: canvas.into_data(),
    }
}

/// One output cell's worst values: largest occupancy (NaN when every cell is unknown), largest
/// flux, obstacle if any.
#[derive(Debug, Clone, Copy)]
struct Worst {
    occupancy: f32,
    flux_w_m2: f32,
    obstacle: bool,
}

fn draw_cells(canvas: &mut Canvas, layout: &Layout, layers: &MapLayers<'_>, scale: &HeatScale) {
    let spec = layout.spec();
    let b = layout.cells_per_px as usize;
    let mut worst = vec![
        Worst {
            occupancy: f32::NAN,
            flux_w_m2: 0.0,
            obstacle: false,
        };
        layout.out_cols * layout.out_rows
    ];
    for (i, &o) in layers.occupancy.iter().enumerate() {
        let (row, col) = spec.cell(i);
        let Some(w) = worst.get_mut((row / b) * layout.out_cols + col / b) else {
            continue;
        };
        // f32::max keeps the number when one side is NaN: unknown only if all are unknown.
        w.occupancy = w.occupancy.max(o);
        if let Some(&q) = layers.heat_flux_w_m2.and_then(|q| q.get(i)) {
            if q.is_finite() {
                w.flux_w_m2 = w.flux_w_m2.max(q);
            }
        }
        if layers.obstacle.and_then(|o| o.get(i)).copied() == Some(true) {
            w.obstacle = true;
        }
    }
    for (k, w) in worst.iter().enumerate() {
        let colour = if w.obstacle {
            OBSTACLE
        } else {
            let base = colour::occupancy_grey(w.occupancy);
            match scale.overlay(f64::from(w.flux_w_m2)) {
                Some((c, alpha)) => mix(base, c, alpha),
                None => base,
            }
        };
        let rect = layout.out_cell_rect(k / layout.out_cols, k % layout.out_cols);
        canvas.fill_rect(rect, colour);
    }
}

fn draw_fires(canvas: &mut Canvas, layout: &Layout, layers: &MapLayers<'_>) {
    let s = f64::from(layout.text_scale);
    let k = layout.px_per_m();
    let finite = |f: &&firefield_core::fire::Fire| {
        f.x_m.is_finite() && f.y_m.is_finite() && f.radius_m.is_finite() && f.power_w.is_finite()
    };
    // Rings first, so that no ring crosses another fire's disc.
    for fire in layers.fires.iter().filter(finite) {
        let c = layout.pixel_of(fire.x_m, fire.y_m);
        let d = fire.safe_distance_m(layers.q_danger_w_m2) * k;
        if d.is_finite() && d > 0.0 {
            let half = s.max(1.0);
            let dash = Some((6.0 * s + 4.0, 4.0 * s + 3.0));
            canvas.annulus(c.x, c.y, d - half - 1.0, d + half + 1.0, OUTLINE, dash);
            canvas.annulus(c.x, c.y, d - half, d + half, SAFE_RING, dash);
        }
    }
    for fire in layers.fires.iter().filter(finite) {
        let c = layout.pixel_of(fire.x_m, fire.y_m);
        let r = (fire.radius_m * k).max(2.0 * s + 1.0);
        canvas.disc(c.x, c.y, r + s.max(1.5), FIRE_EDGE);
        canvas.disc(c.x, c.y, r, FIRE);
        // The power label sits just outside the ring (or the disc), on the right.
        let d = fire.safe_distance_m(layers.q_danger_w_m2) * k;
        let beside = if d.is_finite() {
            r.max(d + 2.0 * s + 2.0)
        } else {
            r
        };
        let label = format!("{} kW", format_number(fire.power_w / 1000.0));
        let x = (c.x + beside + 2.0 * s + 2.0).round() as i64;
        let y = (c.y - 3.5 * s).round() as i64;
        canvas.text_with_halo(x, y, &label, layout.text_scale, INK, FREE);
    }
}

/// Width of the path line: 2 px, thicker on big pictures.
fn path_width(layout: &Layout) -> u32 {
    2 * (layout.text_scale / 2).max(1)
}

fn draw_path(canvas: &mut Canvas, layout: &Layout, path: &[Point2<f64>]) {
    let w = path_width(layout);
    let points: Vec<Point2<f64>> = path
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .map(|p| layout.pixel_of(p.x, p.y))
        .collect();
    if let [only] = points.as_slice() {
        canvas.line(*only, *only, w + 2, PATH_EDGE);
        canvas.line(*only, *only, w, PATH);
        return;
    }
    // The dark edge of the whole path first, so that no edge cuts across the line.
    for (width, colour) in [(w + 2, PATH_EDGE), (w, PATH)] {
        for pair in points.windows(2) {
            if let [a, b] = *pair {
                canvas.line(a, b, width, colour);
            }
        }
    }
}

/// A marker size: `metres` on the map, but never smaller than `min_px`.
fn marker_px(layout: &Layout, metres: f64, min_px: f64) -> f64 {
    (metres * layout.px_per_m()).max(min_px)
}

fn draw_start(canvas: &mut Canvas, layout: &Layout, start_m: Point2<f64>) {
    let c = layout.pixel_of(start_m.x, start_m.y);
    let s = f64::from(layout.text_scale);
    let r = marker_px(layout, 0.2, 3.0 * s + 2.0).min(12.0 * s);
    canvas.disc(c.x, c.y, r + 1.5, OUTLINE);
    canvas.disc(c.x, c.y, r, START);
}

fn draw_goal(canvas: &mut Canvas, layout: &Layout, goal_m: Point2<f64>) {
    let c = layout.pixel_of(goal_m.x, goal_m.y);
    let s = f64::from(layout.text_scale);
    let arm = marker_px(layout, 0.25, 4.0 * s + 2.0).min(14.0 * s);
    let w = 2 * layout.text_scale + 1;
    // The cross's two strokes, from their centre to their lower and upper right ends.
    let arms = [Vector2::new(arm, arm), Vector2::new(arm, -arm)];
    for (width, colour) in [(w + 2, FREE), (w, GOAL)] {
        for a in arms {
            canvas.line(c - a, c + a, width, colour);
        }
    }
}

fn draw_robot(canvas: &mut Canvas, layout: &Layout, x: f64, y: f64, yaw_rad: f64) {
    if !(x.is_finite() && y.is_finite() && yaw_rad.is_finite()) {
        return;
    }
    let c = layout.pixel_of(x, y);
    let s = f64::from(layout.text_scale);
    let length = marker_px(layout, 0.8, 8.0 * s + 6.0).min(40.0 * s);
    // Image y points down: map yaw turns counter-clockwise on the screen.
    let (dx, dy) = (yaw_rad.cos(), -yaw_rad.sin());
    let (nx, ny) = (-dy, dx);
    let corners = |grow: f64| {
        let l = length + grow;
        let tip = Point2::new(c.x + dx * 0.6 * l, c.y + dy * 0.6 * l);
        let back = Point2::new(c.x - dx * 0.4 * l, c.y - dy * 0.4 * l);
        let half = 0.35 * l;
        (
            tip,
            Point2::new(back.x + nx * half, back.y + ny * half),
            Point2::new(back.x - nx * half, back.y - ny * half),
        )
    };
    let (a, b, c) = corners(4.0);
    canvas.triangle(a, b, c, OUTLINE);
    let (a, b, c) = corners(0.0);
    canvas.triangle(a, b, c, ROBOT);
}

fn draw_legend(canvas: &mut Canvas, layout: &Layout, scale: &HeatScale) {
    let g = layout.legend();
    let s = layout.text_scale;
    let x = i64::from(g.left);
    let top = i64::from(g.top);
    canvas.text(x, top, "heat flux", s, INK);
    canvas.text(x, top + i64::from(g.line_height), "kW/m²", s, INK);

    let bar_left = i64::from(g.bar_left);
    let bar_w = i64::from(g.bar_width);
    let bar_top = i64::from(g.bar_top);
    let bar_bottom = i64::from(g.bar_bottom);
    let bar_h = (bar_bottom - bar_top) as f64;
    for y in bar_top..bar_bottom {
        let t = (bar_bottom as f64 - (y as f64 + 0.5)) / bar_h;
        // As a free cell of this flux looks on the map.
        let c = mix(FREE, colour::ramp(t), colour::overlay_alpha(t));
        canvas.fill_rect(Rect::new(bar_left, y, bar_w, 1), c);
    }
    canvas.stroke_rect(
        Rect::new(
            bar_left - 1,
            bar_top - 1,
            bar_w + 2,
            bar_bottom - bar_top + 2,
        ),
        1,
        INK,
    );

    let y_of = |q: f64| {
        let t = scale.position(q).unwrap_or(0.0);
        bar_bottom - (t * bar_h).round() as i64
    };
    let text_h = i64::from(font::GLYPH_HEIGHT * s);
    let tick = i64::from(g.tick_length);
    let label_x = bar_left + bar_w + tick + i64::from(2 * s);
    let y_danger = y_of(scale.q_danger_w_m2());
    let mut last_label: Option<i64> = None;
    let min_gap = text_h + i64::from(2 * s);
    for q in scale.ticks_w_m2() {
        let y = y_of(q);
        canvas.fill_rect(Rect::new(bar_left + bar_w, y, tick, 1), INK);
        let clear_of_danger = (y - y_danger).abs() >= min_gap;
        let clear_of_last = last_label.is_none_or(|l| (l - y).abs() >= min_gap);
        if clear_of_danger && clear_of_last {
            canvas.text(label_x, y - text_h / 2, &format_number(q / 1000.0), s, INK);
            last_label = Some(y);
        }
    }
    // The danger mark: a red line across the bar, a pointer on its left, a red label.
    let thick = i64::from(s.max(2));
    let (x_mark, w_mark) = (bar_left - tick, bar_w + 2 * tick);
    // A white edge above and below, so the red line stands out on the red part of the bar.
    canvas.fill_rect(
        Rect::new(x_mark, y_danger - thick / 2 - 1, w_mark, thick + 2),
        FREE,
    );
    canvas.fill_rect(
        Rect::new(x_mark, y_danger - thick / 2, w_mark, thick),
        DANGER_MARK,
    );
    let px = (bar_left - tick - 1) as f64;
    let yd = y_danger as f64;
    let p = f64::from(3 * s + 2);
    canvas.triangle(
        Point2::new(px, yd),
        Point2::new(px - p, yd - p),
        Point2::new(px - p, yd + p),
        DANGER_MARK,
    );
    let label = format!("{} danger", format_number(scale.q_danger_w_m2() / 1000.0));
    canvas.text(label_x, y_danger - text_h / 2, &label, s, DANGER_MARK);
}

/// Lengths the scale bar may show, m.
const SCALE_LENGTHS_M: [f64; 13] = [
    0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0,
];

/// 1 m when that is between `min_px` and `max_px` long; when 1 m is too long, the longest
/// round length that fits; when too short, the shortest round length of at least `min_px`.
fn scale_bar_length_m(px_per_m: f64, min_px: f64, max_px: f64) -> f64 {
    let px = |l: f64| l * px_per_m;
    if px(1.0) > max_px {
        SCALE_LENGTHS_M
            .iter()
            .rev()
            .find(|&&l| px(l) <= max_px)
            .copied()
            .unwrap_or(SCALE_LENGTHS_M[0])
    } else if px(1.0) < min_px {
        SCALE_LENGTHS_M
            .iter()
            .find(|&&l| px(l) >= min_px)
            .copied()
            .unwrap_or(SCALE_LENGTHS_M[SCALE_LENGTHS_M.len() - 1])
    } else {
        1.0
    }
}

fn draw_scale_bar(canvas: &mut Canvas, layout: &Layout) {
    let s = layout.text_scale;
    let k = layout.px_per_m();
    let min_px = f64::from(12 * s + 8);
    let max_px = (f64::from(layout.map_width) / 2.0).max(min_px);
    let length_m = scale_bar_length_m(k, min_px, max_px);
    let length_px = (length_m * k).round().max(1.0) as i64;
    let text_h = i64::from(font::GLYPH_HEIGHT * s);
    let x0 = i64::from(layout.map_left);
    let y_text = i64::from(layout.bottom_band_top() + layout.pad());
    let thick = i64::from(s + 1);
    let y_bar = y_text + text_h - thick;
    canvas.fill_rect(Rect::new(x0, y_bar, length_px, thick), INK);
    let tick_w = i64::from(s.max(1));
    for x in [x0, x0 + length_px - tick_w] {
        canvas.fill_rect(Rect::new(x, y_text, tick_w, text_h), INK);
    }
    let mut x = x0 + length_px + i64::from(3 * s);
    x += i64::from(canvas.text(x, y_text, &format!("{} m", format_number(length_m)), s, INK));
    let mut note = format!("   cell {} m", format_number(layout.spec().resolution_m()));
    if layout.cells_per_px > 1 {
        let b = layout.cells_per_px;
        // Writing to a String cannot fail.
        let _ = write!(note, ", 1 px = max of {b}x{b} cells");
    }
    canvas.text(x, y_text, &note, s, INK);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_bar_prefers_one_metre() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(scale_bar_length_m(40.0, 20.0, 400.0), 1.0));
        // 1 m is 2 px on a downsampled map: use 10 m (20 px).
        assert!(close(scale_bar_length_m(2.0, 20.0, 2000.0), 10.0));
        // 1 m is 500 px on a small zoomed map of 400 px: 0.2 m.
        assert!(close(scale_bar_length_m(500.0, 20.0, 200.0), 0.2));
    }
}

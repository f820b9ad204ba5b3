//! Colours: the fixed palette of the picture and the heat-flux colour map with its scale.
//!
//! The heat ramp is a hand-written, piecewise-linear cut of matplotlib's perceptually uniform
//! *inferno* map, run from its pale-yellow end (weak flux) to deep purple (strong flux) and
//! stopping short of inferno's black, so that "darker = more dangerous" holds across the whole
//! map (occupancy is grey, lethal dark, obstacles black) and a hot cell never looks like a wall.

use crate::draw::{Rgb, mix};

/// Free space (occupancy 0) and the picture background.
pub const FREE: Rgb = [255, 255, 255];
/// The darkest grey of the occupancy ramp, for occupancy just below 1 (passable, costly).
pub const COSTLY: Rgb = [120, 120, 120];
/// A lethal cell (occupancy ≥ 1) that is no geometric obstacle: a hazard or an inflated margin.
pub const LETHAL: Rgb = [60, 60, 60];
/// A geometric obstacle: the darkest thing on the map.
pub const OBSTACLE: Rgb = [0, 0, 0];
/// A cell whose occupancy is unknown (not a finite number).
pub const UNKNOWN: Rgb = [196, 206, 222];
/// The fire's hemisphere.
pub const FIRE: Rgb = [255, 72, 0];
/// Outline of the fire's hemisphere.
pub const FIRE_EDGE: Rgb = [255, 214, 0];
/// The dashes of the safe-distance ring.
pub const SAFE_RING: Rgb = [255, 255, 255];
/// The dark border around every light marker, so it reads over any background.
pub const OUTLINE: Rgb = [0, 0, 0];
/// The planned path.
pub const PATH: Rgb = [0, 229, 255];
/// The outline of the planned path.
pub const PATH_EDGE: Rgb = [0, 40, 90];
/// The start marker.
pub const START: Rgb = [0, 200, 70];
/// The goal marker.
pub const GOAL: Rgb = [30, 80, 255];
/// The robot's triangle.
pub const ROBOT: Rgb = [230, 0, 230];
/// Text, ticks, frames and the scale bar.
pub const INK: Rgb = [0, 0, 0];
/// The danger mark on the colour bar and its label.
pub const DANGER_MARK: Rgb = [220, 0, 0];

/// The ramp: `(t, colour)` knots, `t` from weak (0) to strong (1) flux. Colours are inferno's at
/// (from the top) 0.98, 0.88, 0.75, 0.62, 0.50, 0.36 and 0.22.
const RAMP: [(f64, Rgb); 7] = [
    (0.0, [252, 255, 164]),
    (1.0 / 6.0, [243, 228, 86]),
    (2.0 / 6.0, [251, 155, 6]),
    (3.0 / 6.0, [238, 106, 36]),
    (4.0 / 6.0, [188, 55, 84]),
    (5.0 / 6.0, [122, 28, 109]),
    (1.0, [72, 11, 106]),
];

/// The colour of the ramp at `t` (clamped to [0, 1]; NaN is the weak end).
#[must_use]
pub fn ramp(t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let mut previous = RAMP[0];
    for knot in RAMP {
        if t <= knot.0 {
            let span = knot.0 - previous.0;
            let a = if span > 0.0 {
                (t - previous.0) / span
            } else {
                1.0
            };
            return mix(previous.1, knot.1, a);
        }
        previous = knot;
    }
    previous.1
}

/// Ratio of the bottom of the scale to `q_danger`: cells below it are not coloured.
pub const SCALE_LOW_FRACTION: f64 = 0.01;
/// The top of the scale is at least this many times `q_danger`.
pub const SCALE_HIGH_FACTOR: f64 = 10.0;

/// The logarithmic heat-flux scale: from `0.01 · q_danger` (below it a cell is not coloured) to
/// `max(10 · q_danger, largest flux on the map)`, so with the default threshold `q_danger`
/// sits two thirds of the way up and pictures of successive frames share one scale.
// Units in field names, as STYLE asks, even though they then share a postfix.
#[allow(clippy::struct_field_names)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeatScale {
    low_w_m2: f64,
    high_w_m2: f64,
    q_danger_w_m2: f64,
}

impl HeatScale {
    /// The scale for threshold `q_danger_w_m2` (positive and finite, checked by the caller) and
    /// the largest finite flux on the map.
    #[must_use]
    pub fn new(q_danger_w_m2: f64, max_flux_w_m2: f64) -> Self {
        let low_w_m2 = q_danger_w_m2 * SCALE_LOW_FRACTION;
        let max = if max_flux_w_m2.is_finite() {
            max_flux_w_m2
        } else {
            0.0
        };
        Self {
            low_w_m2,
            high_w_m2: (q_danger_w_m2 * SCALE_HIGH_FACTOR).max(max),
            q_danger_w_m2,
        }
    }

    #[must_use]
    pub fn low_w_m2(&self) -> f64 {
        self.low_w_m2
    }

    #[must_use]
    pub fn high_w_m2(&self) -> f64 {
        self.high_w_m2
    }

    #[must_use]
    pub fn q_danger_w_m2(&self) -> f64 {
        self.q_danger_w_m2
    }

    /// Position of `q` on the scale in [0, 1], `None` below the bottom (or not a number).
    #[must_use]
    pub fn position(&self, q_w_m2: f64) -> Option<f64> {
        if !(q_w_m2 >= self.low_w_m2) {
            return None;
        }
        let t = (q_w_m2 / self.low_w_m2).ln() / (self.high_w_m2 / self.low_w_m2).ln();
        Some(t.clamp(0.0, 1.0))
    }

    /// The flux at scale position `t` in [0, 1].
    #[must_use]
    pub fn flux_at(&self, t: f64) -> f64 {
        self.low_w_m2 * (self.high_w_m2 / self.low_w_m2).powf(t.clamp(0.0, 1.0))
    }

    /// The colour and opacity a cell with flux `q` is overlaid with, `None` below the scale.
    /// The opacity rises from 0.25 at the bottom of the scale to 1 at 40 % of it (16 % of
    /// `q_danger` by default), so the weak far field tints the map and the danger zone hides it.
    #[must_use]
    pub fn overlay(&self, q_w_m2: f64) -> Option<(Rgb, f64)> {
        let t = self.position(q_w_m2)?;
        Some((ramp(t), overlay_alpha(t)))
    }

    /// Tick values of the colour bar in W/m²: 1, 2 and 5 times the powers of ten (in kW/m²)
    /// within the scale, lowest first.
    #[must_use]
    pub fn ticks_w_m2(&self) -> Vec<f64> {
        let low_kw = self.low_w_m2 / 1000.0;
        let high_kw = self.high_w_m2 / 1000.0;
        let first = low_kw.log10().floor() as i32;
        let last = high_kw.log10().ceil() as i32;
        let mut ticks = Vec::new();
        for k in first.clamp(-12, 12)..=last.clamp(-12, 12) {
            for m in [1.0, 2.0, 5.0] {
                // m / 10^|k| is correctly rounded, so the value prints as its short decimal.
                let v_kw = if k < 0 {
                    m / 10f64.powi(-k)
                } else {
                    m * 10f64.powi(k)
                };
                if v_kw >= low_kw * (1.0 - 1e-9) && v_kw <= high_kw * (1.0 + 1e-9) {
                    ticks.push(v_kw * 1000.0);
                }
            }
        }
        ticks
    }
}

/// Opacity of the heat overlay at scale position `t`.
#[must_use]
pub fn overlay_alpha(t: f64) -> f64 {
    0.25 + 0.75 * (t / 0.4).clamp(0.0, 1.0)
}

/// `value` with three significant digits, trailing zeros removed: 2.5, 0.05, 18.7, 250.
#[must_use]
pub fn format_number(value: f64) -> String {
    if !value.is_finite() {
        return format!("{value}");
    }
    if value == 0.0 {
        return "0".to_owned();
    }
    let magnitude = value.abs().log10().floor() as i32;
    let decimals = (2 - magnitude).clamp(0, 9) as usize;
    let text = format!("{value:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        text
    }
}

/// The grey of occupancy `o`: white at 0, fading to [`COSTLY`] just below 1, [`LETHAL`] from 1
/// up, [`UNKNOWN`] when not a number.
#[must_use]
pub fn occupancy_grey(o: f32) -> Rgb {
    if !o.is_finite() {
        UNKNOWN
    } else if o >= 1.0 {
        LETHAL
    } else {
        mix(FREE, COSTLY, f64::from(o.max(0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: Rgb) -> f64 {
        0.2126 * f64::from(c[0]) + 0.7152 * f64::from(c[1]) + 0.0722 * f64::from(c[2])
    }

    #[test]
    fn the_ramp_darkens_steadily_from_weak_to_strong() {
        let mut previous = f64::INFINITY;
        for i in 0..=100 {
            let l = luminance(ramp(f64::from(i) / 100.0));
            assert!(l < previous, "luminance not falling at {i}");
            previous = l;
        }
        // Strong flux stays clearly lighter than an obstacle.
        assert!(luminance(ramp(1.0)) > luminance(OBSTACLE) + 20.0);
        assert_eq!(ramp(-1.0), RAMP[0].1);
        assert_eq!(ramp(2.0), RAMP[6].1);
        assert_eq!(ramp(f64::NAN), RAMP[0].1);
    }

    #[test]
    fn the_scale_puts_the_threshold_two_thirds_up() {
        let s = HeatScale::new(2500.0, 18_700.0);
        assert!((s.low_w_m2() - 25.0).abs() < 1e-9);
        assert!((s.high_w_m2() - 25_000.0).abs() < 1e-9);
        let t = s.position(2500.0).unwrap_or(f64::NAN);
        assert!((t - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.flux_at(t) - 2500.0).abs() < 1e-6);
        assert_eq!(s.position(24.0), None);
        assert_eq!(s.position(f64::NAN), None);
        assert_eq!(s.position(1e9), Some(1.0));
        // A hotter map stretches the top.
        assert!((HeatScale::new(2500.0, 40_000.0).high_w_m2() - 40_000.0).abs() < 1e-9);
    }

    #[test]
    fn ticks_are_round_numbers_of_kw_per_m2() {
        let s = HeatScale::new(2500.0, 0.0);
        let labels: Vec<String> = s
            .ticks_w_m2()
            .iter()
            .map(|q| format_number(q / 1000.0))
            .collect();
        assert_eq!(
            labels,
            ["0.05", "0.1", "0.2", "0.5", "1", "2", "5", "10", "20"]
        );
    }

    #[test]
    fn numbers_print_with_three_significant_digits() {
        assert_eq!(format_number(2.5), "2.5");
        assert_eq!(format_number(0.05), "0.05");
        assert_eq!(format_number(18.749), "18.7");
        assert_eq!(format_number(250.0), "250");
        assert_eq!(format_number(1.0), "1");
        assert_eq!(format_number(0.0), "0");
        assert_eq!(format_number(-1.25), "-1.25");
    }

    #[test]
    fn occupancy_greys_order_free_costly_lethal_obstacle() {
        assert_eq!(occupancy_grey(0.0), FREE);
        assert_eq!(occupancy_grey(-0.5), FREE);
        assert_eq!(occupancy_grey(1.0), LETHAL);
        assert_eq!(occupancy_grey(f32::NAN), UNKNOWN);
        let half = occupancy_grey(0.5);
        assert!(luminance(half) < luminance(FREE) && luminance(half) > luminance(COSTLY));
        assert!(luminance(COSTLY) > luminance(LETHAL) && luminance(LETHAL) > luminance(OBSTACLE));
    }

    #[test]
    fn the_overlay_fades_in_and_becomes_opaque() {
        let s = HeatScale::new(2500.0, 0.0);
        assert_eq!(s.overlay(10.0), None);
        let (_, a_low) = s.overlay(25.0).unwrap_or(([0; 3], f64::NAN));
        let (_, a_danger) = s.overlay(2500.0).unwrap_or(([0; 3], f64::NAN));
        assert!((a_low - 0.25).abs() < 1e-9);
        assert!((a_danger - 1.0).abs() < 1e-12);
    }
}

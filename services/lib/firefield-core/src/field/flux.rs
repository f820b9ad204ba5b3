//! Line of sight, the heat-flux field of every fire, and the blended occupancy.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{Field, fit};
use crate::fire::{Fire, FluxKernel};
use crate::footprint;
use crate::grid::GridSpec;
use crate::los;

/// How line of sight between a fire and a cell is decided.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineOfSight {
    /// The paper's: one Bresenham line from the fire's cell to every cell; blocked when an
    /// obstacle cell lies strictly between the two. The definition; its cost grows with the
    /// cells times the map's width behind walls.
    #[default]
    Bresenham,
    /// The same decision as `Bresenham`, made by exact shadow casting ([`los::Occluders`]):
    /// linear in the cells, for large maps. Equal to `Bresenham` on every cell (tested against
    /// it on walled maps, random clutter and a 2000 × 2000 map).
    Linear,
    /// No occlusion at all (every cell sees every fire).
    None,
}

/// How one fire's line of sight is looked up, per cell.
enum Sight<'a> {
    /// Every cell sees the fire.
    All,
    /// Bresenham, per cell.
    Rays(los::Rays<'a>),
    /// Precomputed, row-major.
    Mask(Vec<bool>),
}

/// The heat-flux field of several fires: per cell, the sum of `q(r)` over the fires it sees,
/// `r` the 2D distance from the cell centre to the fire centre ([`FluxKernel`]). Also returns the
/// cells inside any fire's hemisphere (lethal whatever the threshold). The obstacles of a fire's
/// own footprint do not shade that fire ([`footprint`]).
///
/// Grids of at least [`los::PARALLEL_MIN_CELLS`] cells are computed row-parallel; every cell
/// is computed by the same arithmetic in the same order (the kernel's, fires summed in their
/// order), so the result is the same bit for bit.
#[must_use]
pub fn heat_flux(
    spec: &GridSpec,
    obstacle: &[bool],
    fires: &[Fire],
    mode: LineOfSight,
) -> (Vec<f32>, Vec<bool>) {
    let (w, h) = (spec.width(), spec.height());
    let parallel = spec.len() >= los::PARALLEL_MIN_CELLS;
    let occluders = (mode == LineOfSight::Linear).then(|| los::Occluders::new(spec, obstacle));
    // Each fire's obstacles, its own footprint cleared (a burning object does not shade itself).
    let seen: Vec<std::borrow::Cow<[bool]>> = match mode {
        LineOfSight::Bresenham => fires
            .iter()
            .map(|fire| footprint::obstacles_seen_by(spec, obstacle, fire))
            .collect(),
        LineOfSight::Linear | LineOfSight::None => Vec::new(),
    };
    let sight_of = |(k, fire): (usize, &Fire)| match (mode, &occluders) {
        (LineOfSight::Bresenham, _) => {
            let obstacle = seen.get(k).map_or(obstacle, |seen| &**seen);
            Sight::Rays(los::Rays::new(spec, obstacle, fire.xy_m()))
        }
        (LineOfSight::Linear, Some(occluders)) => {
            let mut visible = Vec::new();
            footprint::visibility_into(spec, obstacle, occluders, fire, &mut visible);
            Sight::Mask(visible)
        }
        (LineOfSight::Linear | LineOfSight::None, _) => Sight::All,
    };
    let sights: Vec<Sight> = if parallel && fires.len() > 1 {
        fires.par_iter().enumerate().map(sight_of).collect()
    } else {
        fires.iter().enumerate().map(sight_of).collect()
    };
    let kernels: Vec<FluxKernel> = fires.iter().map(Fire::flux_kernel).collect();
    // Cell-centre abscissae, as `spec.centre` computes them.
    let xs: Vec<f64> = (0..w).map(|col| spec.centre((0, col)).x).collect();
    let row_pass = |row: usize, flux: &mut [f32], inside: &mut [bool], sum: &mut Vec<f64>| {
        sum.clear();
        sum.resize(w, 0.0);
        let y = spec.centre((row, 0)).y;
        for (kernel, sight) in kernels.iter().zip(&sights) {
            let cells = sum.iter_mut().zip(&xs).zip(inside.iter_mut());
            // Branch-free, so that it vectorises; adding +0.0 leaves a sum (never -0.0, as it
            // starts at +0.0) unchanged, so this is `if visible { sum += q }` bit for bit.
            let add = |visible: bool, ((sum, &x), inside): ((&mut f64, &f64), &mut bool)| {
                let d2 = kernel.d2_m2(x, y);
                *inside |= kernel.is_inside(d2);
                let q = kernel.at_d2_w_m2(d2);
                *sum += if visible { q } else { 0.0 };
            };
            match sight {
                Sight::All => cells.for_each(|cell| add(true, cell)),
                Sight::Mask(mask) => {
                    let row_mask = mask.get(row * w..(row + 1) * w).unwrap_or(&[]);
                    cells
                        .zip(row_mask)
                        .for_each(|(cell, &visible)| add(visible, cell));
                }
                Sight::Rays(rays) => cells
                    .enumerate()
                    .for_each(|(col, cell)| add(rays.clear((row, col)), cell)),
            }
        }
        for (q, &sum) in flux.iter_mut().zip(sum.iter()) {
            *q = sum as f32;
        }
    };
    let mut flux = vec![0.0f32; spec.len()];
    let mut inside = vec![false; spec.len()];
    if parallel {
        flux.par_chunks_mut(w)
            .zip(inside.par_chunks_mut(w))
            .enumerate()
            .for_each_init(Vec::new, |sum, (row, (flux, inside))| {
                row_pass(row, flux, inside, sum);
            });
    } else {
        let mut sum = Vec::new();
        for (row, (flux, inside)) in flux.chunks_mut(w).zip(inside.chunks_mut(w)).enumerate() {
            row_pass(row, flux, inside, &mut sum);
        }
    }
    debug_assert_eq!(flux.len(), w * h);
    (flux, inside)
}

/// The heat flux, the inside of the fires and the blended occupancy of every cell in one
/// row-parallel pass into `field` (its buffers reused), from its spec, fires, parameters and
/// inflated obstacles and each fire's visibility mask (`None`: seen from everywhere): equal,
/// bit for bit, to [`heat_flux`] with those masks followed by [`blend_occupancy`] on `inflated`;
/// then the heat's inflation by the robot radius ([`Field::inflate_heat`]).
pub(crate) fn flux_and_occupancy_into(field: &mut Field, masks: &[Option<&[bool]>]) {
    flux_and_blend_into(field, masks);
    field.inflate_heat();
}

pub(crate) fn flux_and_blend_into(field: &mut Field, masks: &[Option<&[bool]>]) {
    let Field {
        spec,
        params,
        inflated,
        heat_flux_w_m2: flux,
        inside_fire: inside,
        occupancy,
        fires,
        ..
    } = field;
    let (spec, fires, inflated) = (&*spec, fires.as_slice(), inflated.as_slice());
    let q_danger_w_m2 = params.q_danger_w_m2();
    let w = spec.width();
    let xs: Vec<f64> = (0..w).map(|col| spec.centre((0, col)).x).collect();
    // Every value is written below.
    fit(flux, spec.len(), 0.0);
    fit(inside, spec.len(), false);
    fit(occupancy, spec.len(), 0.0);
    let q_danger_f32 = blend_in_f32(spec, fires, q_danger_w_m2);
    let row_pass = |row: usize, out: (&mut [f32], &mut [bool], &mut [f32]), sum: &mut Vec<f64>| {
        let (flux, inside, occupancy) = out;
        flux_row(spec, &xs, fires, masks, row, sum, inside);
        let blocked = inflated.get(row * w..(row + 1) * w).unwrap_or(&[]);
        let cells = flux
            .iter_mut()
            .zip(occupancy.iter_mut())
            .zip(sum.iter())
            .zip(blocked)
            .zip(inside.iter());
        // Computed for every cell, then selected: branch-free, so that the divisions
        // vectorise (the same value where it is taken).
        match q_danger_f32 {
            Some(q_danger) => {
                for ((((q, o), &s), &b), &i) in cells {
                    *q = s as f32;
                    let heat = (*q / q_danger).min(1.0);
                    *o = if b | i { 1.0 } else { heat };
                }
            }
            None => {
                for ((((q, o), &s), &b), &i) in cells {
                    *q = s as f32;
                    let heat = (f64::from(*q) / q_danger_w_m2).min(1.0) as f32;
                    *o = if b | i { 1.0 } else { heat };
                }
            }
        }
    };
    if spec.len() >= los::PARALLEL_MIN_CELLS {
        flux.par_chunks_mut(w)
            .zip(inside.par_chunks_mut(w))
            .zip(occupancy.par_chunks_mut(w))
            .enumerate()
            .for_each_init(Vec::new, |sum, (row, ((f, i), o))| {
                row_pass(row, (f, i, o), sum);
            });
    } else {
        let mut sum = Vec::new();
        for (row, ((f, i), o)) in flux
            .chunks_mut(w)
            .zip(inside.chunks_mut(w))
            .zip(occupancy.chunks_mut(w))
            .enumerate()
        {
            row_pass(row, (f, i, o), &mut sum);
        }
    }
}

/// `q_danger_w_m2` as an f32 when the blend `(f64::from(q) / q_danger).min(1.0) as f32` may be
/// computed as `(q / q_danger).min(1.0)` in f32 with the same bits for every flux `q` of this
/// map: `q_danger` is an f32 value and no quotient is subnormal (each flux is 0 or at least the
/// faintest fire's at the farthest cell). Then the f64 quotient rounded to f32 is the f32
/// quotient (double rounding is innocuous for a division when the wider format has at least
/// twice the bits of the narrower, 53 ≥ 2 · 24: Figueroa, "When is double rounding
/// innocuous?", 1995), and rounding commutes with `min(1.0)`. Half the divisions' time.
pub(crate) fn blend_in_f32(spec: &GridSpec, fires: &[Fire], q_danger_w_m2: f64) -> Option<f32> {
    let q_danger = q_danger_w_m2 as f32;
    // The same value, exactly (not within a tolerance).
    let exact = f64::from(q_danger).to_bits() == q_danger_w_m2.to_bits();
    if !(exact && q_danger_w_m2 >= 1e-30 && q_danger.is_finite()) {
        return None;
    }
    // The map's extent, one cell beyond every centre.
    let res = spec.resolution_m();
    let (x0, y0) = (spec.origin_x_m() - res, spec.origin_y_m() - res);
    let x1 = spec.origin_x_m() + (spec.width() as f64 + 1.0) * res;
    let y1 = spec.origin_y_m() + (spec.height() as f64 + 1.0) * res;
    let faintest = fires
        .iter()
        .map(|fire| {
            let kernel = fire.flux_kernel();
            let dx = (fire.x_m - x0).abs().max((fire.x_m - x1).abs());
            let dy = (fire.y_m - y0).abs().max((fire.y_m - y1).abs());
            // Twice the largest d², against rounding, and never below the hemisphere's r² (so
            // the kernel's own clamp leaves it as it is).
            kernel.at_d2_w_m2(2.0 * kernel.clamped_d2_m2(dx * dx + dy * dy))
        })
        .fold(f64::INFINITY, f64::min);
    // Quotients of 2^-100 and more are normal f32 values with room to spare.
    (faintest.is_finite() && faintest / q_danger_w_m2 >= 2f64.powi(-100) || fires.is_empty())
        .then_some(q_danger)
}

/// The f64 heat-flux sums of one row into `sum` (each fire's [`FluxKernel`], fires in order, as
/// [`heat_flux`] adds them) and the row's inside-a-fire flags into `inside`, which only a fire's
/// bounding box can set.
pub(crate) fn flux_row(
    spec: &GridSpec,
    xs: &[f64],
    fires: &[Fire],
    masks: &[Option<&[bool]>],
    row: usize,
    sum: &mut Vec<f64>,
    inside: &mut [bool],
) {
    let w = spec.width();
    sum.clear();
    sum.resize(w, 0.0);
    inside.fill(false);
    let y = spec.centre((row, 0)).y;
    for (k, fire) in fires.iter().enumerate() {
        let kernel = fire.flux_kernel();
        let q = |x: f64| kernel.at_w_m2(x, y);
        match masks.get(k).copied().flatten() {
            None => {
                for (s, &x) in sum.iter_mut().zip(xs) {
                    *s += q(x);
                }
            }
            Some(mask) => {
                const CHUNK: usize = 32;
                let row_mask = mask.get(row * w..(row + 1) * w).unwrap_or(&[]);
                let chunks = sum
                    .chunks_mut(CHUNK)
                    .zip(xs.chunks(CHUNK))
                    .zip(row_mask.chunks(CHUNK));
                for ((sum, xs), row_mask) in chunks {
                    // Adding +0.0 leaves a sum (never -0.0) unchanged: a stretch that does not
                    // see the fire is skipped, the others are summed branch-free.
                    if !row_mask.iter().fold(false, |any, &visible| any | visible) {
                        continue;
                    }
                    for ((s, &x), &visible) in sum.iter_mut().zip(xs).zip(row_mask) {
                        let q = q(x);
                        *s += if visible { q } else { 0.0 };
                    }
                }
            }
        }
        // Inside the hemisphere: only where |dy| < r and |dx| < r (then d2 ≥ r2 otherwise,
        // rounding being monotonic), one cell of margin for the column bounds.
        if (y - fire.y_m).abs() < fire.radius_m {
            let res = spec.resolution_m();
            let lo = ((fire.x_m - fire.radius_m - spec.origin_x_m()) / res).floor() - 1.0;
            let hi = ((fire.x_m + fire.radius_m - spec.origin_x_m()) / res).ceil() + 1.0;
            let lo = lo.clamp(0.0, w as f64) as usize;
            let hi = hi.clamp(0.0, w as f64) as usize;
            for col in lo..hi {
                if let (Some(&x), Some(cell)) = (xs.get(col), inside.get_mut(col)) {
                    *cell |= kernel.is_inside(kernel.d2_m2(x, y));
                }
            }
        }
    }
}

/// The blended occupancy `O = max(O_geom, min(T / q_danger, 1))`, with geometric obstacles
/// (already inflated) and the inside of every fire at 1.
#[must_use]
pub fn blend_occupancy(
    obstacle: &[bool],
    heat_flux_w_m2: &[f32],
    inside_fire: &[bool],
    q_danger_w_m2: f64,
) -> Vec<f32> {
    let blend = |((&obstacle, &q), &inside): ((&bool, &f32), &bool)| {
        if obstacle || inside {
            1.0
        } else {
            (f64::from(q) / q_danger_w_m2).min(1.0) as f32
        }
    };
    if obstacle.len() >= los::PARALLEL_MIN_CELLS {
        obstacle
            .par_iter()
            .zip(heat_flux_w_m2)
            .zip(inside_fire)
            .map(blend)
            .collect()
    } else {
        obstacle
            .iter()
            .zip(heat_flux_w_m2)
            .zip(inside_fire)
            .map(blend)
            .collect()
    }
}

/// The occluders of `obstacle` and every fire's visibility mask for `mode` (`Linear` and
/// `Bresenham` decide the same; `None` gives no masks), fires on two threads on large grids.
///
/// The masks go into `masks`, one per fire, reusing the allocations already there.
pub(crate) fn visibility_masks_into(
    spec: &GridSpec,
    obstacle: &[bool],
    fires: &[Fire],
    mode: LineOfSight,
    masks: &mut Vec<Option<Vec<bool>>>,
) -> Option<los::Occluders> {
    masks.resize_with(fires.len(), || None);
    if mode == LineOfSight::None {
        masks.fill(None);
        return None;
    }
    let occluders = los::Occluders::new(spec, obstacle);
    let sight = |(fire, mask): (&Fire, &mut Option<Vec<bool>>)| {
        let mask = mask.get_or_insert_with(Vec::new);
        footprint::visibility_into(spec, obstacle, &occluders, fire, mask);
    };
    if spec.len() >= los::PARALLEL_MIN_CELLS && fires.len() > 1 {
        fires.par_iter().zip(masks.par_iter_mut()).for_each(sight);
    } else {
        fires.iter().zip(masks.iter_mut()).for_each(sight);
    }
    Some(occluders)
}

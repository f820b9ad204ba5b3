//! The robot footprint's inflation: an exact Euclidean distance transform, linear in the
//! cells.

use crate::grid::GridSpec;

/// Marks every cell whose centre lies within `radius_m` of an obstacle cell's centre (exact
/// Euclidean distance transform, linear in the number of cells).
#[must_use]
pub fn inflate(spec: &GridSpec, obstacle: &[bool], radius_m: f64) -> Vec<bool> {
    let mut inflated = Vec::new();
    inflate_into(spec, obstacle, radius_m, &mut inflated);
    inflated
}

/// [`inflate`] into `inflated`, whose allocation is reused.
pub fn inflate_into(spec: &GridSpec, obstacle: &[bool], radius_m: f64, inflated: &mut Vec<bool>) {
    inflated.clear();
    if !(radius_m > 0.0) {
        inflated.extend_from_slice(obstacle);
        return;
    }
    let r_cells2 = (radius_m / spec.resolution_m()).powi(2) * (1.0 + 1e-9);
    inflated.reserve(spec.len());
    squared_distance_rows(spec, obstacle, |d2| {
        inflated.extend(d2.iter().map(|&d2| d2 <= r_cells2));
    });
}

/// Squared Euclidean distance, in cells², from every cell to the nearest `true` cell
/// (Felzenszwalb & Huttenlocher's separable transform); `f64::INFINITY` when there is none.
#[must_use]
pub fn squared_distance_cells(spec: &GridSpec, mask: &[bool]) -> Vec<f64> {
    let mut result = Vec::with_capacity(spec.len());
    squared_distance_rows(spec, mask, |d2| result.extend_from_slice(d2));
    result
}

/// [`squared_distance_cells`] handed to `each_row` one row at a time, in order.
pub(crate) fn squared_distance_rows(
    spec: &GridSpec,
    mask: &[bool],
    mut each_row: impl FnMut(&[f64]),
) {
    let (w, h) = (spec.width(), spec.height());
    // Pass 1, along each column: distance to the nearest marked cell in that column.
    let mut column = vec![f64::INFINITY; w * h];
    let mut f = vec![0.0; h.max(w)];
    let mut out = vec![0.0; h.max(w)];
    let mut scratch = Scratch::new(h.max(w));
    for col in 0..w {
        for row in 0..h {
            f[row] = if mask[row * w + col] {
                0.0
            } else {
                f64::INFINITY
            };
        }
        scratch.transform(&f[..h], &mut out[..h]);
        for row in 0..h {
            column[row * w + col] = out[row];
        }
    }
    // Pass 2, along each row.
    for row in 0..h {
        scratch.transform(&column[row * w..(row + 1) * w], &mut out[..w]);
        each_row(&out[..w]);
    }
}

/// Buffers of the 1D lower-envelope transform.
struct Scratch {
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            v: vec![0; n],
            z: vec![0.0; n + 1],
        }
    }

    /// `out[q] = min_p (q − p)² + f[p]`, with `f[p] = ∞` for unmarked cells.
    fn transform(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        // Only finite samples take part in the envelope.
        let mut k: isize = -1;
        for q in 0..n {
            if !f[q].is_finite() {
                continue;
            }
            let fq = f[q] + (q * q) as f64;
            loop {
                if k < 0 {
                    k = 0;
                    self.v[0] = q;
                    self.z[0] = f64::NEG_INFINITY;
                    self.z[1] = f64::INFINITY;
                    break;
                }
                let p = self.v[k as usize];
                let fp = f[p] + (p * p) as f64;
                let s = (fq - fp) / (2.0 * (q as f64 - p as f64));
                if s <= self.z[k as usize] {
                    k -= 1;
                    continue;
                }
                k += 1;
                self.v[k as usize] = q;
                self.z[k as usize] = s;
                self.z[k as usize + 1] = f64::INFINITY;
                break;
            }
        }
        if k < 0 {
            out.fill(f64::INFINITY);
            return;
        }
        let mut j = 0usize;
        for (q, o) in out.iter_mut().enumerate() {
            while self.z[j + 1] < q as f64 {
                j += 1;
            }
            let p = self.v[j];
            let d = q as f64 - p as f64;
            *o = d * d + f[p];
        }
    }
}

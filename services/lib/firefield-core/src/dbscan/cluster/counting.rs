//! Sweep 1 (`min_samples ≥ 3`): which points are core points; and, for any `min_samples`, the
//! pairs of points of small blocks.

use super::tables::{WINDOW, padded};
use super::{Buffers, MAX_LISTED, MERGE_GAP, MERGED_POINTS, Pairs, SMALL_BLOCK, Sweeps};
use crate::dbscan::grid::{ALL_ROWS, FORWARD_ROWS, Row, Rows};
use crate::reuse::{emptied, filled};

/// The points counted at a time between two checks of the count.
const CHUNK: usize = 16;

impl Sweeps<'_> {
    /// Calls `f(p, q)` once for each pair of distinct points within eps in small blocks.
    pub(super) fn small_pairs(&self, mut f: impl FnMut(usize, usize)) {
        let g = self.g;
        let (xs, ys, zs, in_big, eps2) =
            (&g.x[..], &g.y[..], &g.z[..], &self.in_big[..], self.eps2);
        // The pairs of point `a` with the points `lo..hi` not in big blocks.
        let scan = |a: usize, lo: usize, hi: usize, f: &mut dyn FnMut(usize, usize)| {
            if lo >= hi {
                return;
            }
            let (px, py, pz) = (xs[a], ys[a], zs[a]);
            let (cx, cy, cz, cb) = (&xs[lo..hi], &ys[lo..hi], &zs[lo..hi], &in_big[lo..hi]);
            for t in 0..cx.len() {
                let (dx, dy, dz) = (px - cx[t], py - cy[t], pz - cz[t]);
                if dx * dx + dy * dy + dz * dz <= eps2 && !cb[t] {
                    f(a, lo + t);
                }
            }
        };
        let mut rows = Rows::new(g, &FORWARD_ROWS);
        for j in 0..g.n_blocks() {
            let (p0, p1) = self.points_of((j as u32, j as u32 + 1));
            if p1 - p0 > SMALL_BLOCK {
                continue;
            }
            let merged = rows.forward_points(j);
            if let Some([(l1, h1), (l2, h2)]) =
                merged.filter(|r| r.iter().map(|(lo, hi)| hi - lo).sum::<usize>() <= MERGED_POINTS)
            {
                for a in p0..p1 {
                    scan(a, a + 1, p1, &mut f);
                    scan(a, l1, h1, &mut f);
                    scan(a, l2, h2, &mut f);
                }
                continue;
            }
            let mut pairs_with = |lo: usize, hi: usize| {
                for a in p0..p1 {
                    scan(a, lo.max(a + 1), hi, &mut f);
                }
            };
            // The forward rows (increasing, and so their blocks), with the points between two of
            // them when they are few (a few more distances, fewer loops): the blocks between two
            // rows are not neighbours, no pair with them is within eps. The points of big blocks
            // are skipped.
            let mut forward = rows.get(j);
            forward[0].blocks.0 = j as u32 + 1;
            forward[0].points.0 = p1;
            let mut segment = (p0, p1);
            let mut extend = |lo: usize, hi: usize| {
                if lo <= segment.1 + MERGE_GAP {
                    segment.1 = hi;
                } else {
                    pairs_with(segment.0, segment.1);
                    segment = (lo, hi);
                }
            };
            for row in forward {
                let (lo, hi) = row.points;
                if lo == hi {
                    continue;
                }
                if hi - lo <= SMALL_BLOCK {
                    // Its blocks are all small.
                    extend(lo, hi);
                    continue;
                }
                for i in row.blocks.0..row.blocks.1 {
                    let (q0, q1) = self.points_of((i, i + 1));
                    if q1 - q0 <= SMALL_BLOCK {
                        extend(q0, q1);
                    }
                }
            }
            pairs_with(segment.0, segment.1);
        }
    }

    /// Sweep 1 for `min_samples ≥ 3`: the core points, by sorted position, and pairs for the
    /// next sweeps, in the vectors of `buffers`.
    pub(super) fn core_points(
        &self,
        min_samples: u32,
        buffers: &mut Buffers,
    ) -> (Vec<bool>, Pairs) {
        let g = self.g;
        let n = g.x.len();
        // Small blocks: their points' neighbours among small blocks, pair by pair.
        let mut count = filled(&mut buffers.count, n, 1);
        let mut found = Pairs {
            pairs: emptied(&mut buffers.pairs),
            search: emptied(&mut buffers.search),
        };
        self.small_pairs(|p, q| {
            count[p] += 1;
            count[q] += 1;
            found.pairs.push((p as u32, q as u32));
        });
        // Big blocks: the points of their sparse cells count their neighbours; the points of
        // small blocks around get their neighbours in the big block.
        let mut core = filled(&mut buffers.core, n, false);
        let mut counts = emptied(&mut buffers.counts);
        let mut unlisted = emptied(&mut buffers.unlisted);
        let mut rows = Rows::new(g, &ALL_ROWS);
        for j in 0..g.n_blocks() {
            let own = (j as u32, j as u32 + 1);
            let (b0, b1) = self.points_of(own);
            if b1 - b0 <= SMALL_BLOCK {
                continue;
            }
            let ranges = rows.get(j);
            // The points of the block by half cell (in a 6 × 6 × 6 array, with a margin): a lower
            // bound of each point's neighbours, those in the 27 half cells around its own, enough
            // for many points of a dense neighbourhood (if the block has enough points).
            let mut window = [0u32; 216];
            let mut window_done = false;
            for a in self.slots_of(own) {
                let (p0, p1) = self.slot_range(a);
                if (p1 - p0) as u32 >= min_samples {
                    core[p0..p1].fill(true);
                    continue;
                }
                // The slot's own points are all within eps.
                counts.clear();
                counts.resize(p1 - p0, (p1 - p0) as u32);
                let mut left = p1 - p0;
                if b1 - b0 >= min_samples as usize {
                    if !window_done {
                        for &h in &g.half[b0..b1] {
                            window[padded(h)] += 1;
                        }
                        window_done = true;
                    }
                    for (c, &h) in counts.iter_mut().zip(&g.half[p0..p1]) {
                        let centre = padded(h);
                        let sum: u32 = WINDOW
                            .iter()
                            .map(|&o| window[(centre as isize + o) as usize])
                            .sum();
                        if sum >= min_samples {
                            *c = min_samples;
                            left -= 1;
                        }
                    }
                }
                if left > 0 {
                    self.slot_reaches(a, j, &ranges, min_samples, &mut counts);
                }
                for (i, &c) in (p0..p1).zip(counts.iter()) {
                    core[i] = c >= min_samples;
                    if !core[i] {
                        found.search.push(i as u32);
                    }
                }
            }
            self.small_around(
                own,
                &ranges,
                min_samples,
                &mut count,
                &mut found,
                &mut unlisted,
            );
        }
        for j in 0..g.n_blocks() {
            let (b0, b1) = self.points_of((j as u32, j as u32 + 1));
            if b1 - b0 <= SMALL_BLOCK {
                for i in b0..b1 {
                    core[i] = count[i] >= min_samples;
                }
            }
        }
        found
            .search
            .extend(unlisted.iter().copied().filter(|&q| !core[q as usize]));
        found.search.sort_unstable();
        found.search.dedup();
        (buffers.count, buffers.counts, buffers.unlisted) = (count, counts, unlisted);
        (core, found)
    }

    /// Adds to the counts of the points of the small blocks among `rows` (those of block `own`,
    /// big) their neighbours in block `own`; for a point not yet a core point after it, keeps
    /// them (fewer than `min_samples`) in `found`, or the point in `unlisted` if `min_samples` is
    /// above `MAX_LISTED`.
    fn small_around(
        &self,
        own: (u32, u32),
        rows: &[Row; 9],
        min_samples: u32,
        count: &mut [u32],
        found: &mut Pairs,
        unlisted: &mut Vec<u32>,
    ) {
        let (b0, b1) = self.points_of(own);
        for row in rows {
            for i in row.blocks.0..row.blocks.1 {
                let (q0, q1) = self.points_of((i, i + 1));
                if q1 - q0 > SMALL_BLOCK {
                    continue;
                }
                for (q, n) in (q0..q1).zip(&mut count[q0..q1]) {
                    if *n >= min_samples {
                        // A core point already: its neighbours are not needed.
                        continue;
                    }
                    let pq = self.point(q);
                    let c = self.count_near(pq, b0, b1);
                    if c == 0 {
                        continue;
                    }
                    if *n + c < min_samples {
                        if min_samples <= MAX_LISTED {
                            found.pairs.extend(
                                (b0..b1)
                                    .filter(|&p| self.d2(pq, p) <= self.eps2)
                                    .map(|p| (q as u32, p as u32)),
                            );
                        } else {
                            unlisted.push(q as u32);
                        }
                    }
                    *n += c;
                }
            }
        }
    }

    /// Counts the neighbours of the points of slot `a` (in block `j`, with fewer than
    /// `min_samples` points) whose `counts` are below `min_samples`, from scratch, in the blocks
    /// `rows` around (contiguous points: a tight loop), the own block first, until they reach
    /// `min_samples`.
    fn slot_reaches(
        &self,
        a: u32,
        j: usize,
        rows: &[Row; 9],
        min_samples: u32,
        counts: &mut [u32],
    ) {
        let (p0, _) = self.slot_range(a);
        let (b0, b1) = self.points_of((j as u32, j as u32 + 1));
        let row0 = rows[0].points;
        let ranges = [(b0, b1), (row0.0, b0), (b1, row0.1)]
            .into_iter()
            .chain(rows[1..].iter().map(|r| r.points));
        let ranges: [(usize, usize); 11] = {
            let mut all = [(0, 0); 11];
            for (slot, range) in all.iter_mut().zip(ranges) {
                *slot = range;
            }
            all
        };
        let g = self.g;
        reach_counts(
            (&g.x, &g.y, &g.z),
            p0,
            &ranges,
            (min_samples, self.eps2),
            counts,
        );
    }
}

/// [`Sweeps::slot_reaches`]' counts: for each point `p0 + t` whose `counts[t]` is below
/// `min_samples`, its neighbours within `eps2` (squared) among the points of `ranges`, in
/// chunks of [`CHUNK`] until they reach `min_samples`. [`reach_counts_portable`] compiled for
/// AVX-512, for AVX2 and for the baseline (SSE2), the first the CPU has, as
/// `registration::kernel::pixel_codes`: a chunk is then one or two vector steps instead of four.
/// The counts are the same on every instruction set: a subtraction, products, sums and a
/// comparison, each correctly rounded, nothing fused
/// (`reach_counts_are_the_same_on_every_instruction_set`).
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn reach_counts(
    points: (&[f64], &[f64], &[f64]),
    p0: usize,
    ranges: &[(usize, usize); 11],
    params: (u32, f64),
    counts: &mut [u32],
) {
    reach_counts_portable(points, p0, ranges, params, counts);
}

/// [`reach_counts`] (always inlined: in a build for a CPU of its own, a call would run this
/// baseline one instead).
#[allow(clippy::inline_always)]
#[inline(always)]
fn reach_counts_portable(
    (xs, ys, zs): (&[f64], &[f64], &[f64]),
    p0: usize,
    ranges: &[(usize, usize); 11],
    (min_samples, eps2): (u32, f64),
    counts: &mut [u32],
) {
    for (t, c) in counts.iter_mut().enumerate() {
        if *c >= min_samples {
            continue;
        }
        let i = p0 + t;
        let (Some(&x), Some(&y), Some(&z)) = (xs.get(i), ys.get(i), zs.get(i)) else {
            continue;
        };
        let mut n = 0;
        'ranges: for &(lo, hi) in ranges {
            // By chunks, to stop soon after `min_samples`.
            let mut at = lo;
            while at < hi {
                let end = (at + CHUNK).min(hi);
                let (Some(cx), Some(cy), Some(cz)) =
                    (xs.get(at..end), ys.get(at..end), zs.get(at..end))
                else {
                    break 'ranges;
                };
                for ((&qx, &qy), &qz) in cx.iter().zip(cy).zip(cz) {
                    let (dx, dy, dz) = (x - qx, y - qy, z - qz);
                    n += u32::from(dx * dx + dy * dy + dz * dz <= eps2);
                }
                if n >= min_samples {
                    break 'ranges;
                }
                at = end;
            }
        }
        *c = n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_counts_are_the_same_on_every_instruction_set() {
        // The counts of the build the CPU chose (AVX-512 or AVX2 where there is one), of AVX2
        // and of the baseline, on points at random and points whose distance is eps to the ulp
        // (where a fused multiply-add, or another order of the sums, would round the other way).
        #[multiversion::multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
        fn reach_counts_avx2(
            points: (&[f64], &[f64], &[f64]),
            p0: usize,
            ranges: &[(usize, usize); 11],
            params: (u32, f64),
            counts: &mut [u32],
        ) {
            reach_counts_portable(points, p0, ranges, params, counts);
        }
        let mut rng = crate::rng::SplitMix64::new(5);
        let eps = 0.5_f64;
        let n = 3000;
        let (mut xs, mut ys, mut zs) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..n {
            let (x, y, z) = (
                rng.range(0.0, 1.5),
                rng.range(0.0, 1.5),
                rng.range(0.0, 1.5),
            );
            xs.push(x);
            ys.push(y);
            zs.push(z);
            if k % 3 == 0 {
                // A point at eps from the last along a random direction, to the last bits.
                let (a, b) = (rng.range(0.0, 6.3), rng.range(-1.5, 1.5));
                xs.push(x + eps * a.cos() * b.cos());
                ys.push(y + eps * a.sin() * b.cos());
                zs.push(z + eps * b.sin());
            }
        }
        let len = xs.len();
        let ranges: [(usize, usize); 11] =
            std::array::from_fn(|k| (k * len / 11, ((k + 1) * len / 11).min(len)));
        let points = (&xs[..], &ys[..], &zs[..]);
        let mut differ = 0;
        for min_samples in [3, 10, 40, 5000] {
            let start = vec![0u32; len];
            let mut chosen = start.clone();
            reach_counts(points, 0, &ranges, (min_samples, eps * eps), &mut chosen);
            let mut avx2 = start.clone();
            reach_counts_avx2(points, 0, &ranges, (min_samples, eps * eps), &mut avx2);
            let mut baseline = start;
            reach_counts_portable(points, 0, &ranges, (min_samples, eps * eps), &mut baseline);
            assert_eq!(chosen, baseline, "min_samples {min_samples}");
            assert_eq!(avx2, baseline, "min_samples {min_samples}");
            // The counts stop at min_samples, and are all the neighbours below it.
            for (i, &c) in baseline.iter().enumerate() {
                let all = (0..len)
                    .filter(|&j| {
                        let (dx, dy, dz) = (xs[i] - xs[j], ys[i] - ys[j], zs[i] - zs[j]);
                        dx * dx + dy * dy + dz * dz <= eps * eps
                    })
                    .count() as u32;
                assert!(
                    c == all || (c >= min_samples && c <= all),
                    "{i}: {c} of {all}"
                );
                differ += usize::from(c != all);
            }
        }
        assert!(differ > 1000, "{differ} counts stopped early");
    }
}

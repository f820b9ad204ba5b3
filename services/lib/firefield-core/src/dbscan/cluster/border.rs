//! Sweep 4 (`min_samples ≥ 3`): the labels of the border points.

use super::{NOISE, Pairs, Sweeps};
use crate::dbscan::grid::{ALL_ROWS, Rows};

impl Sweeps<'_> {
    /// Sweep 4: the label of every non-core point with core points within eps, from the clusters
    /// of the core points by sorted position (`NOISE` elsewhere) and of the slots.
    pub(super) fn border_points(
        &self,
        found: &Pairs,
        (point_cluster, slot_cluster): (&[i32], &[i32]),
        candidates: &mut Vec<(i32, u32)>,
        labels: &mut [i32],
    ) {
        let g = self.g;
        // The pairs: a core point's cluster for the other one, if it is not.
        let mut offer = |border: u32, c: i32| {
            let label = &mut labels[g.order[border as usize] as usize];
            if *label == NOISE || c < *label {
                *label = c;
            }
        };
        for &(p, q) in &found.pairs {
            let (cp, cq) = (point_cluster[p as usize], point_cluster[q as usize]);
            if cp == NOISE && cq != NOISE {
                offer(p, cq);
            } else if cq == NOISE && cp != NOISE {
                offer(q, cp);
            }
        }
        let borders = found;
        // The others (in dense neighbourhoods): the lowest cluster among the cells holding core
        // points within reach, those of a higher cluster than the best so far skipped.
        let mut rows = Rows::new(g, &ALL_ROWS);
        let mut next = 0;
        for j in 0..g.n_blocks() {
            let (_, b1) = self.points_of((j as u32, j as u32 + 1));
            if next == borders.search.len() || borders.search[next] as usize >= b1 {
                continue;
            }
            candidates.clear();
            for range in rows.get(j) {
                for b in self.slots_of(range.blocks) {
                    if self.n_core[b as usize] > 0 {
                        candidates.push((slot_cluster[b as usize], b));
                    }
                }
            }
            while next < borders.search.len() && (borders.search[next] as usize) < b1 {
                let i = borders.search[next] as usize;
                next += 1;
                let p = self.point(i);
                let mut best = i32::MAX;
                for &(c, b) in candidates.iter() {
                    if c < best && self.point_near_slot(p, b) {
                        best = c;
                    }
                }
                if best != i32::MAX {
                    labels[g.order[i] as usize] = best;
                }
            }
        }
    }
}

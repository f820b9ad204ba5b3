//! Sweep 2: the sets of fine cells joined by core points within eps.

use super::tables::{ADJACENT, FARTHER, REACH, reach_index};
use super::{Buffers, DisjointSets, MIXED, NONE, Sweeps};
use crate::dbscan::grid::{ALL_ROWS, Rows};
use crate::reuse::{emptied, filled};

impl Sweeps<'_> {
    /// Sweep 2: the sets of slots joined by core points within eps; `pairs`: those between
    /// points of small blocks (found by sweep 1), else they are found here.
    pub(super) fn components(
        &self,
        pairs: Option<&[(u32, u32)]>,
        buffers: &mut Buffers,
    ) -> DisjointSets {
        let g = self.g;
        let mut sets = DisjointSets::new(g.n_slots(), buffers);
        match pairs {
            Some(pairs) => {
                for &(p, q) in pairs {
                    if self.is_core(p as usize) && self.is_core(q as usize) {
                        sets.union(g.slot_of[p as usize], g.slot_of[q as usize]);
                    }
                }
            }
            None => self.small_pairs(|p, q| sets.union(g.slot_of[p], g.slot_of[q])),
        }
        let mut rep = filled(&mut buffers.rep, g.n_blocks(), NONE);
        self.join_within_blocks(&mut sets, &mut rep);
        let mut root = emptied(&mut buffers.block_root);
        self.join_neighbour_blocks(&mut sets, &rep, &mut root);
        (buffers.rep, buffers.block_root) = (rep, root);
        sets
    }

    /// Joins the slots of each big block (those of small blocks are done); then, for each block,
    /// a slot of its core slots if they are in one set, `MIXED` if not, or `NONE`, into `rep`
    /// (one per block).
    fn join_within_blocks(&self, sets: &mut DisjointSets, rep: &mut [u32]) {
        for (j, rep) in rep.iter_mut().enumerate() {
            let slots = self.slots_of((j as u32, j as u32 + 1));
            let mut root = NONE;
            if slots.len() == 1 {
                if self.n_core[slots.start as usize] > 0 {
                    root = slots.start;
                }
                *rep = root;
                continue;
            }
            if !self.small(j as u32) {
                for a in slots.clone() {
                    if self.n_core[a as usize] == 0 {
                        continue;
                    }
                    for b in a + 1..slots.end {
                        if self.n_core[b as usize] > 0
                            && sets.find(a) != sets.find(b)
                            && self.slots_near(a, b)
                        {
                            sets.union(a, b);
                        }
                    }
                }
            }
            for a in slots {
                if self.n_core[a as usize] == 0 {
                    continue;
                }
                let ra = sets.find(a);
                if root == NONE {
                    root = ra;
                } else if root != ra {
                    root = MIXED;
                    break;
                }
            }
            *rep = root;
        }
    }

    /// Joins the pairs of neighbour blocks but for two small ones, from the big one: with all
    /// the small blocks around it, with the big blocks after it. `rep`: from
    /// `join_within_blocks`.
    fn join_neighbour_blocks(&self, sets: &mut DisjointSets, rep: &[u32], root: &mut Vec<u32>) {
        // The root of each uniform block's set when last looked at: equal roots, then or now,
        // mean the same set.
        root.extend(rep.iter().map(|&r| {
            if r == NONE || r == MIXED {
                r
            } else {
                sets.find(r)
            }
        }));
        let mut rows = Rows::new(self.g, &ALL_ROWS);
        for j in 0..self.g.n_blocks() {
            let rep_j = rep[j];
            if rep_j == NONE || self.small(j as u32) {
                continue;
            }
            let own = (j as u32, j as u32 + 1);
            for (k, row) in rows.get(j).into_iter().enumerate() {
                for i in row.blocks.0..row.blocks.1 {
                    let rep_i = rep[i as usize];
                    if rep_i == NONE || i == own.0 || (i < own.0 && !self.small(i)) {
                        continue;
                    }
                    let (dx, dy) = ALL_ROWS[k];
                    let d = [dx, dy, rows.dz(j, i, k)];
                    if rep_j != MIXED && rep_i != MIXED {
                        if root[j] == root[i as usize] {
                            continue;
                        }
                        let (mut rj, mut ri) = (sets.find(rep_j), sets.find(rep_i));
                        if rj != ri && self.blocks_near(own.0, i, d) {
                            sets.union(rj, ri);
                            rj = sets.find(rj);
                            ri = rj;
                        }
                        root[j] = rj;
                        root[i as usize] = ri;
                        continue;
                    }
                    for a in self.slots_of(own) {
                        if self.n_core[a as usize] == 0 {
                            continue;
                        }
                        for b in self.slots_of((i, i + 1)) {
                            if self.n_core[b as usize] > 0
                                && self.reach(d, a, b) <= 2
                                && sets.find(a) != sets.find(b)
                                && self.slots_near(a, b)
                            {
                                sets.union(a, b);
                            }
                        }
                    }
                }
            }
        }
    }

    /// The largest offset, in fine cells along an axis, between slot `a` and slot `b` of a block
    /// at offset `d` (in blocks) from `a`'s: 3 is out of reach.
    #[inline]
    fn reach(&self, d: [i8; 3], a: u32, b: u32) -> u8 {
        let (sa, sb) = (self.g.slot_sub[a as usize], self.g.slot_sub[b as usize]);
        REACH[reach_index(d, sa, sb)]
    }

    /// The fine cells of block `i`, and those holding core points (bit `s` for fine cell `s`).
    #[inline]
    fn cells(&self, i: u32) -> (u8, u8) {
        self.slots_of((i, i + 1)).fold((0, 0), |(all, core), b| {
            let bit = 1 << self.g.slot_sub[b as usize];
            (
                all | bit,
                if self.n_core[b as usize] > 0 {
                    core | bit
                } else {
                    core
                },
            )
        })
    }

    /// Whether a core point of block `j` lies within eps of one of block `i`, at offset `d` (in
    /// blocks): the pairs of adjacent fine cells first, nearly always within eps in a dense cloud.
    fn blocks_near(&self, j: u32, i: u32, d: [i8; 3]) -> bool {
        let ((all_i, mask_i), first_i) = (self.cells(i), self.g.block_slot[i as usize]);
        // The slot of fine cell `s` of block `i`: the slots are in the order of their cells.
        let slot_i = |s: u32| first_i + (u32::from(all_i) & ((1 << s) - 1)).count_ones();
        for table in [&ADJACENT, &FARTHER] {
            for a in self.slots_of((j, j + 1)) {
                if self.n_core[a as usize] == 0 {
                    continue;
                }
                let sa = self.g.slot_sub[a as usize];
                let mut cells = table[reach_index(d, sa, 0) >> 3] & mask_i;
                while cells != 0 {
                    let s = cells.trailing_zeros();
                    cells &= cells - 1;
                    if self.slots_near(a, slot_i(s)) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

//! Constant tables of the sweeps: where a fine cell of a neighbour block can reach, and the half
//! cells around one.

/// The index of a half cell in a block (`Grid::half`) in a 6 × 6 × 6 array with a margin of
/// one.
#[inline]
pub(super) fn padded(h: u8) -> usize {
    let h = usize::from(h);
    ((h >> 4) + 1) * 36 + (((h >> 2) & 3) + 1) * 6 + (h & 3) + 1
}

/// The offsets of the 27 half cells around one in the array of `padded`.
pub(super) const WINDOW: [isize; 27] = {
    let mut w = [0isize; 27];
    let mut k = 0;
    while k < 27 {
        w[k] = (k as isize / 9 - 1) * 36 + (k as isize / 3 % 3 - 1) * 6 + (k as isize % 3 - 1);
        k += 1;
    }
    w
};

/// The index in `REACH` of fine cell `sb` of a block at offset `d` (in blocks) from that of fine
/// cell `sa`.
#[inline]
pub(super) fn reach_index(d: [i8; 3], sa: u8, sb: u8) -> usize {
    let block = ((d[0] + 1) * 9 + (d[1] + 1) * 3 + (d[2] + 1)) as usize;
    (block * 8 + usize::from(sa)) * 8 + usize::from(sb)
}

/// For each block offset and pair of fine cells (see `reach_index`), the largest offset between
/// the cells along an axis, in fine cells.
pub(super) const REACH: [u8; 27 * 64] = {
    let mut table = [0u8; 27 * 64];
    let mut k = 0;
    while k < 27 * 64 {
        let (block, sa, sb) = (k / 64, (k / 8) % 8, k % 8);
        let d = [block / 9, block / 3 % 3, block % 3];
        let mut reach = 0;
        let mut axis = 0;
        while axis < 3 {
            let bit = 2 - axis;
            let o = 2 * d[axis] as i32 - 2 + ((sb >> bit) & 1) as i32 - ((sa >> bit) & 1) as i32;
            let o = if o < 0 { -o } else { o } as u8;
            if o > reach {
                reach = o;
            }
            axis += 1;
        }
        table[k] = reach;
        k += 1;
    }
    table
};

/// For each block offset and fine cell `sa` (`reach_index` over 8), the fine cells of the other
/// block adjacent to it (at most 1 apart along every axis), as a bit mask.
pub(super) const ADJACENT: [u8; 27 * 8] = reach_masks(0, 1);
/// ... and those 2 apart along some axis, still in reach.
pub(super) const FARTHER: [u8; 27 * 8] = reach_masks(2, 2);

const fn reach_masks(lo: u8, hi: u8) -> [u8; 27 * 8] {
    let mut masks = [0u8; 27 * 8];
    let mut k = 0;
    while k < 27 * 64 {
        if REACH[k] >= lo && REACH[k] <= hi {
            masks[k / 8] |= 1 << (k % 8);
        }
        k += 1;
    }
    masks
}

//! The markers as printed: each id's cells at a fixed number of texels,
//! with its mip levels, for the marker texture array.

use crate::fiducial::Dictionary;

/// Pixels of the printed texture per marker cell.
pub(super) const TEXELS_PER_CELL: usize = 32;

/// The pixel mip chain of one marker's printed square (R8, white 255).
pub(super) fn marker_mips(dict: &Dictionary, id: u32) -> Vec<(usize, Vec<u8>)> {
    let cells = dict
        .cells(id)
        .unwrap_or_else(|| vec![true; dict.printed_cells().pow(2)]);
    let n = dict.printed_cells();
    let size = n * TEXELS_PER_CELL;
    let mut level = vec![0u8; size * size];
    for y in 0..size {
        for x in 0..size {
            let white = cells[(y / TEXELS_PER_CELL) * n + x / TEXELS_PER_CELL];
            level[y * size + x] = if white { 255 } else { 0 };
        }
    }
    let mut out = vec![(size, level)];
    // Box-filtered halvings while the side stays even: each texel is the
    // mean of four, so every level is exact to within rounding.
    loop {
        let (s, prev) = out.last().expect("one level");
        if s % 2 != 0 || *s < 2 {
            break;
        }
        let h = s / 2;
        let mut next = vec![0u8; h * h];
        for y in 0..h {
            for x in 0..h {
                let sum: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
                    .iter()
                    .map(|(dx, dy)| prev[(2 * y + dy) * s + 2 * x + dx] as u32)
                    .sum();
                next[y * h + x] = ((sum + 2) / 4) as u8;
            }
        }
        out.push((h, next));
    }
    out
}

//! The local-contrast threshold: each pixel against the midpoint of the
//! black and white of the tiles around it.

use super::Gray;

/// Side of the tiles the threshold takes its local black and white from.
const TILE: usize = 8;

/// Dark pixels (1, else 0): below the midpoint of the local black and
/// white (the min and max over the 3×3 tiles around), where those
/// differ enough.
pub(super) fn threshold(image: &Gray, min_contrast: f64) -> Vec<u8> {
    let (w, h) = (image.width as usize, image.height as usize);
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let mut lo = vec![255u8; tw * th];
    let mut hi = vec![0u8; tw * th];
    // A row at a time, a tile's width at a time (no division a pixel).
    for (y, row) in image.pixels[..w * h].chunks_exact(w).enumerate() {
        let ty = y / TILE;
        let (lo, hi) = (&mut lo[ty * tw..][..tw], &mut hi[ty * tw..][..tw]);
        for ((chunk, l), u) in row.chunks(TILE).zip(lo).zip(hi) {
            let (a, b) = chunk
                .iter()
                .fold((*l, *u), |(a, b), &v| (a.min(v), b.max(v)));
            (*l, *u) = (a, b);
        }
    }
    let mut mid = vec![-1i16; tw * th];
    for ty in 0..th {
        for tx in 0..tw {
            let (mut a, mut b) = (255u8, 0u8);
            for yy in ty.saturating_sub(1)..(ty + 2).min(th) {
                for xx in tx.saturating_sub(1)..(tx + 2).min(tw) {
                    a = a.min(lo[yy * tw + xx]);
                    b = b.max(hi[yy * tw + xx]);
                }
            }
            if (b as f64 - a as f64) >= min_contrast {
                mid[ty * tw + tx] = ((a as i16) + (b as i16)) / 2;
            }
        }
    }
    let mut dark = vec![0u8; w * h];
    for (y, (row, out)) in image.pixels[..w * h]
        .chunks_exact(w)
        .zip(dark.chunks_exact_mut(w))
        .enumerate()
    {
        let mids = &mid[(y / TILE) * tw..][..tw];
        for ((chunk, out), &m) in row.chunks(TILE).zip(out.chunks_mut(TILE)).zip(mids) {
            for (d, &v) in out.iter_mut().zip(chunk) {
                *d = u8::from(m >= 0 && (v as i16) < m);
            }
        }
    }
    dark
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gray(px: &[u8], w: usize) -> Gray<'_> {
        Gray {
            width: w as u32,
            height: (px.len() / w) as u32,
            pixels: px,
        }
    }

    #[test]
    fn a_dark_square_on_white_is_dark_exactly_where_it_is() {
        let w = 64;
        let inside = |x: usize, y: usize| (20..44).contains(&x) && (17..40).contains(&y);
        let px: Vec<u8> = (0..w * w)
            .map(|k| if inside(k % w, k / w) { 30 } else { 200 })
            .collect();
        let dark = threshold(&gray(&px, w), 12.0);
        for (k, d) in dark.iter().enumerate() {
            assert_eq!(*d == 1, inside(k % w, k / w), "pixel {k}");
        }
    }

    #[test]
    fn without_local_contrast_nothing_is_dark() {
        let w = 40;
        // Flat, then a gentle ramp (under 12 levels across three tiles).
        let flat = vec![90u8; w * w];
        assert!(threshold(&gray(&flat, w), 12.0).iter().all(|&d| d == 0));
        let ramp: Vec<u8> = (0..w * w).map(|k| 100 + (k % w / 8) as u8).collect();
        assert!(threshold(&gray(&ramp, w), 12.0).iter().all(|&d| d == 0));
    }
}

//! The local-contrast threshold: each pixel against the midpoint of the
//! black and white of the tiles around it, at two scales. The coarse
//! window (3×3 tiles of 8 px) spans a near marker's wide cells. Where a
//! much brighter surface lies within it (a plate carried in the jaws, 0.3 m
//! under the lamp, saturates a few pixels from markers 0.9 m down), it
//! takes that surface's light for the local white and reads a far marker's
//! quiet zone dark; there the fine window (3×3 tiles of 4 px) decides
//! instead, by its black and the dimmest of its tiles' whites: the marker's
//! own, also where the brighter surface reaches into the fine window (a
//! plate a layer up whose lit side abuts the quiet zone, with no dark gap).

use super::Gray;

/// Side (pixels) of the fine tiles; the coarse ones are twice this.
const FINE_TILE: usize = 4;

/// How many times the least contrast the fine window's own black and white
/// must differ by for it to decide (at least once, so its midpoint is a
/// threshold): a real edge (a marker's border against its quiet zone), not
/// the sensor's noise in flat water, whose range over a fine window's 144
/// pixels can pass the least contrast alone.
const EDGE: f64 = 2.0;

/// The darkest and brightest pixel of each tile of side `tile` pixels
/// (row-major over `tw` × `th` tiles; the last row and column of tiles
/// take what is left of the image).
struct Extremes {
    tile: usize,
    tw: usize,
    th: usize,
    lo: Vec<u8>,
    hi: Vec<u8>,
}

impl Extremes {
    fn of(image: &Gray, tile: usize) -> Extremes {
        let (w, h) = (image.width as usize, image.height as usize);
        let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
        let mut lo = vec![255u8; tw * th];
        let mut hi = vec![0u8; tw * th];
        // A row at a time, a tile's width at a time (no division a pixel).
        for (y, row) in image.pixels[..w * h].chunks_exact(w).enumerate() {
            let ty = y / tile;
            let (lo, hi) = (&mut lo[ty * tw..][..tw], &mut hi[ty * tw..][..tw]);
            for ((chunk, l), u) in row.chunks(tile).zip(lo).zip(hi) {
                let (a, b) = chunk
                    .iter()
                    .fold((*l, *u), |(a, b), &v| (a.min(v), b.max(v)));
                (*l, *u) = (a, b);
            }
        }
        Extremes {
            tile,
            tw,
            th,
            lo,
            hi,
        }
    }

    /// The same for tiles twice the side, from these (each the 2×2 of
    /// these it covers): what `of` with twice the tile gives, without a
    /// second pass over the pixels.
    fn coarsened(&self) -> Extremes {
        let (w, h) = (self.tw.div_ceil(2), self.th.div_ceil(2));
        let mut lo = vec![255u8; w * h];
        let mut hi = vec![0u8; w * h];
        for y in 0..self.th {
            for x in 0..self.tw {
                let (k, c) = (y * self.tw + x, (y / 2) * w + x / 2);
                lo[c] = lo[c].min(self.lo[k]);
                hi[c] = hi[c].max(self.hi[k]);
            }
        }
        Extremes {
            tile: 2 * self.tile,
            tw: w,
            th: h,
            lo,
            hi,
        }
    }

    /// The extremes over the 3×3 tiles around each tile (three across,
    /// then three down).
    fn windows(&self) -> Extremes {
        let (tw, th) = (self.tw, self.th);
        let across = |v: &[u8], f: fn(u8, u8) -> u8| -> Vec<u8> {
            let mut out = vec![0u8; tw * th];
            for (row, o) in v.chunks_exact(tw).zip(out.chunks_exact_mut(tw)) {
                for x in 0..tw {
                    let mut m = row[x];
                    if x > 0 {
                        m = f(m, row[x - 1]);
                    }
                    if x + 1 < tw {
                        m = f(m, row[x + 1]);
                    }
                    o[x] = m;
                }
            }
            out
        };
        let down = |v: &[u8], f: fn(u8, u8) -> u8| -> Vec<u8> {
            let mut out = v.to_vec();
            for y in 0..th {
                let o = &mut out[y * tw..][..tw];
                if y > 0 {
                    for (m, &u) in o.iter_mut().zip(&v[(y - 1) * tw..][..tw]) {
                        *m = f(*m, u);
                    }
                }
                if y + 1 < th {
                    for (m, &u) in o.iter_mut().zip(&v[(y + 1) * tw..][..tw]) {
                        *m = f(*m, u);
                    }
                }
            }
            out
        };
        Extremes {
            lo: down(&across(&self.lo, u8::min), u8::min),
            hi: down(&across(&self.hi, u8::max), u8::max),
            ..*self
        }
    }

    /// Each window's midpoint, or -1 (nothing dark) where its black and
    /// white differ by less than `min_contrast`.
    fn mids(&self, min_contrast: f64) -> Vec<i16> {
        self.lo
            .iter()
            .zip(&self.hi)
            .map(|(&a, &b)| {
                if (b as f64 - a as f64) >= min_contrast {
                    (a as i16 + b as i16) / 2
                } else {
                    -1
                }
            })
            .collect()
    }
}

/// Dark pixels (1, else 0): below the threshold of their tile (`mids`,
/// row-major over tiles of side `tile`, `tw` across).
fn dark(image: &Gray, mids: &[i16], tile: usize, tw: usize) -> Vec<u8> {
    let (w, h) = (image.width as usize, image.height as usize);
    let mut dark = vec![0u8; w * h];
    let mut row_mids = vec![-1i16; w];
    for (y, (row, out)) in image.pixels[..w * h]
        .chunks_exact(w)
        .zip(dark.chunks_exact_mut(w))
        .enumerate()
    {
        // The tiles' thresholds spread over a row once a row of tiles.
        if y % tile == 0 {
            for (chunk, &m) in row_mids
                .chunks_mut(tile)
                .zip(&mids[(y / tile) * tw..][..tw])
            {
                chunk.fill(m);
            }
        }
        for ((d, &v), &m) in out.iter_mut().zip(row).zip(&row_mids) {
            *d = u8::from((v as i16) < m);
        }
    }
    dark
}

/// The dark pixels of an image at the two scales.
pub(super) struct Threshold {
    /// By the coarse windows alone.
    pub coarse: Vec<u8>,
    /// By the fine windows where the coarse window's white is another,
    /// brighter surface than the fine window's (brighter by more than the
    /// fine window's own contrast, itself at least `EDGE` times the least),
    /// and as `coarse` elsewhere; `None` where no tile is so. A fine
    /// window's white is the dimmest of its nine tiles' whites that stand
    /// an edge above its black: a marker's quiet zone fills tiles of its
    /// own beside the border, while a brighter surface abutting it shares
    /// the window and would be the window's brightest.
    pub mixed: Option<Vec<u8>>,
}

/// Dark pixels where the local black and white differ by at least
/// `min_contrast` (see `Threshold`).
pub(super) fn threshold(image: &Gray, min_contrast: f64) -> Threshold {
    let tiles = Extremes::of(image, FINE_TILE);
    let coarse = tiles.coarsened().windows();
    let fine = tiles.windows();
    let coarse_mids = coarse.mids(min_contrast);
    let mut mixed = Vec::with_capacity(fine.lo.len());
    let mut any = false;
    let edge = EDGE * min_contrast;
    for ty in 0..fine.th {
        for tx in 0..fine.tw {
            let (k, c) = (ty * fine.tw + tx, (ty / 2) * coarse.tw + tx / 2);
            let lo = fine.lo[k] as i16;
            // The window's white: the dimmest of its tiles' whites that
            // stand an edge above its black (none brighter than the
            // window's, so none where the window has no edge). Sought only
            // where the least it can be, `floor`, would pass the test below.
            let floor = lo + edge.ceil() as i16;
            let mut white = i16::MAX;
            if fine.hi[k] as i16 >= floor && 2 * floor < coarse.hi[c] as i16 + lo {
                for y in ty.saturating_sub(1)..(ty + 2).min(fine.th) {
                    for &v in &tiles.hi[y * fine.tw..][tx.saturating_sub(1)..(tx + 2).min(fine.tw)]
                    {
                        if v as i16 >= floor {
                            white = white.min(v as i16);
                        }
                    }
                }
            }
            if white < i16::MAX && coarse.hi[c] as i16 - white > white - lo {
                any = true;
                mixed.push((lo + white) / 2);
            } else {
                mixed.push(coarse_mids[c]);
            }
        }
    }
    Threshold {
        coarse: dark(image, &coarse_mids, coarse.tile, coarse.tw),
        mixed: any.then(|| dark(image, &mixed, fine.tile, fine.tw)),
    }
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
        let t = threshold(&gray(&px, w), 12.0);
        assert!(t.mixed.is_none());
        let dark = t.coarse;
        for (k, d) in dark.iter().enumerate() {
            assert_eq!(*d == 1, inside(k % w, k / w), "pixel {k}");
        }
    }

    #[test]
    fn without_local_contrast_nothing_is_dark() {
        let w = 40;
        // Flat, then a gentle ramp (under 12 levels across three tiles).
        let flat = vec![90u8; w * w];
        assert!(
            threshold(&gray(&flat, w), 12.0)
                .coarse
                .iter()
                .all(|&d| d == 0)
        );
        let ramp: Vec<u8> = (0..w * w).map(|k| 100 + (k % w / 8) as u8).collect();
        let t = threshold(&gray(&ramp, w), 12.0);
        assert!(t.coarse.iter().all(|&d| d == 0) && t.mixed.is_none());
    }

    #[test]
    fn tiles_of_twice_the_side_from_the_fine_ones_are_those_read_off_the_pixels_and_so_are_their_windows()
     {
        // Sides that no tile divides, so the last tiles are short.
        let (w, h) = (37, 29);
        let mut x = 12345u32;
        let px: Vec<u8> = (0..w * h)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        let g = gray(&px, w);
        let (a, b) = (Extremes::of(&g, 4).coarsened(), Extremes::of(&g, 8));
        assert_eq!((a.tile, a.tw, a.th), (b.tile, b.tw, b.th));
        assert_eq!((&a.lo, &a.hi), (&b.lo, &b.hi));
        // And the windows, three by three tiles (fewer at the edges).
        let win = a.windows();
        for ty in 0..a.th {
            for tx in 0..a.tw {
                let (mut lo, mut hi) = (255u8, 0u8);
                for y in ty.saturating_sub(1)..(ty + 2).min(a.th) {
                    for x in tx.saturating_sub(1)..(tx + 2).min(a.tw) {
                        lo = lo.min(a.lo[y * a.tw + x]);
                        hi = hi.max(a.hi[y * a.tw + x]);
                    }
                }
                let k = ty * a.tw + tx;
                assert_eq!((win.lo[k], win.hi[k]), (lo, hi), "tile ({tx}, {ty})");
            }
        }
    }

    #[test]
    fn a_dim_quiet_zone_beside_a_saturated_surface_reads_white_by_the_fine_window() {
        // A dim marker's black border (20) in its white quiet zone (100),
        // 4 px of dark water (10), then a saturated plate (255) to the
        // left: columns 0..28 the plate, 28..32 water, 32..40 the quiet
        // zone, 40..56 the border, then the zone again.
        let (w, h) = (64, 64);
        let value = |x: usize| match x {
            0..28 => 255,
            28..32 => 10,
            32..40 => 100,
            40..56 => 20,
            _ => 100,
        };
        let px: Vec<u8> = (0..w * h).map(|k| value(k % w)).collect();
        let t = threshold(&gray(&px, w), 12.0);
        let mixed = t
            .mixed
            .expect("the plate is brighter than the quiet zone's window");
        let (y, zone) = (32, 32..40);
        // The coarse window's white is the plate's: the zone reads dark,
        // as the border does, and the two make one dark band.
        assert!(zone.clone().all(|x| t.coarse[y * w + x] == 1));
        // The fine window's white is the zone's own.
        assert!(zone.clone().all(|x| mixed[y * w + x] == 0));
        assert!((40..56).all(|x| mixed[y * w + x] == 1));
        assert!((28..32).all(|x| mixed[y * w + x] == 1));
        // The plate and what lies beyond the coarse window's reach of it
        // read the same either way.
        for x in (0..28).chain(56..64) {
            assert_eq!(mixed[y * w + x], t.coarse[y * w + x], "column {x}");
        }
    }

    #[test]
    fn a_dim_quiet_zone_that_a_brighter_surface_abuts_reads_white_beside_the_border() {
        // No dark gap this time: a lit face (200) in columns 0..26, the
        // zone (100) in 26..32, the border (20) in 32..48, the zone again.
        // Every fine window over the zone holds the face's white too (the
        // tile of columns 24..28 has both); the dimmest white of the one
        // beside the border is the zone's own.
        let (w, h) = (64, 64);
        let value = |x: usize| match x {
            0..26 => 200,
            26..32 => 100,
            32..48 => 20,
            _ => 100,
        };
        let px: Vec<u8> = (0..w * h).map(|k| value(k % w)).collect();
        let t = threshold(&gray(&px, w), 12.0);
        let mixed = t.mixed.expect("the face is brighter than the zone");
        let y = 30;
        // By the coarse window (its white the face's) the zone reads dark
        // and joins the border.
        assert!((26..32).all(|x| t.coarse[y * w + x] == 1));
        // By the fine one the zone's tile next to the border reads white
        // (the tile next to the face, whose window holds no black, reads as
        // the coarse window has it), and the border dark.
        assert!((28..32).all(|x| mixed[y * w + x] == 0));
        assert!((32..48).all(|x| mixed[y * w + x] == 1));
        assert!((0..26).all(|x| mixed[y * w + x] == 0));
    }
}

//! Connected dark regions of the thresholded image, and their outlines.

use nalgebra::Vector2;

/// A connected dark region: the first and last of its pixels (centres) in
/// each row, in order of rows and then columns. Every pixel of the region
/// lies between its row's two, so their convex hull is the region's.
pub(super) struct Region {
    pub(super) outline: Vec<Vector2<f64>>,
}

/// 4-connected regions of dark pixels, too small or too large ones dropped,
/// in the order of their first pixel in the raster. Labelled on runs (a
/// row's stretches of dark pixels, joined to the runs they overlap in the
/// row above), so the cost follows the number of runs, not of pixels: a
/// seabed of gravel makes many dark blobs but few runs a blob.
pub(super) fn regions(dark: &[u8], w: usize, h: usize) -> Vec<Region> {
    let runs = runs(dark, w, h);
    // Union–find over runs: each run's parent, halved as it is followed.
    let mut parent: Vec<u32> = (0..runs.len() as u32).collect();
    fn root(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let up = parent[parent[i as usize] as usize];
            parent[i as usize] = up;
            i = up;
        }
        i
    }
    let mut above = 0..0;
    let mut k = 0;
    while k < runs.len() {
        let y = runs[k].y;
        let row_end = k + runs[k..].iter().take_while(|r| r.y == y).count();
        if above.end > above.start && runs[above.start].y + 1 == y {
            let mut a = above.start;
            for i in k..row_end {
                // Runs of the row above that end before this one starts
                // cannot touch this or any later run of the row.
                while a < above.end && runs[a].x1 < runs[i].x0 {
                    a += 1;
                }
                // This run's root so far (itself until it meets one).
                let mut ri = i as u32;
                let mut b = a;
                while b < above.end && runs[b].x0 <= runs[i].x1 {
                    let ra = root(&mut parent, b as u32);
                    if ra != ri {
                        // The earlier run stays the root: a region's label
                        // is its first run.
                        let (lo, hi) = (ra.min(ri), ra.max(ri));
                        parent[hi as usize] = lo;
                        ri = lo;
                    }
                    b += 1;
                }
            }
        }
        above = k..row_end;
        k = row_end;
    }
    // Each region's box and area, kept at its root (its first run).
    let n = runs.len();
    let mut boxes = vec![[u32::MAX, 0, 0, 0]; n]; // x0, x1, y1, area
    for i in 0..n {
        let r = root(&mut parent, i as u32) as usize;
        parent[i] = r as u32;
        let (run, b) = (&runs[i], &mut boxes[r]);
        b[0] = b[0].min(run.x0);
        b[1] = b[1].max(run.x1);
        b[2] = run.y;
        b[3] += run.x1 - run.x0 + 1;
    }
    // The regions kept, in order of their first run, and their outlines:
    // runs come in raster order, so a region's rows come in order and a
    // row's last run ends it.
    let mut slot = vec![u32::MAX; n];
    let mut out: Vec<Region> = Vec::new();
    for i in 0..n {
        let r = parent[i] as usize;
        if r == i {
            let [x0, x1, y1, area] = boxes[i].map(|v| v as usize);
            let y0 = runs[i].y as usize;
            let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
            // Touching the image's edge: not wholly in view.
            let kept = bw >= 8
                && bh >= 8
                && area >= 48
                && x0 > 0
                && y0 > 0
                && x1 + 1 < w
                && y1 + 1 < h
                && bw * bh <= w * h / 2;
            if !kept {
                continue;
            }
            slot[i] = out.len() as u32;
            out.push(Region {
                outline: Vec::with_capacity(2 * bh),
            });
        }
        if slot[r] == u32::MAX {
            continue;
        }
        let (run, outline) = (&runs[i], &mut out[slot[r] as usize].outline);
        let y = run.y as f64;
        match outline.last_mut() {
            Some(end) if end.y == y => end.x = run.x1 as f64,
            _ => {
                outline.push(Vector2::new(run.x0 as f64, y));
                outline.push(Vector2::new(run.x1 as f64, y));
            }
        }
    }
    // A row of one pixel has one point.
    for region in &mut out {
        region.outline.dedup();
    }
    out
}

/// A row's stretch of dark pixels, x0…x1 inclusive.
struct Run {
    y: u32,
    x0: u32,
    x1: u32,
}

/// The runs of dark pixels (1; light ones are 0), row by row, left to
/// right.
fn runs(dark: &[u8], w: usize, h: usize) -> Vec<Run> {
    let mut out = Vec::new();
    for (y, row) in dark[..w * h].chunks_exact(w).enumerate() {
        let mut x = 0;
        loop {
            x = next_differing(row, x, 0);
            if x == w {
                break;
            }
            let x0 = x;
            x = next_differing(row, x, 1);
            out.push(Run {
                y: y as u32,
                x0: x0 as u32,
                x1: (x - 1) as u32,
            });
        }
    }
    out
}

/// The first pixel from `x` on that is not `value` (0 or 1), or the row's
/// length: eight pixels a step.
fn next_differing(row: &[u8], mut x: usize, value: u8) -> usize {
    let spread = u64::from_le_bytes([value; 8]);
    while let Some(bytes) = row.get(x..x + 8) {
        let differ = u64::from_le_bytes(bytes.try_into().expect("8 bytes")) ^ spread;
        if differ != 0 {
            return x + (differ.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    while x < row.len() && row[x] == value {
        x += 1;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_are_found_with_their_outlines_and_specks_and_edges_dropped() {
        let (w, h) = (60, 40);
        let mut dark = vec![0u8; w * h];
        let mut fill = |x0: usize, y0: usize, x1: usize, y1: usize| {
            for y in y0..y1 {
                for x in x0..x1 {
                    dark[y * w + x] = 1;
                }
            }
        };
        fill(5, 5, 15, 15); // 10×10: kept
        fill(30, 10, 42, 22); // 12×12: kept
        fill(20, 30, 23, 33); // a speck: dropped
        fill(50, 0, 58, 12); // touching the top edge: dropped
        let found = regions(&dark, w, h);
        assert_eq!(found.len(), 2);
        // A k×k square's outline: its first and last pixel in each of its
        // k rows, in row order.
        let mut sizes: Vec<usize> = found.iter().map(|r| r.outline.len()).collect();
        sizes.sort();
        assert_eq!(sizes, [20, 24]);
        let first = &found[0].outline;
        for (k, p) in first.iter().enumerate() {
            assert_eq!(p.y as usize, 5 + k / 2);
            assert_eq!(p.x as usize, if k % 2 == 0 { 5 } else { 14 }, "{p:?}");
        }
    }

    /// The regions by a plain flood fill, each as its outline (first and
    /// last pixel of each row), for the labelling on runs to be checked
    /// against.
    fn flood_filled(dark: &[u8], w: usize, h: usize) -> Vec<Vec<(usize, usize)>> {
        let mut seen = vec![false; w * h];
        let mut out = Vec::new();
        for start in 0..w * h {
            if dark[start] == 0 || seen[start] {
                continue;
            }
            seen[start] = true;
            let mut stack = vec![start];
            let mut pixels = Vec::new();
            while let Some(p) = stack.pop() {
                pixels.push(p);
                let (x, y) = (p % w, p / w);
                let mut next = Vec::new();
                if x > 0 {
                    next.push(p - 1);
                }
                if x + 1 < w {
                    next.push(p + 1);
                }
                if y > 0 {
                    next.push(p - w);
                }
                if y + 1 < h {
                    next.push(p + w);
                }
                for q in next {
                    if dark[q] == 1 && !seen[q] {
                        seen[q] = true;
                        stack.push(q);
                    }
                }
            }
            let xs = pixels.iter().map(|p| p % w);
            let ys = pixels.iter().map(|p| p / w);
            let (x0, x1) = (xs.clone().min().unwrap(), xs.max().unwrap());
            let (y0, y1) = (ys.clone().min().unwrap(), ys.max().unwrap());
            let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
            if bw < 8
                || bh < 8
                || pixels.len() < 48
                || x0 == 0
                || y0 == 0
                || x1 + 1 == w
                || y1 + 1 == h
            {
                continue;
            }
            if bw * bh > w * h / 2 {
                continue;
            }
            let mut outline = Vec::new();
            for y in y0..=y1 {
                let row: Vec<usize> = pixels
                    .iter()
                    .filter(|p| *p / w == y)
                    .map(|p| p % w)
                    .collect();
                let (a, b) = (*row.iter().min().unwrap(), *row.iter().max().unwrap());
                outline.push((a, y));
                if b > a {
                    outline.push((b, y));
                }
            }
            out.push(outline);
        }
        out
    }

    #[test]
    fn labelling_on_runs_finds_the_regions_a_flood_fill_finds() {
        // Blobs, rings, combs and specks of random sizes at random places,
        // some merging, on 20 random maps.
        let (w, h) = (97, 71);
        let mut compared = 0;
        for seed in 0..20u64 {
            let mut rng = crate::rng::stream(seed, 0);
            let mut u = |n: usize| (crate::rng::uniform(&mut rng) * n as f64) as usize;
            let mut dark = vec![0u8; w * h];
            for _ in 0..15 {
                let (cx, cy, r) = (u(w), u(h), 1 + u(12));
                let (kind, gap) = (u(3), 1 + u(3));
                for y in cy.saturating_sub(r)..(cy + r).min(h) {
                    for x in cx.saturating_sub(r)..(cx + r).min(w) {
                        let d2 = (x as f64 - cx as f64).powi(2) + (y as f64 - cy as f64).powi(2);
                        let on = match kind {
                            0 => d2 < (r * r) as f64,
                            1 => d2 < (r * r) as f64 && d2 > ((r / 2) * (r / 2)) as f64,
                            _ => x % (gap + 1) == 0 || y == cy,
                        };
                        if on {
                            dark[y * w + x] = 1;
                        }
                    }
                }
            }
            let want = flood_filled(&dark, w, h);
            let got: Vec<Vec<(usize, usize)>> = regions(&dark, w, h)
                .iter()
                .map(|r| {
                    r.outline
                        .iter()
                        .map(|p| (p.x as usize, p.y as usize))
                        .collect()
                })
                .collect();
            assert_eq!(got, want, "seed {seed}");
            compared += want.len();
        }
        assert!(compared > 40, "{compared} regions");
    }
}

//! Connected dark regions of the thresholded image, and their outlines.

use nalgebra::Vector2;

/// A connected dark region: its outline pixels (centres).
pub(super) struct Region {
    pub(super) boundary: Vec<Vector2<f64>>,
}

/// 4-connected regions of dark pixels, too small or too large ones dropped.
pub(super) fn regions(dark: &mut [u8], w: usize, h: usize) -> Vec<Region> {
    // 1: dark and in no region yet; 2: dark and taken into one; 0: light.
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut pixels = Vec::new();
    let mut next = 0;
    while let Some(offset) = dark[next..].iter().position(|&d| d == 1) {
        let start = next + offset;
        next = start + 1;
        dark[start] = 2;
        stack.push(start);
        pixels.clear();
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        while let Some(p) = stack.pop() {
            pixels.push(p);
            let (x, y) = (p % w, p / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
            let mut visit = |q: usize| {
                if dark[q] == 1 {
                    dark[q] = 2;
                    stack.push(q);
                }
            };
            if x > 0 {
                visit(p - 1);
            }
            if x + 1 < w {
                visit(p + 1);
            }
            if y > 0 {
                visit(p - w);
            }
            if y + 1 < h {
                visit(p + w);
            }
        }
        let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
        // Touching the image's edge: not wholly in view.
        if bw < 8 || bh < 8 || pixels.len() < 48 || x0 == 0 || y0 == 0 || x1 + 1 == w || y1 + 1 == h
        {
            continue;
        }
        if bw * bh > w * h / 2 {
            continue;
        }
        let boundary: Vec<Vector2<f64>> = pixels
            .iter()
            .filter(|&&p| {
                dark[p - 1] == 0 || dark[p + 1] == 0 || dark[p - w] == 0 || dark[p + w] == 0
            })
            .map(|&p| Vector2::new((p % w) as f64, (p / w) as f64))
            .collect();
        out.push(Region { boundary });
    }
    out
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
        let found = regions(&mut dark, w, h);
        assert_eq!(found.len(), 2);
        // A k×k square's outline is its 4k − 4 edge pixels.
        let mut sizes: Vec<usize> = found.iter().map(|r| r.boundary.len()).collect();
        sizes.sort();
        assert_eq!(sizes, [36, 44]);
        for p in &found[0].boundary {
            let (x, y) = (p.x as usize, p.y as usize);
            assert!(x == 5 || x == 14 || y == 5 || y == 14, "{p:?}");
        }
    }
}

//! The marker detector, on mono 8-bit frames: a local-contrast threshold,
//! connected dark regions, a quadrilateral from each region's convex hull,
//! bits sampled through the quadrilateral's homography and decoded in all
//! four rotations against the dictionary, then the corners refined on the
//! image: points along each side at the half-way crossing between the black
//! border and the white quiet zone, fitted (with a camera, as great circles
//! of bearings, exact under the fisheye; without one, as image lines) and
//! intersected.

use super::dictionary::Dictionary;
use crate::camera::KannalaBrandt;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

/// A mono image borrowed from its owner: row-major, one byte a pixel.
#[derive(Clone, Copy, Debug)]
pub struct Gray<'a> {
    pub width: u32,
    pub height: u32,
    pub pixels: &'a [u8],
}

impl Gray<'_> {
    #[inline]
    fn at(&self, x: usize, y: usize) -> u8 {
        self.pixels[y * self.width as usize + x]
    }

    /// Bilinear value at image point p (pixel centres at integer
    /// coordinates), or `None` off the image.
    fn sample(&self, p: &Vector2<f64>) -> Option<f64> {
        let (w, h) = (self.width as f64, self.height as f64);
        if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= w - 1.0 && p.y <= h - 1.0) {
            return None;
        }
        let (x0, y0) = (p.x.floor() as usize, p.y.floor() as usize);
        let (x1, y1) = (
            (x0 + 1).min(self.width as usize - 1),
            (y0 + 1).min(self.height as usize - 1),
        );
        let (ax, ay) = (p.x - x0 as f64, p.y - y0 as f64);
        let v = |x, y| self.at(x, y) as f64;
        Some(
            (1.0 - ay) * ((1.0 - ax) * v(x0, y0) + ax * v(x1, y0))
                + ay * ((1.0 - ax) * v(x0, y1) + ax * v(x1, y1)),
        )
    }
}

/// One marker found in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub id: u32,
    /// The outer corners of the black border in distorted pixels, in the
    /// dictionary's order (top-left, top-right, bottom-right, bottom-left of
    /// the marker as printed), as the renderer's sidecars give them.
    pub corners: [Vector2<f64>; 4],
    /// Bits corrected to reach the codeword.
    pub hamming: u32,
    /// How clearly the bits read: the mean distance of the data cells from
    /// the threshold, as a fraction of the black–white contrast (0…0.5).
    pub margin: f64,
}

impl Detection {
    /// The marker's pose from its corners: bearings through the camera
    /// model, then the square-marker solve (`fiducial::pose`) for a marker
    /// of this side; `None` if a corner lies outside the lens's field or the
    /// solve fails.
    pub fn pose(&self, camera: &KannalaBrandt, side: f64) -> Option<super::pose::MarkerPose> {
        let b: Option<Vec<Vector3<f64>>> =
            self.corners.iter().map(|c| camera.unproject(c)).collect();
        let b = b?;
        super::pose::solve_square_bearings(&[b[0], b[1], b[2], b[3]], side)
            .ok()
            .map(|(best, _)| best)
    }
}

/// Detector settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorConfig {
    /// Smallest contrast (grey levels) between a marker's black and white.
    pub min_contrast: f64,
    /// Smallest side of a candidate quadrilateral, pixels.
    pub min_side: f64,
    /// Most bits corrected; `None`: as many as the dictionary can correct
    /// under rotation, at most 2.
    pub max_hamming: Option<u32>,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            // 12 grey levels: a marker 0.8 m off under the lamp reads white
            // at about 25 DN.
            min_contrast: 12.0,
            min_side: 10.0,
            max_hamming: None,
        }
    }
}

/// Finds the markers of a dictionary in mono frames.
pub struct Detector {
    dict: Dictionary,
    config: DetectorConfig,
    max_hamming: u32,
    /// Every codeword in its four rotations: (code, id, quarter turns).
    rotated: Vec<(u64, u32, u8)>,
}

/// Largest RMS distance (pixels) of a side's edge points from the fitted
/// side before the side counts as broken.
const MAX_EDGE_RESIDUAL: f64 = 0.6;

/// Largest RMS reprojection residual (pixels) of the corners against the
/// best-fitting square.
const MAX_SQUARE_RESIDUAL: f64 = 0.4;

/// How far the corners are from the image of a square: the RMS angular
/// residual of the best square pose, in pixels at the focal length.
pub fn square_residual(camera: &KannalaBrandt, corners: &[Vector2<f64>; 4]) -> Option<f64> {
    let b: Option<Vec<Vector3<f64>>> = corners.iter().map(|c| camera.unproject(c)).collect();
    let b = b?;
    let (best, _) = super::pose::solve_square_bearings(&[b[0], b[1], b[2], b[3]], 1.0).ok()?;
    Some(best.residual * camera.fx.max(camera.fy))
}

/// Side of the tiles the threshold takes its local black and white from.
const TILE: usize = 8;

impl Detector {
    /// The family this detector reads.
    pub fn family(&self) -> super::Family {
        self.dict.family
    }

    pub fn new(dict: Dictionary, config: DetectorConfig) -> Detector {
        let n = dict.bits;
        let mut rotated = Vec::with_capacity(4 * dict.len());
        for id in 0..dict.len() as u32 {
            let mut c = dict.code(id).expect("id in range");
            for k in 0..4u8 {
                rotated.push((c, id, k));
                c = rotate(c, n);
            }
        }
        let correctable = (min_distance(&rotated) - 1) / 2;
        let max_hamming = config.max_hamming.unwrap_or(correctable.min(2));
        Detector {
            dict,
            config,
            max_hamming,
            rotated,
        }
    }

    pub fn dictionary(&self) -> &Dictionary {
        &self.dict
    }

    /// Bits this detector corrects.
    pub fn max_hamming(&self) -> u32 {
        self.max_hamming
    }

    /// The markers in `image`; with `camera`, corners are refined on
    /// bearings (exact under the fisheye's distortion).
    pub fn detect(&self, image: &Gray, camera: Option<&KannalaBrandt>) -> Vec<Detection> {
        let (w, h) = (image.width as usize, image.height as usize);
        if w < 8 || h < 8 || image.pixels.len() < w * h {
            return Vec::new();
        }
        let mut dark = self.threshold(image);
        let mut out: Vec<Detection> = Vec::new();
        for region in regions(&mut dark, w, h) {
            let Some(quad) = self.quad(&region) else {
                continue;
            };
            let Some((mut d, contrast)) = self.decode(image, &quad, camera) else {
                continue;
            };
            let Some(corners) = refine(
                image,
                &d.corners,
                self.dict.marker_cells(),
                camera,
                contrast,
            ) else {
                continue;
            };
            // With a camera, the corners must be the image of a square: a
            // corner found in the wrong place (part of the marker hidden
            // behind something with a straight edge) leaves a residual.
            if let Some(cam) = camera
                && square_residual(cam, &corners).is_none_or(|r| r > MAX_SQUARE_RESIDUAL)
            {
                continue;
            }
            d.corners = corners;
            out.push(d);
        }
        // The same marker found twice (a region split by noise): keep the
        // clearer reading.
        out.sort_by(|a, b| a.id.cmp(&b.id).then(b.margin.total_cmp(&a.margin)));
        out.dedup_by(|b, a| a.id == b.id && (a.corners[0] - b.corners[0]).norm() < 2.0);
        out
    }

    /// Dark pixels (1, else 0): below the midpoint of the local black and
    /// white (the min and max over the 3×3 tiles around), where those
    /// differ enough.
    fn threshold(&self, image: &Gray) -> Vec<u8> {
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
                if (b as f64 - a as f64) >= self.config.min_contrast {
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

    /// A quadrilateral from a region's outline: the hull's extreme points,
    /// if the hull is close to that quadrilateral.
    fn quad(&self, region: &Region) -> Option<[Vector2<f64>; 4]> {
        if region.boundary.len() < 16 {
            return None;
        }
        let hull = convex_hull(&region.boundary);
        if hull.len() < 4 {
            return None;
        }
        let hull_area = polygon_area(&hull);
        let c = hull.iter().sum::<Vector2<f64>>() / hull.len() as f64;
        let far = |from: &Vector2<f64>| {
            hull.iter()
                .copied()
                .max_by(|a, b| {
                    (a - from)
                        .norm_squared()
                        .total_cmp(&(b - from).norm_squared())
                })
                .expect("a hull has points")
        };
        let a = far(&c);
        let b = far(&a);
        let ab = b - a;
        let side = |p: &Vector2<f64>| ab.perp(&(p - a));
        let p1 = hull
            .iter()
            .copied()
            .max_by(|x, y| side(x).total_cmp(&side(y)))?;
        let p2 = hull
            .iter()
            .copied()
            .min_by(|x, y| side(x).total_cmp(&side(y)))?;
        if side(&p1) <= 0.0 || side(&p2) >= 0.0 {
            return None;
        }
        let mut quad = [a, p1, b, p2];
        // Clockwise in the image (y down): increasing angle about the centre.
        let centre = quad.iter().sum::<Vector2<f64>>() / 4.0;
        quad.sort_by(|u, v| {
            let au = (u.y - centre.y).atan2(u.x - centre.x);
            let av = (v.y - centre.y).atan2(v.x - centre.x);
            au.total_cmp(&av)
        });
        let area = polygon_area(&quad);
        if area < 0.85 * hull_area {
            return None;
        }
        for i in 0..4 {
            let s = (quad[(i + 1) % 4] - quad[i]).norm();
            if s < self.config.min_side {
                return None;
            }
            // Convex, and no side much shorter than the others.
            let (p, q, r) = (quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4]);
            if (q - p).perp(&(r - q)) <= 0.0 {
                return None;
            }
        }
        let sides: Vec<f64> = (0..4)
            .map(|i| (quad[(i + 1) % 4] - quad[i]).norm())
            .collect();
        let (smin, smax) = sides
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
        if smax > 8.0 * smin {
            return None;
        }
        Some(quad)
    }

    /// Reads the bits through the quad's homography and finds the codeword.
    /// With a camera the homography maps onto a virtual pinhole image
    /// around the marker's mean bearing and each point goes through the
    /// fisheye model to its pixel, so the fisheye's curvature of the cells
    /// is followed exactly; without one it maps onto the image directly.
    fn decode(
        &self,
        image: &Gray,
        quad: &[Vector2<f64>; 4],
        camera: Option<&KannalaBrandt>,
    ) -> Option<(Detection, f64)> {
        let m = self.dict.marker_cells() as f64;
        let square = [
            Vector2::new(0.0, 0.0),
            Vector2::new(m, 0.0),
            Vector2::new(m, m),
            Vector2::new(0.0, m),
        ];
        let to_pixel: Box<CellToPixel> = match camera {
            Some(cam) => {
                let b: Option<Vec<Vector3<f64>>> = quad.iter().map(|c| cam.unproject(c)).collect();
                let b = b?;
                let frame = virtual_frame(&(b[0] + b[1] + b[2] + b[3]));
                let mut plane = [Vector2::zeros(); 4];
                for i in 0..4 {
                    let v = frame.transpose() * b[i];
                    if v.z <= 1e-6 {
                        return None;
                    }
                    plane[i] = Vector2::new(v.x / v.z, v.y / v.z);
                }
                let h = homography(&square, &plane)?;
                Box::new(move |p| {
                    let q = apply(&h, p)?;
                    cam.project(&(frame * Vector3::new(q.x, q.y, 1.0)))
                })
            }
            None => {
                let h = homography(&square, quad)?;
                Box::new(move |p| apply(&h, p))
            }
        };
        let at = |u: f64, v: f64| -> Option<f64> {
            // A cell's value: the mean of 3×3 points around (u, v).
            let mut sum = 0.0;
            for dy in [-0.2, 0.0, 0.2] {
                for dx in [-0.2, 0.0, 0.2] {
                    sum += image.sample(&to_pixel(&Vector2::new(u + dx, v + dy))?)?;
                }
            }
            Some(sum / 9.0)
        };
        let cells = self.dict.marker_cells();
        let n = self.dict.bits;
        // The black border ring and the white quiet zone just outside it.
        let (mut black, mut nb) = (Vec::new(), 0usize);
        let mut white = Vec::new();
        for i in 0..cells {
            for j in 0..cells {
                if i == 0 || j == 0 || i == cells - 1 || j == cells - 1 {
                    black.push(at(j as f64 + 0.5, i as f64 + 0.5)?);
                    nb += 1;
                }
            }
        }
        // (side, u, v, value) of each quiet-zone sample.
        let mut ring: Vec<(usize, f64, f64, f64)> = Vec::with_capacity(4 * cells);
        for k in 0..cells {
            let t = k as f64 + 0.5;
            for (side, (u, v)) in [(t, -0.5), (t, m + 0.5), (-0.5, t), (m + 0.5, t)]
                .into_iter()
                .enumerate()
            {
                if let Some(value) = at(u, v) {
                    white.push(value);
                    ring.push((side, u, v, value));
                }
            }
        }
        if white.len() < 2 * cells {
            return None;
        }
        black.sort_by(f64::total_cmp);
        white.sort_by(f64::total_cmp);
        let b = black[nb / 2];
        let wv = white[white.len() / 2];
        if wv - b < self.config.min_contrast {
            return None;
        }
        let threshold = 0.5 * (b + wv);
        // The border must read black and the quiet zone white all round:
        // a marker partly hidden (behind a block, off a plate) fails here.
        // A sixth of the quiet zone may read grey: on a plate seen far off
        // the axis the zone is under two pixels wide on its foreshortened
        // sides, and blends with the border.
        let stray = black.iter().filter(|&&v| v > threshold).count();
        let grey = white.iter().filter(|&&v| v < threshold).count();
        if stray > 1 || grey * 6 > white.len() {
            return None;
        }
        // The quiet zone's brightness follows the light smoothly (the lamp
        // falls off across a marker by a third at working range): fit a
        // plane in cell coordinates; a side darker than the plane by 15% of
        // the contrast says (a block face standing in for a hidden strip of
        // the marker) fails. (8% rejected far, foreshortened markers on
        // plates with a narrow rim.)
        if let Some(plane) = fit_plane(&ring) {
            for side in 0..4 {
                let r: Vec<f64> = ring
                    .iter()
                    .filter(|s| s.0 == side)
                    .map(|&(_, u, v, value)| value - (plane[0] + plane[1] * u + plane[2] * v))
                    .collect();
                if !r.is_empty() && r.iter().sum::<f64>() / (r.len() as f64) < -0.15 * (wv - b) {
                    return None;
                }
            }
        }
        let mut code = 0u64;
        let mut margin = 0.0;
        for i in 0..n {
            for j in 0..n {
                let v = at(j as f64 + 1.5, i as f64 + 1.5)?;
                code = (code << 1) | u64::from(v > threshold);
                margin += (v - threshold).abs() / (wv - b);
            }
        }
        let (best, id, turns) = self
            .rotated
            .iter()
            .map(|&(c, id, k)| ((c ^ code).count_ones(), id, k))
            .min_by_key(|&(d, _, _)| d)?;
        if best > self.max_hamming {
            return None;
        }
        // The read grid equals the codeword turned `turns` quarter turns
        // clockwise: the marker's top-left corner is quad[turns].
        let k = turns as usize;
        let corners = [
            quad[k],
            quad[(k + 1) % 4],
            quad[(k + 2) % 4],
            quad[(k + 3) % 4],
        ];
        Some((
            Detection {
                id,
                corners,
                hamming: best,
                margin: margin / (n * n) as f64,
            },
            wv - b,
        ))
    }
}

/// Maps a point in marker cells to its pixel.
type CellToPixel<'a> = dyn Fn(&Vector2<f64>) -> Option<Vector2<f64>> + 'a;

/// Rotates a row-major n×n grid of bits (most significant first) a quarter
/// turn clockwise.
pub fn rotate(code: u64, n: usize) -> u64 {
    let bit = |r: usize, k: usize| (code >> (n * n - 1 - (r * n + k))) & 1;
    let mut out = 0;
    for r in 0..n {
        for k in 0..n {
            out = (out << 1) | bit(n - 1 - k, r);
        }
    }
    out
}

/// Smallest Hamming distance between codewords of different ids, and
/// between a codeword and its own other rotations.
fn min_distance(rotated: &[(u64, u32, u8)]) -> u32 {
    let mut best = u32::MAX;
    for (i, &(a, ia, ka)) in rotated.iter().enumerate() {
        if ka != 0 {
            continue;
        }
        for &(b, ib, kb) in &rotated[i + 1..] {
            if ib != ia || kb != 0 {
                best = best.min((a ^ b).count_ones());
            }
        }
    }
    best.max(1)
}

/// A connected dark region: its outline pixels (centres).
struct Region {
    boundary: Vec<Vector2<f64>>,
}

/// 4-connected regions of dark pixels, too small or too large ones dropped.
fn regions(dark: &mut [u8], w: usize, h: usize) -> Vec<Region> {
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

/// Convex hull (Andrew's monotone chain), counter-clockwise in a y-up
/// sense, without collinear points.
fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

fn polygon_area(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| p[i].perp(&p[(i + 1) % n]))
        .sum::<f64>()
        .abs()
        * 0.5
}

/// The homography taking `from[i]` to `to[i]` (four point pairs).
fn homography(from: &[Vector2<f64>; 4], to: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut rhs = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let (x, y) = (from[i].x, from[i].y);
        let (u, v) = (to[i].x, to[i].y);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        rhs[r] = u;
        rhs[r + 1] = v;
    }
    let s = a.lu().solve(&rhs)?;
    Some(Matrix3::new(
        s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], 1.0,
    ))
}

/// Least-squares plane value = a + b u + c v through the samples.
fn fit_plane(samples: &[(usize, f64, f64, f64)]) -> Option<[f64; 3]> {
    let mut a = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for &(_, u, v, value) in samples {
        let x = Vector3::new(1.0, u, v);
        a += x * x.transpose();
        rhs += x * value;
    }
    let s = a.lu().solve(&rhs)?;
    Some([s[0], s[1], s[2]])
}

/// A rotation whose third column is the direction `z` (the axis of a
/// virtual pinhole camera looking along it).
fn virtual_frame(z: &Vector3<f64>) -> Matrix3<f64> {
    let z = z.normalize();
    let helper = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = helper.cross(&z).normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

fn apply(h: &Matrix3<f64>, p: &Vector2<f64>) -> Option<Vector2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    (q.z.abs() > 1e-12).then(|| Vector2::new(q.x / q.z, q.y / q.z))
}

/// Corners refined on the image: along each side, the half-way crossings
/// from the black border to the quiet zone, fitted and intersected. Sides
/// are great circles of bearings under the camera model, or image lines.
/// `contrast` is the marker's black-to-white step as decoding read it.
fn refine(
    image: &Gray,
    corners: &[Vector2<f64>; 4],
    cells: usize,
    camera: Option<&KannalaBrandt>,
    contrast: f64,
) -> Option<[Vector2<f64>; 4]> {
    // A scan counts where it steps by 10 grey levels, or by 40% of the
    // marker's own contrast where that is smaller (a far marker at the
    // lamp's edge reads white at 25 DN), never under 4.
    let min_step = (0.4 * contrast).clamp(4.0, 10.0);
    let mut c = *corners;
    for _ in 0..2 {
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        let mut lines: Vec<Vector3<f64>> = Vec::with_capacity(4);

        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            let along = b - a;
            let len = along.norm();
            let mut normal = Vector2::new(along.y, -along.x) / len;
            if normal.dot(&(0.5 * (a + b) - centre)) < 0.0 {
                normal = -normal;
            }
            // Scan half a cell in and out of the edge.
            let reach = (0.5 * len / cells as f64).clamp(1.5, 12.0);
            let mut points = Vec::new();

            let steps = 24;
            for k in 0..13 {
                let t = 0.12 + 0.76 * k as f64 / 12.0;
                let p = a + along * t;
                let inner = p - normal * reach;
                let outer = p + normal * reach;
                // Each point of the scan averages three samples along the
                // edge, ¾ pixel apart, against the sensor's noise.
                let across = along / len * 0.75;
                let profile: Option<Vec<f64>> = (0..=steps)
                    .map(|j| {
                        let q = inner + (outer - inner) * (j as f64 / steps as f64);
                        Some(
                            (image.sample(&(q - across))?
                                + image.sample(&q)?
                                + image.sample(&(q + across))?)
                                / 3.0,
                        )
                    })
                    .collect();
                let Some(profile) = profile else { continue };
                // The border's black and the quiet zone's white: the darkest
                // of the inner half and the brightest of the outer. Far off
                // the axis the cells are foreshortened across a side, and
                // the scan's ends reach past the zone (into a darker floor)
                // and past the border (into white data).
                let lo = profile[..=steps / 2]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                let hi = profile[steps / 2..]
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                if hi - lo < min_step {
                    continue;
                }

                let half = 0.5 * (lo + hi);
                // The crossing nearest the middle of the scan.
                let cross = (0..steps)
                    .filter(|&j| profile[j] < half && profile[j + 1] >= half)
                    .min_by_key(|&j| (2 * j as i64 - steps as i64).abs());
                if let Some(j) = cross {
                    let s = (j as f64 + (half - profile[j]) / (profile[j + 1] - profile[j]))
                        / steps as f64;
                    points.push(inner + (outer - inner) * s);
                }
            }
            // A side must show its edge nearly all along, and straight (a
            // great circle under the camera): a side cut by something in
            // front of it fails, and the marker is not reported.
            if points.len() < 10 {
                return None;
            }

            let (line, residual) = match camera {
                Some(cam) => {
                    let bearings: Option<Vec<Vector3<f64>>> =
                        points.iter().map(|p| cam.unproject(p)).collect();
                    let bearings = bearings?;
                    let n = plane_through_origin(&bearings);
                    // Angular residuals, in pixels at the focal length.
                    let rms = (bearings.iter().map(|b| n.dot(b).powi(2)).sum::<f64>()
                        / bearings.len() as f64)
                        .sqrt()
                        * cam.fx.max(cam.fy);
                    (n, rms)
                }
                None => {
                    let h: Vec<Vector3<f64>> =
                        points.iter().map(|p| Vector3::new(p.x, p.y, 1.0)).collect();
                    let l = image_line(&h);
                    let rms =
                        (h.iter().map(|p| l.dot(p).powi(2)).sum::<f64>() / h.len() as f64).sqrt();
                    (l, rms)
                }
            };
            if residual > MAX_EDGE_RESIDUAL {
                return None;
            }
            lines.push(line);
        }
        let mut next = c;
        for i in 0..4 {
            let mut d = lines[(i + 3) % 4].cross(&lines[i]);
            match camera {
                Some(cam) => {
                    let guess = cam.unproject(&c[i])?;
                    if d.dot(&guess) < 0.0 {
                        d = -d;
                    }
                    next[i] = cam.project(&d)?;
                }
                None => {
                    if d.z.abs() < 1e-12 {
                        return Some(c);
                    }
                    next[i] = Vector2::new(d.x / d.z, d.y / d.z);
                }
            }
            if (next[i] - c[i]).norm() > 0.25 * (c[(i + 1) % 4] - c[i]).norm() {
                return Some(c);
            }
        }
        c = next;
    }
    Some(c)
}

/// The unit normal of the plane through the origin nearest the bearings.
fn plane_through_origin(b: &[Vector3<f64>]) -> Vector3<f64> {
    let mut s = Matrix3::zeros();
    for v in b {
        s += v * v.transpose();
    }
    let e = s.symmetric_eigen();
    e.eigenvectors.column(e.eigenvalues.imin()).into_owned()
}

/// The image line (a, b, c: ax + by + c = 0) nearest the points.
fn image_line(p: &[Vector3<f64>]) -> Vector3<f64> {
    let n = p.len() as f64;
    let m = p.iter().sum::<Vector3<f64>>() / n;
    let mut s = nalgebra::Matrix2::zeros();
    for q in p {
        let d = nalgebra::Vector2::new(q.x - m.x, q.y - m.y);
        s += d * d.transpose();
    }
    let e = s.symmetric_eigen();
    let normal = e.eigenvectors.column(e.eigenvalues.imin()).into_owned();
    Vector3::new(normal.x, normal.y, -(normal.x * m.x + normal.y * m.y))
}

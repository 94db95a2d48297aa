//! The marker detector, on mono 8-bit frames: a local-contrast threshold
//! (at two scales, `threshold.rs`: the fine map's quadrilaterals read only
//! where they differ from the coarse map's), connected dark regions
//! (labelled on runs, so a textured seabed's many dark blobs cost little),
//! a quadrilateral from each region's convex hull,
//! bits sampled through the quadrilateral's homography and decoded in all
//! four rotations against the dictionary (a quadrilateral whose border reads
//! black but whose quiet zone or codeword reads off is read again on
//! corners refined first: a small or blurred marker's region lies inside
//! its edge), then the corners refined on the image: points along each side
//! at the half-way crossing between the black border and the white quiet
//! zone, fitted (with a camera, as great circles of bearings, exact under
//! the fisheye; without one, as image lines) and intersected.

mod decode;
mod quad;
mod refine;
mod regions;
mod threshold;

use super::dictionary::Dictionary;
use crate::camera::KannalaBrandt;
use decode::Miss;
use nalgebra::{Vector2, Vector3};
use quad::quad;
use refine::refine;
use regions::regions;
use threshold::{Threshold, threshold};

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
        let Threshold { coarse, mixed } = threshold(image, self.config.min_contrast);
        let mut out: Vec<Detection> = Vec::new();
        // The coarse pass's quadrilaterals: the mixed pass reads only those
        // it outlines otherwise, away from the markers already found.
        let mut seen: Vec<[Vector2<f64>; 4]> = Vec::new();
        for (pass, dark) in std::iter::once(coarse).chain(mixed).enumerate() {
            let found = out.len();
            for region in regions(&dark, w, h) {
                let Some(quad) = quad(&region, self.config.min_side) else {
                    continue;
                };
                if pass == 0 {
                    seen.push(quad);
                } else {
                    let centre = quad.iter().sum::<Vector2<f64>>() / 4.0;
                    if out[..found].iter().any(|d| inside(&d.corners, &centre))
                        || seen.iter().any(|c| same_quad(c, &quad))
                    {
                        continue;
                    }
                }
                if let Some(d) = self.read(image, &quad, camera) {
                    out.push(d);
                }
            }
        }
        // The same marker found twice (by both thresholds, or in a region
        // split by noise): keep the clearer reading.
        out.sort_by(|a, b| a.id.cmp(&b.id).then(b.margin.total_cmp(&a.margin)));
        out.dedup_by(|b, a| a.id == b.id && (a.corners[0] - b.corners[0]).norm() < 2.0);
        out
    }

    /// The marker a quadrilateral outlines, if it reads as one: decoded
    /// (again on refined corners where it is `Miss::Near`), its corners
    /// refined on the edges and, with a camera, the image of a square.
    fn read(
        &self,
        image: &Gray,
        quad: &[Vector2<f64>; 4],
        camera: Option<&KannalaBrandt>,
    ) -> Option<Detection> {
        // A small or blurred marker: its region's outline lies inside
        // the edge and rounds the corners, so the cells and the quiet
        // zone read off; the corners found on its edges read true.
        let decoded = match self.decode(image, quad, camera) {
            Err(Miss::Near) => refine(
                image,
                quad,
                self.dict.marker_cells(),
                camera,
                self.config.min_contrast,
                None,
            )
            .and_then(|q| self.decode(image, &q, camera).ok()),
            read => read.ok(),
        };
        let (mut d, levels) = decoded?;
        let corners = refine(
            image,
            &d.corners,
            self.dict.marker_cells(),
            camera,
            levels.contrast,
            Some(levels.white),
        )?;
        // With a camera, the corners must be the image of a square: a
        // corner found in the wrong place (part of the marker hidden
        // behind something with a straight edge) leaves a residual.
        if let Some(cam) = camera
            && square_residual(cam, &corners).is_none_or(|r| r > MAX_SQUARE_RESIDUAL)
        {
            return None;
        }
        d.corners = corners;
        Some(d)
    }
}

/// Whether `p` lies inside the convex quadrilateral `q` (either winding).
fn inside(q: &[Vector2<f64>; 4], p: &Vector2<f64>) -> bool {
    let side = |i: usize| {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        (b - a).perp(&(p - a))
    };
    let s = [side(0), side(1), side(2), side(3)];
    s.iter().all(|&v| v > 0.0) || s.iter().all(|&v| v < 0.0)
}

/// Whether two quadrilaterals have their corners within a pixel of each
/// other's (in any order).
fn same_quad(a: &[Vector2<f64>; 4], b: &[Vector2<f64>; 4]) -> bool {
    b.iter()
        .all(|q| a.iter().any(|p| (p - q).norm_squared() <= 1.0))
}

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

/// A marker drawn for the stages' tests: printed cells of `cell` pixels,
/// turned `turns` quarter turns clockwise, its printed area's corner at
/// (`origin`, `origin`) on a grey floor; and its outer border corners in
/// the image, clockwise from the image's top-left.
#[cfg(test)]
pub(super) fn drawn_marker(
    id: u32,
    turns: usize,
    cell: usize,
    origin: usize,
    size: usize,
) -> (Vec<u8>, [Vector2<f64>; 4]) {
    let dict = Dictionary::of(super::Family::ArucoOriginal);
    let n = dict.printed_cells();
    let mut cells = dict.cells(id).expect("an id of the dictionary");
    for _ in 0..turns {
        // A quarter turn clockwise: the new (r, c) is the old (n-1-c, r).
        cells = (0..n * n)
            .map(|k| cells[(n - 1 - k % n) * n + k / n])
            .collect();
    }
    let mut px = vec![120u8; size * size];
    for y in 0..size {
        for x in 0..size {
            let (Some(cx), Some(cy)) = (x.checked_sub(origin), y.checked_sub(origin)) else {
                continue;
            };
            if cx < n * cell && cy < n * cell {
                px[y * size + x] = if cells[(cy / cell) * n + cx / cell] {
                    220
                } else {
                    25
                };
            }
        }
    }
    // Pixel centres at integer coordinates: the border's outer edge lies
    // half a pixel before the first border pixel.
    let lo = (origin + cell) as f64 - 0.5;
    let hi = (origin + (n - 1) * cell) as f64 - 0.5;
    let corners = [
        Vector2::new(lo, lo),
        Vector2::new(hi, lo),
        Vector2::new(hi, hi),
        Vector2::new(lo, hi),
    ];
    (px, corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_quarter_turns_are_none_and_one_moves_each_bit_clockwise() {
        // 2×2: [a b; c d] turned clockwise is [c a; d b].
        assert_eq!(rotate(0b1000, 2), 0b0100);
        assert_eq!(rotate(0b0100, 2), 0b0001);
        let code = 0b1_0110_0101_1100_0011_1010_0110u64;
        let mut c = code;
        for _ in 0..4 {
            c = rotate(c, 5);
        }
        assert_eq!(c, code);
        assert_ne!(rotate(code, 5), code);
    }

    #[test]
    fn the_correctable_bits_follow_the_codes_distance() {
        // Two 2×2 codes three bits apart, each far from its own turns.
        let codes = [0b1000u64, 0b0111];
        let mut rotated = Vec::new();
        for (id, &c0) in codes.iter().enumerate() {
            let mut c = c0;
            for k in 0..4u8 {
                rotated.push((c, id as u32, k));
                c = rotate(c, 2);
            }
        }
        // 1000 against 0111: 4 bits; against 0100 (its own turn): 2.
        assert_eq!(min_distance(&rotated), 2);
    }

    #[test]
    fn a_drawn_marker_is_found_with_its_id_and_corners_in_every_turn() {
        let size = 140;
        let det = Detector::new(
            Dictionary::of(super::super::Family::ArucoOriginal),
            DetectorConfig::default(),
        );
        for turns in 0..4 {
            let (px, corners) = drawn_marker(42, turns, 12, 16, size);
            let image = Gray {
                width: size as u32,
                height: size as u32,
                pixels: &px,
            };
            let found = det.detect(&image, None);
            assert_eq!(found.len(), 1, "turns {turns}");
            let d = &found[0];
            assert_eq!((d.id, d.hamming), (42, 0));
            // The printed top-left corner, turned clockwise with the marker.
            for i in 0..4 {
                let e = (d.corners[i] - corners[(i + turns) % 4]).norm();
                assert!(e < 0.05, "turns {turns}, corner {i}: {e} px");
            }
        }
    }

    /// Marker 42 of the drawn image (`size` px square) found, alone, with
    /// no bit corrected and its corners within 0.05 px of `corners`.
    fn found_alone_and_true(px: &[u8], size: usize, corners: &[Vector2<f64>; 4]) {
        let image = Gray {
            width: size as u32,
            height: size as u32,
            pixels: px,
        };
        let det = Detector::new(
            Dictionary::of(super::super::Family::ArucoOriginal),
            DetectorConfig::default(),
        );
        let found = det.detect(&image, None);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!((found[0].id, found[0].hamming), (42, 0));
        for (i, (c, t)) in found[0].corners.iter().zip(corners).enumerate() {
            let e = (c - t).norm();
            assert!(e < 0.05, "corner {i}: {e} px");
        }
    }

    #[test]
    fn a_dim_marker_beside_a_saturated_plate_is_found() {
        // A far marker dim under the lamp (white 100, black 20) on dark
        // water (10), and a plate nearer the lamp saturated (255) from the
        // left edge to 6 px short of the marker's quiet zone: within the
        // coarse window (8 to 16 px each way) of the whole left side of the
        // zone, not within the fine one (4 to 8 px).
        let (size, cell, origin) = (140, 8, 32);
        let (px, corners) = drawn_marker(42, 0, cell, origin, size);
        let px: Vec<u8> = px
            .iter()
            .enumerate()
            .map(|(k, &v)| match v {
                _ if k % size < origin - 6 => 255,
                220 => 100,
                25 => 20,
                _ => 10,
            })
            .collect();
        found_alone_and_true(&px, size, &corners);
    }

    #[test]
    fn a_dim_marker_whose_quiet_zone_a_lit_face_abuts_and_partly_hides_is_found() {
        // The same dim marker (white 100, black 20, on water 10) under a
        // plate a layer up: its lit side (200) runs along the top of the
        // quiet zone from the third cell on, with no dark gap, and from the
        // sixth cell on stands in front of the zone itself down to the
        // border (a strip of the rim hidden, not of the border). Every
        // window over the top of the zone holds the face's white; only the
        // zone's own tiles hold its white.
        let (size, cell, origin) = (140, 8, 32);
        let (px, corners) = drawn_marker(42, 0, cell, origin, size);
        let px: Vec<u8> = px
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let (x, y) = (k % size, k / size);
                let face = (y < origin && x >= origin + 3 * cell)
                    || (y < origin + cell && x >= origin + 6 * cell && x < origin + 9 * cell);
                match v {
                    _ if face => 200,
                    220 => 100,
                    25 => 20,
                    _ => 10,
                }
            })
            .collect();
        found_alone_and_true(&px, size, &corners);
    }
}

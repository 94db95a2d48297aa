//! Decoding: a candidate quadrilateral's cells read through its
//! homography (on a virtual pinhole image under the fisheye), the border
//! and quiet zone checked, and the bits matched against the dictionary in
//! all four rotations.

use super::{Detection, Detector, Gray};
use crate::camera::KannalaBrandt;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

impl Detector {
    /// Reads the bits through the quad's homography and finds the codeword;
    /// also the marker's black-to-white contrast.
    pub(super) fn decode(
        &self,
        image: &Gray,
        quad: &[Vector2<f64>; 4],
        camera: Option<&KannalaBrandt>,
    ) -> Result<(Detection, Levels), Miss> {
        let cells = Cells {
            image,
            to_pixel: cell_to_pixel(quad, camera, self.dict.marker_cells() as f64)
                .ok_or(Miss::Unreadable)?,
        };
        let frame = self.read_frame(&cells)?;
        let (code, margin) = read_bits(&cells, self.dict.bits, &frame).ok_or(Miss::Unreadable)?;
        let (hamming, id, turns) = self.best_match(code).ok_or(Miss::Near)?;
        // With one side of the quiet zone behind a brighter surface, nothing
        // shows that the border ends where the quad does on that side: the
        // codeword must read whole and the grid must hold.
        if frame.hidden.is_some()
            && (hamming > 0 || !grid_holds(&cells, self.dict.marker_cells(), frame.threshold))
        {
            return Err(Miss::Near);
        }
        // The read grid equals the codeword turned `turns` quarter turns
        // clockwise: the marker's top-left corner is quad[turns].
        let k = turns as usize;
        let corners = std::array::from_fn(|i| quad[(k + i) % 4]);
        let detection = Detection {
            id,
            corners,
            hamming,
            margin,
        };
        let levels = Levels {
            contrast: frame.white - frame.black,
            white: frame.white,
        };
        Ok((detection, levels))
    }

    /// The border's black and the quiet zone's white, if they read as a
    /// whole marker's: black all round the border, white all round the
    /// zone, and no side of the zone darker than the light's smooth fall.
    fn read_frame(&self, cells: &Cells) -> Result<Frame, Miss> {
        let n = self.dict.marker_cells();
        let m = n as f64;
        let mut black = Vec::new();
        for i in 0..n {
            for j in 0..n {
                if i == 0 || j == 0 || i == n - 1 || j == n - 1 {
                    black.push(
                        cells
                            .value(j as f64 + 0.5, i as f64 + 0.5)
                            .ok_or(Miss::Unreadable)?,
                    );
                }
            }
        }
        // (side, u, v, value) of each quiet-zone sample.
        let mut ring: Vec<(usize, f64, f64, f64)> = Vec::with_capacity(4 * n);
        for k in 0..n {
            let t = k as f64 + 0.5;
            for (side, (u, v)) in [(t, -0.5), (t, m + 0.5), (-0.5, t), (m + 0.5, t)]
                .into_iter()
                .enumerate()
            {
                if let Some(value) = cells.value(u, v) {
                    ring.push((side, u, v, value));
                }
            }
        }
        if ring.len() < 2 * n {
            return Err(Miss::Unreadable);
        }
        let mut white: Vec<f64> = ring.iter().map(|s| s.3).collect();
        black.sort_by(f64::total_cmp);
        white.sort_by(f64::total_cmp);
        let b = black[black.len() / 2];
        let wv = white[white.len() / 2];
        if wv - b < self.config.min_contrast {
            return Err(Miss::Unreadable);
        }
        let threshold = 0.5 * (b + wv);
        // The border must read black and the quiet zone white all round:
        // a marker partly hidden (behind a block, off a plate) fails here.
        // Two border cells may read grey (on a marker 12 px a side, cells
        // of 1.5 px blur into their white neighbours), and a sixth of the
        // quiet zone: on a plate seen far off the axis the zone is under
        // two pixels wide on its foreshortened sides, and blends with the
        // border.
        let stray = black.iter().filter(|&&v| v > threshold).count();
        let grey = white.iter().filter(|&&v| v < threshold).count();
        let quiet = quiet_zone(&ring, wv, wv - b);
        if stray > 2 || grey * 6 > white.len() || quiet == Quiet::Dark {
            // A border that reads black but for a third of its cells: a
            // small marker whose corners are off by a pixel reads so, and
            // its cells read true on corners found on its edges.
            return Err(if stray * 3 <= black.len() {
                Miss::Near
            } else {
                Miss::Unreadable
            });
        }
        Ok(Frame {
            black: b,
            white: wv,
            threshold,
            hidden: match quiet {
                Quiet::Behind(side) => Some(side),
                _ => None,
            },
        })
    }

    /// The codeword nearest `code` in any rotation, within the correctable
    /// bits: (bits corrected, id, quarter turns).
    fn best_match(&self, code: u64) -> Option<(u32, u32, u8)> {
        let (best, id, turns) = self
            .rotated
            .iter()
            .map(|&(c, id, k)| ((c ^ code).count_ones(), id, k))
            .min_by_key(|&(d, _, _)| d)?;
        (best <= self.max_hamming).then_some((best, id, turns))
    }
}

/// A decoded marker's light as its frame read it: the black-to-white step
/// and the quiet zone's white (medians over the border and the zone).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Levels {
    pub contrast: f64,
    pub white: f64,
}

/// Why a quadrilateral did not decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Miss {
    /// Off the image, without contrast, or its border not black.
    Unreadable,
    /// A border black but for a third of its cells at most, and the rest
    /// reads off (border, quiet zone or codeword): the corners may be off
    /// by a pixel (a small or blurred marker's region lies inside its edge
    /// and rounds its corners), worth reading again on corners refined on
    /// the edges.
    Near,
}

/// A marker's black, white and the threshold between, as its frame reads,
/// and the side of its quiet zone wholly behind a brighter surface, if one is
/// (`Quiet::Behind`).
struct Frame {
    black: f64,
    white: f64,
    threshold: f64,
    hidden: Option<usize>,
}

/// The image read in marker cells.
struct Cells<'a> {
    image: &'a Gray<'a>,
    to_pixel: Box<CellToPixel<'a>>,
}

impl Cells<'_> {
    /// The image at the point (u, v) in cells.
    fn point(&self, u: f64, v: f64) -> Option<f64> {
        self.image.sample(&(self.to_pixel)(&Vector2::new(u, v))?)
    }

    /// A cell's value at (u, v): the mean of 3×3 points around it.
    fn value(&self, u: f64, v: f64) -> Option<f64> {
        let mut sum = 0.0;
        for dy in [-0.2, 0.0, 0.2] {
            for dx in [-0.2, 0.0, 0.2] {
                sum += self
                    .image
                    .sample(&(self.to_pixel)(&Vector2::new(u + dx, v + dy))?)?;
            }
        }
        Some(sum / 9.0)
    }
}

/// Where a point in cells (the marker `m` cells a side) lands in the image.
/// With a camera the homography maps onto a virtual pinhole image around
/// the marker's mean bearing and each point goes through the fisheye model
/// to its pixel, so the fisheye's curvature of the cells is followed
/// exactly; without one it maps onto the image directly.
fn cell_to_pixel<'a>(
    quad: &[Vector2<f64>; 4],
    camera: Option<&'a KannalaBrandt>,
    m: f64,
) -> Option<Box<CellToPixel<'a>>> {
    let square = [
        Vector2::new(0.0, 0.0),
        Vector2::new(m, 0.0),
        Vector2::new(m, m),
        Vector2::new(0.0, m),
    ];
    let Some(cam) = camera else {
        let h = homography(&square, quad)?;
        return Some(Box::new(move |p| apply(&h, p)));
    };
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
    Some(Box::new(move |p| {
        let q = apply(&h, p)?;
        cam.project(&(frame * Vector3::new(q.x, q.y, 1.0)))
    }))
}

/// How the quiet zone reads against the light's fall across the marker.
/// The zone's brightness follows the light smoothly (the lamp falls off
/// across a marker by a third at working range): a plane is fitted in cell
/// coordinates, and a side darker than it by 15% of the contrast (a block
/// face standing in for a hidden strip of the marker) fails. (8% rejected
/// far, foreshortened markers on plates with a narrow rim.) Samples brighter
/// than the zone's median `white` by half the contrast are another, brighter
/// surface in front of the zone (a plate a layer up whose lit side hides the
/// rim): they hide nothing of the marker (a hidden border cell reads white
/// and fails the border), so they take no part, neither in the plane, which
/// they would tilt until a true side read dark, nor as a side's samples.
/// Where they leave a side fewer than two samples, all samples count; and
/// where the plane through them all reads a side dark but only one side was
/// so left (a plate carried just above the marker, its lit face before that
/// side's whole zone: dave_slab, action 29), the other three judge, and the
/// decoder asks more of the marker (`Quiet::Behind`). Where two sides are
/// so left, so much bright is the light or a wrong square.
fn quiet_zone(ring: &[(usize, f64, f64, f64)], white: f64, contrast: f64) -> Quiet {
    let zone: Vec<_> = ring
        .iter()
        .copied()
        .filter(|s| s.3 <= white + 0.5 * contrast)
        .collect();
    let short: Vec<usize> = (0..4)
        .filter(|&side| zone.iter().filter(|s| s.0 == side).count() < 2)
        .collect();
    let judge = |samples: &[(usize, f64, f64, f64)]| {
        if dark_side(samples, contrast) {
            Quiet::Dark
        } else {
            Quiet::Clear
        }
    };
    match short[..] {
        [] => judge(&zone),
        _ if judge(ring) == Quiet::Clear => Quiet::Clear,
        [side] if judge(&zone) == Quiet::Clear => Quiet::Behind(side),
        _ => Quiet::Dark,
    }
}

/// How the quiet zone reads (`quiet_zone`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Quiet {
    /// No side darker than the light's fall.
    Clear,
    /// A side darker than the light's fall: something stands in for it.
    Dark,
    /// This side (top, bottom, left, right) wholly behind a brighter surface
    /// and the other three clear: nothing shows that the border ends where
    /// the quad does on that side.
    Behind(usize),
}

/// Whether a side of the samples is darker than the plane fitted through
/// them all by 15% of the contrast.
fn dark_side(samples: &[(usize, f64, f64, f64)], contrast: f64) -> bool {
    let Some(plane) = fit_plane(samples) else {
        return false;
    };
    (0..4).any(|side| {
        let r: Vec<f64> = samples
            .iter()
            .filter(|s| s.0 == side)
            .map(|&(_, u, v, value)| value - (plane[0] + plane[1] * u + plane[2] * v))
            .collect();
        !r.is_empty() && r.iter().sum::<f64>() / (r.len() as f64) < -0.15 * contrast
    })
}

/// Whether every cell of the marker (`m` cells a side, border and bits)
/// reads on its centre's side of the threshold at four points 0.3 of a cell
/// from its centre along both axes. A face in front of a marker that hides a
/// side's quiet zone and border leaves a dark square a cell narrower, which a
/// quad takes for the whole marker: its grid is squeezed across the cells,
/// and the points of a squeezed cell fall on both sides of a true cell's edge
/// wherever two neighbours differ (tests/detect.rs
/// `no_false_positives_over_a_thousand_frames`, frame 431: marker 2 cut so
/// read marker 0's bits). On a true grid the points are a fifth of a cell
/// inside the cell's edges.
fn grid_holds(cells: &Cells, m: usize, threshold: f64) -> bool {
    (0..m * m).all(|k| {
        let (u, v) = ((k % m) as f64 + 0.5, (k / m) as f64 + 0.5);
        let Some(centre) = cells.value(u, v) else {
            return false;
        };
        [(-0.3, -0.3), (0.3, -0.3), (-0.3, 0.3), (0.3, 0.3)]
            .iter()
            .all(|&(du, dv)| {
                cells
                    .point(u + du, v + dv)
                    .is_some_and(|p| (p > threshold) == (centre > threshold))
            })
    })
}

/// The `n`×`n` data bits (row-major, most significant first; 1 white) and
/// how clearly they read: the mean distance from the threshold as a share
/// of the contrast.
fn read_bits(cells: &Cells, n: usize, frame: &Frame) -> Option<(u64, f64)> {
    let mut code = 0u64;
    let mut margin = 0.0;
    let contrast = frame.white - frame.black;
    for i in 0..n {
        for j in 0..n {
            let v = cells.value(j as f64 + 1.5, i as f64 + 1.5)?;
            code = (code << 1) | u64::from(v > frame.threshold);
            margin += (v - frame.threshold).abs() / contrast;
        }
    }
    Some((code, margin / (n * n) as f64))
}

/// Maps a point in marker cells to its pixel.
type CellToPixel<'a> = dyn Fn(&Vector2<f64>) -> Option<Vector2<f64>> + 'a;

/// The homography taking `from[i]` to `to[i]` (four point pairs).
pub(super) fn homography(from: &[Vector2<f64>; 4], to: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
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

pub(super) fn apply(h: &Matrix3<f64>, p: &Vector2<f64>) -> Option<Vector2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    (q.z.abs() > 1e-12).then(|| Vector2::new(q.x / q.z, q.y / q.z))
}

#[cfg(test)]
mod tests {
    use super::super::drawn_marker;
    use super::*;
    use crate::fiducial::{DetectorConfig, Dictionary, Family};

    #[test]
    fn the_homography_maps_its_four_points_and_between() {
        let from = [
            Vector2::new(0.0, 0.0),
            Vector2::new(7.0, 0.0),
            Vector2::new(7.0, 7.0),
            Vector2::new(0.0, 7.0),
        ];
        let to = [
            Vector2::new(10.0, 12.0),
            Vector2::new(80.0, 20.0),
            Vector2::new(75.0, 90.0),
            Vector2::new(5.0, 70.0),
        ];
        let h = homography(&from, &to).unwrap();
        for i in 0..4 {
            assert!((apply(&h, &from[i]).unwrap() - to[i]).norm() < 1e-9);
        }
        // Lines stay lines: the middle of a side maps onto the image side.
        let m = apply(&h, &Vector2::new(3.5, 0.0)).unwrap();
        assert!((to[1] - to[0]).perp(&(m - to[0])).abs() < 1e-6);
        // A frame's third column is the axis asked for.
        let z = Vector3::new(0.3, -0.2, 0.9);
        let f = virtual_frame(&z);
        assert!((f.column(2) - z.normalize()).norm() < 1e-12);
        assert!((f.transpose() * f - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn a_drawn_marker_decodes_to_its_id_and_turn_and_a_blank_square_does_not() {
        let det = Detector::new(
            Dictionary::of(Family::ArucoOriginal),
            DetectorConfig::default(),
        );
        let size = 120;
        for turns in 0..4 {
            let (px, quad) = drawn_marker(300, turns, 10, 10, size);
            let image = Gray {
                width: size as u32,
                height: size as u32,
                pixels: &px,
            };
            let (d, Levels { contrast, .. }) = det.decode(&image, &quad, None).expect("it decodes");
            assert_eq!((d.id, d.hamming), (300, 0));
            assert_eq!(d.corners[0], quad[turns]);
            assert!((contrast - 195.0).abs() < 1.0, "{contrast}");
            assert!(d.margin > 0.45, "{}", d.margin);
        }
        // The same quad over a black square on white: the border reads, the
        // bits are all black, which is no codeword within two bits.
        let (mut px, quad) = drawn_marker(300, 0, 10, 10, size);
        for y in 20..80 {
            for x in 20..80 {
                px[y * size + x] = 25;
            }
        }
        let image = Gray {
            width: size as u32,
            height: size as u32,
            pixels: &px,
        };
        assert_eq!(det.decode(&image, &quad, None).err(), Some(Miss::Near));
    }

    #[test]
    fn a_brighter_surface_over_part_of_a_side_of_the_quiet_zone_is_no_dark_side() {
        // A zone of 100 with a contrast of 80, seven samples a side of a
        // marker seven cells wide (top, bottom, left, right).
        let ring = |value: &dyn Fn(usize, usize) -> f64| -> Vec<(usize, f64, f64, f64)> {
            let m = 7.0;
            let mut ring = Vec::new();
            for k in 0..7 {
                let t = k as f64 + 0.5;
                for (side, (u, v)) in [(t, -0.5), (t, m + 0.5), (-0.5, t), (m + 0.5, t)]
                    .into_iter()
                    .enumerate()
                {
                    ring.push((side, u, v, value(side, k)));
                }
            }
            ring
        };
        let flat = ring(&|_, _| 100.0);
        assert_eq!(quiet_zone(&flat, 100.0, 80.0), Quiet::Clear);
        // A side darker by 50 (the plane takes up a third of that as the
        // light's fall): something stands in.
        let darker = ring(&|side, _| if side == 0 { 50.0 } else { 100.0 });
        assert_eq!(quiet_zone(&darker, 100.0, 80.0), Quiet::Dark);
        // A lit face in front of four of the top's seven samples: with them
        // in the plane, the plane tilts and the left and right sides read
        // dark; without them the zone is flat.
        let face = |side, k| if side == 0 && k >= 3 { 200.0 } else { 100.0 };
        assert_eq!(quiet_zone(&ring(&face), 100.0, 80.0), Quiet::Clear);
        assert_eq!(
            quiet_zone(&ring(&face), 1000.0, 80.0),
            Quiet::Dark,
            "all samples in the plane"
        );
        // And a darker side still reads dark beside the face.
        let both = ring(&|side, k| if side == 1 { 50.0 } else { face(side, k) });
        assert_eq!(quiet_zone(&both, 100.0, 80.0), Quiet::Dark);
        // The whole top that bright (a carried plate's face in front of it):
        // all samples in the plane read the sides 25 below it; the other
        // three sides judge, read flat, and the top is behind the face.
        let top = ring(&|side, _| if side == 0 { 200.0 } else { 100.0 });
        assert!(dark_side(&top, 80.0));
        assert_eq!(quiet_zone(&top, 100.0, 80.0), Quiet::Behind(0));
        assert_eq!(quiet_zone(&top, 1000.0, 80.0), Quiet::Dark);
        // A top only a little brighter (126, with a contrast of 50) tilts
        // the plane through all samples too little to read a side dark:
        // clear, as it read before a side could drop out.
        let faint = ring(&|side, _| if side == 0 { 126.0 } else { 100.0 });
        assert!(!dark_side(&faint, 50.0));
        assert_eq!(quiet_zone(&faint, 100.0, 50.0), Quiet::Clear);
        // And a darker side still reads dark beside a face before the top.
        let top_and_dark = ring(&|side, _| match side {
            0 => 200.0,
            1 => 50.0,
            _ => 100.0,
        });
        assert_eq!(quiet_zone(&top_and_dark, 100.0, 80.0), Quiet::Dark);
        // Top and left bright (300): every sample counts, the plane tilts
        // and the bottom and right read 20 below it (by the two flat sides
        // alone they would not).
        let corner = ring(&|side, _| if side == 0 || side == 2 { 300.0 } else { 100.0 });
        assert_eq!(quiet_zone(&corner, 100.0, 80.0), Quiet::Dark);
    }

    #[test]
    fn a_marker_whose_whole_side_of_zone_is_behind_a_lit_face_reads_only_on_a_grid_that_holds() {
        let det = Detector::new(
            Dictionary::of(Family::ArucoOriginal),
            DetectorConfig::default(),
        );
        // A dim marker (white 110, black 12) printed in cells of 10 px from
        // (10, 10): the zone is printed cells 0 and 8, the border 1 and 7.
        let (size, cell) = (120, 10);
        let (px, quad) = drawn_marker(300, 0, cell, 10, size);
        let dim: Vec<u8> = px.iter().map(|&v| v / 2).collect();
        let lit = |px: &mut Vec<u8>, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>| {
            for y in ys {
                for x in xs.clone() {
                    px[y * size + x] = 255;
                }
            }
        };
        // A plate's lit face before the whole top of the zone (255, far above
        // the zone's 110): the marker reads, on its own corners.
        let mut plate = dim.clone();
        lit(&mut plate, 0..size, 0..20);
        let image = Gray {
            width: size as u32,
            height: size as u32,
            pixels: &plate,
        };
        let (d, _) = det.decode(&image, &quad, None).expect("the marker reads");
        assert_eq!((d.id, d.corners), (300, quad));
        let cells = Cells {
            image: &image,
            to_pixel: cell_to_pixel(&quad, None, 7.0).unwrap(),
        };
        let frame = det.read_frame(&cells).expect("the frame reads");
        assert_eq!(frame.hidden, Some(0));
        assert!(grid_holds(&cells, 7, frame.threshold));
        // A block's face before the right zone and border too: the dark
        // left is a cell narrower, and the quad on it reads a squeezed grid.
        let mut block = dim;
        lit(&mut block, 80..size, 0..size);
        let image = Gray {
            width: size as u32,
            height: size as u32,
            pixels: &block,
        };
        let mut cut = quad;
        cut[1].x -= cell as f64;
        cut[2].x -= cell as f64;
        let cells = Cells {
            image: &image,
            to_pixel: cell_to_pixel(&cut, None, 7.0).unwrap(),
        };
        assert!(!grid_holds(&cells, 7, 0.5 * (12.0 + 110.0)));
        assert!(det.decode(&image, &cut, None).is_err());
        // The same block a cell further right hides only the zone: the
        // marker's own quad reads.
        let mut zone_only = px.iter().map(|&v| v / 2).collect::<Vec<u8>>();
        lit(&mut zone_only, 90..size, 0..size);
        let image = Gray {
            width: size as u32,
            height: size as u32,
            pixels: &zone_only,
        };
        assert_eq!(det.decode(&image, &quad, None).map(|(d, _)| d.id), Ok(300));
    }
}

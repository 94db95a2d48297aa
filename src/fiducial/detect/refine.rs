//! Corner refinement: each side's edge found where the black border meets
//! the white quiet zone, fitted (a great circle of bearings under the
//! camera model, else an image line) and the sides intersected.

use super::Gray;
use crate::camera::KannalaBrandt;
use nalgebra::{Matrix3, Vector2, Vector3};

/// Largest RMS distance (pixels) of a side's edge points from the fitted
/// side before the side counts as broken.
const MAX_EDGE_RESIDUAL: f64 = 0.6;

/// Corners refined on the image: along each side, the half-way crossings
/// from the black border to the quiet zone, fitted and intersected. Sides
/// are great circles of bearings under the camera model, or image lines.
/// `contrast` is the marker's black-to-white step as decoding read it, and
/// `white` its quiet zone's white where decoding read one.
pub(super) fn refine(
    image: &Gray,
    corners: &[Vector2<f64>; 4],
    cells: usize,
    camera: Option<&KannalaBrandt>,
    contrast: f64,
    white: Option<f64>,
) -> Option<[Vector2<f64>; 4]> {
    // A scan counts where it steps by 10 grey levels, or by 40% of the
    // marker's own contrast where that is smaller (a far marker at the
    // lamp's edge reads white at 25 DN), never under 4.
    let min_step = (0.4 * contrast).clamp(4.0, 10.0);
    let zone = white.map(|w| Zone {
        white: w,
        brightest: w + 0.5 * contrast,
    });
    let mut c = *corners;
    for _ in 0..2 {
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        let mut lines = [Vector3::zeros(); 4];
        for i in 0..4 {
            let scans = side_points(
                image,
                &c[i],
                &c[(i + 1) % 4],
                &centre,
                cells,
                min_step,
                zone.as_ref(),
            );
            let points = edge_points(&scans, zone.as_ref());
            // A side must show its edge nearly all along, and straight (a
            // great circle under the camera): a side cut by something in
            // front of it fails, and the marker is not reported.
            if points.len() < 10 {
                return None;
            }
            let (line, residual) = fit_side(&points, camera)?;
            if residual > MAX_EDGE_RESIDUAL {
                return None;
            }
            lines[i] = line;
        }
        match intersect(&lines, &c, camera)? {
            Some(next) => c = next,
            None => return Some(c),
        }
    }
    Some(c)
}

/// The quiet zone's light as decoding read it: its white (the median round
/// the marker) and the brightest white a scan may cross to and still be
/// taken for the zone's.
struct Zone {
    white: f64,
    brightest: f64,
}

/// One scan across a side: where it crosses half-way to the brightest of
/// its outer half, that white, and, where that white is brighter than the
/// zone's (`Zone::brightest`), where it crosses half-way to the zone's own
/// white instead.
struct Scan {
    at: Vector2<f64>,
    white: f64,
    to_zone: Option<Vector2<f64>>,
}

/// The edge points of a side's scans, less those whose white is brighter
/// than the zone's: a brighter surface stands just beyond a quiet zone that
/// is narrow there (or hidden), and half-way to its white lies out in the
/// zone, not on the border's edge (decoding leaves such quiet-zone samples
/// out by the same rule, `decode::dark_side`). Where that would leave a
/// side under 10 points (the surface stands beyond the whole side: a plate
/// carried a layer up, its lit face against the zone), those scans count
/// where they cross half-way to the zone's own white.
fn edge_points(scans: &[Scan], zone: Option<&Zone>) -> Vec<Vector2<f64>> {
    let kept: Vec<Vector2<f64>> = scans
        .iter()
        .filter(|s| zone.is_none_or(|z| s.white <= z.brightest))
        .map(|s| s.at)
        .collect();
    if kept.len() >= 10 {
        kept
    } else {
        scans.iter().map(|s| s.to_zone.unwrap_or(s.at)).collect()
    }
}

/// Edge points along the side from `a` to `b` (the marker's centre at
/// `centre`): 13 scans across it, half a cell in and out.
fn side_points(
    image: &Gray,
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    centre: &Vector2<f64>,
    cells: usize,
    min_step: f64,
    zone: Option<&Zone>,
) -> Vec<Scan> {
    let along = b - a;
    let len = along.norm();
    let mut normal = Vector2::new(along.y, -along.x) / len;
    if normal.dot(&(0.5 * (a + b) - centre)) < 0.0 {
        normal = -normal;
    }
    let reach = (0.5 * len / cells as f64).clamp(1.5, 12.0);
    // Each point of a scan averages three samples along the edge, ¾ pixel
    // apart, against the sensor's noise.
    let across = along / len * 0.75;
    (0..13)
        .filter_map(|k| {
            let p = a + along * (0.12 + 0.76 * k as f64 / 12.0);
            edge_crossing(
                image,
                &(p - normal * reach),
                &(p + normal * reach),
                &across,
                min_step,
                zone,
            )
        })
        .collect()
}

/// Where a scan from `inner` (the border) to `outer` (the quiet zone)
/// crosses half-way from black to white, nearest its middle, and the white
/// it crossed to; and, where that white is brighter than `zone`'s, where
/// it crosses half-way to the zone's white.
fn edge_crossing(
    image: &Gray,
    inner: &Vector2<f64>,
    outer: &Vector2<f64>,
    across: &Vector2<f64>,
    min_step: f64,
    zone: Option<&Zone>,
) -> Option<Scan> {
    let steps = 24;
    let profile: Option<Vec<f64>> = (0..=steps)
        .map(|j| {
            let q = inner + (outer - inner) * (j as f64 / steps as f64);
            Some(
                (image.sample(&(q - across))? + image.sample(&q)? + image.sample(&(q + across))?)
                    / 3.0,
            )
        })
        .collect();
    let profile = profile?;
    // The border's black and the quiet zone's white: the darkest of the
    // inner half and the brightest of the outer. Far off the axis the cells
    // are foreshortened across a side, and the scan's ends reach past the
    // zone (into a darker floor) and past the border (into white data).
    let lo = profile[..=steps / 2]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let hi = profile[steps / 2..]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if hi - lo < min_step {
        return None;
    }
    // The crossing of `half` nearest the scan's middle, as a fraction of it.
    let crossing = |half: f64| {
        let j = (0..steps)
            .filter(|&j| profile[j] < half && profile[j + 1] >= half)
            .min_by_key(|&j| (2 * j as i64 - steps as i64).abs())?;
        Some((j as f64 + (half - profile[j]) / (profile[j + 1] - profile[j])) / steps as f64)
    };
    // Half-way to the zone's white counts only where the scan shows the
    // zone: a pixel or more beyond that crossing reads within a quarter of
    // the step of the zone's white. An edge where something brighter hides
    // the zone (a block's lit face over part of the marker) shows none, and
    // its side stays broken.
    let pixel = (outer - inner).norm() / steps as f64;
    let to_zone = zone
        .filter(|z| hi > z.brightest && z.white - lo >= min_step)
        .and_then(|z| {
            let s = crossing(0.5 * (lo + z.white))?;
            let near = 0.25 * (z.white - lo);
            let shown = (0..=steps)
                .filter(|&j| j as f64 > s * steps as f64 && (profile[j] - z.white).abs() <= near)
                .count();
            (shown as f64 * pixel >= 1.0).then_some(s)
        })
        .map(|s| inner + (outer - inner) * s);
    Some(Scan {
        at: inner + (outer - inner) * crossing(0.5 * (lo + hi))?,
        white: hi,
        to_zone,
    })
}

/// A side through its edge points and their RMS residual in pixels: a great
/// circle of bearings (its plane's normal; residuals angular, at the focal
/// length) under the camera model, else an image line.
fn fit_side(
    points: &[Vector2<f64>],
    camera: Option<&KannalaBrandt>,
) -> Option<(Vector3<f64>, f64)> {
    let Some(cam) = camera else {
        let h: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::new(p.x, p.y, 1.0)).collect();
        let l = image_line(&h);
        let rms = (h.iter().map(|p| l.dot(p).powi(2)).sum::<f64>() / h.len() as f64).sqrt();
        return Some((l, rms));
    };
    let bearings: Option<Vec<Vector3<f64>>> = points.iter().map(|p| cam.unproject(p)).collect();
    let bearings = bearings?;
    let n = plane_through_origin(&bearings);
    let rms = (bearings.iter().map(|b| n.dot(b).powi(2)).sum::<f64>() / bearings.len() as f64)
        .sqrt()
        * cam.fx.max(cam.fy);
    Some((n, rms))
}

/// The corners where neighbouring sides meet; `Some(None)` where a corner
/// would move implausibly far (a quarter of a side) or the lines are
/// parallel, so the corners `c` stand; `None` where a corner has no bearing.
fn intersect(
    lines: &[Vector3<f64>; 4],
    c: &[Vector2<f64>; 4],
    camera: Option<&KannalaBrandt>,
) -> Option<Option<[Vector2<f64>; 4]>> {
    let mut next = *c;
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
                    return Some(None);
                }
                next[i] = Vector2::new(d.x / d.z, d.y / d.z);
            }
        }
        if (next[i] - c[i]).norm() > 0.25 * (c[(i + 1) % 4] - c[i]).norm() {
            return Some(None);
        }
    }
    Some(Some(next))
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

#[cfg(test)]
mod tests {
    use super::super::drawn_marker;
    use super::*;

    /// A square test image of `size` px a side.
    fn square(pixels: &[u8], size: usize) -> Gray<'_> {
        Gray {
            width: size as u32,
            height: size as u32,
            pixels,
        }
    }

    #[test]
    fn corners_a_pixel_off_come_back_to_the_drawn_edges() {
        let size = 120;
        let (px, truth) = drawn_marker(7, 0, 10, 10, size);
        let image = square(&px, size);
        let off = [(1.0, -0.8), (-0.9, 0.7), (0.6, 1.0), (-1.0, -0.6)];
        let start: [Vector2<f64>; 4] =
            std::array::from_fn(|i| truth[i] + Vector2::new(off[i].0, off[i].1));
        let c = refine(&image, &start, 7, None, 195.0, None).expect("every side has its edge");
        for i in 0..4 {
            assert!((c[i] - truth[i]).norm() < 0.02, "corner {i}: {:?}", c[i]);
        }
        // A side hidden (the quiet zone painted black along the top): no
        // corners at all.
        let mut hidden = px.clone();
        for y in 0..20 {
            for x in 0..size {
                hidden[y * size + x] = 25;
            }
        }
        let image = square(&hidden, size);
        assert!(refine(&image, &truth, 7, None, 195.0, None).is_none());
    }

    #[test]
    fn a_brighter_surface_just_beyond_a_narrowed_quiet_zone_does_not_pull_the_edge_out() {
        // A dim marker (white 100, black 20, on water 10) whose quiet zone a
        // lit plate face (255) a layer up hides along the first 10 px of its
        // 56 px top side down to 2 px from the border (the first two of the
        // side's 13 scans), then blurred as the lens blurs (a 5-tap
        // binomial, σ = 1 px). Half-way from the
        // border's black to the face's white lies out in the remaining
        // zone; the zone's own white (decoding's, 100) tells those scans
        // apart. Refined from corners a pixel off, as decoding hands them.
        let (cell, origin) = (DIM_CELL, DIM_ORIGIN);
        let off = [(1.0, -0.8), (-0.9, 0.7), (0.6, 1.0), (-1.0, -0.6)];
        let (with, all) = dim_marker_refined(
            42,
            |x, y| y + 2 < origin + cell && x < origin + 2 * cell + 2,
            off,
        );
        assert!(with.expect("every side") < 0.05, "{with:?}");
        // The hazard itself: every scan counted, the top side tilts out.
        assert!(all.expect("every side") > 0.3, "{all:?}");
    }

    /// The layout of `dim_marker_refined`'s image: its cells' side and
    /// where the printed square begins, px.
    const DIM_CELL: usize = 8;
    const DIM_ORIGIN: usize = 32;

    /// Marker `id` drawn dim (white 100, black 20, on water 10, 140 px
    /// square, `DIM_CELL` px cells) with a lit face (255) where `lit(x, y)`,
    /// blurred as the lens blurs, and refined from its true corners moved by
    /// `off`: the worst corner error with the zone's white known (100, as
    /// decoding reads it) and without, each where the refinement succeeds.
    fn dim_marker_refined(
        id: u32,
        lit: impl Fn(usize, usize) -> bool,
        off: [(f64, f64); 4],
    ) -> (Option<f64>, Option<f64>) {
        let size = 140;
        let (px, truth) = drawn_marker(id, 0, DIM_CELL, DIM_ORIGIN, size);
        let sharp: Vec<f64> = px
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                if lit(k % size, k / size) {
                    255.0
                } else {
                    match v {
                        220 => 100.0,
                        25 => 20.0,
                        _ => 10.0,
                    }
                }
            })
            .collect();
        let blurred = lens_blur(&sharp, size);
        let image = square(&blurred, size);
        let worst =
            |c: &[Vector2<f64>; 4]| (0..4).map(|i| (c[i] - truth[i]).norm()).fold(0.0, f64::max);
        let start: [Vector2<f64>; 4] =
            std::array::from_fn(|i| truth[i] + Vector2::new(off[i].0, off[i].1));
        let with = refine(&image, &start, 7, None, 80.0, Some(100.0)).map(|c| worst(&c));
        let all = refine(&image, &start, 7, None, 80.0, None).map(|c| worst(&c));
        (with, all)
    }

    /// A square image blurred as the lens blurs: a 5-tap binomial across
    /// and down (σ = 1 px), rounded to bytes.
    fn lens_blur(sharp: &[f64], size: usize) -> Vec<u8> {
        let taps = [1.0, 4.0, 6.0, 4.0, 1.0].map(|t| t / 16.0);
        let blur = |img: &[f64], dx: usize, dy: usize| -> Vec<f64> {
            (0..size * size)
                .map(|k| {
                    let (x, y) = ((k % size) as i64, (k / size) as i64);
                    (0..5)
                        .map(|t| {
                            let o = t as i64 - 2;
                            let xs = (x + o * dx as i64).clamp(0, size as i64 - 1);
                            let ys = (y + o * dy as i64).clamp(0, size as i64 - 1);
                            taps[t] * img[ys as usize * size + xs as usize]
                        })
                        .sum()
                })
                .collect()
        };
        blur(&blur(sharp, 1, 0), 0, 1)
            .iter()
            .map(|v| v.round() as u8)
            .collect()
    }

    #[test]
    fn a_lit_plate_against_the_whole_quiet_zone_of_a_side_does_not_pull_it_out() {
        // dave_slab, action 64: a marker 0.83 m down (white 100, black 20)
        // whose quiet zone a plate carried a layer up (its face lit to 255)
        // meets along the whole top side, 4 px from the border (half the
        // zone). Every scan of that side crosses to the face's white, so
        // none can be left out; each counts where it crosses half-way to the
        // zone's own white, which it shows for 4 px.
        let off = [(0.8, 1.0), (-1.0, -0.7), (0.7, -1.0), (-0.6, 0.9)];
        let (with, all) = dim_marker_refined(7, |_, y| y + 4 < DIM_ORIGIN + DIM_CELL, off);
        assert!(with.expect("every side") < 0.05, "{with:?}");
        // Half-way to the face's white lies out in the zone: the top side
        // drawn 2 px out.
        assert!(all.expect("every side") > 1.0, "{all:?}");
    }

    #[test]
    fn a_scan_counts_half_way_to_the_zone_only_where_it_shows_the_zone() {
        // One row, read from the border (x = 0, black 20) outwards: a zone of
        // `zone` px (white 100) and then a lit face (255), blurred.
        let scan = |zone: usize| {
            let size = 40;
            let sharp: Vec<f64> = (0..size * size)
                .map(|k| match k % size {
                    x if x < 20 => 20.0,
                    x if x < 20 + zone => 100.0,
                    _ => 255.0,
                })
                .collect();
            let blurred = lens_blur(&sharp, size);
            let image = square(&blurred, size);
            let z = Zone {
                white: 100.0,
                brightest: 140.0,
            };
            let (inner, outer) = (Vector2::new(15.5, 20.0), Vector2::new(25.5, 20.0));
            let s = edge_crossing(
                &image,
                &inner,
                &outer,
                &Vector2::new(0.0, 0.75),
                10.0,
                Some(&z),
            )
            .expect("an edge");
            (s.at.x, s.to_zone.map(|p| p.x))
        };
        // The border's edge is at x = 19.5. With a 4 px zone shown, the
        // crossing half-way to the zone's white is on it; half-way to the
        // face's lies in the zone.
        let (at, to_zone) = scan(4);
        assert!(at > 20.5, "{at}");
        assert!(
            (to_zone.expect("the zone shows") - 19.5).abs() < 0.1,
            "{to_zone:?}"
        );
        // No zone: the face meets the border (something in front of the
        // marker); the edge is the face's, and no second crossing is taken.
        let (at, to_zone) = scan(0);
        assert!((at - 19.5).abs() < 0.1, "{at}");
        assert_eq!(to_zone, None);
    }

    #[test]
    fn lines_and_great_circles_fit_their_points() {
        // Points on 2x − y + 3 = 0.
        let p: Vec<Vector3<f64>> = (0..10)
            .map(|k| Vector3::new(k as f64, 2.0 * k as f64 + 3.0, 1.0))
            .collect();
        let l = image_line(&p);
        assert!(p.iter().all(|q| l.dot(q).abs() < 1e-9));
        // Bearings on the plane z = 0.5 x: its normal, up to sign.
        let b: Vec<Vector3<f64>> = (0..10)
            .map(|k| Vector3::new(1.0, k as f64 - 5.0, 0.5).normalize())
            .collect();
        let n = plane_through_origin(&b);
        let want = Vector3::new(0.5, 0.0, -1.0).normalize();
        assert!(
            (n - want).norm() < 1e-9 || (n + want).norm() < 1e-9,
            "{n:?}"
        );
    }
}

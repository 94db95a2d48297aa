//! The remap's lookup tables: for every output pixel, where it samples the
//! cube faces (its centre's and sub-samples' face coordinates) and in which
//! sampling class, and the tiles each class's pipeline draws.

use super::cube::{face_of, face_tan, face_uv, pixel_bearing};
use super::kit::push_f32;
use crate::camera::KannalaBrandt;
use nalgebra::Vector2;

/// The fisheye pass's per-pixel tables, made once per camera (the cube is
/// fixed to the camera, so where each output pixel samples never changes).
pub(super) struct RemapTables {
    /// Per pixel, two u32: (u, v) of its centre on its face in 16-bit fixed
    /// point (1/65535 of the face: 0.03 texel on a face of 2000), and the
    /// face | inside bits << 8 (bit 0 the centre, bits 1–4 the 2×2
    /// sub-samples at (∓¼, ∓¼), x fastest, inside the lens's field).
    pub(super) centres: Vec<u8>,
    /// Per pixel, two f32: the offset on the face of its two samples, ±¼
    /// pixel along its longer axis there.
    pub(super) pairs: Vec<u8>,
    /// Per pixel, four f32: a quarter pixel's step on the face in x (u, v)
    /// and in y.
    pub(super) quads: Vec<u8>,
    /// Per pixel, how few samples stand in for the 2×2 average
    /// (`RemapClass`).
    pub(super) class: Vec<u8>,
}

impl RemapTables {
    fn with_pixels(n: usize) -> Self {
        RemapTables {
            centres: Vec::with_capacity(8 * n),
            pairs: Vec::with_capacity(8 * n),
            quads: Vec::with_capacity(16 * n),
            class: Vec::with_capacity(n),
        }
    }

    fn append(&mut self, other: &RemapTables) {
        self.centres.extend_from_slice(&other.centres);
        self.pairs.extend_from_slice(&other.pairs);
        self.quads.extend_from_slice(&other.quads);
        self.class.extend_from_slice(&other.class);
    }
}

/// The fisheye pass's per-tile choices, in rising order of cost (a tile
/// takes its dearest pixel's).
#[derive(Clone, Copy)]
pub(super) enum RemapClass {
    /// Wholly outside the field: black, and the sensor's noise.
    Outside = 0,
    /// One sample at the centre.
    One = 1,
    /// Two, ±¼ pixel along the pixel's longer axis.
    Two = 2,
    /// The 2×2 sub-samples.
    Four = 3,
}

/// Where each output pixel samples the cube faces, from the camera model
/// (Kannala–Brandt solved by Newton's method in f64), and how few samples
/// stand in for the 2×2 average there: one at its centre where a pixel
/// spans at most `spread` face texels (the largest singular value of the
/// Jacobian of (u, v) over the pixel, in texels a pixel), so the ±¼-pixel
/// sub-samples fall within ±¼·`spread` texel, often inside one bilinear
/// cell, where the average of four symmetric samples of a bilinear function
/// is its centre value; two, ±¼ pixel along the pixel's longer axis (the
/// Jacobian's first right singular vector), where it spans at most
/// `spread` across that axis and 2·`spread` along it, as the cube faces
/// squeeze a pixel one way near their edges: the 2×2 pairs across the
/// axis then average to points on it; both only well inside the field.
/// The Jacobian comes from central differences over one pixel, each side's
/// bearing projected onto the centre's face, so the sub-samples never cross
/// to another face (the faces' margin holds them at a seam). Whether a
/// (sub-)sample lies inside the field is decided by its own bearing's θ.
pub(super) fn lookup_tables(camera: &KannalaBrandt, face_size: u32, spread: f64) -> RemapTables {
    use rayon::prelude::*;
    let (w, h) = (camera.width as usize, camera.height as usize);
    let limit = camera.monotonic_limit();
    let tan = face_tan(face_size);
    let texels = face_size as f64;
    let within = |x: f64, y: f64| {
        pixel_bearing(camera, x, y, limit).is_some_and(|(_, t)| t <= camera.max_theta)
    };
    let fixed = |u: f64| (u.clamp(0.0, 1.0) * 65535.0).round() as u32;
    // A pixel spans about 1/f rad of θ.
    let edge = 2.0 / camera.fx.min(camera.fy);
    let rows: Vec<RemapTables> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut row = RemapTables::with_pixels(w);
            for x in 0..w {
                let (px, py) = (x as f64, y as f64);
                let bearing = pixel_bearing(camera, px, py, limit);
                // Which samples lie inside the field: each by its own
                // bearing within a few pixels' θ of the field's edge, all
                // or none as the centre farther in or out.
                let bits = match bearing {
                    Some((_, t)) if t + edge < camera.max_theta => 0b11111,
                    Some((_, t)) if t - edge > camera.max_theta => 0,
                    None => 0,
                    Some((_, t)) => {
                        let mut bits = u32::from(t <= camera.max_theta);
                        for (k, (dx, dy)) in
                            [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)]
                                .into_iter()
                                .enumerate()
                        {
                            bits |= u32::from(within(px + dx, py + dy)) << (1 + k);
                        }
                        bits
                    }
                };
                let (Some((d, t)), true) = (bearing, bits != 0) else {
                    row.centres.extend_from_slice(&0u32.to_le_bytes());
                    row.centres.extend_from_slice(&0u32.to_le_bytes());
                    push_f32(&mut row.pairs, &[0.0; 2]);
                    push_f32(&mut row.quads, &[0.0; 4]);
                    row.class.push(RemapClass::Outside as u8);
                    continue;
                };
                let f = face_of(&d);
                let uv = face_uv(f, &d, tan);
                let mut j = [0.0f64; 4];
                for (k, (dx, dy)) in [(0.5, 0.0), (0.0, 0.5)].into_iter().enumerate() {
                    let a = pixel_bearing(camera, px + dx, py + dy, limit);
                    let b = pixel_bearing(camera, px - dx, py - dy, limit);
                    if let (Some((a, _)), Some((b, _))) = (a, b) {
                        let (ua, ub) = (face_uv(f, &a, tan), face_uv(f, &b, tan));
                        j[2 * k] = ua[0] - ub[0];
                        j[2 * k + 1] = ua[1] - ub[1];
                    }
                }
                let packed = fixed(uv[0]) | fixed(uv[1]) << 16;
                row.centres.extend_from_slice(&packed.to_le_bytes());
                row.centres
                    .extend_from_slice(&(f as u32 | bits << 8).to_le_bytes());
                // J's columns are (u, v) over x and over y.
                let m = nalgebra::Matrix2::new(j[0], j[2], j[1], j[3]);
                let svd = m.svd(false, true);
                let sv = svd.singular_values;
                let major = if sv[0] >= sv[1] { 0 } else { 1 };
                let axis = svd.v_t.map_or(Vector2::x(), |v| v.row(major).transpose());
                let o = 0.25 * m * axis;
                push_f32(&mut row.pairs, &[o.x as f32, o.y as f32]);
                push_f32(&mut row.quads, &j.map(|v| (0.25 * v) as f32));
                let (long, short) = (sv.max() * texels, sv.min() * texels);
                // Two pixels' worth of θ inside the field's edge.
                let deep = t + edge < camera.max_theta;
                let class = if !deep {
                    RemapClass::Four
                } else if long <= spread {
                    RemapClass::One
                } else if short <= spread && long <= 2.0 * spread {
                    RemapClass::Two
                } else {
                    RemapClass::Four
                };
                row.class.push(class as u8);
            }
            row
        })
        .collect();
    let mut all = RemapTables::with_pixels(w * h);
    for r in &rows {
        all.append(r);
    }
    all
}

/// Side of the tiles the fisheye pass is split into, pixels.
pub(super) const REMAP_TILE: usize = 16;

/// The output in tiles, as four lists of triangles (clip-space x, y), one
/// per `RemapClass`: the dearest class of a tile's pixels. Neighbouring
/// tiles of a class along a row are drawn as one rectangle, and runs that
/// repeat in the rows below as one taller rectangle: a rasterizer on the
/// CPU shades the 4×4 blocks of a triangle that covers whole bins of its
/// own (lavapipe's are 64 pixels) without testing each block's coverage.
pub(super) fn remap_tiles(class: &[u8], width: usize, height: usize) -> [Vec<f32>; 4] {
    let t = REMAP_TILE;
    let (cols, rows) = (width.div_ceil(t), height.div_ceil(t));
    let tile_class = tile_classes(class, width, height);
    // Runs of one class along each row of tiles: (first, end, class).
    let runs: Vec<Vec<(usize, usize, u8)>> = (0..rows)
        .map(|r| {
            let row = &tile_class[r * cols..(r + 1) * cols];
            let mut out = Vec::new();
            let mut start = 0;
            for i in 1..=cols {
                if i == cols || row[i] != row[start] {
                    out.push((start, i, row[start]));
                    start = i;
                }
            }
            out
        })
        .collect();
    let mut out = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    let ndc = |x: usize, y: usize| {
        [
            2.0 * x as f32 / width as f32 - 1.0,
            1.0 - 2.0 * y as f32 / height as f32,
        ]
    };
    let mut taken: Vec<Vec<bool>> = runs.iter().map(|r| vec![false; r.len()]).collect();
    for r in 0..rows {
        for (k, &run) in runs[r].iter().enumerate() {
            if taken[r][k] {
                continue;
            }
            // The same run in the rows below joins it.
            let mut last = r;
            while last + 1 < rows {
                match runs[last + 1].iter().position(|&o| o == run) {
                    Some(j) if !taken[last + 1][j] => {
                        taken[last + 1][j] = true;
                        last += 1;
                    }
                    _ => break,
                }
            }
            let (x0, x1) = (run.0 * t, (run.1 * t).min(width));
            let (y0, y1) = (r * t, ((last + 1) * t).min(height));
            let (a, b, c, d) = (ndc(x0, y0), ndc(x1, y0), ndc(x1, y1), ndc(x0, y1));
            // Counter-clockwise in clip space (y up), as the pipelines cull.
            out[run.2 as usize].extend([a, d, c, a, c, b].iter().flatten());
        }
    }
    out
}

/// Each tile's class: the dearest of its pixels' (row-major tiles of
/// `REMAP_TILE`).
pub(super) fn tile_classes(class: &[u8], width: usize, height: usize) -> Vec<u8> {
    let t = REMAP_TILE;
    let (cols, rows) = (width.div_ceil(t), height.div_ceil(t));
    let mut tile_class = vec![0u8; cols * rows];
    for (k, c) in tile_class.iter_mut().enumerate() {
        let (tx, ty) = ((k % cols) * t, (k / cols) * t);
        let (x1, y1) = ((tx + t).min(width), (ty + t).min(height));
        *c = (ty..y1)
            .flat_map(|y| (tx..x1).map(move |x| class[y * width + x]))
            .max()
            .unwrap_or(RemapClass::Four as u8);
    }
    tile_class
}

/// Samples each pixel takes as the device pass draws it: its tile's
/// class (0, 1, 2 or 4 samples), one where the remap takes one sample
/// everywhere.
pub(super) fn pixel_samples(
    class: &[u8],
    width: usize,
    height: usize,
    supersample: u32,
) -> Vec<u8> {
    let t = REMAP_TILE;
    let cols = width.div_ceil(t);
    let tiles = tile_classes(class, width, height);
    (0..width * height)
        .map(|p| {
            let c = tiles[(p / width / t) * cols + (p % width) / t];
            match c {
                0 => 0,
                _ if supersample < 4 => 1,
                1 => 1,
                2 => 2,
                _ => 4,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::cube::{face_rotation, scaled_camera};
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_remap_tables_decode_to_each_pixels_bearing_and_field() {
        // The water camera (skewed), whose field leaves the image's
        // corners alone outside it, and the land one, whose field's edge
        // cuts whole tiles out of them.
        for (cam, edge, outside_tiles) in [
            (crate::camera::default_camera(), 20, false),
            (crate::camera::land_camera(), 100, true),
        ] {
            remap_tables_decode(&scaled_camera(&cam, 360, 270), edge, outside_tiles);
        }
    }

    fn remap_tables_decode(cam: &KannalaBrandt, edge: usize, outside_tiles: bool) {
        let cam = cam.clone();
        let size = 2 * cam.fx.ceil() as u32;
        let tables = lookup_tables(&cam, size, 1.25);
        let tan = face_tan(size);
        let word = |b: &[u8], i: usize| u32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap());
        let (mut inside, mut outside) = (0, 0);
        for y in (0..270).step_by(3) {
            for x in (0..360).step_by(3) {
                let i = y * 360 + x;
                let (uv, bits) = (
                    word(&tables.centres, 2 * i),
                    word(&tables.centres, 2 * i + 1),
                );
                let face = (bits & 7) as usize;
                let field = bits >> 8;
                let centre_in = cam.unproject(&Vector2::new(x as f64, y as f64)).is_some();
                assert_eq!(field & 1 == 1, centre_in, "pixel ({x}, {y})");
                if !centre_in {
                    outside += 1;
                    continue;
                }
                inside += 1;
                // The centre's face coordinates, back to a direction: the
                // pixel's own bearing to the fixed point's 1/65535 of a face.
                let u = (uv & 0xffff) as f64 / 65535.0;
                let v = (uv >> 16) as f64 / 65535.0;
                let q = Vector3::new((2.0 * u - 1.0) * tan, (2.0 * v - 1.0) * tan, 1.0);
                let d = face_rotation(face).transpose() * q.normalize();
                let truth = cam.unproject(&Vector2::new(x as f64, y as f64)).unwrap();
                assert_eq!(face, face_of(&truth));
                assert!(
                    d.angle(&truth) < 2.0 * tan / 65535.0,
                    "pixel ({x}, {y}): {:e} rad",
                    d.angle(&truth)
                );
                // Deep inside the field every sub-sample is inside too.
                if cam.max_theta - truth.z.acos() > 0.05 {
                    assert_eq!(field, 0b11111, "pixel ({x}, {y})");
                }
            }
        }
        assert!(inside > 5000 && outside > edge, "{inside} {outside}");
        // Every pixel is drawn once, by the pipeline of its tile's dearest
        // class.
        let tiles = remap_tiles(&tables.class, 360, 270);
        let mut cover = vec![0u8; 360 * 270];
        for (k, list) in tiles.iter().enumerate() {
            for rect in list.chunks(12) {
                // The first and third corners: (x0, y0) and (x1, y1).
                let px = |i: usize| ((rect[i] + 1.0) * 0.5 * 360.0).round() as usize;
                let py = |i: usize| ((1.0 - rect[i]) * 0.5 * 270.0).round() as usize;
                let (x0, y0, x1, y1) = (px(0), py(1), px(4), py(5));
                for y in y0..y1 {
                    for x in x0..x1 {
                        cover[y * 360 + x] += 1;
                        assert!(tables.class[y * 360 + x] <= k as u8);
                    }
                }
            }
        }
        assert!(cover.iter().all(|&c| c == 1));
        assert_eq!(
            !tiles[RemapClass::Outside as usize].is_empty(),
            outside_tiles
        );
    }
}

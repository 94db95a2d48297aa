//! The fisheye camera: cube faces around the camera, then the remap through
//! the Kannala–Brandt model, then the readback. Every GPU resource is made
//! once in `Renderer::new`; a frame only writes uniforms and instances and
//! records two passes, or with the remap on the host the face pass alone:
//! the faces are read back and remapped on the host's cores (`remap.rs`),
//! which on a CPU device (lavapipe) takes about half the time the shader
//! does, and which `RemapAt::Auto` chooses there.

use super::gpu::{Gpu, RenderError};
use super::look::{SensorNoise, WaterLook};
use super::mesh::{self, Mesh, VERTEX_BYTES};
use super::remap::{HostNoise, HostRemap, RemapAt};
use crate::camera::KannalaBrandt;
use crate::fiducial::Dictionary;
use crate::physics::{BlockGeometry, BodyKind, Twin};
use crate::scene::Family;
use nalgebra::{Matrix3, Matrix4, Point3, UnitQuaternion, Vector2, Vector3};
use std::collections::VecDeque;

/// How to render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Output size, pixels. The camera's intrinsics are scaled to it.
    pub width: u32,
    pub height: u32,
    /// Mono 8-bit (the authors' Blackfly) or RGB for viewing.
    pub mono: bool,
    /// Pixels across a cube face; `None`: about `DEFAULT_FACE_TEXELS`·f
    /// (f: the focal length in output pixels).
    pub face_size: Option<u32>,
    /// Samples per pixel of the cube faces (1 or 4).
    pub msaa: u32,
    /// Samples per output pixel in the remap (1, or 4 on a 2×2 grid).
    pub supersample: u32,
    /// With 2×2: the tiles whose pixels each span at most this many face
    /// texels (and lie inside the field) take one sample a pixel, which
    /// there is within a fraction of a grey level of the 2×2 average
    /// (tests/render.rs measures it); those whose pixels span at most this
    /// across and twice this along their longer axis take two samples
    /// along it; 0: 2×2 everywhere.
    pub single_sample_spread: f64,
    /// Where the fisheye remap runs: in the shader, or on the host's cores,
    /// which is about twice as fast on a CPU device such as lavapipe; the
    /// frames agree to a grey level (tests/render.rs). Default `Auto`: the
    /// host for a CPU device, the shader for a GPU.
    pub remap: RemapAt,
    pub water: WaterLook,
    pub noise: SensorNoise,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Working distance the automatic exposure is set for, m.
    pub altitude: f64,
    /// Draw the vehicle's lower frame.
    pub vehicle: bool,
}

impl RenderSettings {
    /// Defaults for a camera: its own size, mono, antialiased by 2×2
    /// samples a pixel in the remap (the faces without MSAA: on lavapipe 4×
    /// MSAA costs half again as much for no gain in corner accuracy), default
    /// water and sensor noise.
    pub fn for_camera(camera: &KannalaBrandt) -> Self {
        RenderSettings {
            width: camera.width,
            height: camera.height,
            mono: true,
            face_size: None,
            msaa: 1,
            supersample: 4,
            single_sample_spread: 1.25,
            remap: RemapAt::Auto,
            water: WaterLook::default(),
            noise: SensorNoise::default(),
            seed: 0,
            altitude: 1.0,
            vehicle: true,
        }
    }
}

/// The markers the scene's plates carry: their family, ids (indexed by the
/// twin's marker index) and side, m.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSet {
    pub family: Family,
    pub ids: Vec<u32>,
    pub side: f64,
}

/// A rendered frame: row-major 8-bit pixels, 1 (mono) or 3 (RGB) channels.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    pub pixels: Vec<u8>,
}

impl Frame {
    /// Pixel value at (x, y), channel c.
    pub fn at(&self, x: u32, y: u32, c: u32) -> u8 {
        self.pixels[((y * self.width + x) * self.channels + c) as usize]
    }

    /// The frame as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        let kind = if self.channels == 1 {
            image::ExtendedColorType::L8
        } else {
            image::ExtendedColorType::Rgb8
        };
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&self.pixels, self.width, self.height, kind)
            .expect("a frame's buffer matches its size");
        out
    }
}

/// Kinds of mesh drawn, each with its own albedo; instances are grouped by
/// kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Floor,
    Foundation,
    Block,
    Plate,
    Marker,
    Vehicle,
}

const KINDS: [Kind; 6] = [
    Kind::Floor,
    Kind::Foundation,
    Kind::Block,
    Kind::Plate,
    Kind::Marker,
    Kind::Vehicle,
];

fn albedo(kind: Kind) -> [f32; 3] {
    match kind {
        Kind::Floor => [0.55, 0.50, 0.38],
        Kind::Foundation => [0.42, 0.42, 0.40],
        Kind::Block => [0.60, 0.59, 0.56],
        Kind::Plate => [0.72, 0.73, 0.75],
        Kind::Marker => [1.0, 1.0, 1.0],
        Kind::Vehicle => [0.06, 0.06, 0.07],
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct MeshRange {
    first_index: u32,
    index_count: u32,
    base_vertex: i32,
}

/// Rotations `face_from_camera` of the cube's faces, in texture-layer order
/// +X −X +Y −Y +Z −Z (rows: the face's x, y, z axes in the camera frame).
/// The same table as `sample_faces` in shaders/fisheye.wgsl.
pub(crate) fn face_rotation(face: usize) -> Matrix3<f64> {
    let rows: [[f64; 9]; 6] = [
        [0., 0., -1., 0., 1., 0., 1., 0., 0.],
        [0., 0., 1., 0., 1., 0., -1., 0., 0.],
        [1., 0., 0., 0., 0., -1., 0., 1., 0.],
        [1., 0., 0., 0., 0., 1., 0., -1., 0.],
        [1., 0., 0., 0., 1., 0., 0., 0., 1.],
        [-1., 0., 0., 0., 1., 0., 0., 0., -1.],
    ];
    Matrix3::from_row_slice(&rows[face])
}

/// The face a camera-frame direction falls on (the largest component).
pub(crate) fn face_of(d: &Vector3<f64>) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { 0 } else { 1 }
    } else if a.y >= a.z {
        if d.y > 0.0 { 2 } else { 3 }
    } else if d.z > 0.0 {
        4
    } else {
        5
    }
}

/// Tan of a face's half-angle: 45° plus a margin of a few face pixels, so
/// bilinear samples near a face's edge never read past it.
fn face_tan(size: u32) -> f64 {
    1.0 + 6.0 / size as f64
}

/// Default pixels across a cube face per output pixel of focal length.
/// A face of 2·f texels has one texel a pixel at the image's centre (a
/// face's texels span 2/N rad at its middle, the fisheye's pixels 1/f rad
/// radially everywhere) and ever smaller texels towards its edges: by 45°
/// off axis a down face's texels are half a pixel radially, and the remap
/// averages 2 or 4 samples of them a pixel. At 1.6·f the centre's texels
/// are 1.25 pixels and those beyond 26° off axis at most one, for 36% fewer
/// texels to draw: on lavapipe, where the faces' fragments are half the
/// cost of a frame, the rendered two_hop runs 1.35–1.5× as fast (60 s of
/// it: 35.5 → 26.3 s and 33.0 → 21.0 s wall), with its localization error
/// unchanged (mean 6.6 mm, 95th percentile 12.5 mm over those 60 s; over
/// the whole mission 6.9 and 13.6 mm, as with 2·f) and the rendered
/// corners' worst error across the field 0.12 px against 0.10 px
/// (tests/render.rs checks both sizes). `--face-size` takes 2·f back where
/// the centre must be sampled pixel for pixel.
pub const DEFAULT_FACE_TEXELS: f64 = 1.6;

/// Near and far planes of the faces, m.
const NEAR: f64 = 0.005;
const FAR: f64 = 300.0;

/// Pixels of the printed texture per marker cell.
const TEXELS_PER_CELL: usize = 32;

/// The camera's intrinsics for another output size (each axis scaled).
pub fn scaled_camera(camera: &KannalaBrandt, width: u32, height: u32) -> KannalaBrandt {
    let (sx, sy) = (
        width as f64 / camera.width as f64,
        height as f64 / camera.height as f64,
    );
    // Pixel centres at integer coordinates: scale about the image's corner
    // at (−½, −½).
    KannalaBrandt {
        fx: camera.fx * sx,
        fy: camera.fy * sy,
        cx: (camera.cx + 0.5) * sx - 0.5,
        cy: (camera.cy + 0.5) * sy - 0.5,
        width,
        height,
        ..camera.clone()
    }
}

/// Which faces the camera's image needs and the part of each (scissor: x,
/// y, w, h in face pixels), found by unprojecting the image's pixel corners.
fn face_coverage(camera: &KannalaBrandt, size: u32) -> Vec<(usize, [u32; 4])> {
    let tan = face_tan(size);
    let mut lo = [[f64::INFINITY; 2]; 6];
    let mut hi = [[f64::NEG_INFINITY; 2]; 6];
    let step = 2usize;
    let mut visit = |x: f64, y: f64| {
        if let Some(d) = camera.unproject(&Vector2::new(x, y)) {
            let f = face_of(&d);
            let q = face_rotation(f) * d;
            let u = (0.5 + 0.5 * q.x / (q.z * tan)) * size as f64;
            let v = (0.5 + 0.5 * q.y / (q.z * tan)) * size as f64;
            lo[f] = [lo[f][0].min(u), lo[f][1].min(v)];
            hi[f] = [hi[f][0].max(u), hi[f][1].max(v)];
        }
    };
    let (w, h) = (camera.width as usize, camera.height as usize);
    for j in (0..=h).step_by(step).chain([h]) {
        for i in (0..=w).step_by(step).chain([w]) {
            visit(i as f64 - 0.5, j as f64 - 0.5);
        }
    }
    let margin = 4.0;
    let mut out = Vec::new();
    for f in 0..6 {
        if lo[f][0] > hi[f][0] {
            continue;
        }
        let x0 = (lo[f][0] - margin).floor().clamp(0.0, size as f64) as u32;
        let y0 = (lo[f][1] - margin).floor().clamp(0.0, size as f64) as u32;
        let x1 = (hi[f][0] + margin).ceil().clamp(0.0, size as f64) as u32;
        let y1 = (hi[f][1] + margin).ceil().clamp(0.0, size as f64) as u32;
        if x1 > x0 && y1 > y0 {
            out.push((f, [x0, y0, x1 - x0, y1 - y0]));
        }
    }
    out
}

/// A pixel's unit bearing and θ, continued past the valid field up to
/// where the model folds (`limit`); `None` beyond.
fn pixel_bearing(
    camera: &KannalaBrandt,
    x: f64,
    y: f64,
    limit: f64,
) -> Option<(Vector3<f64>, f64)> {
    let mx = (x - camera.cx) / camera.fx;
    let my = (y - camera.cy) / camera.fy;
    let td = (mx * mx + my * my).sqrt();
    let t = camera.undistort_theta_within(td, limit)?;
    if td <= 1e-300 {
        return Some((Vector3::z(), 0.0));
    }
    let s = t.sin() / td;
    Some((Vector3::new(mx * s, my * s, t.cos()), t))
}

/// Texture coordinates on face `face` (0..1 across the drawn face, its
/// margin included) of a camera-frame direction; the same projection as the
/// faces' clip matrices.
fn face_uv(face: usize, d: &Vector3<f64>, tan: f64) -> [f64; 2] {
    let q = face_rotation(face) * d;
    [0.5 + 0.5 * q.x / (q.z * tan), 0.5 + 0.5 * q.y / (q.z * tan)]
}

/// The fisheye pass's per-pixel tables, made once per camera (the cube is
/// fixed to the camera, so where each output pixel samples never changes).
struct RemapTables {
    /// Per pixel, two u32: (u, v) of its centre on its face in 16-bit fixed
    /// point (1/65535 of the face: 0.03 texel on a face of 2000), and the
    /// face | inside bits << 8 (bit 0 the centre, bits 1–4 the 2×2
    /// sub-samples at (∓¼, ∓¼), x fastest, inside the lens's field).
    centres: Vec<u8>,
    /// Per pixel, two f32: the offset on the face of its two samples, ±¼
    /// pixel along its longer axis there.
    pairs: Vec<u8>,
    /// Per pixel, four f32: a quarter pixel's step on the face in x (u, v)
    /// and in y.
    quads: Vec<u8>,
    /// Per pixel, how few samples stand in for the 2×2 average
    /// (`RemapClass`).
    class: Vec<u8>,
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
enum RemapClass {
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
fn lookup_tables(camera: &KannalaBrandt, face_size: u32, spread: f64) -> RemapTables {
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
const REMAP_TILE: usize = 16;

/// The output in tiles, as four lists of triangles (clip-space x, y), one
/// per `RemapClass`: the dearest class of a tile's pixels. Neighbouring
/// tiles of a class along a row are drawn as one rectangle, and runs that
/// repeat in the rows below as one taller rectangle: a rasterizer on the
/// CPU shades the 4×4 blocks of a triangle that covers whole bins of its
/// own (lavapipe's are 64 pixels) without testing each block's coverage.
fn remap_tiles(class: &[u8], width: usize, height: usize) -> [Vec<f32>; 4] {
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
fn tile_classes(class: &[u8], width: usize, height: usize) -> Vec<u8> {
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
fn pixel_samples(class: &[u8], width: usize, height: usize, supersample: u32) -> Vec<u8> {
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

fn push_f32(out: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn mat4_cols(m: &Matrix4<f64>) -> [f32; 16] {
    let mut out = [0.0f32; 16];
    for (o, v) in out.iter_mut().zip(m.iter()) {
        *o = *v as f32;
    }
    out
}

/// `world_from_body` as a 4×4 matrix.
fn pose_matrix(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Matrix4<f64> {
    let mut m = q.to_homogeneous();
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(p);
    m
}

/// The pixel mip chain of one marker's printed square (R8, white 255).
fn marker_mips(dict: &Dictionary, id: u32) -> Vec<(usize, Vec<u8>)> {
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

/// The multisampled face target and the texture it resolves into.
struct Multisampled {
    samples: wgpu::TextureView,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
}

/// The offscreen fisheye camera.
pub struct Renderer {
    gpu: Gpu,
    camera: KannalaBrandt,
    settings: RenderSettings,
    exposure: f64,
    face_size: u32,
    faces: Vec<(usize, [u32; 4])>,
    face_pipeline: wgpu::RenderPipeline,
    marker_pipeline: wgpu::RenderPipeline,
    /// The fisheye pass for each `RemapClass` (none, one sample a pixel,
    /// two and 2×2), and the tiles each draws (vertex buffer, vertices).
    remap_pipelines: [wgpu::RenderPipeline; 4],
    remap_tiles: [(wgpu::Buffer, u32); 4],
    face_uniforms: wgpu::Buffer,
    look_uniform: wgpu::Buffer,
    lens_uniform: wgpu::Buffer,
    face_group: wgpu::BindGroup,
    marker_group: wgpu::BindGroup,
    remap_group: wgpu::BindGroup,
    msaa_color: Option<Multisampled>,
    face_array: wgpu::Texture,
    depth: wgpu::TextureView,
    face_layers: Vec<wgpu::TextureView>,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
    bytes_per_pixel: u32,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    meshes: [MeshRange; 6],
    instances: wgpu::Buffer,
    capacity: usize,
    scratch: Vec<u8>,
    ranges: [(u32, u32); 6],
    markers: MarkerSet,
    /// Frames submitted and not yet collected, oldest first.
    in_flight: VecDeque<InFlight>,
    /// The remap on the host: its samples, the faces' two readback buffers
    /// (one for the frame being drawn, one for the frame being remapped)
    /// and their bytes a row and a face.
    host: Option<HostPath>,
}

struct HostPath {
    remap: HostRemap,
    faces: [wgpu::Buffer; 2],
    row: u32,
    layer: u64,
}

/// A frame on its way: which readback buffer it goes to (the host's
/// path), its number (its sensor noise) and its submission.
struct InFlight {
    slot: usize,
    frame: u64,
    submission: wgpu::SubmissionIndex,
}

const FACE_STRIDE: u64 = 256;
const INSTANCE_BYTES: u64 = 80;

impl Renderer {
    /// A renderer for the twin's world: its meshes, marker textures and
    /// every buffer sized once. `capacity` bounds the blocks and plates it
    /// can draw (the twin may grow up to it).
    pub fn new(
        gpu: Gpu,
        camera: &KannalaBrandt,
        settings: RenderSettings,
        twin: &Twin,
        markers: MarkerSet,
        capacity: usize,
    ) -> Result<Renderer, RenderError> {
        let limit = gpu.limits.max_texture_dimension_2d;
        let (w, h) = (settings.width, settings.height);
        if w == 0 || h == 0 {
            return Err(RenderError::Size {
                width: w,
                height: h,
                reason: "a frame needs at least one pixel each way".into(),
            });
        }
        if w > limit || h > limit {
            return Err(RenderError::Size {
                width: w,
                height: h,
                reason: format!("the device makes textures of at most {limit} pixels a side"),
            });
        }
        let camera = scaled_camera(camera, w, h);
        let f = camera.fx.max(camera.fy);
        let face_size = match settings.face_size {
            Some(n) if n < 16 => {
                return Err(RenderError::FaceSize {
                    size: n,
                    reason: "a cube face needs at least 16 pixels a side".into(),
                });
            }
            Some(n) if n > limit => {
                return Err(RenderError::FaceSize {
                    size: n,
                    reason: format!("the device makes textures of at most {limit} pixels a side"),
                });
            }
            Some(n) => n,
            None => ((DEFAULT_FACE_TEXELS * f).ceil() as u32).clamp(16, limit),
        };
        let faces = face_coverage(&camera, face_size);
        let device = &gpu.device;
        let msaa = if settings.msaa >= 4 { 4 } else { 1 };

        // Meshes: one vertex and one index buffer, a range per kind.
        let grid = twin
            .foundations()
            .first()
            .map(|(g, _)| g.clone())
            .or_else(|| twin.bodies().first().map(|b| b.grid.clone()))
            .unwrap_or_default();
        let geometry = BlockGeometry::for_grid(&grid);
        let (face_height, plate_half) = twin
            .bodies()
            .iter()
            .find_map(|b| match b.kind {
                BodyKind::Plate {
                    face_height,
                    half_side,
                    ..
                } => Some((face_height, half_side)),
                _ => None,
            })
            .unwrap_or((
                geometry.plate_top(0.0),
                geometry.plate_half_side(twin.marker_size),
            ));
        let dict = Dictionary::of(markers.family);
        let printed = markers.side * dict.printed_cells() as f64 / dict.marker_cells() as f64;
        let mut foundation = Mesh::default();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for (g, columns) in twin.foundations() {
            foundation.append(&mesh::foundation(g, columns));
            for c in columns {
                let p = Vector3::new(c[0] as f64 * g.pitch, c[1] as f64 * g.pitch, 0.0);
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
        let (floor_centre, floor_z) = if lo.x.is_finite() {
            (Point3::from(0.5 * (lo + hi)), -0.1)
        } else {
            (
                Point3::origin(),
                if twin.has_seabed() { 0.0 } else { f64::NAN },
            )
        };
        let floor = if floor_z.is_nan() {
            Mesh::default()
        } else {
            mesh::floor(&floor_centre, 400.0, floor_z - 1e-3)
        };
        let parts: [Mesh; 6] = [
            floor,
            foundation,
            mesh::block(&geometry),
            mesh::plate(&geometry, face_height, plate_half),
            mesh::marker_face(printed, face_height),
            if settings.vehicle {
                mesh::vehicle_frame(twin.hull_size())
            } else {
                Mesh::default()
            },
        ];
        let mut vbytes = Vec::new();
        let mut ibytes = Vec::new();
        let mut meshes = [MeshRange::default(); 6];
        let (mut nv, mut ni) = (0u32, 0u32);
        for (k, m) in parts.iter().enumerate() {
            meshes[k] = MeshRange {
                first_index: ni,
                index_count: m.indices.len() as u32,
                base_vertex: nv as i32,
            };
            for v in &m.vertices {
                push_f32(&mut vbytes, &v.position);
                push_f32(&mut vbytes, &v.normal);
                push_f32(&mut vbytes, &v.uv);
            }
            for i in &m.indices {
                ibytes.extend_from_slice(&i.to_le_bytes());
            }
            nv += m.vertices.len() as u32;
            ni += m.indices.len() as u32;
        }
        // Never an empty buffer.
        vbytes.resize(vbytes.len().max(VERTEX_BYTES as usize), 0);
        ibytes.resize(ibytes.len().max(4), 0);
        let vertices = buffer_init(
            device,
            &gpu.queue,
            "vertices",
            &vbytes,
            wgpu::BufferUsages::VERTEX,
        );
        let indices = buffer_init(
            device,
            &gpu.queue,
            "indices",
            &ibytes,
            wgpu::BufferUsages::INDEX,
        );
        // Floor, foundation, vehicle, and a block, plate and marker face a body.
        let capacity = capacity.max(twin.bodies().len());
        let max_instances = 3 + 2 * capacity;
        let instances = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: INSTANCE_BYTES * max_instances as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        // Marker textures: one layer per marker, with mips.
        let layers = markers.ids.len().max(1) as u32;
        let mips0 = marker_mips(&dict, markers.ids.first().copied().unwrap_or(0));
        let side = mips0[0].0 as u32;
        let marker_texture = texture(
            device,
            "markers",
            [side, side, layers],
            mips0.len() as u32,
            1,
            wgpu::TextureFormat::R8Unorm,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        );
        for layer in 0..layers {
            let id = markers.ids.get(layer as usize).copied().unwrap_or(0);
            for (level, (s, data)) in marker_mips(&dict, id).iter().enumerate() {
                let s = *s as u32;
                upload(
                    &gpu.queue,
                    &marker_texture,
                    level as u32,
                    layer,
                    data,
                    [s, s],
                    1,
                );
            }
        }
        let marker_view = marker_texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let marker_sampler = linear_sampler(device, "markers", true);

        // The cube faces: a 6-layer colour array, an MSAA target and depth.
        // Mono frames need only luminance on the faces.
        let face_format = if settings.mono {
            wgpu::TextureFormat::R8Unorm
        } else {
            wgpu::TextureFormat::Rgba8Unorm
        };
        let face_array = texture(
            device,
            "cube faces",
            [face_size, face_size, 6],
            1,
            1,
            face_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::COPY_SRC,
        );
        let face_layers: Vec<wgpu::TextureView> = (0..6)
            .map(|l| {
                face_array.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: l,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        let face_array_view = face_array.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        // With MSAA, each face resolves into a plain 2-D texture that is then
        // copied into its layer (lavapipe resolves every array layer's view
        // into layer 0).
        let msaa_color = (msaa > 1).then(|| {
            let target = |label, samples, usage| {
                texture(
                    device,
                    label,
                    [face_size, face_size, 1],
                    1,
                    samples,
                    face_format,
                    usage,
                )
            };
            let samples = target("face msaa", msaa, wgpu::TextureUsages::RENDER_ATTACHMENT);
            let resolved = target(
                "face resolved",
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            );
            Multisampled {
                samples: samples.create_view(&Default::default()),
                resolved_view: resolved.create_view(&Default::default()),
                resolved,
            }
        });
        let depth = texture(
            device,
            "face depth",
            [face_size, face_size, 1],
            1,
            msaa,
            wgpu::TextureFormat::Depth32Float,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());

        // The output image and its readback buffer.
        let (out_format, bytes_per_pixel) = if settings.mono {
            (wgpu::TextureFormat::R8Unorm, 1)
        } else {
            (wgpu::TextureFormat::Rgba8Unorm, 4)
        };
        let output = texture(
            device,
            "fisheye",
            [w, h, 1],
            1,
            1,
            out_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let output_view = output.create_view(&Default::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (w * bytes_per_pixel).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row as u64 * h as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        // Uniforms.
        let uniform = |label, size| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let face_uniforms = uniform("faces", FACE_STRIDE * 6);
        let look_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("look"),
            size: 7 * 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let lens_uniform = uniform("lens", 2 * 16);

        // Pipelines.
        let face_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("faces.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/faces.wgsl").into()),
        });
        let remap_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fisheye.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/fisheye.wgsl").into()),
        });
        let uniform_entry = |binding, dynamic: bool, visibility| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: dynamic,
                min_binding_size: None,
            },
            count: None,
        };
        let texture_entry = |binding, view_dimension, filterable| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable },
                view_dimension,
                multisampled: false,
            },
            count: None,
        };
        let array = wgpu::TextureViewDimension::D2Array;
        let sampler_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        };
        let face_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("face"),
            entries: &[
                uniform_entry(0, true, wgpu::ShaderStages::VERTEX),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let marker_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("markers"),
            entries: &[texture_entry(0, array, true), sampler_entry(1)],
        });
        let remap_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("remap"),
            entries: &[
                uniform_entry(0, false, wgpu::ShaderStages::FRAGMENT),
                texture_entry(1, array, true),
                sampler_entry(2),
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Uint,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                texture_entry(4, wgpu::TextureViewDimension::D2, false),
                texture_entry(5, wgpu::TextureViewDimension::D2, false),
            ],
        });
        let face_group = bind_group(
            device,
            "face",
            &face_layout,
            [
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &face_uniforms,
                    offset: 0,
                    size: wgpu::BufferSize::new(64),
                }),
                look_uniform.as_entire_binding(),
            ],
        );
        let marker_group = bind_group(
            device,
            "markers",
            &marker_layout,
            [
                wgpu::BindingResource::TextureView(&marker_view),
                wgpu::BindingResource::Sampler(&marker_sampler),
            ],
        );
        let face_sampler = linear_sampler(device, "faces", false);
        // Where every output pixel samples the faces, from the camera model.
        let tables = lookup_tables(&camera, face_size, settings.single_sample_spread);
        let host = (settings.remap.on(gpu.adapter.device_type) == RemapAt::Host).then(|| {
            let texel = if settings.mono { 1 } else { 4 };
            let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            let row = (face_size * texel).div_ceil(align) * align;
            let layer = row as u64 * face_size as u64;
            let samples =
                pixel_samples(&tables.class, w as usize, h as usize, settings.supersample);
            let remap = HostRemap::new(
                w as usize,
                h as usize,
                face_size as usize,
                texel as usize,
                row as usize,
                layer as usize,
                &tables.centres,
                &tables.pairs,
                &tables.quads,
                &samples,
            );
            let faces = ["faces readback 0", "faces readback 1"].map(|label| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: HostRemap::buffer_len(layer as usize, row as usize) as u64,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            });
            HostPath {
                remap,
                faces,
                row,
                layer,
            }
        });
        let mut tiles = remap_tiles(&tables.class, w as usize, h as usize);
        if settings.supersample < 4 {
            // One sample everywhere (where inside the field).
            let [_, one, two, four] = &mut tiles;
            one.append(two);
            one.append(four);
        }
        let tiles = tiles.map(|t| {
            let count = (t.len() / 2) as u32;
            let mut bytes = Vec::with_capacity(4 * t.len().max(2));
            push_f32(&mut bytes, &t);
            bytes.resize(bytes.len().max(8), 0);
            let buffer = buffer_init(
                device,
                &gpu.queue,
                "remap tiles",
                &bytes,
                wgpu::BufferUsages::VERTEX,
            );
            (buffer, count)
        });
        let table = |label: &str, data: &[u8], format, texel| {
            let t = texture(
                device,
                label,
                [w, h, 1],
                1,
                1,
                format,
                wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            );
            upload(&gpu.queue, &t, 0, 0, data, [w, h], texel);
            t.create_view(&Default::default())
        };
        let centre_view = table(
            "remap centres",
            &tables.centres,
            wgpu::TextureFormat::Rg32Uint,
            8,
        );
        let pair_view = table(
            "remap pairs",
            &tables.pairs,
            wgpu::TextureFormat::Rg32Float,
            8,
        );
        let quad_view = table(
            "remap quads",
            &tables.quads,
            wgpu::TextureFormat::Rgba32Float,
            16,
        );
        let remap_group = bind_group(
            device,
            "remap",
            &remap_layout,
            [
                lens_uniform.as_entire_binding(),
                wgpu::BindingResource::TextureView(&face_array_view),
                wgpu::BindingResource::Sampler(&face_sampler),
                wgpu::BindingResource::TextureView(&centre_view),
                wgpu::BindingResource::TextureView(&pair_view),
                wgpu::BindingResource::TextureView(&quad_view),
            ],
        );
        let face_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("faces"),
            bind_group_layouts: &[Some(&face_layout), Some(&marker_layout)],
            immediate_size: 0,
        });
        let vertex_attributes = [
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 0,
                shader_location: 0,
            },
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 12,
                shader_location: 1,
            },
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x2,
                offset: 24,
                shader_location: 2,
            },
        ];
        let instance_attributes: Vec<wgpu::VertexAttribute> = (0..5)
            .map(|i| wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x4,
                offset: 16 * i as u64,
                shader_location: 3 + i,
            })
            .collect();
        let face_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: VERTEX_BYTES,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attributes,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: INSTANCE_BYTES,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attributes,
            }),
        ];
        let face_constants = [
            ("BEAM", settings.water.lamp_beam),
            ("CAUSTICS", f64::from(settings.water.caustics > 0.0)),
            ("PRINT_BLACK", super::look::PRINT_BLACK),
            ("PRINT_WHITE", super::look::PRINT_WHITE),
            ("MONO", f64::from(settings.mono)),
        ];
        let face_stage = |entry| Stage {
            entry,
            constants: &face_constants,
            format: face_format,
        };
        let face_depth = wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let face_pipeline = pipeline(
            device,
            "faces",
            &face_pipeline_layout,
            &face_shader,
            &face_buffers,
            face_stage("fs_main"),
            Some(face_depth.clone()),
            msaa,
        );
        let marker_pipeline = pipeline(
            device,
            "marker faces",
            &face_pipeline_layout,
            &face_shader,
            &face_buffers,
            face_stage("fs_marker"),
            Some(face_depth),
            msaa,
        );
        let remap_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("remap"),
                bind_group_layouts: &[Some(&remap_layout)],
                immediate_size: 0,
            });
        // Nothing but noise outside the field, one sample a pixel where that
        // is the 2×2 average, two along the longer axis where those are,
        // 2×2 elsewhere.
        let tile_layout = wgpu::VertexBufferLayout {
            array_stride: 8,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x2,
                offset: 0,
                shader_location: 0,
            }],
        };
        let remap_pipelines = [0.0, 1.0, 2.0, 4.0].map(|samples| {
            pipeline(
                device,
                "remap",
                &remap_pipeline_layout,
                &remap_shader,
                &[Some(tile_layout.clone())],
                Stage {
                    entry: if settings.mono { "fs_mono" } else { "fs_rgb" },
                    constants: &[("SAMPLES", samples)],
                    format: out_format,
                },
                None,
                1,
            )
        });

        let exposure = settings.water.exposure_for(settings.altitude);
        let renderer = Renderer {
            gpu,
            camera,
            exposure,
            face_size,
            faces,
            face_pipeline,
            marker_pipeline,
            remap_pipelines,
            remap_tiles: tiles,
            face_uniforms,
            look_uniform,
            lens_uniform,
            face_group,
            marker_group,
            remap_group,
            msaa_color,
            face_array,
            depth,
            face_layers,
            output,
            output_view,
            readback,
            padded_row,
            bytes_per_pixel,
            vertices,
            indices,
            meshes,
            instances,
            capacity,
            scratch: Vec::with_capacity(INSTANCE_BYTES as usize * max_instances),
            ranges: [(0, 0); 6],
            markers,
            in_flight: VecDeque::new(),
            host,
            settings,
        };
        Ok(renderer)
    }

    /// The camera the frames are made with (scaled to the output size).
    pub fn camera(&self) -> &KannalaBrandt {
        &self.camera
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Where this renderer's remap runs (`Device` or `Host`, `Auto`
    /// resolved for its adapter).
    pub fn remap(&self) -> RemapAt {
        if self.host.is_some() {
            RemapAt::Host
        } else {
            RemapAt::Device
        }
    }

    /// Pixels across a cube face, and how many faces a frame draws.
    pub fn face_size(&self) -> u32 {
        self.face_size
    }

    pub fn faces_drawn(&self) -> usize {
        self.faces.len()
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    pub fn markers(&self) -> &MarkerSet {
        &self.markers
    }

    /// The exposure in use.
    pub fn exposure(&self) -> f64 {
        self.exposure
    }

    /// Renders the twin as the camera at `world_from_camera` sees it; `frame`
    /// numbers the frame (sensor noise depends on it), `time` drives the
    /// caustics. The same as `submit` then `collect`.
    pub fn render(
        &mut self,
        twin: &Twin,
        camera_position: &Vector3<f64>,
        world_from_camera: &UnitQuaternion<f64>,
        frame: u64,
        time: f64,
    ) -> Result<Frame, RenderError> {
        self.submit(twin, camera_position, world_from_camera, frame, time)?;
        self.collect()
    }

    /// Starts a frame of the twin as it is now and returns at once: the
    /// device works on it while the caller goes on (stepping the physics,
    /// say); `collect` waits for the oldest frame in flight. Up to
    /// `max_in_flight` frames are in flight: with the remap on the host,
    /// two, so that the device draws one while the host's cores remap the
    /// one before; a `submit` past that first collects and drops the
    /// oldest.
    pub fn submit(
        &mut self,
        twin: &Twin,
        camera_position: &Vector3<f64>,
        world_from_camera: &UnitQuaternion<f64>,
        frame: u64,
        time: f64,
    ) -> Result<(), RenderError> {
        while self.in_flight.len() >= self.max_in_flight() {
            self.collect()?;
        }
        self.write_instances(twin)?;
        self.write_uniforms(camera_position, world_from_camera, frame, time);
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        let water = self.settings.water.backscatter;
        let e = self.exposure;
        let clear = wgpu::Color {
            r: (water[0] * e).min(1.0),
            g: (water[1] * e).min(1.0),
            b: (water[2] * e).min(1.0),
            a: 1.0,
        };
        for &(face, rect) in &self.faces {
            let (view, resolve) = match &self.msaa_color {
                Some(m) => (&m.samples, Some(&m.resolved_view)),
                None => (&self.face_layers[face], None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("face"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: resolve,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.face_pipeline);
            pass.set_bind_group(0, &self.face_group, &[(face as u64 * FACE_STRIDE) as u32]);
            pass.set_bind_group(1, &self.marker_group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            pass.set_vertex_buffer(1, self.instances.slice(..));
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.set_scissor_rect(rect[0], rect[1], rect[2], rect[3]);
            // Nearest first (vehicle, markers, plates, blocks, foundation,
            // floor). Lavapipe shades a hidden fragment all the same (it
            // runs the whole shader under a mask); a GPU's early depth test
            // spares it.
            for (k, m) in self.meshes.iter().enumerate().rev() {
                let (first, count) = self.ranges[k];
                if m.index_count == 0 || count == 0 {
                    continue;
                }
                pass.set_pipeline(if KINDS[k] == Kind::Marker {
                    &self.marker_pipeline
                } else {
                    &self.face_pipeline
                });
                pass.draw_indexed(
                    m.first_index..m.first_index + m.index_count,
                    m.base_vertex,
                    first..first + count,
                );
            }
            drop(pass);
            if let Some(m) = &self.msaa_color {
                encoder.copy_texture_to_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &m.resolved,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    face_layer(&self.face_array, face),
                    face_extent(self.face_size),
                );
            }
        }
        if let Some(host) = &self.host {
            // The faces come back for the host's remap, into the buffer
            // that the frame still in flight, if any, does not use.
            let slot = self.in_flight.back().map_or(0, |f| 1 - f.slot);
            for &(face, _) in &self.faces {
                encoder.copy_texture_to_buffer(
                    face_layer(&self.face_array, face),
                    wgpu::TexelCopyBufferInfo {
                        buffer: &host.faces[slot],
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: face as u64 * host.layer,
                            bytes_per_row: Some(host.row),
                            rows_per_image: Some(self.face_size),
                        },
                    },
                    face_extent(self.face_size),
                );
            }
            let submission = self.gpu.queue.submit([encoder.finish()]);
            self.in_flight.push_back(InFlight {
                slot,
                frame,
                submission,
            });
            return Ok(());
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("fisheye"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.output_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.remap_group, &[]);
            for (pipeline, (tiles, count)) in self.remap_pipelines.iter().zip(&self.remap_tiles) {
                if *count > 0 {
                    pass.set_pipeline(pipeline);
                    pass.set_vertex_buffer(0, tiles.slice(..));
                    pass.draw(0..*count, 0..1);
                }
            }
        }
        let (w, h) = (self.settings.width, self.settings.height);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.output,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        let submission = self.gpu.queue.submit([encoder.finish()]);
        self.in_flight.push_back(InFlight {
            slot: 0,
            frame,
            submission,
        });
        Ok(())
    }

    /// Frames submitted and not yet collected.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// How many frames may be in flight at once: two with the remap on the
    /// host (one drawn, one remapped), one with the shader's, whose frame
    /// the device draws and remaps in one go.
    pub fn max_in_flight(&self) -> usize {
        if self.host.is_some() { 2 } else { 1 }
    }

    /// Waits for the oldest frame in flight and reads it back.
    pub fn collect(&mut self) -> Result<Frame, RenderError> {
        let Some(flight) = self.in_flight.pop_front() else {
            return Err(RenderError::Readback("no frame was submitted".into()));
        };
        let (w, h) = (self.settings.width, self.settings.height);
        let channels = if self.settings.mono { 1 } else { 3 };
        let slice = match &self.host {
            Some(host) => host.faces[flight.slot].slice(..),
            None => self.readback.slice(..),
        };
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(flight.submission),
                timeout: None,
            })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        if let Some(host) = &self.host {
            let n = &self.settings.noise;
            let noise = (!n.is_none()).then(|| HostNoise {
                read: n.read_noise as f32,
                full_well: n.full_well as f32,
                keys: noise_keys(self.settings.seed, flight.frame),
            });
            let mut pixels = Vec::new();
            {
                let data = slice
                    .get_mapped_range()
                    .map_err(|e| RenderError::Readback(e.to_string()))?;
                host.remap.run(&data, channels as usize, noise, &mut pixels);
            }
            host.faces[flight.slot].unmap();
            return Ok(Frame {
                width: w,
                height: h,
                channels,
                pixels,
            });
        }
        let mut pixels = Vec::with_capacity((w * h * channels) as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for row in 0..h as usize {
                let start = row * self.padded_row as usize;
                let line = &data[start..start + (w * self.bytes_per_pixel) as usize];
                if self.settings.mono {
                    pixels.extend_from_slice(line);
                } else {
                    for px in line.chunks_exact(4) {
                        pixels.extend_from_slice(&px[..3]);
                    }
                }
            }
        }
        self.readback.unmap();
        Ok(Frame {
            width: w,
            height: h,
            channels,
            pixels,
        })
    }

    fn write_instances(&mut self, twin: &Twin) -> Result<(), RenderError> {
        let bodies = twin.bodies();
        if bodies.len() > self.capacity {
            return Err(RenderError::Capacity {
                bodies: bodies.len(),
                capacity: self.capacity,
            });
        }
        self.scratch.clear();
        let mut count = 0u32;
        let identity = Matrix4::<f64>::identity();
        for (k, kind) in KINDS.iter().enumerate() {
            let first = count;
            let mut push = |scratch: &mut Vec<u8>, m: &Matrix4<f64>, layer: f32| {
                push_f32(scratch, &mat4_cols(m));
                let a = albedo(*kind);
                push_f32(scratch, &[a[0], a[1], a[2], layer]);
                count += 1;
            };
            match kind {
                Kind::Floor | Kind::Foundation => push(&mut self.scratch, &identity, -1.0),
                Kind::Vehicle => {
                    let (p, q) = twin.pose();
                    push(&mut self.scratch, &pose_matrix(&p, &q), -1.0)
                }
                Kind::Block | Kind::Plate | Kind::Marker => {
                    for b in bodies {
                        let (p, q) = twin.body_pose(b.id);
                        let m = pose_matrix(&p, &q);
                        match (&b.kind, kind) {
                            (BodyKind::Block, Kind::Block) => push(&mut self.scratch, &m, -1.0),
                            (BodyKind::Plate { .. }, Kind::Plate) => {
                                push(&mut self.scratch, &m, -1.0)
                            }
                            (
                                BodyKind::Plate {
                                    marker: Some(i), ..
                                },
                                Kind::Marker,
                            ) if *i < self.markers.ids.len() => {
                                push(&mut self.scratch, &m, *i as f32)
                            }
                            _ => {}
                        }
                    }
                }
            }
            self.ranges[k] = (first, count - first);
        }
        self.gpu
            .queue
            .write_buffer(&self.instances, 0, &self.scratch);
        Ok(())
    }

    fn write_uniforms(
        &mut self,
        position: &Vector3<f64>,
        world_from_camera: &UnitQuaternion<f64>,
        frame: u64,
        time: f64,
    ) {
        let camera_from_world = pose_matrix(position, world_from_camera)
            .try_inverse()
            .expect("a rigid transform is invertible");
        let s = face_tan(self.face_size);
        let clip = Matrix4::new(
            1.0 / s,
            0.0,
            0.0,
            0.0,
            0.0,
            -1.0 / s,
            0.0,
            0.0,
            0.0,
            0.0,
            FAR / (FAR - NEAR),
            -NEAR * FAR / (FAR - NEAR),
            0.0,
            0.0,
            1.0,
            0.0,
        );
        let mut bytes = vec![0u8; (FACE_STRIDE * 6) as usize];
        for face in 0..6 {
            let mut r = Matrix4::identity();
            r.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&face_rotation(face));
            let m = clip * r * camera_from_world;
            let mut chunk = Vec::with_capacity(64);
            push_f32(&mut chunk, &mat4_cols(&m));
            let at = face * FACE_STRIDE as usize;
            bytes[at..at + 64].copy_from_slice(&chunk);
        }
        let q = &self.gpu.queue;
        q.write_buffer(&self.face_uniforms, 0, &bytes);
        let w = &self.settings.water;
        let axis = world_from_camera * Vector3::z();
        let f3 = |v: [f64; 3], w: f64| [v[0] as f32, v[1] as f32, v[2] as f32, w as f32];
        let mut look = Vec::with_capacity(112);
        push_f32(&mut look, &f3([position.x, position.y, position.z], 1.0));
        push_f32(
            &mut look,
            &f3([position.x, position.y, position.z], w.lamp_power),
        );
        push_f32(&mut look, &f3([axis.x, axis.y, axis.z], w.lamp_beam));
        let ln2 = std::f64::consts::LN_2;
        push_f32(&mut look, &f3(w.attenuation.map(|c| c / ln2), 0.0));
        push_f32(&mut look, &f3(w.backscatter, 0.0));
        push_f32(&mut look, &f3(w.ambient, w.caustics));
        push_f32(&mut look, &[time as f32, self.exposure as f32, 0.0, 0.0]);
        q.write_buffer(&self.look_uniform, 0, &look);
        let n = &self.settings.noise;
        let mut lens = Vec::with_capacity(32);
        push_f32(
            &mut lens,
            &[n.read_noise as f32, n.full_well as f32, 255.0, 0.0],
        );
        for v in noise_keys(self.settings.seed, frame) {
            lens.extend_from_slice(&v.to_le_bytes());
        }
        lens.extend_from_slice(&u32::from(!n.is_none()).to_le_bytes());
        q.write_buffer(&self.lens_uniform, 0, &lens);
    }
}

/// Layer `face` of the cube-face array, as a copy's source or target.
fn face_layer(faces: &wgpu::Texture, face: usize) -> wgpu::TexelCopyTextureInfo<'_> {
    wgpu::TexelCopyTextureInfo {
        texture: faces,
        mip_level: 0,
        origin: wgpu::Origin3d {
            x: 0,
            y: 0,
            z: face as u32,
        },
        aspect: wgpu::TextureAspect::All,
    }
}

/// One whole face.
fn face_extent(size: u32) -> wgpu::Extent3d {
    wgpu::Extent3d {
        width: size,
        height: size,
        depth_or_array_layers: 1,
    }
}

/// The sensor noise's key for each channel of a frame: the seed and frame
/// number mixed by SplitMix64 (Steele, Lea & Flood 2014), so that the
/// shader hashes each pixel only against this key.
fn noise_keys(seed: u64, frame: u64) -> [u32; 3] {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let base = mix(seed ^ mix(frame.wrapping_add(0x9e37_79b9_7f4a_7c15)));
    [0u64, 1, 2].map(|c| (mix(base.wrapping_add(c)) >> 32) as u32)
}

/// A bind group whose entries are bound 0, 1, 2, … in order.
fn bind_group<'a, const N: usize>(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    resources: [wgpu::BindingResource<'a>; N],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = resources
        .into_iter()
        .enumerate()
        .map(|(i, resource)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource,
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// A fragment stage: its entry point, pipeline constants and target format.
struct Stage<'a> {
    entry: &'a str,
    constants: &'a [(&'a str, f64)],
    format: wgpu::TextureFormat,
}

/// A render pipeline with `vs_main` of `module` as its vertex stage, back
/// faces culled and no blending.
#[allow(clippy::too_many_arguments)]
fn pipeline(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    buffers: &[Option<wgpu::VertexBufferLayout>],
    fragment: Stage,
    depth_stencil: Option<wgpu::DepthStencilState>,
    samples: u32,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            // Every mesh is closed or seen from its front (floor, marker
            // faces): back faces are never what the camera sees, and
            // culling them halves the fragments of every solid.
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil,
        multisample: wgpu::MultisampleState {
            count: samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        },
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fragment.entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: fragment.constants,
                ..Default::default()
            },
            targets: &[Some(wgpu::ColorTargetState {
                format: fragment.format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A 2-D texture of `size` = [width, height, layers].
fn texture(
    device: &wgpu::Device,
    label: &str,
    size: [u32; 3],
    mips: u32,
    samples: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: size[2],
        },
        mip_level_count: mips,
        sample_count: samples,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// Writes one mip level of one layer: `size` = [width, height] texels of
/// `texel` bytes.
fn upload(
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    mip: u32,
    layer: u32,
    data: &[u8],
    size: [u32; 2],
    texel: u32,
) {
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: mip,
            origin: wgpu::Origin3d {
                x: 0,
                y: 0,
                z: layer,
            },
            aspect: wgpu::TextureAspect::All,
        },
        data,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(size[0] * texel),
            rows_per_image: Some(size[1]),
        },
        wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
    );
}

/// A bilinear sampler clamped at the edges; trilinear over mips if asked.
fn linear_sampler(device: &wgpu::Device, label: &str, mipmaps: bool) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some(label),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: if mipmaps {
            wgpu::MipmapFilterMode::Linear
        } else {
            wgpu::MipmapFilterMode::Nearest
        },
        lod_min_clamp: 0.0,
        lod_max_clamp: if mipmaps { 32.0 } else { 0.0 },
        compare: None,
        anisotropy_clamp: 1,
        border_color: None,
    })
}

fn buffer_init(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    data: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    let size = (data.len() as u64).div_ceil(4) * 4;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: usage | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut padded = data.to_vec();
    padded.resize(size as usize, 0);
    queue.write_buffer(&buffer, 0, &padded);
    buffer
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_remap_tables_decode_to_each_pixels_bearing_and_field() {
        let cam = scaled_camera(&crate::camera::default_camera(), 360, 270);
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
        assert!(inside > 5000 && outside > 100, "{inside} {outside}");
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
        assert!(!tiles[RemapClass::Outside as usize].is_empty());
    }

    #[test]
    fn every_direction_falls_inside_the_face_chosen_for_it() {
        for f in 0..6 {
            let r = face_rotation(f);
            assert!(
                (r.determinant() - 1.0).abs() < 1e-12,
                "face {f} is a rotation"
            );
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        }
        let mut rng = crate::rng::stream(3, 0);
        for _ in 0..10_000 {
            let d = Vector3::new(
                crate::rng::gaussian(&mut rng),
                crate::rng::gaussian(&mut rng),
                crate::rng::gaussian(&mut rng),
            );
            let f = face_of(&d);
            let q = face_rotation(f) * d;
            assert!(
                q.z > 0.0 && q.x.abs() <= q.z * (1.0 + 1e-12) && q.y.abs() <= q.z * (1.0 + 1e-12)
            );
        }
        // The default camera needs five faces (its field stops short of
        // the back face) and only part of the side faces.
        let cam = crate::camera::default_camera();
        let cov = face_coverage(&cam, 789);
        assert_eq!(
            cov.iter().map(|c| c.0).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        let area: u32 = cov.iter().map(|(_, r)| r[2] * r[3]).sum();
        assert!(area < 4 * 789 * 789, "{area}");
        // Every pixel's bearing lands inside the drawn rect of its face.
        let tan = face_tan(789);
        for j in (0..cam.height).step_by(7) {
            for i in (0..cam.width).step_by(7) {
                let Some(d) = cam.unproject(&Vector2::new(i as f64, j as f64)) else {
                    continue;
                };
                let f = face_of(&d);
                let q = face_rotation(f) * d;
                let u = (0.5 + 0.5 * q.x / (q.z * tan)) * 789.0;
                let v = (0.5 + 0.5 * q.y / (q.z * tan)) * 789.0;
                let r = cov.iter().find(|c| c.0 == f).expect("face drawn").1;
                let inside = u >= r[0] as f64 + 1.0
                    && v >= r[1] as f64 + 1.0
                    && u <= (r[0] + r[2]) as f64 - 1.0
                    && v <= (r[1] + r[3]) as f64 - 1.0;
                assert!(
                    inside,
                    "pixel ({i}, {j}) on face {f} at ({u:.1}, {v:.1}) is outside its rect"
                );
            }
        }
    }
}

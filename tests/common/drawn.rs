//! Fisheye frames drawn on the CPU by ray casting: another method than the
//! renderer's (no GPU, no cube faces, no remap tables), so that the detector
//! is judged on pictures it was not tuned to (issue 20). Each pixel's
//! bearing comes from the camera model; the ray meets marker plates,
//! distractor plates (black squares with white blobs, checkerboards) and a
//! seabed of sand or gravel; a lamp at the camera (its beam falling to 40%
//! at 80° off its axis, with the inverse square and the water's
//! attenuation both ways) and a dim daylight light them; pixels near a
//! plate are supersampled 4×4; the radiance is blurred (Gaussian,
//! σ = 0.6 px), saturates, and gets the sensor's noise (2 DN). The truth's
//! corners are the printed corners projected through the camera model,
//! exactly.
//!
//! Shared by `tests/detect.rs` and `benches/detect.rs` (`#[path]`), so it
//! uses only the library's public API, nalgebra and rayon.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use tidemark::camera::KannalaBrandt;
use tidemark::fiducial::Dictionary;
use tidemark::rng::{SimRng, gaussian, stream, uniform};

/// What is printed on a plate, in the printed square's own units
/// (u right, v down, both 0…1).
#[derive(Clone, Debug)]
pub enum Print {
    /// A marker: `n`×`n` printed cells (quiet zone, border, data), row-major,
    /// true where white.
    Marker { id: u32, cells: Vec<bool>, n: usize },
    /// A black square inside a white ring a ninth wide, with white discs
    /// (u, v, radius) in it: no codeword.
    Blobs(Vec<(f64, f64, f64)>),
    /// A checkerboard of k×k squares.
    Checker(usize),
}

/// A flat square plate, white, with its print in the middle.
#[derive(Clone, Debug)]
pub struct Plate {
    pub print: Print,
    /// Centre, camera frame (x right, y down, z along the axis), m.
    pub centre: Vector3<f64>,
    /// The print's rightward and downward axes (unit, orthogonal); the
    /// printed face looks along `down × right`.
    pub right: Vector3<f64>,
    pub down: Vector3<f64>,
    /// Side of the printed square, m.
    pub printed: f64,
    /// Half the plate's side, m (at least half the printed square).
    pub half: f64,
}

impl Plate {
    fn normal(&self) -> Vector3<f64> {
        self.down.cross(&self.right)
    }

    /// A point of the plate at printed coordinates (u, v).
    pub fn at(&self, u: f64, v: f64) -> Vector3<f64> {
        self.centre
            + self.right * ((u - 0.5) * self.printed)
            + self.down * ((v - 0.5) * self.printed)
    }

    /// The plate's albedo where the ray `b` (unit) meets it, and the range,
    /// or `None` if it misses.
    fn hit(&self, b: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let n = self.normal();
        let denom = b.dot(&n);
        if denom.abs() < 1e-9 {
            return None;
        }
        let t = self.centre.dot(&n) / denom;
        if t <= 0.0 {
            return None;
        }
        let d = b * t - self.centre;
        let (x, y) = (d.dot(&self.right), d.dot(&self.down));
        if x.abs() > self.half || y.abs() > self.half {
            return None;
        }
        if denom > 0.0 {
            // The plate's back: grey plastic.
            return Some((0.3, t, denom.abs()));
        }
        let (u, v) = (x / self.printed + 0.5, y / self.printed + 0.5);
        Some((self.albedo(u, v), t, denom.abs()))
    }

    fn albedo(&self, u: f64, v: f64) -> f64 {
        const WHITE: f64 = 0.85;
        const BLACK: f64 = 0.04;
        const PLATE: f64 = 0.8;
        if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
            return PLATE;
        }
        match &self.print {
            Print::Marker { cells, n, .. } => {
                let (c, r) = ((u * *n as f64) as usize, (v * *n as f64) as usize);
                if cells[r.min(n - 1) * n + c.min(n - 1)] {
                    WHITE
                } else {
                    BLACK
                }
            }
            Print::Blobs(discs) => {
                let ring = 1.0 / 9.0;
                if u < ring || v < ring || u > 1.0 - ring || v > 1.0 - ring {
                    return WHITE;
                }
                let white = discs
                    .iter()
                    .any(|&(x, y, r)| (u - x).powi(2) + (v - y).powi(2) < r * r);
                if white { WHITE } else { BLACK }
            }
            Print::Checker(k) => {
                let (c, r) = ((u * *k as f64) as usize, (v * *k as f64) as usize);
                if (c + r) % 2 == 0 { BLACK } else { WHITE }
            }
        }
    }
}

/// The seabed's surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Floor {
    /// Flat and dark, as the renderer's floor.
    Flat,
    /// Sand: fractal value noise from 1 to 30 cm.
    Sand,
    /// Gravel: pebbles about 3.5 cm apart, dark and light, on sand.
    Gravel,
}

/// The seabed: the plane n·p = depth (n unit, away from the camera).
#[derive(Clone, Debug)]
pub struct Seabed {
    pub normal: Vector3<f64>,
    pub depth: f64,
    pub floor: Floor,
    pub seed: u64,
}

impl Seabed {
    fn hit(&self, b: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let c = b.dot(&self.normal);
        if c < 1e-3 {
            return None;
        }
        let t = self.depth / c;
        let p = b * t;
        // Coordinates on the plane.
        let a1 = self.normal.cross(&Vector3::y()).normalize();
        let a2 = self.normal.cross(&a1);
        let (s, q) = (p.dot(&a1), p.dot(&a2));
        Some((self.albedo(s, q), t, c))
    }

    fn albedo(&self, s: f64, q: f64) -> f64 {
        let sand = |s: f64, q: f64| {
            let mut v = 0.0;
            let mut amp = 0.5;
            let mut wave = 0.3;
            for octave in 0..5 {
                v += amp * value_noise(s / wave, q / wave, self.seed + octave);
                amp *= 0.55;
                wave *= 0.45;
            }
            0.15 + 0.3 * v
        };
        match self.floor {
            Floor::Flat => 0.12,
            Floor::Sand => sand(s, q),
            Floor::Gravel => {
                let g = 0.035;
                let (i0, j0) = ((s / g).floor() as i64, (q / g).floor() as i64);
                for i in i0 - 1..=i0 + 1 {
                    for j in j0 - 1..=j0 + 1 {
                        let h = |k: u64| hash(i, j, self.seed.wrapping_mul(31) + k);
                        let (cx, cy) = ((i as f64 + h(1)) * g, (j as f64 + h(2)) * g);
                        let r = g * (0.3 + 0.3 * h(3));
                        let e = 0.6 + 0.8 * h(5);
                        let (dx, dy) = (s - cx, q - cy);
                        if dx * dx * e + dy * dy / e < r * r {
                            return 0.03 + 0.5 * h(4) * h(4);
                        }
                    }
                }
                sand(s, q)
            }
        }
    }
}

/// A hash of a lattice point to [0, 1).
fn hash(i: i64, j: i64, seed: u64) -> f64 {
    let mut z = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(seed.wrapping_mul(0x1656_67B1_9E37_79F9));
    z ^= z >> 30;
    z = z.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z ^= z >> 27;
    z = z.wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Value noise in [0, 1): lattice values, smoothly interpolated.
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (i, j) = (x.floor(), y.floor());
    let (fx, fy) = (x - i, y - j);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (i, j) = (i as i64, j as i64);
    let a = hash(i, j, seed) + sx * (hash(i + 1, j, seed) - hash(i, j, seed));
    let b = hash(i, j + 1, seed) + sx * (hash(i + 1, j + 1, seed) - hash(i, j + 1, seed));
    a + sy * (b - a)
}

/// The light and the sensor.
#[derive(Clone, Debug)]
pub struct Look {
    /// DN of a white (albedo 1) surface facing the lamp 1 m away on its axis.
    pub gain: f64,
    /// The lamp's beam at 80° off its axis, as a share of its centre.
    pub lamp_edge: f64,
    /// Daylight: DN of albedo 1 facing up.
    pub daylight: f64,
    /// The water's attenuation, 1/m.
    pub attenuation: f64,
    /// Optical blur, Gaussian σ in pixels (0: none).
    pub blur: f64,
    /// Sensor noise, DN.
    pub noise: f64,
}

impl Look {
    /// The hazards issue 20 measured on: lamp to 40% at 80°, 0.6 px blur,
    /// 2 DN of noise.
    pub fn hard() -> Look {
        Look {
            gain: 60.0,
            lamp_edge: 0.4,
            daylight: 100.0,
            attenuation: 0.1,
            blur: 0.6,
            noise: 2.0,
        }
    }

    /// The hard look at frame `k`'s exposure: from half to 1.5 times the
    /// gain, over five frames.
    pub fn varied(k: u64) -> Look {
        let mut look = Look::hard();
        look.gain *= 0.5 + (k % 5) as f64 * 0.25;
        look
    }

    fn beam(&self, b: &Vector3<f64>) -> f64 {
        let a = KannalaBrandt::off_axis_angle(b) / 80f64.to_radians();
        (1.0 - (1.0 - self.lamp_edge) * a * a).max(0.5 * self.lamp_edge)
    }
}

/// A marker as the frame holds it.
#[derive(Clone, Debug)]
pub struct DrawnMarker {
    pub id: u32,
    /// The marker proper's outer corners (its border's), in the
    /// dictionary's order (top-left, top-right, bottom-right, bottom-left as
    /// printed), distorted pixels.
    pub corners: [Vector2<f64>; 4],
    pub off_axis_deg: f64,
    pub shortest_side_px: f64,
    /// Angle between the plate's face and the line of sight's normal.
    pub tilt_deg: f64,
    pub distance: f64,
    /// The whole printed square (quiet zone included) lies on the sensor.
    pub in_frame: bool,
    /// Its white, lit by the lamp, is past the sensor's range somewhere
    /// (a plate near the lamp): its edges blur into a clipped profile.
    pub saturated: bool,
}

/// One drawn frame and its truth.
pub struct DrawnFrame {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
    pub markers: Vec<DrawnMarker>,
}

impl DrawnFrame {
    /// The frame as the detector takes it.
    pub fn gray(&self) -> tidemark::fiducial::Gray<'_> {
        tidemark::fiducial::Gray {
            width: self.width,
            height: self.height,
            pixels: &self.pixels,
        }
    }
}

/// The caster for one camera: its pixels' bearings computed once.
pub struct Caster {
    pub camera: KannalaBrandt,
    bearings: Vec<Option<Vector3<f64>>>,
}

impl Caster {
    pub fn new(camera: &KannalaBrandt) -> Caster {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let bearings = (0..w * h)
            .into_par_iter()
            .map(|k| camera.unproject(&Vector2::new((k % w) as f64, (k / w) as f64)))
            .collect();
        Caster {
            camera: camera.clone(),
            bearings,
        }
    }

    /// Radiance (DN before blur and noise) along the unit ray `b`.
    fn radiance(&self, b: &Vector3<f64>, plates: &[Plate], seabed: &Seabed, look: &Look) -> f64 {
        let mut best: Option<(f64, f64, f64)> = seabed.hit(b);
        for p in plates {
            if let Some(h) = p.hit(b)
                && best.is_none_or(|bst| h.1 < bst.1)
            {
                best = Some(h);
            }
        }
        let Some((albedo, t, cos_i)) = best else {
            return 0.0;
        };
        let lamp = look.gain * look.beam(b) * cos_i * (-2.0 * look.attenuation * t).exp() / (t * t);
        albedo * (lamp + look.daylight)
    }

    /// Draws the plates over the seabed; `noise_seed` seeds the sensor.
    pub fn draw(
        &self,
        plates: &[Plate],
        seabed: &Seabed,
        look: &Look,
        noise_seed: u64,
    ) -> DrawnFrame {
        let cam = &self.camera;
        let (w, h) = (cam.width as usize, cam.height as usize);
        // Pixels near a plate are supersampled: its box in the image.
        let boxes: Vec<[f64; 4]> = plates.iter().filter_map(|p| image_box(cam, p)).collect();
        let mut radiance = vec![0f64; w * h];
        radiance.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let (fx, fy) = (x as f64, y as f64);
                let near = boxes
                    .iter()
                    .any(|b| fx >= b[0] && fy >= b[1] && fx <= b[2] && fy <= b[3]);
                *out = if near {
                    let mut sum = 0.0;
                    for sy in 0..4 {
                        for sx in 0..4 {
                            let p = Vector2::new(
                                fx - 0.375 + 0.25 * sx as f64,
                                fy - 0.375 + 0.25 * sy as f64,
                            );
                            if let Some(b) = cam.unproject(&p) {
                                sum += self.radiance(&b, plates, seabed, look);
                            }
                        }
                    }
                    sum / 16.0
                } else {
                    self.bearings[y * w + x]
                        .map_or(0.0, |b| self.radiance(&b, plates, seabed, look))
                };
            }
        });
        let blurred = if look.blur > 0.0 {
            gaussian_blur(&radiance, w, h, look.blur)
        } else {
            radiance
        };
        let mut pixels = vec![0u8; w * h];
        pixels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let mut rng = stream(noise_seed, y as u64);
            for (x, out) in row.iter_mut().enumerate() {
                let v = blurred[y * w + x] + look.noise * gaussian(&mut rng);
                *out = v.round().clamp(0.0, 255.0) as u8;
            }
        });
        let markers = plates
            .iter()
            .filter_map(|p| match &p.print {
                Print::Marker { id, n, .. } => self.truth(p, *id, *n, look),
                _ => None,
            })
            .collect();
        DrawnFrame {
            width: w as u32,
            height: h as u32,
            pixels,
            markers,
        }
    }

    fn truth(&self, p: &Plate, id: u32, n: usize, look: &Look) -> Option<DrawnMarker> {
        let cam = &self.camera;
        let (lo, hi) = (1.0 / n as f64, (n - 1) as f64 / n as f64);
        let at = |u: f64, v: f64| cam.project(&p.at(u, v));
        let corners = [at(lo, lo)?, at(hi, lo)?, at(hi, hi)?, at(lo, hi)?];
        let (w, h) = (cam.width as f64 - 1.0, cam.height as f64 - 1.0);
        let in_frame = (0..=32).all(|k| {
            let s = k as f64 / 32.0;
            [(s, 0.0), (s, 1.0), (0.0, s), (1.0, s)]
                .iter()
                .all(|&(u, v)| {
                    at(u, v).is_some_and(|c| {
                        c.x >= 1.0 && c.y >= 1.0 && c.x <= w - 1.0 && c.y <= h - 1.0
                    })
                })
        });
        let shortest_side_px = (0..4)
            .map(|i| (corners[(i + 1) % 4] - corners[i]).norm())
            .fold(f64::INFINITY, f64::min);
        let sight = p.centre.normalize();
        let saturated = [(0.5, 0.5), (0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .any(|&(u, v)| {
                let q = p.at(u, v);
                let (b, t) = (q.normalize(), q.norm());
                let lamp = look.gain
                    * look.beam(&b)
                    * p.normal().dot(&b).abs()
                    * (-2.0 * look.attenuation * t).exp()
                    / (t * t);
                0.85 * (lamp + look.daylight) > 255.0
            });
        Some(DrawnMarker {
            id,
            corners,
            off_axis_deg: KannalaBrandt::off_axis_angle(&p.centre).to_degrees(),
            shortest_side_px,
            tilt_deg: (-p.normal().dot(&sight))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees(),
            distance: p.centre.norm(),
            in_frame,
            saturated,
        })
    }
}

/// Separable Gaussian blur, σ in pixels, clamped at the edges.
fn gaussian_blur(v: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter_mut().for_each(|x| *x /= sum);
    let mut tmp = vec![0f64; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            *out = (-r..=r)
                .zip(&k)
                .map(|(i, kw)| kw * v[y * w + (x as isize + i).clamp(0, w as isize - 1) as usize])
                .sum();
        }
    });
    let mut out = vec![0f64; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            *o = (-r..=r)
                .zip(&k)
                .map(|(i, kw)| kw * tmp[(y as isize + i).clamp(0, h as isize - 1) as usize * w + x])
                .sum();
        }
    });
    out
}

/// How to lay out a random frame.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Markers tried (some fail to fit) and distractor plates tried.
    pub markers: usize,
    pub distractors: usize,
    /// Off-axis angles of the plates' centres, degrees.
    pub off_axis: (f64, f64),
    /// Distances, m.
    pub distance: (f64, f64),
    /// Sides of the marker proper, m.
    pub side: (f64, f64),
    /// Largest tilt of a plate from facing the camera, degrees.
    pub tilt: f64,
    pub floor: Floor,
}

impl Layout {
    /// Issue 20's hard frames: up to 80° off the axis (and past it), tilted
    /// to 45°, 0.25–1.6 m away, small and large, on gravel, with
    /// distractors.
    pub fn hard() -> Layout {
        Layout {
            markers: 6,
            distractors: 3,
            off_axis: (0.0, 88.0),
            distance: (0.25, 1.6),
            side: (0.05, 0.1143),
            tilt: 45.0,
            floor: Floor::Gravel,
        }
    }

    /// Frame `k` of a marker-free set: eight distractors, on gravel and
    /// sand in turn.
    pub fn marker_free(k: u64) -> Layout {
        Layout {
            markers: 0,
            distractors: 8,
            floor: if k.is_multiple_of(2) {
                Floor::Gravel
            } else {
                Floor::Sand
            },
            ..Layout::hard()
        }
    }
}

fn between(rng: &mut SimRng, (a, b): (f64, f64)) -> f64 {
    a + (b - a) * uniform(rng)
}

/// A unit vector perpendicular to `n`.
fn perpendicular(n: &Vector3<f64>) -> Vector3<f64> {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    n.cross(&helper).normalize()
}

/// A random frame of `dict`'s markers (distinct ids) and distractors, as
/// `layout` says; the same seed gives the same frame.
pub fn random_scene(
    caster: &Caster,
    dict: &Dictionary,
    layout: &Layout,
    seed: u64,
) -> (Vec<Plate>, Seabed) {
    let cam = &caster.camera;
    let mut rng = stream(seed, 1);
    let tilt = 20f64.to_radians() * uniform(&mut rng);
    let dir = std::f64::consts::TAU * uniform(&mut rng);
    let normal = Vector3::new(tilt.sin() * dir.cos(), tilt.sin() * dir.sin(), tilt.cos());
    let seabed = Seabed {
        normal,
        depth: between(&mut rng, (1.3, 2.2)),
        floor: layout.floor,
        seed,
    };
    let mut plates: Vec<Plate> = Vec::new();
    let mut boxes: Vec<[f64; 4]> = Vec::new();
    let n = dict.printed_cells();
    let m = dict.marker_cells() as f64;
    for k in 0..layout.markers + layout.distractors {
        for _attempt in 0..40 {
            let off = between(&mut rng, layout.off_axis).to_radians();
            let az = std::f64::consts::TAU * uniform(&mut rng);
            let sight = Vector3::new(off.sin() * az.cos(), off.sin() * az.sin(), off.cos());
            let centre = sight * between(&mut rng, layout.distance);
            // Facing the camera, tilted about an axis across the sight,
            // then turned in its own plane.
            let face = -sight;
            let axis = perpendicular(&face);
            let axis = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(face),
                std::f64::consts::TAU * uniform(&mut rng),
            ) * axis;
            let tilt = (layout.tilt * uniform(&mut rng)).to_radians();
            let face = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                tilt,
            ) * face;
            let right = perpendicular(&face);
            let right = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(face),
                std::f64::consts::TAU * uniform(&mut rng),
            ) * right;
            // down × right = face.
            let down = right.cross(&face);
            let side = between(&mut rng, layout.side);
            let printed = side * n as f64 / m;
            let print = if k < layout.markers {
                let id = loop {
                    let id = (uniform(&mut rng) * dict.len() as f64) as u32;
                    if !plates
                        .iter()
                        .any(|p| matches!(p.print, Print::Marker { id: j, .. } if j == id))
                    {
                        break id;
                    }
                };
                Print::Marker {
                    id,
                    cells: dict.cells(id).expect("an id of the dictionary"),
                    n,
                }
            } else if uniform(&mut rng) < 0.5 {
                // Discs drawn again while they print a marker.
                let discs = loop {
                    let discs: Vec<(f64, f64, f64)> = (0..1 + (uniform(&mut rng) * 6.0) as usize)
                        .map(|_| {
                            (
                                between(&mut rng, (0.2, 0.8)),
                                between(&mut rng, (0.2, 0.8)),
                                between(&mut rng, (0.04, 0.12)),
                            )
                        })
                        .collect();
                    if !prints_a_codeword(&discs) {
                        break discs;
                    }
                };
                Print::Blobs(discs)
            } else {
                Print::Checker(3 + (uniform(&mut rng) * 6.0) as usize)
            };
            let plate = Plate {
                print,
                centre,
                right,
                down,
                printed,
                half: 0.5 * printed * between(&mut rng, (1.05, 1.5)),
            };
            // In front of the seabed, and apart from the others in the image.
            let reach = plate.half * 1.5;
            if centre.dot(&normal) + reach > seabed.depth {
                continue;
            }
            let Some(b) = image_box(cam, &plate) else {
                continue;
            };
            if boxes
                .iter()
                .any(|o| b[0] < o[2] && o[0] < b[2] && b[1] < o[3] && o[1] < b[3])
            {
                continue;
            }
            boxes.push(b);
            plates.push(plate);
            break;
        }
    }
    (plates, seabed)
}

/// Whether a print of white discs on a black square is a marker: read as
/// a marker of either family would read it (its black square a marker's
/// border; each data cell white where most of nine points about its
/// centre, a fifth of a cell apart, lie in a disc), it is a codeword within
/// two bits in some quarter turn. ArUco original's id 0 is a black square
/// with one white column of cells, which three discs in a line print.
fn prints_a_codeword(discs: &[(f64, f64, f64)]) -> bool {
    use tidemark::fiducial::{Family, rotate};
    Family::ALL.iter().any(|&family| {
        let dict = Dictionary::of(family);
        let (bits, m) = (dict.bits, dict.marker_cells() as f64);
        let cell = (7.0 / 9.0) / m;
        let white = |u: f64, v: f64| {
            discs
                .iter()
                .any(|&(x, y, r)| (u - x).powi(2) + (v - y).powi(2) < r * r)
        };
        let mut code = 0u64;
        for r in 0..bits {
            for c in 0..bits {
                let (u, v) = (
                    1.0 / 9.0 + (c as f64 + 1.5) * cell,
                    1.0 / 9.0 + (r as f64 + 1.5) * cell,
                );
                let inside = (0..9)
                    .filter(|k| {
                        let (du, dv) = ((k % 3) as f64 - 1.0, (k / 3) as f64 - 1.0);
                        white(u + 0.2 * cell * du, v + 0.2 * cell * dv)
                    })
                    .count();
                code = (code << 1) | u64::from(inside >= 5);
            }
        }
        (0..dict.len() as u32).any(|id| {
            let mut c = dict.code(id).expect("an id of the dictionary");
            (0..4).any(|_| {
                let near = (c ^ code).count_ones() <= 2;
                c = rotate(c, bits);
                near
            })
        })
    })
}

/// The plate's box in the image, 4 px out; `None` if part of it has no
/// pixel.
fn image_box(cam: &KannalaBrandt, p: &Plate) -> Option<[f64; 4]> {
    let hs = p.half / p.printed;
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..=8 {
        for j in 0..=8 {
            let (u, v) = (i as f64 / 8.0, j as f64 / 8.0);
            let px = cam.project(&p.at(0.5 + (u - 0.5) * 2.0 * hs, 0.5 + (v - 0.5) * 2.0 * hs))?;
            b = [
                b[0].min(px.x),
                b[1].min(px.y),
                b[2].max(px.x),
                b[3].max(px.y),
            ];
        }
    }
    Some([b[0] - 4.0, b[1] - 4.0, b[2] + 4.0, b[3] + 4.0])
}

/// Off-axis bins (degrees) and size bins (shortest side, px) of a tally.
pub const ANGLE_BINS: [f64; 6] = [0.0, 20.0, 40.0, 60.0, 80.0, 90.0];
pub const SIZE_BINS: [f64; 5] = [12.0, 20.0, 40.0, 80.0, f64::INFINITY];

/// Detections scored against drawn frames' truth.
#[derive(Clone, Debug, Default)]
pub struct Tally {
    /// (found, findable) by off-axis bin and by size bin.
    pub by_angle: [(usize, usize); 5],
    pub by_size: [(usize, usize); 4],
    /// Squared corner errors of the markers found, px², and of those found
    /// whose white saturates.
    pub squared: Vec<f64>,
    pub squared_saturated: Vec<f64>,
    /// Detections that are no marker of the frame, or one with a corner
    /// more than 3 px off.
    pub false_positives: Vec<String>,
    /// The findable markers missed.
    pub missed: Vec<DrawnMarker>,
}

impl Tally {
    /// A marker the detector should find: all of its printed square on the
    /// sensor and its shortest side at least 12 px.
    pub fn findable(m: &DrawnMarker) -> bool {
        m.in_frame && m.shortest_side_px >= 12.0
    }

    /// Scores one frame's detections (id and corners).
    pub fn add(&mut self, truth: &[DrawnMarker], found: &[(u32, [Vector2<f64>; 4])]) {
        let mut hit = vec![false; truth.len()];
        for (id, corners) in found {
            let m = truth.iter().position(|m| m.id == *id);
            let err = m.map(|k| {
                (0..4)
                    .map(|i| (corners[i] - truth[k].corners[i]).norm())
                    .fold(0.0, f64::max)
            });
            match (m, err) {
                (Some(k), Some(e)) if e < 3.0 => {
                    hit[k] = true;
                    if Tally::findable(&truth[k]) {
                        let e = (0..4).map(|i| (corners[i] - truth[k].corners[i]).norm_squared());
                        if truth[k].saturated {
                            self.squared_saturated.extend(e);
                        } else {
                            self.squared.extend(e);
                        }
                    }
                }
                _ => self
                    .false_positives
                    .push(format!("id {id} at {:.1?}", corners[0])),
            }
        }
        for (m, &h) in truth.iter().zip(&hit) {
            if !Tally::findable(m) {
                continue;
            }
            let a = ANGLE_BINS
                .windows(2)
                .position(|w| m.off_axis_deg < w[1])
                .unwrap_or(4);
            let s = SIZE_BINS
                .windows(2)
                .position(|w| m.shortest_side_px < w[1])
                .unwrap_or(3);
            self.by_angle[a].1 += 1;
            self.by_size[s].1 += 1;
            if h {
                self.by_angle[a].0 += 1;
                self.by_size[s].0 += 1;
            } else {
                self.missed.push(m.clone());
            }
        }
    }

    pub fn found(&self) -> (usize, usize) {
        self.by_angle
            .iter()
            .fold((0, 0), |(a, b), &(f, n)| (a + f, b + n))
    }

    pub fn recall(&self) -> f64 {
        let (f, n) = self.found();
        f as f64 / n.max(1) as f64
    }

    /// Corner RMSE of the markers found, unsaturated and saturated, px.
    pub fn rmse(&self) -> (f64, f64) {
        let rms = |v: &[f64]| (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt();
        (rms(&self.squared), rms(&self.squared_saturated))
    }

    /// The tally as the note's table rows.
    pub fn table(&self) -> String {
        let mut s = format!(
            "recall {:.3} ({}/{}), corner RMSE {:.3} px ({:.3} px on {} saturated), false positives {}\n",
            self.recall(),
            self.found().0,
            self.found().1,
            self.rmse().0,
            self.rmse().1,
            self.squared_saturated.len() / 4,
            self.false_positives.len()
        );
        for (k, (f, n)) in self.by_angle.iter().enumerate() {
            s += &format!(
                "  {:>2.0}–{:<2.0}° off axis: {f}/{n}\n",
                ANGLE_BINS[k],
                ANGLE_BINS[k + 1]
            );
        }
        for (k, (f, n)) in self.by_size.iter().enumerate() {
            s += &format!(
                "  {:>3.0}–{:<3} px a side: {f}/{n}\n",
                SIZE_BINS[k],
                if SIZE_BINS[k + 1].is_finite() {
                    format!("{:.0}", SIZE_BINS[k + 1])
                } else {
                    "".into()
                }
            );
        }
        s
    }
}

//! What a frame's exposure adds past the faces' draw: marine snow lit by
//! the lamp, and the blur of the vehicle's motion over the exposure time.
//! Both act on the noiseless frame, and the sensor's noise comes after
//! them (`remap::expose`), as in a camera: the light first, then the
//! sensor.
//!
//! **Motion blur.** Over an exposure of T s centred on the frame's time the
//! camera moves with the vehicle: at velocity v + ω × r (the twin's body
//! velocity, r the camera's offset from the body's origin) and angular
//! velocity ω, both held over the exposure. A point of the scene seen at
//! pixel p moves across the image by Δ(p) during it, and the frame is the
//! sharp one averaged along p + s·Δ(p), s ∈ [−½, ½]: the image's flow taken
//! as uniform near p over the exposure. Δ is found exactly at nodes every
//! `FLOW_STEP` pixels, by projecting the point seen there from the camera's
//! pose at both ends of the exposure; the point's depth is the twin's ray
//! cast along the node's bearing (nothing within `DEPTH_REACH`: the water,
//! moved by the rotation only), and a node on the vehicle's own skids,
//! which move with the camera, does not move. Between nodes Δ is
//! interpolated bilinearly, so it is smoothed across depth edges over a
//! node's spacing.
//!
//! **Marine snow.** The particles (`MarineSnow`) sit in the water at
//! positions drawn per cell of a lattice that sinks with them, so that
//! every frame of a run sees the same particles, moved by the sinking. A
//! particle is a matte sphere: lit by the lamp at the camera (its inverse
//! square law, beam and the water's attenuation, as `shaders/faces.wgsl`
//! lights a surface) and by the light from above, seen through the same
//! water and veil. Projected by the camera model, it covers a disc of its
//! apparent size, composited over what lies behind it where the twin's ray
//! from the camera to it is clear, along its own path across the image
//! over the exposure (the camera's motion and its sinking).

use super::frame::RenderSettings;
use super::look::luminance;
use super::mesh::vehicle_skids;
use crate::camera::KannalaBrandt;
use crate::physics::Twin;
use crate::scene::MarineSnow;
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rayon::prelude::*;

/// Pixels between the nodes where the blur's displacement is worked out.
pub const FLOW_STEP: usize = 16;
/// The farthest a ray cast for the blur's depth looks, m.
pub const DEPTH_REACH: f64 = 30.0;
/// The most samples a pixel takes along its path.
const MAX_TAPS: usize = 48;
/// Displacement over the exposure (px) under which a pixel stays sharp:
/// the mean of a profile f over a path of length Δ differs from f by about
/// f''·Δ²/24, under half a grey level at 0.2 px for the sharpest edge an
/// antialiased frame holds (a full-scale step over a pixel).
const STILL: f32 = 0.2;
/// The nearest a particle is drawn, m: inside that it would sit in the
/// camera's port.
pub const SNOW_NEAR: f64 = 0.05;
/// Side of the lattice's cells the particles are drawn in, m.
const SNOW_CELL: f64 = 0.25;

/// The camera's motion over an exposure, in the camera frame at the
/// exposure's middle: its velocity (m/s) and angular velocity (rad/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMotion {
    pub velocity: Vector3<f64>,
    pub angular: Vector3<f64>,
}

impl CameraMotion {
    /// The motion of a camera at `position`, oriented `world_from_camera`,
    /// carried by the twin's vehicle.
    pub fn of_vehicle(
        twin: &Twin,
        position: &Vector3<f64>,
        world_from_camera: &UnitQuaternion<f64>,
    ) -> CameraMotion {
        let (body, q) = twin.pose();
        let (v, w_body) = twin.velocities();
        let w = q * w_body;
        let at_camera = v + w.cross(&(position - body));
        CameraMotion {
            velocity: world_from_camera.inverse() * at_camera,
            angular: world_from_camera.inverse() * w,
        }
    }

    /// Where a point at `p` in the camera's frame at the exposure's middle
    /// is in the camera's frame `t` s later: the camera turned by ω·t and
    /// moved by v·t, the point by its own velocity `own` (m/s, along the
    /// middle's camera axes).
    pub fn seen_at(&self, p: &Vector3<f64>, own: &Vector3<f64>, t: f64) -> Vector3<f64> {
        let turn = UnitQuaternion::from_scaled_axis(-self.angular * t);
        turn * (p + (own - self.velocity) * t)
    }
}

/// What a frame's exposure adds: its blur's displacements and its snow.
pub(crate) struct Exposure {
    width: usize,
    height: usize,
    channels: usize,
    flow: Option<Flow>,
    specks: Vec<Speck>,
}

/// The displacement over the exposure (px) at the nodes, row-major.
struct Flow {
    nx: usize,
    ny: usize,
    delta: Vec<[f32; 2]>,
}

/// A particle as the frame shows it: its centre at each of its samples
/// over the exposure, its disc's radius (px) and its light (0..1 of full
/// scale, each channel).
#[derive(Clone, Debug)]
struct Speck {
    trail: Vec<[f32; 2]>,
    radius: f32,
    value: [f32; 3],
}

impl Exposure {
    /// What the exposure of a frame taken now adds, or `None` when the
    /// settings ask for neither snow nor an exposure time.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare(
        camera: &KannalaBrandt,
        settings: &RenderSettings,
        gain: f64,
        twin: &Twin,
        position: &Vector3<f64>,
        world_from_camera: &UnitQuaternion<f64>,
        time: f64,
    ) -> Option<Exposure> {
        if settings.snow.is_none() && settings.exposure_time <= 0.0 {
            return None;
        }
        let motion = CameraMotion::of_vehicle(twin, position, world_from_camera);
        let skids = if settings.vehicle {
            skids_in_camera(twin, position, world_from_camera)
        } else {
            Vec::new()
        };
        let view = View {
            camera,
            twin,
            position,
            world_from_camera,
            motion: &motion,
            exposure_time: settings.exposure_time,
            skids: &skids,
        };
        let flow = (settings.exposure_time > 0.0)
            .then(|| view.flow())
            .flatten();
        let specks = match &settings.snow {
            Some(snow) => view.specks(snow, settings, gain, time),
            None => Vec::new(),
        };
        Some(Exposure {
            width: camera.width as usize,
            height: camera.height as usize,
            channels: if settings.mono { 1 } else { 3 },
            flow,
            specks,
        })
    }

    /// The frame `sharp` (8-bit, noiseless) with the exposure's blur and
    /// snow, linear (0..1 of full scale), for the sensor.
    pub fn apply(&self, sharp: &[u8]) -> Vec<f32> {
        let linear: Vec<f32> = sharp.iter().map(|&v| v as f32 * (1.0 / 255.0)).collect();
        let mut frame = match &self.flow {
            Some(flow) => self.blur(&linear, flow),
            None => linear,
        };
        for speck in &self.specks {
            self.composite(&mut frame, speck);
        }
        frame
    }

    /// The frame averaged along each pixel's displacement.
    fn blur(&self, sharp: &[f32], flow: &Flow) -> Vec<f32> {
        match self.channels {
            1 => self.blur_channels::<1>(sharp, flow),
            _ => self.blur_channels::<3>(sharp, flow),
        }
    }

    fn blur_channels<const C: usize>(&self, sharp: &[f32], flow: &Flow) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut out = sharp.to_vec();
        out.par_chunks_mut(w * C).enumerate().for_each(|(y, row)| {
            let j = (y / FLOW_STEP).min(flow.ny - 2);
            let fy = (y - j * FLOW_STEP) as f32 / FLOW_STEP as f32;
            // The displacement along this row at each node column.
            let line: Vec<[f32; 2]> = (0..flow.nx)
                .map(|i| {
                    let (a, b) = (
                        flow.delta[j * flow.nx + i],
                        flow.delta[(j + 1) * flow.nx + i],
                    );
                    [a[0] + (b[0] - a[0]) * fy, a[1] + (b[1] - a[1]) * fy]
                })
                .collect();
            for i in 0..flow.nx - 1 {
                let (a, b) = (line[i], line[i + 1]);
                // The row's run between two nodes stays sharp when both
                // ends (and so every pixel between) move less than STILL.
                if a[0].hypot(a[1]) < STILL && b[0].hypot(b[1]) < STILL {
                    continue;
                }
                let x0 = i * FLOW_STEP;
                for x in x0..(x0 + FLOW_STEP).min(w) {
                    let f = (x - x0) as f32 / FLOW_STEP as f32;
                    let (dx, dy) = (a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f);
                    let length = (dx * dx + dy * dy).sqrt();
                    if length < STILL {
                        continue;
                    }
                    let taps = ((length.ceil() as usize) + 1).min(MAX_TAPS);
                    let mut acc = [0f32; C];
                    for k in 0..taps {
                        let s = (k as f32 + 0.5) / taps as f32 - 0.5;
                        bilinear::<C>(sharp, w, h, x as f32 + s * dx, y as f32 + s * dy, &mut acc);
                    }
                    let scale = 1.0 / taps as f32;
                    for (o, a) in row[x * C..(x + 1) * C].iter_mut().zip(&acc) {
                        *o = a * scale;
                    }
                }
            }
        });
        out
    }

    /// A particle over the frame: each sample of its path covers its disc
    /// for its share of the exposure.
    fn composite(&self, frame: &mut [f32], speck: &Speck) {
        let (w, h, c) = (self.width as i64, self.height as i64, self.channels);
        let share = 1.0 / speck.trail.len() as f32;
        let r = speck.radius;
        for &[cx, cy] in &speck.trail {
            let mut cover = |x: i64, y: i64, a: f32| {
                if x < 0 || y < 0 || x >= w || y >= h || a <= 0.0 {
                    return;
                }
                let i = (y * w + x) as usize * c;
                let a = (a * share).min(1.0);
                for k in 0..c {
                    frame[i + k] += a * (speck.value[k] - frame[i + k]);
                }
            };
            if r < 0.75 {
                // Under a pixel or so: its area split bilinearly over the
                // four pixels nearest, whose centres are the integers.
                let area = std::f32::consts::PI * r * r;
                let (x0, y0) = (cx.floor(), cy.floor());
                let (fx, fy) = (cx - x0, cy - y0);
                let (x0, y0) = (x0 as i64, y0 as i64);
                cover(x0, y0, area * (1.0 - fx) * (1.0 - fy));
                cover(x0 + 1, y0, area * fx * (1.0 - fy));
                cover(x0, y0 + 1, area * (1.0 - fx) * fy);
                cover(x0 + 1, y0 + 1, area * fx * fy);
            } else {
                // A disc, its edge a pixel wide.
                let reach = r + 1.0;
                let (x0, x1) = ((cx - reach).floor() as i64, (cx + reach).ceil() as i64);
                let (y0, y1) = ((cy - reach).floor() as i64, (cy + reach).ceil() as i64);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let d = ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2)).sqrt();
                        cover(x, y, (r + 0.5 - d).clamp(0.0, 1.0));
                    }
                }
            }
        }
    }
}

/// A bilinear sample of `image` (`C` channels a pixel, rows of `w`) at
/// (x, y), pixel centres on the integers, clamped to the edge, added into
/// `acc`.
#[inline(always)]
fn bilinear<const C: usize>(image: &[f32], w: usize, h: usize, x: f32, y: f32, acc: &mut [f32; C]) {
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let (r0, r1) = (y0 * w, y1 * w);
    for (k, a) in acc.iter_mut().enumerate() {
        let p = |i: usize| image[i * C + k];
        let top = p(r0 + x0) + (p(r0 + x1) - p(r0 + x0)) * fx;
        let bottom = p(r1 + x0) + (p(r1 + x1) - p(r1 + x0)) * fx;
        *a += top + (bottom - top) * fy;
    }
}

/// The vehicle's skids in the camera's frame, each as the box (lowest and
/// highest corner) around its corners there.
fn skids_in_camera(
    twin: &Twin,
    position: &Vector3<f64>,
    world_from_camera: &UnitQuaternion<f64>,
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let (body, q) = twin.pose();
    let to_camera = world_from_camera.inverse();
    vehicle_skids(twin.hull_size())
        .iter()
        .map(|(lo, hi)| {
            let mut min = Vector3::repeat(f64::INFINITY);
            let mut max = Vector3::repeat(f64::NEG_INFINITY);
            for k in 0..8 {
                let corner = Vector3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                );
                let p = to_camera * (body + q * corner - position);
                min = min.inf(&p);
                max = max.sup(&p);
            }
            (min, max)
        })
        .collect()
}

/// Where a ray from the origin along `dir` enters the box `lo`..`hi`, if
/// it does (the slab method).
fn ray_box(dir: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<f64> {
    let (mut near, mut far) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if dir[k].abs() < 1e-15 {
            if 0.0 < lo[k] || 0.0 > hi[k] {
                return None;
            }
            continue;
        }
        let (a, b) = (lo[k] / dir[k], hi[k] / dir[k]);
        near = near.max(a.min(b));
        far = far.min(a.max(b));
    }
    (near <= far).then_some(near)
}

/// A frame's view: the camera, the world and the motion.
struct View<'a> {
    camera: &'a KannalaBrandt,
    twin: &'a Twin,
    position: &'a Vector3<f64>,
    world_from_camera: &'a UnitQuaternion<f64>,
    motion: &'a CameraMotion,
    exposure_time: f64,
    skids: &'a [(Vector3<f64>, Vector3<f64>)],
}

impl View<'_> {
    /// How far along the camera-frame direction `dir` the skids hide
    /// what is past them.
    fn skid_distance(&self, dir: &Vector3<f64>) -> f64 {
        self.skids
            .iter()
            .filter_map(|(lo, hi)| ray_box(dir, lo, hi))
            .fold(f64::INFINITY, f64::min)
    }

    /// The pixel a camera-frame point moving at `own` goes from and to
    /// over the exposure (`None` where it leaves the lens's field).
    fn ends(&self, p: &Vector3<f64>, own: &Vector3<f64>) -> Option<(Vector2<f64>, Vector2<f64>)> {
        let h = 0.5 * self.exposure_time;
        let a = self.camera.project(&self.motion.seen_at(p, own, -h))?;
        let b = self.camera.project(&self.motion.seen_at(p, own, h))?;
        Some((a, b))
    }

    /// The blur's displacements at the nodes, or `None` when the camera
    /// is still.
    fn flow(&self) -> Option<Flow> {
        let m = self.motion;
        if m.velocity.norm() < 1e-9 && m.angular.norm() < 1e-9 {
            return None;
        }
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let nx = (w - 1) / FLOW_STEP + 2;
        let ny = (h - 1) / FLOW_STEP + 2;
        let bearings: Vec<Option<Vector3<f64>>> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| {
                let px = Vector2::new((i * FLOW_STEP) as f64, (j * FLOW_STEP) as f64);
                self.camera.unproject(&px)
            })
            .collect();
        let world: Vec<Vector3<f64>> = bearings
            .iter()
            .map(|b| self.world_from_camera * b.unwrap_or_else(Vector3::z))
            .collect();
        let depths = self.twin.ray_distances(self.position, &world, DEPTH_REACH);
        let still = Vector3::zeros();
        let delta = bearings
            .iter()
            .zip(&depths)
            .map(|(b, d)| {
                let Some(b) = b else { return [0.0; 2] };
                let depth = d.unwrap_or(f64::INFINITY);
                if self.skid_distance(b) <= depth {
                    return [0.0; 2];
                }
                // Past the reach, the rotation alone: a point far along
                // the bearing.
                let p = b * depth.min(1e6);
                match self.ends(&p, &still) {
                    Some((a, z)) => [(z.x - a.x) as f32, (z.y - a.y) as f32],
                    None => [0.0; 2],
                }
            })
            .collect();
        Some(Flow { nx, ny, delta })
    }

    /// The particles the frame shows, farthest first.
    fn specks(
        &self,
        snow: &MarineSnow,
        settings: &RenderSettings,
        gain: f64,
        time: f64,
    ) -> Vec<Speck> {
        let to_camera = self.world_from_camera.inverse();
        let sinking = to_camera * Vector3::new(0.0, 0.0, -snow.sinking);
        let cam = self.camera;
        let margin = 4.0;
        let mut seen: Vec<(f64, Vector3<f64>, Vector3<f64>)> =
            particles(snow, self.position, time, settings.seed)
                .into_par_iter()
                .filter_map(|x| {
                    let p = to_camera * (x - self.position);
                    let r = p.norm();
                    if !(SNOW_NEAR..=snow.reach).contains(&r) {
                        return None;
                    }
                    let px = cam.project(&p)?;
                    let inside = px.x > -margin
                        && px.y > -margin
                        && px.x < cam.width as f64 + margin
                        && px.y < cam.height as f64 + margin;
                    (inside && self.skid_distance(&(p / r)) > r).then_some((r, p, x))
                })
                .collect();
        // Hidden behind the scene: the twin's ray to the particle is cut.
        let dirs: Vec<Vector3<f64>> = seen
            .iter()
            .map(|(r, p, _)| self.world_from_camera * (p / *r))
            .collect();
        let far = seen.iter().map(|s| s.0).fold(0.0, f64::max);
        let hits = self.twin.ray_distances(self.position, &dirs, far);
        let mut visible: Vec<_> = seen
            .drain(..)
            .zip(&hits)
            .filter(|(s, hit)| hit.is_none_or(|d| d >= s.0))
            .map(|(s, _)| s)
            .collect();
        visible.sort_by(|a, b| b.0.total_cmp(&a.0));
        let water = &settings.water;
        let d = snow.diameter;
        visible
            .into_par_iter()
            .filter_map(|(r, p, x)| {
                let (_, jac) = cam.project_with_jacobian(&p)?;
                // The disc's area: the sphere's cross-section through the
                // projection's Jacobian across the line of sight.
                let axis = p / r;
                let e1 = axis
                    .cross(&Vector3::x())
                    .try_normalize(1e-9)
                    .unwrap_or_else(|| axis.cross(&Vector3::y()).normalize());
                let e2 = axis.cross(&e1);
                let (a, b) = (jac * e1, jac * e2);
                let det = (a.x * b.y - a.y * b.x).abs();
                let radius = 0.5 * d * det.sqrt();
                let trail = if self.exposure_time > 0.0 {
                    let (from, to) = self.ends(&p, &sinking)?;
                    let length = (to - from).norm();
                    let taps = ((length.ceil() as usize) + 1).min(MAX_TAPS);
                    (0..taps)
                        .map(|k| {
                            let s = (k as f64 + 0.5) / taps as f64;
                            let q = from + (to - from) * s;
                            [q.x as f32, q.y as f32]
                        })
                        .collect()
                } else {
                    let q = cam.project(&p)?;
                    vec![[q.x as f32, q.y as f32]]
                };
                let up = -(self.world_from_camera * axis).z;
                let light = speck_radiance(water, snow.albedo, r, axis.z, x.z, up);
                let value = if settings.mono {
                    let y = (luminance(light) * gain) as f32;
                    [y, y, y]
                } else {
                    light.map(|v| (v * gain) as f32)
                };
                Some(Speck {
                    trail,
                    radius: radius as f32,
                    value,
                })
            })
            .collect()
    }
}

/// The radiance reaching the camera from a particle `r` m away, `cos_axis`
/// the cosine of its angle off the lamp's axis, at height `z`, the line of
/// sight `up` (cosine) below the horizontal: a matte sphere of `albedo`
/// lit by the lamp (inverse square, the beam's cosine power, attenuated on
/// the way there and back) and the light from above, whose mean cosine
/// over the disc a camera sees is 2/3 along the line of sight, veiled by
/// the water's backscatter.
pub fn speck_radiance(
    water: &super::look::WaterLook,
    albedo: f64,
    r: f64,
    cos_axis: f64,
    z: f64,
    up: f64,
) -> [f64; 3] {
    let beam = if water.lamp_beam == 0.0 {
        1.0
    } else {
        cos_axis.max(0.0).powf(water.lamp_beam)
    };
    let sky = water.ambient_at(z);
    [0, 1, 2].map(|c| {
        let t = (-water.attenuation[c] * r).exp();
        let lamp = water.lamp_power * beam * (2.0 / 3.0) / (r * r) * t;
        let above = sky[c] * (0.55 + 0.45 * (2.0 / 3.0) * up);
        albedo * (lamp + above) * t + water.backscatter[c] * (1.0 - t)
    })
}

/// The particles within `snow.reach` of `centre` at time `t` (world frame):
/// a Poisson number in each cell of a lattice that sinks with them, placed
/// evenly in it, by a hash of the cell and `seed`.
pub fn particles(snow: &MarineSnow, centre: &Vector3<f64>, t: f64, seed: u64) -> Vec<Vector3<f64>> {
    if snow.density <= 0.0 {
        return Vec::new();
    }
    // The lattice's frame: the world raised by what has sunk since t = 0.
    let lift = Vector3::new(0.0, 0.0, snow.sinking * t);
    let c = centre + lift;
    let lo = ((c.add_scalar(-snow.reach)) / SNOW_CELL).map(|v| v.floor() as i64);
    let hi = ((c.add_scalar(snow.reach)) / SNOW_CELL).map(|v| v.floor() as i64);
    let mean = snow.density * SNOW_CELL.powi(3);
    let mut out = Vec::new();
    for i in lo.x..=hi.x {
        for j in lo.y..=hi.y {
            for k in lo.z..=hi.z {
                let mut rng = CellRng::new(seed, [i, j, k]);
                let n = rng.poisson(mean);
                for _ in 0..n {
                    let local = Vector3::new(rng.unit(), rng.unit(), rng.unit());
                    let y = (Vector3::new(i as f64, j as f64, k as f64) + local) * SNOW_CELL;
                    if (y - c).norm() <= snow.reach {
                        out.push(y - lift);
                    }
                }
            }
        }
    }
    out
}

/// SplitMix64 (Steele, Lea & Flood 2014) seeded by a cell and a seed.
struct CellRng(u64);

impl CellRng {
    fn new(seed: u64, cell: [i64; 3]) -> CellRng {
        let mut r = CellRng(seed ^ 0x5eed_5a0b_0000_0000);
        for v in cell {
            r.0 ^= (v as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            r.next();
        }
        r
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A Poisson draw of mean `mean` (Knuth's product of uniforms, in
    /// pieces of mean 30 at most so that e^(−mean) stays representable).
    fn poisson(&mut self, mean: f64) -> usize {
        let mut left = mean;
        let mut n = 0;
        while left > 0.0 {
            let m = left.min(30.0);
            left -= m;
            let limit = (-m).exp();
            let mut p = self.unit();
            while p > limit {
                n += 1;
                p *= self.unit();
            }
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_enters_a_box_where_its_slabs_overlap() {
        let (lo, hi) = (Vector3::new(-1.0, -1.0, 2.0), Vector3::new(1.0, 1.0, 3.0));
        assert_eq!(ray_box(&Vector3::z(), &lo, &hi), Some(2.0));
        let slant = Vector3::new(1.0, 0.0, 4.0).normalize();
        let t = ray_box(&slant, &lo, &hi).unwrap();
        assert!((t * slant.z - 2.0).abs() < 1e-12);
        assert_eq!(ray_box(&Vector3::x(), &lo, &hi), None);
        assert_eq!(ray_box(&-Vector3::z(), &lo, &hi), None);
    }

    #[test]
    fn the_particles_fill_space_at_their_density_and_sink_together() {
        let snow = MarineSnow {
            density: 2000.0,
            reach: 1.0,
            sinking: 0.01,
            ..MarineSnow::default()
        };
        // Over several centres, the count in the reach's sphere is Poisson
        // of mean density·volume (8378): within 4 σ of it each time.
        let volume = 4.0 / 3.0 * std::f64::consts::PI;
        let mean = snow.density * volume;
        for k in 0..5 {
            let c = Vector3::new(0.37 * k as f64, -1.3 * k as f64, 0.9);
            let n = particles(&snow, &c, 0.0, 7).len() as f64;
            assert!((n - mean).abs() < 4.0 * mean.sqrt(), "{n} against {mean}");
        }
        // Evenly spread: a quarter of them within the inner sphere of
        // radius 0.63 (0.63³ = 0.25).
        let c = Vector3::new(0.0, 0.0, 1.0);
        let all = particles(&snow, &c, 0.0, 7);
        let inner = all.iter().filter(|p| (*p - c).norm() < 0.63).count() as f64;
        let share = 0.63f64.powi(3) * all.len() as f64;
        assert!(
            (inner - share).abs() < 4.0 * share.sqrt(),
            "{inner} against {share}"
        );
        // Ten seconds later the same particles sit 10 cm lower (those
        // still in reach of the same centre).
        let later = particles(&snow, &c, 10.0, 7);
        let moved: Vec<Vector3<f64>> = all
            .iter()
            .map(|p| p - Vector3::new(0.0, 0.0, 0.1))
            .collect();
        let matched = later
            .iter()
            .filter(|p| moved.iter().any(|m| (*m - *p).norm() < 1e-9))
            .count();
        let stay = moved
            .iter()
            .filter(|p| (*p - c).norm() <= snow.reach)
            .count();
        assert_eq!(matched, stay);
        assert_eq!(later.len(), particles(&snow, &c, 10.0, 7).len());
        // Another seed, other particles.
        let other = particles(&snow, &c, 0.0, 8);
        assert!(
            !other
                .iter()
                .any(|p| all.iter().any(|q| (p - q).norm() < 1e-12))
        );
    }

    #[test]
    fn a_pixel_moving_along_a_row_averages_the_row() {
        // A 1-pixel line across a dark frame; a flow of 4 px along x
        // everywhere spreads it over about 4 pixels of the same total.
        let (w, h) = (40, 8);
        let mut sharp = vec![0u8; w * h];
        for y in 0..h {
            sharp[y * w + 20] = 200;
        }
        let nx = (w - 1) / FLOW_STEP + 2;
        let ny = (h - 1) / FLOW_STEP + 2;
        let ex = Exposure {
            width: w,
            height: h,
            channels: 1,
            flow: Some(Flow {
                nx,
                ny,
                delta: vec![[4.0, 0.0]; nx * ny],
            }),
            specks: Vec::new(),
        };
        let out = ex.apply(&sharp);
        let row = &out[3 * w..4 * w];
        let total: f32 = row.iter().sum();
        assert!((total - 200.0 / 255.0).abs() < 1e-4, "{total}");
        let lit = row.iter().filter(|v| **v > 0.01).count();
        assert!((4..=6).contains(&lit), "{lit} pixels lit");
        assert!(row[20] < 0.3 * 200.0 / 255.0);
    }
}

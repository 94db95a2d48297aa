//! The fisheye camera: cube faces around the camera, then the remap through
//! the Kannala–Brandt model, then the readback. Every GPU resource is made
//! once in `Renderer::new`; a frame only writes uniforms and instances and
//! records two passes, or with the remap on the host the face pass alone:
//! the faces are read back and remapped on the host's cores (`remap.rs`),
//! which on a CPU device (lavapipe) takes about half the time the shader
//! does, and which `RemapAt::Auto` chooses there.

use super::cube::{
    DEFAULT_FACE_TEXELS, FAR, NEAR, face_coverage, face_rotation, face_tan, scaled_camera,
};
use super::frame::{Frame, MarkerSet, RenderSettings};
use super::gpu::{Gpu, RenderError};
use super::kit::{
    Stage, bind_group, buffer_init, face_extent, face_layer, linear_sampler, mat4_cols, pipeline,
    pose_matrix, push_f32, texture, upload,
};
use super::mesh::{self, Mesh, VERTEX_BYTES};
use super::optics::Exposure;
use super::print::marker_mips;
use super::remap::{HostNoise, HostRemap, RemapAt, expose};
use super::tables::{RemapTables, lookup_tables, pixel_samples, remap_tiles};
use crate::camera::KannalaBrandt;
use crate::fiducial::Dictionary;
use crate::physics::{BlockGeometry, BodyKind, Twin};
use nalgebra::{Matrix4, Point3, UnitQuaternion, Vector3};
use std::collections::VecDeque;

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
    /// What its exposure adds (snow, blur), worked out from the twin as
    /// it was at `submit`.
    exposure: Option<Exposure>,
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
        check_frame_size(w, h, limit)?;
        let camera = scaled_camera(camera, w, h);
        let face_size = face_size_for(&settings, camera.fx.max(camera.fy), limit)?;
        let faces = face_coverage(&camera, face_size);
        let device = &gpu.device;
        let msaa = if settings.msaa >= 4 { 4 } else { 1 };
        let dict = Dictionary::of(markers.family);
        let world = WorldMeshes::upload(&gpu, twin, &settings, &markers, &dict);
        // Floor, foundation, vehicle, and a block, plate and marker face a body.
        let capacity = capacity.max(twin.bodies().len());
        let max_instances = 3 + 2 * capacity;
        let instances = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: INSTANCE_BYTES * max_instances as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (marker_view, marker_sampler) = marker_texture(&gpu, &dict, &markers);
        let targets = FaceTargets::new(device, face_size, settings.mono, msaa);
        let out = OutputTarget::new(device, w, h, settings.mono);
        let (face_uniforms, look_uniform, lens_uniform) = uniforms(device);
        let layouts = Layouts::new(device);
        let face_group = bind_group(
            device,
            "face",
            &layouts.face,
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
            &layouts.marker,
            [
                wgpu::BindingResource::TextureView(&marker_view),
                wgpu::BindingResource::Sampler(&marker_sampler),
            ],
        );
        // Where every output pixel samples the faces, from the camera model.
        let tables = lookup_tables(&camera, face_size, settings.single_sample_spread);
        let host = (settings.remap.on(gpu.adapter.device_type) == RemapAt::Host)
            .then(|| host_path(&gpu, &tables, face_size, &settings));
        let tiles = tile_buffers(&gpu, &tables, w, h, settings.supersample);
        let remap_group = remap_group(
            &gpu,
            &layouts.remap,
            &tables,
            [w, h],
            &lens_uniform,
            &targets.array_view,
        );
        let (face_pipeline, marker_pipeline) =
            face_pipelines(device, &layouts, &settings, targets.format, msaa);
        let remap_pipelines = remap_pipelines(device, &layouts.remap, settings.mono, out.format);
        Ok(Renderer {
            gpu,
            camera,
            exposure: settings.water.exposure_for(settings.altitude),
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
            msaa_color: targets.msaa,
            face_array: targets.array,
            depth: targets.depth,
            face_layers: targets.layers,
            output: out.texture,
            output_view: out.view,
            readback: out.readback,
            padded_row: out.padded_row,
            bytes_per_pixel: out.bytes_per_pixel,
            vertices: world.vertices,
            indices: world.indices,
            meshes: world.ranges,
            instances,
            capacity,
            scratch: Vec::with_capacity(INSTANCE_BYTES as usize * max_instances),
            ranges: [(0, 0); 6],
            markers,
            in_flight: VecDeque::new(),
            host,
            settings,
        })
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
        let exposure = Exposure::prepare(
            &self.camera,
            &self.settings,
            self.exposure,
            twin,
            camera_position,
            world_from_camera,
            time,
        );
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
            self.encode_face(&mut encoder, face, rect, clear);
        }
        if let Some(host) = &self.host {
            let slot = self.encode_face_readback(&mut encoder, host);
            let submission = self.gpu.queue.submit([encoder.finish()]);
            self.in_flight.push_back(InFlight {
                slot,
                frame,
                submission,
                exposure,
            });
            return Ok(());
        }
        self.encode_remap(&mut encoder);
        let submission = self.gpu.queue.submit([encoder.finish()]);
        self.in_flight.push_back(InFlight {
            slot: 0,
            frame,
            submission,
            exposure,
        });
        Ok(())
    }

    /// Draws cube face `face` (its part `rect`) into its layer.
    fn encode_face(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        face: usize,
        rect: [u32; 4],
        clear: wgpu::Color,
    ) {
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

    /// The faces read back for the host's remap, into the buffer that the
    /// frame still in flight, if any, does not use; which one.
    fn encode_face_readback(&self, encoder: &mut wgpu::CommandEncoder, host: &HostPath) -> usize {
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
        slot
    }

    /// The fisheye pass over the faces, and its copy to the readback.
    fn encode_remap(&self, encoder: &mut wgpu::CommandEncoder) {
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
        let n = &self.settings.noise;
        let noise = (!n.is_none()).then(|| HostNoise {
            read: n.read_noise as f32,
            full_well: n.full_well as f32,
            keys: noise_keys(self.settings.seed, flight.frame),
        });
        // With snow or blur the picture is finished noiseless, and the
        // sensor's noise comes last.
        let finish = |pixels: Vec<u8>| match &flight.exposure {
            Some(e) => expose(&e.apply(&pixels), w as usize, channels as usize, noise),
            None => pixels,
        };
        if let Some(host) = &self.host {
            let mut pixels = Vec::new();
            {
                let data = slice
                    .get_mapped_range()
                    .map_err(|e| RenderError::Readback(e.to_string()))?;
                let direct = if flight.exposure.is_some() {
                    None
                } else {
                    noise
                };
                host.remap
                    .run(&data, channels as usize, direct, &mut pixels);
            }
            host.faces[flight.slot].unmap();
            return Ok(Frame {
                width: w,
                height: h,
                channels,
                pixels: finish(pixels),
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
            pixels: finish(pixels),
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
                // The floor's layer −2 asks the shader for the seabed's
                // texture.
                Kind::Floor => push(&mut self.scratch, &identity, -2.0),
                Kind::Foundation => push(&mut self.scratch, &identity, -1.0),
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
        let mut look = Vec::with_capacity(128);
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
        push_f32(
            &mut look,
            &f3(w.ambient_attenuation.map(|k| k / ln2), w.surface),
        );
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
        // With snow or blur the shader's frame is noiseless: the host adds
        // the sensor's noise after them.
        let noisy = !n.is_none() && !self.settings.adds_to_exposure();
        lens.extend_from_slice(&u32::from(noisy).to_le_bytes());
        q.write_buffer(&self.lens_uniform, 0, &lens);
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

/// Refuses a frame of no pixels or past the device's texture limit.
fn check_frame_size(w: u32, h: u32, limit: u32) -> Result<(), RenderError> {
    let reason = if w == 0 || h == 0 {
        "a frame needs at least one pixel each way".to_string()
    } else if w > limit || h > limit {
        format!("the device makes textures of at most {limit} pixels a side")
    } else {
        return Ok(());
    };
    Err(RenderError::Size {
        width: w,
        height: h,
        reason,
    })
}

/// Pixels across a cube face: the settings' (checked), or about 1.6·`f`.
fn face_size_for(settings: &RenderSettings, f: f64, limit: u32) -> Result<u32, RenderError> {
    let refuse = |size, reason: String| Err(RenderError::FaceSize { size, reason });
    match settings.face_size {
        Some(n) if n < 16 => refuse(n, "a cube face needs at least 16 pixels a side".into()),
        Some(n) if n > limit => refuse(
            n,
            format!("the device makes textures of at most {limit} pixels a side"),
        ),
        Some(n) => Ok(n),
        None => Ok(((DEFAULT_FACE_TEXELS * f).ceil() as u32).clamp(16, limit)),
    }
}

/// The world's meshes in one vertex and one index buffer, a range per kind.
struct WorldMeshes {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    ranges: [MeshRange; 6],
}

impl WorldMeshes {
    fn upload(
        gpu: &Gpu,
        twin: &Twin,
        settings: &RenderSettings,
        markers: &MarkerSet,
        dict: &Dictionary,
    ) -> WorldMeshes {
        let parts = world_parts(twin, settings, markers, dict);
        let device = &gpu.device;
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
        WorldMeshes {
            vertices,
            indices,
            ranges: meshes,
        }
    }
}

/// The floor, the foundation, and one block, plate, marker face and
/// vehicle to instance.
fn world_parts(
    twin: &Twin,
    settings: &RenderSettings,
    markers: &MarkerSet,
    dict: &Dictionary,
) -> [Mesh; 6] {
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
            geometry.plate_half_side(twin.marker_printed),
        ));
    let printed = dict.family.printed_side(markers.side);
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
    // The floor is the twin's seabed, which the bodies rest on.
    let floor_centre = if lo.x.is_finite() {
        Point3::from(0.5 * (lo + hi))
    } else {
        Point3::origin()
    };
    let floor = match twin.seabed() {
        Some(z) => mesh::floor(&floor_centre, 400.0, z - 1e-3),
        None => Mesh::default(),
    };
    [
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
    ]
}

/// The markers' texture array (a layer an id, with mips) and its sampler.
fn marker_texture(
    gpu: &Gpu,
    dict: &Dictionary,
    markers: &MarkerSet,
) -> (wgpu::TextureView, wgpu::Sampler) {
    let device = &gpu.device;
    let layers = markers.ids.len().max(1) as u32;
    let mips0 = marker_mips(dict, markers.ids.first().copied().unwrap_or(0));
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
        for (level, (s, data)) in marker_mips(dict, id).iter().enumerate() {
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
    (marker_view, marker_sampler)
}

/// The cube faces: a 6-layer colour array (a view of each layer and of the
/// whole), an MSAA target and depth. Mono frames need only luminance.
struct FaceTargets {
    format: wgpu::TextureFormat,
    array: wgpu::Texture,
    array_view: wgpu::TextureView,
    layers: Vec<wgpu::TextureView>,
    msaa: Option<Multisampled>,
    depth: wgpu::TextureView,
}

impl FaceTargets {
    fn new(device: &wgpu::Device, face_size: u32, mono: bool, msaa: u32) -> FaceTargets {
        let face_format = if mono {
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
        FaceTargets {
            format: face_format,
            array: face_array,
            array_view: face_array_view,
            layers: face_layers,
            msaa: msaa_color,
            depth,
        }
    }
}

/// The fisheye image and its readback buffer (rows padded to the copy
/// alignment).
struct OutputTarget {
    format: wgpu::TextureFormat,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
    bytes_per_pixel: u32,
}

impl OutputTarget {
    fn new(device: &wgpu::Device, w: u32, h: u32, mono: bool) -> OutputTarget {
        let (out_format, bytes_per_pixel) = if mono {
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
        OutputTarget {
            format: out_format,
            texture: output,
            view: output_view,
            readback,
            padded_row,
            bytes_per_pixel,
        }
    }
}

/// The faces' transforms (one slot a face), the water's look and the lens.
fn uniforms(device: &wgpu::Device) -> (wgpu::Buffer, wgpu::Buffer, wgpu::Buffer) {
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
        size: 8 * 16,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let lens_uniform = uniform("lens", 2 * 16);
    (face_uniforms, look_uniform, lens_uniform)
}

/// The bind group layouts of the face pass (transforms and look; marker
/// textures) and of the remap pass.
struct Layouts {
    face: wgpu::BindGroupLayout,
    marker: wgpu::BindGroupLayout,
    remap: wgpu::BindGroupLayout,
}

impl Layouts {
    fn new(device: &wgpu::Device) -> Layouts {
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
        Layouts {
            face: face_layout,
            marker: marker_layout,
            remap: remap_layout,
        }
    }
}

/// The remap on the host: its tables and the faces' two readback buffers.
fn host_path(
    gpu: &Gpu,
    tables: &RemapTables,
    face_size: u32,
    settings: &RenderSettings,
) -> HostPath {
    let device = &gpu.device;
    let (w, h) = (settings.width, settings.height);
    let texel = if settings.mono { 1 } else { 4 };
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let row = (face_size * texel).div_ceil(align) * align;
    let layer = row as u64 * face_size as u64;
    let samples = pixel_samples(&tables.class, w as usize, h as usize, settings.supersample);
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
}

/// The tiles each of the remap's pipelines draws (one sample everywhere
/// with `supersample` under 4), as vertex buffers and counts.
fn tile_buffers(
    gpu: &Gpu,
    tables: &RemapTables,
    w: u32,
    h: u32,
    supersample: u32,
) -> [(wgpu::Buffer, u32); 4] {
    let device = &gpu.device;
    let mut tiles = remap_tiles(&tables.class, w as usize, h as usize);
    if supersample < 4 {
        // One sample everywhere (where inside the field).
        let [_, one, two, four] = &mut tiles;
        one.append(two);
        one.append(four);
    }
    tiles.map(|t| {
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
    })
}

/// The remap pass's bind group: the lens, the faces and their sampler, and
/// the lookup tables as textures.
fn remap_group(
    gpu: &Gpu,
    layout: &wgpu::BindGroupLayout,
    tables: &RemapTables,
    [w, h]: [u32; 2],
    lens_uniform: &wgpu::Buffer,
    face_array_view: &wgpu::TextureView,
) -> wgpu::BindGroup {
    let device = &gpu.device;
    let face_sampler = linear_sampler(device, "faces", false);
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
    bind_group(
        device,
        "remap",
        layout,
        [
            lens_uniform.as_entire_binding(),
            wgpu::BindingResource::TextureView(face_array_view),
            wgpu::BindingResource::Sampler(&face_sampler),
            wgpu::BindingResource::TextureView(&centre_view),
            wgpu::BindingResource::TextureView(&pair_view),
            wgpu::BindingResource::TextureView(&quad_view),
        ],
    )
}

/// The face pass's pipelines: everything but the marker faces, and those.
fn face_pipelines(
    device: &wgpu::Device,
    layouts: &Layouts,
    settings: &RenderSettings,
    face_format: wgpu::TextureFormat,
    msaa: u32,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let face_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("faces.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/faces.wgsl").into()),
    });
    let face_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("faces"),
        bind_group_layouts: &[Some(&layouts.face), Some(&layouts.marker)],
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
        (
            "SEABED",
            match settings.seabed {
                crate::scene::Seabed::Flat => 0.0,
                crate::scene::Seabed::Sand => 1.0,
                crate::scene::Seabed::Gravel => 2.0,
            },
        ),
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
    (face_pipeline, marker_pipeline)
}

/// The remap pass's pipeline for each sampling class.
fn remap_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    mono: bool,
    out_format: wgpu::TextureFormat,
) -> [wgpu::RenderPipeline; 4] {
    let remap_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("fisheye.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/fisheye.wgsl").into()),
    });
    let remap_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("remap"),
        bind_group_layouts: &[Some(layout)],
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
    [0.0, 1.0, 2.0, 4.0].map(|samples| {
        pipeline(
            device,
            "remap",
            &remap_pipeline_layout,
            &remap_shader,
            &[Some(tile_layout.clone())],
            Stage {
                entry: if mono { "fs_mono" } else { "fs_rgb" },
                constants: &[("SAMPLES", samples)],
                format: out_format,
            },
            None,
            1,
        )
    })
}

//! What the renderer is asked for and what it gives: its settings, the
//! markers it draws, and the frame read back.

use super::look::{SensorNoise, WaterLook};
use super::remap::RemapAt;
use crate::camera::KannalaBrandt;
use crate::scene::Family;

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
    /// The seabed's texture (the scene's `seabed`).
    pub seabed: crate::scene::Seabed,
    /// Marine snow in the water (the scene's `snow`; `None`: clear water).
    pub snow: Option<crate::scene::MarineSnow>,
    /// The exposure time, s, over which the vehicle's motion blurs the
    /// frame (the scene's `exposure_time`; 0: an instant).
    pub exposure_time: f64,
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
            seabed: crate::scene::Seabed::Flat,
            snow: None,
            exposure_time: 0.0,
            noise: SensorNoise::default(),
            seed: 0,
            altitude: 1.0,
            vehicle: true,
        }
    }
}

impl RenderSettings {
    /// Whether frames get more than the faces' draw: marine snow or an
    /// exposure time to blur over.
    pub fn adds_to_exposure(&self) -> bool {
        self.snow.is_some() || self.exposure_time > 0.0
    }

    /// The settings a scene's camera is rendered with: its camera's size,
    /// the exposure for its working altitude, its seabed, daylight, marine
    /// snow and exposure time; seed 0.
    pub fn for_scene(scene: &crate::scene::Scene) -> Self {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.altitude = scene.altitude;
        s.seabed = scene.seabed;
        s.snow = scene.snow.clone();
        s.exposure_time = scene.exposure_time;
        if let Some(d) = &scene.daylight {
            s.water.ambient = d.surface_radiance;
            s.water.ambient_attenuation = d.diffuse_attenuation;
            s.water.surface = d.depth;
        }
        s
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

    /// The frame as PNG bytes: fast deflate with the Sub filter on every
    /// row, which on the sensor's noisy frames is 3–5× quicker than the
    /// adaptive filter for 4% more bytes (a 1440×1080 mono frame of the
    /// wall: about 8 ms and 620 kB, against 30 ms and 600 kB).
    pub fn png(&self) -> Vec<u8> {
        use image::ImageEncoder;
        use image::codecs::png::{CompressionType, FilterType, PngEncoder};
        let mut out = Vec::new();
        let kind = if self.channels == 1 {
            image::ExtendedColorType::L8
        } else {
            image::ExtendedColorType::Rgb8
        };
        PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
            .write_image(&self.pixels, self.width, self.height, kind)
            .expect("a frame's buffer matches its size");
        out
    }
}

//! Footage of a scene: the scripted survey flight (`Survey`) rendered frame
//! by frame, each with its ground-truth sidecar. `tidemark render` writes
//! it to files; the Python module hands it over as arrays.

use super::frame::{Frame, RenderSettings};
use super::gpu::{Gpu, RenderError};
use super::look::SensorNoise;
use super::remap::RemapAt;
use super::renderer::Renderer;
use super::survey::Survey;
use super::truth::{FrameTruth, frame_truth};
use crate::error::Error;
use crate::scene::Scene;

/// What footage to render. Every field is checked by `check` before a
/// device is opened.
#[derive(Clone, Debug, PartialEq)]
pub struct FootageOptions {
    /// How many frames.
    pub frames: u64,
    /// Frames per second of the flight (the authors localized at about
    /// 14 Hz).
    pub fps: f64,
    /// Frame size; default the camera's (its intrinsics are scaled).
    pub size: Option<(u32, u32)>,
    /// Seed of the sensor noise; default the scene's.
    pub seed: Option<u64>,
    /// RGB frames for viewing instead of the mono sensor's.
    pub rgb: bool,
    /// The sensor's noise (off: noise-free frames).
    pub noise: bool,
    /// Caustics on the floor and tops, of this strength.
    pub caustics: Option<f64>,
    /// Samples a pixel in the fisheye remap: 1 or 4 (2×2).
    pub samples: u32,
    /// The first N blocks of the structure seated before the flight.
    pub placed: usize,
    pub remap: RemapAt,
    /// Pixels across the cube faces; default about 1.6·f.
    pub face_size: Option<u32>,
}

impl Default for FootageOptions {
    fn default() -> Self {
        FootageOptions {
            frames: 14,
            fps: 14.0,
            size: None,
            seed: None,
            rgb: false,
            noise: true,
            caustics: None,
            samples: 4,
            placed: 0,
            remap: RemapAt::Auto,
            face_size: None,
        }
    }
}

impl FootageOptions {
    /// Refuses what cannot be rendered, naming the option.
    pub fn check(&self) -> Result<(), Error> {
        if self.frames == 0 {
            return Err(Error::value("frames", 0, "must be at least 1"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::value("fps", self.fps, "must be positive"));
        }
        if !matches!(self.samples, 1 | 4) {
            return Err(Error::value("samples", self.samples, "must be 1 or 4"));
        }
        if let Some(c) = self.caustics
            && !(c.is_finite() && c >= 0.0)
        {
            return Err(Error::value("caustics", c, "must be zero or positive"));
        }
        if let Some((w, h)) = self.size
            && (w == 0 || h == 0)
        {
            return Err(Error::value(
                "size",
                format!("{w}x{h}"),
                "a frame needs at least one pixel each way",
            ));
        }
        Ok(())
    }

    /// The renderer's settings for `scene`.
    pub fn settings(&self, scene: &Scene) -> RenderSettings {
        let mut settings = RenderSettings::for_scene(scene);
        if let Some((w, h)) = self.size {
            settings.width = w;
            settings.height = h;
        }
        settings.mono = !self.rgb;
        settings.seed = self.seed.unwrap_or(scene.seed);
        settings.supersample = self.samples;
        settings.remap = self.remap;
        settings.face_size = self.face_size;
        if !self.noise {
            settings.noise = SensorNoise::none();
        }
        if let Some(c) = self.caustics {
            settings.water.caustics = c;
        }
        settings
    }
}

/// The survey flight over a scene, rendered a frame at a time.
pub struct Footage {
    survey: Survey,
    renderer: Renderer,
    fps: f64,
    frames: u64,
    next: u64,
}

impl Footage {
    /// Footage of `scene` on `gpu`; `options` must have passed `check`.
    pub fn new(scene: &Scene, options: &FootageOptions, gpu: Gpu) -> Result<Footage, RenderError> {
        let survey = Survey::new(scene, options.placed);
        let capacity = survey.twin.bodies().len();
        let renderer = Renderer::new(
            gpu,
            &scene.camera,
            options.settings(scene),
            &survey.twin,
            survey.markers.clone(),
            capacity,
        )?;
        Ok(Footage {
            survey,
            renderer,
            fps: options.fps,
            frames: options.frames,
            next: 0,
        })
    }

    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Frames in all, and rendered so far.
    pub fn len(&self) -> u64 {
        self.frames
    }

    pub fn rendered(&self) -> u64 {
        self.next
    }

    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }
}

impl Iterator for Footage {
    type Item = Result<(Frame, FrameTruth), RenderError>;

    /// The next frame and its sidecar: frame `n` at `n / fps` s.
    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.frames {
            return None;
        }
        let n = self.next;
        self.next += 1;
        let t = n as f64 / self.fps;
        let (p, q) = self.survey.advance_to(t);
        Some(
            self.renderer
                .render(&self.survey.twin, &p, &q, n, t)
                .map(|frame| {
                    let truth = frame_truth(
                        &self.survey.twin,
                        self.renderer.markers(),
                        self.renderer.camera(),
                        &p,
                        &q,
                        n,
                        t,
                    );
                    (frame, truth)
                }),
        )
    }
}

//! Where marker observations come from, behind one interface: `Rendered`
//! (wgpu frames through the detector and the square-marker solve, the real
//! loop), `Projected` (each visible marker's true corners projected through
//! the camera model with Gaussian pixel noise, then the same solve: the
//! paper's noise simulator) and `Oracle` (each visible marker's true
//! relative position, for debugging). Visibility for the last two is the
//! renderer's ground truth: face turned to the camera, all four corners on
//! the sensor inside the lens's field, and no rapier ray to a corner
//! blocked.

use crate::camera::KannalaBrandt;
use crate::fiducial::{
    Detection, Detector, DetectorConfig, Dictionary, Gray, MarkerPose, solve_square_bearings,
};
use crate::physics::Twin;
use crate::render::{Frame, MarkerSet, RenderError, Renderer, frame_truth};
use crate::rng::{SimRng, gaussian};
use nalgebra::{Vector2, Vector3};
use std::collections::VecDeque;

/// One marker seen in one camera tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// Index of the marker in the scene.
    pub marker: usize,
    /// Its centre in the camera frame, m.
    pub relative: Vector3<f64>,
    /// Its face's normal in the camera frame (the marker's z axis), where
    /// the source solved for it.
    pub normal: Option<Vector3<f64>>,
    /// The other solution of the square's planar ambiguity, if distinct:
    /// centre and normal.
    pub alternative: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl Observation {
    fn from_solve(marker: usize, best: &MarkerPose, alternative: Option<&MarkerPose>) -> Self {
        Observation {
            marker,
            relative: best.translation,
            normal: Some(best.rotation * Vector3::z()),
            alternative: alternative.map(|a| (a.translation, a.rotation * Vector3::z())),
        }
    }
}

/// Which source a mission localizes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    Rendered,
    Projected,
    Oracle,
}

impl SourceKind {
    pub fn parse(text: &str) -> Option<SourceKind> {
        match text {
            "rendered" => Some(SourceKind::Rendered),
            "projected" => Some(SourceKind::Projected),
            "oracle" => Some(SourceKind::Oracle),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Rendered => "rendered",
            SourceKind::Projected => "projected",
            SourceKind::Oracle => "oracle",
        }
    }
}

/// A camera: each tick it exposes a frame of the twin as it is then, and
/// later hands over the markers it made out in it. Between the two a
/// source may work on the frame while the twin moves on (the renderer
/// draws it on its own threads): that is the camera's latency, which the
/// mission sets.
pub trait Source {
    fn kind(&self) -> SourceKind;

    /// The camera the source sees through (a rendered source's scaled to
    /// its frames' size).
    fn camera(&self) -> &KannalaBrandt;

    /// Exposes camera tick `frame` at `time`, the camera at its pose in
    /// the twin now.
    fn expose(&mut self, twin: &Twin, frame: u64, time: f64) -> Result<(), RenderError>;

    /// The observations of the oldest frame exposed and not yet processed.
    fn process(&mut self) -> Result<Vec<Observation>, RenderError>;

    /// Exposes a frame and processes it at once: what the camera makes
    /// out of the twin as it is now.
    fn observe(
        &mut self,
        twin: &Twin,
        frame: u64,
        time: f64,
    ) -> Result<Vec<Observation>, RenderError> {
        self.expose(twin, frame, time)?;
        self.process()
    }

    /// The frame `process` last looked at, where there is one.
    fn frame(&self) -> Option<&Frame> {
        None
    }

    /// What the detector found in that frame (every decoded marker, the
    /// scene's or not), where the source detects.
    fn detections(&self) -> &[Detection] {
        &[]
    }
}

/// What `process` has to hand over for no frame exposed.
fn nothing_exposed() -> RenderError {
    RenderError::Readback("no camera frame was exposed".into())
}

fn marker_index(markers: &MarkerSet, id: u32) -> Option<usize> {
    markers.ids.iter().position(|&i| i == id)
}

/// Ground truth's markers in view and not hidden, with their true corner
/// pixels and centres in the camera frame.
fn visible(
    twin: &Twin,
    markers: &MarkerSet,
    camera: &KannalaBrandt,
    frame: u64,
    time: f64,
) -> Vec<(usize, [Vector2<f64>; 4], Vector3<f64>)> {
    let (p, q) = twin.camera_pose();
    let truth = frame_truth(twin, markers, camera, &p, &q, frame, time);
    let camera_from_world = q.inverse();
    truth
        .markers
        .iter()
        .filter(|m| !m.occluded)
        .filter_map(|m| {
            let index = marker_index(markers, m.id)?;
            let centre = m
                .corners_world
                .iter()
                .map(|c| Vector3::from(*c))
                .sum::<Vector3<f64>>()
                / 4.0;
            let px = m.corners_px.map(|c| Vector2::new(c[0], c[1]));
            Some((index, px, camera_from_world * (centre - p)))
        })
        .collect()
}

/// Ground truth, for debugging: every visible marker's true position.
pub struct Oracle {
    pub markers: MarkerSet,
    pub camera: KannalaBrandt,
    exposed: VecDeque<Vec<Observation>>,
}

impl Oracle {
    pub fn new(markers: MarkerSet, camera: KannalaBrandt) -> Oracle {
        Oracle {
            markers,
            camera,
            exposed: VecDeque::new(),
        }
    }
}

impl Source for Oracle {
    fn kind(&self) -> SourceKind {
        SourceKind::Oracle
    }

    fn camera(&self) -> &KannalaBrandt {
        &self.camera
    }

    fn expose(&mut self, twin: &Twin, frame: u64, time: f64) -> Result<(), RenderError> {
        let seen = visible(twin, &self.markers, &self.camera, frame, time)
            .into_iter()
            .map(|(marker, _, relative)| Observation {
                marker,
                relative,
                normal: None,
                alternative: None,
            })
            .collect();
        self.exposed.push_back(seen);
        Ok(())
    }

    fn process(&mut self) -> Result<Vec<Observation>, RenderError> {
        self.exposed.pop_front().ok_or_else(nothing_exposed)
    }
}

/// The paper's simulator: true corners plus Gaussian noise of `sigma`
/// pixels per coordinate, solved for the marker's pose.
pub struct Projected {
    pub markers: MarkerSet,
    pub camera: KannalaBrandt,
    pub sigma: f64,
    rng: SimRng,
    exposed: VecDeque<Vec<Observation>>,
}

impl Projected {
    pub fn new(markers: MarkerSet, camera: KannalaBrandt, sigma: f64, rng: SimRng) -> Projected {
        Projected {
            markers,
            camera,
            sigma,
            rng,
            exposed: VecDeque::new(),
        }
    }
}

impl Source for Projected {
    fn kind(&self) -> SourceKind {
        SourceKind::Projected
    }

    fn camera(&self) -> &KannalaBrandt {
        &self.camera
    }

    fn expose(&mut self, twin: &Twin, frame: u64, time: f64) -> Result<(), RenderError> {
        let mut out = Vec::new();
        for (marker, px, _) in visible(twin, &self.markers, &self.camera, frame, time) {
            let mut bearings = [Vector3::zeros(); 4];
            let mut ok = true;
            for (b, c) in bearings.iter_mut().zip(px) {
                let noisy = c + Vector2::new(
                    self.sigma * gaussian(&mut self.rng),
                    self.sigma * gaussian(&mut self.rng),
                );
                match self.camera.unproject(&noisy) {
                    Some(v) => *b = v,
                    None => ok = false,
                }
            }
            if !ok {
                continue;
            }
            if let Ok((best, alt)) = solve_square_bearings(&bearings, self.markers.side) {
                out.push(Observation::from_solve(marker, &best, alt.as_ref()));
            }
        }
        self.exposed.push_back(out);
        Ok(())
    }

    fn process(&mut self) -> Result<Vec<Observation>, RenderError> {
        self.exposed.pop_front().ok_or_else(nothing_exposed)
    }
}

/// The real loop: a rendered frame through the detector; each detection of
/// one of the scene's markers solved for its pose. A frame renders from
/// `expose` on, on the device (lavapipe's own threads on a CPU), while the
/// caller goes on; `process` reads it back and detects in it. Exposing the
/// next frame first reads back the one before, so that it can be
/// processed while the next renders.
pub struct Rendered {
    pub renderer: Renderer,
    detector: Detector,
    /// Frames read back and not yet processed, oldest first (the frame in
    /// flight, if any, comes after them).
    collected: VecDeque<Frame>,
    frame: Option<Frame>,
    detections: Vec<Detection>,
}

impl Rendered {
    pub fn new(renderer: Renderer) -> Rendered {
        Rendered::with_config(renderer, DetectorConfig::default())
    }

    pub fn with_config(renderer: Renderer, config: DetectorConfig) -> Rendered {
        let dict = Dictionary::of(renderer.markers().family);
        Rendered {
            renderer,
            detector: Detector::new(dict, config),
            collected: VecDeque::new(),
            frame: None,
            detections: Vec::new(),
        }
    }
}

impl Source for Rendered {
    fn kind(&self) -> SourceKind {
        SourceKind::Rendered
    }

    fn camera(&self) -> &KannalaBrandt {
        self.renderer.camera()
    }

    fn expose(&mut self, twin: &Twin, frame: u64, time: f64) -> Result<(), RenderError> {
        while self.renderer.in_flight() >= self.renderer.max_in_flight() {
            self.collected.push_back(self.renderer.collect()?);
        }
        let (p, q) = twin.camera_pose();
        self.renderer.submit(twin, &p, &q, frame, time)?;
        // With two in flight (the remap on the host), the frame before is
        // remapped now, while the device draws this one.
        if self.renderer.in_flight() > 1 {
            self.collected.push_back(self.renderer.collect()?);
        }
        Ok(())
    }

    fn process(&mut self) -> Result<Vec<Observation>, RenderError> {
        let image = match self.collected.pop_front() {
            Some(f) => f,
            None if self.renderer.in_flight() > 0 => self.renderer.collect()?,
            None => return Err(nothing_exposed()),
        };
        let camera = self.renderer.camera().clone();
        let side = self.renderer.markers().side;
        let luminance: Vec<u8>;
        let gray: &[u8] = if image.channels == 1 {
            &image.pixels
        } else {
            luminance = image
                .pixels
                .chunks(image.channels as usize)
                .map(|c| {
                    crate::render::luminance([c[0] as f64, c[1] as f64, c[2] as f64]).round() as u8
                })
                .collect();
            &luminance
        };
        let detections = self.detector.detect(
            &Gray {
                width: image.width,
                height: image.height,
                pixels: gray,
            },
            Some(&camera),
        );
        let mut out = Vec::new();
        for d in &detections {
            let Some(marker) = marker_index(self.renderer.markers(), d.id) else {
                continue;
            };
            // A marker seen twice in one frame is not to be trusted.
            if detections.iter().filter(|e| e.id == d.id).count() > 1 {
                continue;
            }
            let bearings: Option<Vec<Vector3<f64>>> =
                d.corners.iter().map(|c| camera.unproject(c)).collect();
            let Some(b) = bearings else {
                continue;
            };
            if let Ok((best, alt)) = solve_square_bearings(&[b[0], b[1], b[2], b[3]], side) {
                out.push(Observation::from_solve(marker, &best, alt.as_ref()));
            }
        }
        self.frame = Some(image);
        self.detections = detections;
        Ok(out)
    }

    fn frame(&self) -> Option<&Frame> {
        self.frame.as_ref()
    }

    fn detections(&self) -> &[Detection] {
        &self.detections
    }
}

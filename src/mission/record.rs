//! Recordings: a mission written as it runs to an MCAP file with
//! Foxglove's message schemas (the `foxglove` SDK's writer), which Foxglove
//! or any MCAP tool opens: the camera, the transforms, the 3-D scene, the
//! mission's numbers and its log on one timeline. Timestamps are simulated
//! time (nanoseconds from the mission's start).
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/camera/image` | `foxglove.CompressedImage` | each frame of a rendered source whose fix arrived (or every n-th), PNG, stamped at its exposure |
//! | `/camera/calibration` | `foxglove.CameraCalibration` | the camera (`kannala_brandt`: K, D = k1..k4), once |
//! | `/tf` | `foxglove.FrameTransforms` | world→vehicle (truth), world→vehicle_estimate (belief), vehicle→camera, world→each block and plate as it moves |
//! | `/scene` | `foxglove.SceneUpdate` | foundation, vehicle, blocks, plates with their ids, slots still to fill as ghosts, the fused estimate's covariance as an ellipsoid, the running action's route |
//! | `/detections` | `foxglove.ImageAnnotations` | on each image: the detector's corners and ids (green), the sidecar truth's corners (magenta) |
//! | `/mission` | JSON (`tidemark.Tick`) | each control tick: action, phase, C*, markers in view and used, localization error |
//! | `/log` | `foxglove.Log` | actions started and ended, faults, losses of fix, the gate's verdicts |
//!
//! The images are PNG (`CompressedImage`), the bytes `Frame::png` gives and
//! `--frames` writes: lossless, so what Foxglove shows is what the
//! detector saw (the sensor's noise leaves PNG about 0.6 MB of a 1.5 MB
//! mono frame, 8–9 MB a simulated second at 14 Hz; `image_every` thins
//! them).
//! Encoding them, and writing the file, happens on the recorder's own
//! thread: the loop hands over copies and goes on. The file's metadata
//! record `tidemark` says what ran; `tidemark.end` is written last and says
//! how it ended (`interrupted: true` when the run was cut short). A file
//! without `tidemark.end` was cut off (the process killed); its chunks up
//! to the last one written are still readable.

use super::{Event, Mission, MissionError, Observer, Report, Tick, describe};
use crate::error::Error;
use crate::localization::SourceKind;
use crate::physics::BodyKind;
use crate::planning::Action;
use crate::render::{Frame, FrameTruth, frame_truth};
use crate::scene::{Cell, Scene};
use foxglove::messages as fx;
use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector3};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// The recording's topics, in the order the writer opens them.
pub const TOPICS: [&str; 7] = [
    "/camera/image",
    "/camera/calibration",
    "/tf",
    "/scene",
    "/detections",
    "/mission",
    "/log",
];

/// The JSON schema of `/mission`'s messages.
const TICK_SCHEMA: &str = r#"{"type":"object","title":"tidemark.Tick","properties":{"time":{"type":"number","description":"simulated time, s"},"action":{"type":["integer","null"]},"phase":{"type":"string","enum":["transit","settle","plunge","grasp","trim","ascend","release","verify","hold","station","idle"]},"certainty":{"type":"number","description":"C* of the last fused estimate"},"markers_in_view":{"type":"integer"},"markers_used":{"type":"integer"},"error":{"type":["number","null"],"description":"last fix's |estimate - truth|, m"},"belief_error":{"type":"number","description":"|belief - truth| now, m"}}}"#;

/// A body that moved less than this since its last transform is not sent
/// again (m, rad).
const MOVED: f64 = 2e-4;

/// Batches queued for the writer thread: at most this many wait (the loop
/// waits when the writer falls this far behind, so nothing is lost).
const QUEUE: usize = 64;

/// Messages a live view's server holds for a client that falls behind
/// before it drops the oldest (a few seconds of the mission's channels
/// without images).
#[cfg(feature = "live")]
const LIVE_BACKLOG: usize = 4096;

/// Items gathered before they go to the writer in one batch (a handover
/// costs a wake-up of its thread; a tick makes three to five items).
const BATCH: usize = 64;

/// `/mission`'s message (its schema: `TICK_SCHEMA`).
#[derive(serde::Serialize)]
struct TickMessage {
    time: f64,
    action: Option<usize>,
    phase: crate::control::Phase,
    certainty: f64,
    markers_in_view: usize,
    markers_used: usize,
    error: Option<f64>,
    belief_error: f64,
}

/// What the loop hands the writer thread.
enum Item {
    Image {
        time: u64,
        frame: Frame,
        annotations: fx::ImageAnnotations,
    },
    Calibration(u64, fx::CameraCalibration),
    Tf(u64, fx::FrameTransforms),
    Scene(u64, fx::SceneUpdate),
    Tick(u64, Vec<u8>),
    Log(u64, fx::Log),
    Metadata(String, BTreeMap<String, String>),
}

/// What a finished recording holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recorded {
    pub path: PathBuf,
    pub messages: u64,
    pub images: u64,
    pub bytes: u64,
    /// Items the loop dropped instead of waiting for a writer that fell
    /// behind (only with a live view and no file: a file keeps everything).
    pub dropped: u64,
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn stamp(t: u64) -> Option<fx::Timestamp> {
    Some(fx::Timestamp::new(
        (t / 1_000_000_000) as u32,
        (t % 1_000_000_000) as u32,
    ))
}

fn v3(v: &Vector3<f64>) -> Option<fx::Vector3> {
    Some(fx::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    })
}

fn quat(q: &UnitQuaternion<f64>) -> Option<fx::Quaternion> {
    Some(fx::Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    })
}

fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Option<fx::Pose> {
    Some(fx::Pose {
        position: v3(p),
        orientation: quat(q),
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<fx::Color> {
    Some(fx::Color { r, g, b, a })
}

fn transform(
    t: u64,
    parent: &str,
    child: &str,
    p: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
) -> fx::FrameTransform {
    fx::FrameTransform {
        timestamp: stamp(t),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: v3(p),
        rotation: quat(q),
    }
}

fn cube(centre: &Vector3<f64>, size: &Vector3<f64>, c: Option<fx::Color>) -> fx::CubePrimitive {
    fx::CubePrimitive {
        pose: pose(centre, &UnitQuaternion::identity()),
        size: v3(size),
        color: c,
    }
}

fn entity(t: u64, frame: &str, id: &str, locked: bool) -> fx::SceneEntity {
    fx::SceneEntity {
        timestamp: stamp(t),
        frame_id: frame.into(),
        id: id.into(),
        frame_locked: locked,
        ..Default::default()
    }
}

/// The transform frame of body `index` of the twin: `marker_M` for the
/// plate of scene marker M, `plate_N` and `block_N` otherwise.
pub fn body_frame(kind: &BodyKind, index: usize) -> String {
    match kind {
        BodyKind::Block => format!("block_{index}"),
        BodyKind::Plate {
            marker: Some(m), ..
        } => format!("marker_{m}"),
        BodyKind::Plate { .. } => format!("plate_{index}"),
    }
}

fn ghost_id(c: &Cell) -> String {
    format!("slot_{}_{}_{}", c[0], c[1], c[2])
}

/// What a recording starts with: its metadata, the slots still to fill, and
/// which images it keeps.
struct Start {
    about: BTreeMap<String, String>,
    ghosts: BTreeSet<Cell>,
    images: bool,
    image_every: u32,
}

impl Start {
    fn of(mission: &Mission, image_every: u32) -> Start {
        let config = mission.config();
        let images = image_every > 0 && config.localization == SourceKind::Rendered;
        let about = [
            ("scene", mission.scene().name.clone()),
            ("localization", config.localization.name().to_string()),
            ("control_noise", config.noise.name.clone()),
            ("seed", config.seed.to_string()),
            ("certainty", mission.scene().certainty.to_string()),
            ("actions", mission.actions().len().to_string()),
            ("images", images.to_string()),
            ("image_every", image_every.to_string()),
            ("tidemark", env!("CARGO_PKG_VERSION").to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let ghosts = mission
            .actions()
            .iter()
            .filter_map(|a| match a {
                Action::PlaceBlock { slot } => Some(*slot),
                Action::MoveMarker { .. } | Action::MoveBlock { .. } => None,
            })
            .collect();
        Start {
            about,
            ghosts,
            images,
            image_every,
        }
    }
}

/// Writes a mission to an MCAP file: an `Observer`. `Recorder::create`
/// opens the file (an error names it) before the mission runs; `finish`
/// writes the end record and closes it (dropping it unfinished closes it
/// as interrupted).
pub struct Recorder {
    /// The file, or for a live view alone its address (what errors name).
    path: PathBuf,
    queue: Option<SyncSender<Vec<Item>>>,
    /// Without a file nothing must be kept: a batch the writer has no room
    /// for is dropped (and counted) instead of waited for.
    lossy: bool,
    dropped: u64,
    #[cfg(feature = "live")]
    server: Option<foxglove::WebSocketServerHandle>,
    /// Items not yet handed over.
    batch: Vec<Item>,
    writer: Option<JoinHandle<Result<Recorded, String>>>,
    images: bool,
    image_every: u64,
    /// Frames exposed whose fix has not come: frame, exposure time, truth.
    exposures: VecDeque<(u64, u64, FrameTruth)>,
    /// The last pose sent of each body of the twin, by index.
    sent: Vec<Option<(Vector3<f64>, UnitQuaternion<f64>)>>,
    /// Slots still to fill (their ghosts shown).
    ghosts: BTreeSet<Cell>,
    /// The running action's route as last sent.
    route: Vec<Vector3<f64>>,
    started: bool,
    ended: bool,
}

impl Recorder {
    /// Creates (or truncates) `path` and starts the writer: the file
    /// exists, with its `tidemark` metadata, before the mission's first
    /// step. `image_every`: record every that many-th frame of a rendered
    /// source (1: all of them; 0: none; a projected or oracle source
    /// renders none, and none are recorded).
    pub fn create(path: &Path, mission: &Mission, image_every: u32) -> Result<Recorder, Error> {
        Recorder::open(Some(path), None, Start::of(mission, image_every))
    }

    /// A recording of a scene's rendered footage (`tidemark render
    /// --record`): each frame given to `footage_frame` with its truth's
    /// corners, the camera's pose and its calibration.
    pub fn create_footage(path: &Path, scene: &Scene, frames: u64) -> Result<Recorder, Error> {
        let about = [
            ("scene", scene.name.clone()),
            ("kind", "render".to_string()),
            ("frames", frames.to_string()),
            ("tidemark", env!("CARGO_PKG_VERSION").to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        Recorder::open(
            Some(path),
            None,
            Start {
                about,
                ghosts: BTreeSet::new(),
                images: true,
                image_every: 1,
            },
        )
    }

    /// One frame of footage and its truth: the image, the truth's corners
    /// on it, the world→camera transform, and (first) the calibration.
    pub fn footage_frame(&mut self, frame: &Frame, truth: &FrameTruth) {
        let t = nanos(truth.time);
        if !self.started {
            self.send(Item::Calibration(t, calibration(t, &truth.camera)));
            self.started = true;
        }
        let pose = &truth.world_from_camera;
        let camera = transform(t, "world", "camera", &pose.position(), &pose.rotation());
        self.send(Item::Tf(
            t,
            fx::FrameTransforms {
                transforms: vec![camera],
            },
        ));
        self.send(Item::Image {
            time: t,
            frame: frame.clone(),
            annotations: annotate(t, &[], truth),
        });
        self.hand_over(true);
    }

    /// Closes a footage recording: every frame given, none left out.
    pub fn finish_footage(mut self, frames: u64) -> Result<Recorded, Error> {
        self.ended = true;
        let end = [
            ("interrupted".to_string(), "false".to_string()),
            ("frames".to_string(), frames.to_string()),
        ]
        .into_iter()
        .collect();
        self.send(Item::Metadata("tidemark.end".into(), end));
        self.close()
    }

    /// A live view: the same channels served over the Foxglove WebSocket
    /// protocol on `address` (port 0: any free one, `live_port` says which)
    /// while the mission runs, and written to `file` too where one is
    /// given. The server takes no input from its clients (no publishing,
    /// parameters or services), and a client that falls behind loses
    /// messages (the server drops its oldest) instead of holding up the
    /// loop.
    #[cfg(feature = "live")]
    pub fn live(
        address: std::net::SocketAddr,
        file: Option<&Path>,
        mission: &Mission,
        image_every: u32,
    ) -> Result<Recorder, Error> {
        Recorder::open(file, Some(address), Start::of(mission, image_every))
    }

    /// The port a live view listens on.
    #[cfg(feature = "live")]
    pub fn live_port(&self) -> Option<u16> {
        self.server.as_ref().map(|s| s.port())
    }

    fn open(
        path: Option<&Path>,
        address: Option<std::net::SocketAddr>,
        start: Start,
    ) -> Result<Recorder, Error> {
        let name = match (path, address) {
            (Some(p), _) => p.to_path_buf(),
            (None, Some(a)) => PathBuf::from(format!("live view {a}")),
            (None, None) => PathBuf::from("recording"),
        };
        let file = path
            .map(|p| std::fs::File::create(p).map_err(|e| Error::io(p, e)))
            .transpose()?;
        let ctx = foxglove::Context::new();
        #[cfg(feature = "live")]
        let server = address
            .map(|a| {
                foxglove::WebSocketServer::new()
                    .name("tidemark")
                    .bind(a.ip().to_string(), a.port())
                    .capabilities([])
                    .message_backlog_size(LIVE_BACKLOG)
                    .context(&ctx)
                    .start_blocking()
                    .map_err(|e| Error::value("live", a, format!("cannot serve: {e}")))
            })
            .transpose()?;
        #[cfg(not(feature = "live"))]
        if let Some(a) = address {
            return Err(Error::value(
                "live",
                a,
                "this build has no live view (cargo build --features live)",
            ));
        }
        let lossy = file.is_none();
        let (queue, items) = sync_channel(QUEUE);
        let target = name.clone();
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write(target, ctx, file, items))
            .map_err(|e| Error::io(&name, e))?;
        let Start {
            about,
            ghosts,
            images,
            image_every,
        } = start;
        let mut r = Recorder {
            path: name,
            queue: Some(queue),
            lossy,
            dropped: 0,
            #[cfg(feature = "live")]
            server,
            batch: Vec::with_capacity(BATCH),
            writer: Some(writer),
            images,
            image_every: u64::from(image_every.max(1)),
            exposures: VecDeque::new(),
            sent: Vec::new(),
            ghosts,
            route: Vec::new(),
            started: false,
            ended: false,
        };
        r.send(Item::Metadata("tidemark".into(), about));
        r.hand_over(true);
        Ok(r)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn send(&mut self, item: Item) {
        self.batch.push(item);
    }

    /// Hands the batch over (when it is full, or `now`).
    fn hand_over(&mut self, now: bool) {
        if self.batch.is_empty() || (!now && self.batch.len() < BATCH) {
            return;
        }
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let Some(q) = &self.queue else {
            return;
        };
        let sent = if self.lossy && !now {
            match q.try_send(batch) {
                Err(std::sync::mpsc::TrySendError::Full(lost)) => {
                    self.dropped += lost.len() as u64;
                    Ok(())
                }
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => Err(()),
                Ok(()) => Ok(()),
            }
        } else {
            q.send(batch).map_err(|_| ())
        };
        if sent.is_err() {
            // The writer stopped: its error comes out of `finish`.
            self.queue = None;
        }
    }

    /// Closes the file, with its end record: the report's outcome where
    /// the mission finished (`Observer::finished` saw it), else
    /// `interrupted: true`.
    pub fn finish(mut self) -> Result<Recorded, Error> {
        self.close()
    }

    /// The `tidemark.end` record, once.
    fn end(&mut self, report: Option<&Report>) {
        if self.ended {
            return;
        }
        self.ended = true;
        let mut end = BTreeMap::new();
        end.insert("interrupted".to_string(), report.is_none().to_string());
        if let Some(r) = report {
            end.insert("success".to_string(), r.success.to_string());
            end.insert("simulated_time".to_string(), r.simulated_time.to_string());
            end.insert("actions_done".to_string(), r.actions_done.to_string());
            if let Some(f) = &r.failure {
                end.insert("failure".to_string(), f.clone());
            }
        }
        self.send(Item::Metadata("tidemark.end".into(), end));
    }

    fn close(&mut self) -> Result<Recorded, Error> {
        self.end(None);
        self.hand_over(true);
        self.queue = None;
        let Some(writer) = self.writer.take() else {
            return Err(Error::io(
                &self.path,
                std::io::Error::other("the recording was closed already"),
            ));
        };
        #[cfg(feature = "live")]
        if let Some(server) = self.server.take() {
            // Not waited for: a client that stopped reading would hold a
            // graceful shutdown up for ever; its tasks are aborted.
            drop(server.stop());
        }
        let dropped = self.dropped;
        writer
            .join()
            .unwrap_or_else(|_| Err("the recorder's thread panicked".into()))
            .map(|r| Recorded { dropped, ..r })
            .map_err(|e| Error::io(&self.path, std::io::Error::other(e)))
    }

    /// The whole scene, once: foundation, vehicle, every body, the ghosts.
    fn scene(&mut self, mission: &Mission, t: u64) {
        let twin = mission.twin();
        let mut entities = Vec::new();
        for (k, (grid, columns)) in twin.foundations().iter().enumerate() {
            let mut e = entity(t, "world", &format!("foundation_{k}"), false);
            let (centre, half) = crate::physics::foundation_box(grid, columns);
            e.cubes
                .push(cube(&centre, &(2.0 * half), color(0.45, 0.45, 0.5, 1.0)));
            entities.push(e);
        }
        let mut v = entity(t, "vehicle", "vehicle", true);
        let size = twin.hull_size();
        v.cubes.push(cube(
            &Vector3::zeros(),
            &Vector3::new(size[0], size[1], size[2]),
            color(1.0, 0.55, 0.1, 0.5),
        ));
        entities.push(v);
        let scene = mission.scene();
        let geometry = crate::physics::BlockGeometry::for_grid(&scene.grid);
        for c in &self.ghosts {
            let mut g = entity(t, "world", &ghost_id(c), false);
            g.cubes.push(cube(
                &scene.slot_center(c),
                &Vector3::new(
                    2.0 * geometry.half_side,
                    2.0 * geometry.half_side,
                    geometry.height,
                ),
                color(0.6, 0.8, 1.0, 0.15),
            ));
            entities.push(g);
        }
        self.send(Item::Scene(
            t,
            fx::SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        ));
    }

    /// The entities of bodies the twin has gained since the last call.
    fn new_bodies(&mut self, mission: &Mission, t: u64) {
        let bodies = mission.twin().bodies();
        if bodies.len() <= self.sent.len() {
            return;
        }
        let scene = mission.scene();
        let mut entities = Vec::new();
        for (index, b) in bodies.iter().enumerate().skip(self.sent.len()) {
            let frame = body_frame(&b.kind, index);
            let mut e = entity(t, &frame, &frame, true);
            let g = crate::physics::BlockGeometry::for_grid(&b.grid);
            match b.kind {
                BodyKind::Block => e.cubes.push(cube(
                    &Vector3::new(0.0, 0.0, 0.5 * g.height),
                    &Vector3::new(2.0 * g.half_side, 2.0 * g.half_side, g.height),
                    color(0.72, 0.7, 0.66, 1.0),
                )),
                BodyKind::Plate {
                    face_height,
                    half_side,
                    marker,
                } => {
                    e.cubes.push(cube(
                        &Vector3::new(0.0, 0.0, 0.5 * face_height),
                        &Vector3::new(2.0 * half_side, 2.0 * half_side, face_height),
                        color(0.75, 0.75, 0.78, 1.0),
                    ));
                    if let Some(m) = marker {
                        let side = scene.marker_size;
                        e.cubes.push(cube(
                            &Vector3::new(0.0, 0.0, face_height + 0.001),
                            &Vector3::new(side, side, 0.002),
                            color(0.05, 0.05, 0.05, 1.0),
                        ));
                        e.texts.push(fx::TextPrimitive {
                            pose: pose(
                                &Vector3::new(0.0, 0.0, face_height + 0.08),
                                &UnitQuaternion::identity(),
                            ),
                            billboard: true,
                            font_size: 14.0,
                            scale_invariant: true,
                            color: color(1.0, 1.0, 1.0, 1.0),
                            text: format!(
                                "marker {m} ({} {})",
                                scene.family.name(),
                                scene.markers[m].id
                            ),
                        });
                    }
                }
            }
            entities.push(e);
        }
        self.sent.resize(bodies.len(), None);
        self.send(Item::Scene(
            t,
            fx::SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        ));
    }

    fn transforms(&mut self, mission: &Mission, tick: &Tick, t: u64) {
        let twin = mission.twin();
        let mut list = vec![
            transform(
                t,
                "world",
                "vehicle",
                &tick.truth.position,
                &tick.truth.attitude,
            ),
            transform(
                t,
                "world",
                "vehicle_estimate",
                &tick.belief.position,
                &tick.belief.attitude,
            ),
        ];
        if !self.started {
            let (mount, q) = twin.camera_mount();
            list.push(transform(t, "vehicle", "camera", &mount, &q));
        }
        for (index, b) in twin.bodies().iter().enumerate() {
            let (p, q) = twin.body_pose(b.id);
            let moved = match self.sent[index] {
                None => true,
                Some((p0, q0)) => (p - p0).norm() > MOVED || q0.angle_to(&q) > MOVED,
            };
            if moved {
                self.sent[index] = Some((p, q));
                list.push(transform(t, "world", &body_frame(&b.kind, index), &p, &q));
            }
        }
        self.send(Item::Tf(t, fx::FrameTransforms { transforms: list }));
    }

    /// The fused estimate's covariance as an ellipsoid about the estimate
    /// (the 95% region: semi-axes √(χ²₃(0.95) λ) = 2.80 σ along each
    /// eigenvector).
    fn ellipsoid(&mut self, tick: &Tick, t: u64) {
        let Some(e) = &tick.estimate else {
            return;
        };
        let c: Matrix3<f64> = 0.5 * (e.covariance + e.covariance.transpose());
        let eig = SymmetricEigen::new(c);
        let mut axes = eig.eigenvectors;
        if axes.determinant() < 0.0 {
            axes.column_mut(2).neg_mut();
        }
        let q = UnitQuaternion::from_matrix(&axes);
        // χ²(3) at 0.95 = 7.815 (any table of the chi-squared quantiles).
        let k = 7.815f64.sqrt();
        let size = eig.eigenvalues.map(|l| 2.0 * k * l.max(0.0).sqrt());
        let mut s = entity(t, "world", "estimate", false);
        s.spheres.push(fx::SpherePrimitive {
            pose: pose(&e.position, &q),
            size: v3(&size),
            color: color(0.2, 0.9, 0.3, 0.6),
        });
        s.texts.push(fx::TextPrimitive {
            pose: pose(
                &(e.position + Vector3::new(0.0, 0.0, 0.1)),
                &UnitQuaternion::identity(),
            ),
            billboard: true,
            font_size: 12.0,
            scale_invariant: true,
            color: color(0.2, 0.9, 0.3, 1.0),
            text: format!("C* {:.3}, {} marker(s)", e.certainty, e.markers.len()),
        });
        self.send(Item::Scene(
            t,
            fx::SceneUpdate {
                deletions: Vec::new(),
                entities: vec![s],
            },
        ));
    }

    /// The running action's route, when it changed: a line from the belief
    /// through the goals still to come.
    fn route(&mut self, mission: &Mission, tick: &Tick, t: u64) {
        let route = mission.executor().waypoints();
        if route == self.route {
            return;
        }
        let mut e = entity(t, "world", "route", false);
        let mut points = vec![tick.belief.position];
        points.extend(route.iter().copied());
        if route.is_empty() {
            points.clear();
        }
        e.lines.push(fx::LinePrimitive {
            r#type: fx::line_primitive::Type::LineStrip as i32,
            pose: pose(&Vector3::zeros(), &UnitQuaternion::identity()),
            thickness: 3.0,
            scale_invariant: true,
            points: points
                .iter()
                .map(|p| fx::Point3 {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                })
                .collect(),
            color: color(1.0, 0.9, 0.2, 1.0),
            ..Default::default()
        });
        self.route = route;
        self.send(Item::Scene(
            t,
            fx::SceneUpdate {
                deletions: Vec::new(),
                entities: vec![e],
            },
        ));
    }

    fn events(&mut self, tick: &Tick, t: u64) {
        use fx::log::Level;
        for e in &tick.events {
            let (level, text) = match e {
                Event::ActionStarted { index, action } => (
                    Level::Info,
                    format!("action {index} started: {}", describe(action)),
                ),
                Event::ActionFinished(o) => {
                    if o.success
                        && let Action::PlaceBlock { slot } = o.action
                        && self.ghosts.remove(&slot)
                    {
                        self.send(Item::Scene(
                            t,
                            fx::SceneUpdate {
                                deletions: vec![fx::SceneEntityDeletion {
                                    timestamp: stamp(t),
                                    r#type: fx::scene_entity_deletion::Type::MatchingId as i32,
                                    id: ghost_id(&slot),
                                }],
                                entities: Vec::new(),
                            },
                        ));
                    }
                    if o.success {
                        (
                            Level::Info,
                            format!("action {} done: {}", o.index, describe(&o.action)),
                        )
                    } else {
                        (
                            Level::Error,
                            format!(
                                "action {} failed: {}",
                                o.index,
                                o.reason.as_deref().unwrap_or("")
                            ),
                        )
                    }
                }
                Event::FixLost => (Level::Warning, "no fix: the vehicle holds".into()),
                Event::FixRegained => (Level::Info, "fix regained".into()),
                Event::FaultStruck { index, fault } => {
                    (Level::Warning, format!("fault {index} struck: {fault}"))
                }
                Event::Rejected { markers } => (
                    Level::Debug,
                    format!(
                        "the gate left out {}",
                        markers
                            .iter()
                            .map(|(m, chi)| format!("marker {m} (χ² {chi:.1})"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ),
                Event::MarkerMoved { marker } => (
                    Level::Warning,
                    format!("marker {marker} taken for moved: out of the map to re-survey"),
                ),
                Event::MarkerResurveyed { marker, shift } => (
                    Level::Info,
                    format!(
                        "marker {marker} re-surveyed, {:.1} mm from where it was",
                        1e3 * shift
                    ),
                ),
                Event::Reallocated { health } => (
                    Level::Warning,
                    format!("thrusters re-allocated for health {health:.2?}"),
                ),
                Event::SensorFault { sensor, frozen } => (
                    Level::Warning,
                    format!("{sensor} {}", if *frozen { "found frozen" } else { "back" }),
                ),
                Event::Finished { success } => (
                    if *success { Level::Info } else { Level::Error },
                    format!("mission {}", if *success { "succeeded" } else { "failed" }),
                ),
            };
            self.send(Item::Log(
                t,
                fx::Log {
                    timestamp: stamp(t),
                    level: level as i32,
                    message: text,
                    name: "tidemark".into(),
                    ..Default::default()
                },
            ));
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.writer.is_some() {
            // Nowhere to say it: the file is closed as interrupted.
            let _ = self.close();
        }
    }
}

impl Observer for Recorder {
    fn exposed(&mut self, mission: &Mission, frame: u64) -> Result<(), MissionError> {
        if self.images && frame.is_multiple_of(self.image_every) {
            let twin = mission.twin();
            let (p, q) = twin.camera_pose();
            let truth = frame_truth(
                twin,
                &super::setup::marker_set(mission.scene()),
                mission.camera(),
                &p,
                &q,
                frame,
                mission.time(),
            );
            self.exposures
                .push_back((frame, nanos(mission.time()), truth));
        }
        Ok(())
    }

    fn fixed(
        &mut self,
        mission: &Mission,
        frame: u64,
        image: Option<&Frame>,
    ) -> Result<(), MissionError> {
        let Some(image) = image.filter(|_| self.images) else {
            return Ok(());
        };
        while self.exposures.front().is_some_and(|(f, ..)| *f < frame) {
            self.exposures.pop_front();
        }
        if self.exposures.front().is_none_or(|(f, ..)| *f != frame) {
            // A frame left out (`image_every`).
            return Ok(());
        }
        let Some((_, t, truth)) = self.exposures.pop_front() else {
            return Ok(());
        };
        let annotations = annotate(t, mission.detections(), &truth);
        self.send(Item::Image {
            time: t,
            frame: image.clone(),
            annotations,
        });
        Ok(())
    }

    fn tick(&mut self, mission: &Mission, tick: &Tick) -> Result<(), MissionError> {
        let t = nanos(tick.time);
        if !self.started {
            self.send(Item::Calibration(t, calibration(t, mission.camera())));
            self.scene(mission, t);
        }
        self.new_bodies(mission, t);
        self.transforms(mission, tick, t);
        self.started = true;
        if tick.fixed.is_some() {
            self.ellipsoid(tick, t);
        }
        self.route(mission, tick, t);
        self.events(tick, t);
        let message = TickMessage {
            time: tick.time,
            action: tick.action,
            phase: tick.phase,
            certainty: tick.estimate.as_ref().map_or(0.0, |e| e.certainty),
            markers_in_view: tick.markers_in_view,
            markers_used: tick.estimate.as_ref().map_or(0, |e| e.markers.len()),
            error: mission.last_fix_error(),
            belief_error: (tick.belief.position - tick.truth.position).norm(),
        };
        let json = serde_json::to_vec(&message).expect("a tick serializes");
        self.send(Item::Tick(t, json));
        self.hand_over(tick.fixed.is_some() && self.images);
        Ok(())
    }

    fn finished(&mut self, _mission: &Mission, report: &Report) -> Result<(), MissionError> {
        self.end(Some(report));
        Ok(())
    }
}

/// The camera's calibration message: Kannala–Brandt, K with its skew, D =
/// k1..k4.
fn calibration(t: u64, c: &crate::camera::KannalaBrandt) -> fx::CameraCalibration {
    fx::CameraCalibration {
        timestamp: stamp(t),
        frame_id: "camera".into(),
        width: c.width,
        height: c.height,
        distortion_model: "kannala_brandt".into(),
        d: c.k.to_vec(),
        k: vec![c.fx, c.skew, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            c.fx, c.skew, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// The image's annotations: the detector's quadrilaterals and ids, and
/// the sidecar truth's corners. Foxglove's image coordinates put the
/// top-left pixel's top-left corner at (0, 0); ours put its centre there,
/// so every point moves by half a pixel.
fn annotate(
    t: u64,
    detections: &[crate::fiducial::Detection],
    truth: &FrameTruth,
) -> fx::ImageAnnotations {
    let point = |x: f64, y: f64| fx::Point2 {
        x: x + 0.5,
        y: y + 0.5,
    };
    let quad =
        |corners: Vec<fx::Point2>, c: Option<fx::Color>, thickness: f64| fx::PointsAnnotation {
            timestamp: stamp(t),
            r#type: fx::points_annotation::Type::LineLoop as i32,
            points: corners,
            outline_color: c,
            thickness,
            ..Default::default()
        };
    let mut a = fx::ImageAnnotations {
        timestamp: stamp(t),
        ..Default::default()
    };
    for m in &truth.markers {
        a.points.push(quad(
            m.corners_px.iter().map(|c| point(c[0], c[1])).collect(),
            color(1.0, 0.2, 1.0, 1.0),
            1.0,
        ));
    }
    for d in detections {
        a.points.push(quad(
            d.corners.iter().map(|c| point(c.x, c.y)).collect(),
            color(0.1, 1.0, 0.2, 1.0),
            2.0,
        ));
        a.texts.push(fx::TextAnnotation {
            timestamp: stamp(t),
            position: Some(point(d.corners[0].x, d.corners[0].y - 8.0)),
            text: format!("id {}", d.id),
            font_size: 16.0,
            text_color: color(0.1, 1.0, 0.2, 1.0),
            background_color: color(0.0, 0.0, 0.0, 0.5),
            ..Default::default()
        });
    }
    a
}

/// The writer thread: opens the channels on a context of its own (so that
/// recordings in one process do not mix), writes what comes until the
/// queue closes, then closes the file.
fn write(
    path: PathBuf,
    ctx: std::sync::Arc<foxglove::Context>,
    file: Option<std::fs::File>,
    batches: Receiver<Vec<Item>>,
) -> Result<Recorded, String> {
    let fail = |e: foxglove::FoxgloveError| format!("{}: {e}", path.display());
    let options = foxglove::McapWriteOptions::new()
        .compression(None)
        .profile("tidemark");
    let writer = file
        .map(|f| {
            ctx.mcap_writer_with_options(options)
                .create(BufWriter::new(f))
                .map_err(fail)
        })
        .transpose()?;
    let image = ctx
        .channel_builder(TOPICS[0])
        .build::<fx::CompressedImage>();
    let calibration = ctx
        .channel_builder(TOPICS[1])
        .build::<fx::CameraCalibration>();
    let tf = ctx
        .channel_builder(TOPICS[2])
        .build::<fx::FrameTransforms>();
    let scene = ctx.channel_builder(TOPICS[3]).build::<fx::SceneUpdate>();
    let detections = ctx
        .channel_builder(TOPICS[4])
        .build::<fx::ImageAnnotations>();
    let tick = ctx
        .channel_builder(TOPICS[5])
        .message_encoding("json")
        .schema(foxglove::Schema::new(
            "tidemark.Tick",
            "jsonschema",
            TICK_SCHEMA.as_bytes().to_vec(),
        ))
        .build_raw()
        .map_err(fail)?;
    let log = ctx.channel_builder(TOPICS[6]).build::<fx::Log>();
    let mut out = Recorded {
        path: path.clone(),
        ..Default::default()
    };
    for item in batches.into_iter().flatten() {
        out.messages += 1;
        match item {
            Item::Image {
                time,
                frame,
                annotations,
            } => {
                let png = frame.png();
                image.log_with_time(
                    &fx::CompressedImage {
                        timestamp: stamp(time),
                        frame_id: "camera".into(),
                        data: png.into(),
                        format: "png".into(),
                    },
                    time,
                );
                detections.log_with_time(&annotations, time);
                out.images += 1;
                out.messages += 1;
            }
            Item::Calibration(t, c) => calibration.log_with_time(&c, t),
            Item::Tf(t, m) => tf.log_with_time(&m, t),
            Item::Scene(t, m) => scene.log_with_time(&m, t),
            Item::Tick(t, json) => {
                tick.log_with_meta(&json, foxglove::PartialMetadata::with_log_time(t))
            }
            Item::Log(t, m) => log.log_with_time(&m, t),
            Item::Metadata(name, map) => {
                out.messages -= 1;
                if let Some(w) = &writer {
                    w.write_metadata(&name, map).map_err(fail)?;
                }
            }
        }
    }
    if let Some(w) = writer {
        w.close().map_err(fail)?;
        out.bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    }
    Ok(out)
}

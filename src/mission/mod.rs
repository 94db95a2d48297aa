//! Missions: the closed loop of DESIGN.md run headless. Each physics step
//! the twin advances; each camera tick (14 Hz, the authors' rate) the
//! chosen source exposes a frame, and a camera period later (its latency)
//! the localizer fuses the markers made out in it; each
//! control period (30 ms) the executor advances the running action and the
//! controller commands the thrusters, through the control noise. The
//! report says per action what happened and overall how the mission went;
//! sweeps run many missions in parallel over seeds and noise levels.

mod noise;
mod sweep;

pub use noise::ControlNoise;
pub use sweep::{LevelResult, SweepConfig, SweepResult, sweep, wilson_interval};

use crate::control::{
    ActionOutcome, Controller, ControllerConfig, Executor, ExecutorConfig, Nav, Phase, Status,
};
use crate::error::Error;
use crate::localization::{
    AttitudeSensor, DepthSensor, Estimate, Localizer, MarkerMap, Oracle, Projected, Rendered,
    Source, SourceKind,
};
use crate::physics::{BlockId, Twin};
use crate::planning::{Action, Plan};
use crate::render::{Gpu, MarkerSet, RemapAt, RenderError, RenderSettings, Renderer};
use crate::rng::{gaussian, stream, uniform};
use crate::scene::Scene;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::PathBuf;

/// Why a mission could not run at all (a failed mission is a report).
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Input(#[from] Error),
}

/// Camera ticks per second by default: the authors localized at about
/// 14 Hz.
pub const CAMERA_RATE: f64 = 14.0;

/// How a mission runs.
#[derive(Clone, Debug)]
pub struct MissionConfig {
    pub localization: SourceKind,
    pub noise: ControlNoise,
    pub seed: u64,
    /// Camera ticks per second (the authors localized at about 14 Hz).
    pub camera_rate: f64,
    /// Seconds from a frame's exposure to its fix reaching the vehicle,
    /// at most one camera period; default one period. The authors'
    /// localization ran at about 14 Hz because that is how fast their
    /// computer detected and fused a frame, so a fix arrives about a
    /// period after its exposure. The twin renders a frame while it moves
    /// on through that period.
    pub camera_latency: Option<f64>,
    /// Write every camera frame here as PNG (the camera's video).
    pub frames: Option<PathBuf>,
    /// Size of rendered frames (the camera's intrinsics scaled); default
    /// the camera's own.
    pub frame_size: Option<(u32, u32)>,
    /// Simulated seconds before the mission is called off; default 300 s
    /// plus 300 s an action.
    pub time_limit: Option<f64>,
    /// Where the rendered source's fisheye remap runs (`RenderSettings::remap`).
    pub remap: RemapAt,
    /// Pixels across the rendered camera's cube faces
    /// (`RenderSettings::face_size`); default about 1.6·f.
    pub face_size: Option<u32>,
}

impl MissionConfig {
    pub fn new(localization: SourceKind, noise: ControlNoise, seed: u64) -> MissionConfig {
        MissionConfig {
            localization,
            noise,
            seed,
            camera_rate: CAMERA_RATE,
            camera_latency: None,
            frames: None,
            frame_size: None,
            time_limit: None,
            remap: RemapAt::Auto,
            face_size: None,
        }
    }
}

/// Statistics of the estimate's error against the truth, m.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    pub samples: usize,
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    pub horizontal_mean: f64,
    pub horizontal_p95: f64,
}

impl ErrorStats {
    fn of(errors: &[Vector3<f64>]) -> ErrorStats {
        if errors.is_empty() {
            return ErrorStats::default();
        }
        let quantile = |mut v: Vec<f64>, q: f64| {
            v.sort_by(f64::total_cmp);
            v[((v.len() - 1) as f64 * q).round() as usize]
        };
        let full: Vec<f64> = errors.iter().map(|e| e.norm()).collect();
        let flat: Vec<f64> = errors.iter().map(|e| e.xy().norm()).collect();
        let n = errors.len() as f64;
        ErrorStats {
            samples: errors.len(),
            mean: full.iter().sum::<f64>() / n,
            p95: quantile(full.clone(), 0.95),
            max: full.iter().copied().fold(0.0, f64::max),
            horizontal_mean: flat.iter().sum::<f64>() / n,
            horizontal_p95: quantile(flat, 0.95),
        }
    }
}

/// Spread of position estimates about the truth while holding still,
/// per axis (m): from each marker alone, and fused from two or more.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HoverStats {
    pub seconds: f64,
    /// Standard deviation (x, y, z) of single-marker readings, per marker
    /// seen, and their mean.
    pub one_marker_std: [f64; 3],
    pub one_marker_std_by_marker: Vec<(usize, [f64; 3])>,
    pub one_marker_samples: usize,
    /// Standard deviation (x, y, z) of fused estimates of two or more.
    pub fused_std: [f64; 3],
    pub fused_samples: usize,
}

/// Wall-clock figures: the only part of a report that differs between
/// runs of the same scene and seed.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timing {
    pub wall_time: f64,
    pub real_time_factor: f64,
}

/// What a mission did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub scene: String,
    pub localization: SourceKind,
    pub control_noise: ControlNoise,
    /// Seconds from a frame's exposure to its fix.
    pub camera_latency: f64,
    pub seed: u64,
    pub success: bool,
    /// Why it failed: the first failed action and its reason, or the time
    /// limit.
    pub failure: Option<String>,
    pub actions_planned: usize,
    pub actions_done: usize,
    pub blocks_planned: usize,
    /// Blocks sitting in their slots, within 5 mm and level, at the end.
    pub blocks_seated: usize,
    pub marker_moves: usize,
    pub camera_ticks: u64,
    /// Share of camera ticks with two markers or more in view and used.
    pub two_in_view: f64,
    /// Share of camera ticks with no fix at all.
    pub no_fix: f64,
    pub localization_error: ErrorStats,
    pub simulated_time: f64,
    pub hover: Option<HoverStats>,
    pub actions: Vec<ActionOutcome>,
    pub timing: Timing,
}

impl Report {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a report serializes") + "\n"
    }
}

/// A progress line's content.
#[derive(Clone, Debug)]
pub struct Progress {
    pub time: f64,
    pub action: usize,
    pub actions: usize,
    pub phase: Phase,
    pub markers_in_view: usize,
    pub certainty: f64,
}

/// The vehicle's centre over the middle of the scene's first `count`
/// markers, the camera at the working altitude over the highest of them:
/// where a mission starts (all markers) and where a hover holds (two).
fn over_markers(scene: &Scene, twin: &Twin, count: usize) -> Vector3<f64> {
    let faces: Vec<Vector3<f64>> = scene
        .markers
        .iter()
        .take(count)
        .map(|m| scene.marker_face(&m.start))
        .collect();
    let n = faces.len().max(1) as f64;
    let mid = faces.iter().sum::<Vector3<f64>>() / n;
    let top = faces.iter().map(|f| f.z).fold(0.0, f64::max);
    let (mount, _) = twin.camera_mount();
    Vector3::new(mid.x, mid.y, top + scene.altitude) - mount
}

/// The twin of a scene at a mission's start: foundation, marker plates at
/// their starts, the vehicle at `position`, under the mission's current.
fn build_twin(scene: &Scene, noise: &ControlNoise, seed: u64) -> Twin {
    let mut twin = Twin::from_scene(scene, Vector3::zeros());
    twin.seed(seed);
    for (i, m) in scene.markers.iter().enumerate() {
        let base = scene.marker_face(&m.start) - Vector3::new(0.0, 0.0, scene.plate_height);
        twin.spawn_marker(&scene.grid, base, scene.plate_height, i);
    }
    let mut rng = stream(seed, 0x6375_7272);
    let heading = std::f64::consts::TAU * uniform(&mut rng);
    twin.current += Vector3::new(heading.cos(), heading.sin(), 0.0) * noise.current;
    let drift = scene.water.current_drift.hypot(noise.drift);
    twin.set_current_drift(drift, scene.water.current_drift_time);
    let start = over_markers(scene, &twin, usize::MAX);
    twin.place_vehicle(&start, &nalgebra::UnitQuaternion::identity());
    twin
}

fn renderer_for(
    scene: &Scene,
    twin: &Twin,
    config: &MissionConfig,
    capacity: usize,
) -> Result<Renderer, RenderError> {
    let gpu = Gpu::new()?;
    let mut settings = RenderSettings::for_camera(&scene.camera);
    if let Some((w, h)) = config.frame_size {
        settings.width = w;
        settings.height = h;
    }
    settings.seed = config.seed;
    settings.altitude = scene.altitude;
    settings.remap = config.remap;
    settings.face_size = config.face_size;
    Renderer::new(
        gpu,
        &scene.camera,
        settings,
        twin,
        marker_set(scene),
        capacity,
    )
}

fn marker_set(scene: &Scene) -> MarkerSet {
    MarkerSet {
        family: scene.family,
        ids: scene.markers.iter().map(|m| m.id).collect(),
        side: scene.marker_size,
    }
}

/// `latency` (s) as a camera at `rate` ticks a second can have it: from 0
/// to one period (a fix arrives before the next frame's); `name` is what
/// the error calls it.
pub fn check_camera_latency(name: &str, latency: f64, rate: f64) -> Result<f64, Error> {
    let period = 1.0 / rate;
    if (0.0..=period + 1e-12).contains(&latency) {
        Ok(latency)
    } else {
        Err(Error::value(
            name,
            latency,
            format!("must lie between 0 and one camera period ({period:.4} s)"),
        ))
    }
}

/// A camera frame exposed whose fix has not arrived: what the vehicle and
/// the truth were then.
struct Exposure {
    frame: u64,
    time: f64,
    truth: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
}

/// Runs a mission: the plan's actions (or the scene's hover) in the twin.
/// `progress` is called about once a simulated second.
pub fn run(
    scene: &Scene,
    plan: Option<&Plan>,
    config: &MissionConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Report, MissionError> {
    let started = std::time::Instant::now();
    let latency = match config.camera_latency {
        Some(l) => check_camera_latency("camera latency", l, config.camera_rate)?,
        None => 1.0 / config.camera_rate,
    };
    let trace = std::env::var_os("TIDEMARK_TRACE").is_some();
    let seed = config.seed;
    let noise = &config.noise;
    let actions: Vec<Action> = match (scene.hover, plan) {
        (Some(_), _) => Vec::new(),
        (None, Some(p)) => p.actions.clone(),
        (None, None) => crate::planning::plan(scene, scene.cluster_radius)?.actions,
    };
    let mut twin = build_twin(scene, noise, seed);
    let capacity = twin.bodies().len() + actions.len() + 1;
    let mut source: Box<dyn Source> = match config.localization {
        SourceKind::Rendered => {
            Box::new(Rendered::new(renderer_for(scene, &twin, config, capacity)?))
        }
        SourceKind::Projected => Box::new(Projected::new(
            marker_set(scene),
            scene.camera.clone(),
            noise.pixel,
            stream(seed, 0x7069_7865),
        )),
        SourceKind::Oracle => Box::new(Oracle::new(marker_set(scene), scene.camera.clone())),
    };
    let mut video = match (&config.frames, config.localization) {
        (Some(_), SourceKind::Projected | SourceKind::Oracle) => {
            Some(renderer_for(scene, &twin, config, capacity)?)
        }
        _ => None,
    };
    if let Some(dir) = &config.frames {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let (mount, body_from_camera) = twin.camera_mount();
    let localizer = Localizer::new(scene, mount, body_from_camera);
    let mut map = MarkerMap::new(scene);
    let mut nav = Nav::new();
    let mut attitude = AttitudeSensor::new(
        noise.attitude,
        noise.attitude_bias,
        stream(seed, 0x6168_7273),
    );
    let mut depth = DepthSensor::new(noise.depth, stream(seed, 0x6465_7074));
    let mut thrust_rng = stream(seed, 0x7468_7275);
    let controller = Controller::new(ControllerConfig::default(), &twin.thrusters);
    let period = controller.config.period;
    let (start, _) = twin.pose();
    let mut executor = Executor::new(ExecutorConfig::for_scene(scene), controller, start);
    if scene.hover.is_some() {
        let hold = over_markers(scene, &twin, 2);
        executor.hold_at(hold);
    }
    // One step so the broad phase knows every body before the first look.
    twin.step();
    nav.position.z = twin.pose().0.z;
    nav.time = twin.time;

    let limit = config
        .time_limit
        .unwrap_or(300.0 + 300.0 * actions.len() as f64);
    let end_hover = scene.hover.map(|h| h + 5.0);
    let camera_period = 1.0 / config.camera_rate;
    let mut exposures: VecDeque<Exposure> = VecDeque::new();
    let mut next_camera = twin.time;
    let mut next_control = twin.time;
    let mut next_progress = twin.time;
    let mut frame: u64 = 0;
    let mut current = 0usize;
    let mut started_action = false;
    let mut outcomes: Vec<ActionOutcome> = Vec::new();
    let mut blocks: Vec<(BlockId, [i32; 3])> = Vec::new();
    let mut failure: Option<String> = None;
    let mut estimate: Option<Estimate> = None;
    let (mut ticks, mut two, mut none) = (0u64, 0u64, 0u64);
    let mut errors: Vec<Vector3<f64>> = Vec::new();
    let mut hover_single: Vec<(usize, Vector3<f64>)> = Vec::new();
    let mut hover_fused: Vec<Vector3<f64>> = Vec::new();
    let mut in_view = 0usize;

    loop {
        let now = twin.time;
        if now >= next_camera - 1e-9 {
            next_camera += camera_period;
            source.expose(&twin, frame, now)?;
            let (truth, q) = twin.pose();
            exposures.push_back(Exposure {
                frame,
                time: now,
                truth,
                attitude: attitude.read(&q),
            });
            nav.expose(now);
            if let (Some(dir), Some(r)) = (&config.frames, &mut video) {
                let (p, q) = twin.camera_pose();
                let png = r.render(&twin, &p, &q, frame, now)?.png();
                crate::io::write_atomic(&dir.join(format!("frame_{frame:06}.png")), &png)?;
            }
            frame += 1;
        }
        while let Some(exposed) = exposures.front()
            && now >= exposed.time + latency - 1e-9
        {
            let exposed = exposures.pop_front().expect("an exposure is out");
            let observations = source.process()?;
            let readings = localizer.readings(scene, &map, &observations, &exposed.attitude);
            in_view = readings.len();
            executor.camera_tick(readings.len());
            ticks += 1;
            if readings.len() >= 2 {
                two += 1;
            }
            let fused = localizer.fuse(exposed.time, &readings);
            nav.fix_exposed(fused.as_ref().map(|e| &e.position), now);
            if let Some(e) = fused {
                errors.push(e.position - exposed.truth);
                if let Some(h) = scene.hover
                    && exposed.time > 5.0
                    && exposed.time <= h + 5.0
                {
                    for r in &readings {
                        hover_single.push((r.marker, r.reading.position - exposed.truth));
                    }
                    if readings.len() >= 2 {
                        hover_fused.push(e.position - exposed.truth);
                    }
                }
                estimate = Some(e);
            } else {
                none += 1;
            }
            if let (Some(dir), Some(f)) = (&config.frames, source.frame()) {
                let name = format!("frame_{:06}.png", exposed.frame);
                crate::io::write_atomic(&dir.join(name), &f.png())?;
            }
        }
        if now >= next_control - 1e-9 {
            next_control += period;
            let (p, q) = twin.pose();
            let (_, rates) = twin.velocities();
            nav.predict(now);
            nav.depth(depth.read(p.z), period);
            nav.attitude(&attitude.read(&q), &rates);
            if !started_action && current < actions.len() && nav.has_fix() {
                executor.start(current, &actions[current], scene, &twin, now);
                started_action = true;
            }
            // The vehicle knows its ballast and what it carries: the net
            // weight left over is fed forward to the heave thrust.
            let surplus = twin.ballast - twin.neutral_ballast() - twin.load_air();
            executor.controller.heave_feedforward =
                -surplus * scene.water.density * crate::physics::GRAVITY;
            let (wrench, status) =
                executor.tick(now, &nav, estimate.as_ref(), scene, &mut twin, &mut map);
            let command: Vec<f64> = twin
                .thrusters
                .allocate(&wrench)
                .into_iter()
                .map(|u| {
                    u * (1.0 + noise.thrust * gaussian(&mut thrust_rng))
                        + noise.thrust_add * gaussian(&mut thrust_rng)
                })
                .collect();
            twin.command_thrusters(command);
            nav.model_acceleration(&twin.hydro, &wrench);
            if let Status::Done(outcome) = status {
                started_action = false;
                current += 1;
                let ok = outcome.success;
                if let (Action::PlaceBlock { slot }, Some(id)) = (&outcome.action, outcome.body) {
                    blocks.push((id, *slot));
                }
                if !ok {
                    failure = Some(format!(
                        "action {} ({}): {}",
                        outcome.index,
                        describe(&outcome.action),
                        outcome.reason.clone().unwrap_or_default()
                    ));
                }
                outcomes.push(outcome);
                if !ok {
                    break;
                }
            }
        }
        if now >= next_progress {
            next_progress += 1.0;
            if trace {
                let (p, _) = twin.pose();
                eprintln!(
                    "t {now:7.2} action {current} seen {in_view} {} goal {:?} nav {:?} v {:?} truth {:?} ballast {:.4} held {:?}",
                    executor.describe_step(),
                    executor.goal().position.as_slice(),
                    nav.position.as_slice(),
                    nav.velocity.as_slice(),
                    p.as_slice(),
                    twin.ballast,
                    twin.held_offset()
                );
            }
            progress(&Progress {
                time: now,
                action: current.min(actions.len()),
                actions: actions.len(),
                phase: executor.phase(),
                markers_in_view: in_view,
                certainty: estimate.as_ref().map_or(0.0, |e| e.certainty),
            });
        }
        let finished = match end_hover {
            Some(end) => now >= end,
            None => current >= actions.len() && !started_action,
        };
        if finished {
            break;
        }
        if now > limit {
            failure = Some(format!(
                "time limit: {limit:.0} s simulated with {} of {} actions done",
                outcomes.len(),
                actions.len()
            ));
            break;
        }
        twin.step();
    }

    let seated = blocks
        .iter()
        .filter(|(id, slot)| crate::control::seated(&twin.placement_error(*id, &scene.grid, slot)))
        .count();
    let hover = scene
        .hover
        .map(|seconds| hover_stats(seconds, &hover_single, &hover_fused));
    let wall = started.elapsed().as_secs_f64();
    let sim = twin.time;
    Ok(Report {
        scene: scene.name.clone(),
        localization: config.localization,
        control_noise: noise.clone(),
        camera_latency: latency,
        seed,
        success: failure.is_none(),
        failure,
        actions_planned: actions.len(),
        actions_done: outcomes.iter().filter(|o| o.success).count(),
        blocks_planned: actions
            .iter()
            .filter(|a| matches!(a, Action::PlaceBlock { .. }))
            .count(),
        blocks_seated: seated,
        marker_moves: actions
            .iter()
            .filter(|a| matches!(a, Action::MoveMarker { .. }))
            .count(),
        camera_ticks: ticks,
        two_in_view: if ticks > 0 {
            two as f64 / ticks as f64
        } else {
            0.0
        },
        no_fix: if ticks > 0 {
            none as f64 / ticks as f64
        } else {
            0.0
        },
        localization_error: ErrorStats::of(&errors),
        simulated_time: sim,
        hover,
        actions: outcomes,
        timing: Timing {
            wall_time: wall,
            real_time_factor: if wall > 0.0 { sim / wall } else { 0.0 },
        },
    })
}

/// An action in a few words.
pub fn describe(a: &Action) -> String {
    match a {
        Action::PlaceBlock { slot } => format!("place block at {slot:?}"),
        Action::MoveMarker { marker, from, to } => {
            format!("move marker {marker} from {from:?} to {to:?}")
        }
    }
}

fn std3(v: &[Vector3<f64>]) -> [f64; 3] {
    if v.len() < 2 {
        return [0.0; 3];
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<Vector3<f64>>() / n;
    std::array::from_fn(|k| {
        (v.iter().map(|e| (e[k] - mean[k]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    })
}

fn hover_stats(
    seconds: f64,
    single: &[(usize, Vector3<f64>)],
    fused: &[Vector3<f64>],
) -> HoverStats {
    let mut markers: Vec<usize> = single.iter().map(|(m, _)| *m).collect();
    markers.sort_unstable();
    markers.dedup();
    let by: Vec<(usize, [f64; 3])> = markers
        .iter()
        .map(|&m| {
            let v: Vec<Vector3<f64>> = single
                .iter()
                .filter(|(k, _)| *k == m)
                .map(|(_, e)| *e)
                .collect();
            (m, std3(&v))
        })
        .collect();
    let n = by.len().max(1) as f64;
    HoverStats {
        seconds,
        one_marker_std: std::array::from_fn(|k| by.iter().map(|(_, s)| s[k]).sum::<f64>() / n),
        one_marker_std_by_marker: by,
        one_marker_samples: single.len(),
        fused_std: std3(fused),
        fused_samples: fused.len(),
    }
}

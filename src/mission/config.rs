//! How a mission runs: its source, noise, seed, camera rate and latency,
//! and how it is driven (the built-in executor or the caller).

use super::ControlNoise;
use crate::error::Error;
use crate::localization::SourceKind;
use crate::render::RemapAt;
use crate::scene::Fault;

/// What the vehicle does about faults, each switchable (for the tests
/// that show what a response is worth, and the sweeps that measure it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Responses {
    /// The χ² consistency gate on every fix, and re-surveying markers
    /// that keep failing it (`localization::gate`).
    pub gate: bool,
    /// Re-solving the thrust allocation for the thrusters the telemetry
    /// says are left.
    pub reallocate: bool,
    /// Feeling for a block after letting it go (`Step::Feel`).
    pub feel: bool,
    /// Holding while the fix is lost or a sensor is found frozen (off:
    /// the vehicle goes on on what it last believed).
    pub hold: bool,
}

impl Default for Responses {
    fn default() -> Self {
        Responses {
            gate: true,
            reallocate: true,
            feel: true,
            hold: true,
        }
    }
}

/// Camera ticks per second by default: the authors localized at about
/// 14 Hz.
pub const CAMERA_RATE: f64 = 14.0;

/// Who commands the vehicle each control tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Driver {
    /// The built-in executor carries out the plan's actions.
    #[default]
    Executor,
    /// The caller commands the vehicle (`Mission::command`); no action is
    /// started, and the mission ends at its time limit.
    Manual,
}

/// How a mission runs.
#[derive(Clone, Debug)]
pub struct MissionConfig {
    pub localization: SourceKind,
    pub noise: ControlNoise,
    pub seed: u64,
    /// Camera ticks per second.
    pub camera_rate: f64,
    /// Seconds from a frame's exposure to its fix reaching the vehicle,
    /// from 0 to one camera period; default one period: the authors'
    /// computer detected and fused a frame in about that time.
    pub camera_latency: Option<f64>,
    /// Size of rendered frames (the camera's intrinsics scaled); default
    /// the camera's own.
    pub frame_size: Option<(u32, u32)>,
    /// Simulated seconds before the mission is called off; default 300 s
    /// plus 300 s an action.
    pub time_limit: Option<f64>,
    /// Where the rendered source's fisheye remap runs.
    pub remap: RemapAt,
    /// Pixels across the rendered camera's cube faces; default about 1.6·f.
    pub face_size: Option<u32>,
    /// Who commands the vehicle.
    pub driver: Driver,
    /// Faults put into the mission besides the scene's own.
    pub faults: Vec<Fault>,
    /// What the vehicle does about them.
    pub responses: Responses,
}

impl MissionConfig {
    pub fn new(localization: SourceKind, noise: ControlNoise, seed: u64) -> MissionConfig {
        MissionConfig {
            localization,
            noise,
            seed,
            camera_rate: CAMERA_RATE,
            camera_latency: None,
            frame_size: None,
            time_limit: None,
            remap: RemapAt::Auto,
            face_size: None,
            driver: Driver::Executor,
            faults: Vec::new(),
            responses: Responses::default(),
        }
    }

    /// The camera latency in force: the one set, checked, or one period.
    pub fn latency(&self) -> Result<f64, Error> {
        match self.camera_latency {
            Some(l) => check_camera_latency(l, self.camera_rate),
            None => Ok(1.0 / self.camera_rate),
        }
    }
}

/// `latency` (s) as a camera at `rate` ticks a second can have it: from 0
/// to one period (a fix arrives before the next frame's).
pub fn check_camera_latency(latency: f64, rate: f64) -> Result<f64, Error> {
    let period = 1.0 / rate;
    if (0.0..=period + 1e-12).contains(&latency) {
        Ok(latency)
    } else {
        Err(Error::value(
            "camera latency",
            latency,
            format!("must lie between 0 and one camera period ({period:.4} s)"),
        ))
    }
}

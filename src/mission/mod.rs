//! Missions: the closed loop of ARCHITECTURE.md run headless, as a
//! `Mission` its caller steps one control tick at a time, drives by hand
//! or runs to the end, with observers watching; the report says per action
//! what happened and overall how the mission went. Sweeps run many missions
//! in parallel over seeds and noise levels.

mod caselog;
mod config;
mod faults;
mod noise;
mod observe;
mod pipeline;
mod record;
mod report;
mod setup;
mod sweep;

pub use caselog::{CaseLines, CaseLog, gather, parse_case_lines, read_case_file};
pub use config::{CAMERA_RATE, Driver, MissionConfig, Responses, check_camera_latency};
pub use faults::{FROZEN_AFTER, FaultRecord, Injector, SensorWatch, ThrusterMonitor, WEAK};
pub use noise::ControlNoise;
pub use observe::{Every, FrameWriter, Observer, Progress};
pub use pipeline::{Command, Event, Mission, Pose, Tick};
pub use record::{Recorded, Recorder, TOPICS, body_frame};
pub use report::{ErrorStats, GateStats, HoverStats, Report, Series, Timing, describe, quantile};
pub use sweep::{
    Case, CaseRecording, CaseResult, LevelResult, Shard, SweepConfig, SweepResult, run_cases,
    summarize, sweep, wilson_interval,
};

use crate::error::Error;
use crate::planning::Plan;
use crate::render::RenderError;
use crate::scene::Scene;

/// Why a mission could not run at all (a failed mission is a report).
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Input(#[from] Error),
}

/// Runs a mission to its end: the plan's actions (or the scene's own plan,
/// or its hover) in the twin. `progress` is called about once a simulated
/// second.
pub fn run(
    scene: &Scene,
    plan: Option<&Plan>,
    config: &MissionConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Report, MissionError> {
    let mut mission = Mission::new(scene, plan, config)?;
    let mut every = Every::new(1.0, |m: &Mission| progress(&Progress::of(m)));
    mission.run_with(&mut [&mut every])
}

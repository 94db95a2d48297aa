//! `tidemark sweep`: missions over seeds and control-noise levels.

use super::mission::load_plan;
use super::{Localization, bar, check_output, flag, load_building_scene, mission_flags, say};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::mission::{CAMERA_RATE, ControlNoise, SweepConfig, check_camera_latency, sweep};

#[derive(Args)]
pub struct SweepArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Noise levels, separated by ';' (each a --control-noise SPEC).
    #[arg(long, default_value = "none;realistic;realistic*2;realistic*4;rough")]
    control_noise: String,
    /// Missions per level (seeds first-seed, first-seed + 1, ...).
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Localization source (as for `run`).
    #[arg(long, value_enum, default_value_t = Localization::Projected)]
    localization: Localization,
    /// Plan file (JSON); default: plan the scene now.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Write the results here: CSV if the name ends in .csv, else JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds from a frame's exposure to its fix (as for `run`).
    #[arg(long, allow_negative_numbers = true)]
    camera_latency: Option<f64>,
}

pub fn run(args: &SweepArgs) -> Result<ExitCode> {
    let scene = load_building_scene(&args.scene)?;
    let levels: Vec<ControlNoise> = args
        .control_noise
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(ControlNoise::parse)
        .collect::<Result<_, _>>()
        .map_err(flag("--control-noise"))?;
    if levels.is_empty() {
        return Err(Error::value("--control-noise", &args.control_noise, "names no level").into());
    }
    if args.seeds == 0 {
        return Err(Error::value("--seeds", 0, "must be at least 1").into());
    }
    if let Some(l) = args.camera_latency {
        check_camera_latency(l, CAMERA_RATE).map_err(flag("--camera-latency"))?;
    }
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    let plan = load_plan(&args.plan, &scene)?;
    let config = SweepConfig {
        levels,
        seeds: args.seeds,
        first_seed: args.first_seed,
        localization: args.localization.into(),
        camera_latency: args.camera_latency,
    };
    let total = config.levels.len() as u64 * config.seeds;
    let bar = bar(total, "missions [{bar:40}] {pos}/{len}, {eta} left");
    let result = sweep(&scene, &plan, &config, &|| bar.inc(1)).map_err(mission_flags)?;
    bar.finish_and_clear();
    say!(
        "{:<28} {:>8} {:>9} {:>17}  {:>8}",
        "control noise",
        "missions",
        "success",
        "95% interval",
        "2 in view"
    );
    for l in &result.levels {
        say!(
            "{:<28} {:>8} {:>8.0}% {:>7.0}% – {:>4.0}%  {:>8.1}%",
            l.noise.name,
            l.missions,
            100.0 * l.success_rate,
            100.0 * l.interval[0],
            100.0 * l.interval[1],
            100.0 * l.mean_two_in_view
        );
    }
    if let Some(out) = &args.out {
        let text = if out.extension().is_some_and(|e| e == "csv") {
            result.to_csv()
        } else {
            result.to_json()
        };
        write_atomic(out, text.as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
}

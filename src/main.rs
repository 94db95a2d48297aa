//! The `tidemark` command line: one module of `cli/` per command; the
//! library computes, these choose what is shown and where.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "tidemark",
    version,
    about = "A digital twin of autonomous underwater assembly with reconfigurable visual fiducials"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The fiducial noise model: calibrate it by simulation, validate it.
    #[command(subcommand)]
    Noise(cli::noise::NoiseCommand),
    /// Plan a scene's structure with Algorithm 3 and check the plan.
    Plan(cli::plan::PlanArgs),
    /// Check any plan file against a scene: certainty step by step.
    Check(cli::plan::CheckArgs),
    /// Render fisheye camera frames of a scene, with ground-truth sidecars.
    Render(cli::render::RenderArgs),
    /// Find markers in images: ids, corners, camera-frame positions and
    /// their predicted covariance.
    Detect(cli::detect::DetectArgs),
    /// Run a mission headless: plan (or load) the scene's actions and carry
    /// them out in the twin, localizing through the camera.
    Run(cli::mission::RunArgs),
    /// Run missions over seeds and control-noise levels in parallel and
    /// print the success rate of each level.
    Sweep(cli::sweep::SweepArgs),
    Plot(cli::plot::PlotArgs),
}

/// A value clap refused, in one line as every other refusal
/// (`error: --remap gpu: must be auto, device or host`), exit 2; help,
/// version and usage errors as clap prints them.
fn refuse(e: clap::Error) -> ExitCode {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    let text = |k: ContextKind| match e.get(k) {
        Some(ContextValue::String(s)) => Some(s.clone()),
        Some(ContextValue::Strings(v)) => Some(match v.as_slice() {
            [] => String::new(),
            [one] => one.clone(),
            [init @ .., last] => format!("{} or {last}", init.join(", ")),
        }),
        _ => None,
    };
    let flag = text(ContextKind::InvalidArg)
        .map(|f| f.split_whitespace().next().unwrap_or("").to_string());
    match (e.kind(), flag, text(ContextKind::InvalidValue)) {
        (ErrorKind::InvalidValue, Some(flag), Some(value)) => {
            let valid = text(ContextKind::ValidValue).unwrap_or_default();
            eprintln!("error: {flag} {value}: must be {valid}");
            ExitCode::from(2)
        }
        _ => e.exit(),
    }
}

fn main() -> ExitCode {
    // Mesa's Vulkan drivers probe Wayland when the instance starts, and
    // libwayland complains on stderr when XDG_RUNTIME_DIR is unset (as on a
    // headless machine). Point it at the temporary folder: the probe then
    // finds no display, quietly.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: nothing else runs yet; no other thread reads the
        // environment.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return refuse(e),
    };
    let result = match &cli.command {
        Command::Noise(command) => cli::noise::run(command).map(|()| ExitCode::SUCCESS),
        Command::Plan(args) => cli::plan::run_plan(args),
        Command::Check(args) => cli::plan::run_check(args),
        Command::Render(args) => cli::render::run(args),
        Command::Detect(args) => cli::detect::run(args),
        Command::Run(args) => cli::mission::run(args),
        Command::Sweep(args) => cli::sweep::run(args),
        Command::Plot(args) => cli::plot::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

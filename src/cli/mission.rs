//! `tidemark run`: one mission headless, with the observers the flags ask
//! for (a progress line, a trace, the camera's frames).

use super::{
    Localization, Remap, bar, check_output, flag, load_building_scene, mission_flags, parse_size,
    say,
};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::mission::{
    ControlNoise, Every, FrameWriter, Mission, MissionConfig, Observer, Progress, Recorder, Report,
};
use tidemark::planning::{Plan, check, plan};
use tidemark::scene::Scene;

#[derive(Args)]
pub struct RunArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Plan file (JSON) to carry out; default: plan the scene now.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Where marker readings come from.
    #[arg(long, value_enum, default_value_t = Localization::Rendered)]
    localization: Localization,
    /// none, realistic, rough, realistic*K, or key=value pairs (thrust,
    /// thrust_add, current, drift, attitude, attitude_bias, depth, pixel),
    /// optionally after a preset: "realistic,current=0.1".
    #[arg(long, default_value = "realistic")]
    control_noise: String,
    /// Seed of the mission's randomness; default: the scene's.
    #[arg(long)]
    seed: Option<u64>,
    /// Write the JSON report here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write every camera frame here as PNG.
    #[arg(long)]
    frames: Option<PathBuf>,
    /// With --frames: only the frames of these actions, by index from 0
    /// as the report and the messages number them: "64" or "62-66".
    #[arg(long, value_name = "A[-B]", requires = "frames")]
    frames_actions: Option<String>,
    /// Record the mission to this MCAP file for Foxglove: camera images
    /// (rendered source), transforms, the 3-D scene, detections, the
    /// mission's numbers and its log. Ctrl-C stops the mission and closes
    /// the recording, flagged as interrupted.
    #[arg(long)]
    record: Option<PathBuf>,
    /// With --record or --live: every N-th camera image (1: all; 0: none).
    /// A rendered frame is about 0.6 MB as PNG, 8–9 MB a simulated second.
    #[arg(long, default_value_t = 1)]
    record_images: u32,
    /// Serve the recording's channels live over the Foxglove WebSocket
    /// protocol while the mission runs, on ADDR (default 127.0.0.1:8765;
    /// port 0: any free port), paced to --speed. Clients only watch. Needs
    /// a build with `--features live`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    live: Option<String>,
    /// With --live: simulated seconds a wall-clock second (1: real time;
    /// 0: as fast as it runs).
    #[arg(
        long,
        default_value_t = 1.0,
        requires = "live",
        allow_negative_numbers = true
    )]
    speed: f64,
    /// Size of rendered frames WxH; default: the camera's.
    #[arg(long)]
    size: Option<String>,
    /// Exit non-zero (1) when the mission fails.
    #[arg(long)]
    require_success: bool,
    /// Call the mission off after this many simulated seconds; default 300
    /// s plus 300 s an action.
    #[arg(long, allow_negative_numbers = true)]
    time_limit: Option<f64>,
    /// Seconds from a frame's exposure to its fix, 0 up to one camera
    /// period; default one period (1/14 s).
    #[arg(long, allow_negative_numbers = true)]
    camera_latency: Option<f64>,
    /// Where the rendered camera's fisheye remap runs (host: about twice
    /// as fast on lavapipe, frames within a grey level).
    #[arg(long, value_enum, default_value_t = Remap::Auto)]
    remap: Remap,
    /// Pixels across the rendered camera's cube faces; default about 1.6·f
    /// (1.25 face texels a pixel at the image's centre). About 2·f (789 for
    /// the default camera) samples the centre pixel for pixel, and costs
    /// 1.35–1.5× the time on lavapipe.
    #[arg(long)]
    face_size: Option<u32>,
    /// Print the vehicle's state once a simulated second to standard
    /// error: the running primitive, goal, belief and truth.
    #[arg(long)]
    trace: bool,
    #[command(flatten)]
    faults: super::FaultArgs,
}

/// The plan file given, or the scene's own plan (none for a hover).
pub fn load_plan(path: &Option<PathBuf>, scene: &Scene) -> Result<Plan> {
    Ok(match path {
        Some(p) => Plan::load(p, scene)?,
        // A hover mission builds nothing.
        None if scene.hover.is_some() => Plan {
            actions: Vec::new(),
            summary: Default::default(),
        },
        None => plan(scene, scene.cluster_radius).map_err(super::as_flag)?,
    })
}

/// `--frames-actions`: "A" or "A-B", within the plan's `n` actions.
fn parse_actions(text: &str, n: usize) -> Result<std::ops::RangeInclusive<usize>, Error> {
    let bad = |reason: String| Error::value("--frames-actions", text, reason);
    let number = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| bad("expected an action number or A-B, e.g. 62-66".into()))
    };
    let (a, b) = match text.split_once('-') {
        Some((a, b)) => (number(a)?, number(b)?),
        None => (number(text)?, number(text)?),
    };
    if n == 0 {
        return Err(bad("the mission has no actions (a hover)".into()));
    }
    if a > b || b >= n {
        return Err(bad(format!(
            "the plan's actions are numbered 0 to {}, the first of the range no later than the last",
            n - 1
        )));
    }
    Ok(a..=b)
}

/// The mission's settings from the flags, each checked.
fn config(args: &RunArgs, scene: &Scene) -> Result<MissionConfig> {
    let noise = ControlNoise::parse(&args.control_noise).map_err(flag("--control-noise"))?;
    let seed = args.seed.unwrap_or(scene.seed);
    let mut config = MissionConfig::new(args.localization.into(), noise, seed);
    if let Some(s) = &args.size {
        config.frame_size = Some(parse_size(s)?);
    }
    if let Some(t) = args.time_limit {
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::value("--time-limit", t, "must be positive").into());
        }
        config.time_limit = Some(t);
    }
    config.camera_latency = args.camera_latency;
    config.latency().map_err(flag("--camera-latency"))?;
    config.remap = args.remap.into();
    config.face_size = args.face_size;
    config.faults = args.faults.faults()?;
    config.responses = args.faults.responses();
    Ok(config)
}

pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let scene = load_building_scene(&args.scene)?;
    let config = config(args, &scene)?;
    if let Some(out) = &args.report {
        check_output(out, "--report")?;
    }
    if let Some(out) = &args.record {
        check_output(out, "--record")?;
    }
    let live = args.live.as_deref().map(live_address).transpose()?;
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        return Err(Error::value("--speed", args.speed, "must be zero or positive").into());
    }
    let plan = if scene.hover.is_some() {
        None
    } else {
        let p = load_plan(&args.plan, &scene)?;
        let c = check(&scene, &p);
        if !c.missing_slots.is_empty() || c.problems.iter().any(|p| p.contains("slot")) {
            eprintln!(
                "warning: the plan does not build the whole structure: {}",
                c.problems.first().map(String::as_str).unwrap_or("")
            );
        }
        Some(p)
    };
    let mut mission = Mission::new(&scene, plan.as_ref(), &config).map_err(mission_flags)?;
    let mut frames = match &args.frames {
        Some(dir) => {
            let only = (args.frames_actions.as_deref())
                .map(|a| parse_actions(a, mission.actions().len()))
                .transpose()?;
            let writer = FrameWriter::new(&mission, dir).map_err(mission_flags)?;
            Some(match only {
                Some(a) => writer.during(a),
                None => writer,
            })
        }
        None => None,
    };
    let mut recorder = match (&args.record, live) {
        (None, None) => None,
        (Some(path), None) => {
            Some(Recorder::create(path, &mission, args.record_images).map_err(flag("--record"))?)
        }
        (file, Some(address)) => Some(live_recorder(
            address,
            file.as_deref(),
            &mission,
            args.record_images,
        )?),
    };
    if recorder.is_some() {
        catch_interrupts();
    }
    let pace = args.live.is_some() && args.speed > 0.0;
    let wall = std::time::Instant::now();
    // Progress on a terminal: actions done of the plan (a hover: seconds
    // held of its length), with the ETA.
    let (total, unit) = match scene.hover {
        Some(h) if mission.actions().is_empty() => (h.ceil() as u64, "s held"),
        _ => (mission.actions().len() as u64, "actions"),
    };
    let progress = bar(
        total,
        &format!("{{bar:30}} {{pos}}/{{len}} {unit}  ETA {{eta}}  {{msg}}"),
    );
    let mut line = Every::new(1.0, |m: &Mission| {
        let p = Progress::of(m);
        progress.set_position(if unit == "actions" {
            p.action as u64
        } else {
            p.time as u64
        });
        progress.set_message(format!(
            "t {:.0} s  {:?}  {} marker(s) in view  C* {:.3}",
            p.time, p.phase, p.markers_in_view, p.certainty
        ));
    });
    let mut trace = Every::new(1.0, trace_line);
    let mut observers: Vec<&mut dyn Observer> = vec![&mut line];
    if args.trace {
        observers.push(&mut trace);
    }
    if let Some(f) = &mut frames {
        observers.push(f);
    }
    if let Some(r) = &mut recorder {
        observers.push(r);
    }
    while !mission.finished() && !INTERRUPTED.load(Ordering::SeqCst) {
        mission.step_with(&mut observers)?;
        if pace {
            let due = std::time::Duration::from_secs_f64(mission.time() / args.speed);
            if let Some(ahead) = due.checked_sub(wall.elapsed()) {
                std::thread::sleep(ahead);
            }
        }
    }
    drop(observers);
    progress.finish_and_clear();
    let recorded = recorder.map(|r| r.finish()).transpose()?;
    if !mission.finished() {
        eprintln!(
            "interrupted at {:.1} s simulated, {} of {} actions done; no report written",
            mission.time(),
            mission.actions_finished(),
            mission.actions().len()
        );
        if let Some(r) = &recorded
            && args.record.is_some()
        {
            eprintln!(
                "recording closed, flagged as interrupted: {} ({} messages)",
                r.path.display(),
                r.messages
            );
        }
        return Ok(ExitCode::from(130));
    }
    let report = mission.report();
    if let Some(out) = &args.report {
        write_atomic(out, report.to_json().as_bytes())?;
    }
    print_report(&report);
    if let Some(r) = &recorded {
        if args.record.is_some() {
            say!(
                "  recorded {} messages ({} images, {:.1} MB) to {}",
                r.messages,
                r.images,
                r.bytes as f64 / 1e6,
                r.path.display()
            );
        } else {
            say!(
                "  served {} messages live ({} images); {} dropped for a writer behind",
                r.messages,
                r.images,
                r.dropped
            );
        }
    }
    if args.require_success && !report.success {
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--live`'s address (refused before the mission starts in a build
/// without the live view).
fn live_address(text: &str) -> Result<std::net::SocketAddr, Error> {
    if !cfg!(feature = "live") {
        return Err(no_live_view(text));
    }
    text.parse().map_err(|_| {
        Error::value(
            "--live",
            text,
            "must be an address IP:PORT (e.g. 127.0.0.1:8765)",
        )
    })
}

/// The recorder of a live view on `addr` (and `file`, if given).
#[cfg(feature = "live")]
fn live_recorder(
    addr: std::net::SocketAddr,
    file: Option<&std::path::Path>,
    mission: &Mission,
    images: u32,
) -> Result<Recorder> {
    let r = Recorder::live(addr, file, mission, images).map_err(flag("--live"))?;
    if let Some(port) = r.live_port() {
        eprintln!(
            "live view on ws://{}:{port}: in Foxglove, Open connection → Foxglove WebSocket",
            addr.ip()
        );
    }
    Ok(r)
}

#[cfg(not(feature = "live"))]
fn live_recorder(
    address: std::net::SocketAddr,
    _file: Option<&std::path::Path>,
    _mission: &Mission,
    _images: u32,
) -> Result<Recorder> {
    Err(no_live_view(address).into())
}

fn no_live_view(address: impl ToString) -> Error {
    Error::value(
        "--live",
        address,
        "this build has no live view: build it with `cargo build --release --features live`",
    )
}

/// Set by SIGINT or SIGTERM while a recording runs: the mission stops at
/// the next tick and the recording is closed, flagged as interrupted.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn interrupted(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

fn catch_interrupts() {
    let handler = interrupted as extern "C" fn(libc::c_int);
    // SAFETY: the handler only stores to an atomic, which is
    // async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as libc::sighandler_t);
    }
}

/// `--trace`: the vehicle's state in one line.
fn trace_line(m: &Mission) {
    let twin = m.twin();
    let nav = m.nav();
    let (p, _) = twin.pose();
    eprintln!(
        "t {:7.2} action {} seen {} {} goal {:?} nav {:?} v {:?} truth {:?} ballast {:.4} held {:?}",
        m.time(),
        m.actions_finished(),
        m.markers_in_view(),
        m.executor().describe_step(),
        m.executor().goal().position.as_slice(),
        nav.position.as_slice(),
        nav.velocity.as_slice(),
        p.as_slice(),
        twin.ballast,
        twin.held_offset()
    );
}

fn print_report(r: &Report) {
    say!(
        "{}: {} ({} localization, control noise {}, seed {})",
        r.scene,
        if r.success { "success" } else { "FAILED" },
        r.localization.name(),
        r.control_noise.name,
        r.seed
    );
    if let Some(f) = &r.failure {
        say!("  why: {f}");
    }
    let moved = if r.block_moves > 0 {
        format!(" ({} moved from where they stood)", r.block_moves)
    } else {
        String::new()
    };
    say!(
        "  actions {}/{} done; blocks seated {}/{}{moved}; marker moves {}",
        r.actions_done,
        r.actions_planned,
        r.blocks_seated,
        r.blocks_planned,
        r.marker_moves
    );
    if r.retries > 0 {
        say!(
            "  retries {} ({:.0} s): {}",
            r.retries,
            r.retry_time,
            r.actions
                .iter()
                .flat_map(|a| a.retries.iter().map(move |t| (a.index, t)))
                .map(|(i, t)| format!("action {i} at {:.0} s, {}", t.time, t.reason))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    say!(
        "  camera ticks {}: two or more markers in view {:.1}% (used {:.1}%), no fix {:.1}%",
        r.camera_ticks,
        100.0 * r.two_in_view,
        100.0 * r.two_used,
        100.0 * r.no_fix
    );
    let e = &r.localization_error;
    say!(
        "  localization error: mean {:.1} mm, 95th percentile {:.1} mm, max {:.1} mm (horizontal mean {:.1} mm)",
        1e3 * e.mean,
        1e3 * e.p95,
        1e3 * e.max,
        1e3 * e.horizontal_mean
    );
    if let Some(h) = &r.hover {
        // Millimetres to the micrometre: the spreads are tenths of one.
        let mm = |s: [f64; 3]| {
            format!(
                "x {:.3} mm, y {:.3} mm, z {:.3} mm",
                1e3 * s[0],
                1e3 * s[1],
                1e3 * s[2]
            )
        };
        say!("  hover {:.0} s, position std about the truth:", h.seconds);
        say!(
            "    one marker: {} ({} readings)",
            mm(h.one_marker_std),
            h.one_marker_samples
        );
        say!(
            "    fused two:  {} ({} estimates)",
            mm(h.fused_std),
            h.fused_samples
        );
        let gain = |k: usize| h.one_marker_std[k] / h.fused_std[k];
        if h.one_marker_samples > 0 && h.fused_samples > 0 && (0..2).all(|k| h.fused_std[k] > 0.0) {
            say!("    one over fused: x {:.2}x, y {:.2}x", gain(0), gain(1));
        }
    }
    say!(
        "  simulated {:.1} s in {:.1} s wall: {:.1}x real time",
        r.simulated_time,
        r.timing.wall_time,
        r.timing.real_time_factor
    );
}

//! The `tidemark` command line.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tidemark::camera::{default_camera, load_camera};
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, MissionConfig, SweepConfig, sweep};
use tidemark::planning::{Check, Plan, check, plan};
use tidemark::scene::Scene;
use tidemark::uncertainty::{
    CalibrationConfig, NoiseModel, Validation, calibrate, eigenvector_svg, validate,
};

/// `println!` for results: when standard output is a pipe its reader has
/// closed (`tidemark plan … | head`), the program stops quietly with the
/// status a shell gives a process that SIGPIPE ended (141), as other
/// command-line tools do, instead of panicking. Files it was asked for are
/// already written by then.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*)
            && e.kind() == std::io::ErrorKind::BrokenPipe
        {
            std::process::exit(141);
        }
    }};
}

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
    Noise(NoiseCommand),
    /// Plan a scene's structure with Algorithm 3 and check the plan.
    Plan(PlanArgs),
    /// Check any plan file against a scene: certainty step by step.
    Check(CheckArgs),
    /// Render fisheye camera frames of a scene, with ground-truth sidecars.
    Render(RenderArgs),
    /// Find markers in images: ids, corners, camera-frame positions and
    /// their predicted covariance.
    Detect(DetectArgs),
    /// Run a mission headless: plan (or load) the scene's actions and carry
    /// them out in the twin, localizing through the camera.
    Run(RunArgs),
    /// Run missions over seeds and control-noise levels in parallel and
    /// print the success rate of each level.
    Sweep(SweepArgs),
}

#[derive(Args)]
struct RunArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Plan file (JSON) to carry out; default: plan the scene now.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Where marker readings come from: rendered (frames through the
    /// detector), projected (analytic corners with pixel noise) or oracle
    /// (ground truth, for debugging).
    #[arg(long, default_value = "rendered")]
    localization: String,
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
    /// Where the rendered camera's fisheye remap runs: auto (the host on a
    /// CPU device such as lavapipe, the shader on a GPU), device (the
    /// shader) or host (the CPU's cores: about twice as fast on lavapipe,
    /// frames within a grey level).
    #[arg(long, default_value = "auto")]
    remap: String,
    /// Pixels across the rendered camera's cube faces; default about 1.6·f
    /// (1.25 face texels a pixel at the image's centre). About 2·f (789 for
    /// the default camera) samples the centre pixel for pixel, and costs
    /// 1.35–1.5× the time on lavapipe.
    #[arg(long)]
    face_size: Option<u32>,
}

#[derive(Args)]
struct SweepArgs {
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
    /// Localization source (as for `run`); default projected.
    #[arg(long, default_value = "projected")]
    localization: String,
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

#[derive(Args)]
struct DetectArgs {
    /// Mono or colour images (PNG).
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Camera calibration (OpenCV, ROS or Kalibr YAML); default: the bundled
    /// Blackfly S with the Senko fisheye.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Marker family: aruco-original or apriltag-36h11.
    #[arg(long, default_value = "aruco-original")]
    family: String,
    /// Side of the markers between the outer corners of the black border, m.
    #[arg(long, default_value_t = 0.1143, allow_negative_numbers = true)]
    marker_size: f64,
    /// Print one JSON object per image instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RenderArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Folder for the frames (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Number of frames (default 14: one second at 14 fps).
    #[arg(long, conflicts_with = "duration")]
    frames: Option<u64>,
    /// Seconds of flight to render at --fps.
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Frames per second (the authors' localization ran at about 14 Hz).
    #[arg(long, default_value_t = 14.0, allow_negative_numbers = true)]
    fps: f64,
    /// Output size WxH; default: the camera's (its intrinsics are scaled).
    #[arg(long)]
    size: Option<String>,
    /// Seed of the sensor noise; default: the scene's.
    #[arg(long)]
    seed: Option<u64>,
    /// RGB frames for viewing instead of the mono sensor's.
    #[arg(long)]
    rgb: bool,
    /// No sensor noise.
    #[arg(long)]
    no_noise: bool,
    /// Caustics on the floor and tops, of this strength (e.g. 0.6).
    #[arg(long, allow_negative_numbers = true)]
    caustics: Option<f64>,
    /// Samples a pixel in the fisheye remap: 4 (a 2×2 grid, antialiased) or
    /// 1 (with the remap on the host, as on lavapipe, not measurably faster:
    /// the 2×2 already takes one sample where a pixel spans few texels).
    #[arg(long, default_value_t = 4)]
    samples: u32,
    /// Seat the first N blocks of the structure before flying.
    #[arg(long, default_value_t = 0)]
    placed: usize,
    /// Where the fisheye remap runs: auto, device (the shader) or host (as
    /// for `run`).
    #[arg(long, default_value = "auto")]
    remap: String,
    /// Pixels across the cube faces (as for `run`); default about 1.6·f.
    #[arg(long)]
    face_size: Option<u32>,
    /// Also encode the frames to DIR/video.mp4 (needs ffmpeg).
    #[arg(long)]
    mp4: bool,
}

#[derive(Args)]
struct PlanArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Cluster radius r, m; default: the scene's.
    #[arg(long, allow_negative_numbers = true)]
    radius: Option<f64>,
    /// Write the plan as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Plan at each of these radii and print the paper's Table I.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    sweep_radius: Vec<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct CheckArgs {
    /// Scene file (RON).
    scene: PathBuf,
    /// Plan file (JSON).
    plan: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum NoiseCommand {
    /// Simulate marker readings over the paper's grid of relative positions
    /// and fit the largest-eigenvalue predictor; writes the model as JSON.
    Calibrate(CalibrateArgs),
    /// Check a model on the held-out positions against fresh simulations.
    Validate(ValidateArgs),
}

#[derive(Args)]
struct CalibrateArgs {
    /// Calibration file (OpenCV, ROS camera_info or Kalibr YAML); default:
    /// the bundled Blackfly S + Senko fisheye.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Marker side in metres, between the outer corners of the black border.
    #[arg(long, default_value_t = 0.1143, allow_negative_numbers = true)]
    marker_size: f64,
    /// Corner noise, pixels (standard deviation per coordinate).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pixel_noise: f64,
    /// Noisy draws per relative position.
    #[arg(long, default_value_t = 500)]
    samples: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Upper bound of the two small eigenvalues, m².
    #[arg(long, default_value_t = 1e-4, allow_negative_numbers = true)]
    lambda_i: f64,
    /// Acceptance radius of the foundation, m.
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    alpha: f64,
    /// Nearest depth of the grids, m (the paper's setting: 0.25; the
    /// shipped model: 0.15).
    #[arg(long, default_value_t = 0.25, allow_negative_numbers = true)]
    near: f64,
    /// Where to write the model (JSON).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct ValidateArgs {
    /// Model file; default: the bundled assets/noise_model.json.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Draws per held-out position; default: the model's own.
    #[arg(long)]
    samples: Option<usize>,
    /// Seed of the held-out draws; default: the model's own (which
    /// reproduces the figures recorded at calibration).
    #[arg(long)]
    seed: Option<u64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Also draw the paper's Fig. 3(b) to this SVG file.
    #[arg(long)]
    plot: Option<PathBuf>,
}

fn progress(total: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} positions, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn run_calibrate(args: &CalibrateArgs) -> Result<()> {
    let camera = match &args.camera {
        Some(path) => load_camera(path)?,
        None => default_camera(),
    };
    let mut config = CalibrationConfig::paper(camera).with_near(args.near)?;
    config.marker_size = args.marker_size;
    config.pixel_noise = args.pixel_noise;
    config.samples = args.samples;
    config.seed = args.seed;
    config.lambda_i = args.lambda_i;
    config.alpha = args.alpha;
    check_output(&args.out, "--out")?;
    let bar = progress(
        (config.training.len() + config.test.len()) as u64,
        "calibrating",
    );
    let model = calibrate(&config, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    write_atomic(&args.out, model.to_json().as_bytes())?;
    print_validation(
        &model,
        &model.validation,
        args.out.to_string_lossy().as_ref(),
    );
    Ok(())
}

/// Refuses an output path whose folder does not exist before any work.
fn check_output(path: &Path, flag: &str) -> Result<(), Error> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(Error::value(
            flag,
            path.display(),
            "its folder does not exist",
        ));
    }
    if path.is_dir() {
        return Err(Error::value(
            flag,
            path.display(),
            "is a folder, not a file",
        ));
    }
    Ok(())
}

fn run_validate(args: &ValidateArgs) -> Result<()> {
    let (model, name) = match &args.model {
        Some(path) => (NoiseModel::load(path)?, path.to_string_lossy().into_owned()),
        None => (
            NoiseModel::default_model(),
            "assets/noise_model.json (bundled)".to_string(),
        ),
    };
    if let Some(plot) = &args.plot {
        check_output(plot, "--plot")?;
        if plot.extension().and_then(|e| e.to_str()) != Some("svg") {
            return Err(
                Error::value("--plot", plot.display(), "only .svg output is supported").into(),
            );
        }
    }
    let samples = args.samples.unwrap_or(model.samples);
    let seed = args.seed.unwrap_or(model.seed);
    let bar = progress(model.test.len() as u64, "validating");
    let (validation, cases) = validate(&model, samples, seed, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    if let Some(plot) = &args.plot {
        write_atomic(plot, eigenvector_svg(&cases).as_bytes())?;
    }
    if args.json {
        say!(
            "{}",
            serde_json::to_string_pretty(&validation).context("serializing the validation")?
        );
    } else {
        print_validation(&model, &validation, &name);
    }
    Ok(())
}

fn print_check(scene: &Scene, radius: Option<f64>, c: &Check) {
    say!(
        "scene            {} ({}): {} slots in {} layers, {} markers",
        scene.name,
        scene.file.display(),
        scene.slots.len(),
        scene.layer_count(),
        scene.markers.len()
    );
    let r = radius
        .map(|r| format!("radius {r} m: "))
        .unwrap_or_default();
    say!(
        "plan             {r}{} steps ({} blocks, {} marker moves)",
        c.actions,
        c.blocks,
        c.marker_moves
    );
    say!(
        "predicted        P(success) {:.4}; two markers in view at {:.1}% of steps",
        c.p_success,
        100.0 * c.two_in_view
    );
    if c.marker_moves > 0 {
        let first = c
            .blind_crossings
            .first()
            .map(|a| format!(" (first blind: action {a})"))
            .unwrap_or_default();
        say!(
            "crossings        {} of {} marker moves fly with two markers in view past the plate{first}",
            c.crossings,
            c.marker_moves
        );
    }
    if let Some(w) = c.worst.map(|i| &c.steps[i]) {
        say!(
            "worst step       action {} ({:?} at ({}, {}, {})): C* {:.4} with {} marker(s) in view",
            w.action,
            w.kind,
            w.cell[0],
            w.cell[1],
            w.cell[2],
            w.certainty,
            w.visible.len()
        );
    }
    if c.feasible() {
        say!("feasible         yes");
    } else {
        say!("feasible         no: {} problem(s)", c.problems.len());
        for p in c.problems.iter().take(10) {
            say!("                 {p}");
        }
        if c.problems.len() > 10 {
            say!("                 … and {} more", c.problems.len() - 10);
        }
    }
}

#[derive(serde::Serialize)]
struct CheckReport<'a> {
    scene: &'a str,
    radius: Option<f64>,
    steps: usize,
    blocks: usize,
    marker_moves: usize,
    p_success: f64,
    two_in_view: f64,
    /// Marker moves flown with two markers in view past the plate, and the
    /// actions of the others.
    crossings: usize,
    blind_crossings: &'a [usize],
    worst_step: Option<&'a tidemark::planning::StepCheck>,
    feasible: bool,
    problems: &'a [String],
    /// Every checked step (`check --json` only): pose, markers in view, C*.
    #[serde(skip_serializing_if = "Option::is_none")]
    step_checks: Option<&'a [tidemark::planning::StepCheck]>,
}

fn report<'a>(scene: &'a Scene, radius: Option<f64>, c: &'a Check) -> CheckReport<'a> {
    CheckReport {
        scene: &scene.name,
        radius,
        steps: c.actions,
        blocks: c.blocks,
        marker_moves: c.marker_moves,
        p_success: c.p_success,
        two_in_view: c.two_in_view,
        crossings: c.crossings,
        blind_crossings: &c.blind_crossings,
        worst_step: c.worst.map(|i| &c.steps[i]),
        feasible: c.feasible(),
        problems: &c.problems,
        step_checks: None,
    }
}

fn run_plan(args: &PlanArgs) -> Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    if !args.sweep_radius.is_empty() {
        let mut rows = Vec::new();
        for &r in &args.sweep_radius {
            let row = match plan(&scene, r) {
                Ok(p) => {
                    let c = check(&scene, &p);
                    serde_json::json!({"radius": r, "p_success": c.p_success, "steps": c.actions, "marker_moves": c.marker_moves, "feasible": c.feasible(), "problem": c.problems.first()})
                }
                Err(e) => {
                    serde_json::json!({"radius": r, "p_success": 0.0, "steps": null, "feasible": false, "problem": e.to_string()})
                }
            };
            rows.push(row);
        }
        if args.json {
            say!("{}", serde_json::to_string_pretty(&rows)?);
        } else {
            say!("{:>8}  {:>14}  {:>8}  note", "r", "P(success)", "# steps");
            for row in &rows {
                let steps = row["steps"]
                    .as_u64()
                    .map(|s| s.to_string())
                    .unwrap_or_else(|| "-".into());
                let note = row["problem"].as_str().unwrap_or("");
                say!(
                    "{:>8}  {:>14.4}  {:>8}  {}",
                    row["radius"],
                    row["p_success"].as_f64().unwrap_or(0.0),
                    steps,
                    note
                );
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    let radius = args.radius.unwrap_or(scene.cluster_radius);
    let p = plan(&scene, radius)?;
    let c = check(&scene, &p);
    if let Some(out) = &args.out {
        write_atomic(out, p.to_json().as_bytes())?;
    }
    if args.json {
        say!(
            "{}",
            serde_json::to_string_pretty(&report(&scene, Some(radius), &c))?
        );
    } else {
        print_check(&scene, Some(radius), &c);
    }
    Ok(ExitCode::SUCCESS)
}

fn run_check(args: &CheckArgs) -> Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    let p = Plan::load(&args.plan, &scene)?;
    let c = check(&scene, &p);
    if args.json {
        let full = CheckReport {
            step_checks: Some(&c.steps),
            ..report(&scene, None, &c)
        };
        say!("{}", serde_json::to_string_pretty(&full)?);
    } else {
        print_check(&scene, None, &c);
    }
    Ok(if c.feasible() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn print_validation(model: &NoiseModel, v: &Validation, name: &str) {
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    say!("noise model      {name}");
    say!(
        "                 camera {}x{} fx {:.2}, marker {} m, pixel noise {} px, λ_i {:e} m², α {} m",
        model.camera.width,
        model.camera.height,
        model.camera.fx,
        model.marker_size,
        model.pixel_noise,
        model.lambda_i,
        model.alpha
    );
    say!(
        "held-out cases   {} × {} draws (seed {})",
        v.cases,
        v.samples,
        v.seed
    );
    say!(
        "conservative     {} of cases have C*(predicted) ≤ C*(measured)   (paper: 98.3%)",
        pct(v.conservative_fraction)
    );
    say!(
        "largest shortfall {:.2} points of C* where not                    (paper: at most 3.4%)",
        100.0 * v.max_shortfall
    );
    say!(
        "λ* ratio         predicted / measured: median {:.3}, 95th percentile {:.3}",
        v.median_lambda_ratio,
        v.p95_lambda_ratio
    );
    say!(
        "eigenvector      angle to r: median {:.2}°, 95th percentile {:.2}°   (paper: within 4° on hardware)",
        v.median_eigvec_angle_deg,
        v.p95_eigvec_angle_deg
    );
    say!(
        "eigenvalues      measured λ1/λ2: median {:.1}                      (paper: about an order of magnitude)",
        v.median_eigenvalue_ratio
    );
    say!(
        "λ_i bound        {} of cases have measured λ2 ≤ λ_i; the largest λ2 is {:.2e} m²",
        pct(v.lambda_i_bound_fraction),
        v.max_second_eigenvalue
    );
    say!(
        "exact sphere     {} of cases have C*(predicted) ≤ P(inside α | measured Σ), median margin {:.3}",
        pct(v.exact_conservative_fraction),
        v.median_exact_margin
    );
    let w = &v.two_worst;
    say!(
        "two worst fused  predicted C* {} vs measured {}                 (paper: 59% vs 99%)",
        pct(w.predicted_fused_certainty),
        pct(w.measured_fused_certainty)
    );
}

fn parse_family(name: &str) -> Result<tidemark::scene::Family, Error> {
    use tidemark::scene::Family;
    match name {
        "aruco-original" => Ok(Family::ArucoOriginal),
        "apriltag-36h11" => Ok(Family::AprilTag36h11),
        _ => Err(Error::value(
            "--family",
            name,
            "unknown family; known: aruco-original, apriltag-36h11",
        )),
    }
}

fn run_detect(args: &DetectArgs) -> Result<ExitCode> {
    use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
    use tidemark::uncertainty::predict_covariance;
    let family = parse_family(&args.family)?;
    if !(args.marker_size.is_finite() && args.marker_size > 0.0) {
        return Err(Error::value("--marker-size", args.marker_size, "must be positive").into());
    }
    let camera = match &args.camera {
        Some(path) => load_camera(path)?,
        None => default_camera(),
    };
    let model = NoiseModel::default_model();
    // The model was calibrated for its own marker size; others by similarity.
    let noise = tidemark::uncertainty::ScaledNoise {
        model: &model,
        scale: args.marker_size / model.marker_size,
    };
    let detector = Detector::new(Dictionary::of(family), DetectorConfig::default());
    // Every image is read and searched before anything is printed.
    let mut reports = Vec::new();
    for path in &args.images {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let img = image::load_from_memory(&bytes)
            .map_err(|e| Error::io(path, format!("not a readable image: {e}")))?
            .to_luma8();
        if (img.width(), img.height()) != (camera.width, camera.height) {
            return Err(Error::io(
                path,
                format!(
                    "the image is {}x{} but the camera is calibrated for {}x{}",
                    img.width(),
                    img.height(),
                    camera.width,
                    camera.height
                ),
            )
            .into());
        }
        let gray = Gray {
            width: img.width(),
            height: img.height(),
            pixels: img.as_raw(),
        };
        let mut found = Vec::new();
        for d in detector.detect(&gray, Some(&camera)) {
            let pose = d
                .pose(&camera, args.marker_size)
                .map(|pose| pose.translation);
            let sigma = pose.map(|r| predict_covariance(&r, &noise, noise.lambda_i()));
            found.push(serde_json::json!({
                "family": args.family,
                "id": d.id,
                "corners": d.corners.map(|c| [c.x, c.y]),
                "hamming": d.hamming,
                "margin": d.margin,
                "position": pose.map(|p| [p.x, p.y, p.z]),
                "covariance": sigma.map(|s| {
                    [0, 1, 2].map(|i| [s[(i, 0)], s[(i, 1)], s[(i, 2)]])
                }),
            }));
        }
        reports.push(serde_json::json!({
            "image": path.display().to_string(),
            "detections": found,
        }));
    }
    for r in &reports {
        if args.json {
            say!("{r}");
            continue;
        }
        let list = r["detections"].as_array().map(Vec::as_slice).unwrap_or(&[]);
        say!(
            "{}: {} marker(s)",
            r["image"].as_str().unwrap_or(""),
            list.len()
        );
        for d in list {
            let c = &d["corners"];
            let p = &d["position"];
            let pos = if p.is_null() {
                "no pose".to_string()
            } else {
                format!(
                    "at ({:.4}, {:.4}, {:.4}) m",
                    p[0].as_f64().unwrap_or(0.0),
                    p[1].as_f64().unwrap_or(0.0),
                    p[2].as_f64().unwrap_or(0.0)
                )
            };
            let sd = if d["covariance"].is_null() {
                String::new()
            } else {
                let s = &d["covariance"];
                format!(
                    ", σ diag ({:.2e}, {:.2e}, {:.2e}) m²",
                    s[0][0].as_f64().unwrap_or(0.0),
                    s[1][1].as_f64().unwrap_or(0.0),
                    s[2][2].as_f64().unwrap_or(0.0)
                )
            };
            say!(
                "  id {} corners ({:.2}, {:.2}) ({:.2}, {:.2}) ({:.2}, {:.2}) ({:.2}, {:.2}) {pos}{sd}",
                d["id"],
                c[0][0].as_f64().unwrap_or(0.0),
                c[0][1].as_f64().unwrap_or(0.0),
                c[1][0].as_f64().unwrap_or(0.0),
                c[1][1].as_f64().unwrap_or(0.0),
                c[2][0].as_f64().unwrap_or(0.0),
                c[2][1].as_f64().unwrap_or(0.0),
                c[3][0].as_f64().unwrap_or(0.0),
                c[3][1].as_f64().unwrap_or(0.0),
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Parses `WxH`.
fn parse_size(text: &str) -> Result<(u32, u32), Error> {
    let bad = |reason: &str| Error::value("--size", text, reason);
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| bad("expected WIDTHxHEIGHT, e.g. 1440x1080"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| bad("the width is not a whole number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| bad("the height is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err(bad("a frame needs at least one pixel each way"));
    }
    Ok((w, h))
}

/// Files written by this run, removed again if it fails.
struct Written(Vec<PathBuf>);

impl Written {
    fn write(&mut self, path: PathBuf, bytes: &[u8]) -> Result<(), Error> {
        write_atomic(&path, bytes)?;
        self.0.push(path);
        Ok(())
    }

    fn discard(&mut self) {
        for p in self.0.drain(..) {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn run_render(args: &RenderArgs) -> Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(Error::value("--fps", args.fps, "must be positive").into());
    }
    let frames = match (args.frames, args.duration) {
        (Some(n), _) => n,
        (None, Some(d)) if d.is_finite() && d > 0.0 => (d * args.fps).round().max(1.0) as u64,
        (None, Some(d)) => return Err(Error::value("--duration", d, "must be positive").into()),
        (None, None) => 14,
    };
    if frames == 0 {
        return Err(Error::value("--frames", 0, "must be at least 1").into());
    }
    let (width, height) = match &args.size {
        Some(s) => parse_size(s)?,
        None => (scene.camera.width, scene.camera.height),
    };
    if !matches!(args.samples, 1 | 4) {
        return Err(Error::value("--samples", args.samples, "must be 1 or 4").into());
    }
    if let Some(c) = args.caustics
        && !(c.is_finite() && c >= 0.0)
    {
        return Err(Error::value("--caustics", c, "must be zero or positive").into());
    }
    // The output folder must exist and take files before anything renders;
    // if this run made it and then fails, it goes again.
    let created = !args.out.exists();
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let result = render_frames(args, &scene, frames, width, height);
    if result.is_err() && created {
        let _ = std::fs::remove_dir(&args.out);
    }
    result
}

fn render_frames(
    args: &RenderArgs,
    scene: &Scene,
    frames: u64,
    width: u32,
    height: u32,
) -> Result<ExitCode> {
    use tidemark::render::{Gpu, RenderSettings, Renderer, SensorNoise, Survey, frame_truth};
    let probe = args
        .out
        .join(format!(".tidemark-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .map_err(|e| Error::io(&args.out, format!("cannot write here: {e}")))?;
    let _ = std::fs::remove_file(&probe);

    let gpu = Gpu::new()?;
    let mut settings = RenderSettings::for_camera(&scene.camera);
    settings.width = width;
    settings.height = height;
    settings.mono = !args.rgb;
    settings.seed = args.seed.unwrap_or(scene.seed);
    settings.supersample = args.samples;
    settings.altitude = scene.altitude;
    settings.remap = remap_at(&args.remap)?;
    settings.face_size = args.face_size;
    if args.no_noise {
        settings.noise = SensorNoise::none();
    }
    if let Some(c) = args.caustics {
        settings.water.caustics = c;
    }
    let mut survey = Survey::new(scene, args.placed);
    let capacity = survey.twin.bodies().len();
    let mut renderer = Renderer::new(
        gpu,
        &scene.camera,
        settings,
        &survey.twin,
        survey.markers.clone(),
        capacity,
    )?;
    eprintln!(
        "rendering {frames} frame(s) of {width}x{height} on {} ({} cube faces of {} px)",
        renderer.gpu().describe(),
        renderer.faces_drawn(),
        renderer.face_size()
    );
    let bar = ProgressBar::new(frames);
    bar.set_style(
        ProgressStyle::with_template("rendering [{bar:40}] {pos}/{len} frames, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut written = Written(Vec::new());
    let result = (|| -> Result<()> {
        for n in 0..frames {
            let t = n as f64 / args.fps;
            let (p, q) = survey.advance_to(t);
            let frame = renderer.render(&survey.twin, &p, &q, n, t)?;
            let truth = frame_truth(
                &survey.twin,
                renderer.markers(),
                renderer.camera(),
                &p,
                &q,
                n,
                t,
            );
            let json = serde_json::to_string_pretty(&truth).context("sidecar")?;
            written.write(args.out.join(format!("frame_{n:06}.png")), &frame.png())?;
            written.write(args.out.join(format!("frame_{n:06}.json")), json.as_bytes())?;
            bar.inc(1);
        }
        Ok(())
    })();
    bar.finish_and_clear();
    if let Err(e) = result {
        written.discard();
        return Err(e);
    }
    say!(
        "wrote {frames} frame(s) and sidecars to {}",
        args.out.display()
    );
    if args.mp4 {
        encode_mp4(&args.out, args.fps);
    }
    Ok(ExitCode::SUCCESS)
}

/// Encodes DIR/frame_%06d.png to DIR/video.mp4 with ffmpeg, if there is one.
fn encode_mp4(dir: &Path, fps: f64) {
    let found = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        eprintln!(
            "ffmpeg not found: no MP4 written; the PNG frames are kept in {}",
            dir.display()
        );
        return;
    }
    let tmp = dir.join(".video.tmp.mp4");
    let status = std::process::Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-framerate"])
        .arg(format!("{fps}"))
        .arg("-i")
        .arg(dir.join("frame_%06d.png"))
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p"])
        .arg(&tmp)
        .status();
    match status {
        Ok(s) if s.success() && std::fs::rename(&tmp, dir.join("video.mp4")).is_ok() => {
            say!("wrote {}", dir.join("video.mp4").display())
        }
        _ => {
            let _ = std::fs::remove_file(&tmp);
            eprintln!("ffmpeg failed: no MP4 written; the PNG frames are kept");
        }
    }
}

fn parse_source(text: &str) -> Result<SourceKind, Error> {
    SourceKind::parse(text).ok_or_else(|| {
        Error::value(
            "--localization",
            text,
            "must be rendered, projected or oracle",
        )
    })
}

fn load_plan(path: &Option<PathBuf>, scene: &Scene) -> Result<Plan> {
    Ok(match path {
        Some(p) => Plan::load(p, scene)?,
        // A hover mission builds nothing.
        None if scene.hover.is_some() => Plan {
            actions: Vec::new(),
            summary: Default::default(),
        },
        None => plan(scene, scene.cluster_radius)?,
    })
}

/// `--remap`: auto, device or host.
fn remap_at(value: &str) -> Result<tidemark::render::RemapAt> {
    tidemark::render::RemapAt::parse(value)
        .ok_or_else(|| Error::value("--remap", value, "must be auto, device or host").into())
}

/// `--camera-latency`, checked: from 0 to one camera period at `rate`.
fn camera_latency(value: Option<f64>, rate: f64) -> Result<Option<f64>> {
    Ok(value
        .map(|l| tidemark::mission::check_camera_latency("--camera-latency", l, rate))
        .transpose()?)
}

fn run_mission(args: &RunArgs) -> Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    let source = parse_source(&args.localization)?;
    let noise = ControlNoise::parse(&args.control_noise)?;
    if let Some(out) = &args.report {
        check_output(out, "--report")?;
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
    let mut config = MissionConfig::new(source, noise, args.seed.unwrap_or(scene.seed));
    config.frames = args.frames.clone();
    if let Some(s) = &args.size {
        config.frame_size = Some(parse_size(s)?);
    }
    if let Some(t) = args.time_limit {
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::value("--time-limit", t, "must be positive").into());
        }
        config.time_limit = Some(t);
    }
    config.camera_latency = camera_latency(args.camera_latency, config.camera_rate)?;
    config.remap = remap_at(&args.remap)?;
    config.face_size = args.face_size;
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::new_spinner();
        b.set_style(ProgressStyle::with_template("{spinner} {msg}").expect("valid template"));
        Some(b)
    } else {
        None
    };
    let report = tidemark::mission::run(&scene, plan.as_ref(), &config, &mut |p| {
        if let Some(b) = &bar {
            b.set_message(format!(
                "t {:>6.0} s  action {}/{}  {:?}  {} marker(s) in view  C* {:.3}",
                p.time, p.action, p.actions, p.phase, p.markers_in_view, p.certainty
            ));
            b.tick();
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(out) = &args.report {
        write_atomic(out, report.to_json().as_bytes())?;
    }
    print_report(&report);
    if args.require_success && !report.success {
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

fn print_report(r: &tidemark::mission::Report) {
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
    say!(
        "  actions {}/{} done; blocks seated {}/{}; marker moves {}",
        r.actions_done,
        r.actions_planned,
        r.blocks_seated,
        r.blocks_planned,
        r.marker_moves
    );
    say!(
        "  camera ticks {}: two or more markers in view {:.1}%, no fix {:.1}%",
        r.camera_ticks,
        100.0 * r.two_in_view,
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
        let cm = |s: [f64; 3]| {
            format!(
                "x {:.2} cm, y {:.2} cm, z {:.2} cm",
                100.0 * s[0],
                100.0 * s[1],
                100.0 * s[2]
            )
        };
        say!("  hover {:.0} s, position std about the truth:", h.seconds);
        say!(
            "    one marker: {} ({} readings)",
            cm(h.one_marker_std),
            h.one_marker_samples
        );
        say!(
            "    fused two:  {} ({} estimates)",
            cm(h.fused_std),
            h.fused_samples
        );
    }
    say!(
        "  simulated {:.1} s in {:.1} s wall: {:.1}x real time",
        r.simulated_time,
        r.timing.wall_time,
        r.timing.real_time_factor
    );
}

fn run_sweep(args: &SweepArgs) -> Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    let source = parse_source(&args.localization)?;
    let levels: Vec<ControlNoise> = args
        .control_noise
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(ControlNoise::parse)
        .collect::<Result<_, _>>()?;
    if levels.is_empty() {
        return Err(Error::value("--control-noise", &args.control_noise, "names no level").into());
    }
    if args.seeds == 0 {
        return Err(Error::value("--seeds", 0, "must be at least 1").into());
    }
    if let Some(out) = &args.out {
        check_output(out, "--out")?;
    }
    let plan = load_plan(&args.plan, &scene)?;
    let config = SweepConfig {
        levels,
        seeds: args.seeds,
        first_seed: args.first_seed,
        localization: source,
        camera_latency: camera_latency(args.camera_latency, tidemark::mission::CAMERA_RATE)?,
    };
    let total = config.levels.len() as u64 * config.seeds;
    let bar = ProgressBar::new(total);
    if std::io::stderr().is_terminal() {
        bar.set_style(
            ProgressStyle::with_template("missions [{bar:40}] {pos}/{len}, {eta} left")
                .expect("valid template")
                .progress_chars("=> "),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let result = sweep(&scene, &plan, &config, &|| bar.inc(1))?;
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
            let mut t = String::from(
                "control_noise,missions,successes,success_rate,ci_low,ci_high,mean_blocks_seated,mean_two_in_view,mean_localization_error\n",
            );
            for l in &result.levels {
                t += &format!(
                    "\"{}\",{},{},{},{},{},{},{},{}\n",
                    l.noise.name,
                    l.missions,
                    l.successes,
                    l.success_rate,
                    l.interval[0],
                    l.interval[1],
                    l.mean_blocks_seated,
                    l.mean_two_in_view,
                    l.mean_localization_error
                );
            }
            t
        } else {
            serde_json::to_string_pretty(&result)? + "\n"
        };
        write_atomic(out, text.as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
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
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Noise(NoiseCommand::Calibrate(args)) => {
            run_calibrate(args).map(|()| ExitCode::SUCCESS)
        }
        Command::Noise(NoiseCommand::Validate(args)) => {
            run_validate(args).map(|()| ExitCode::SUCCESS)
        }
        Command::Plan(args) => run_plan(args),
        Command::Check(args) => run_check(args),
        Command::Render(args) => run_render(args),
        Command::Detect(args) => run_detect(args),
        Command::Run(args) => run_mission(args),
        Command::Sweep(args) => run_sweep(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

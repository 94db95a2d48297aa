//! `tidemark render`: fisheye frames of a scene with ground-truth sidecars.

use super::{Remap, as_flag, bar, check_output, flag, parse_size, render_flags, say};
use anyhow::{Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tidemark::error::Error;
use tidemark::io::write_atomic;
use tidemark::mission::Recorder;
use tidemark::render::{Footage, FootageOptions, Gpu, frame_stem};
use tidemark::scene::Scene;

#[derive(Args)]
pub struct RenderArgs {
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
    #[arg(long, value_enum, default_value_t = Remap::Auto)]
    remap: Remap,
    /// Pixels across the cube faces (as for `run`); default about 1.6·f.
    #[arg(long)]
    face_size: Option<u32>,
    /// Also encode the frames to DIR/video.mp4 (needs ffmpeg).
    #[arg(long)]
    mp4: bool,
    /// Also record the frames to this MCAP file for Foxglove: each image
    /// (PNG) with the truth's marker corners on it, the camera's pose and
    /// its calibration.
    #[arg(long)]
    record: Option<PathBuf>,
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

pub fn run(args: &RenderArgs) -> Result<ExitCode> {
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
    let options = FootageOptions {
        frames,
        fps: args.fps,
        size: args.size.as_deref().map(parse_size).transpose()?,
        seed: args.seed,
        rgb: args.rgb,
        noise: !args.no_noise,
        caustics: args.caustics,
        samples: args.samples,
        placed: args.placed,
        remap: args.remap.into(),
        face_size: args.face_size,
    };
    options.check().map_err(as_flag)?;
    if let Some(path) = &args.record {
        check_output(path, "--record")?;
    }
    // The output folder must exist and take files before anything renders;
    // if this run made it and then fails, it goes again.
    let created = !args.out.exists();
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let result = render_frames(args, &scene, &options);
    if result.is_err() && created {
        let _ = std::fs::remove_dir(&args.out);
    }
    result
}

fn render_frames(args: &RenderArgs, scene: &Scene, options: &FootageOptions) -> Result<ExitCode> {
    let probe = args
        .out
        .join(format!(".tidemark-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .map_err(|e| Error::io(&args.out, format!("cannot write here: {e}")))?;
    let _ = std::fs::remove_file(&probe);

    let mut footage = Footage::new(scene, options, Gpu::new()?).map_err(render_flags)?;
    let renderer = footage.renderer();
    let camera = renderer.camera();
    eprintln!(
        "rendering {} frame(s) of {}x{} on {} ({} cube faces of {} px)",
        options.frames,
        camera.width,
        camera.height,
        renderer.gpu().describe(),
        renderer.faces_drawn(),
        renderer.face_size()
    );
    let bar = bar(
        options.frames,
        "rendering [{bar:40}] {pos}/{len} frames, {eta} left",
    );
    let mut recorder = args
        .record
        .as_deref()
        .map(|path| Recorder::create_footage(path, scene, options.frames))
        .transpose()
        .map_err(flag("--record"))?;
    let mut written = Written(Vec::new());
    let result = (|| -> Result<()> {
        for shot in footage.by_ref() {
            let (frame, truth) = shot?;
            if let Some(r) = &mut recorder {
                r.footage_frame(&frame, &truth);
            }
            let json = serde_json::to_string_pretty(&truth).context("sidecar")?;
            let stem = frame_stem(truth.frame);
            written.write(args.out.join(format!("{stem}.png")), &frame.png())?;
            written.write(args.out.join(format!("{stem}.json")), json.as_bytes())?;
            bar.inc(1);
        }
        Ok(())
    })();
    bar.finish_and_clear();
    let recorded = match (result, recorder) {
        (Ok(()), Some(r)) => r
            .finish_footage(options.frames)
            .map(Some)
            .map_err(Into::into),
        (Ok(()), None) => Ok(None),
        (Err(e), r) => {
            drop(r);
            Err(e)
        }
    };
    let recorded = match recorded {
        Ok(r) => r,
        Err(e) => {
            written.discard();
            if let Some(path) = &args.record {
                let _ = std::fs::remove_file(path);
            }
            return Err(e);
        }
    };
    say!(
        "wrote {} frame(s) and sidecars to {}",
        options.frames,
        args.out.display()
    );
    if let Some(r) = recorded {
        say!(
            "recorded {} messages ({} images, {:.1} MB) to {}",
            r.messages,
            r.images,
            r.bytes as f64 / 1e6,
            r.path.display()
        );
    }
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

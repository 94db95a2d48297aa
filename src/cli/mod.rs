//! The command line's shared pieces: result printing, progress bars, the
//! enumerations' clap types, and the checks that name a flag.

pub mod detect;
pub mod mission;
pub mod noise;
pub mod plan;
pub mod plot;
pub mod render;
pub mod sweep;

use clap::ValueEnum;
use indicatif::{HumanDuration, ProgressBar, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use tidemark::error::Error;
use tidemark::render::RenderError;
use tidemark::scene::Scene;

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
pub(crate) use say;

/// `--fault` and the switches of the vehicle's responses, shared by `run`
/// and `sweep`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct FaultArgs {
    /// Put a fault into the mission, besides the scene's (repeatable):
    /// KIND,at=SECONDS (or action=N),key=value,… — blackout(for),
    /// thruster(index, fraction), displace(marker, dx, dy, turn),
    /// knock(dx, dy), phantom(marker, for), misread(marker, as, for),
    /// freeze(sensor=depth|attitude, for), bias(sensor, value, for),
    /// gust(vx, vy, vz, for). E.g. "blackout,at=120,for=10".
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<String>,
    /// Leave the consistency gate off marker readings (to measure what it
    /// is worth).
    #[arg(long)]
    pub no_gate: bool,
}

impl FaultArgs {
    /// The faults given, each checked (against the scene when the
    /// mission starts).
    pub fn faults(&self) -> Result<Vec<tidemark::scene::Fault>, Error> {
        self.faults
            .iter()
            .map(|f| tidemark::scene::Fault::parse(f).map_err(as_flag))
            .collect()
    }

    pub fn responses(&self) -> tidemark::mission::Responses {
        tidemark::mission::Responses {
            gate: !self.no_gate,
            ..Default::default()
        }
    }
}

/// `--localization`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Localization {
    /// Frames rendered and run through the detector.
    Rendered,
    /// Analytic corners with pixel noise (the paper's noise simulator).
    Projected,
    /// Ground truth, for debugging.
    Oracle,
}

impl From<Localization> for tidemark::localization::SourceKind {
    fn from(l: Localization) -> Self {
        use tidemark::localization::SourceKind;
        match l {
            Localization::Rendered => SourceKind::Rendered,
            Localization::Projected => SourceKind::Projected,
            Localization::Oracle => SourceKind::Oracle,
        }
    }
}

/// `--remap`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Remap {
    /// The host on a CPU device such as lavapipe, the shader on a GPU.
    Auto,
    /// The shader.
    Device,
    /// The host's cores.
    Host,
}

impl From<Remap> for tidemark::render::RemapAt {
    fn from(r: Remap) -> Self {
        use tidemark::render::RemapAt;
        match r {
            Remap::Auto => RemapAt::Auto,
            Remap::Device => RemapAt::Device,
            Remap::Host => RemapAt::Host,
        }
    }
}

/// `--family`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Family {
    ArucoOriginal,
    #[value(name = "apriltag-36h11")]
    AprilTag36h11,
}

impl From<Family> for tidemark::fiducial::Family {
    fn from(f: Family) -> Self {
        match f {
            Family::ArucoOriginal => tidemark::fiducial::Family::ArucoOriginal,
            Family::AprilTag36h11 => tidemark::fiducial::Family::AprilTag36h11,
        }
    }
}

/// A library error about a value, renamed after the flag that gave it.
pub fn flag(flag: &str) -> impl Fn(Error) -> Error + '_ {
    move |e| match e {
        Error::Value { value, reason, .. } => Error::Value {
            name: flag.to_string(),
            value,
            reason,
        },
        other => other,
    }
}

/// A library error about a value, renamed after its flag: the value's name
/// with dashes (`marker size` → `--marker-size`).
pub fn as_flag(e: Error) -> Error {
    match e {
        Error::Value {
            name,
            value,
            reason,
        } => Error::Value {
            name: format!("--{}", name.replace([' ', '_'], "-")),
            value,
            reason,
        },
        other => other,
    }
}

/// A renderer's refusal of a size, renamed after the flag.
pub fn render_flags(e: RenderError) -> anyhow::Error {
    match e {
        RenderError::Size {
            width,
            height,
            reason,
        } => anyhow::anyhow!("--size {width}x{height}: {reason}"),
        RenderError::FaceSize { size, reason } => anyhow::anyhow!("--face-size {size}: {reason}"),
        other => other.into(),
    }
}

/// A mission's refusal, renamed after the flags.
pub fn mission_flags(e: tidemark::mission::MissionError) -> anyhow::Error {
    use tidemark::mission::MissionError;
    match e {
        MissionError::Render(r) => render_flags(r),
        MissionError::Input(i) => as_flag(i).into(),
    }
}

/// A scene for a command that builds it: loaded, and its markers covering
/// each other at the start (a hover mission moves none).
pub fn load_building_scene(path: &Path) -> Result<Scene, Error> {
    let scene = Scene::load(path)?;
    if scene.hover.is_none() {
        tidemark::planning::check_start(&scene)?;
    }
    Ok(scene)
}

/// Refuses an output path whose folder does not exist before any work.
pub fn check_output(path: &Path, flag: &str) -> Result<(), Error> {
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

/// A progress bar of `total` items on a terminal; hidden when standard
/// error is not one (pipes, CI). Its `{eta}` is the time left at the
/// mean rate since the start (`eta_at_mean_rate`), not indicatif's own,
/// which weighs the last 15 s: a mission's action or a sweep's seed
/// takes a minute or more, and between two of them that rate decays
/// towards nothing and the ETA to days.
pub fn bar(total: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    if std::io::stderr().is_terminal() {
        bar.set_style(
            ProgressStyle::with_template(template)
                .expect("valid template")
                .with_key("eta", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = match eta_at_mean_rate(s.elapsed(), s.pos(), s.len()) {
                        Some(left) => write!(w, "{:#}", HumanDuration(left)),
                        None => write!(w, "?"),
                    };
                })
                .progress_chars("=> "),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar
}

/// The time left to `len` items when `done` took `elapsed`, at their mean
/// rate; `None` before the first is done or without a length.
fn eta_at_mean_rate(
    elapsed: std::time::Duration,
    done: u64,
    len: Option<u64>,
) -> Option<std::time::Duration> {
    let len = len?;
    if done == 0 {
        return None;
    }
    let left = len.saturating_sub(done) as f64;
    Some(elapsed.mul_f64(left / done as f64))
}

/// Parses `WxH`.
pub fn parse_size(text: &str) -> Result<(u32, u32), Error> {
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

#[cfg(test)]
mod tests {
    use super::eta_at_mean_rate;
    use std::time::Duration;

    #[test]
    fn the_eta_is_the_time_left_at_the_mean_rate() {
        // 8 of 70 actions in 540 s: 62 more at 67.5 s each.
        let left = eta_at_mean_rate(Duration::from_secs(540), 8, Some(70)).unwrap();
        assert!((left.as_secs_f64() - 62.0 * 67.5).abs() < 1e-6, "{left:?}");
        assert_eq!(
            eta_at_mean_rate(Duration::from_secs(9), 3, Some(3)),
            Some(Duration::ZERO)
        );
        assert_eq!(eta_at_mean_rate(Duration::from_secs(9), 0, Some(3)), None);
        assert_eq!(eta_at_mean_rate(Duration::from_secs(9), 2, None), None);
    }
}

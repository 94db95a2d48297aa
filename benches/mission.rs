//! Missions end to end: the real-time factor of `scenes/two_hop.ron` at
//! realistic control noise, with the camera at 14 Hz. The projected source
//! runs the whole mission (median of three seeds); the rendered source, at
//! the camera's full 1440×1080 (its remap where `auto` puts it for the
//! device, then in the shader and on the host's cores) and at 720×540,
//! runs the mission's first `--seconds` simulated seconds (default 60), so
//! that the figure comes back in minutes on a CPU. Then the cost of
//! recording (`mission::Recorder`, as `run --record` writes it): each
//! source with and without a recording to a temporary file, alternating,
//! the medians of three. `cargo bench --bench mission [-- --seconds S]
//! [--recording]` (`--recording`: that part alone).

use std::path::Path;
use std::time::Instant;
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, Mission, MissionConfig, Recorder, run};
use tidemark::render::{Gpu, RemapAt};
use tidemark::scene::Scene;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // Mesa's Vulkan drivers complain when XDG_RUNTIME_DIR is unset (as on a
    // headless machine); the binary points it at the temporary folder too.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: nothing else runs yet; no other thread reads the
        // environment.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("mission benchmark: run with `cargo bench --bench mission`");
        return;
    }
    let seconds: f64 = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/two_hop.ron"))
        .expect("the bundled scene loads");
    let noise = ControlNoise::realistic();
    if args.iter().any(|a| a == "--recording") {
        recording(&scene, &noise, seconds);
        return;
    }

    let mut rtf = Vec::new();
    let mut sim = Vec::new();
    for seed in 1..=3 {
        let config = MissionConfig::new(SourceKind::Projected, noise.clone(), seed);
        let t = Instant::now();
        let r = run(&scene, None, &config, &mut |_| {}).expect("the mission runs");
        let wall = t.elapsed().as_secs_f64();
        rtf.push(r.simulated_time / wall);
        sim.push(r.simulated_time);
        println!(
            "projected seed {seed}: {} in {:.0} s simulated, {wall:.2} s wall, {:.0}x real time",
            if r.success { "success" } else { "failed" },
            r.simulated_time,
            r.simulated_time / wall
        );
    }
    println!(
        "two_hop, projected source, 14 Hz: median {:.0}x real time ({:.0} s simulated)",
        median(rtf),
        median(sim)
    );

    match Gpu::new() {
        Ok(gpu) => println!("device: {}", gpu.describe()),
        Err(e) => println!("rendered source: {e}"),
    }
    for (size, remap) in [
        (None, RemapAt::Auto),
        (None, RemapAt::Device),
        (None, RemapAt::Host),
        (Some((720, 540)), RemapAt::Auto),
    ] {
        let mut config = MissionConfig::new(SourceKind::Rendered, noise.clone(), 1);
        config.frame_size = size;
        config.remap = remap;
        config.time_limit = Some(seconds);
        let t = Instant::now();
        match run(&scene, None, &config, &mut |_| {}) {
            Ok(r) => {
                let wall = t.elapsed().as_secs_f64();
                let (w, h) = size.unwrap_or((scene.camera.width, scene.camera.height));
                println!(
                    "two_hop, rendered source {w}x{h}, remap {}, 14 Hz: {:.1}x real time ({:.0} s simulated in {wall:.1} s, {:.1} ms a camera tick, two markers in view {:.1}%)",
                    remap.name(),
                    r.simulated_time / wall,
                    r.simulated_time,
                    1e3 * wall / r.camera_ticks.max(1) as f64,
                    100.0 * r.two_in_view
                );
            }
            Err(e) => println!("rendered source: {e}"),
        }
    }
    recording(&scene, &noise, seconds);
}

/// One mission, recorded or not: wall seconds, simulated seconds, bytes
/// recorded.
fn timed(scene: &Scene, config: &MissionConfig, record: bool) -> (f64, f64, u64) {
    let path = std::env::temp_dir().join(format!("tidemark-bench-{}.mcap", std::process::id()));
    let t = Instant::now();
    let mut mission = Mission::new(scene, None, config).expect("the mission starts");
    let (report, bytes) = if record {
        let mut r = Recorder::create(&path, &mission, 1).expect("the recording opens");
        let report = mission.run_with(&mut [&mut r]).expect("the mission runs");
        (report, r.finish().expect("the recording closes").bytes)
    } else {
        (mission.run().expect("the mission runs"), 0)
    };
    let wall = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    (wall, report.simulated_time, bytes)
}

/// The recorder's cost on each source.
fn recording(scene: &Scene, noise: &ControlNoise, seconds: f64) {
    for (source, limit) in [
        (SourceKind::Projected, None),
        (SourceKind::Rendered, Some(seconds)),
    ] {
        let mut config = MissionConfig::new(source, noise.clone(), 1);
        config.time_limit = limit;
        let (mut plain, mut recorded, mut size, mut sim) = (Vec::new(), Vec::new(), 0, 0.0);
        for _ in 0..3 {
            plain.push(timed(scene, &config, false).0);
            let (wall, s, bytes) = timed(scene, &config, true);
            recorded.push(wall);
            (size, sim) = (bytes, s);
        }
        let (a, b) = (median(plain), median(recorded));
        println!(
            "two_hop, {} source, recording: {b:.2} s against {a:.2} s without ({:+.1}%), {:.1} MB for {sim:.0} s simulated ({:.1} kB a simulated second)",
            source.name(),
            100.0 * (b / a - 1.0),
            size as f64 / 1e6,
            size as f64 / 1e3 / sim
        );
    }
}

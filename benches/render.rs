//! The fisheye camera: milliseconds per frame, render plus readback, over
//! the wall scene (three markers, eight blocks seated, the foundation) as the
//! survey flies it, at the camera's 1440×1080. Prints the device and, per
//! configuration, the median and the 10th and 90th percentiles over 30
//! frames after 3 of warm-up. `-- --frames N` changes the count, `--config
//! K` runs only the K-th configuration. The first is the default, its remap
//! where `RemapAt::Auto` puts it for the device (the host's cores on a CPU
//! device, the shader on a GPU); the next ones remap in the shader, the
//! next two compare the shader's remap and the host's, and the last two add
//! the motion blur of the survey's flight over a 5 ms exposure, then marine
//! snow too (`render::optics`).

use std::time::Instant;
use tidemark::render::{Gpu, RemapAt, RenderSettings, Renderer, SensorNoise, Survey};
use tidemark::scene::Scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("render benchmark: run with `cargo bench --bench render`");
        return;
    }
    let frames: usize = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scenes/wall.ron");
    let mut survey = Survey::new(&scene, 8);
    survey.advance_to(0.0);
    // (name, mono, face MSAA, remap samples, noise, where the remap runs,
    // exposure time s, marine snow)
    type Config = (&'static str, bool, u32, u32, bool, RemapAt, f64, bool);
    let configs: [Config; 10] = [
        (
            "mono, MSAA 1, 2x2 remap, noise (default)",
            true,
            1,
            4,
            true,
            RemapAt::Auto,
            0.0,
            false,
        ),
        (
            "mono, MSAA 4, 2x2 remap, noise",
            true,
            4,
            4,
            true,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "mono, MSAA 4, 1 remap, noise",
            true,
            4,
            1,
            true,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "mono, MSAA 1, 1 remap, noise",
            true,
            1,
            1,
            true,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "RGB, MSAA 4, 2x2 remap, noise",
            false,
            4,
            4,
            true,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "mono, MSAA 1, 2x2 remap, no noise",
            true,
            1,
            4,
            false,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "default, remap in the shader",
            true,
            1,
            4,
            true,
            RemapAt::Device,
            0.0,
            false,
        ),
        (
            "default, remap on the host",
            true,
            1,
            4,
            true,
            RemapAt::Host,
            0.0,
            false,
        ),
        (
            "default, 5 ms of motion blur",
            true,
            1,
            4,
            true,
            RemapAt::Auto,
            0.005,
            false,
        ),
        (
            "default, 5 ms of blur, snow 1000/m³",
            true,
            1,
            4,
            true,
            RemapAt::Auto,
            0.005,
            true,
        ),
    ];
    // `-- --config K` runs only the K-th configuration (0-based).
    let only: Option<usize> = args
        .iter()
        .position(|a| a == "--config")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let mut device = String::new();
    for (k, (name, mono, msaa, supersample, noise, remap, exposure_time, snow)) in
        configs.into_iter().enumerate()
    {
        if only.is_some_and(|o| o != k) {
            continue;
        }
        let gpu = Gpu::new().unwrap_or_else(|e| panic!("{e}"));
        if device.is_empty() {
            device = gpu.describe();
            println!("device: {device}");
        }
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.mono = mono;
        s.msaa = msaa;
        s.supersample = supersample;
        s.remap = remap;
        s.altitude = scene.altitude;
        if !noise {
            s.noise = SensorNoise::none();
        }
        s.exposure_time = exposure_time;
        s.snow = snow.then(tidemark::scene::MarineSnow::default);
        let markers = survey.markers.clone();
        let mut r =
            Renderer::new(gpu, &scene.camera, s, &survey.twin, markers, 64).expect("renderer");
        let mut times = Vec::with_capacity(frames);
        for n in 0..frames + 3 {
            let t = n as f64 / 14.0;
            let (p, q) = survey.advance_to(t);
            let start = Instant::now();
            let f = r.render(&survey.twin, &p, &q, n as u64, t).expect("frame");
            let ms = start.elapsed().as_secs_f64() * 1e3;
            assert_eq!(f.pixels.len(), (1440 * 1080 * f.channels) as usize);
            if n >= 3 {
                times.push(ms);
            }
        }
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name:42} median {:7.2} ms  (p10 {:.2}, p90 {:.2})  {:6.1} frames/s  faces {}×{} px",
            q(0.5),
            q(0.1),
            q(0.9),
            1e3 / q(0.5),
            r.faces_drawn(),
            r.face_size()
        );
    }
}

//! The detector: milliseconds per 1440×1080 mono frame holding three
//! markers (the wall scene from its working altitude, rendered once with the
//! default sensor noise; ArUco original and AprilTag 36h11), on one thread,
//! with the corners refined on the camera's bearings or on image lines. Prints the median and the 10th and 90th
//! percentiles over 30 runs after 3 of warm-up.

use std::time::Instant;
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
use tidemark::render::{Gpu, RenderSettings, Renderer, Survey};
use tidemark::scene::Scene;

/// Renders one frame of a scene from its start, with the default noise.
fn frame_of(
    path: &str,
) -> (
    tidemark::render::Frame,
    tidemark::camera::KannalaBrandt,
    Scene,
    tidemark::render::FrameTruth,
) {
    let scene = Scene::load(std::path::Path::new(path)).expect("a bundled scene");
    let mut survey = Survey::new(&scene, 8);
    let (p, q) = survey.advance_to(0.0);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.altitude = scene.altitude;
    let gpu = Gpu::new().unwrap_or_else(|e| panic!("{e}"));
    let mut r = Renderer::new(
        gpu,
        &scene.camera,
        s,
        &survey.twin,
        survey.markers.clone(),
        32,
    )
    .expect("renderer");
    let frame = r.render(&survey.twin, &p, &q, 0, 0.0).expect("frame");
    let truth =
        tidemark::render::frame_truth(&survey.twin, r.markers(), r.camera(), &p, &q, 0, 0.0);
    (frame, r.camera().clone(), scene, truth)
}

/// Corner lines `id x0 y0 x1 y1 x2 y2 x3 y3`.
fn corner_lines(rows: impl Iterator<Item = (u32, [[f64; 2]; 4])>) -> String {
    rows.map(|(id, c)| {
        let xy: Vec<String> = c
            .iter()
            .map(|p| format!("{:.4} {:.4}", p[0], p[1]))
            .collect();
        format!("{id} {}\n", xy.join(" "))
    })
    .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("detect benchmark: run with `cargo bench --bench detect`");
        return;
    }
    // `-- --pgm DIR` also writes the AprilTag frame as DIR/apriltag.pgm for
    // benches/apriltag/compare.sh.
    let pgm = args
        .iter()
        .position(|a| a == "--pgm")
        .and_then(|i| args.get(i + 1));
    for path in ["scenes/wall.ron", "scenes/wall_apriltag.ron"] {
        let (frame, camera, scene, truth) = frame_of(path);
        let image = Gray {
            width: frame.width,
            height: frame.height,
            pixels: &frame.pixels,
        };
        if let Some(dir) = pgm
            && path.contains("apriltag")
        {
            let mut bytes = format!("P5\n{} {}\n255\n", frame.width, frame.height).into_bytes();
            bytes.extend_from_slice(&frame.pixels);
            let dir = std::path::Path::new(dir);
            std::fs::write(dir.join("apriltag.pgm"), bytes).expect("pgm");
            let truth_rows = truth.markers.iter().map(|m| (m.id, m.corners_px));
            std::fs::write(dir.join("truth.txt"), corner_lines(truth_rows)).expect("truth");
            let det = Detector::new(Dictionary::of(scene.family), DetectorConfig::default());
            let ours = det.detect(&image, Some(&camera));
            let rows = ours.iter().map(|d| (d.id, d.corners.map(|c| [c.x, c.y])));
            std::fs::write(dir.join("tidemark.txt"), corner_lines(rows)).expect("ours");
        }
        let det = Detector::new(Dictionary::of(scene.family), DetectorConfig::default());
        for (name, cam) in [("camera", Some(&camera)), ("image lines", None)] {
            let mut times = Vec::new();
            let mut found = 0;
            for n in 0..33 {
                let start = Instant::now();
                let d = det.detect(&image, cam);
                let ms = start.elapsed().as_secs_f64() * 1e3;
                if n >= 3 {
                    times.push(ms);
                }
                found = d.len();
            }
            times.sort_by(f64::total_cmp);
            let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
            println!(
                "{:28} {found} found, refined on {name:11}  median {:6.2} ms  (p10 {:.2}, p90 {:.2})",
                scene.name,
                q(0.5),
                q(0.1),
                q(0.9)
            );
        }
    }
}

//! The detector: milliseconds per 1440×1080 mono frame, on one thread —
//! three markers of the wall scene from its working altitude (rendered once
//! with the default sensor noise; ArUco original and AprilTag 36h11, the
//! corners refined on the camera's bearings or on image lines), and a frame
//! of a gravel seabed drawn by ray casting (`tests/common/drawn.rs`) for
//! each family. Prints the median and the 10th and 90th percentiles over 30
//! runs after 3 of warm-up.
//!
//! `-- --recall N [--clean M] [--out DIR]` instead scores N drawn hard
//! frames a family (recall by off-axis angle and size, corner RMSE, false
//! positives) and M marker-free ones, and keeps them for
//! `benches/opencv/compare.py`.

#[path = "../tests/common/drawn.rs"]
mod drawn;

use drawn::{Caster, Layout, Look, Tally, random_scene};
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

/// Frames drawn by ray casting (`tests/common/drawn.rs`), issue 20's
/// hazards: per family, recall by off-axis angle and by size, corner RMSE,
/// false positives and the detector's milliseconds a frame on one thread on
/// `frames` frames; then false positives of both families' detectors on
/// `clean` marker-free frames (gravel and sand, eight distractors each).
/// With `out`, the marker frames are written as `out/FAMILY_K.png` with
/// their truth as `out/FAMILY_K.json`, and the first 100 marker-free ones as
/// `out/clean_K.png`, for `benches/opencv/compare.py`.
fn recall(frames: usize, clean: usize, out: Option<&String>) {
    let camera = tidemark::camera::default_camera();
    let caster = Caster::new(&camera);
    let save = |name: &str, frame: &drawn::DrawnFrame| {
        let Some(dir) = out else { return };
        let name = format!("{dir}/{name}");
        image::GrayImage::from_raw(frame.width, frame.height, frame.pixels.clone())
            .expect("a whole frame")
            .save(format!("{name}.png"))
            .expect("png");
        let truth: Vec<serde_json::Value> = frame
            .markers
            .iter()
            .map(|m| {
                serde_json::json!({
                    "id": m.id,
                    "corners": m.corners.iter().map(|c| [c.x, c.y]).collect::<Vec<_>>(),
                    "off_axis_deg": m.off_axis_deg,
                    "shortest_side_px": m.shortest_side_px,
                    "findable": Tally::findable(m),
                    "saturated": m.saturated,
                })
            })
            .collect();
        std::fs::write(
            format!("{name}.json"),
            serde_json::to_string(&truth).unwrap(),
        )
        .expect("json");
    };
    let detectors: Vec<Detector> = tidemark::scene::Family::ALL
        .iter()
        .map(|&f| Detector::new(Dictionary::of(f), DetectorConfig::default()))
        .collect();
    for det in &detectors {
        let family = det.family();
        let dict = Dictionary::of(family);
        let mut tally = Tally::default();
        let mut times = Vec::new();
        for k in 0..frames {
            let seed = 1000 * (family as u64 + 1) + k as u64;
            let (plates, seabed) = random_scene(&caster, &dict, &Layout::hard(), seed);
            let frame = caster.draw(&plates, &seabed, &Look::varied(k as u64), seed);
            let start = Instant::now();
            let found = det.detect(&frame.gray(), Some(&camera));
            times.push(start.elapsed().as_secs_f64() * 1e3);
            let rows: Vec<(u32, [nalgebra::Vector2<f64>; 4])> =
                found.iter().map(|d| (d.id, d.corners)).collect();
            tally.add(&frame.markers, &rows);
            save(&format!("{}_{k:04}", family.name()), &frame);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{} on {frames} drawn frames: {}  detection alone median {:.1} ms a frame (p10 {:.1}, p90 {:.1})",
            family.name(),
            tally.table(),
            times[times.len() / 2],
            times[times.len() / 10],
            times[times.len() * 9 / 10],
        );
        for m in &tally.missed {
            println!(
                "  missed id {:4}: {:4.1}° off axis, {:5.1} px, tilt {:4.1}°, {:.2} m",
                m.id, m.off_axis_deg, m.shortest_side_px, m.tilt_deg, m.distance
            );
        }
        for f in &tally.false_positives {
            println!("  false positive: {f}");
        }
    }
    let mut false_positives = vec![0; detectors.len()];
    let dict = Dictionary::of(tidemark::scene::Family::ArucoOriginal);
    for k in 0..clean as u64 {
        let seed = 500_000 + k;
        let (plates, seabed) = random_scene(&caster, &dict, &Layout::marker_free(k), seed);
        let frame = caster.draw(&plates, &seabed, &Look::varied(k), seed);
        let image = frame.gray();
        for (det, fp) in detectors.iter().zip(&mut false_positives) {
            *fp += det.detect(&image, Some(&camera)).len();
        }
        if k < 100 {
            save(&format!("clean_{k:04}"), &frame);
        }
    }
    for (det, fp) in detectors.iter().zip(&false_positives) {
        println!(
            "{}: false positives on {clean} marker-free frames: {fp}",
            det.family().name()
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("detect benchmark: run with `cargo bench --bench detect`");
        return;
    }
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
    };
    // `-- --recall N [--clean M]` scores N drawn frames a family and M
    // marker-free ones (N unless given) instead of timing; `--out DIR`
    // keeps them.
    if let Some(n) = value("--recall") {
        let n: usize = n.parse().expect("--recall takes a frame count");
        let clean = value("--clean").map_or(n, |m| m.parse().expect("--clean takes a frame count"));
        recall(n, clean, value("--out"));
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
            time(&scene.name, name, &det, &image, cam);
        }
    }
    // A textured seabed: a frame drawn by ray casting (issue 20's hazards,
    // gravel, six markers and three distractors), each family.
    let camera = tidemark::camera::default_camera();
    let caster = Caster::new(&camera);
    for family in tidemark::scene::Family::ALL {
        let dict = Dictionary::of(family);
        let (plates, seabed) = random_scene(&caster, &dict, &Layout::hard(), 1);
        let frame = caster.draw(&plates, &seabed, &Look::hard(), 1);
        let det = Detector::new(dict, DetectorConfig::default());
        let what = format!("gravel, {}", family.name());
        time(&what, "camera", &det, &frame.gray(), Some(&camera));
    }
}

/// Times detection on one frame: 30 runs after 3 of warm-up.
fn time(
    what: &str,
    refined_on: &str,
    det: &Detector,
    image: &Gray,
    cam: Option<&tidemark::camera::KannalaBrandt>,
) {
    let mut times = Vec::new();
    let mut found = 0;
    for n in 0..33 {
        let start = Instant::now();
        let d = det.detect(image, cam);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if n >= 3 {
            times.push(ms);
        }
        found = d.len();
    }
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "{what:28} {found} found, refined on {refined_on:11}  median {:6.2} ms  (p10 {:.2}, p90 {:.2})",
        q(0.5),
        q(0.1),
        q(0.9)
    );
}

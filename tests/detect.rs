//! The detector on frames from the renderer, scored against each frame's
//! ground truth (the sidecar's corners projected through the camera model).

mod common;

use common::{FACE, camera_seeing, gpu, lone_marker, looking_down, markers};
use nalgebra::{Vector2, Vector3};
use tidemark::camera::{KannalaBrandt, default_camera};
use tidemark::fiducial::{Detection, Detector, DetectorConfig, Dictionary, Gray};
use tidemark::physics::Twin;
use tidemark::render::{Frame, FrameTruth, RenderSettings, Renderer, Survey, frame_truth};
use tidemark::rng::{stream, uniform};
use tidemark::scene::{Family, GridSpec, Scene};

fn detector() -> Detector {
    Detector::new(
        Dictionary::of(Family::ArucoOriginal),
        DetectorConfig::default(),
    )
}

fn gray(f: &Frame) -> Gray<'_> {
    Gray {
        width: f.width,
        height: f.height,
        pixels: &f.pixels,
    }
}

/// The shortest side of a marker in the image, pixels.
fn shortest_side(m: &tidemark::render::MarkerTruth) -> f64 {
    (0..4)
        .map(|i| (Vector2::from(m.corners_px[(i + 1) % 4]) - Vector2::from(m.corners_px[i])).norm())
        .fold(f64::INFINITY, f64::min)
}

/// A marker the detector must find: its shortest side at least 20 px,
/// nothing in front of it, and it and its quiet zone (a cell round it)
/// inside the image.
fn in_clear_view(m: &tidemark::render::MarkerTruth, camera: &KannalaBrandt) -> bool {
    let cell = m.side_px / 7.0;
    let (w, h) = (camera.width as f64 - 1.0, camera.height as f64 - 1.0);
    let inside = m
        .corners_px
        .iter()
        .all(|c| c[0] >= cell && c[1] >= cell && c[0] <= w - cell && c[1] <= h - cell);
    shortest_side(m) >= 20.0 && !m.occluded && inside
}

/// Scores detections against the truth: every detection must be a marker
/// of the truth with its corners within `tolerance` px (else it is a false
/// positive); returns (markers found, squared corner errors).
fn score(
    found: &[Detection],
    truth: &FrameTruth,
    tolerance: f64,
    what: &str,
) -> (Vec<u32>, Vec<f64>) {
    let mut hits = Vec::new();
    let mut errors = Vec::new();
    for d in found {
        let Some(m) = truth.markers.iter().find(|m| m.id == d.id) else {
            panic!("{what}: false positive, id {} at {:?}", d.id, d.corners[0]);
        };
        for i in 0..4 {
            let e = (d.corners[i] - Vector2::from(m.corners_px[i])).norm();
            assert!(
                e < tolerance,
                "{what}: id {} corner {i} {e:.2} px off (side {:.1} px, {:.0}° off axis, occluded: {})",
                d.id,
                m.side_px,
                m.off_axis_deg,
                m.occluded
            );
            errors.push(e * e);
        }
        hits.push(d.id);
    }
    (hits, errors)
}

#[test]
fn recall_and_corner_error_across_the_field_at_the_default_noise() {
    let det = detector();
    let camera = default_camera();
    let mut rng = stream(11, 0);
    let (mut eligible, mut found) = (0, 0);
    let mut errors = Vec::new();
    let mut worst_side = f64::INFINITY;
    for (n, id) in [7u32, 300, 1000].iter().enumerate() {
        let twin = lone_marker();
        let mut s = RenderSettings::for_camera(&camera);
        s.altitude = 0.6;
        s.seed = n as u64;
        s.water.lamp_beam = 0.0;
        let mut r = Renderer::new(gpu(), &camera, s, &twin, markers(*id), 4).unwrap();
        for k in 0..70 {
            // Facing the camera or turned up to 50° from it, up to 80° off
            // the axis, 0.3–1.6 m away, anywhere round the image.
            let off = 80.0 * uniform(&mut rng).sqrt();
            let az = 360.0 * uniform(&mut rng);
            let tilt = 0.9 * uniform(&mut rng);
            let dir = std::f64::consts::TAU * uniform(&mut rng);
            let toward = Vector3::new(tilt * dir.cos(), tilt * dir.sin(), 1.0);
            let distance = 0.3 + 1.3 * uniform(&mut rng);
            let (p, q) = camera_seeing(
                off,
                az,
                distance,
                toward,
                std::f64::consts::TAU * uniform(&mut rng),
            );
            let frame = r.render(&twin, &p, &q, k, 0.0).unwrap();
            let truth = frame_truth(&twin, r.markers(), &camera, &p, &q, k, 0.0);
            let d = det.detect(&gray(&frame), Some(&camera));
            let what = format!("id {id}, {off:.0}° off axis, {distance:.2} m");
            let (hits, e) = score(&d, &truth, 1.5, &what);
            errors.extend(e);
            for m in &truth.markers {
                if in_clear_view(m, &camera) {
                    eligible += 1;
                    worst_side = worst_side.min(shortest_side(m));
                    if hits.contains(&m.id) {
                        found += 1;
                    } else {
                        eprintln!("missed: {what}, side {:.1} px", m.side_px);
                    }
                }
            }
        }
    }
    let recall = found as f64 / eligible as f64;
    let rmse = (errors.iter().sum::<f64>() / errors.len() as f64).sqrt();
    eprintln!(
        "recall {found}/{eligible} = {recall:.3}, corner RMSE {rmse:.3} px, smallest side {worst_side:.0} px"
    );
    assert!(eligible >= 100, "only {eligible} markers in view");
    assert!(recall >= 0.99, "recall {recall:.3}");
    assert!(rmse <= 0.3, "corner RMSE {rmse:.3} px");
}

/// A small camera (the default one scaled to 360×270) for many frames.
fn small(camera: &KannalaBrandt) -> RenderSettings {
    let mut s = RenderSettings::for_camera(camera);
    s.width = 360;
    s.height = 270;
    s
}

#[test]
fn no_false_positives_over_a_thousand_frames() {
    // Floor, foundation pins, blocks, plates, noise and markers cut by the
    // image's edge or hidden behind blocks, from random poses over the wall
    // scene; every detection must be a marker wholly in view with its true
    // corners.
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).unwrap();
    let mut survey = Survey::new(&scene, 12);
    survey.advance_to(0.0);
    let mut s = small(&scene.camera);
    s.altitude = scene.altitude;
    let mut r = common::survey_renderer(&scene, &survey, s);
    let camera = r.camera().clone();
    let det = detector();
    let mut rng = stream(12, 0);
    let (mut detections, mut in_view, mut hidden_off) = (0, 0, 0);
    let (mut eligible, mut recalled) = (0, 0);
    for k in 0..1000u64 {
        let x = -0.6 + 2.6 * uniform(&mut rng);
        let y = -0.8 + 1.6 * uniform(&mut rng);
        let z = 0.15 + 1.2 * uniform(&mut rng);
        let yaw = std::f64::consts::TAU * uniform(&mut rng);
        let tilt = 0.8 * (uniform(&mut rng) - 0.5);
        let q = nalgebra::UnitQuaternion::from_euler_angles(tilt, 0.0, yaw) * looking_down();
        let p = Vector3::new(x, y, FACE + z);
        let frame = r.render(&survey.twin, &p, &q, k, 0.0).unwrap();
        let truth = frame_truth(&survey.twin, r.markers(), &camera, &p, &q, k, 0.0);
        let found = det.detect(&gray(&frame), Some(&camera));
        // Scaled down 4× (markers of 5–40 px): a marker in clear view within
        // 2 px; one partly hidden is only counted (see below).
        let (clear, hidden): (Vec<Detection>, Vec<Detection>) = found
            .iter()
            .cloned()
            .partition(|d| truth.markers.iter().any(|m| m.id == d.id && !m.occluded));
        score(&clear, &truth, 2.0, &format!("frame {k}"));
        for d in &hidden {
            let m = truth.markers.iter().find(|m| m.id == d.id);
            let Some(m) = m else {
                panic!("frame {k}: false positive, id {}", d.id);
            };
            let e = (0..4)
                .map(|i| (d.corners[i] - Vector2::from(m.corners_px[i])).norm())
                .fold(0.0, f64::max);
            if e > 2.0 {
                hidden_off += 1;
            }
        }
        detections += found.len();
        in_view += truth.markers.len();
        for m in &truth.markers {
            if in_clear_view(m, &camera) {
                eligible += 1;
                if found.iter().any(|d| d.id == m.id) {
                    recalled += 1;
                }
            }
        }
    }
    // Information only: close up the fixed exposure saturates the lamp-lit
    // markers, and many are seen at grazing angles.
    eprintln!("small frames: {recalled}/{eligible} markers of 20 px or more in clear view found");
    // A strip of a marker hidden behind a block can pass for a narrower
    // marker; the quiet zone's fit to the light rejects it.
    eprintln!(
        "{detections} detections of {in_view} markers in view over 1000 frames; \
         {hidden_off} of partly hidden markers with a corner over 2 px off"
    );
    assert_eq!(
        hidden_off, 0,
        "partly hidden markers reported with wrong corners"
    );
    assert!(
        detections >= 50,
        "the frames should hold markers to find: {detections}"
    );
}

/// The wall scene's start, one frame from straight above.
fn wall_frame() -> (Frame, FrameTruth, KannalaBrandt) {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).unwrap();
    let mut survey = Survey::new(&scene, 4);
    let (p, q) = survey.advance_to(0.0);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.altitude = scene.altitude;
    let mut r = common::survey_renderer(&scene, &survey, s);
    let f = r.render(&survey.twin, &p, &q, 0, 0.0).unwrap();
    let truth = frame_truth(&survey.twin, r.markers(), r.camera(), &p, &q, 0, 0.0);
    (f, truth, r.camera().clone())
}

#[test]
fn motion_blur_low_contrast_and_clutter_at_the_quiet_zone_are_tolerated() {
    let (frame, truth, camera) = wall_frame();
    let det = detector();
    let (w, h) = (frame.width as usize, frame.height as usize);
    let all = |f: &Frame, what: &str, tol: f64| {
        let d = det.detect(&gray(f), Some(&camera));
        let (hits, _) = score(&d, &truth, tol, what);
        assert_eq!(hits.len(), truth.markers.len(), "{what}: found {hits:?}");
    };
    all(&frame, "as rendered", 0.5);
    // Motion blur: a 5-pixel box along x.
    let mut blurred = frame.clone();
    for y in 0..h {
        for x in 2..w - 2 {
            let s: u32 = (0..5).map(|k| frame.pixels[y * w + x + k - 2] as u32).sum();
            blurred.pixels[y * w + x] = (s / 5) as u8;
        }
    }
    all(&blurred, "5 px motion blur", 1.0);
    // Low contrast: a quarter of the range, on a grey pedestal.
    let mut dim = frame.clone();
    for v in dim.pixels.iter_mut() {
        *v = (60.0 + 0.25 * *v as f64).round() as u8;
    }
    all(&dim, "quarter contrast", 1.0);
    // Clutter touching the quiet zone: a dark bar against one side of
    // every marker, just outside its white border.
    let mut cluttered = frame.clone();
    for m in &truth.markers {
        let c: Vec<Vector2<f64>> = m.corners_px.iter().map(|c| Vector2::from(*c)).collect();
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        let side = (c[1] - c[0]).norm();
        let out = ((c[0] + c[1]) * 0.5 - centre).normalize();
        for t in 0..(side as i32) {
            for depth in 0..6 {
                let p = c[0]
                    + (c[1] - c[0]) * (t as f64 / side)
                    + out * (side / 7.0 + 2.0 + depth as f64);
                let (x, y) = (p.x.round() as usize, p.y.round() as usize);
                if x < w && y < h {
                    cluttered.pixels[y * w + x] = 10;
                }
            }
        }
    }
    all(&cluttered, "dark clutter at the quiet zone", 1.0);
}

#[test]
fn a_marker_half_behind_a_block_is_not_reported_with_wrong_corners() {
    let mut twin: Twin = lone_marker();
    let grid = GridSpec::default();
    twin.spawn_block(&grid, Vector3::new(grid.pitch, 0.0, 0.0));
    twin.spawn_block(&grid, Vector3::new(grid.pitch, 0.0, grid.layer));
    twin.step();
    let camera = default_camera();
    let mut s = RenderSettings::for_camera(&camera);
    s.water.lamp_beam = 0.0;
    s.altitude = 0.5;
    let mut r = Renderer::new(gpu(), &camera, s, &twin, markers(7), 4).unwrap();
    let det = detector();
    // From over the plate, where the stack (two blocks, taller than the
    // plate's face) stands aside, then from beyond it, lower and lower: the
    // blocks hide more and more of the plate. Where it is still whole it
    // must be found; where a block hides part of it, it may be missed but
    // never misplaced.
    let (mut whole, mut hidden) = (0, 0);
    let beyond = 3.0 * grid.pitch;
    let views = [
        (0.02, 0.45),
        (0.1, 0.45),
        (beyond, 0.45),
        (beyond, 0.3),
        (beyond, 0.2),
        (beyond, 0.12),
    ];
    for (k, (x, z)) in views.iter().enumerate() {
        let p = Vector3::new(*x, 0.0, FACE + z);
        let to = Vector3::new(0.0, 0.0, FACE) - p;
        let q = nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &to).unwrap();
        let frame = r.render(&twin, &p, &q, k as u64, 0.0).unwrap();
        let truth = frame_truth(&twin, r.markers(), &camera, &p, &q, k as u64, 0.0);
        let found = det.detect(&gray(&frame), Some(&camera));
        let what = format!("camera {x} m aside, {z} m above the face");
        let (hits, _) = score(&found, &truth, 1.0, &what);
        for m in &truth.markers {
            if m.occluded {
                hidden += 1;
            } else {
                whole += 1;
                assert!(hits.contains(&m.id), "{what}: the whole marker was missed");
            }
        }
    }
    // The views span both cases.
    assert!(whole >= 1 && hidden >= 1, "{whole} whole, {hidden} hidden");
}

#[test]
fn random_images_give_nothing_and_never_panic() {
    let det = detector();
    let camera = default_camera();
    let mut rng = stream(13, 0);
    for k in 0..40 {
        let (w, h) = (
            (1.0 + 300.0 * uniform(&mut rng)) as u32,
            (1.0 + 300.0 * uniform(&mut rng)) as u32,
        );
        let mut px = vec![0u8; (w * h) as usize];
        match k % 4 {
            // Uniform noise.
            0 => px
                .iter_mut()
                .for_each(|v| *v = (256.0 * uniform(&mut rng)) as u8),
            // Blocks of black and white.
            1 => {
                let cell = 1 + (20.0 * uniform(&mut rng)) as u32;
                let bits: Vec<bool> = (0..1024).map(|_| uniform(&mut rng) < 0.5).collect();
                for y in 0..h {
                    for x in 0..w {
                        let b = bits[(((y / cell) * 31 + x / cell) % 1024) as usize];
                        px[(y * w + x) as usize] = if b { 230 } else { 20 };
                    }
                }
            }
            // Flat.
            2 => px.iter_mut().for_each(|v| *v = 128),
            // Stripes.
            _ => px
                .iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = if (i / 7) % 2 == 0 { 0 } else { 255 }),
        }
        let img = Gray {
            width: w,
            height: h,
            pixels: &px,
        };
        let d = det.detect(&img, Some(&camera));
        let d2 = det.detect(&img, None);
        assert!(
            d.is_empty() && d2.is_empty(),
            "image {k}: false positives {d:?} {d2:?}"
        );
    }
    // A buffer shorter than its size claims: nothing, no panic.
    let img = Gray {
        width: 100,
        height: 100,
        pixels: &[0; 10],
    };
    assert!(det.detect(&img, None).is_empty());
}

#[test]
fn apriltag_36h11_markers_are_found_too() {
    let scene = Scene::load(std::path::Path::new("scenes/wall_apriltag.ron")).unwrap();
    let det = Detector::new(
        Dictionary::of(Family::AprilTag36h11),
        DetectorConfig::default(),
    );
    assert_eq!(det.max_hamming(), 2);
    let mut survey = Survey::new(&scene, 4);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.altitude = scene.altitude;
    let mut r = common::survey_renderer(&scene, &survey, s);
    let camera = r.camera().clone();
    for k in 0..4u64 {
        let t = 3.0 * k as f64;
        let (p, q) = survey.advance_to(t);
        let frame = r.render(&survey.twin, &p, &q, k, t).unwrap();
        let truth = frame_truth(&survey.twin, r.markers(), &camera, &p, &q, k, t);
        let found = det.detect(&gray(&frame), Some(&camera));
        let (hits, _) = score(&found, &truth, 0.5, &format!("AprilTag frame {k}"));
        assert_eq!(hits.len(), truth.markers.len(), "frame {k}: {hits:?}");
        // Read as ArUco original, the same frame holds nothing.
        assert!(detector().detect(&gray(&frame), Some(&camera)).is_empty());
    }
}

#[test]
fn corrupted_and_random_files_never_panic_the_reader_or_the_detector() {
    // A real frame's PNG with bytes flipped, cut short, or pure noise:
    // decoding fails cleanly or gives an image the detector gets through.
    let (frame, _, camera) = wall_frame();
    let png = frame.png();
    let det = detector();
    let mut rng = stream(14, 0);
    let mut decoded = 0;
    for k in 0..150 {
        let mut bytes = png.clone();
        match k % 3 {
            0 => {
                for _ in 0..1 + (8.0 * uniform(&mut rng)) as usize {
                    let i = (uniform(&mut rng) * bytes.len() as f64) as usize;
                    bytes[i] ^= 1 + (254.0 * uniform(&mut rng)) as u8;
                }
            }
            1 => bytes.truncate((uniform(&mut rng) * bytes.len() as f64) as usize),
            _ => {
                let n = (uniform(&mut rng) * 4096.0) as usize;
                bytes = (0..n).map(|_| (256.0 * uniform(&mut rng)) as u8).collect();
            }
        }
        if let Ok(img) = image::load_from_memory(&bytes) {
            let g = img.to_luma8();
            let gray = Gray {
                width: g.width(),
                height: g.height(),
                pixels: g.as_raw(),
            };
            let _ = det.detect(&gray, Some(&camera));
            let _ = det.detect(&gray, None);
            decoded += 1;
        }
    }
    eprintln!("{decoded} of 150 damaged files still decoded; none panicked");
}

#[test]
fn markers_beside_a_plate_carried_under_the_lamp_are_found() {
    // dave_slab's drop of a marker hop as the twin flew it (seed 1, the
    // vehicle settled over the drop with the plate in its jaws): two
    // markers a cell aside and 0.85 m down, 59 px a side and 14° off
    // axis, and the carried plate 0.5 m under the camera, 101 px, its
    // white saturated under the lamp a few pixels from theirs.
    let scene = common::scene("dave_slab.ron");
    let grid = GridSpec::default();
    let mut twin = Twin::new(
        &scene.vehicle,
        &scene.water,
        200.0,
        Vector3::new(0.0, 0.0, 5.0),
    );
    let (depth, carried) = (0.848, 0.51);
    twin.spawn_marker(&grid, Vector3::new(-grid.pitch, 0.0, 0.0), FACE, 0);
    twin.spawn_marker(&grid, Vector3::new(0.0, -grid.pitch, 0.0), FACE, 1);
    twin.spawn_marker(&grid, Vector3::new(0.0, 0.0, depth - carried), FACE, 2);
    let ids = vec![
        scene.markers[0].id,
        scene.markers[1].id,
        scene.markers[2].id,
    ];
    let set = tidemark::render::MarkerSet {
        family: scene.family,
        ids: ids.clone(),
        side: scene.marker_size,
    };
    let settings = RenderSettings::for_scene(&scene);
    let mut r = Renderer::new(gpu(), &scene.camera, settings, &twin, set, 8).unwrap();
    let p = Vector3::new(0.0, 0.0, FACE + depth);
    let q = common::looking_down();
    let frame = r.render(&twin, &p, &q, 0, 0.0).unwrap();
    let truth = frame_truth(&twin, r.markers(), &scene.camera, &p, &q, 0, 0.0);
    // The truth: all three in view, none hidden, the carried one the
    // largest by far and the others where the flight saw them.
    assert_eq!(truth.markers.len(), 3);
    assert!(truth.markers.iter().all(|m| !m.occluded));
    let near = &truth.markers[2];
    assert!(near.side_px > 95.0 && near.off_axis_deg < 1.0, "{near:?}");
    for m in &truth.markers[..2] {
        assert!((55.0..65.0).contains(&m.side_px), "{m:?}");
        assert!((12.0..16.0).contains(&m.off_axis_deg), "{m:?}");
    }
    // The carried plate's quiet zone saturates; the far ones' is dim.
    let zone = |m: &tidemark::render::MarkerTruth| {
        let c: Vec<Vector2<f64>> = m.corners_px.iter().map(|c| Vector2::from(*c)).collect();
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        // The zone's midline: a cell outside the 7-cell marker's border.
        let mid: Vec<Vector2<f64>> = c
            .iter()
            .map(|k| centre + (k - centre) * 8.0 / 7.0)
            .collect();
        let mut v: Vec<u8> = (0..4)
            .flat_map(|i| {
                let (a, b) = (mid[i], mid[(i + 1) % 4]);
                (1..20).map(move |t| a + (b - a) * (t as f64 / 20.0))
            })
            .map(|p| {
                frame.pixels[p.y.round() as usize * frame.width as usize + p.x.round() as usize]
            })
            .collect();
        v.sort();
        v[v.len() / 2]
    };
    assert!(zone(near) >= 250, "carried: {}", zone(near));
    for m in &truth.markers[..2] {
        assert!(zone(m) < 130, "marker {}: {}", m.id, zone(m));
    }
    let det = Detector::new(Dictionary::of(scene.family), DetectorConfig::default());
    let found = det.detect(&gray(&frame), Some(&scene.camera));
    let (hits, _) = score(&found, &truth, 0.5, "beside the carried plate");
    for id in ids {
        assert!(hits.contains(&id), "marker {id} missed: found {hits:?}");
    }
}

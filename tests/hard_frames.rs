//! The detector on fisheye frames drawn by another method than the
//! renderer's: ray cast on the CPU (`common/drawn.rs`) from the markers' bit
//! tables and the camera model, with a seabed of gravel or sand, a lamp
//! falling to 40% at 80° off its axis, plates tilted to 45°, 0.25–1.6 m
//! away, 0.6 px of blur, 2 DN of noise and distractors (black squares with
//! white blobs, checkerboards). The seeds here are not those the detector
//! was tuned on (`cargo bench --bench detect -- --recall N` draws those).

mod common;

use common::drawn::{Caster, Floor, Layout, Look, Plate, Print, Seabed, Tally, random_scene};
use nalgebra::{Vector2, Vector3};
use tidemark::camera::default_camera;
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary};
use tidemark::scene::Family;

#[test]
fn the_caster_draws_the_marker_the_truth_says_where_the_camera_model_puts_it() {
    // The test set's own check, without the detector: one marker facing the
    // camera on its axis, 0.6 m away, in flat light with no blur or noise.
    let camera = default_camera();
    let caster = Caster::new(&camera);
    let dict = Dictionary::of(Family::ArucoOriginal);
    let (n, side, d) = (dict.printed_cells(), 0.1143, 0.6);
    let printed = side * n as f64 / dict.marker_cells() as f64;
    let cells = dict.cells(42).unwrap();
    let plate = Plate {
        print: Print::Marker {
            id: 42,
            cells: cells.clone(),
            n,
        },
        centre: Vector3::new(0.0, 0.0, d),
        right: Vector3::x(),
        down: Vector3::y(),
        printed,
        half: 0.125,
    };
    let seabed = Seabed {
        normal: Vector3::z(),
        depth: 1.5,
        floor: Floor::Flat,
        seed: 0,
    };
    let look = Look {
        gain: 0.0,
        lamp_edge: 1.0,
        daylight: 250.0,
        attenuation: 0.0,
        blur: 0.0,
        noise: 0.0,
    };
    let frame = caster.draw(std::slice::from_ref(&plate), &seabed, &look, 1);
    let m = &frame.markers[0];
    assert_eq!(m.id, 42);
    assert!(m.in_frame && !m.saturated);
    // Near the axis the fisheye is a pinhole: a side of f·s/d pixels (the
    // distortion's first term, k1 θ³, changes it by under 0.1% here).
    let want = camera.fx.min(camera.fy) * side / d;
    assert!(
        (m.shortest_side_px - want).abs() < 0.01 * want,
        "{} against {want}",
        m.shortest_side_px
    );
    // Top-left first, clockwise in the image as printed.
    assert!(m.corners[0].x < m.corners[1].x && m.corners[0].y < m.corners[3].y);
    // Every cell's centre reads the colour the dictionary prints there.
    for r in 0..n {
        for c in 0..n {
            let u = (c as f64 + 0.5) / n as f64;
            let v = (r as f64 + 0.5) / n as f64;
            let px = camera.project(&plate.at(u, v)).unwrap();
            let value =
                frame.pixels[px.y.round() as usize * frame.width as usize + px.x.round() as usize];
            let white = cells[r * n + c];
            assert_eq!(value > 120, white, "cell ({r}, {c}): {value}");
        }
    }
}

/// Scores the detector of `family` on `frames` drawn hard frames.
fn tally(family: Family, frames: u64, first_seed: u64) -> Tally {
    let camera = default_camera();
    let caster = Caster::new(&camera);
    let dict = Dictionary::of(family);
    let det = Detector::new(dict.clone(), DetectorConfig::default());
    let mut t = Tally::default();
    for k in 0..frames {
        let seed = first_seed + k;
        let (plates, seabed) = random_scene(&caster, &dict, &Layout::hard(), seed);
        let frame = caster.draw(&plates, &seabed, &Look::varied(k), seed);
        let found: Vec<(u32, [Vector2<f64>; 4])> = det
            .detect(&frame.gray(), Some(&camera))
            .iter()
            .map(|d| (d.id, d.corners))
            .collect();
        t.add(&frame.markers, &found);
    }
    eprintln!("{}: {}", family.name(), t.table());
    t
}

#[test]
fn on_hard_frames_far_off_the_axis_small_and_tilted_markers_are_found_with_true_corners() {
    // OpenCV's ArUco detector (subpixel refinement) on 40 such frames a
    // family found 94.6% (ArUco original) and 98.2% (36h11), 25 of 26
    // 36h11 markers of 12–20 px, with corners 0.5 px RMS off.
    for (family, seed) in [
        (Family::ArucoOriginal, 70_000),
        (Family::AprilTag36h11, 80_000),
    ] {
        let t = tally(family, 16, seed);
        let (found, findable) = t.found();
        assert!(findable >= 80, "{}: {findable} findable", family.name());
        assert!(t.false_positives.is_empty(), "{:?}", t.false_positives);
        assert!(t.recall() >= 0.97, "{}: {}", family.name(), t.table());
        for (k, &(f, n)) in t.by_angle.iter().enumerate() {
            assert!(
                n < 5 || f as f64 >= 0.9 * n as f64,
                "{}: off-axis bin {k}: {f}/{n}",
                family.name()
            );
        }
        let (f, n) = t.by_size[0];
        assert!(
            n >= 5 && f as f64 >= 0.85 * n as f64,
            "{}: 12–20 px: {f}/{n}",
            family.name()
        );
        // Where the white does not saturate, corners to a tenth of a pixel.
        let (rmse, _) = t.rmse();
        assert!(rmse <= 0.1, "{}: corner RMSE {rmse:.3} px", family.name());
        assert!(found > 0);
    }
}

#[test]
fn marker_free_frames_of_gravel_sand_and_distractors_give_no_detection() {
    let camera = default_camera();
    let caster = Caster::new(&camera);
    let detectors: Vec<Detector> = Family::ALL
        .iter()
        .map(|&f| Detector::new(Dictionary::of(f), DetectorConfig::default()))
        .collect();
    let dict = Dictionary::of(Family::ArucoOriginal);
    for k in 0..24u64 {
        let (plates, seabed) = random_scene(&caster, &dict, &Layout::marker_free(k), 90_000 + k);
        assert!(plates.len() >= 4, "frame {k}: {} distractors", plates.len());
        let frame = caster.draw(&plates, &seabed, &Look::varied(k), 90_000 + k);
        for det in &detectors {
            let found = det.detect(&frame.gray(), Some(&camera));
            assert!(
                found.is_empty(),
                "frame {k}, {}: {:?}",
                det.family().name(),
                found
                    .iter()
                    .map(|d| (d.id, d.corners[0]))
                    .collect::<Vec<_>>()
            );
        }
    }
}

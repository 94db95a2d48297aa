//! The detection field: where the detector finds a marker, measured on
//! rendered frames. The bundled fields are checked against the lamp's
//! physics (no contrast, no detection) and against a fresh measurement
//! with another seed and another spacing of the plates; the planner's "in
//! view" follows the field.

use nalgebra::Vector3;
use std::path::Path;
use tidemark::fiducial::DetectorConfig;
use tidemark::planning::{Unseen, World};
use tidemark::render::{FieldConfig, WaterLook, measure_field};
use tidemark::scene::{Family, Scene};
use tidemark::uncertainty::{DetectionField, Grid};

mod common;

/// The black–white contrast (DN) of a level marker at `r` (camera frame,
/// the camera looking straight down) by the lamp's law as the face shader
/// has it, worked here independently: radiance P·cos²θ (the beam)·cos θ
/// (incidence on a level face)/d² plus the light from above, both through
/// e^(−c·d) twice, times the exposure set for the working altitude.
fn contrast_dn(look: &WaterLook, altitude: f64, r: &Vector3<f64>) -> f64 {
    let d = r.norm();
    let cos = r.z / d;
    let exposure = look.exposure_for(altitude);
    let mut rgb = [0.0; 3];
    for (c, v) in rgb.iter_mut().enumerate() {
        let t = (-look.attenuation[c] * d).exp();
        let lamp = look.lamp_power * cos.powf(look.lamp_beam) * cos / (d * d) * t;
        *v = (0.85 - 0.04) * (lamp + look.ambient[c]) * t;
    }
    255.0 * exposure * tidemark::render::luminance(rgb)
}

#[test]
fn the_bundled_fields_find_nothing_where_the_lamp_leaves_no_contrast() {
    let look = WaterLook::default();
    let min_contrast = DetectorConfig::default().min_contrast;
    for family in Family::ALL {
        let f = DetectionField::default_for(family);
        let g = f.grid;
        let (mut dark, mut dark_found) = (0, 0);
        let (mut bright, mut bright_missed) = (0, 0);
        for k in 0..g.counts[2] {
            for j in 0..g.counts[1] {
                for i in 0..g.counts[0] {
                    let r = Vector3::new(g.coord(0, i), g.coord(1, j), g.coord(2, k));
                    let c = contrast_dn(&look, f.trials.altitude, &r);
                    let recall = f.recall_at(i, j, k);
                    let off_axis = (r.xy().norm() / r.z).atan().to_degrees();
                    if c < 0.75 * min_contrast {
                        dark += 1;
                        if recall > 0.05 {
                            dark_found += 1;
                        }
                    } else if c > 3.0 * min_contrast && off_axis < 45.0 && r.z > 0.35 {
                        // Bright, well inside the lens and clear of the
                        // vehicle's frame: the detector must find it.
                        bright += 1;
                        if recall < 0.9 {
                            bright_missed += 1;
                        }
                    }
                }
            }
        }
        assert!(
            dark > 100 && bright > 100,
            "{family:?}: {dark} dark, {bright} bright"
        );
        assert_eq!(
            dark_found, 0,
            "{family:?}: found where the contrast is below the threshold"
        );
        assert!(
            bright_missed * 100 <= bright,
            "{family:?}: {bright_missed} of {bright} bright points missed"
        );
    }
}

/// A scene of the default look (the lamp alone, no daylight) whose
/// markers are of `family`, counted in view by the bundled field.
fn lamp_only(family: Family) -> Scene {
    let text = format!(
        "(structure: Wall(length: 10, height: 2), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)], family: {family:?}, view: Detected), altitude: 0.6)"
    );
    Scene::parse(&text, Path::new("lamp_only.ron")).unwrap()
}

#[test]
fn a_fresh_measurement_agrees_with_the_bundled_fields() {
    // Every fourth point across, every third in depth: the plates 1 m
    // apart in a frame instead of 0.25 m, another seed.
    for scene in [
        lamp_only(Family::ArucoOriginal),
        lamp_only(Family::AprilTag36h11),
    ] {
        let family = scene.family;
        let bundled = scene.detection.clone().expect("a detection field");
        let b = bundled.grid;
        let grid = Grid {
            lo: b.lo,
            hi: b.hi,
            counts: [7, 7, 4],
            midpoints: false,
        };
        assert_eq!((b.counts[0] - 1) % 6, 0);
        assert_eq!((b.counts[2] - 1) % 3, 0);
        let mut config = FieldConfig::for_scene(&scene, 4);
        config.grid = grid;
        config.seed = 777;
        let fresh =
            measure_field(&scene, &config, &mut |_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(fresh.trials.frames, 4 * 4 * 4);
        let (mut sure, mut disagree) = (0, 0);
        for k in 0..4 {
            for j in 0..7 {
                for i in 0..7 {
                    let (bi, bj, bk) = (4 * i, 4 * j, 3 * k);
                    // Only where the bundled field is settled: the point
                    // and its neighbours all found, or all missed.
                    let mut around = Vec::new();
                    for (di, dj) in [(0i32, 0i32), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                        let (x, y) = (bi as i32 + di, bj as i32 + dj);
                        if x >= 0
                            && y >= 0
                            && (x as usize) < b.counts[0]
                            && (y as usize) < b.counts[1]
                        {
                            around.push(bundled.recall_at(x as usize, y as usize, bk));
                        }
                    }
                    let now = fresh.recall_at(i, j, k);
                    if around.iter().all(|&r| r == 1.0) {
                        sure += 1;
                        disagree += usize::from(now < 0.75);
                    } else if around.iter().all(|&r| r == 0.0) {
                        sure += 1;
                        disagree += usize::from(now > 0.25);
                    }
                }
            }
        }
        assert!(sure >= 100, "{family:?}: only {sure} settled points");
        assert!(
            disagree * 50 <= sure,
            "{family:?}: {disagree} of {sure} settled points disagree with a fresh measurement"
        );
        assert_eq!(fresh.trials.misreads, 0, "{family:?}");
    }
}

#[test]
fn the_planner_does_not_count_a_marker_where_the_detector_misses_it() {
    // The camera 0.6 m above marker 0's face, slid away from the other
    // markers in 1 cm steps: the marker stays in view until the field's
    // line, and the first place it is not, the reason is the detector's
    // recall there, not the lens, the sensor or the noise model's box
    // (which reaches 1.5 m to the side).
    let scene = lamp_only(Family::ArucoOriginal);
    let world = World::new(&scene);
    let face = scene.marker_face(&scene.markers[0].start);
    let f = scene
        .detection
        .as_ref()
        .expect("the default: the bundled field");
    let camera = |d: f64| face + Vector3::new(-d, 0.0, 0.6);
    let first_unseen = (0..150)
        .map(|c| c as f64 * 0.01)
        .find(|&d| world.look(&camera(d), 0, None).is_err())
        .expect("the marker leaves the view within 1.5 m");
    match world.look(&camera(first_unseen), 0, None) {
        Err(Unseen::Undetected(p)) => assert!(p < 1.0, "{p}"),
        other => panic!("{first_unseen} m: {other:?}"),
    }
    // The line lies where the lamp leaves the marker dim: 40–70° off the
    // axis, 0.5–1.6 m to the side at 0.6 m.
    let angle = first_unseen.atan2(0.6).to_degrees();
    assert!((40.0..70.0).contains(&angle), "{angle}°");
    let r = Vector3::new(first_unseen, 0.0, 0.6);
    assert!(
        !f.in_view(&r, scene.marker_size)
            && f.in_view(&(r - Vector3::new(0.01, 0.0, 0.0)), scene.marker_size)
    );
}

#[test]
fn a_scene_s_field_of_another_family_is_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("tidemark-field-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let field = dir.join("tags.json");
    std::fs::write(
        &field,
        DetectionField::default_for(Family::AprilTag36h11).to_json(),
    )
    .unwrap();
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron"))
            .unwrap()
            .replacen(
                "markers: (",
                "markers: (\n        view: Field(\"tags.json\"),",
                1,
            );
    let e = Scene::parse(&text, &dir.join("scene.ron"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("field `markers.view`") && e.contains("apriltag-36h11"),
        "{e}"
    );
    let ok = text.replace("tags.json", "aruco.json");
    std::fs::write(
        dir.join("aruco.json"),
        DetectionField::default_for(Family::ArucoOriginal).to_json(),
    )
    .unwrap();
    let scene = Scene::parse(&ok, &dir.join("scene.ron")).unwrap();
    assert_eq!(
        scene.detection,
        Some(DetectionField::default_for(Family::ArucoOriginal))
    );
    // The paper's simulations: the noise model's field alone.
    let paper = text.replace("view: Field(\"tags.json\")", "view: NoiseModel");
    assert!(
        Scene::parse(&paper, &dir.join("scene.ron"))
            .unwrap()
            .detection
            .is_none()
    );
    let e = Scene::parse(
        &text.replace("tags.json", "none.json"),
        &dir.join("scene.ron"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("none.json"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_plan_by_the_noise_model_is_checked_against_the_detector_too() {
    // two_hop counts markers by the noise model's field (and its 1.1 m
    // range); the detector check replays its plan as if they counted only
    // where the bundled field finds them, with the jaws at the load too,
    // which is what the checker says of the same plan in a scene that
    // counts by the field throughout. At the working altitude alone the
    // field sees two at more of its steps.
    let s = common::scene("two_hop.ron");
    assert!(s.detection.is_none());
    let p = tidemark::planning::plan(&s, s.cluster_radius).unwrap();
    let d = tidemark::planning::detector_check(&s, &p).expect("a noise-model scene");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/two_hop.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let by_field = Scene::parse(
        &text.replacen(
            "markers: (",
            "markers: (\n        view: Detected, counted: Throughout,",
            1,
        ),
        &path,
    )
    .unwrap();
    let c = tidemark::planning::check(&by_field, &p);
    assert_eq!(d.two_in_view, c.two_in_view);
    let mut working = by_field.clone();
    working.counted = tidemark::scene::Counted::Working;
    let w = tidemark::planning::check(&working, &p);
    assert!(
        w.two_in_view > c.two_in_view,
        "{} {}",
        w.two_in_view,
        c.two_in_view
    );
    assert!(
        d.short > 0 && d.two_in_view > 0.5 && d.two_in_view < 1.0,
        "{d:?}"
    );
    assert!(
        d.first_short
            .as_deref()
            .unwrap()
            .contains("where the detector finds"),
        "{d:?}"
    );
    assert!(tidemark::planning::detector_check(&by_field, &p).is_none());
}

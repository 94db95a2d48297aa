//! The offscreen fisheye camera, on whatever Vulkan device there is (in CI:
//! Mesa's lavapipe). Without a device these tests fail and say how to get
//! one.

use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use tidemark::camera::{KannalaBrandt, default_camera};
use tidemark::fiducial::marker_corners;
use tidemark::physics::Twin;
use tidemark::render::{
    Frame, MarkerSet, PRINT_WHITE, RemapAt, RenderSettings, Renderer, SensorNoise, Survey,
    WaterLook, frame_truth,
};
use tidemark::scene::{GridSpec, Scene};

mod common;
use common::{FACE, SIDE, camera_seeing, gpu, lone_marker};

fn markers() -> MarkerSet {
    common::markers(7)
}

fn renderer(twin: &Twin, settings: RenderSettings) -> Renderer {
    Renderer::new(gpu(), &default_camera(), settings, twin, markers(), 4).expect("renderer")
}

/// No noise, no vehicle frame, and a lamp whose beam is even across the
/// whole field, so markers far off the axis are lit too.
fn clean_settings() -> RenderSettings {
    let mut s = RenderSettings::for_camera(&default_camera());
    s.noise = SensorNoise::none();
    s.vehicle = false;
    s.altitude = 0.5;
    s.water.lamp_beam = 0.0;
    s
}

/// Bilinear sample of a mono frame at image point p (pixel centres at
/// integer coordinates).
fn sample(f: &Frame, p: &Vector2<f64>) -> f64 {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (ax, ay) = (p.x - x0, p.y - y0);
    let at = |x: f64, y: f64| {
        let (x, y) = (
            x.clamp(0.0, f.width as f64 - 1.0),
            y.clamp(0.0, f.height as f64 - 1.0),
        );
        f.at(x as u32, y as u32, 0) as f64
    };
    (1.0 - ay) * ((1.0 - ax) * at(x0, y0) + ax * at(x0 + 1.0, y0))
        + ay * ((1.0 - ax) * at(x0, y0 + 1.0) + ax * at(x0 + 1.0, y0 + 1.0))
}

/// The unit normal of the plane through the origin that best fits the
/// bearings (least squares: the scatter matrix's smallest eigenvector).
fn plane_normal(bearings: &[Vector3<f64>]) -> Vector3<f64> {
    let mut s = Matrix3::zeros();
    for b in bearings {
        s += b * b.transpose();
    }
    let e = s.symmetric_eigen();
    let i = e.eigenvalues.imin();
    e.eigenvectors.column(i).into_owned()
}

/// Corners of the marker located in the image by edge fitting, independent
/// of any detector: along each side of the black border, scan lines across
/// the border–quiet-zone edge (from the true pose) give the 50 % crossing of
/// the intensity profile; the crossings' bearings fit the plane through the
/// camera that contains that side; adjacent planes meet in a corner's ray.
fn fitted_corners(
    frame: &Frame,
    camera: &KannalaBrandt,
    camera_from_marker: &dyn Fn(&Vector3<f64>) -> Vector3<f64>,
) -> [Vector2<f64>; 4] {
    let corners = marker_corners(SIDE);
    let cell = SIDE / 7.0;
    let centre = Vector3::zeros();
    let mut normals = Vec::new();
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        let along = b - a;
        let mid = 0.5 * (a + b);
        let outward = (mid - centre).normalize();
        let mut bearings = Vec::new();
        for k in 0..15 {
            let t = 0.15 + 0.7 * k as f64 / 14.0;
            let p = a + t * along;
            let inner = camera.project(&camera_from_marker(&(p - 0.7 * cell * outward)));
            let outer = camera.project(&camera_from_marker(&(p + 0.7 * cell * outward)));
            let (Some(inner), Some(outer)) = (inner, outer) else {
                continue;
            };
            let n = 64;
            let profile: Vec<f64> = (0..=n)
                .map(|j| sample(frame, &(inner + (outer - inner) * (j as f64 / n as f64))))
                .collect();
            let black = profile[..8].iter().sum::<f64>() / 8.0;
            let white = profile[n - 7..].iter().sum::<f64>() / 8.0;
            assert!(
                white - black > 20.0,
                "edge {i} at {t:.2}: contrast {black:.0}..{white:.0} too low"
            );
            let half = 0.5 * (black + white);
            let j = (0..n)
                .find(|&j| profile[j] < half && profile[j + 1] >= half)
                .expect("the profile crosses half way");
            let s = (j as f64 + (half - profile[j]) / (profile[j + 1] - profile[j])) / n as f64;
            let px = inner + (outer - inner) * s;
            bearings.push(camera.unproject(&px).expect("inside the field"));
        }
        assert!(bearings.len() >= 10, "edge {i} mostly outside the image");
        normals.push(plane_normal(&bearings));
    }
    // Corner i lies on sides i−1 and i.
    [0, 1, 2, 3].map(|i| {
        let predicted = camera_from_marker(&corners[i]);
        let mut d = normals[(i + 3) % 4].cross(&normals[i]);
        if d.dot(&predicted) < 0.0 {
            d = -d;
        }
        camera.project(&d).expect("corner in the field")
    })
}

#[test]
fn rendered_corners_land_on_the_projection_across_the_field() {
    // The default antialiasing (2×2 samples in the remap) and MSAA faces
    // sampled once, on faces of the default size (1.25 texels a pixel at
    // the centre) and on faces of 2·f (a texel a pixel there).
    let f = default_camera().fx.max(default_camera().fy);
    for (msaa, supersample, face) in [(1, 4, None), (4, 1, None), (1, 4, Some(2.0 * f))] {
        let mut s = clean_settings();
        s.msaa = msaa;
        s.supersample = supersample;
        s.face_size = face.map(|t: f64| t.ceil() as u32);
        corners_across_the_field(s);
    }
}

fn corners_across_the_field(settings: RenderSettings) {
    let twin = lone_marker();
    let mut r = renderer(&twin, settings);
    // (off-axis °, azimuth °, direction to the camera, roll): facing the
    // camera, or turned from it.
    let poses: Vec<(f64, f64, Vector3<f64>, f64)> = vec![
        (0.0, 0.0, Vector3::z(), 0.3),
        (20.0, 30.0, Vector3::z(), 0.0),
        (40.0, 200.0, Vector3::new(0.3, 0.2, 1.0), 0.7),
        (55.0, 120.0, Vector3::z(), 1.1),
        (65.0, 0.0, Vector3::new(-0.2, 0.0, 1.0), 0.2),
        (72.0, 180.0, Vector3::z(), 0.0),
        // 80° off the axis, towards the image's corners: along its long
        // side the default camera's 80° lies 650 px out of 720, and the
        // marker's far edge and quiet zone beyond the image's edge.
        (80.0, 35.0, Vector3::z(), 0.4),
        (80.0, 215.0, Vector3::new(0.1, 0.3, 1.0), 0.0),
    ];
    let mut cameras: Vec<(String, Vector3<f64>, UnitQuaternion<f64>)> = poses
        .iter()
        .map(|&(off, az, toward, roll)| {
            let (p, q) = camera_seeing(off, az, 0.5, toward, roll);
            (format!("{off}° off axis"), p, q)
        })
        .collect();
    // Looking straight down from 0.6 m at markers up to 45° off axis: the
    // floor markers of a survey.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    for x in [0.2, 0.45, 0.6] {
        cameras.push((
            format!("floor marker at x = {x}"),
            Vector3::new(x, 0.1, FACE + 0.6),
            down,
        ));
    }
    let camera = r.camera().clone();
    let mut worst: f64 = 0.0;
    for (k, (what, p, q)) in cameras.iter().enumerate() {
        let frame = r.render(&twin, p, q, k as u64, 0.0).expect("frame");
        let camera_from_marker = |m: &Vector3<f64>| {
            let world = m + Vector3::new(0.0, 0.0, FACE + 2e-4);
            q.inverse() * (world - p)
        };
        let fitted = fitted_corners(&frame, &camera, &camera_from_marker);
        for (i, c) in marker_corners(SIDE).iter().enumerate() {
            let truth = camera
                .project(&camera_from_marker(c))
                .expect("corner projects");
            let e = (fitted[i] - truth).norm();
            assert!(e < 0.5, "{what}, corner {i}: {e:.3} px from the projection");
            worst = worst.max(e);
        }
    }
    let s = r.settings();
    eprintln!(
        "MSAA {}, remap samples {}, faces of {} px: {} poses, worst corner error {worst:.3} px",
        s.msaa,
        s.supersample,
        r.face_size(),
        cameras.len()
    );
}

#[test]
fn the_sidecar_lists_what_is_in_view_and_flags_occlusion() {
    let mut twin = lone_marker();
    let grid = GridSpec::default();
    // Two blocks stacked beside the plate, taller than its face.
    twin.spawn_block(&grid, Vector3::new(grid.pitch, 0.0, 0.0));
    twin.spawn_block(&grid, Vector3::new(grid.pitch, 0.0, grid.layer));
    twin.step();
    let r = renderer(&twin, clean_settings());
    let camera = r.camera().clone();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    // Straight above: in view, not occluded; corners as projected.
    let p = Vector3::new(0.0, 0.0, FACE + 0.6);
    let t = frame_truth(&twin, &markers(), &camera, &p, &down, 0, 0.0);
    assert_eq!(t.markers.len(), 1);
    let m = &t.markers[0];
    assert_eq!((m.id, m.family.as_str()), (7, "aruco-original"));
    assert!(!m.occluded);
    for i in 0..4 {
        let w = Vector3::from(m.corners_world[i]);
        let px = camera.project(&(down.inverse() * (w - p))).unwrap();
        assert!((px - Vector2::from(m.corners_px[i])).norm() < 1e-9);
    }
    // Corner order: top-left, top-right, bottom-right, bottom-left of the
    // marker (+y up), clockwise as the camera sees its face.
    let c = m.corners_px.map(Vector2::from);
    let cross = (c[1] - c[0]).perp(&(c[2] - c[1]));
    assert!(cross > 0.0, "clockwise in image coordinates (y down)");
    // Low on the far side of the block: the block is in the way.
    let p = Vector3::new(3.0 * grid.pitch, 0.0, FACE + 0.1);
    let look = UnitQuaternion::rotation_between(&Vector3::z(), &(-Vector3::x())).unwrap();
    let t = frame_truth(&twin, &markers(), &camera, &p, &look, 1, 0.0);
    assert_eq!(t.markers.len(), 1, "still inside the field");
    assert!(t.markers[0].occluded);
    // Behind the camera: not listed.
    let t = frame_truth(
        &twin,
        &markers(),
        &camera,
        &Vector3::new(0.0, 0.0, FACE + 0.6),
        &UnitQuaternion::identity(),
        2,
        0.0,
    );
    assert!(t.markers.is_empty());
}

#[test]
fn water_attenuates_and_veils_as_beer_lambert_says() {
    // Lamp off, light from above only, RGB: a white cell facing up at
    // distance d reads ρ A e^{−cd} + B (1 − e^{−cd}) per channel.
    let twin = lone_marker();
    let mut s = clean_settings();
    s.mono = false;
    s.water = WaterLook {
        attenuation: [0.37, 0.0865, 0.0392],
        backscatter: [0.10, 0.20, 0.30],
        ambient: [0.50, 0.60, 0.70],
        lamp_power: 0.0,
        caustics: 0.0,
        exposure: Some(1.0),
        ..WaterLook::default()
    };
    let water = s.water.clone();
    let mut r = renderer(&twin, s);
    let camera = r.camera().clone();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    // Distances where the quiet zone (one cell) spans at least 3 pixels.
    for (k, d) in [0.3, 0.8, 1.6].iter().enumerate() {
        let p = Vector3::new(0.0, 0.0, FACE + d);
        let frame = r.render(&twin, &p, &down, k as u64, 0.0).expect("frame");
        // The middle of the quiet zone's left strip.
        let w = Vector3::new(-0.5 * SIDE * 8.0 / 7.0, 0.0, FACE);
        let px = camera.project(&(down.inverse() * (w - p))).unwrap();
        for c in 0..3 {
            let t = (-water.attenuation[c] * d).exp();
            let expect = PRINT_WHITE * water.ambient[c] * t + water.backscatter[c] * (1.0 - t);
            let got = frame.at(px.x.round() as u32, px.y.round() as u32, c as u32) as f64 / 255.0;
            assert!(
                (got - expect).abs() < 2.5 / 255.0,
                "d = {d} m, channel {c}: {got:.4} vs {expect:.4}"
            );
        }
        // Open water (nothing along the ray, 1 rad off the axis) reads the
        // veil alone.
        let (x, y) = (
            (camera.cx + camera.fx).round() as u32,
            camera.cy.round() as u32,
        );
        for c in 0..3 {
            let got = frame.at(x, y, c as u32) as f64 / 255.0;
            assert!(
                (got - water.backscatter[c]).abs() < 2.5 / 255.0,
                "veil, channel {c}: {got:.4}"
            );
        }
    }
}

#[test]
fn daylight_falls_with_depth_below_the_surface_as_e_to_the_minus_k_d_depth() {
    // Lamp off, daylight only, RGB: a white cell facing up D m below the
    // surface and d m from the camera reads ρ E e^{−K_d D} e^{−cd} +
    // B (1 − e^{−cd}) per channel, E the radiance just below the surface.
    let twin = lone_marker();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let d = 0.8;
    let p = Vector3::new(0.0, 0.0, FACE + d);
    let w = Vector3::new(-0.5 * SIDE * 8.0 / 7.0, 0.0, FACE);
    for depth in [0.0, 2.0, 5.0] {
        let mut s = clean_settings();
        s.mono = false;
        s.water = WaterLook {
            attenuation: [0.37, 0.0865, 0.0392],
            backscatter: [0.02, 0.04, 0.05],
            ambient: [0.9, 0.9, 0.9],
            ambient_attenuation: [0.35, 0.064, 0.019],
            surface: FACE + depth,
            lamp_power: 0.0,
            caustics: 0.0,
            exposure: Some(1.0),
            ..WaterLook::default()
        };
        let water = s.water.clone();
        let mut r = renderer(&twin, s);
        let camera = r.camera().clone();
        let frame = r.render(&twin, &p, &down, 0, 0.0).expect("frame");
        let px = camera.project(&(down.inverse() * (w - p))).unwrap();
        for c in 0..3 {
            let t = (-water.attenuation[c] * d).exp();
            let sky = water.ambient[c] * (-water.ambient_attenuation[c] * depth).exp();
            let expect = PRINT_WHITE * sky * t + water.backscatter[c] * (1.0 - t);
            let got = frame.at(px.x.round() as u32, px.y.round() as u32, c as u32) as f64 / 255.0;
            assert!(
                (got - expect).abs() < 2.5 / 255.0,
                "{depth} m deep, channel {c}: {got:.4} vs {expect:.4}"
            );
        }
    }
    // A scene's daylight reaches the renderer; a bad one is refused by
    // name.
    let text = |d: &str| {
        format!(
            "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)]), daylight: Some(({d})))"
        )
    };
    let path = std::path::Path::new("day.ron");
    let scene = Scene::parse(&text("surface_radiance: (7.0, 7.0, 7.0), depth: 2.5"), path).unwrap();
    let s = RenderSettings::for_scene(&scene);
    assert_eq!((s.water.ambient, s.water.surface), ([7.0; 3], 2.5));
    assert_eq!(s.water.ambient_attenuation, [0.35, 0.064, 0.019]);
    let e = Scene::parse(&text("depth: -1.0"), path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("day.ron: field `daylight.depth`"), "{e}");
}

#[test]
fn sensor_noise_has_the_model_sigma_and_follows_the_seed() {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 0);
    let (p, q) = survey.advance_to(0.0);
    let markers = survey.markers.clone();
    let mk = |noise: SensorNoise, seed: u64| {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.width = 480;
        s.height = 360;
        s.noise = noise;
        s.seed = seed;
        s.altitude = scene.altitude;
        Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers.clone(), 8).expect("renderer")
    };
    let clean = mk(SensorNoise::none(), 1)
        .render(&survey.twin, &p, &q, 3, 0.0)
        .unwrap();
    let model = SensorNoise::default();
    let mut noisy_r = mk(model.clone(), 1);
    let noisy = noisy_r.render(&survey.twin, &p, &q, 3, 0.0).unwrap();
    let again = noisy_r.render(&survey.twin, &p, &q, 3, 0.0).unwrap();
    assert_eq!(
        noisy.pixels, again.pixels,
        "same seed and frame, same picture"
    );
    let next = noisy_r.render(&survey.twin, &p, &q, 4, 0.0).unwrap();
    assert_ne!(noisy.pixels, next.pixels, "another frame, other noise");
    let other = mk(model.clone(), 2)
        .render(&survey.twin, &p, &q, 3, 0.0)
        .unwrap();
    assert_ne!(noisy.pixels, other.pixels, "another seed, other noise");
    // Residuals binned by the clean value: mean 0, σ² = read² + shot +
    // the two roundings (1/12 DN² each).
    let mut bins = [(0.0f64, 0.0f64, 0usize); 8];
    for (c, n) in clean.pixels.iter().zip(&noisy.pixels) {
        let v = *c as f64;
        if !(12.0..=240.0).contains(&v) {
            continue;
        }
        let b = ((v / 32.0) as usize).min(7);
        let r = *n as f64 - v;
        bins[b].0 += r;
        bins[b].1 += r * r;
        bins[b].2 += 1;
    }
    let mut checked = 0;
    for (b, (sum, sq, n)) in bins.iter().enumerate() {
        if *n < 3000 {
            continue;
        }
        let mean = sum / *n as f64;
        let var = sq / *n as f64 - mean * mean;
        let mid = 32.0 * b as f64 + 16.0;
        let expect = model.sigma(mid).powi(2) + 1.0 / 6.0;
        assert!(mean.abs() < 0.15, "bin {b}: mean residual {mean:.3} DN");
        assert!(
            (var / expect - 1.0).abs() < 0.15,
            "bin {b}: variance {var:.3} vs {expect:.3} DN²"
        );
        checked += 1;
    }
    assert!(checked >= 1, "no populated bin");
}

/// One frame of the survey's twin from a fresh renderer with `settings`,
/// at the pose `at`.
fn survey_frame(
    scene: &Scene,
    survey: &Survey,
    settings: RenderSettings,
    at: (&Vector3<f64>, &UnitQuaternion<f64>),
    frame: u64,
    time: f64,
) -> Frame {
    let markers = survey.markers.clone();
    Renderer::new(gpu(), &scene.camera, settings, &survey.twin, markers, 16)
        .expect("renderer")
        .render(&survey.twin, at.0, at.1, frame, time)
        .expect("frame")
}

fn golden_frame() -> Frame {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 4);
    let (p, q) = survey.advance_to(0.5);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.width = 360;
    s.height = 270;
    s.noise = SensorNoise::none();
    s.altitude = scene.altitude;
    let markers = survey.markers.clone();
    let mut r =
        Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers, 16).expect("renderer");
    r.render(&survey.twin, &p, &q, 0, 0.5).expect("frame")
}

#[test]
fn the_golden_frame_still_looks_the_same() {
    let path = std::path::Path::new("tests/data/golden_wall.png");
    let frame = golden_frame();
    if std::env::var_os("TIDEMARK_BLESS").is_some() {
        std::fs::write(path, frame.png()).unwrap();
    }
    let golden = image::open(path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (TIDEMARK_BLESS=1 cargo test --test render golden writes it)",
                path.display()
            )
        })
        .to_luma8();
    assert_eq!(
        (golden.width(), golden.height()),
        (frame.width, frame.height)
    );
    let mut diffs: Vec<u8> = golden
        .as_raw()
        .iter()
        .zip(&frame.pixels)
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
    diffs.sort_unstable();
    let p99 = diffs[diffs.len() * 99 / 100];
    assert!(
        mean < 1.0 && p99 <= 12,
        "mean |Δ| {mean:.3} DN, 99th percentile {p99} DN"
    );
    // The frame is not blank: markers (black and white) are in it.
    let (lo, hi) = frame
        .pixels
        .iter()
        .fold((255, 0), |(l, h), &v| (v.min(l), v.max(h)));
    assert!(hi > 120 && lo < 10, "range {lo}..{hi}");
}

#[test]
fn one_sample_where_a_pixel_spans_a_texel_and_a_quarter_stays_within_grey_levels_of_two_by_two() {
    // The wall as the survey sees it at the camera's full size, without
    // noise: 2×2 everywhere against the default split.
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 8);
    let (p, q) = survey.advance_to(1.0);
    let frame = |spread: f64| {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.noise = SensorNoise::none();
        s.altitude = scene.altitude;
        s.single_sample_spread = spread;
        survey_frame(&scene, &survey, s, (&p, &q), 0, 1.0)
    };
    let all = frame(0.0);
    let split = frame(RenderSettings::for_camera(&scene.camera).single_sample_spread);
    let mut diffs: Vec<u8> = all
        .pixels
        .iter()
        .zip(&split.pixels)
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let changed = diffs.iter().filter(|&&d| d > 0).count() as f64 / diffs.len() as f64;
    let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
    diffs.sort_unstable();
    let p999 = diffs[diffs.len() * 999 / 1000];
    let max = diffs[diffs.len() - 1];
    eprintln!(
        "changed {changed:.4}, mean |Δ| {mean:.4} DN, 99.9th percentile {p999} DN, max {max} DN"
    );
    // Measured: 0.9% of pixels change, mean 0.018 DN, 99.9th percentile
    // 4 DN; the largest (23 DN) are texel-sharp edges that 2×2 would have
    // softened. With a spread of 1 the largest change is 1 DN.
    assert!(changed > 0.0, "the split took one sample nowhere");
    assert!(
        changed < 0.03 && mean < 0.05 && p999 <= 6 && max <= 40,
        "{changed:.4} changed, mean |Δ| {mean:.4} DN, 99.9th percentile {p999}, max {max}"
    );
}

#[test]
fn the_host_remap_makes_the_frames_the_shader_makes() {
    // The wall as the survey sees it, through the shader's remap and the
    // host's, each from the same faces: mono with sensor noise, mono 2×2
    // everywhere, one sample a pixel, and RGB. They differ only where the
    // two round a bilinear weight or the output differently: by 1 DN, or
    // where both roundings stack, 2 (one value of the RGB frame's 1.17
    // million, with the plates as wide as their print).
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 8);
    let (p, q) = survey.advance_to(1.5);
    let configs: [(&str, bool, u32, f64, bool); 4] = [
        ("default", true, 4, 1.25, true),
        ("2x2 everywhere", true, 4, 0.0, false),
        ("one sample", true, 1, 1.25, false),
        ("RGB", false, 4, 1.25, true),
    ];
    for (name, mono, supersample, spread, noise) in configs {
        let frame = |at: RemapAt| {
            let mut s = RenderSettings::for_camera(&scene.camera);
            s.width = 720;
            s.height = 540;
            s.mono = mono;
            s.supersample = supersample;
            s.single_sample_spread = spread;
            if !noise {
                s.noise = SensorNoise::none();
            }
            s.seed = 3;
            s.altitude = scene.altitude;
            s.remap = at;
            survey_frame(&scene, &survey, s, (&p, &q), 5, 1.5)
        };
        let device = frame(RemapAt::Device);
        let host = frame(RemapAt::Host);
        assert_eq!(device.pixels.len(), host.pixels.len(), "{name}");
        let diffs: Vec<u8> = device
            .pixels
            .iter()
            .zip(&host.pixels)
            .map(|(a, b)| a.abs_diff(*b))
            .collect();
        let off = diffs.iter().filter(|&&d| d > 0).count() as f64 / diffs.len() as f64;
        let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
        let max = *diffs.iter().max().unwrap();
        let over_one = diffs.iter().filter(|&&d| d > 1).count();
        eprintln!(
            "{name}: {off:.5} of values differ, mean |Δ| {mean:.5} DN, max {max} DN \
             ({over_one} over 1 DN)"
        );
        assert!(
            off < 0.05 && mean < 0.05 && max <= 2 && over_one <= 1,
            "{name}: {off:.5} of values differ, mean |Δ| {mean:.5} DN, max {max} DN \
             ({over_one} over 1 DN)"
        );
        // Not a blank or constant frame on either side.
        let bright = host.pixels.iter().filter(|&&v| v > 120).count();
        let dark = host.pixels.iter().filter(|&&v| v < 10).count();
        assert!(
            bright > 1000 && dark > 1000,
            "{name}: {bright} bright, {dark} dark"
        );
    }
}

#[test]
fn pixels_outside_the_lens_field_are_black_and_sizes_are_checked() {
    let twin = lone_marker();
    let mut s = clean_settings();
    s.width = 288;
    s.height = 216;
    let mut r = renderer(&twin, s);
    let camera = r.camera().clone();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let f = r
        .render(&twin, &Vector3::new(0.0, 0.0, 1.0), &down, 0, 0.0)
        .unwrap();
    let mut outside = 0;
    for y in 0..f.height {
        for x in 0..f.width {
            // Every corner of the pixel beyond the field: the pixel is black.
            let all_out = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)]
                .iter()
                .all(|(dx, dy)| {
                    camera
                        .unproject(&Vector2::new(x as f64 + dx, y as f64 + dy))
                        .is_none()
                });
            if all_out {
                assert_eq!(f.at(x, y, 0), 0, "({x}, {y}) is outside the field");
                outside += 1;
            }
        }
    }
    assert!(
        outside > 100,
        "the default lens field leaves the sensor's corners dark"
    );
    for (w, h) in [(0, 100), (100, 0), (1 << 20, 100)] {
        let mut s = clean_settings();
        s.width = w;
        s.height = h;
        let e = Renderer::new(gpu(), &default_camera(), s, &twin, markers(), 4);
        assert!(e.is_err(), "{w}x{h} accepted");
    }
}

#[test]
fn a_submitted_frame_shows_the_world_as_it_was_while_physics_goes_on() {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 2);
    let (p, q) = survey.advance_to(0.0);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.width = 320;
    s.height = 240;
    s.altitude = scene.altitude;
    let markers = survey.markers.clone();
    let mut r = Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers, 8).unwrap();
    let now = r.render(&survey.twin, &p, &q, 9, 0.0).unwrap();
    r.submit(&survey.twin, &p, &q, 9, 0.0).unwrap();
    // The physics steps on meanwhile (a second of it) and the vehicle moves.
    let moved = survey.advance_to(1.0);
    let late = r.collect().unwrap();
    assert_eq!(late.pixels, now.pixels, "the frame of the submitted state");
    let after = r.render(&survey.twin, &moved.0, &moved.1, 9, 1.0).unwrap();
    assert_ne!(after.pixels, now.pixels);
    assert!(r.collect().is_err(), "nothing left in flight");
}

#[test]
fn with_the_remap_on_the_host_two_frames_fly_at_once_and_land_in_order() {
    // Frame 9 at the survey's first pose, frame 10 at its pose a second
    // later: submitted back to back, the second drawn into the other
    // readback buffer while the first waits, each comes back as it does
    // alone (its own pose, its own sensor noise), oldest first.
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 2);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.width = 320;
    s.height = 240;
    s.altitude = scene.altitude;
    s.remap = RemapAt::Host;
    let markers = survey.markers.clone();
    let mut r = Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers, 8).unwrap();
    assert_eq!((r.remap(), r.max_in_flight()), (RemapAt::Host, 2));
    let (p0, q0) = survey.advance_to(0.0);
    let alone0 = r.render(&survey.twin, &p0, &q0, 9, 0.0).unwrap();
    r.submit(&survey.twin, &p0, &q0, 9, 0.0).unwrap();
    let (p1, q1) = survey.advance_to(1.0);
    r.submit(&survey.twin, &p1, &q1, 10, 1.0).unwrap();
    assert_eq!(r.in_flight(), 2);
    let first = r.collect().unwrap();
    let second = r.collect().unwrap();
    assert_eq!(r.in_flight(), 0);
    let alone1 = r.render(&survey.twin, &p1, &q1, 10, 1.0).unwrap();
    assert_eq!(first.pixels, alone0.pixels, "the older frame first");
    assert_eq!(second.pixels, alone1.pixels);
    assert_ne!(first.pixels, second.pixels);
    // A third submit with two in flight collects (and drops) the oldest.
    r.submit(&survey.twin, &p0, &q0, 9, 0.0).unwrap();
    r.submit(&survey.twin, &p1, &q1, 10, 1.0).unwrap();
    r.submit(&survey.twin, &p0, &q0, 11, 0.0).unwrap();
    assert_eq!(r.in_flight(), 2);
    assert_eq!(r.collect().unwrap().pixels, alone1.pixels);
    // The shader's remap keeps one in flight.
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.width = 320;
    s.height = 240;
    s.remap = RemapAt::Device;
    let markers = survey.markers.clone();
    let r = Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers, 8).unwrap();
    assert_eq!((r.remap(), r.max_in_flight()), (RemapAt::Device, 1));
}

#[test]
fn on_a_cpu_device_the_remap_runs_on_the_host_by_default() {
    // lavapipe (the device of a machine without a GPU) is a CPU device:
    // `Auto` puts the remap on the host's cores there, and on a GPU in
    // the shader.
    let g = gpu();
    let cpu = g.adapter.device_type == wgpu::DeviceType::Cpu;
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let survey = Survey::new(&scene, 0);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.width = 160;
    s.height = 120;
    assert_eq!(s.remap, RemapAt::Auto);
    let markers = survey.markers.clone();
    let r = Renderer::new(g, &scene.camera, s, &survey.twin, markers, 8).unwrap();
    let expected = if cpu { RemapAt::Host } else { RemapAt::Device };
    assert_eq!(r.remap(), expected);
    assert_eq!(RemapAt::Auto.on(wgpu::DeviceType::Cpu), RemapAt::Host);
    assert_eq!(
        RemapAt::Auto.on(wgpu::DeviceType::DiscreteGpu),
        RemapAt::Device
    );
    assert_eq!(RemapAt::Device.on(wgpu::DeviceType::Cpu), RemapAt::Device);
    assert_eq!(RemapAt::parse("auto"), Some(RemapAt::Auto));
    assert_eq!(RemapAt::parse("gpu"), None);
}

#[test]
fn caustics_move_with_time_and_only_then() {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 0);
    let (p, q) = survey.advance_to(0.0);
    let frames = |caustics: f64| {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.width = 320;
        s.height = 240;
        s.noise = SensorNoise::none();
        s.altitude = scene.altitude;
        s.water.caustics = caustics;
        let mut r = common::survey_renderer(&scene, &survey, s);
        let a = r.render(&survey.twin, &p, &q, 0, 0.0).unwrap();
        let b = r.render(&survey.twin, &p, &q, 0, 2.0).unwrap();
        (a, b)
    };
    let (a, b) = frames(0.0);
    assert_eq!(a.pixels, b.pixels, "no caustics: time changes nothing");
    let (c, d) = frames(0.8);
    let changed = c
        .pixels
        .iter()
        .zip(&d.pixels)
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        changed > 1000,
        "caustics play over the floor: {changed} pixels changed"
    );
    assert_ne!(a.pixels, c.pixels);
}

#[test]
fn a_rendered_source_processes_frames_in_the_order_it_exposed_them() {
    // The mission exposes the next frame before it processes the last (the
    // camera's latency, during which the device renders): the same two
    // frames of the wall's survey, processed one at a time and with the
    // second exposed first, give the same observations.
    use tidemark::localization::{Rendered, Source};
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let source = |survey: &Survey| {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.altitude = scene.altitude;
        let markers = survey.markers.clone();
        Rendered::new(
            Renderer::new(gpu(), &scene.camera, s, &survey.twin, markers, 16).expect("renderer"),
        )
    };
    let (t0, t1) = (0.0, 2.0);
    let mut survey = Survey::new(&scene, 8);
    let mut at_once = source(&survey);
    survey.advance_to(t0);
    let first = at_once.observe(&survey.twin, 0, t0).expect("frame 0");
    survey.advance_to(t1);
    let second = at_once.observe(&survey.twin, 1, t1).expect("frame 1");
    assert!(
        first.len() >= 2 && second.len() >= 2,
        "{first:?} {second:?}"
    );
    assert_ne!(first, second);

    let mut survey = Survey::new(&scene, 8);
    let mut late = source(&survey);
    survey.advance_to(t0);
    late.expose(&survey.twin, 0, t0).expect("frame 0");
    survey.advance_to(t1);
    late.expose(&survey.twin, 1, t1).expect("frame 1");
    assert_eq!(late.process().expect("frame 0"), first);
    assert_eq!(late.process().expect("frame 1"), second);
    assert!(late.process().is_err(), "nothing is left to process");
}

#[test]
fn a_textured_seabed_changes_the_floor_alone_and_the_markers_read_as_on_a_flat_one() {
    use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
    use tidemark::scene::Seabed;
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene");
    let mut survey = Survey::new(&scene, 4);
    let (p, q) = survey.advance_to(0.0);
    let frame_of = |seabed: Seabed| {
        let mut s = RenderSettings::for_camera(&scene.camera);
        s.noise = SensorNoise::none();
        s.altitude = scene.altitude;
        s.seabed = seabed;
        // Daylight enough to see the floor by.
        s.water.ambient = [0.4, 0.4, 0.4];
        survey_frame(&scene, &survey, s, (&p, &q), 0, 0.0)
    };
    let flat = frame_of(Seabed::Flat);
    let sand = frame_of(Seabed::Sand);
    let gravel = frame_of(Seabed::Gravel);
    // Where each differs from the flat floor, and by how much.
    let differ = |f: &Frame| -> Vec<usize> {
        (0..f.pixels.len())
            .filter(|&k| f.pixels[k].abs_diff(flat.pixels[k]) > 2)
            .collect()
    };
    let (on_sand, on_gravel) = (differ(&sand), differ(&gravel));
    let n = flat.pixels.len();
    assert!(
        on_sand.len() > n / 50 && on_gravel.len() > n / 50,
        "{} {}",
        on_sand.len(),
        on_gravel.len()
    );
    assert_ne!(sand.pixels, gravel.pixels);
    // The textures vary the floor about its mean reflectance: over the
    // pixels they change, the mean stays within a quarter of the flat one's.
    for (f, k, what) in [(&sand, &on_sand, "sand"), (&gravel, &on_gravel, "gravel")] {
        let mean = |g: &Frame| k.iter().map(|&i| g.pixels[i] as f64).sum::<f64>() / k.len() as f64;
        let ratio = mean(f) / mean(&flat);
        assert!((0.75..1.25).contains(&ratio), "{what}: {ratio}");
    }
    // Nothing but the floor changes: the markers (well inside their
    // borders) are the same pixels, and read the same.
    let truth = frame_truth(&survey.twin, &survey.markers, &scene.camera, &p, &q, 0, 0.0);
    assert!(truth.markers.len() >= 3);
    let w = flat.width as usize;
    for m in &truth.markers {
        let c: Vec<Vector2<f64>> = m.corners_px.iter().map(|&c| Vector2::from(c)).collect();
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        for t in 0..=20 {
            for s in 0..=20 {
                let (a, b) = (t as f64 / 20.0, s as f64 / 20.0);
                let top = c[0] + (c[1] - c[0]) * a;
                let bottom = c[3] + (c[2] - c[3]) * a;
                let x = centre + (top + (bottom - top) * b - centre) * 0.8;
                let k = x.y.round() as usize * w + x.x.round() as usize;
                assert_eq!(gravel.pixels[k], flat.pixels[k], "marker {} at {x:?}", m.id);
            }
        }
    }
    let det = Detector::new(Dictionary::of(scene.family), DetectorConfig::default());
    let read = |f: &Frame| {
        let g = Gray {
            width: f.width,
            height: f.height,
            pixels: &f.pixels,
        };
        det.detect(&g, Some(&scene.camera))
    };
    let (a, b) = (read(&flat), read(&gravel));
    assert_eq!(a.len(), truth.markers.len());
    assert_eq!(
        a.iter().map(|d| d.id).collect::<Vec<_>>(),
        b.iter().map(|d| d.id).collect::<Vec<_>>()
    );
    for (x, y) in a.iter().zip(&b) {
        for i in 0..4 {
            assert!((x.corners[i] - y.corners[i]).norm() < 0.05, "{x:?} {y:?}");
        }
    }
}

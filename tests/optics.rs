//! What an exposure adds to the rendered frame: the blur of the vehicle's
//! motion over the exposure time, and marine snow lit by the lamp. Judged
//! against what they are physically — the exposure's integral of instant
//! frames, and the lamp's law on a matte sphere written out here — not
//! against the renderer's own shortcut. On whatever Vulkan device there is
//! (in CI: Mesa's lavapipe).

use nalgebra::{UnitQuaternion, Vector3};
use tidemark::camera::default_camera;
use tidemark::physics::Twin;
use tidemark::render::{
    Frame, RenderSettings, Renderer, SNOW_NEAR, SensorNoise, Survey, particles,
};
use tidemark::scene::{MarineSnow, Scene};

mod common;
use common::{FACE, gpu, lone_marker, looking_down};

fn wall() -> Scene {
    Scene::load(std::path::Path::new("scenes/wall.ron")).expect("scene")
}

fn mean_abs(a: &[f64], b: &[f64], on: &[usize]) -> f64 {
    on.iter().map(|&k| (a[k] - b[k]).abs()).sum::<f64>() / on.len().max(1) as f64
}

fn as_f64(f: &Frame) -> Vec<f64> {
    f.pixels.iter().map(|&v| v as f64).collect()
}

/// Half the wall's camera each way (a quarter of the pixels), noiseless,
/// the cube faces drawn with 4× MSAA and twice the default texels, so that
/// an edge moves smoothly with the camera rather than a face texel at a
/// time.
fn quarter(scene: &Scene) -> RenderSettings {
    let mut s = RenderSettings::for_scene(scene);
    s.width = scene.camera.width / 2;
    s.height = scene.camera.height / 2;
    s.noise = SensorNoise::none();
    s.msaa = 4;
    s.face_size = Some(640);
    s
}

#[test]
fn motion_blur_is_the_mean_of_the_instants_of_the_exposure() {
    let scene = wall();
    let mut survey = Survey::new(&scene, 4);
    survey.advance_to(0.0);
    let (body, q) = survey.twin.pose();
    // Spinning fast, rolling and pitching a little, drifting: up to 15 px
    // of smear at the image's edge over 8 ms (at half size).
    let (v, w) = (
        Vector3::new(0.15, -0.08, 0.04),
        Vector3::new(0.3, -0.25, 6.0),
    );
    survey.twin.set_vehicle_velocity(&v, &w);
    let (p, r) = survey.twin.camera_pose();
    let t_exp = 0.008;
    let mut blur_settings = quarter(&scene);
    blur_settings.exposure_time = t_exp;
    let markers = survey.markers.clone();
    let mut blurring = Renderer::new(
        gpu(),
        &scene.camera,
        blur_settings,
        &survey.twin,
        markers.clone(),
        16,
    )
    .expect("renderer");
    let blurred = as_f64(
        &blurring
            .render(&survey.twin, &p, &r, 0, 0.0)
            .expect("frame"),
    );
    // The exposure's integral: instant frames at 32 times across it, the
    // vehicle (and the camera and skids it carries) where its velocity
    // takes it by then.
    let mut sharp_renderer = Renderer::new(
        gpu(),
        &scene.camera,
        quarter(&scene),
        &survey.twin,
        markers,
        16,
    )
    .expect("renderer");
    let sharp = as_f64(
        &sharp_renderer
            .render(&survey.twin, &p, &r, 0, 0.0)
            .expect("frame"),
    );
    let n = 32;
    let mut integral = vec![0.0; sharp.len()];
    for k in 0..n {
        let t = t_exp * ((k as f64 + 0.5) / n as f64 - 0.5);
        let turn = UnitQuaternion::from_scaled_axis(q * w * t);
        survey.twin.place_vehicle(&(body + v * t), &(turn * q));
        let (pk, rk) = survey.twin.camera_pose();
        let f = sharp_renderer
            .render(&survey.twin, &pk, &rk, 0, 0.0)
            .expect("frame");
        for (i, &px) in f.pixels.iter().enumerate() {
            integral[i] += px as f64 / n as f64;
        }
    }
    // Where the motion shows: the instant frame differs from the integral.
    let moving: Vec<usize> = (0..sharp.len())
        .filter(|&k| (sharp[k] - integral[k]).abs() > 6.0)
        .collect();
    assert!(
        moving.len() > sharp.len() / 200,
        "{} pixels moved",
        moving.len()
    );
    let smear = mean_abs(&sharp, &integral, &moving);
    let error = mean_abs(&blurred, &integral, &moving);
    let all: Vec<usize> = (0..sharp.len()).collect();
    let error_all = mean_abs(&blurred, &integral, &all);
    let smear_all = mean_abs(&sharp, &integral, &all);
    assert!(smear > 10.0, "the motion smears by {smear:.2} grey levels");
    // What is left is the resampling of one 8-bit frame along the paths
    // (about 2 grey levels at the moving edges, whatever the smear).
    assert!(
        error < 0.15 * smear && error_all < 0.4 * smear_all,
        "blur off the integral by {error:.2} (the smear {smear:.2}), {error_all:.3} over the frame (the smear {smear_all:.3})"
    );
}

#[test]
fn a_still_camera_s_exposure_time_changes_nothing_and_a_moving_one_s_blurs_only_with_one() {
    let scene = wall();
    let mut survey = Survey::new(&scene, 4);
    survey.advance_to(0.0);
    let (p, r) = survey.twin.camera_pose();
    let frame = |survey: &Survey, exposure_time: f64| {
        let mut s = quarter(&scene);
        s.exposure_time = exposure_time;
        Renderer::new(
            gpu(),
            &scene.camera,
            s,
            &survey.twin,
            survey.markers.clone(),
            16,
        )
        .expect("renderer")
        .render(&survey.twin, &p, &r, 0, 0.0)
        .expect("frame")
    };
    let (b, q) = survey.twin.pose();
    survey.twin.place_vehicle(&b, &q);
    assert_eq!(frame(&survey, 0.005).pixels, frame(&survey, 0.0).pixels);
    survey
        .twin
        .set_vehicle_velocity(&Vector3::new(0.1, 0.0, 0.0), &Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(frame(&survey, 0.0).pixels, frame(&survey, 0.0).pixels);
    assert_ne!(frame(&survey, 0.005).pixels, frame(&survey, 0.0).pixels);
}

/// The lone marker from 0.5 m above, in snow of 1 cm particles, with the
/// scene's default lamp (cos² beam) and an exposure that keeps the nearest
/// particles below full scale; no vehicle frame, no noise.
fn snowy(seed: u64) -> (Twin, RenderSettings, MarineSnow, Vector3<f64>) {
    let snow = MarineSnow {
        density: 300.0,
        diameter: 0.01,
        albedo: 0.5,
        sinking: 0.0,
        reach: 1.5,
    };
    let mut s = RenderSettings::for_camera(&default_camera());
    s.noise = SensorNoise::none();
    s.vehicle = false;
    s.water.exposure = Some(0.05);
    s.seed = seed;
    s.snow = Some(snow.clone());
    (lone_marker(), s, snow, Vector3::new(0.0, 0.0, FACE + 0.5))
}

#[test]
fn a_snow_particle_shines_as_a_matte_sphere_under_the_lamp_and_hides_behind_the_plate() {
    let (mut twin, settings, snow, p) = snowy(3);
    // The broad phase learns the plate (line-of-sight queries).
    twin.step();
    let q = looking_down();
    let camera = default_camera();
    let with = Renderer::new(
        gpu(),
        &camera,
        settings.clone(),
        &twin,
        common::markers(7),
        4,
    )
    .expect("renderer")
    .render(&twin, &p, &q, 0, 0.0)
    .expect("frame");
    let mut clear = settings.clone();
    clear.snow = None;
    let without = Renderer::new(gpu(), &camera, clear, &twin, common::markers(7), 4)
        .expect("renderer")
        .render(&twin, &p, &q, 0, 0.0)
        .expect("frame");
    let water = &settings.water;
    let gain = water.exposure.unwrap();
    // Every particle near the camera, where the test can tell its pixel.
    struct Seen {
        px: nalgebra::Vector2<f64>,
        radius: f64,
        r: f64,
        hidden: bool,
        world: Vector3<f64>,
    }
    let seen: Vec<Seen> = particles(&snow, &p, 0.0, settings.seed)
        .into_iter()
        .filter_map(|x| {
            let c = q.inverse() * (x - p);
            let r = c.norm();
            if !(SNOW_NEAR..snow.reach).contains(&r) {
                return None;
            }
            let px = camera.project(&c)?;
            // Those whose disc may reach into the frame.
            let margin = 40.0;
            if px.x < -margin
                || px.y < -margin
                || px.x > camera.width as f64 + margin
                || px.y > camera.height as f64 + margin
            {
                return None;
            }
            // Near the axis the fisheye is a pinhole of focal length fx to
            // within a few percent (θ_d ≈ θ): the disc's radius f·(d/2)/r.
            let radius = camera.fx * 0.5 * snow.diameter / r;
            Some(Seen {
                px,
                radius,
                r,
                hidden: twin.line_blocked(&p, &x, &[]),
                world: x,
            })
        })
        .collect();
    let apart = |a: &Seen| {
        seen.iter()
            .all(|b| std::ptr::eq(a, b) || (a.px - b.px).norm() > a.radius + b.radius + 3.0)
    };
    let at = |f: &Frame, s: &Seen| f.at(s.px.x.round() as u32, s.px.y.round() as u32, 0) as f64;
    let inside = |s: &&Seen| camera.contains(&s.px.map(f64::round));
    let mut checked = 0;
    for s in seen.iter().filter(|s| !s.hidden && apart(s)).filter(inside) {
        let c = q.inverse() * (s.world - p);
        let off_axis = (c.x.hypot(c.y)).atan2(c.z);
        if off_axis > 25f64.to_radians() || s.radius < 2.5 {
            continue;
        }
        // A Lambertian sphere lit from the eye: the lamp's irradiance at it
        // (P·cos²θ/r², through e^(−c r) of water) times the albedo and the
        // mean cosine 2/3 over the disc; the light from above on its
        // upper half; back through the same water, over its veil.
        let beam = c.z / s.r;
        let sky = water.ambient_at(s.world.z);
        let rgb: Vec<f64> = (0..3)
            .map(|k| {
                let t = (-water.attenuation[k] * s.r).exp();
                let lamp = water.lamp_power * beam * beam / (s.r * s.r) * t * 2.0 / 3.0;
                let above = sky[k] * (0.55 + 0.45 * (2.0 / 3.0) * beam);
                snow.albedo * (lamp + above) * t + water.backscatter[k] * (1.0 - t)
            })
            .collect();
        let expect = (0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]) * gain * 255.0;
        let got = at(&with, s);
        assert!(
            (got - expect).abs() < 1.5,
            "particle {:.3} m away at {:?}: {got} against {expect:.2}",
            s.r,
            s.px
        );
        checked += 1;
    }
    assert!(checked >= 10, "{checked} particles checked");
    // Behind the plate they are not drawn: the pixel of a hidden particle
    // (away from any other) is the clear frame's.
    let mut behind = 0;
    for s in seen.iter().filter(|s| s.hidden && apart(s)).filter(inside) {
        assert!(
            (at(&with, s) - at(&without, s)).abs() <= 1.0,
            "a hidden particle drawn at {:?}",
            s.px
        );
        behind += 1;
    }
    assert!(behind >= 3, "{behind} hidden particles checked");
    // And nothing else changes: every changed pixel lies on a visible
    // particle's disc.
    let w = with.width as usize;
    for (k, (&a, &b)) in with.pixels.iter().zip(&without.pixels).enumerate() {
        if a.abs_diff(b) <= 1 {
            continue;
        }
        let (x, y) = ((k % w) as f64, (k / w) as f64);
        // The fisheye's scale grows off the axis (θ/sin θ across, up to
        // about 1.6 at 90°): the pinhole radius, generously widened.
        let at_px = nalgebra::Vector2::new(x, y);
        let near = seen
            .iter()
            .any(|s| !s.hidden && (s.px - at_px).norm() < s.radius * 1.7 + 2.0);
        assert!(near, "pixel ({x}, {y}) changed with no particle on it");
    }
}

#[test]
fn snow_follows_the_seed_and_a_scene_gives_it_to_the_renderer() {
    let (mut twin, settings, _, p) = snowy(3);
    twin.step();
    let q = looking_down();
    let frame = |seed: u64| {
        let mut s = settings.clone();
        s.seed = seed;
        Renderer::new(gpu(), &default_camera(), s, &twin, common::markers(7), 4)
            .expect("renderer")
            .render(&twin, &p, &q, 0, 0.0)
            .expect("frame")
            .pixels
    };
    assert_eq!(frame(3), frame(3));
    assert_ne!(frame(3), frame(4));
    // A scene's snow and exposure time reach the renderer; bad ones are
    // refused by file and field.
    let text = |rest: &str| {
        format!(
            "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)]), {rest})"
        )
    };
    let path = std::path::Path::new("snowy.ron");
    let scene = Scene::parse(
        &text("snow: Some((density: 50, sinking: 0.002)), exposure_time: 0.004"),
        path,
    )
    .expect("scene");
    let s = RenderSettings::for_scene(&scene);
    let snow = s.snow.expect("snow");
    assert_eq!(
        (snow.density, snow.sinking, snow.diameter),
        (50.0, 0.002, 0.001)
    );
    assert_eq!(s.exposure_time, 0.004);
    for (rest, field) in [
        ("snow: Some((density: -1))", "snow.density"),
        ("snow: Some((diameter: 0))", "snow.diameter"),
        ("snow: Some((albedo: 1.5))", "snow.albedo"),
        ("snow: Some((reach: 20))", "snow.reach"),
        ("snow: Some((density: 90000, reach: 5))", "snow.density"),
        ("exposure_time: -0.001", "exposure_time"),
        ("exposure_time: 0.5", "exposure_time"),
    ] {
        let e = Scene::parse(&text(rest), path).unwrap_err().to_string();
        assert!(
            e.contains(&format!("snowy.ron: field `{field}`")),
            "{rest}: {e}"
        );
    }
    let e = Scene::parse(&text("snow: Some((depth: 1))"), path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("snowy.ron") && e.contains("depth"), "{e}");
}

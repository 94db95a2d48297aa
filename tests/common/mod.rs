//! Helpers shared by the tests.
#![allow(dead_code)]

pub mod drawn;

use nalgebra::{UnitQuaternion, Vector3};
use tidemark::physics::Twin;
use tidemark::render::{Gpu, MarkerSet};
use tidemark::scene::{Family, GridSpec, VehicleParams, WaterParams};

pub const SIDE: f64 = 0.1143;
pub const FACE: f64 = 0.25;

/// A bundled scene's path, by file name, as the command line takes it.
pub fn scene_path(name: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
        .display()
        .to_string()
}

/// A fresh, empty folder under the temporary folder for one test.
pub fn scratch(test: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tidemark-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The binary, run to its end.
pub fn tidemark(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// A bundled scene, by file name.
pub fn scene(name: &str) -> tidemark::scene::Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name);
    tidemark::scene::Scene::load(&path).expect("a bundled scene loads")
}

/// The Vulkan device, or a failure that says how to get one.
pub fn gpu() -> Gpu {
    match Gpu::new() {
        Ok(g) => g,
        Err(e) => panic!("{e}"),
    }
}

/// A twin holding one marker plate with its underside at the origin,
/// nothing else: no foundation, no floor.
pub fn lone_marker() -> Twin {
    let mut t = Twin::new(
        &VehicleParams::default(),
        &WaterParams::default(),
        200.0,
        Vector3::new(0.0, 0.0, 5.0),
    );
    t.spawn_marker(&GridSpec::default(), Vector3::zeros(), FACE, 0);
    t
}

/// The lone marker's set: ArUco original, this id.
pub fn markers(id: u32) -> MarkerSet {
    MarkerSet {
        family: Family::ArucoOriginal,
        ids: vec![id],
        side: SIDE,
    }
}

/// The camera pose that sees the lone marker's centre at `off_axis` degrees
/// from its axis, azimuth `azimuth` in the image, from `distance` m away
/// along the direction `toward` (world, from the marker to the camera),
/// rolled by `roll` about the line of sight.
pub fn camera_seeing(
    off_axis: f64,
    azimuth: f64,
    distance: f64,
    toward: Vector3<f64>,
    roll: f64,
) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let centre = Vector3::new(0.0, 0.0, FACE);
    let (a, z) = (off_axis.to_radians(), azimuth.to_radians());
    let b = Vector3::new(a.sin() * z.cos(), a.sin() * z.sin(), a.cos());
    let toward = toward.normalize();
    let q = UnitQuaternion::rotation_between(&b, &(-toward)).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(-toward), roll) * q;
    (centre + distance * toward, q)
}

/// Looking straight down (camera z along world −z).
pub fn looking_down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// A renderer of a survey's twin with these settings (room for 64 bodies).
pub fn survey_renderer(
    scene: &tidemark::scene::Scene,
    survey: &tidemark::render::Survey,
    settings: tidemark::render::RenderSettings,
) -> tidemark::render::Renderer {
    tidemark::render::Renderer::new(
        gpu(),
        &scene.camera,
        settings,
        &survey.twin,
        survey.markers.clone(),
        64,
    )
    .expect("renderer")
}

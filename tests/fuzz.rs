//! Every reader on mutated and random input: each ends in `Ok` or its typed
//! error, never a panic. The seeds are the repository's own valid files
//! (and PNGs encoded here); each case applies a few byte mutations (flip,
//! delete, insert, duplicate a run, truncate) or is random bytes outright.

use proptest::prelude::*;
use proptest::test_runner::Config;
use std::path::{Path, PathBuf};
use tidemark::camera::{default_camera, parse_camera};
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Family, Gray};
use tidemark::localization::detect_markers;
use tidemark::planning::Plan;
use tidemark::scene::Scene;
use tidemark::uncertainty::NoiseModel;

/// Cases per reader and kind of input.
const CASES: u32 = 1500;

fn config() -> Config {
    Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(root().join(rel)).expect("the seed file is in the repository")
}

/// One byte mutation: (where, what, how) — the position taken modulo the
/// length, the byte inserted or xored in, the kind of change.
type Mutation = (u32, u8, u8);

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec((any::<u32>(), any::<u8>(), 0u8..5), 1..8)
}

fn mutate(seed: &[u8], list: &[Mutation]) -> Vec<u8> {
    let mut out = seed.to_vec();
    for &(at, byte, how) in list {
        if out.is_empty() {
            out.push(byte);
            continue;
        }
        let i = at as usize % out.len();
        match how {
            0 => out[i] ^= byte.max(1),
            1 => {
                let end = (i + 1 + byte as usize % 16).min(out.len());
                out.drain(i..end);
            }
            2 => out.insert(i, byte),
            3 => {
                let end = (i + 1 + byte as usize % 32).min(out.len());
                let run: Vec<u8> = out[i..end].to_vec();
                out.splice(i..i, run);
            }
            _ => out.truncate(i),
        }
    }
    out
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn scene_path() -> PathBuf {
    root().join("scenes/two_hop.ron")
}

fn two_hop() -> Scene {
    Scene::load(&scene_path()).expect("the bundled scene loads")
}

/// A plan file of the bundled scene, as `tidemark plan --out` writes it.
fn plan_json(scene: &Scene) -> String {
    let plan = tidemark::planning::plan(scene, scene.cluster_radius).expect("it plans");
    plan.to_json()
}

fn random_png(width: u32, height: u32, pixels: &[u8]) -> Vec<u8> {
    let img = image::GrayImage::from_fn(width, height, |x, y| {
        image::Luma([pixels[((y * width + x) as usize) % pixels.len()]])
    });
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .expect("a PNG encodes");
    out
}

/// What `tidemark detect` does with an image file's bytes.
fn detect_png(bytes: &[u8]) -> usize {
    let Ok(img) = image::load_from_memory(bytes) else {
        return 0;
    };
    let img = img.to_luma8();
    let (width, height) = img.dimensions();
    let gray = Gray {
        width,
        height,
        pixels: img.as_raw(),
    };
    let detector = Detector::new(
        Dictionary::of(Family::ArucoOriginal),
        DetectorConfig::default(),
    );
    let camera = default_camera();
    let model = NoiseModel::default_model();
    detect_markers(&detector, &gray, &camera, 0.1143, &model).len()
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn scene_files_mutated(list in mutations()) {
        let seed = read("scenes/two_hop.ron");
        let _ = Scene::parse(&text(&mutate(&seed, &list)), &scene_path());
    }

    #[test]
    fn scene_files_random(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = Scene::parse(&text(&bytes), &scene_path());
    }

    #[test]
    fn camera_files_mutated(list in mutations(), which in 0usize..3) {
        let file = ["assets/cameras/blackfly_senko.yaml",
            "assets/cameras/blackfly_senko_ros.yaml",
            "assets/cameras/blackfly_senko_kalibr.yaml"][which];
        let seed = read(file);
        let _ = parse_camera(&text(&mutate(&seed, &list)), Path::new(file));
    }

    #[test]
    fn camera_files_random(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = parse_camera(&text(&bytes), Path::new("random.yaml"));
    }

    #[test]
    fn noise_models_mutated(list in mutations()) {
        let seed = read("assets/noise_model.json");
        let _ = NoiseModel::from_json(&text(&mutate(&seed, &list)), Path::new("noise.json"));
    }

    #[test]
    fn noise_models_random(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = NoiseModel::from_json(&text(&bytes), Path::new("noise.json"));
    }

    #[test]
    fn png_frames_mutated(list in mutations(), width in 1u32..40, height in 1u32..40,
                          pixels in prop::collection::vec(any::<u8>(), 1..64)) {
        let seed = random_png(width, height, &pixels);
        detect_png(&mutate(&seed, &list));
    }

    #[test]
    fn png_frames_random(width in 1u32..64, height in 1u32..64,
                         pixels in prop::collection::vec(any::<u8>(), 1..256)) {
        // Valid PNGs of any content: the detector on noise finds nothing
        // it cannot decode, and never panics.
        detect_png(&random_png(width, height, &pixels));
    }
}

/// The plan reader needs its scene: one loaded for every case.
#[test]
fn plan_files_mutated_and_random() {
    let scene = two_hop();
    let seed = plan_json(&scene).into_bytes();
    let path = Path::new("plan.json");
    assert!(
        Plan::from_json(&text(&seed), path, &scene).is_ok(),
        "the seed reads"
    );
    let mut runner = proptest::test_runner::TestRunner::new(config());
    runner
        .run(&mutations(), |list| {
            let _ = Plan::from_json(&text(&mutate(&seed, &list)), path, &scene);
            Ok(())
        })
        .unwrap();
    runner
        .run(&prop::collection::vec(any::<u8>(), 0..400), |bytes| {
            let _ = Plan::from_json(&text(&bytes), path, &scene);
            Ok(())
        })
        .unwrap();
}

/// The seeds themselves read, so the mutations start from valid files.
#[test]
fn the_seeds_read() {
    assert!(Scene::parse(&text(&read("scenes/two_hop.ron")), &scene_path()).is_ok());
    for f in [
        "assets/cameras/blackfly_senko.yaml",
        "assets/cameras/blackfly_senko_ros.yaml",
        "assets/cameras/blackfly_senko_kalibr.yaml",
    ] {
        assert!(parse_camera(&text(&read(f)), Path::new(f)).is_ok(), "{f}");
    }
    assert!(NoiseModel::from_json(&text(&read("assets/noise_model.json")), Path::new("n")).is_ok());
    assert!(image::load_from_memory(&random_png(8, 8, &[0, 255])).is_ok());
}

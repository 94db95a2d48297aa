//! The detector on frames from the renderer, scored against the frames'
//! ground truth (the sidecar's projected corners).

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
use tidemark::render::{Gpu, RenderSettings, Renderer, Survey, frame_truth};
use tidemark::scene::{Family, Scene};

fn gpu() -> Gpu {
    Gpu::new().unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn survey_frames_detected() {
    let scene = Scene::load(std::path::Path::new("scenes/wall.ron")).unwrap();
    let mut survey = Survey::new(&scene, 6);
    let (p0, q0) = survey.advance_to(0.0);
    let mut s = RenderSettings::for_camera(&scene.camera);
    s.altitude = scene.altitude;
    let mut r = Renderer::new(
        gpu(),
        &scene.camera,
        s,
        &survey.twin,
        survey.markers.clone(),
        16,
    )
    .unwrap();
    let det = Detector::new(
        Dictionary::of(Family::ArucoOriginal),
        DetectorConfig::default(),
    );
    let camera = r.camera().clone();
    let mut found = 0;
    let mut total = 0;
    let mut sq = 0.0;
    let mut n = 0;
    for k in 0..6 {
        let t = k as f64 * 2.0;
        let (p, q) = if k == 0 {
            (p0, q0)
        } else {
            survey.advance_to(t)
        };
        let f = r.render(&survey.twin, &p, &q, k, t).unwrap();
        let truth = frame_truth(&survey.twin, r.markers(), &camera, &p, &q, k, t);
        let img = Gray {
            width: f.width,
            height: f.height,
            pixels: &f.pixels,
        };
        let d = det.detect(&img, Some(&camera));
        eprintln!(
            "frame {k}: truth {:?}, detected {:?}",
            truth.markers.iter().map(|m| m.id).collect::<Vec<_>>(),
            d.iter()
                .map(|d| (d.id, d.hamming, (d.margin * 100.0).round()))
                .collect::<Vec<_>>()
        );
        for m in &truth.markers {
            total += 1;
            if let Some(dd) = d.iter().find(|dd| dd.id == m.id) {
                found += 1;
                for i in 0..4 {
                    let e = (dd.corners[i] - Vector2::from(m.corners_px[i])).norm_squared();
                    sq += e;
                    n += 1;
                }
            }
        }
    }
    eprintln!(
        "recall {found}/{total}, corner rmse {:.3}",
        (sq / n.max(1) as f64).sqrt()
    );
    let _ = (UnitQuaternion::<f64>::identity(), Vector3::<f64>::zeros());
}

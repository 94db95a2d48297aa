//! Single-thread costs of the noise model's pieces: one square-marker pose
//! solve (the unit of calibration work), Algorithm 2 for three readings plus
//! Algorithm 1 fusing them (the localization loop's per-tick cost), and C*.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use std::hint::black_box;
use tidemark::camera::default_camera;
use tidemark::fiducial::{marker_corners, solve_square_bearings};
use tidemark::rng::{gaussian, stream};
use tidemark::uncertainty::{
    NoiseModel, Reading, certainty, floor_marker_rotation, fuse, predict_covariance,
};

fn pose_solve(c: &mut Criterion) {
    let camera = default_camera();
    let r = Vector3::new(0.5, 0.3, 1.2);
    let rot = floor_marker_rotation();
    let clean: Vec<Vector2<f64>> = marker_corners(0.1143)
        .iter()
        .map(|m| camera.project(&(rot * m + r)).unwrap())
        .collect();
    let mut rng = stream(1, 0);
    let sets: Vec<[Vector3<f64>; 4]> = (0..256)
        .map(|_| {
            std::array::from_fn(|i| {
                camera
                    .unproject(
                        &(clean[i] + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * 0.5),
                    )
                    .unwrap()
            })
        })
        .collect();
    let mut k = 0;
    c.bench_function("pose_solve_square_bearings", |b| {
        b.iter(|| {
            k = (k + 1) % sets.len();
            black_box(solve_square_bearings(black_box(&sets[k]), 0.1143).unwrap())
        })
    });
    let pixels: Vec<Vector2<f64>> = (0..256)
        .map(|i| clean[i % 4] + Vector2::new(0.1 * (i % 7) as f64, 0.2))
        .collect();
    let mut j = 0;
    c.bench_function("unproject_4_corners", |b| {
        b.iter(|| {
            j = (j + 4) % pixels.len();
            black_box([0, 1, 2, 3].map(|i| camera.unproject(&pixels[j + i]).unwrap()))
        })
    });
}

fn predict_and_fuse(c: &mut Criterion) {
    let model = NoiseModel::default_model();
    let rs = [
        Vector3::new(0.4, -0.2, 1.1),
        Vector3::new(-0.6, 0.3, 1.2),
        Vector3::new(0.1, 0.7, 0.9),
    ];
    c.bench_function("predict_covariance_x3_plus_fuse", |b| {
        b.iter(|| {
            let readings = black_box(rs).map(|r| Reading {
                position: r,
                covariance: predict_covariance(&r, &model, model.lambda_i),
            });
            black_box(fuse(&readings).unwrap())
        })
    });
    let fused = fuse(&rs.map(|r| Reading {
        position: r,
        covariance: predict_covariance(&r, &model, model.lambda_i),
    }))
    .unwrap();
    c.bench_function("certainty_c_star", |b| {
        b.iter(|| black_box(certainty(black_box(&fused.covariance), 0.02)))
    });
}

criterion_group!(benches, pose_solve, predict_and_fuse);
criterion_main!(benches);

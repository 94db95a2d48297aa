//! The cube around the camera: its faces' rotations and sizes, which faces
//! and parts of them the image needs, and where a pixel's bearing falls on
//! them.

use crate::camera::KannalaBrandt;
use nalgebra::{Matrix3, Vector2, Vector3};

/// Rotations `face_from_camera` of the cube's faces, in texture-layer order
/// +X −X +Y −Y +Z −Z (rows: the face's x, y, z axes in the camera frame).
/// The same table as `sample_faces` in shaders/fisheye.wgsl.
pub(super) fn face_rotation(face: usize) -> Matrix3<f64> {
    let rows: [[f64; 9]; 6] = [
        [0., 0., -1., 0., 1., 0., 1., 0., 0.],
        [0., 0., 1., 0., 1., 0., -1., 0., 0.],
        [1., 0., 0., 0., 0., -1., 0., 1., 0.],
        [1., 0., 0., 0., 0., 1., 0., -1., 0.],
        [1., 0., 0., 0., 1., 0., 0., 0., 1.],
        [-1., 0., 0., 0., 1., 0., 0., 0., -1.],
    ];
    Matrix3::from_row_slice(&rows[face])
}

/// The face a camera-frame direction falls on (the largest component).
pub(super) fn face_of(d: &Vector3<f64>) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { 0 } else { 1 }
    } else if a.y >= a.z {
        if d.y > 0.0 { 2 } else { 3 }
    } else if d.z > 0.0 {
        4
    } else {
        5
    }
}

/// Tan of a face's half-angle: 45° plus a margin of a few face pixels, so
/// bilinear samples near a face's edge never read past it.
pub(super) fn face_tan(size: u32) -> f64 {
    1.0 + 6.0 / size as f64
}

/// Default pixels across a cube face per output pixel of focal length. A
/// face's texels span 2/N rad at its middle and the fisheye's pixels 1/f
/// rad, so at 1.6·f the image's centre has 1.25 texels a pixel and beyond
/// 26° off axis at most one: 36% fewer texels than 2·f to draw, for the
/// same localization (the README gives the measured speed and accuracy).
pub const DEFAULT_FACE_TEXELS: f64 = 1.6;

/// Near and far planes of the faces, m.
pub(super) const NEAR: f64 = 0.005;
pub(super) const FAR: f64 = 300.0;

/// The camera's intrinsics for another output size (each axis scaled).
pub fn scaled_camera(camera: &KannalaBrandt, width: u32, height: u32) -> KannalaBrandt {
    let (sx, sy) = (
        width as f64 / camera.width as f64,
        height as f64 / camera.height as f64,
    );
    // Pixel centres at integer coordinates: scale about the image's corner
    // at (−½, −½).
    KannalaBrandt {
        fx: camera.fx * sx,
        fy: camera.fy * sy,
        skew: camera.skew * sx,
        cx: (camera.cx + 0.5) * sx - 0.5,
        cy: (camera.cy + 0.5) * sy - 0.5,
        width,
        height,
        ..camera.clone()
    }
}

/// Which faces the camera's image needs and the part of each (scissor: x,
/// y, w, h in face pixels), found by unprojecting the image's pixel corners.
pub(super) fn face_coverage(camera: &KannalaBrandt, size: u32) -> Vec<(usize, [u32; 4])> {
    let tan = face_tan(size);
    let mut lo = [[f64::INFINITY; 2]; 6];
    let mut hi = [[f64::NEG_INFINITY; 2]; 6];
    let step = 2usize;
    let mut visit = |x: f64, y: f64| {
        if let Some(d) = camera.unproject(&Vector2::new(x, y)) {
            let f = face_of(&d);
            let q = face_rotation(f) * d;
            let u = (0.5 + 0.5 * q.x / (q.z * tan)) * size as f64;
            let v = (0.5 + 0.5 * q.y / (q.z * tan)) * size as f64;
            lo[f] = [lo[f][0].min(u), lo[f][1].min(v)];
            hi[f] = [hi[f][0].max(u), hi[f][1].max(v)];
        }
    };
    let (w, h) = (camera.width as usize, camera.height as usize);
    for j in (0..=h).step_by(step).chain([h]) {
        for i in (0..=w).step_by(step).chain([w]) {
            visit(i as f64 - 0.5, j as f64 - 0.5);
        }
    }
    let margin = 4.0;
    let mut out = Vec::new();
    for f in 0..6 {
        if lo[f][0] > hi[f][0] {
            continue;
        }
        let x0 = (lo[f][0] - margin).floor().clamp(0.0, size as f64) as u32;
        let y0 = (lo[f][1] - margin).floor().clamp(0.0, size as f64) as u32;
        let x1 = (hi[f][0] + margin).ceil().clamp(0.0, size as f64) as u32;
        let y1 = (hi[f][1] + margin).ceil().clamp(0.0, size as f64) as u32;
        if x1 > x0 && y1 > y0 {
            out.push((f, [x0, y0, x1 - x0, y1 - y0]));
        }
    }
    out
}

/// A pixel's unit bearing and θ, continued past the valid field up to
/// where the model folds (`limit`); `None` beyond.
pub(super) fn pixel_bearing(
    camera: &KannalaBrandt,
    x: f64,
    y: f64,
    limit: f64,
) -> Option<(Vector3<f64>, f64)> {
    let (mx, my) = camera.normalized(&Vector2::new(x, y));
    let td = (mx * mx + my * my).sqrt();
    let t = camera.undistort_theta_within(td, limit)?;
    if td <= 1e-300 {
        return Some((Vector3::z(), 0.0));
    }
    let s = t.sin() / td;
    Some((Vector3::new(mx * s, my * s, t.cos()), t))
}

/// Texture coordinates on face `face` (0..1 across the drawn face, its
/// margin included) of a camera-frame direction; the same projection as the
/// faces' clip matrices.
pub(super) fn face_uv(face: usize, d: &Vector3<f64>, tan: f64) -> [f64; 2] {
    let q = face_rotation(face) * d;
    [0.5 + 0.5 * q.x / (q.z * tan), 0.5 + 0.5 * q.y / (q.z * tan)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_direction_falls_inside_the_face_chosen_for_it() {
        for f in 0..6 {
            let r = face_rotation(f);
            assert!(
                (r.determinant() - 1.0).abs() < 1e-12,
                "face {f} is a rotation"
            );
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        }
        let mut rng = crate::rng::stream(3, 0);
        for _ in 0..10_000 {
            let d = Vector3::new(
                crate::rng::gaussian(&mut rng),
                crate::rng::gaussian(&mut rng),
                crate::rng::gaussian(&mut rng),
            );
            let f = face_of(&d);
            let q = face_rotation(f) * d;
            assert!(
                q.z > 0.0 && q.x.abs() <= q.z * (1.0 + 1e-12) && q.y.abs() <= q.z * (1.0 + 1e-12)
            );
        }
        // The default camera needs five faces (its field stops short of
        // the back face) and only part of the side faces.
        let cam = crate::camera::default_camera();
        let cov = face_coverage(&cam, 789);
        assert_eq!(
            cov.iter().map(|c| c.0).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        let area: u32 = cov.iter().map(|(_, r)| r[2] * r[3]).sum();
        assert!(area < 4 * 789 * 789, "{area}");
        // Every pixel's bearing lands inside the drawn rect of its face.
        let tan = face_tan(789);
        for j in (0..cam.height).step_by(7) {
            for i in (0..cam.width).step_by(7) {
                let Some(d) = cam.unproject(&Vector2::new(i as f64, j as f64)) else {
                    continue;
                };
                let f = face_of(&d);
                let q = face_rotation(f) * d;
                let u = (0.5 + 0.5 * q.x / (q.z * tan)) * 789.0;
                let v = (0.5 + 0.5 * q.y / (q.z * tan)) * 789.0;
                let r = cov.iter().find(|c| c.0 == f).expect("face drawn").1;
                let inside = u >= r[0] as f64 + 1.0
                    && v >= r[1] as f64 + 1.0
                    && u <= (r[0] + r[2]) as f64 - 1.0
                    && v <= (r[1] + r[3]) as f64 - 1.0;
                assert!(
                    inside,
                    "pixel ({i}, {j}) on face {f} at ({u:.1}, {v:.1}) is outside its rect"
                );
            }
        }
    }
}

//! The square-marker pose: exact on noise-free corners anywhere in the
//! fisheye's field, and, with corner noise, errors distributed as the
//! propagated covariance says (a chi-square check over many draws).

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector2, Vector3, Vector6};
use tidemark::camera::{KannalaBrandt, default_camera};
use tidemark::fiducial::{marker_corners, solve_square};
use tidemark::rng::{gaussian, stream, uniform};

const SIDE: f64 = 0.1143;

/// A marker at `angle` off the axis (azimuth `phi`), `dist` away, whose
/// normal is tilted `tilt` from pointing straight back at the camera.
fn marker_pose(
    angle: f64,
    phi: f64,
    dist: f64,
    tilt: f64,
    spin: f64,
) -> (Rotation3<f64>, Vector3<f64>) {
    let d = Vector3::new(
        angle.sin() * phi.cos(),
        angle.sin() * phi.sin(),
        angle.cos(),
    );
    let t = d * dist;
    // Face the camera: marker z points back along −d, then tilt and spin.
    let face = Rotation3::rotation_between(&Vector3::z(), &(-d))
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let tilt_axis = Unit::new_normalize(d.cross(&Vector3::new(0.3, 1.0, 0.2)));
    let r = Rotation3::from_axis_angle(&tilt_axis, tilt)
        * face
        * Rotation3::from_axis_angle(&Vector3::z_axis(), spin);
    (r, t)
}

fn project_corners(cam: &KannalaBrandt, r: &Rotation3<f64>, t: &Vector3<f64>) -> [Vector2<f64>; 4] {
    let m = marker_corners(SIDE);
    std::array::from_fn(|i| cam.project(&(r * m[i] + t)).expect("corner in the field"))
}

#[test]
fn noise_free_corners_give_the_exact_pose_across_the_field() {
    let cam = default_camera();
    let mut rng = stream(11, 0);
    let mut count = 0;
    for &angle_deg in &[0.0f64, 15.0, 35.0, 50.0, 65.0, 80.0, 88.0] {
        for k in 0..12 {
            let phi = uniform(&mut rng) * std::f64::consts::TAU;
            let dist = 0.3 + 1.7 * uniform(&mut rng);
            let tilt = (uniform(&mut rng) * 55.0).to_radians();
            let spin = uniform(&mut rng) * std::f64::consts::TAU;
            let (r, t) = marker_pose(angle_deg.to_radians(), phi, dist, tilt, spin);
            let px = project_corners(&cam, &r, &t);
            let sol = solve_square(&cam, &px, SIDE, 0.5)
                .unwrap_or_else(|e| panic!("{angle_deg}° #{k}: {e}"));
            let dr =
                UnitQuaternion::from_rotation_matrix(&sol.best.rotation.rotation_to(&r)).angle();
            let dt = (sol.best.translation - t).norm();
            assert!(
                dr < 1e-9 && dt < 1e-9,
                "{angle_deg}° #{k}: rotation error {dr:e} rad, translation error {dt:e} m"
            );
            assert!(sol.best.residual < 1e-11);
            if let Some(alt) = &sol.alternative {
                assert!(alt.residual > sol.best.residual);
            }
            count += 1;
        }
    }
    assert_eq!(count, 84);
}

#[test]
fn the_alternative_is_the_mirror_solution_of_a_tilted_marker() {
    let cam = default_camera();
    let (r, t) = marker_pose(0.2, 0.5, 1.0, 0.5, 0.3);
    let sol = solve_square(&cam, &project_corners(&cam, &r, &t), SIDE, 0.5).unwrap();
    let alt = sol
        .alternative
        .expect("a tilted marker has a second planar solution");
    // The flip mirrors the marker's normal about the viewing ray: the
    // alternative's tilt from the ray is about as large, on the other side.
    let ray = -t.normalize();
    let n_true = r * Vector3::z();
    let n_alt = alt.rotation * Vector3::z();
    let tilt_true = n_true.angle(&ray);
    let tilt_alt = n_alt.angle(&ray);
    assert!(
        (tilt_true - tilt_alt).abs() < 0.15,
        "{tilt_true} vs {tilt_alt}"
    );
    assert!(n_true.angle(&n_alt) > 0.5);
    assert!(alt.residual > 1e-4);
}

/// Draws noisy corners; returns the mean of e' Σ⁻¹ e and the share under the
/// chi-square 95% quantile, over the components `sel`.
fn chi_square(
    angle_deg: f64,
    dist: f64,
    tilt: f64,
    sigma: f64,
    draws: usize,
    position_only: bool,
) -> (f64, f64) {
    let cam = default_camera();
    let (r, t) = marker_pose(angle_deg.to_radians(), 0.7, dist, tilt, 0.4);
    let clean = project_corners(&cam, &r, &t);
    let mut rng = stream(5, angle_deg as u64);
    let mut sum = 0.0;
    let mut inside = 0;
    let q95 = if position_only {
        7.814_727_903_251_178
    } else {
        12.591_587_243_743_977
    };
    for _ in 0..draws {
        let noisy: [Vector2<f64>; 4] = std::array::from_fn(|i| {
            clean[i] + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * sigma
        });
        let sol = solve_square(&cam, &noisy, SIDE, sigma).unwrap();
        let w = (sol.best.rotation * r.inverse()).scaled_axis();
        let dt = sol.best.translation - t;
        let d2 = if position_only {
            let c: Matrix3<f64> = sol.covariance.fixed_view::<3, 3>(3, 3).into_owned();
            (dt.transpose() * c.try_inverse().unwrap() * dt)[0]
        } else {
            let e = Vector6::new(w.x, w.y, w.z, dt.x, dt.y, dt.z);
            (e.transpose() * sol.covariance.try_inverse().unwrap() * e)[0]
        };
        sum += d2;
        if d2 < q95 {
            inside += 1;
        }
    }
    (sum / draws as f64, inside as f64 / draws as f64)
}

#[test]
fn pose_errors_follow_the_propagated_covariance() {
    // Six degrees of freedom: mean of a χ²₆ is 6 (std of the mean over 4000
    // draws ≈ 0.055).
    let (mean, share) = chi_square(30.0, 0.8, 0.6, 0.3, 4000, false);
    assert!((mean - 6.0).abs() < 0.35, "mean χ² {mean}");
    assert!(
        (share - 0.95).abs() < 0.015,
        "share under the 95% quantile {share}"
    );
}

#[test]
fn position_errors_follow_the_covariance_far_off_axis() {
    // At 80° off the axis, position only (χ²₃, mean 3).
    let (mean, share) = chi_square(80.0, 0.9, 0.3, 0.3, 4000, true);
    assert!((mean - 3.0).abs() < 0.25, "mean χ² {mean}");
    assert!(
        (share - 0.95).abs() < 0.015,
        "share under the 95% quantile {share}"
    );
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let cam = default_camera();
    let (r, t) = marker_pose(0.1, 0.0, 1.0, 0.2, 0.0);
    let px = project_corners(&cam, &r, &t);
    assert!(solve_square(&cam, &px, -1.0, 0.5).is_err());
    let same = [px[0]; 4];
    assert!(solve_square(&cam, &same, SIDE, 0.5).is_err());
    let outside = [Vector2::new(1e6, 0.0), px[1], px[2], px[3]];
    assert!(solve_square(&cam, &outside, SIDE, 0.5).is_err());
}

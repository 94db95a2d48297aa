//! The Kannala–Brandt camera against the model's formula written out here,
//! its own inverse, finite differences, and the calibration readers on files
//! in the formats OpenCV, ROS and Kalibr write.

use nalgebra::{Vector2, Vector3};
use std::path::Path;
use tidemark::camera::{KannalaBrandt, default_camera, land_camera, load_camera, parse_camera};

/// The land calibration: no skew, so the formula below is the plain one.
fn cam() -> KannalaBrandt {
    land_camera()
}

/// A direction at angle `theta` off the axis and azimuth `phi`.
fn dir(theta: f64, phi: f64) -> Vector3<f64> {
    Vector3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

#[test]
fn the_land_camera_matches_the_design_defaults() {
    let c = cam();
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (394.21, 393.43, 722.66, 536.60));
    assert_eq!(c.k, [-0.000133, 0.007506, -0.000986, -0.000111]);
    assert_eq!((c.width, c.height), (1440, 1080));
    assert!((c.max_theta.to_degrees() - 105.0).abs() < 1e-9);
}

#[test]
fn projection_matches_the_formula_written_out() {
    let c = cam();
    for &(x, y, z) in &[
        (0.3f64, -0.2f64, 1.0f64),
        (1.5, 1.5, 0.25),
        (-0.7, 0.1, -0.1),
        (0.0, 0.4, 2.0),
    ] {
        let p = Vector3::new(x, y, z);
        let r: f64 = (x * x + y * y).sqrt();
        let th = r.atan2(z);
        let thd = th
            + c.k[0] * th.powi(3)
            + c.k[1] * th.powi(5)
            + c.k[2] * th.powi(7)
            + c.k[3] * th.powi(9);
        let u = c.fx * thd * x / r + c.cx;
        let v = c.fy * thd * y / r + c.cy;
        let px = c.project(&p).expect("inside the field");
        assert!(
            (px.x - u).abs() < 1e-9 && (px.y - v).abs() < 1e-9,
            "{px:?} vs ({u}, {v})"
        );
    }
    // On the axis: the principal point.
    let px = c.project(&Vector3::new(0.0, 0.0, 3.0)).unwrap();
    assert!((px - Vector2::new(c.cx, c.cy)).norm() < 1e-12);
    // Beyond the valid field, or behind on the axis: no projection.
    assert!(c.project(&dir(106f64.to_radians(), 0.3)).is_none());
    assert!(c.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
}

#[test]
fn round_trip_over_the_whole_valid_field() {
    let c = cam();
    let mut worst: f64 = 0.0;
    let n = 200;
    for i in 0..=n {
        let theta = c.max_theta * i as f64 / n as f64;
        for j in 0..24 {
            let phi = j as f64 * std::f64::consts::TAU / 24.0 + 0.01;
            let d = dir(theta, phi);
            let px = c.project(&(d * 1.7)).expect("inside the field");
            let back = c.unproject(&px).expect("unprojects");
            worst = worst.max(back.cross(&d).norm().atan2(back.dot(&d)));
        }
    }
    assert!(worst < 1e-9, "worst round-trip angle {worst:e} rad");
    // And pixel → bearing → pixel over the sensor's image of the field.
    for u in (0..1440).step_by(37) {
        for v in (0..1080).step_by(41) {
            let px = Vector2::new(u as f64 + 0.25, v as f64 + 0.75);
            if let Some(b) = c.unproject(&px) {
                let again = c.project(&b).unwrap();
                assert!((again - px).norm() < 1e-7, "{px:?} → {again:?}");
            }
        }
    }
}

#[test]
fn unproject_is_valid_beyond_ninety_degrees() {
    let c = cam();
    let d = dir(100f64.to_radians(), 0.2);
    assert!(d.z < 0.0);
    let b = c.unproject(&c.project(&d).unwrap()).unwrap();
    assert!((b - d).norm() < 1e-12);
    // A pixel whose angle is past the valid field does not unproject.
    let far = Vector2::new(c.cx + c.fx * c.distort(c.max_theta) * 1.01, c.cy);
    assert!(c.unproject(&far).is_none());
}

#[test]
fn jacobian_matches_finite_differences() {
    let c = cam();
    let h = 1e-6;
    for &(theta, phi, dist) in &[
        (0.0, 0.0, 1.0),
        (1e-9, 0.3, 1.0),
        (0.3, 1.0, 0.8),
        (1.2, -2.0, 1.5),
        (1.7, 2.5, 0.6),
        (1.8, 0.1, 2.0),
    ] {
        let p = dir(theta, phi) * dist;
        let (_, jac) = c.project_with_jacobian(&p).unwrap();
        for k in 0..3 {
            let mut a = p;
            let mut b = p;
            a[k] += h;
            b[k] -= h;
            let fd = (c.project(&a).unwrap() - c.project(&b).unwrap()) / (2.0 * h);
            for r in 0..2 {
                let err = (jac[(r, k)] - fd[r]).abs();
                assert!(
                    err < 1e-5 * (1.0 + fd[r].abs()),
                    "θ={theta} ∂{r}/∂{k}: {} vs {}",
                    jac[(r, k)],
                    fd[r]
                );
            }
        }
    }
}

fn assets(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/cameras")
        .join(name)
}

#[test]
fn the_three_formats_read_the_same_camera() {
    let opencv = load_camera(&assets("blackfly_senko.yaml")).unwrap();
    let ros = load_camera(&assets("blackfly_senko_ros.yaml")).unwrap();
    let kalibr = load_camera(&assets("blackfly_senko_kalibr.yaml")).unwrap();
    for c in [&ros, &kalibr] {
        assert!((c.fx - opencv.fx).abs() < 1e-9 && (c.fy - opencv.fy).abs() < 1e-9);
        assert!((c.cx - opencv.cx).abs() < 1e-9 && (c.cy - opencv.cy).abs() < 1e-9);
        for i in 0..4 {
            assert!((c.k[i] - opencv.k[i]).abs() < 1e-12);
        }
        assert_eq!((c.width, c.height), (1440, 1080));
        // Without the tidemark key the field is derived: up to the sensor's
        // farthest corner, well past 90°.
        assert!(
            c.max_theta > 100f64.to_radians(),
            "{}",
            c.max_theta.to_degrees()
        );
    }
}

fn error_of(text: &str) -> String {
    parse_camera(text, Path::new("cam.yaml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_calibration_files_name_file_and_field() {
    let ros = std::fs::read_to_string(assets("blackfly_senko_ros.yaml")).unwrap();
    let e = error_of(&ros.replace(
        "distortion_model: equidistant",
        "distortion_model: plumb_bob",
    ));
    assert!(
        e.contains("cam.yaml") && e.contains("distortion_model") && e.contains("plumb_bob"),
        "{e}"
    );
    let e = error_of(&ros.replace("image_width: 1440\n", ""));
    assert!(e.contains("cam.yaml: field `image_width`: missing"), "{e}");
    let e = error_of(&ros.replace(
        "[-0.000133, 0.007506, -0.000986, -0.000111]",
        "[-0.000133, 0.007506, -0.000986, -0.000111, 0.1]",
    ));
    assert!(e.contains("distortion_coefficients"), "{e}");
    let e = error_of(&ros.replace("394.21, 0, 722.66", "oops, 0, 722.66"));
    assert!(
        e.contains("camera_matrix.data[0]") && e.contains("oops"),
        "{e}"
    );
    let e = error_of(&ros.replace("394.21, 0, 722.66", "-394.21, 0, 722.66"));
    assert!(e.contains("camera_matrix.fx"), "{e}");
    let e = error_of(&ros.replace("distortion_model: equidistant\n", ""));
    assert!(
        e.contains("distortion_model") && e.contains("missing"),
        "{e}"
    );
    let kalibr = std::fs::read_to_string(assets("blackfly_senko_kalibr.yaml")).unwrap();
    let e = error_of(&kalibr.replace("distortion_model: equidistant", "distortion_model: radtan"));
    assert!(
        e.contains("cam0.distortion_model") && e.contains("radtan"),
        "{e}"
    );
    let e = error_of(&kalibr.replace("  intrinsics: [394.21, 393.43, 722.66, 536.6]\n", ""));
    assert!(
        e.contains("cam0.intrinsics") && e.contains("missing"),
        "{e}"
    );
    let e = error_of("data: [1, 2\n");
    assert!(e.contains("cam.yaml: line 1"), "{e}");
    let e = error_of("hello: world\n");
    assert!(e.contains("camera_matrix"), "{e}");
    let e = load_camera(Path::new("/nonexistent/cam.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/cam.yaml"), "{e}");
}

#[test]
fn undistortion_inverts_the_distortion_to_the_last_bits() {
    // The default lens and one far from the equidistant model (θ_d bends
    // over before π), across the field and at its ends: θ_d(θ) comes back
    // within a few units in the last place of θ_d.
    let mut strong = cam();
    strong.k = [-0.08, 0.01, -0.002, 0.0001];
    for c in [cam(), strong] {
        let top = c.distort(c.max_theta);
        let n = 20_000;
        for i in 0..=n {
            let theta_d = top * i as f64 / n as f64;
            let theta = c.undistort_theta(theta_d).expect("inside the field");
            assert!((0.0..=c.max_theta).contains(&theta));
            let back = c.distort(theta);
            assert!(
                (back - theta_d).abs() <= 4.0 * f64::EPSILON * theta_d,
                "θ_d {theta_d}: θ {theta} distorts to {back}"
            );
        }
    }
    // The equidistant lens (all k zero) has θ = θ_d exactly.
    let mut plain = cam();
    plain.k = [0.0; 4];
    for theta_d in [0.0, 1e-9, 0.3, 1.2, 1.8] {
        assert_eq!(plain.undistort_theta(theta_d), Some(theta_d));
    }
}

/// The authors' tank calibration (a Spinnaker driver file of our own with
/// their numbers), skew included.
fn tank() -> KannalaBrandt {
    load_camera(&assets("blackfly_senko_tank_spinnaker.yaml")).unwrap()
}

#[test]
fn a_spinnaker_driver_file_reads_with_its_skew() {
    let c = tank();
    assert_eq!(
        (c.fx, c.fy, c.cx, c.cy),
        (443.461445, 442.918447, 729.970964, 536.589714)
    );
    assert_eq!(c.skew, -0.768603);
    // Held to the lens's field in air (the file's own key), not the
    // polynomial's 114.8°.
    assert!((c.max_theta.to_degrees() - 105.0).abs() < 1e-9);
    // Under water, the scenes' default camera.
    assert_eq!(c, default_camera());
    assert_ne!(c, land_camera());
    assert_eq!(
        c.k,
        [
            0.019230488157817856,
            -0.005150626645486822,
            0.006663809618276714,
            -0.0016422394287517912
        ]
    );
    assert_eq!((c.width, c.height), (1440, 1080));
    let text = std::fs::read_to_string(assets("blackfly_senko_tank_spinnaker.yaml")).unwrap();
    // Two cameras: the master's row is read, and without a master the
    // file is refused.
    let two = text
        .replace(
            "cam_ids:\n- 19395495\n",
            "cam_ids:\n- 11111111\n- 19395495\n",
        )
        .replace(
            "distortion_coeffs:\n",
            "distortion_coeffs:\n- [0.1, 0.0, 0.0, 0.0]\n",
        )
        .replace(
            "intrinsic_coeffs:\n",
            "intrinsic_coeffs:\n- [500.0, 0.0, 700.0, 0.0, 500.0, 500.0, 0.0, 0.0, 1.0]\n",
        );
    let c2 = parse_camera(&two, Path::new("two.yaml")).unwrap();
    assert_eq!((c2.fx, c2.skew, c2.k[0]), (c.fx, c.skew, c.k[0]));
    let e = parse_camera(
        &two.replace("master_cam: 19395495\n", ""),
        Path::new("two.yaml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("two.yaml: field `master_cam`: missing"), "{e}");
    // The label rule: four coefficients under `plumb_bob` are the fisheye
    // model's; five are the pinhole model's and refused; others named.
    let e = error_of(&text.replace("-0.0016422394287517912]", "-0.0016422394287517912, 0.0]"));
    assert!(
        e.contains("distortion_coeffs[0]") && e.contains("5 coefficients"),
        "{e}"
    );
    assert!(
        e.contains("lens_model: fisheye"),
        "the way out is named: {e}"
    );
    // The land calibration's way: five coefficients, the fifth 0, read as
    // fisheye where the file says `lens_model: fisheye`.
    let five = text.replace("-0.0016422394287517912]", "-0.0016422394287517912, 0.0]");
    let forced = parse_camera(&format!("{five}lens_model: fisheye\n"), Path::new("a.yaml"));
    assert_eq!(forced.unwrap(), c);
    let e = error_of(&format!(
        "{}lens_model: fisheye\n",
        five.replace(", 0.0]", ", 0.01]")
    ));
    assert!(e.contains("the fisheye model has 4 coefficients"), "{e}");
    let e = error_of(&text.replace(
        "distortion_model: plumb_bob",
        "distortion_model: rational_polynomial",
    ));
    assert!(
        e.contains("distortion_model") && e.contains("rational_polynomial"),
        "{e}"
    );
    assert_eq!(
        parse_camera(
            &text.replace("plumb_bob", "equidistant"),
            Path::new("a.yaml")
        )
        .unwrap(),
        c
    );
    let e = error_of(&text.replace("-0.768603, 729.970964", "-0.768603"));
    assert!(
        e.contains("intrinsic_coeffs[0]") && e.contains("expected 9 values"),
        "{e}"
    );
    let e = error_of(&text.replace("-0.768603", "-300.0"));
    assert!(
        e.contains("intrinsic_coeffs[0][0][1]") || e.contains("skew"),
        "{e}"
    );
}

#[test]
fn skewed_projection_matches_opencvs_fisheye_formula_written_out() {
    // cv::fisheye: x_d = θ_d a / r, y_d = θ_d b / r for (a, b) = (X, Y) / Z;
    // u = fx (x_d + α y_d) + cx, v = fy y_d + cy, with α = K₀₁ / fx.
    let c = tank();
    let alpha = c.skew / c.fx;
    for &(theta, phi, dist) in &[
        (0.2, 0.4, 1.0),
        (0.9, 2.2, 0.7),
        (1.4, -1.1, 2.0),
        (1.75, 3.0, 1.0),
    ] {
        let p = dir(theta, phi) * dist;
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let t = r.atan2(p.z);
        let (t2, k) = (t * t, c.k);
        let td = t * (1.0 + k[0] * t2 + k[1] * t2 * t2 + k[2] * t2.powi(3) + k[3] * t2.powi(4));
        let (xd, yd) = (td * p.x / r, td * p.y / r);
        let want = Vector2::new(c.fx * (xd + alpha * yd) + c.cx, c.fy * yd + c.cy);
        let got = c.project(&p).unwrap();
        assert!((got - want).norm() < 1e-9, "θ={theta}: {got} vs {want}");
        // Its own inverse, and its Jacobian by finite differences.
        let back = c.unproject(&got).unwrap();
        assert!((back - p.normalize()).norm() < 1e-9, "θ={theta}");
        let (_, jac) = c.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for a in 0..3 {
            let (mut hi, mut lo) = (p, p);
            hi[a] += h;
            lo[a] -= h;
            let fd = (c.project(&hi).unwrap() - c.project(&lo).unwrap()) / (2.0 * h);
            for row in 0..2 {
                assert!((jac[(row, a)] - fd[row]).abs() < 1e-5 * (1.0 + fd[row].abs()));
            }
        }
    }
    // Skew shears: a point straight below the axis (y_d > 0) moves left
    // of cx by |skew| y_d.
    let p = Vector3::new(0.0, 0.5, 1.0);
    let u = c.project(&p).unwrap();
    assert!(u.x < c.cx && (c.cx - u.x - 0.768603 * (u.y - c.cy) / c.fy).abs() < 1e-9);
}

//! The pose of a square marker of known side from its four corner bearings.
//!
//! A closed-form planar pose (infinitesimal plane-based pose estimation,
//! Collins & Bartoli, IJCV 2014) gives both solutions of the planar ambiguity;
//! each is refined by Gauss–Newton on angular residuals, so the solve works
//! at any angle of a fisheye view (even past 90° off the axis). The closed
//! form runs in a virtual pinhole frame whose axis is the corners' mean
//! bearing, where a small marker's normalized coordinates stay small.
//!
//! The marker frame is OpenCV ArUco's: x right, y up, z out of the marker's
//! face, origin at its centre; corners in the order top-left, top-right,
//! bottom-right, bottom-left.

use crate::camera::KannalaBrandt;
use nalgebra::{
    Matrix2, Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, SVector, UnitQuaternion, Vector2,
    Vector3, Vector6,
};

/// The marker's corners in its own frame (metres), in the dictionary order.
pub fn marker_corners(side: f64) -> [Vector3<f64>; 4] {
    let h = 0.5 * side;
    [
        Vector3::new(-h, h, 0.0),
        Vector3::new(h, h, 0.0),
        Vector3::new(h, -h, 0.0),
        Vector3::new(-h, -h, 0.0),
    ]
}

/// One pose hypothesis: `camera_from_marker`.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerPose {
    pub rotation: Rotation3<f64>,
    /// The marker's centre in the camera frame (metres).
    pub translation: Vector3<f64>,
    /// Root-mean-square angular residual over the four corners (radians).
    pub residual: f64,
}

/// The result of a square-marker solve.
#[derive(Clone, Debug)]
pub struct PoseSolution {
    /// The pose with the smaller residual.
    pub best: MarkerPose,
    /// The other solution of the planar ambiguity, when it is distinct.
    pub alternative: Option<MarkerPose>,
    /// Covariance of the best pose, ordered (ω, t): ω is the rotation vector
    /// of a left perturbation `R ← exp(ω) R` in the camera frame (rad), t the
    /// translation (m). First-order propagation of independent Gaussian
    /// corner noise of the given σ (pixels, per coordinate).
    pub covariance: Matrix6<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("corner {0} lies outside the camera's valid field")]
    OutsideField(usize),
    #[error("the corners do not form a square marker seen from the front (degenerate geometry)")]
    Degenerate,
    #[error("marker side {0} must be positive")]
    BadSide(f64),
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// An orthonormal basis of the plane perpendicular to a unit vector.
fn tangent_basis(b: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if b.x.abs() < 0.6 {
        Vector3::x()
    } else if b.y.abs() < 0.6 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let e1 = b.cross(&a).normalize();
    let e2 = b.cross(&e1);
    (e1, e2)
}

/// A rotation taking the unit vector `from` onto +z.
fn rotation_to_z(from: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::rotation_between(from, &Vector3::z())
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
}

/// Translation minimising Σ‖b_i × (R X_i + t)‖² for a fixed rotation.
fn best_translation(
    rotation: &Rotation3<f64>,
    bearings: &[Vector3<f64>; 4],
    model: &[Vector3<f64>; 4],
) -> Option<Vector3<f64>> {
    let mut a = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (b, x) in bearings.iter().zip(model) {
        let p = Matrix3::identity() - b * b.transpose();
        a += p;
        rhs -= p * (rotation * x);
    }
    a.try_inverse().map(|inv| inv * rhs)
}

struct Corners<'a> {
    bearings: &'a [Vector3<f64>; 4],
    bases: [(Vector3<f64>, Vector3<f64>); 4],
    model: [Vector3<f64>; 4],
}

impl<'a> Corners<'a> {
    fn new(bearings: &'a [Vector3<f64>; 4], side: f64) -> Self {
        Corners {
            bearings,
            bases: bearings.each_ref().map(tangent_basis),
            model: marker_corners(side),
        }
    }

    /// Residuals (tangent-plane angles at each observed bearing) and, when
    /// asked, their Jacobian with respect to (ω, t).
    fn residuals(
        &self,
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
        jac: Option<&mut SMatrix<f64, 8, 6>>,
    ) -> Option<SVector<f64, 8>> {
        let mut res = SVector::<f64, 8>::zeros();
        let mut jac = jac;
        for i in 0..4 {
            let rx = r * self.model[i];
            let q = rx + t;
            let b = &self.bearings[i];
            let depth = b.dot(&q);
            if depth <= 0.0 {
                return None;
            }
            let (e1, e2) = &self.bases[i];
            let r1 = e1.dot(&q) / depth;
            let r2 = e2.dot(&q) / depth;
            res[2 * i] = r1;
            res[2 * i + 1] = r2;
            if let Some(j) = jac.as_deref_mut() {
                // ∂r/∂q = (Eᵀ − r bᵀ)/(b·q); ∂q/∂ω = −[R X]×; ∂q/∂t = I.
                let dq1 = (e1 - b * r1) / depth;
                let dq2 = (e2 - b * r2) / depth;
                let s = skew(&rx);
                let dw1 = -(s.transpose() * dq1);
                let dw2 = -(s.transpose() * dq2);
                for k in 0..3 {
                    j[(2 * i, k)] = dw1[k];
                    j[(2 * i + 1, k)] = dw2[k];
                    j[(2 * i, 3 + k)] = dq1[k];
                    j[(2 * i + 1, 3 + k)] = dq2[k];
                }
            }
        }
        Some(res)
    }

    /// Levenberg–Marquardt-damped Gauss–Newton from an initial pose.
    fn refine(&self, mut r: Rotation3<f64>, mut t: Vector3<f64>) -> Option<MarkerPose> {
        let mut jac = SMatrix::<f64, 8, 6>::zeros();
        let mut res = self.residuals(&r, &t, Some(&mut jac))?;
        let mut cost = res.norm_squared();
        let mut lambda = 1e-9;
        for _ in 0..50 {
            if cost < 1e-32 {
                break;
            }
            let h = jac.transpose() * jac;
            let g = jac.transpose() * res;
            let mut damped = h;
            for k in 0..6 {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-30);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 100.0;
                continue;
            };
            let delta: Vector6<f64> = -chol.solve(&g);
            let w = Vector3::new(delta[0], delta[1], delta[2]);
            let dt = Vector3::new(delta[3], delta[4], delta[5]);
            // A step at the level of rounding: converged.
            let negligible = w.norm() < 1e-13 && dt.norm() < 1e-13 * t.norm().max(1e-3);
            let nr = Rotation3::new(w) * r;
            let nt = t + dt;
            let mut njac = SMatrix::<f64, 8, 6>::zeros();
            match self.residuals(&nr, &nt, Some(&mut njac)) {
                Some(nres) if nres.norm_squared() <= cost => {
                    let improvement = cost - nres.norm_squared();
                    r = nr;
                    t = nt;
                    res = nres;
                    jac = njac;
                    cost = res.norm_squared();
                    lambda = (lambda * 0.1).max(1e-12);
                    if negligible || improvement <= 1e-10 * cost {
                        break;
                    }
                }
                Some(nres) if negligible || nres.norm_squared() <= cost * (1.0 + 1e-10) => break,
                _ => {
                    lambda *= 10.0;
                    if lambda > 1e8 {
                        break;
                    }
                }
            }
        }
        Some(MarkerPose {
            rotation: r,
            translation: t,
            residual: (cost / 4.0).sqrt(),
        })
    }
}

/// The two closed-form planar poses (both solutions of the ambiguity).
fn planar_candidates(
    bearings: &[Vector3<f64>; 4],
    side: f64,
) -> Result<[Rotation3<f64>; 2], PoseError> {
    let mean = (bearings[0] + bearings[1] + bearings[2] + bearings[3]).normalize();
    let q = rotation_to_z(&mean); // virtual_from_camera
    let unit = marker_corners(1.0);
    // Homography from the unit model plane to virtual normalized coordinates.
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut rhs = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let w = q * bearings[i];
        if w.z <= 1e-9 {
            return Err(PoseError::Degenerate);
        }
        let (u, v) = (w.x / w.z, w.y / w.z);
        let (x, y) = (unit[i].x, unit[i].y);
        let r0 = 2 * i;
        let r1 = r0 + 1;
        a[(r0, 0)] = x;
        a[(r0, 1)] = y;
        a[(r0, 2)] = 1.0;
        a[(r0, 6)] = -u * x;
        a[(r0, 7)] = -u * y;
        a[(r1, 3)] = x;
        a[(r1, 4)] = y;
        a[(r1, 5)] = 1.0;
        a[(r1, 6)] = -v * x;
        a[(r1, 7)] = -v * y;
        rhs[r0] = u;
        rhs[r1] = v;
    }
    let h = a.lu().solve(&rhs).ok_or(PoseError::Degenerate)?;
    // Image of the model origin and the homography's Jacobian there, per metre.
    let v = Vector2::new(h[2], h[5]);
    let jac = Matrix2::new(
        h[0] - h[6] * h[2],
        h[1] - h[7] * h[2],
        h[3] - h[6] * h[5],
        h[4] - h[7] * h[5],
    ) / side;
    // Rotate so that the origin's ray is the axis: there the Jacobian is the
    // top-left block of the rotation divided by the distance.
    let rv = rotation_to_z(&Vector3::new(v.x, v.y, 1.0).normalize());
    let m = rv.matrix().transpose();
    let d = Matrix2::new(
        m[(0, 0)] * m[(2, 2)] - m[(0, 2)] * m[(2, 0)],
        m[(0, 1)] * m[(2, 2)] - m[(0, 2)] * m[(2, 1)],
        m[(1, 0)] * m[(2, 2)] - m[(1, 2)] * m[(2, 0)],
        m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(2, 1)],
    ) / (m[(2, 2)] * m[(2, 2)]);
    let jr = d.try_inverse().ok_or(PoseError::Degenerate)? * jac;
    let gamma = jr.singular_values().max();
    if !gamma.is_finite() || gamma <= 0.0 {
        return Err(PoseError::Degenerate);
    }
    let ab = jr / gamma;
    let rest = Matrix2::identity() - ab.transpose() * ab;
    let b1 = rest[(0, 0)].max(0.0).sqrt();
    let mut b2 = rest[(1, 1)].max(0.0).sqrt();
    if rest[(0, 1)] < 0.0 {
        b2 = -b2;
    }
    let back = q.inverse() * rv.inverse();
    let make = |sign: f64| {
        let c1 = Vector3::new(ab[(0, 0)], ab[(1, 0)], sign * b1).normalize();
        let c2 = Vector3::new(ab[(0, 1)], ab[(1, 1)], sign * b2);
        let c2 = (c2 - c1 * c1.dot(&c2)).normalize();
        let c3 = c1.cross(&c2);
        let local = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[c1, c2, c3]));
        back * local
    };
    Ok([make(1.0), make(-1.0)])
}

/// Solves the pose from four unit bearings; returns the best pose and the
/// alternative of the planar ambiguity (when distinct).
pub fn solve_square_bearings(
    bearings: &[Vector3<f64>; 4],
    side: f64,
) -> Result<(MarkerPose, Option<MarkerPose>), PoseError> {
    if !side.is_finite() || side <= 0.0 {
        return Err(PoseError::BadSide(side));
    }
    let candidates = planar_candidates(bearings, side)?;
    let corners = Corners::new(bearings, side);
    let mut poses: Vec<MarkerPose> = candidates
        .iter()
        .filter_map(|r| {
            let t = best_translation(r, bearings, &corners.model)?;
            corners.refine(*r, t)
        })
        .collect();
    poses.sort_by(|a, b| a.residual.total_cmp(&b.residual));
    let mut it = poses.into_iter();
    let best = it.next().ok_or(PoseError::Degenerate)?;
    let alternative = it.next().filter(|alt| {
        let same_r =
            UnitQuaternion::from_rotation_matrix(&best.rotation.rotation_to(&alt.rotation)).angle()
                < 1e-9;
        let same_t = (best.translation - alt.translation).norm() < 1e-9 * best.translation.norm();
        !(same_r && same_t)
    });
    Ok((best, alternative))
}

/// Solves the pose of a square marker of side `side` (m) from its four corner
/// pixels in the distorted image, and propagates corner noise of
/// `pixel_sigma` pixels to the pose covariance.
pub fn solve_square(
    camera: &KannalaBrandt,
    corners: &[Vector2<f64>; 4],
    side: f64,
    pixel_sigma: f64,
) -> Result<PoseSolution, PoseError> {
    let mut bearings = [Vector3::zeros(); 4];
    for (i, px) in corners.iter().enumerate() {
        bearings[i] = camera.unproject(px).ok_or(PoseError::OutsideField(i))?;
    }
    let (best, alternative) = solve_square_bearings(&bearings, side)?;
    let covariance = pose_covariance(camera, &best, &bearings, side, pixel_sigma)?;
    Ok(PoseSolution {
        best,
        alternative,
        covariance,
    })
}

/// First-order covariance of the angular-residual estimator at `pose`, for
/// independent Gaussian pixel noise σ on each corner coordinate:
/// Cov = H⁻¹ (Jᵀ W J) H⁻¹ with H = JᵀJ, where W is the covariance of the
/// tangent-plane residuals that the pixel noise induces through the lens.
pub fn pose_covariance(
    camera: &KannalaBrandt,
    pose: &MarkerPose,
    bearings: &[Vector3<f64>; 4],
    side: f64,
    pixel_sigma: f64,
) -> Result<Matrix6<f64>, PoseError> {
    let corners = Corners::new(bearings, side);
    let mut jac = SMatrix::<f64, 8, 6>::zeros();
    corners
        .residuals(&pose.rotation, &pose.translation, Some(&mut jac))
        .ok_or(PoseError::Degenerate)?;
    let mut w = SMatrix::<f64, 8, 8>::zeros();
    for (i, bearing) in bearings.iter().enumerate() {
        let (_, p): (Vector2<f64>, Matrix2x3<f64>) = camera
            .project_with_jacobian(bearing)
            .ok_or(PoseError::OutsideField(i))?;
        let (e1, e2) = &corners.bases[i];
        let pe = Matrix2::new(
            p.row(0).dot(&e1.transpose()),
            p.row(0).dot(&e2.transpose()),
            p.row(1).dot(&e1.transpose()),
            p.row(1).dot(&e2.transpose()),
        );
        let l = pe.try_inverse().ok_or(PoseError::Degenerate)?;
        let block = l * l.transpose() * (pixel_sigma * pixel_sigma);
        w.fixed_view_mut::<2, 2>(2 * i, 2 * i).copy_from(&block);
    }
    let h = jac.transpose() * jac;
    let hinv = h.try_inverse().ok_or(PoseError::Degenerate)?;
    let s = jac.transpose() * w * jac;
    let cov = hinv * s * hinv;
    Ok((cov + cov.transpose()) * 0.5)
}

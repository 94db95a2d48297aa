//! The Kannala–Brandt fisheye model in OpenCV's convention:
//! θ = atan2(√(X²+Y²), Z), θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸),
//! u = fx x_d + s y_d + cx, v = fy y_d + cy with (x_d, y_d) = θ_d (X, Y) / r
//! and s the intrinsic matrix's skew K₀₁ (OpenCV writes it fx·α; Kannala &
//! Brandt 2006; the `cv::fisheye` documentation). Camera frame as OpenCV: x right, y down,
//! z forward. Points may lie beyond 90° off the axis (Z < 0) while θ stays
//! inside the lens's valid field.

use crate::error::Error;
use nalgebra::{Matrix2x3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// A calibrated fisheye camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KannalaBrandt {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// The skew K₀₁ of the intrinsic matrix [fx s cx; 0 fy cy; 0 0 1],
    /// pixels (0 for most calibrations).
    #[serde(default)]
    pub skew: f64,
    /// k1..k4 of θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸).
    pub k: [f64; 4],
    pub width: u32,
    pub height: u32,
    /// The largest angle off the optical axis (radians) the model is valid
    /// for: rays beyond it do not project and pixels beyond its image do not
    /// unproject.
    pub max_theta: f64,
}

impl KannalaBrandt {
    /// A camera whose valid field is as wide as the model allows: up to the
    /// first angle where θ_d stops growing, or up to the angle that reaches
    /// the sensor's farthest corner, whichever comes first.
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        k: [f64; 4],
        width: u32,
        height: u32,
    ) -> Result<Self, Error> {
        let mut cam = KannalaBrandt {
            fx,
            fy,
            cx,
            cy,
            skew: 0.0,
            k,
            width,
            height,
            max_theta: std::f64::consts::PI,
        };
        cam.validate()?;
        cam.max_theta = cam.derived_max_theta();
        Ok(cam)
    }

    /// The same camera with skew `skew` (K₀₁, pixels); its valid field is
    /// derived again.
    pub fn with_skew(mut self, skew: f64) -> Result<Self, Error> {
        if !skew.is_finite() || skew.abs() > 0.1 * self.fx {
            return Err(Error::value(
                "skew",
                skew,
                "must be finite and under a tenth of fx",
            ));
        }
        let derived = (self.max_theta - self.derived_max_theta()).abs() < 1e-12;
        self.skew = skew;
        if derived {
            self.max_theta = self.derived_max_theta();
        }
        Ok(self)
    }

    /// The same camera with its valid field set explicitly (radians); it is
    /// never allowed past the point where the model folds back.
    pub fn with_max_theta(mut self, max_theta: f64) -> Result<Self, Error> {
        let limit = self.monotonic_limit();
        if !(max_theta > 0.0 && max_theta <= limit) {
            return Err(Error::value(
                "max_theta",
                max_theta,
                format!(
                    "must be in (0, {limit:.4}] rad, where the lens model stops being monotonic"
                ),
            ));
        }
        self.max_theta = max_theta;
        Ok(self)
    }

    /// Checks the intrinsics: positive focal lengths and image size, finite
    /// coefficients, a valid field inside (0, π].
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            crate::error::require_positive(name, v)?;
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy), ("skew", self.skew)] {
            if !v.is_finite() {
                return Err(Error::value(name, v, "must be finite"));
            }
        }
        if self.k.iter().any(|c| !c.is_finite()) {
            return Err(Error::value(
                "k",
                format!("{:?}", self.k),
                "coefficients must be finite",
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::value(
                "size",
                format!("{}x{}", self.width, self.height),
                "must be positive",
            ));
        }
        if !(self.max_theta > 0.0 && self.max_theta <= std::f64::consts::PI) {
            return Err(Error::value(
                "max_theta",
                self.max_theta,
                "must be in (0, π]",
            ));
        }
        Ok(())
    }

    /// θ_d(θ), the distorted angle.
    #[inline]
    pub fn distort(&self, theta: f64) -> f64 {
        let t2 = theta * theta;
        let [k1, k2, k3, k4] = self.k;
        theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    }

    /// dθ_d/dθ.
    #[inline]
    pub fn distort_derivative(&self, theta: f64) -> f64 {
        let t2 = theta * theta;
        let [k1, k2, k3, k4] = self.k;
        1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
    }

    /// The first angle in (0, π] where θ_d stops increasing (π if never).
    pub fn monotonic_limit(&self) -> f64 {
        let pi = std::f64::consts::PI;
        let n = 4000;
        let mut prev = 0.0;
        for i in 1..=n {
            let t = pi * i as f64 / n as f64;
            if self.distort_derivative(t) <= 0.0 {
                // Bisect between the last good angle and this one.
                let (mut lo, mut hi) = (prev, t);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.distort_derivative(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return lo;
            }
            prev = t;
        }
        pi
    }

    fn derived_max_theta(&self) -> f64 {
        let limit = self.monotonic_limit();
        // The farthest sensor corner, in normalized distorted radius.
        let corners = [
            (0.0, 0.0),
            (self.width as f64, 0.0),
            (0.0, self.height as f64),
            (self.width as f64, self.height as f64),
        ];
        let reach = corners
            .iter()
            .map(|&(u, v)| {
                let (x, y) = self.normalized(&Vector2::new(u, v));
                (x * x + y * y).sqrt()
            })
            .fold(0.0, f64::max);
        if self.distort(limit) <= reach {
            limit
        } else {
            self.undistort_theta_within(reach, limit).unwrap_or(limit)
        }
    }

    /// θ for a distorted angle θ_d, inside [0, max_theta]; `None` beyond it.
    pub fn undistort_theta(&self, theta_d: f64) -> Option<f64> {
        self.undistort_theta_within(theta_d, self.max_theta)
    }

    /// θ for a distorted angle θ_d, inside [0, max_theta] for any bound up
    /// to the monotonic limit; `None` beyond it.
    pub fn undistort_theta_within(&self, theta_d: f64, max_theta: f64) -> Option<f64> {
        if theta_d.is_nan() || theta_d < 0.0 || theta_d.is_infinite() {
            return None;
        }
        let top = self.distort(max_theta);
        if theta_d > top * (1.0 + 1e-12) {
            return None;
        }
        // Newton on θ_d(θ) - θ_d = 0, kept inside the monotonic bracket; a
        // bisection step replaces any Newton step that leaves it. Newton
        // converges quadratically, so once one of its steps is under 1e-9
        // of θ the θ it reached is good to the last bits of an f64; a
        // tighter test never ends where the last steps swap two
        // neighbouring floats, and bisection would then walk the bracket
        // down for dozens of steps to the same root.
        let (mut lo, mut hi) = (0.0, max_theta);
        let mut theta = theta_d.min(max_theta);
        for _ in 0..100 {
            let f = self.distort(theta) - theta_d;
            if f == 0.0 {
                break;
            }
            if f > 0.0 {
                hi = theta;
            } else {
                lo = theta;
            }
            let d = self.distort_derivative(theta);
            let newton = theta - f / d;
            let inside = newton >= lo && newton <= hi && newton.is_finite();
            let next = if inside { newton } else { 0.5 * (lo + hi) };
            let step = (next - theta).abs();
            theta = next;
            if step == 0.0 || (inside && step <= 1e-9 * theta) {
                break;
            }
        }
        Some(theta.min(max_theta))
    }

    /// Projects a point in the camera frame to a pixel, or `None` when its
    /// ray lies outside the valid field (or the point is the camera centre).
    /// The pixel may fall outside the sensor; see [`KannalaBrandt::contains`].
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let theta = r.atan2(p.z);
        if theta.is_nan() || theta > self.max_theta || (r == 0.0 && p.z <= 0.0) {
            return None;
        }
        let theta_d = self.distort(theta);
        // θ_d / r → 1 / Z as r → 0.
        let s = if r > 1e-12 * p.z.abs() {
            theta_d / r
        } else {
            1.0 / p.z
        };
        // Evaluated as without skew when there is none, to the last bit
        // (missions are chaotic: a rounding changes their course).
        let u = if self.skew == 0.0 {
            self.fx * s * p.x + self.cx
        } else {
            self.fx * s * p.x + self.skew * s * p.y + self.cx
        };
        Some(Vector2::new(u, self.fy * s * p.y + self.cy))
    }

    /// The projection and its Jacobian ∂(u, v)/∂(X, Y, Z).
    pub fn project_with_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let px = self.project(p)?;
        let (x, y, z) = (p.x, p.y, p.z);
        let r2 = x * x + y * y;
        let r = r2.sqrt();
        let rho2 = r2 + z * z;
        let jac = if r > 1e-7 * rho2.sqrt() {
            let theta = r.atan2(z);
            let td = self.distort(theta);
            let dtd = self.distort_derivative(theta);
            let s = td / r;
            // ∂s/∂r and ∂s/∂Z, with θ = atan2(r, Z).
            let ds_dr = (dtd * z / rho2 - s) / r;
            let ds_dz = -dtd / rho2;
            let (dsx, dsy) = (ds_dr * x / r, ds_dr * y / r);
            Matrix2x3::new(
                self.fx * (s + x * dsx),
                self.fx * x * dsy,
                self.fx * x * ds_dz,
                self.fy * y * dsx,
                self.fy * (s + y * dsy),
                self.fy * y * ds_dz,
            )
        } else {
            // On the axis the model is a pinhole to first order.
            Matrix2x3::new(
                self.fx / z,
                0.0,
                -self.fx * x / (z * z),
                0.0,
                self.fy / z,
                -self.fy * y / (z * z),
            )
        };
        // u = fx x_d + skew y_d + cx: the skew adds skew/fy of v's row.
        let mut jac = jac;
        if self.skew != 0.0 {
            let v_row = jac.row(1) * (self.skew / self.fy);
            let mut u_row = jac.row_mut(0);
            u_row += v_row;
        }
        Some((px, jac))
    }

    /// The unit bearing of a pixel, or `None` beyond the valid field. Valid
    /// past 90° off the axis: the bearing then has a negative z.
    #[inline]
    pub fn unproject(&self, px: &Vector2<f64>) -> Option<Vector3<f64>> {
        let (mx, my) = self.normalized(px);
        let theta_d = (mx * mx + my * my).sqrt();
        if theta_d < 1e-300 {
            return Some(Vector3::new(0.0, 0.0, 1.0));
        }
        let theta = self.undistort_theta(theta_d)?;
        let s = theta.sin() / theta_d;
        Some(Vector3::new(mx * s, my * s, theta.cos()))
    }

    /// A pixel's distorted normalized coordinates (x_d, y_d): the
    /// intrinsic matrix undone.
    #[inline]
    pub fn normalized(&self, px: &Vector2<f64>) -> (f64, f64) {
        let my = (px.y - self.cy) / self.fy;
        ((px.x - self.cx - self.skew * my) / self.fx, my)
    }

    /// Whether a pixel lies on the sensor.
    pub fn contains(&self, px: &Vector2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.width as f64 && px.y < self.height as f64
    }

    /// Angle (radians) between a camera-frame direction and the optical axis.
    pub fn off_axis_angle(p: &Vector3<f64>) -> f64 {
        (p.x * p.x + p.y * p.y).sqrt().atan2(p.z)
    }
}

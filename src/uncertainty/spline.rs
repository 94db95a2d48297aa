//! A tensor-product cubic B-spline on a box, fitted by penalized least
//! squares (P-splines: Eilers & Marx 1996, second-difference penalty). The
//! authors fitted a spline to the largest eigenvalue; tidemark fits its
//! logarithm, which spans three orders of magnitude over the field.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

/// A uniform cubic B-spline in three variables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TensorSpline {
    /// The box the spline spans; queries outside are clamped onto it.
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// Coefficients per axis (at least 4).
    pub counts: [usize; 3],
    /// Coefficients, x fastest, then y, then z.
    pub coefficients: Vec<f64>,
}

/// The four non-zero uniform cubic B-spline weights at fraction `u`.
#[inline]
fn weights(u: f64) -> [f64; 4] {
    let u2 = u * u;
    let u3 = u2 * u;
    let v = 1.0 - u;
    [
        v * v * v / 6.0,
        (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0,
        u3 / 6.0,
    ]
}

impl TensorSpline {
    /// First coefficient index and weights along one axis.
    #[inline]
    fn axis(&self, a: usize, x: f64) -> (usize, [f64; 4]) {
        let intervals = self.counts[a] - 3;
        let s = ((x - self.lo[a]) / (self.hi[a] - self.lo[a])).clamp(0.0, 1.0) * intervals as f64;
        let i = (s.floor() as usize).min(intervals - 1);
        (i, weights(s - i as f64))
    }

    /// Whether a point lies inside the spline's box.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
    }

    /// The spline's value (clamped onto the box outside it).
    #[inline]
    pub fn eval(&self, p: &Vector3<f64>) -> f64 {
        let (ix, wx) = self.axis(0, p.x);
        let (iy, wy) = self.axis(1, p.y);
        let (iz, wz) = self.axis(2, p.z);
        let [nx, ny, _] = self.counts;
        let mut sum = 0.0;
        for (c, wzc) in wz.iter().enumerate() {
            for (b, wyb) in wy.iter().enumerate() {
                let row = ((iz + c) * ny + iy + b) * nx + ix;
                let coeffs = &self.coefficients[row..row + 4];
                let inner =
                    coeffs[0] * wx[0] + coeffs[1] * wx[1] + coeffs[2] * wx[2] + coeffs[3] * wx[3];
                sum += wzc * wyb * inner;
            }
        }
        sum
    }

    /// Fits values at points by least squares with a second-difference
    /// penalty of weight `smoothing` (relative to the data's mean weight) on
    /// each axis. Returns `None` if the system is singular.
    pub fn fit(
        points: &[Vector3<f64>],
        values: &[f64],
        lo: [f64; 3],
        hi: [f64; 3],
        counts: [usize; 3],
        smoothing: f64,
    ) -> Option<TensorSpline> {
        assert_eq!(points.len(), values.len());
        assert!(counts.iter().all(|&c| c >= 4));
        let mut spline = TensorSpline {
            lo,
            hi,
            counts,
            coefficients: vec![0.0; counts[0] * counts[1] * counts[2]],
        };
        let n = spline.coefficients.len();
        let [nx, ny, nz] = counts;
        let mut normal = DMatrix::<f64>::zeros(n, n);
        let mut rhs = DVector::<f64>::zeros(n);
        let mut idx = [0usize; 64];
        let mut w = [0.0f64; 64];
        for (p, &v) in points.iter().zip(values) {
            let (ix, wx) = spline.axis(0, p.x);
            let (iy, wy) = spline.axis(1, p.y);
            let (iz, wz) = spline.axis(2, p.z);
            for k in 0..64 {
                let (a, b, c) = (k % 4, (k / 4) % 4, k / 16);
                idx[k] = ((iz + c) * ny + iy + b) * nx + ix + a;
                w[k] = wx[a] * wy[b] * wz[c];
            }
            for i in 0..64 {
                rhs[idx[i]] += w[i] * v;
                for j in 0..64 {
                    normal[(idx[i], idx[j])] += w[i] * w[j];
                }
            }
        }
        let mean_diag = normal.diagonal().mean();
        let mu = smoothing * mean_diag;
        let flat = |x: usize, y: usize, z: usize| (z * ny + y) * nx + x;
        let mut penalize = |i0: usize, i1: usize, i2: usize| {
            let d = [(i0, 1.0), (i1, -2.0), (i2, 1.0)];
            for &(a, wa) in &d {
                for &(b, wb) in &d {
                    normal[(a, b)] += mu * wa * wb;
                }
            }
        };
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    if x + 2 < nx {
                        penalize(flat(x, y, z), flat(x + 1, y, z), flat(x + 2, y, z));
                    }
                    if y + 2 < ny {
                        penalize(flat(x, y, z), flat(x, y + 1, z), flat(x, y + 2, z));
                    }
                    if z + 2 < nz {
                        penalize(flat(x, y, z), flat(x, y, z + 1), flat(x, y, z + 2));
                    }
                }
            }
        }
        let solution = normal.cholesky()?.solve(&rhs);
        spline.coefficients = solution.iter().copied().collect();
        Some(spline)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_cubic_polynomial_exactly() {
        // Cubic B-splines span the cubics: the fit of a cubic is exact, and
        // the second-difference penalty is zero on linear coefficient
        // sequences, so use no penalty here.
        let f = |p: &Vector3<f64>| {
            1.0 + 0.5 * p.x - p.y * p.y + 0.25 * p.x * p.y * p.z + 0.1 * p.z.powi(3)
        };
        let mut pts = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                for k in 0..9 {
                    pts.push(Vector3::new(
                        -1.0 + 2.0 * i as f64 / 11.0,
                        -1.0 + 2.0 * j as f64 / 11.0,
                        0.5 * k as f64 / 8.0,
                    ));
                }
            }
        }
        let vals: Vec<f64> = pts.iter().map(f).collect();
        let s = TensorSpline::fit(
            &pts,
            &vals,
            [-1.0, -1.0, 0.0],
            [1.0, 1.0, 0.5],
            [7, 7, 5],
            0.0,
        )
        .unwrap();
        for p in [
            Vector3::new(0.13, -0.77, 0.31),
            Vector3::new(-0.99, 0.5, 0.01),
        ] {
            assert!(
                (s.eval(&p) - f(&p)).abs() < 1e-9,
                "{} vs {}",
                s.eval(&p),
                f(&p)
            );
        }
    }
}

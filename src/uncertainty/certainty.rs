//! The certainty of a placement: C*(Σ) = erf(α / (√λ* √2))³ (Eq. 1), and the
//! exact probability it stands in for, P(‖x‖ ≤ α) for x ~ N(0, Σ).
//!
//! Note: C* is the probability that an *isotropic* N(0, λ* I) lands in the
//! cube of half-side α. For the paper's covariances (one dominant eigenvalue,
//! two small ones) it is below the exact sphere probability, i.e.
//! conservative; for a nearly isotropic Σ it is above it, because the cube
//! contains the sphere. [`sphere_probability`] measures the difference.

use nalgebra::Matrix3;
use std::f64::consts::{FRAC_2_SQRT_PI, PI};
use std::sync::OnceLock;

/// The error function, to about 1e-15 absolute: a positive-term series below
/// 2.5 and Lentz's continued fraction for erfc above.
pub fn erf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    let a = x.abs();
    let v = if a < 2.5 {
        // erf(x) = 2/√π e^{−x²} Σ (2x²)ⁿ x / (1·3·…·(2n+1))
        let two_x2 = 2.0 * a * a;
        let mut term = a;
        let mut sum = a;
        let mut n = 0.0;
        while term > 1e-17 * sum {
            n += 1.0;
            term *= two_x2 / (2.0 * n + 1.0);
            sum += term;
        }
        FRAC_2_SQRT_PI * (-a * a).exp() * sum
    } else if a < 6.0 {
        1.0 - erfc_continued_fraction(a)
    } else {
        1.0
    };
    v.copysign(x)
}

/// erfc(x) for x ≥ 2.5: e^{−x²}/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …)))).
fn erfc_continued_fraction(x: f64) -> f64 {
    let tiny = 1e-300;
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for n in 1..200 {
        let an = n as f64 * 0.5;
        d = x + an * d;
        d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
        c = x + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-x * x).exp() / (f * PI.sqrt())
}

/// Eigenvalues of a symmetric 3×3 matrix, largest first (closed form,
/// trigonometric solution of the characteristic cubic).
pub fn symmetric_eigenvalues(a: &Matrix3<f64>) -> [f64; 3] {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let diag = [a[(0, 0)], a[(1, 1)], a[(2, 2)]];
    if p1 <= 1e-30 * (diag[0].abs() + diag[1].abs() + diag[2].abs()).powi(2) {
        let mut d = diag;
        d.sort_by(|x, y| y.total_cmp(x));
        return d;
    }
    let q = (diag[0] + diag[1] + diag[2]) / 3.0;
    let p2 = (diag[0] - q).powi(2) + (diag[1] - q).powi(2) + (diag[2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = (a - Matrix3::from_diagonal_element(q)) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * PI / 3.0).cos();
    let e2 = 3.0 * q - e1 - e3;
    [e1, e2, e3]
}

/// λ*, the largest eigenvalue of a covariance.
#[inline]
pub fn largest_eigenvalue(sigma: &Matrix3<f64>) -> f64 {
    symmetric_eigenvalues(sigma)[0]
}

/// C* from λ* (m²) and the acceptance radius α (m).
#[inline]
pub fn certainty_from_lambda(lambda_star: f64, alpha: f64) -> f64 {
    if lambda_star <= 0.0 {
        return 1.0;
    }
    erf(alpha / (lambda_star.sqrt() * std::f64::consts::SQRT_2)).powi(3)
}

/// Eq. 1: C*(Σ) = erf(α / (√λ* √2))³.
#[inline]
pub fn certainty(sigma: &Matrix3<f64>, alpha: f64) -> f64 {
    certainty_from_lambda(largest_eigenvalue(sigma), alpha)
}

/// Gauss–Legendre nodes and weights on [−1, 1], 16 points (Newton on P₁₆).
fn gauss_legendre_16() -> &'static [(f64, f64); 16] {
    static NODES: OnceLock<[(f64, f64); 16]> = OnceLock::new();
    NODES.get_or_init(|| {
        let n = 16;
        let mut out = [(0.0, 0.0); 16];
        for (i, slot) in out.iter_mut().enumerate() {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 0.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let k = k as f64;
                    let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            *slot = (x, 2.0 / ((1.0 - x * x) * dp * dp));
        }
        out
    })
}

/// P(λ2 z2² + λ3 z3² ≤ ρ²) for independent standard normals: in elliptic
/// polar coordinates, (1/π) ∫₀^π 1 − exp(−ρ² / (2 g(φ))) dφ with
/// g = λ2 cos²φ + λ3 sin²φ; periodic, so the trapezoid rule converges
/// geometrically. Doubled until it settles.
fn disk_probability(rho2: f64, l2: f64, l3: f64) -> f64 {
    if rho2 <= 0.0 {
        return 0.0;
    }
    let term = |phi: f64| {
        let g = l2 * phi.cos().powi(2) + l3 * phi.sin().powi(2);
        if g <= 0.0 {
            1.0
        } else {
            1.0 - (-rho2 / (2.0 * g)).exp()
        }
    };
    let mut n = 16;
    let mut sum: f64 = (0..n).map(|j| term(PI * j as f64 / n as f64)).sum();
    let mut prev = sum / n as f64;
    while n < 1 << 16 {
        // Add the midpoints of the current grid.
        sum += (0..n)
            .map(|j| term(PI * (j as f64 + 0.5) / n as f64))
            .sum::<f64>();
        n *= 2;
        let est = sum / n as f64;
        if (est - prev).abs() < 1e-14 {
            return est;
        }
        prev = est;
    }
    prev
}

/// The exact probability that x ~ N(0, Σ) lies inside the sphere of radius
/// α: ∫ N(x₁; 0, λ₁) P(disk of radius √(α² − x₁²)) dx₁ along the largest
/// eigen-axis. With x₁ = α sin t the disk radius α cos t is smooth up to the
/// sphere's pole, so composite 16-point Gauss–Legendre in t converges fast
/// (about 1e-12 absolute); t stops where the density is below e^{−800}.
pub fn sphere_probability(sigma: &Matrix3<f64>, alpha: f64) -> f64 {
    let [l1, l2, l3] = symmetric_eigenvalues(sigma).map(|l| l.max(0.0));
    if l1 <= 0.0 {
        return 1.0;
    }
    let s1 = l1.sqrt();
    let t_max = (40.0 * s1 / alpha).min(1.0).asin();
    let panels = 64;
    let h = t_max / panels as f64;
    let nodes = gauss_legendre_16();
    let mut total = 0.0;
    for p in 0..panels {
        let a = p as f64 * h;
        for &(x, w) in nodes {
            let t = a + 0.5 * h * (x + 1.0);
            let (sin, cos) = t.sin_cos();
            let z = alpha * sin / s1;
            let density = (-0.5 * z * z).exp() / ((2.0 * PI).sqrt() * s1);
            let rho = alpha * cos;
            total += 0.5 * h * w * density * disk_probability(rho * rho, l2, l3) * alpha * cos;
        }
    }
    // Both halves of the x₁ axis.
    (2.0 * total).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erf_matches_tabulated_values() {
        // Abramowitz & Stegun Table 7.1 / high-precision references.
        let table = [
            (0.1, 0.112_462_916_018_284_9),
            (0.5, 0.520_499_877_813_046_5),
            (1.0, 0.842_700_792_949_714_9),
            (2.0, 0.995_322_265_018_952_7),
            (2.5, 0.999_593_047_982_555),
            (3.0, 0.999_977_909_503_001_4),
            (4.0, 0.999_999_984_582_742_1),
        ];
        for (x, v) in table {
            assert!((erf(x) - v).abs() < 2e-15, "erf({x}) = {} vs {v}", erf(x));
            assert!((erf(-x) + v).abs() < 2e-15);
        }
        assert_eq!(erf(0.0), 0.0);
        assert_eq!(erf(10.0), 1.0);
    }

    #[test]
    fn eigenvalues_match_nalgebra() {
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.0, 0.05, -0.1, 0.05, 1e-3);
        let ours = symmetric_eigenvalues(&m);
        let mut theirs: Vec<f64> = m.symmetric_eigen().eigenvalues.iter().copied().collect();
        theirs.sort_by(|a, b| b.total_cmp(a));
        for i in 0..3 {
            assert!((ours[i] - theirs[i]).abs() < 1e-13, "{ours:?} {theirs:?}");
        }
    }
}

//! The one-dimensional example of §III: beacons whose reading variance is a
//! function of distance, fused by Algorithm 1 (scalar form), and the
//! coverage a required certainty leaves.

/// Algorithm 1 for scalar variances: Σ ← Σ − Σ²/(Σ + Σ_i).
pub fn fuse(variances: &[f64]) -> Option<f64> {
    let (first, rest) = variances.split_first()?;
    Some(rest.iter().fold(*first, |s, v| s - s * s / (s + v)))
}

/// The largest distance d ∈ [0, max] from a beacon at which
/// `certainty(sigma(d)) ≥ required`, for a variance that grows with d and a
/// certainty that falls with the variance (bisection to 1e-12).
pub fn coverage_radius(
    sigma: impl Fn(f64) -> f64,
    certainty: impl Fn(f64) -> f64,
    required: f64,
    max: f64,
) -> f64 {
    let ok = |d: f64| certainty(sigma(d)) >= required;
    if !ok(0.0) {
        return 0.0;
    }
    if ok(max) {
        return max;
    }
    let (mut lo, mut hi) = (0.0, max);
    while hi - lo > 1e-12 {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

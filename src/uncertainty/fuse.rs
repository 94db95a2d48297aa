//! Algorithm 1 (Smith & Cheeseman 1986): fusing uncertain position readings.

use nalgebra::{Matrix3, Vector3};

/// A position reading with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reading {
    pub position: Vector3<f64>,
    pub covariance: Matrix3<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FuseError {
    #[error("no readings to fuse")]
    Empty,
    #[error("reading {0} has a covariance that is not positive definite")]
    Singular(usize),
}

/// Fuses readings one after another: K = Σ(Σ + Σ_i)⁻¹, x ← x + K(x_i − x),
/// Σ ← Σ − KΣ. The result is the information-weighted mean, so it does not
/// depend on the order of the readings beyond rounding.
pub fn fuse(readings: &[Reading]) -> Result<Reading, FuseError> {
    fold(readings.iter().copied())
}

/// Fuses covariances only (Algorithm 1 exactly as the paper writes it).
pub fn fuse_covariances(covariances: &[Matrix3<f64>]) -> Result<Matrix3<f64>, FuseError> {
    let readings = covariances.iter().map(|&covariance| Reading {
        position: Vector3::zeros(),
        covariance,
    });
    fold(readings).map(|r| r.covariance)
}

fn fold(mut readings: impl Iterator<Item = Reading>) -> Result<Reading, FuseError> {
    let first = readings.next().ok_or(FuseError::Empty)?;
    let (mut x, mut s) = (first.position, first.covariance);
    for (i, r) in readings.enumerate() {
        let k = s
            * (s + r.covariance)
                .try_inverse()
                .ok_or(FuseError::Singular(i + 1))?;
        x += k * (r.position - x);
        s -= k * s;
        s = (s + s.transpose()) * 0.5;
    }
    Ok(Reading {
        position: x,
        covariance: s,
    })
}

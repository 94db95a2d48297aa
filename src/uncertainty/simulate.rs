//! The noise simulator of §IV: a marker at relative position r lying on the
//! floor under the downward camera, its corners projected through the lens,
//! Gaussian pixel noise added, undistorted to bearings and solved for pose;
//! the spread of the solved positions is the reading's noise distribution.

use crate::camera::KannalaBrandt;
use crate::fiducial::{marker_corners, solve_square_bearings};
use crate::rng::{SimRng, gaussian};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// `camera_from_marker` of a marker lying face-up on the floor under a
/// downward camera, its x axis along the camera's x: marker z (out of its
/// face) points back up at the camera, −z in the camera frame.
pub fn floor_marker_rotation() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)))
}

/// The simulator's setting: the lens, the marker and the corner noise.
#[derive(Clone, Copy, Debug)]
pub struct NoiseSimulator<'a> {
    pub camera: &'a KannalaBrandt,
    /// Marker side (m), between the outer corners of its black border.
    pub marker_size: f64,
    /// Standard deviation of the corner noise, pixels per coordinate.
    pub pixel_noise: f64,
}

/// The measured noise distribution at one relative position.
#[derive(Clone, Debug)]
pub struct NoiseStats {
    /// The true relative position (marker centre in the camera frame).
    pub position: Vector3<f64>,
    pub mean: Vector3<f64>,
    pub covariance: Matrix3<f64>,
    /// Eigenvalues of the covariance, largest first (m²).
    pub eigenvalues: [f64; 3],
    /// The unit eigenvector of the largest eigenvalue.
    pub largest_eigenvector: Vector3<f64>,
    /// Draws that gave a pose / draws that did not (a noisy corner outside
    /// the lens's field, or a degenerate solve).
    pub solved: usize,
    pub failed: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulateError {
    #[error("a marker at ({0:.3}, {1:.3}, {2:.3}) m is outside the camera's valid field")]
    OutOfField(f64, f64, f64),
    #[error("only {solved} of {draws} noisy draws at ({x:.3}, {y:.3}, {z:.3}) m gave a pose")]
    TooFewSolves {
        solved: usize,
        draws: usize,
        x: f64,
        y: f64,
        z: f64,
    },
}

impl NoiseSimulator<'_> {
    /// Draws `samples` noisy observations of a floor marker at `r` and
    /// measures the distribution of its solved position.
    pub fn simulate(
        &self,
        r: &Vector3<f64>,
        samples: usize,
        rng: &mut SimRng,
    ) -> Result<NoiseStats, SimulateError> {
        let rot = floor_marker_rotation();
        let model = marker_corners(self.marker_size);
        let mut clean = [Vector2::zeros(); 4];
        for (i, c) in model.iter().enumerate() {
            clean[i] = self
                .camera
                .project(&(rot * c + r))
                .ok_or(SimulateError::OutOfField(r.x, r.y, r.z))?;
        }
        let mut positions = Vec::with_capacity(samples);
        let mut failed = 0;
        'draw: for _ in 0..samples {
            let mut bearings = [Vector3::zeros(); 4];
            for i in 0..4 {
                let noisy =
                    clean[i] + Vector2::new(gaussian(rng), gaussian(rng)) * self.pixel_noise;
                match self.camera.unproject(&noisy) {
                    Some(b) => bearings[i] = b,
                    None => {
                        failed += 1;
                        continue 'draw;
                    }
                }
            }
            match solve_square_bearings(&bearings, self.marker_size) {
                Ok((best, _)) => positions.push(best.translation),
                Err(_) => failed += 1,
            }
        }
        let solved = positions.len();
        if solved < 10 || solved * 10 < samples * 9 {
            return Err(SimulateError::TooFewSolves {
                solved,
                draws: samples,
                x: r.x,
                y: r.y,
                z: r.z,
            });
        }
        let mean = positions.iter().sum::<Vector3<f64>>() / solved as f64;
        let mut covariance = Matrix3::zeros();
        for p in &positions {
            let d = p - mean;
            covariance += d * d.transpose();
        }
        covariance /= (solved - 1) as f64;
        let eig = covariance.symmetric_eigen();
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        Ok(NoiseStats {
            position: *r,
            mean,
            covariance,
            eigenvalues: order.map(|k| eig.eigenvalues[k]),
            largest_eigenvector: eig.eigenvectors.column(order[0]).into_owned(),
            solved,
            failed,
        })
    }
}

//! The paper's noise model: Σ(r) prediction (Algorithm 2), Smith–Cheeseman
//! fusion (Algorithm 1), the certainty bound C* (Eq. 1) and the exact sphere
//! probability it approximates, the Monte Carlo noise simulator of §IV, and
//! the calibrated largest-eigenvalue predictor β with its validation.

mod certainty;
mod fuse;
mod model;
pub mod one_d;
mod plot;
mod predict;
mod simulate;
mod spline;

pub use certainty::{certainty, certainty_from_lambda, erf, largest_eigenvalue, sphere_probability, symmetric_eigenvalues};
pub use fuse::{fuse, fuse_covariances, FuseError, Reading};
pub use model::{calibrate, validate, CalibrationConfig, Case, Grid, Predictor, TwoWorst, NoiseModel, Validation, DEFAULT_NOISE_MODEL_JSON, MODEL_FORMAT, MODEL_VERSION};
pub use plot::eigenvector_svg;
pub use predict::{predict_covariance, EigenvaluePredictor};
pub use simulate::{floor_marker_rotation, NoiseSimulator, NoiseStats, SimulateError};
pub use spline::TensorSpline;

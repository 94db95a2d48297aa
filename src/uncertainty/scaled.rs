//! The calibrated noise model applied to markers of another size.

use super::model::NoiseModel;
use super::predict::EigenvaluePredictor;
use nalgebra::Vector3;

/// The noise model for markers of another size: a marker k times larger
/// seen from k times farther gives the same image, so its position error is
/// k times larger: λ*(r) = k² β(r / k). λ_i is an upper bound on the small
/// eigenvalues, not a fit: it stays as it is while the largest second
/// eigenvalue the model's validation measured, scaled by k², is still below
/// it, and grows with k² beyond.
pub struct ScaledNoise<'a> {
    pub model: &'a NoiseModel,
    pub scale: f64,
}

impl EigenvaluePredictor for ScaledNoise<'_> {
    fn largest_eigenvalue(&self, r: &Vector3<f64>) -> f64 {
        self.scale * self.scale * self.model.largest_eigenvalue(&(r / self.scale))
    }
}

impl ScaledNoise<'_> {
    pub fn in_field(&self, r: &Vector3<f64>) -> bool {
        self.model.in_field(&(r / self.scale))
    }

    pub fn lambda_i(&self) -> f64 {
        let measured = self.model.validation.max_second_eigenvalue;
        let k2 = self.scale * self.scale;
        if measured.is_finite() {
            self.model.lambda_i.max(k2 * measured)
        } else {
            k2 * self.model.lambda_i
        }
    }
}

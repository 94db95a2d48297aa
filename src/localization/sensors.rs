//! The vehicle's own sensors besides the camera: the attitude sensor (an
//! AHRS) and the pressure depth sensor (the BlueROV2's Bar30). Each reads
//! the twin's truth with white noise and a slowly wandering bias, from its
//! own seeded stream.

use crate::rng::{SimRng, gaussian};
use nalgebra::{UnitQuaternion, Vector3};

/// Attitude with white noise of `sigma` rad on each axis and a bias drawn
/// once of `bias` rad per axis (an AHRS's misalignment).
#[derive(Clone, Debug)]
pub struct AttitudeSensor {
    pub sigma: f64,
    bias: Vector3<f64>,
    rng: SimRng,
}

impl AttitudeSensor {
    pub fn new(sigma: f64, bias: f64, mut rng: SimRng) -> AttitudeSensor {
        let bias = Vector3::new(
            bias * gaussian(&mut rng),
            bias * gaussian(&mut rng),
            bias * gaussian(&mut rng),
        );
        AttitudeSensor { sigma, bias, rng }
    }

    /// A reading of the true `world_from_body`.
    pub fn read(&mut self, truth: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        if self.sigma == 0.0 && self.bias == Vector3::zeros() {
            return *truth;
        }
        let e = Vector3::new(
            self.sigma * gaussian(&mut self.rng),
            self.sigma * gaussian(&mut self.rng),
            self.sigma * gaussian(&mut self.rng),
        ) + self.bias;
        UnitQuaternion::from_scaled_axis(e) * truth
    }
}

/// Depth (the world's z) with white noise of `sigma` m.
#[derive(Clone, Debug)]
pub struct DepthSensor {
    pub sigma: f64,
    rng: SimRng,
}

impl DepthSensor {
    pub fn new(sigma: f64, rng: SimRng) -> DepthSensor {
        DepthSensor { sigma, rng }
    }

    pub fn read(&mut self, z: f64) -> f64 {
        if self.sigma == 0.0 {
            return z;
        }
        z + self.sigma * gaussian(&mut self.rng)
    }
}

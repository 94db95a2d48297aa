//! Vehicle and water parameters with their published defaults.

use serde::{Deserialize, Serialize};

/// The vehicle: a BlueROV2 Heavy (von Benzon et al., "An open-source
/// benchmark simulator: control of a BlueROV2 underwater robot", JMSE 2022;
/// values as collected in DESIGN.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Dry mass, kg.
    pub mass: f64,
    /// Displaced volume, m³.
    pub volume: f64,
    /// Principal moments of inertia, kg·m².
    pub inertia: [f64; 3],
    /// Centre of buoyancy above the centre of gravity, m.
    pub buoyancy_offset: f64,
    /// Size (length, width, height), m.
    pub size: [f64; 3],
    /// Added mass (X, Y, Z, K, M, N).
    pub added_mass: [f64; 6],
    /// Linear damping (X, Y, Z, K, M, N).
    pub linear_damping: [f64; 6],
    /// Quadratic damping (X, Y, Z, K, M, N).
    pub quadratic_damping: [f64; 6],
    /// Thrust limits of one T200 thruster, N (forward, reverse).
    pub thrust_limits: [f64; 2],
    /// Active ballast: the most air it holds (m³) and how fast it fills or
    /// empties (m³/s). Enough to carry one cement block near neutral.
    pub ballast_capacity: f64,
    pub ballast_rate: f64,
    /// Gripper: time to close or open (s; the authors' servo took about
    /// 12 s) and how far from its jaws a handle or block top may be (m).
    pub gripper_time: f64,
    pub gripper_range: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            mass: 13.5,
            volume: 0.0134,
            inertia: [0.26, 0.23, 0.37],
            buoyancy_offset: 0.01,
            size: [0.4571, 0.575, 0.2539],
            added_mass: [6.3567, 7.1206, 18.6863, 0.1858, 0.1348, 0.2215],
            linear_damping: [13.7, 0.0, 33.0, 0.0, 0.8, 0.0],
            quadratic_damping: [141.0, 217.0, 190.0, 1.192, 0.470, 1.500],
            thrust_limits: [51.0, -40.0],
            ballast_capacity: 0.012,
            ballast_rate: 0.0005,
            gripper_time: 12.0,
            gripper_range: 0.03,
        }
    }
}

/// The water the twin runs in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaterParams {
    /// kg/m³: 1000 for a pool, 1027 for the sea.
    pub density: f64,
    /// Constant current, m/s (world frame).
    pub current: [f64; 3],
}

impl Default for WaterParams {
    fn default() -> Self {
        WaterParams {
            density: 1000.0,
            current: [0.0; 3],
        }
    }
}

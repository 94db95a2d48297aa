//! The vehicle's hydrodynamics (Fossen, "Handbook of Marine Craft
//! Hydrodynamics and Motion Control", 2011: linear and quadratic damping,
//! restoring forces) and its thrusters (the BlueROV2 Heavy's eight T200),
//! in the body frame: x forward, y left, z up, origin at the centre of
//! gravity. Pure nalgebra; the rapier world applies what this computes.

use crate::scene::{VehicleParams, WaterParams, reachable_inverse, thrust_matrix};
use nalgebra::{DMatrix, Matrix3, Vector3, Vector6};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.80665;

/// Generalized force in the body frame: force (N) then torque (N·m).
pub type Wrench = Vector6<f64>;

/// Hydrodynamic forces on the hull.
#[derive(Clone, Debug)]
pub struct Hydrodynamics {
    pub params: VehicleParams,
    pub density: f64,
}

impl Hydrodynamics {
    pub fn new(vehicle: &VehicleParams, water: &WaterParams) -> Self {
        Hydrodynamics {
            params: vehicle.clone(),
            density: water.density,
        }
    }

    /// Damping on the velocity relative to the water, `nu_r` = (u, v, w, p,
    /// q, r) in the body frame: −(D_l + D_q |ν_r|) ν_r per axis.
    pub fn damping(&self, nu_r: &Vector6<f64>) -> Wrench {
        Vector6::from_fn(|i, _| {
            -(self.params.linear_damping[i] + self.params.quadratic_damping[i] * nu_r[i].abs())
                * nu_r[i]
        })
    }

    /// Weight at the centre of gravity and buoyancy of `volume` (m³) at the
    /// centre of buoyancy, in the body frame, for the body's orientation
    /// `world_from_body`.
    pub fn restoring(&self, world_from_body: &Matrix3<f64>, volume: f64) -> Wrench {
        let down_body = world_from_body.transpose() * Vector3::new(0.0, 0.0, -1.0);
        let weight = down_body * (self.params.mass * GRAVITY);
        let buoyancy = -down_body * (self.density * volume * GRAVITY);
        let cb = Vector3::new(0.0, 0.0, self.params.buoyancy_offset);
        let torque = cb.cross(&buoyancy);
        let f = weight + buoyancy;
        Vector6::new(f.x, f.y, f.z, torque.x, torque.y, torque.z)
    }

    /// Rigid-body mass plus added mass, per body axis (surge, sway, heave,
    /// roll, pitch, yaw): what a force on that axis accelerates.
    pub fn effective_inertia(&self) -> Vector6<f64> {
        let p = &self.params;
        Vector6::new(
            p.mass + p.added_mass[0],
            p.mass + p.added_mass[1],
            p.mass + p.added_mass[2],
            p.inertia[0] + p.added_mass[3],
            p.inertia[1] + p.added_mass[4],
            p.inertia[2] + p.added_mass[5],
        )
    }

    /// The displaced volume at which weight and buoyancy cancel.
    pub fn neutral_volume(&self) -> f64 {
        self.params.mass / self.density
    }
}

/// The thrusters: position (m) and unit thrust direction of each in the
/// body frame. By default the BlueROV2 Heavy's eight: four vectored
/// horizontal thrusters at 45° at the corners, four vertical ones outboard,
/// placed on the published frame size (0.4571 × 0.575 × 0.2539 m,
/// von Benzon et al. 2022; the frame drawings were not at hand). A scene may give its own
/// layout (`vehicle.thrusters`).
#[derive(Clone, Debug)]
pub struct Thrusters {
    pub positions: Vec<Vector3<f64>>,
    pub directions: Vec<Vector3<f64>>,
    /// Thrust limits per thruster, N (forward, reverse).
    pub max: f64,
    pub min: f64,
    /// First-order time constant of the thrust response, s.
    pub time_constant: f64,
    /// Current thrust of each thruster, N.
    pub thrust: Vec<f64>,
    /// What each thruster truly gives of its command: 1 sound, 0 dead (a
    /// fault; the truth, which the vehicle learns only through its
    /// monitor).
    pub efficiency: Vec<f64>,
    /// The thrusters the allocation counts on, as the vehicle believes
    /// them (`reallocate`).
    pub believed: Vec<f64>,
    allocation: DMatrix<f64>,
}

impl Thrusters {
    /// The vehicle's thrusters, or the wrench axis its layout cannot
    /// produce.
    pub fn from_params(params: &VehicleParams) -> Result<Self, String> {
        let (positions, directions) = params.thruster_layout();
        let n = positions.len();
        let allocation = params.thruster_allocation()?;
        Ok(Thrusters {
            positions,
            directions,
            max: params.thrust_limits[0],
            min: params.thrust_limits[1],
            time_constant: 0.1,
            thrust: vec![0.0; n],
            efficiency: vec![1.0; n],
            believed: vec![1.0; n],
            allocation,
        })
    }

    /// The allocation re-solved for thrusters that give `health` of their
    /// command each (0 dead): the pseudo-inverse of the thrust matrix with
    /// each column scaled by its health, so the wrench comes from the
    /// thrusters left. The reason, naming the axis, where they no longer
    /// span every axis (the allocation then stays as it was).
    pub fn reallocate(&mut self, health: &[f64]) -> Result<(), String> {
        // Commanded u, thruster i gives h_i·u_i: the wrench is
        // B·diag(h)·u, and u = (B·diag(h))⁺ w (a dead thruster's column is
        // zero, and so is its row of the inverse).
        let mut scaled = thrust_matrix(&self.positions, &self.directions);
        for (i, h) in health.iter().enumerate().take(scaled.ncols()) {
            scaled.column_mut(i).scale_mut(h.clamp(0.0, 1.0));
        }
        self.allocation = reachable_inverse(&scaled)?;
        self.believed = health.to_vec();
        Ok(())
    }

    /// Thruster forces for a commanded body wrench: the least-squares
    /// (pseudo-inverse) allocation, scaled down as a whole when a thruster
    /// would pass its limit, so the wrench keeps its direction.
    pub fn allocate(&self, wrench: &Wrench) -> Vec<f64> {
        let u = &self.allocation * wrench;
        let mut scale: f64 = 1.0;
        for &ui in u.iter() {
            if ui > self.max {
                scale = scale.min(self.max / ui);
            } else if ui < self.min {
                scale = scale.min(self.min / ui);
            }
        }
        u.iter().map(|ui| ui * scale).collect()
    }

    /// The largest force or torque the thrusters give along body axis `k`
    /// (0–5: surge, sway, heave, roll, pitch, yaw) without any passing its
    /// limit.
    pub fn axis_limit(&self, k: usize) -> f64 {
        let mut e = Wrench::zeros();
        e[k] = 1.0;
        let u = &self.allocation * e;
        u.iter()
            .filter(|ui| ui.abs() > 1e-12)
            .map(|&ui| {
                if ui > 0.0 {
                    self.max / ui
                } else {
                    self.min / ui
                }
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Advances the thrust of each thruster towards its command by `dt`.
    pub fn update(&mut self, command: &[f64], dt: f64) {
        let k = 1.0 - (-dt / self.time_constant).exp();
        for ((thrust, c), e) in self.thrust.iter_mut().zip(command).zip(&self.efficiency) {
            *thrust += (c.clamp(self.min, self.max) * e - *thrust) * k;
        }
    }

    /// The body wrench of the current thrusts.
    pub fn wrench(&self) -> Wrench {
        let mut w = Wrench::zeros();
        for i in 0..self.thrust.len() {
            let f = self.directions[i] * self.thrust[i];
            let t = self.positions[i].cross(&f);
            w += Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z);
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocation_reproduces_feasible_wrenches_and_saturates_in_direction() {
        let t = Thrusters::from_params(&VehicleParams::default()).unwrap();
        let mut probe = t.clone();
        for w in [
            Wrench::new(20.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            Wrench::new(0.0, -10.0, 30.0, 0.0, 0.0, 2.0),
        ] {
            probe.thrust = t.allocate(&w);
            assert!((probe.wrench() - w).norm() < 1e-9, "{:?}", probe.wrench());
        }
        // Far beyond the limits: every thruster within them, same direction.
        let w = Wrench::new(1000.0, 0.0, 500.0, 0.0, 0.0, 0.0);
        probe.thrust = t.allocate(&w);
        assert!(
            probe
                .thrust
                .iter()
                .all(|&u| u <= t.max + 1e-9 && u >= t.min - 1e-9)
        );
        let got = probe.wrench();
        assert!((got.normalize() - w.normalize()).norm() < 1e-9);
    }

    #[test]
    fn a_layout_without_vertical_thrusters_is_refused_by_axis() {
        let mut p = VehicleParams::default();
        let (pos, dir) = crate::scene::bluerov2_heavy_layout(&p.size);
        p.thrusters = Some(
            pos.iter()
                .zip(&dir)
                .take(4)
                .map(|(a, b)| crate::scene::ThrusterSpec {
                    position: [a.x, a.y, a.z],
                    direction: [b.x, b.y, b.z],
                })
                .collect(),
        );
        let e = Thrusters::from_params(&p).unwrap_err();
        assert!(e.contains("heave force"), "{e}");
    }
}

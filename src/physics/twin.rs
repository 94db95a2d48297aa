//! The rapier world the vehicle lives in, stepped at a fixed rate. Each
//! step the hydrodynamics and thrusters give a body wrench; the added mass is
//! folded into the response by scaling each body-axis component by
//! m / (m + A) (or I / (I + A)), so the acceleration is F / (m + A) without
//! using the previous step's acceleration (which made other simulators
//! unstable, DESIGN.md). Contacts act on the dry mass alone. glam stays in
//! this file: `to_glam` / `from_glam` are the boundary.

use super::vehicle::{GRAVITY, Hydrodynamics, Thrusters, Wrench};
use crate::scene::{VehicleParams, WaterParams};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3, Vector6};
use rapier3d::prelude::*;

fn to_glam(v: &Vector3<f64>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_glam(v: rapier3d::math::Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// The physics twin: the vehicle in the water (blocks, plates and the
/// gripper join it with their issue).
pub struct Twin {
    world: PhysicsWorld,
    vehicle: RigidBodyHandle,
    pub hydro: Hydrodynamics,
    pub thrusters: Thrusters,
    /// Displaced volume, m³ (the hull plus what the ballast holds).
    pub volume: f64,
    /// Water current, world frame, m/s.
    pub current: Vector3<f64>,
    command: [f64; 8],
    /// A wrench applied directly in the body frame (tests, disturbances).
    pub external: Wrench,
    pub dt: f64,
    pub time: f64,
}

impl Twin {
    /// A twin stepped at `rate` Hz with the vehicle at `position`, level.
    pub fn new(
        vehicle: &VehicleParams,
        water: &WaterParams,
        rate: f64,
        position: Vector3<f64>,
    ) -> Twin {
        let mut world = PhysicsWorld::default();
        world.gravity = to_glam(&Vector3::new(0.0, 0.0, -GRAVITY));
        world.integration_parameters.dt = (1.0 / rate) as f32;
        let inertia = Vector3::from(vehicle.inertia);
        let body = RigidBodyBuilder::dynamic()
            .translation(to_glam(&position))
            // Weight and buoyancy are applied as hydrostatics, not gravity.
            .gravity_scale(0.0)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(
                rapier3d::math::Vector::ZERO,
                vehicle.mass as f32,
                to_glam(&inertia),
            ))
            .build();
        let handle = world.bodies.insert(body);
        let [l, w, h] = vehicle.size;
        let hull = ColliderBuilder::cuboid(0.5 * l as f32, 0.5 * w as f32, 0.5 * h as f32)
            .density(0.0)
            .build();
        world
            .colliders
            .insert_with_parent(hull, handle, &mut world.bodies);
        Twin {
            world,
            vehicle: handle,
            hydro: Hydrodynamics::new(vehicle, water),
            thrusters: Thrusters::bluerov2_heavy(vehicle),
            volume: vehicle.volume,
            current: Vector3::from(water.current),
            command: [0.0; 8],
            external: Wrench::zeros(),
            dt: 1.0 / rate,
            time: 0.0,
        }
    }

    /// Commands a body wrench through the thruster allocation.
    pub fn command_wrench(&mut self, wrench: &Wrench) {
        self.command = self.thrusters.allocate(wrench);
    }

    /// The vehicle's pose: position of its centre of gravity and
    /// `world_from_body` orientation.
    pub fn pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let b = &self.world.bodies[self.vehicle];
        let p = b.position();
        let q = p.rotation;
        (
            from_glam(p.translation),
            UnitQuaternion::from_quaternion(Quaternion::new(
                q.w as f64, q.x as f64, q.y as f64, q.z as f64,
            )),
        )
    }

    /// Sets the vehicle's orientation (and stops it).
    pub fn set_orientation(&mut self, q: &UnitQuaternion<f64>) {
        let b = &mut self.world.bodies[self.vehicle];
        let r = rapier3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32);
        b.set_rotation(r, true);
        b.set_linvel(rapier3d::math::Vector::ZERO, true);
        b.set_angvel(rapier3d::math::Vector::ZERO, true);
    }

    /// Velocity in the body frame: (u, v, w, p, q, r).
    pub fn body_velocity(&self) -> Vector6<f64> {
        let b = &self.world.bodies[self.vehicle];
        let (_, q) = self.pose();
        let rt = q.to_rotation_matrix().matrix().transpose();
        let v = rt * from_glam(b.linvel());
        let w = rt * from_glam(b.angvel());
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    /// One fixed step.
    pub fn step(&mut self) {
        self.thrusters.update(&self.command, self.dt);
        let (_, q) = self.pose();
        let r: Matrix3<f64> = *q.to_rotation_matrix().matrix();
        let b = &self.world.bodies[self.vehicle];
        let rt = r.transpose();
        let v_r = rt * (from_glam(b.linvel()) - self.current);
        let w = rt * from_glam(b.angvel());
        let nu_r = Vector6::new(v_r.x, v_r.y, v_r.z, w.x, w.y, w.z);
        let wrench = self.thrusters.wrench()
            + self.hydro.damping(&nu_r)
            + self.hydro.restoring(&r, self.volume)
            + self.external;
        let p = &self.hydro.params;
        let rigid = Vector6::new(
            p.mass,
            p.mass,
            p.mass,
            p.inertia[0],
            p.inertia[1],
            p.inertia[2],
        );
        let eff = self.hydro.effective_inertia();
        let scaled = wrench.component_mul(&rigid).component_div(&eff);
        let f = r * Vector3::new(scaled[0], scaled[1], scaled[2]);
        let t = r * Vector3::new(scaled[3], scaled[4], scaled[5]);
        let b = &mut self.world.bodies[self.vehicle];
        b.reset_forces(true);
        b.reset_torques(true);
        b.add_force(to_glam(&f), true);
        b.add_torque(to_glam(&t), true);
        self.world.step();
        self.time += self.dt;
    }
}

//! The rapier world the vehicle lives in, stepped at a fixed rate. Each
//! step the hydrodynamics and thrusters give a body wrench; the added mass is
//! folded into the response by scaling each body-axis component by
//! m / (m + A) (or I / (I + A)), so the acceleration is F / (m + A) without
//! using the previous step's acceleration (which made other simulators
//! unstable, DESIGN.md). Contacts act on the dry mass alone. glam stays in
//! this file: `to_glam` / `from_glam` are the boundary.

use super::blocks::BlockGeometry;
use super::vehicle::{GRAVITY, Hydrodynamics, Thrusters, Wrench};
use crate::scene::{Cell, GridSpec, VehicleParams, WaterParams};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3, Vector6};
use rapier3d::prelude::*;

fn to_glam(v: &Vector3<f64>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_glam(v: rapier3d::math::Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn hull(points: &[Vector3<f64>]) -> Collider {
    let pts: Vec<rapier3d::math::Vector> = points.iter().map(to_glam).collect();
    ColliderBuilder::convex_hull(&pts)
        .expect("connector pieces are full-dimensional")
        .friction(0.5)
        .build()
}

/// A block in the twin.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockId(RigidBodyHandle);

/// How far a block is from its slot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacementError {
    /// Horizontal distance of the block's underside centre from the slot's, m.
    pub lateral: f64,
    /// Height of the underside above the slot's floor, m.
    pub vertical: f64,
    /// Angle between the block's up axis and the vertical, rad.
    pub tilt: f64,
}

impl PlacementError {
    /// Seated: within `tolerance` metres of the slot and level.
    pub fn seated(&self, tolerance: f64) -> bool {
        self.lateral <= tolerance && self.vertical.abs() <= tolerance && self.tilt <= 0.01
    }
}

/// The physics twin: the vehicle in the water, the foundation, blocks
/// (marker plates and the gripper join it with their issue).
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
    water_density: f64,
}

impl Twin {
    /// A twin stepped at `rate` Hz with the vehicle at `position`, level.
    pub fn new(
        vehicle: &VehicleParams,
        water: &WaterParams,
        rate: f64,
        position: Vector3<f64>,
    ) -> Twin {
        let mut world = PhysicsWorld {
            gravity: to_glam(&Vector3::new(0.0, 0.0, -GRAVITY)),
            ..PhysicsWorld::default()
        };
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
            water_density: water.density,
        }
    }

    /// A fixed foundation plate (top face at z = 0) spanning the given
    /// columns, with a connector pin at each.
    pub fn add_foundation(&mut self, grid: &GridSpec, columns: &[[i32; 2]]) {
        let geometry = BlockGeometry::for_grid(grid);
        let body = self.world.bodies.insert(RigidBodyBuilder::fixed().build());
        let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
        for c in columns {
            for a in 0..2 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        let p = grid.pitch;
        let centre = Vector3::new(
            0.5 * (lo[0] + hi[0]) as f64 * p,
            0.5 * (lo[1] + hi[1]) as f64 * p,
            -0.05,
        );
        let half = Vector3::new(
            0.5 * (hi[0] - lo[0] + 1) as f64 * p,
            0.5 * (hi[1] - lo[1] + 1) as f64 * p,
            0.05,
        );
        let plate = ColliderBuilder::cuboid(half.x as f32, half.y as f32, half.z as f32)
            .translation(to_glam(&centre))
            .friction(0.5)
            .build();
        self.world
            .colliders
            .insert_with_parent(plate, body, &mut self.world.bodies);
        for c in columns {
            let offset = Vector3::new(c[0] as f64 * p, c[1] as f64 * p, 0.0);
            let pin: Vec<Vector3<f64>> = geometry.pin(0.0).iter().map(|v| v + offset).collect();
            self.world
                .colliders
                .insert_with_parent(hull(&pin), body, &mut self.world.bodies);
        }
    }

    /// A block with its underside centre at `position`, level, at rest; it
    /// sinks with its submerged weight (gravity scaled by 1 − ρ_water/ρ_block)
    /// and is slowed by the water.
    pub fn spawn_block(&mut self, grid: &GridSpec, position: Vector3<f64>) -> BlockId {
        let geometry = BlockGeometry::for_grid(grid);
        let body = RigidBodyBuilder::dynamic()
            .translation(to_glam(&position))
            .gravity_scale((1.0 - self.water_density / geometry.density) as f32)
            .linear_damping(2.0)
            .angular_damping(2.0)
            .can_sleep(false)
            .build();
        let handle = self.world.bodies.insert(body);
        for piece in geometry.block_pieces() {
            let mut c = hull(&piece);
            c.set_density(geometry.density as f32);
            self.world
                .colliders
                .insert_with_parent(c, handle, &mut self.world.bodies);
        }
        BlockId(handle)
    }

    /// Where a block is against a slot of the grid.
    pub fn placement_error(&self, block: BlockId, grid: &GridSpec, slot: &Cell) -> PlacementError {
        let b = &self.world.bodies[block.0];
        let pos = from_glam(b.position().translation);
        let q = b.position().rotation;
        let up = q * rapier3d::math::Vector::Z;
        let target = Vector3::new(
            slot[0] as f64 * grid.pitch,
            slot[1] as f64 * grid.pitch,
            slot[2] as f64 * grid.layer,
        );
        PlacementError {
            lateral: ((pos.x - target.x).powi(2) + (pos.y - target.y).powi(2)).sqrt(),
            vertical: pos.z - target.z,
            tilt: (up.z as f64).clamp(-1.0, 1.0).acos(),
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

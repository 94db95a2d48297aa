//! The rapier world the vehicle lives in, stepped at a fixed rate. Each
//! step the hydrodynamics and thrusters give a body wrench. The added mass is
//! folded into the body rather than applied from the previous step's
//! acceleration (which made other simulators unstable): the
//! rotational added mass into the principal inertia, the heave added mass
//! into the mass; surge and sway forces are scaled by (m + A_Z)/(m + A_X or
//! A_Y) so each axis accelerates its own m + A. Loads from contacts and the
//! gripper meet m + A_Z on every axis (exact in heave). glam stays in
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

/// A pin stands on what carries it and has no underside to push with:
/// its cone and tip push what touches them outwards and up. A convex
/// piece's contacts do not know that: the pin's flat foot lies in the
/// plane of the surface it stands on, and a socket's rim corner pressed a
/// fraction of a millimetre into that surface beside the pin's base finds
/// the shortest way out of the pin down through its foot, so the contact
/// pushes the load under the pin. Seen in the twin as a plate or block that
/// would not come up under 35 N of lift, held by one contact of normal
/// (0.24, −0.16, −0.96) a fifth of a millimetre deep, at a few percent of
/// takes. (Sinking the pin's foot into the surface, its cone carried on
/// down, moved the fault: the contacts of the sunk part with a rim pressed
/// into the seat pushed the load down through the whole pin; a socket rim
/// flared 2 mm wider made it more frequent.) So a pin's
/// contacts that would push the other body down are dropped, as a one-way
/// platform's are.
struct PinsPushUp;

/// A collider's `user_data`: a foundation's pin…
const PIN_COLLIDER: u128 = 1;
/// …or a block, whose pin is its piece number `user_data >> 8`.
const BLOCK_WITH_PIN: u128 = 2;

impl PhysicsHooks for PinsPushUp {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let Some(m) = context.rigid() else {
            return;
        };
        let pin = |c: ColliderHandle, piece: u32| {
            let data = context.colliders.get(c).map_or(0, |c| c.user_data);
            match data & 0xff {
                PIN_COLLIDER => true,
                BLOCK_WITH_PIN => u128::from(piece) == data >> 8,
                _ => false,
            }
        };
        // The normal points from the first collider to the second, the
        // way the first pushes the second.
        let n = *m.normal;
        let down = (pin(context.collider1, m.manifold.subshape1) && n.z < 0.0)
            || (pin(context.collider2, m.manifold.subshape2) && n.z > 0.0);
        if down && let Some(m) = context.rigid_mut() {
            m.solver_contacts.clear();
        }
    }
}

fn hull(points: &[Vector3<f64>]) -> Collider {
    let pts: Vec<rapier3d::math::Vector> = points.iter().map(to_glam).collect();
    ColliderBuilder::convex_hull(&pts)
        .expect("connector pieces are full-dimensional")
        .friction(0.5)
        .build()
}

/// One collider made of convex pieces: a single broad-phase entry a body.
fn compound(pieces: &[Vec<Vector3<f64>>], density: f64) -> Collider {
    let shapes: Vec<(rapier3d::math::Pose, SharedShape)> = pieces
        .iter()
        .map(|p| {
            let pts: Vec<rapier3d::math::Vector> = p.iter().map(to_glam).collect();
            (
                rapier3d::math::Pose::IDENTITY,
                SharedShape::convex_hull(&pts).expect("connector pieces are full-dimensional"),
            )
        })
        .collect();
    ColliderBuilder::compound(shapes)
        .density(density as f32)
        .friction(0.5)
        .build()
}

/// Mass of a marker plate, kg: an aluminium frame carrying the marker over
/// a socket (the authors' Fig. 5 shows a frame, not a solid; its mass is
/// not given, 3 kg is our assumption). It weighs 19 N in water.
pub const PLATE_MASS: f64 = 3.0;

/// The gripper's closure below which it no longer holds its load. The
/// jaws hold a handle by its shape, closed around it: once they have
/// opened a tenth of their travel (1.2 s of the authors' 12 s servo) the
/// handle is free of them. Held longer, a load on its pin is tied to a
/// vehicle that the thrusters' noise moves about, and the pin jams in its
/// socket; letting go at half the travel held it 6 s.
pub const GRIPPER_LETS_GO: f64 = 0.9;

/// A handle taken leaning more than this (rad) is drawn level as it is
/// lifted clear (the jaws' V seats it under the load's weight, at
/// `LEVEL_RATE` rad/s); less, it is held as it was taken.
pub const GRIP_LEVELS: f64 = 0.05;
pub const LEVEL_RATE: f64 = 0.2;

/// A foundation plate's thickness, m: its top at z = 0, its underside on
/// the seabed (the authors' foundation was a plate laid on the pool's
/// floor).
pub const FOUNDATION_THICKNESS: f64 = 0.1;

/// The gripper's wrist: roll and pitch stiffness (N·m/rad), damping
/// (N·m·s/rad) and the most torque it holds (N·m). Our values: stiff enough
/// to carry a plate upright through a transit, soft enough to yield to the
/// cones.
pub const WRIST_STIFFNESS: f32 = 30.0;
pub const WRIST_DAMPING: f32 = 3.0;
pub const WRIST_TORQUE: f32 = 4.0;

/// What a body of the twin is, for those who draw or inspect it.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyKind {
    Block,
    /// A marker plate with its face this high above its underside, carrying
    /// marker `marker` of the scene (if any).
    Plate {
        face_height: f64,
        half_side: f64,
        marker: Option<usize>,
    },
}

/// A block or plate of the twin, with the grid its geometry is sized to.
#[derive(Clone, Debug, PartialEq)]
pub struct TwinBody {
    pub id: BlockId,
    pub kind: BodyKind,
    pub grid: GridSpec,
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

/// The lateral tolerance of the seated rule, m.
pub const SEATED: f64 = 0.005;

impl PlacementError {
    /// The one seated rule: a block or plate sits on its connector within
    /// 5 mm of its slot sideways, 10 mm up or down, and 0.05 rad of level.
    /// The connectors' clearance is under a millimetre, so anything the
    /// cones caught lands well inside this sideways; one that missed its
    /// pin rests on the pin's tip, 45 mm or more high. The vertical
    /// allowance is wider because rapier lets a light plate pressed onto
    /// its seat sink a few millimetres into what it stands on (up to 6 mm).
    pub fn seated(&self) -> bool {
        self.within(SEATED, 2.0 * SEATED, 0.05)
    }

    /// Within `lateral` and `vertical` metres of the slot and `tilt`
    /// radians of level.
    pub fn within(&self, lateral: f64, vertical: f64, tilt: f64) -> bool {
        self.lateral <= lateral && self.vertical.abs() <= vertical && self.tilt <= tilt
    }
}

/// The physics twin: the vehicle (thrusters, ballast, gripper) in the water,
/// the foundation, blocks and marker plates.
pub struct Twin {
    world: PhysicsWorld,
    vehicle: RigidBodyHandle,
    pub hydro: Hydrodynamics,
    pub thrusters: Thrusters,
    /// Displaced volume, m³ (the hull plus what the ballast holds).
    pub volume: f64,
    /// Water current, world frame, m/s.
    pub current: Vector3<f64>,
    command: Vec<f64>,
    /// A wrench applied directly in the body frame (tests, disturbances).
    pub external: Wrench,
    pub dt: f64,
    pub time: f64,
    water_density: f64,
    /// Air in the ballast now and what it is driven to, m³.
    pub ballast: f64,
    ballast_target: f64,
    /// Gripper: 0 open … 1 closed, the command, and what it holds.
    gripper: f64,
    gripper_closing: bool,
    held: Option<(RigidBodyHandle, ImpulseJointHandle)>,
    /// Height the held body was taken from (its frame's origin), m.
    held_from: f64,
    /// Whether the held load was taken leaning, to be drawn level once
    /// it is clear of its neighbours (`centre_load`), and whether that has
    /// begun.
    levelling: bool,
    level_begun: bool,
    /// A block handed to the gripper, kept at the jaws until they close.
    handed: Option<RigidBodyHandle>,
    /// Bodies the gripper can take, with the grasp point in their frame.
    graspable: Vec<(RigidBodyHandle, Vector3<f64>)>,
    /// The current's Gauss–Markov drift: its state, σ, correlation time and
    /// generator.
    drift: Vector3<f64>,
    drift_sigma: f64,
    drift_time: f64,
    rng: crate::rng::SimRng,
    /// Every block and plate, in the order spawned.
    bodies: Vec<TwinBody>,
    /// Foundations added: the grid and the columns with a pin.
    foundations: Vec<(GridSpec, Vec<[i32; 2]>)>,
    /// The seabed's top, if one was added (m).
    seabed: Option<f64>,
    /// Side of the printed squares the plates carry, quiet zone included,
    /// m (`Family::printed_side`; sizes the plates).
    pub marker_printed: f64,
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
        // The connectors' clearances are fractions of a millimetre: scale
        // rapier's slop and prediction distances (5 mm and 2 cm by
        // default) down tenfold.
        world.integration_parameters.length_unit = 0.1;
        // Added mass folded into the body: rotational added mass into the
        // principal inertia, translational as the heave added mass in the
        // body's mass (so loads carried through the gripper or contacts
        // meet the water's inertia too); surge and sway forces are then
        // scaled so that they accelerate m + A_X and m + A_Y.
        let inertia = Vector3::new(
            vehicle.inertia[0] + vehicle.added_mass[3],
            vehicle.inertia[1] + vehicle.added_mass[4],
            vehicle.inertia[2] + vehicle.added_mass[5],
        );
        let mass = vehicle.mass + vehicle.added_mass[2];
        let body = RigidBodyBuilder::dynamic()
            .translation(to_glam(&position))
            // Weight and buoyancy are applied as hydrostatics, not gravity.
            .gravity_scale(0.0)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(
                rapier3d::math::Vector::ZERO,
                mass as f32,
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
            thrusters: Thrusters::from_params(vehicle)
                .expect("a vehicle whose scene was validated has a full-rank thruster layout"),
            volume: vehicle.volume,
            current: Vector3::from(water.current),
            command: Vec::new(),
            external: Wrench::zeros(),
            dt: 1.0 / rate,
            time: 0.0,
            water_density: water.density,
            ballast: 0.0,
            ballast_target: 0.0,
            gripper: 0.0,
            gripper_closing: false,
            held: None,
            held_from: 0.0,
            levelling: false,
            level_begun: false,
            handed: None,
            graspable: Vec::new(),
            drift: Vector3::zeros(),
            drift_sigma: water.current_drift,
            drift_time: water.current_drift_time,
            rng: crate::rng::stream(0, 0),
            bodies: Vec::new(),
            foundations: Vec::new(),
            seabed: None,
            marker_printed: crate::fiducial::Family::ArucoOriginal.printed_side(0.1143),
        }
    }

    /// The twin of a scene: its vehicle, water, step rate and seed, the
    /// vehicle level at `position`, trimmed neutral by its ballast, the
    /// scene's foundation plates with a pin at every cell (where blocks and
    /// marker plates may stand), and the seabed they lie on (the floor the
    /// renderer draws: one world for the camera and the bodies).
    pub fn from_scene(scene: &crate::scene::Scene, position: Vector3<f64>) -> Twin {
        let mut twin = Twin::new(&scene.vehicle, &scene.water, scene.physics_rate, position);
        twin.seed(scene.seed);
        twin.marker_printed = scene.printed_side();
        let trim = twin.hydro.neutral_volume() - twin.volume;
        twin.ballast = trim.clamp(0.0, scene.vehicle.ballast_capacity);
        twin.set_ballast(trim);
        for plate in &scene.foundation {
            let columns: Vec<[i32; 2]> = (plate[0]..=plate[2])
                .flat_map(|i| (plate[1]..=plate[3]).map(move |j| [i, j]))
                .collect();
            twin.add_foundation(&scene.grid, &columns);
        }
        // The foundation plates lie on the seabed the camera sees around
        // them; without one, the seabed is where the markers stand.
        let floor = if scene.foundation.is_empty() {
            0.0
        } else {
            -FOUNDATION_THICKNESS
        };
        twin.add_seabed(floor);
        twin
    }

    /// Seeds the twin's randomness (the current's drift).
    pub fn seed(&mut self, seed: u64) {
        self.rng = crate::rng::stream(seed, 0x7769_6e64);
    }

    /// The water's velocity now: the constant current plus its drift.
    pub fn water_velocity(&self) -> Vector3<f64> {
        self.current + self.drift
    }

    /// A seabed (a fixed slab 500 m on a side whose top is at z = `top`)
    /// under everything: what slides off a foundation comes to rest on it.
    pub fn add_seabed(&mut self, top: f64) {
        let body = self.world.bodies.insert(RigidBodyBuilder::fixed().build());
        let slab = ColliderBuilder::cuboid(500.0, 500.0, 1.0)
            .translation(to_glam(&Vector3::new(0.0, 0.0, top - 1.0)))
            .friction(0.5)
            .build();
        self.world
            .colliders
            .insert_with_parent(slab, body, &mut self.world.bodies);
        self.seabed = Some(top);
    }

    /// Drives the ballast towards `air` m³ (clamped to its capacity) at its
    /// fill or empty rate.
    pub fn set_ballast(&mut self, air: f64) {
        self.ballast_target = air.clamp(0.0, self.hydro.params.ballast_capacity);
    }

    /// Total displaced volume now: the hull's plus the ballast's air.
    pub fn displaced_volume(&self) -> f64 {
        self.volume + self.ballast
    }

    /// The gripper's jaws in the body frame: `gripper_reach` under the
    /// hull's underside, on the camera's axis.
    pub fn jaws(&self) -> Vector3<f64> {
        Vector3::new(
            0.0,
            0.0,
            -0.5 * self.hydro.params.size[2] - self.hydro.params.gripper_reach,
        )
    }

    /// A block handed to the gripper (the authors' blocks were fed by
    /// hand): spawned with its grasp point at the jaws, level and turned
    /// with the vehicle, and held as soon as the jaws have closed on it
    /// (which takes the gripper's time, as for any grasp). Nothing happens
    /// if the gripper already holds something.
    pub fn hand_block(&mut self, grid: &GridSpec) -> Option<BlockId> {
        if self.held.is_some() {
            return None;
        }
        let geometry = BlockGeometry::for_grid(grid);
        let (_, q) = self.pose();
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q.euler_angles().2);
        let jaws = self.world_point(self.vehicle, &self.jaws());
        let base = jaws - Vector3::new(0.0, 0.0, geometry.height + geometry.pin_height);
        let id = self.spawn_block(grid, base);
        let r = rapier3d::math::Rotation::from_xyzw(
            yaw.i as f32,
            yaw.j as f32,
            yaw.k as f32,
            yaw.w as f32,
        );
        self.world.bodies[id.0].set_rotation(r, true);
        self.gripper = 0.0;
        self.gripper_closing = true;
        self.handed = Some(id.0);
        Some(id)
    }

    /// Where the held body's grasp point is against the jaws (world frame,
    /// m) and how far the body is tilted from level (rad), if anything is
    /// held (diagnostics).
    pub fn held_offset(&self) -> Option<(Vector3<f64>, f64)> {
        let (h, _) = self.held?;
        let grasp = self.graspable.iter().find(|(b, _)| *b == h)?.1;
        let jaws = self.world_point(self.vehicle, &self.jaws());
        let at = self.world_point(h, &grasp);
        let (_, q) = self.body_pose(BlockId(h));
        let up = q * Vector3::z();
        Some((at - jaws, up.z.clamp(-1.0, 1.0).acos()))
    }

    /// Air the ballast must add to carry what the gripper holds neutrally:
    /// the load's weight in water over the water's density (m³); 0 when
    /// nothing is held.
    pub fn load_air(&self) -> f64 {
        self.held.map_or(0.0, |(h, _)| {
            let b = &self.world.bodies[h];
            b.mass() as f64 * b.gravity_scale() as f64 / self.water_density
        })
    }

    /// The ballast's setting that trims the bare vehicle neutral.
    pub fn neutral_ballast(&self) -> f64 {
        (self.hydro.neutral_volume() - self.volume).max(0.0)
    }

    /// Starts closing (`true`) or opening the gripper; either takes the
    /// scene's gripper time. It takes hold when fully closed with a plate's face or
    /// block top within range, and lets go once it has opened past
    /// `GRIPPER_LETS_GO`.
    pub fn command_gripper(&mut self, close: bool) {
        self.gripper_closing = close;
    }

    /// How far the gripper has closed: 0 open, 1 closed.
    pub fn gripper_closure(&self) -> f64 {
        self.gripper
    }

    /// What the gripper holds, if anything.
    pub fn held(&self) -> Option<BlockId> {
        self.held.map(|(b, _)| BlockId(b))
    }

    fn world_point(&self, body: RigidBodyHandle, local: &Vector3<f64>) -> Vector3<f64> {
        let b = &self.world.bodies[body];
        from_glam(b.position().transform_point(to_glam(local)))
    }

    fn update_gripper(&mut self) {
        let rate = self.dt / self.hydro.params.gripper_time.max(self.dt);
        let was = self.gripper;
        self.gripper = if self.gripper_closing {
            (self.gripper + rate).min(1.0)
        } else {
            (self.gripper - rate).max(0.0)
        };
        if let Some(h) = self.handed {
            // Until the jaws close, the hand keeps the block at them.
            let base = self.world_point(self.vehicle, &self.jaws());
            let lift = self
                .graspable
                .iter()
                .find(|(b, _)| *b == h)
                .map(|(_, p)| *p);
            if let Some(lift) = lift {
                let rot = *self.world.bodies[h].position();
                let at = base - from_glam(rot.rotation * to_glam(&lift));
                let v = self.world.bodies[self.vehicle].linvel();
                let b = &mut self.world.bodies[h];
                b.set_translation(to_glam(&at), true);
                b.set_linvel(v, true);
                b.set_angvel(rapier3d::math::Vector::ZERO, true);
            }
            if !self.gripper_closing {
                self.handed = None;
            }
        }
        if self.gripper >= 1.0 && was < 1.0 && self.held.is_none() {
            let jaws = self.world_point(self.vehicle, &self.jaws());
            let range = self.hydro.params.gripper_range;
            let best = self
                .graspable
                .iter()
                .map(|(h, p)| (*h, (self.world_point(*h, p) - jaws).norm()))
                .filter(|&(_, d)| d <= range)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((h, _)) = best {
                // Hold it by its grasp point where it is relative to the
                // vehicle, turned with it, through a compliant wrist: roll
                // and pitch sprung towards the grasp's (WRIST_*), giving
                // way under a jam's torque, so a load pressed onto the
                // cones settles by its own weight and one lifted off a pin
                // does not bind; no contacts between the two while held.
                let vehicle = *self.world.bodies[self.vehicle].position();
                let body = *self.world.bodies[h].position();
                let grasp = self
                    .graspable
                    .iter()
                    .find(|(b, _)| *b == h)
                    .map(|(_, p)| *p)
                    .unwrap_or_default();
                // Held where it was taken; the handle then draws it onto
                // the jaws once it is off its pin (see `centre_load`).
                let anchor_world = body.transform_point(to_glam(&grasp));
                // A handle taken leaning (a block knocked onto its pin's
                // side) is drawn level by the jaws' shape once the load is
                // lifted clear (`centre_load`).
                let up = body.rotation * rapier3d::math::Vector::Z;
                self.levelling = (up.z as f64).clamp(-1.0, 1.0).acos() > GRIP_LEVELS;
                self.level_begun = false;
                let frame1 = rapier3d::math::Pose::from_parts(
                    vehicle.inverse().transform_point(anchor_world),
                    vehicle.rotation.inverse() * body.rotation,
                );
                self.held_from = from_glam(body.translation).z;
                let frame2 = rapier3d::math::Pose::from_translation(to_glam(&grasp));
                let locked = JointAxesMask::LIN_X
                    | JointAxesMask::LIN_Y
                    | JointAxesMask::LIN_Z
                    | JointAxesMask::ANG_Z;
                let mut builder = GenericJointBuilder::new(locked)
                    .local_frame1(frame1)
                    .local_frame2(frame2)
                    .contacts_enabled(false);
                for axis in [JointAxis::AngX, JointAxis::AngY] {
                    builder = builder
                        .motor_model(axis, MotorModel::ForceBased)
                        .motor_position(axis, 0.0, WRIST_STIFFNESS, WRIST_DAMPING)
                        .motor_max_force(axis, WRIST_TORQUE);
                }
                let joint = builder.build();
                let j = self
                    .world
                    .impulse_joints
                    .insert(self.vehicle, h, joint, true);
                self.held = Some((h, j));
                self.handed = None;
            }
        }
        if self.gripper < GRIPPER_LETS_GO
            && let Some((_, j)) = self.held.take()
        {
            self.world.impulse_joints.remove(j, true);
        }
        self.centre_load();
    }

    /// The authors' plates and blocks have a handle shaped to the gripper,
    /// which corrects a grasp's offset (paper §VI.B: "error correction
    /// during both pickup ... and placement"). Once the held body is off
    /// its pin, its grasp point is drawn onto the jaws at 1 cm/s; before,
    /// a sideways pull on a socket still on its pin would jam it.
    fn centre_load(&mut self) {
        let Some((h, j)) = self.held else {
            return;
        };
        let g = self
            .bodies
            .iter()
            .find(|b| b.id.0 == h)
            .map(|b| BlockGeometry::for_grid(&b.grid));
        let Some(g) = g else {
            return;
        };
        let z = from_glam(self.world.bodies[h].position().translation).z;
        if z < self.held_from + g.pin_height + 0.01 {
            return;
        }
        let jaws = to_glam(&self.jaws());
        let step = (0.01 * self.dt) as f32;
        // Drawn level at LEVEL_RATE once lifted its own height and a pin,
        // above the neighbours it leaned against.
        if self.levelling && z > self.held_from + g.height + g.pin_height {
            self.level_begun = true;
        }
        let level = if self.levelling && self.level_begun {
            let body = self.world.bodies[h].position().rotation;
            let x = body * rapier3d::math::Vector::X;
            let target = rapier3d::math::Rotation::from_rotation_z(x.y.atan2(x.x));
            let vehicle = self.world.bodies[self.vehicle].position().rotation;
            Some(vehicle.inverse() * target)
        } else {
            None
        };
        if let Some(joint) = self.world.impulse_joints.get_mut(j, false) {
            let mut frame = joint.data.local_frame1;
            let d = jaws - frame.translation;
            if d.length() > 1e-6 {
                frame.translation += d * (step / d.length()).min(1.0);
            }
            if let Some(target) = level {
                let angle = frame.rotation.angle_between(target) as f64;
                if angle < 1e-3 {
                    self.levelling = false;
                }
                let t = ((LEVEL_RATE * self.dt) / angle.max(1e-9)).min(1.0);
                frame.rotation = frame.rotation.slerp(target, t as f32);
            }
            joint.data.set_local_frame1(frame);
        }
    }

    /// The camera's pose, `world_from_camera`: looking straight down from
    /// under the hull, image x along the vehicle's x, image y along its −y
    /// (the planner's convention at yaw 0).
    pub fn camera_pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let (p, q) = self.pose();
        let (mount, body_from_camera) = self.camera_mount();
        (p + q * mount, q * body_from_camera)
    }

    /// Where the camera sits on the vehicle: its position in the body frame
    /// (the middle of the hull's underside) and `body_from_camera`.
    pub fn camera_mount(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (
            Vector3::new(0.0, 0.0, -0.5 * self.hydro.params.size[2]),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    /// The vehicle's velocity in the world frame (linear, m/s) and its
    /// angular velocity in the body frame (rad/s), as a DVL-less vehicle's
    /// gyros give the latter.
    pub fn velocities(&self) -> (Vector3<f64>, Vector3<f64>) {
        let b = &self.world.bodies[self.vehicle];
        let (_, q) = self.pose();
        (from_glam(b.linvel()), q.inverse() * from_glam(b.angvel()))
    }

    /// A fixed foundation plate (top face at z = 0) spanning the given
    /// columns (`foundation_box`), with a connector pin at each.
    pub fn add_foundation(&mut self, grid: &GridSpec, columns: &[[i32; 2]]) {
        self.foundations.push((grid.clone(), columns.to_vec()));
        let geometry = BlockGeometry::for_grid(grid);
        let body = self.world.bodies.insert(RigidBodyBuilder::fixed().build());
        let (centre, half) = foundation_box(grid, columns);
        let p = grid.pitch;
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
            let mut pin = hull(&pin);
            pin.user_data = PIN_COLLIDER;
            pin.set_active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
            self.world
                .colliders
                .insert_with_parent(pin, body, &mut self.world.bodies);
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
            .build();
        let handle = self.world.bodies.insert(body);
        let pieces = geometry.block_pieces();
        let mut c = compound(&pieces, geometry.density);
        // Its pin is its last piece.
        c.user_data = BLOCK_WITH_PIN | ((pieces.len() as u128 - 1) << 8);
        c.set_active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
        self.world
            .colliders
            .insert_with_parent(c, handle, &mut self.world.bodies);
        self.graspable.push((
            handle,
            Vector3::new(0.0, 0.0, geometry.height + geometry.pin_height),
        ));
        self.bodies.push(TwinBody {
            id: BlockId(handle),
            kind: BodyKind::Block,
            grid: grid.clone(),
        });
        BlockId(handle)
    }

    /// A marker plate with its underside centre at `position`: the block's
    /// socket underneath, its face `face_height` up; the gripper takes it
    /// at the face's centre.
    pub fn spawn_plate(
        &mut self,
        grid: &GridSpec,
        position: Vector3<f64>,
        face_height: f64,
    ) -> BlockId {
        let geometry = BlockGeometry::for_grid(grid);
        // An aluminium frame (2700 kg/m³) of PLATE_MASS inside the envelope
        // the collider has: the envelope sets the contacts, the metal its
        // weight in water.
        let density = 2700.0;
        let body = RigidBodyBuilder::dynamic()
            .translation(to_glam(&position))
            .gravity_scale((1.0 - self.water_density / density) as f32)
            .linear_damping(2.0)
            .angular_damping(2.0)
            .build();
        let handle = self.world.bodies.insert(body);
        let half_side = geometry.plate_half_side(self.marker_printed);
        let mut c = compound(&geometry.plate_pieces(face_height, half_side), density);
        c.set_mass(PLATE_MASS as f32);
        self.world
            .colliders
            .insert_with_parent(c, handle, &mut self.world.bodies);
        let top = geometry.plate_top(face_height);
        self.graspable.push((handle, Vector3::new(0.0, 0.0, top)));
        self.bodies.push(TwinBody {
            id: BlockId(handle),
            kind: BodyKind::Plate {
                face_height: top,
                half_side,
                marker: None,
            },
            grid: grid.clone(),
        });
        BlockId(handle)
    }

    /// A plate carrying marker `marker` of the scene: as `spawn_plate`.
    pub fn spawn_marker(
        &mut self,
        grid: &GridSpec,
        position: Vector3<f64>,
        face_height: f64,
        marker: usize,
    ) -> BlockId {
        let id = self.spawn_plate(grid, position, face_height);
        if let Some(TwinBody {
            kind: BodyKind::Plate { marker: m, .. },
            ..
        }) = self.bodies.last_mut()
        {
            *m = Some(marker);
        }
        id
    }

    /// Every block and plate, in the order spawned.
    pub fn bodies(&self) -> &[TwinBody] {
        &self.bodies
    }

    /// The foundations added, each with its grid and pinned columns.
    pub fn foundations(&self) -> &[(GridSpec, Vec<[i32; 2]>)] {
        &self.foundations
    }

    /// The seabed's top (m), if one was added: where the camera sees the
    /// floor.
    pub fn seabed(&self) -> Option<f64> {
        self.seabed
    }

    /// The vehicle's hull size, m (length, width, height).
    pub fn hull_size(&self) -> [f64; 3] {
        self.hydro.params.size
    }

    /// Whether the straight line from `from` to `to` passes through any
    /// collider other than those of `except` and the vehicle's own hull
    /// (what the camera sees past). The broad phase is the last step's.
    pub fn line_blocked(&self, from: &Vector3<f64>, to: &Vector3<f64>, except: &[BlockId]) -> bool {
        let d = to - from;
        let length = d.norm();
        if length < 1e-9 {
            return false;
        }
        let ray = Ray::new(to_glam(from), to_glam(&(d / length)));
        let skip = |_: ColliderHandle, c: &Collider| {
            let parent = c.parent();
            parent != Some(self.vehicle) && !except.iter().any(|b| Some(b.0) == parent)
        };
        let filter = QueryFilter::default().predicate(&skip);
        self.world
            .cast_ray(&ray, (length - 1e-4) as f32, true, filter)
            .is_some()
    }

    /// How far from `from` along each unit direction of `dirs` the first
    /// collider other than the vehicle's own hull lies, up to `max` m
    /// (`None`: nothing nearer): the depth the camera sees along each ray.
    /// The broad phase is the last step's.
    pub fn ray_distances(
        &self,
        from: &Vector3<f64>,
        dirs: &[Vector3<f64>],
        max: f64,
    ) -> Vec<Option<f64>> {
        use rayon::prelude::*;
        let origin = to_glam(from);
        let vehicle = self.vehicle;
        // In chunks across the cores, a query pipeline each (cheap: it
        // borrows the broad phase).
        dirs.par_chunks(512)
            .flat_map_iter(|chunk| {
                let skip = move |_: ColliderHandle, c: &Collider| c.parent() != Some(vehicle);
                let query = self
                    .world
                    .query_pipeline_with_filter(QueryFilter::default().predicate(&skip));
                chunk
                    .iter()
                    .map(|d| {
                        query
                            .cast_ray(&Ray::new(origin, to_glam(d)), max as f32, true)
                            .map(|(_, toi)| toi as f64)
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// Sets the vehicle's velocity: `linear` in the world frame (m/s),
    /// `angular` in the body frame (rad/s), as `velocities` gives them (for
    /// scripted frames of a moving camera).
    pub fn set_vehicle_velocity(&mut self, linear: &Vector3<f64>, angular: &Vector3<f64>) {
        let (_, q) = self.pose();
        let b = &mut self.world.bodies[self.vehicle];
        b.set_linvel(to_glam(linear), true);
        b.set_angvel(to_glam(&(q * angular)), true);
    }

    /// Where a body is: its frame's origin (underside centre) and
    /// `world_from_body` orientation.
    pub fn body_pose(&self, id: BlockId) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let p = self.world.bodies[id.0].position();
        let q = p.rotation;
        (
            from_glam(p.translation),
            UnitQuaternion::from_quaternion(Quaternion::new(
                q.w as f64, q.x as f64, q.y as f64, q.z as f64,
            )),
        )
    }

    /// Knocks a resting block or plate: lifted clear of its pin, moved
    /// (dx, dy) m and turned `turn` rad about the vertical, then let fall
    /// where it is (a fault: a knock, a current's push). A held body is
    /// not moved (`false`).
    pub fn knock_body(&mut self, id: BlockId, dx: f64, dy: f64, turn: f64) -> bool {
        if self.held.is_some_and(|(h, _)| h == id.0) {
            return false;
        }
        let lift = self.bodies.iter().find(|b| b.id == id).map_or(0.05, |b| {
            BlockGeometry::for_grid(&b.grid).pin_height + 0.005
        });
        let b = &mut self.world.bodies[id.0];
        let mut pose = *b.position();
        pose.translation += to_glam(&Vector3::new(dx, dy, lift));
        pose.rotation = rapier3d::math::Rotation::from_rotation_z(turn as f32) * pose.rotation;
        b.set_position(pose, true);
        b.set_linvel(rapier3d::math::Vector::ZERO, true);
        b.set_angvel(rapier3d::math::Vector::ZERO, true);
        true
    }

    /// Puts a block or plate at `position` (its underside centre) with
    /// orientation `q`, at rest: for scripted scenes (the detection field's
    /// frames) that are drawn, not stepped.
    pub fn set_body_pose(&mut self, id: BlockId, position: &Vector3<f64>, q: &UnitQuaternion<f64>) {
        self.turn_and_stop(id.0, q);
        self.world.bodies[id.0].set_translation(to_glam(position), true);
    }

    /// Turns body `handle` to orientation `q` and stops it.
    fn turn_and_stop(&mut self, handle: RigidBodyHandle, q: &UnitQuaternion<f64>) {
        let b = &mut self.world.bodies[handle];
        let r = rapier3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32);
        b.set_rotation(r, true);
        b.set_linvel(rapier3d::math::Vector::ZERO, true);
        b.set_angvel(rapier3d::math::Vector::ZERO, true);
    }

    /// The plate carrying marker `m` of the scene, if the twin has one.
    pub fn marker_plate(&self, m: usize) -> Option<BlockId> {
        self.bodies
            .iter()
            .find(|b| matches!(b.kind, BodyKind::Plate { marker: Some(k), .. } if k == m))
            .map(|b| b.id)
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

    /// Commands each thruster's force directly, N (a perturbed allocation,
    /// say); missing entries are zero.
    pub fn command_thrusters(&mut self, command: Vec<f64>) {
        self.command = command;
    }

    /// Sets the current's Gauss–Markov drift: σ (m/s) and correlation
    /// time (s).
    pub fn set_current_drift(&mut self, sigma: f64, time: f64) {
        self.drift_sigma = sigma;
        self.drift_time = time.max(1e-3);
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
        self.turn_and_stop(self.vehicle, q);
    }

    /// Puts the vehicle at `position` with orientation `q`, at rest (for
    /// scripted camera paths and tests).
    pub fn place_vehicle(&mut self, position: &Vector3<f64>, q: &UnitQuaternion<f64>) {
        self.set_orientation(q);
        let b = &mut self.world.bodies[self.vehicle];
        b.set_translation(to_glam(position), true);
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
        if self.drift_sigma > 0.0 {
            // Exact discretization of dx = −x/τ dt + σ √(2/τ) dW.
            let a = (-self.dt / self.drift_time).exp();
            let b = self.drift_sigma * (1.0 - a * a).sqrt();
            for i in 0..3 {
                self.drift[i] = a * self.drift[i] + b * crate::rng::gaussian(&mut self.rng);
            }
        }
        let fill = self.hydro.params.ballast_rate * self.dt;
        self.ballast += (self.ballast_target - self.ballast).clamp(-fill, fill);
        self.update_gripper();
        let (_, q) = self.pose();
        let r: Matrix3<f64> = *q.to_rotation_matrix().matrix();
        let b = &self.world.bodies[self.vehicle];
        let rt = r.transpose();
        let v_r = rt * (from_glam(b.linvel()) - self.current - self.drift);
        let w = rt * from_glam(b.angvel());
        let nu_r = Vector6::new(v_r.x, v_r.y, v_r.z, w.x, w.y, w.z);
        let wrench = self.thrusters.wrench()
            + self.hydro.damping(&nu_r)
            + self.hydro.restoring(&r, self.displaced_volume())
            + self.external;
        // What rapier's body carries (see `new`) against what each axis
        // should: only surge and sway need scaling.
        let eff = self.hydro.effective_inertia();
        let carried = Vector6::new(eff[2], eff[2], eff[2], eff[3], eff[4], eff[5]);
        let scaled = wrench.component_mul(&carried).component_div(&eff);
        let f = r * Vector3::new(scaled[0], scaled[1], scaled[2]);
        let t = r * Vector3::new(scaled[3], scaled[4], scaled[5]);
        let b = &mut self.world.bodies[self.vehicle];
        b.reset_forces(true);
        b.reset_torques(true);
        b.add_force(to_glam(&f), true);
        b.add_torque(to_glam(&t), true);
        self.world.step_with_events(&PinsPushUp, &());
        self.time += self.dt;
    }
}

/// The foundation plate over `columns`: its centre and half extents (m),
/// the box round the columns' cells, `FOUNDATION_THICKNESS` deep under
/// z = 0.
pub fn foundation_box(grid: &GridSpec, columns: &[[i32; 2]]) -> (Vector3<f64>, Vector3<f64>) {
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
        -0.5 * FOUNDATION_THICKNESS,
    );
    let half = Vector3::new(
        0.5 * (hi[0] - lo[0] + 1) as f64 * p,
        0.5 * (hi[1] - lo[1] + 1) as f64 * p,
        0.5 * FOUNDATION_THICKNESS,
    );
    (centre, half)
}

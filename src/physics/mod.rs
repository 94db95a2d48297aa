//! The physical world: the vehicle's hydrodynamics and thrusters, the rapier
//! twin that steps them, and the static line-of-sight geometry of blocks and
//! marker plates that the plan checker casts camera rays against. rapier and
//! parry speak glam; the conversion stays inside this folder.

mod blocks;
mod occlusion;
mod twin;
mod vehicle;

pub use blocks::BlockGeometry;
pub use occlusion::{Occluder, Occluders};
pub use twin::{
    BlockId, BodyKind, FOUNDATION_THICKNESS, GRIPPER_LETS_GO, PlacementError, SEATED, Twin,
    TwinBody, foundation_box,
};
pub use vehicle::{GRAVITY, Hydrodynamics, Thrusters, Wrench};

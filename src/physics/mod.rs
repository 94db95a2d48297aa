//! The physical world. So far: the static line-of-sight geometry of blocks
//! and marker plates (parry3d boxes on the foundation grid) that the plan
//! checker casts camera rays against. The rapier twin arrives with its issue.
//! parry speaks glam; the conversion stays inside this folder.

mod occlusion;

pub use occlusion::{Occluder, Occluders};

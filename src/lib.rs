//! tidemark: a digital twin of autonomous underwater assembly with
//! reconfigurable visual fiducials (Lensgraf et al., "Scalable underwater
//! assembly with reconfigurable visual fiducials").
//!
//! The modules follow the data flow of `ARCHITECTURE.md`, in layers that
//! depend one way: the fisheye camera model, the markers (dictionaries,
//! detector, pose), the paper's noise model (covariance prediction, fusion,
//! certainty); scenes, physics, planning and rendering on these; then
//! localization, control and the mission that closes the loop.

pub mod error;
pub mod io;
pub mod rng;

pub mod camera;
pub mod control;
pub mod fiducial;
pub mod localization;
pub mod mission;
pub mod physics;
pub mod planning;
pub mod plot;
pub mod render;
pub mod scene;
pub mod uncertainty;

pub use error::Error;

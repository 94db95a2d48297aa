//! tidemark: a digital twin of autonomous underwater assembly with
//! reconfigurable visual fiducials (Lensgraf et al., "Scalable underwater
//! assembly with reconfigurable visual fiducials").
//!
//! The modules follow the data flow of `DESIGN.md`: the fisheye camera model,
//! the square-marker pose, and the paper's noise model (covariance prediction,
//! fusion, certainty). Scenes, planning, physics, rendering and missions build
//! on these.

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
pub mod render;
pub mod scene;
pub mod uncertainty;

pub use error::Error;

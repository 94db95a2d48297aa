//! The fisheye camera: the Kannala–Brandt model (OpenCV's `fisheye` module
//! convention) with projection, unprojection to bearings and the analytic
//! Jacobian, and readers for the calibration files people have.

mod calib;
mod kb;
mod yaml;

pub use calib::{
    DEFAULT_CAMERA_YAML, LAND_CAMERA_YAML, default_camera, land_camera, load_camera, parse_camera,
};
pub use kb::KannalaBrandt;

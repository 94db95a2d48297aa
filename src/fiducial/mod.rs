//! Square fiducial markers: the pose of a marker of known side from its four
//! corner bearings, with the pose covariance that corner pixel noise implies;
//! the dictionaries whose codewords the markers carry; the detector that
//! finds them in mono frames.

mod detect;
mod dictionary;
mod pose;

pub use detect::{Detection, Detector, DetectorConfig, Gray, rotate, square_residual};
pub use dictionary::{Dictionary, Family};
pub use pose::{
    MarkerPose, PoseError, PoseSolution, marker_corners, pose_covariance, solve_square,
    solve_square_bearings,
};

//! The offscreen fisheye camera: a headless wgpu device (a GPU, or Mesa's
//! lavapipe on the CPU), meshes of the twin's world, a cube-face pass and a
//! Kannala–Brandt remap pass (shaders/, or on the host's cores), the water and sensor models, and
//! the readback; plus the ground truth each frame's sidecar records.

mod cube;
mod field;
mod footage;
mod frame;
mod gpu;
mod kit;
mod look;
mod mesh;
mod optics;
mod print;
mod remap;
mod renderer;
mod survey;
mod tables;
mod truth;

pub use cube::{DEFAULT_FACE_TEXELS, scaled_camera};
pub use field::{CORNER_TOLERANCE, FieldConfig, measure_field};
pub use footage::{Footage, FootageOptions};
pub use frame::{Frame, MarkerSet, RenderSettings};
pub use gpu::{Gpu, RenderError};
pub use look::{PRINT_BLACK, PRINT_WHITE, SensorNoise, WaterLook, luminance};
pub use optics::{CameraMotion, DEPTH_REACH, FLOW_STEP, SNOW_NEAR, particles, speck_radiance};
pub use remap::RemapAt;
pub use renderer::Renderer;
pub use survey::Survey;
pub use truth::{FrameTruth, MarkerTruth, PoseRecord, family_name, frame_truth};

/// The file stem of camera frame `n` (`frame_000042`): its PNG and its
/// sidecar JSON share it.
pub fn frame_stem(n: u64) -> String {
    format!("frame_{n:06}")
}

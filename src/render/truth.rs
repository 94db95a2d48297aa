//! Ground truth for a frame (the sidecar): the camera's pose and, for every
//! marker in view, its four corners in the world and in the image, projected
//! through the camera model. Corners are the outer corners of the black
//! border in the dictionaries' order as OpenCV reports them: top-left,
//! top-right, bottom-right, bottom-left of the marker as printed (its +y is
//! up), clockwise in an image of its front.

use super::frame::MarkerSet;
use super::mesh::PRINT_LIFT;
use crate::camera::KannalaBrandt;
use crate::fiducial::marker_corners;
use crate::physics::{BodyKind, Twin};
use crate::scene::Family;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A pose as translation and unit quaternion (x, y, z, w).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    pub translation: [f64; 3],
    pub quaternion: Quaternion,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl PoseRecord {
    pub fn new(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Self {
        PoseRecord {
            translation: [p.x, p.y, p.z],
            quaternion: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        let q = &self.quaternion;
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z))
    }

    pub fn position(&self) -> Vector3<f64> {
        Vector3::from(self.translation)
    }
}

/// One marker in view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerTruth {
    pub family: String,
    pub id: u32,
    /// Side between the outer corners of the black border, m.
    pub side: f64,
    pub corners_world: [[f64; 3]; 4],
    /// Pixel positions (pixel centres at integer coordinates).
    pub corners_px: [[f64; 2]; 4],
    /// Angle between the optical axis and the marker's centre, degrees.
    pub off_axis_deg: f64,
    /// Mean side length in the image, pixels.
    pub side_px: f64,
    /// Whether a straight line from the camera to a corner passes through
    /// another body (a block, another plate, the foundation).
    pub occluded: bool,
}

/// The sidecar of one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTruth {
    pub frame: u64,
    pub time: f64,
    pub world_from_camera: PoseRecord,
    pub camera: KannalaBrandt,
    pub markers: Vec<MarkerTruth>,
}

/// The family's name as the command line spells it.
pub fn family_name(family: Family) -> &'static str {
    family.name()
}

/// The truth of a frame rendered from `world_from_camera`. A marker is in
/// view when its face is turned to the camera and all four corners project
/// inside the lens's valid field and onto the sensor.
pub fn frame_truth(
    twin: &Twin,
    markers: &MarkerSet,
    camera: &KannalaBrandt,
    position: &Vector3<f64>,
    world_from_camera: &UnitQuaternion<f64>,
    frame: u64,
    time: f64,
) -> FrameTruth {
    let camera_from_world = world_from_camera.inverse();
    let mut out = Vec::new();
    for b in twin.bodies() {
        let BodyKind::Plate {
            face_height,
            marker: Some(index),
            ..
        } = b.kind
        else {
            continue;
        };
        let Some(&id) = markers.ids.get(index) else {
            continue;
        };
        let (p, q) = twin.body_pose(b.id);
        let lift = Vector3::new(0.0, 0.0, face_height + PRINT_LIFT);
        let world: Vec<Vector3<f64>> = marker_corners(markers.side)
            .iter()
            .map(|c| p + q * (c + lift))
            .collect();
        let centre = p + q * lift;
        let normal = q * Vector3::z();
        if normal.dot(&(position - centre)) <= 0.0 {
            continue;
        }
        let pixels: Option<Vec<_>> = world
            .iter()
            .map(|w| {
                camera
                    .project(&(camera_from_world * (w - position)))
                    .filter(|px| camera.contains(px))
            })
            .collect();
        let Some(pixels) = pixels else {
            continue;
        };
        let side_px = (0..4)
            .map(|i| (pixels[(i + 1) % 4] - pixels[i]).norm())
            .sum::<f64>()
            / 4.0;
        let occluded = world
            .iter()
            .any(|w| twin.line_blocked(position, w, &[b.id]));
        let c = camera_from_world * (centre - position);
        out.push(MarkerTruth {
            family: family_name(markers.family).to_string(),
            id,
            side: markers.side,
            corners_world: [0, 1, 2, 3].map(|i| [world[i].x, world[i].y, world[i].z]),
            corners_px: [0, 1, 2, 3].map(|i| [pixels[i].x, pixels[i].y]),
            off_axis_deg: KannalaBrandt::off_axis_angle(&c).to_degrees(),
            side_px,
            occluded,
        });
    }
    FrameTruth {
        frame,
        time,
        world_from_camera: PoseRecord::new(position, world_from_camera),
        camera: camera.clone(),
        markers: out,
    }
}

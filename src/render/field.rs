//! Measuring the detection field (`uncertainty::DetectionField`): marker
//! plates posed at the noise model's grid of relative positions under the
//! scene's camera, rendered as a mission renders them (the scene's lamp,
//! water, seabed and exposure, the vehicle's own frame in the picture,
//! sensor noise), and run through the detector the mission uses. A grid
//! point's trial is found when the detector reports the plate's id with
//! every corner within `CORNER_TOLERANCE` px of the truth's and the square's
//! pose solves.
//!
//! One frame holds every other point of a depth layer (a quarter of the
//! layer, 0.25 m apart on the default grid: more than a plate's width, so
//! neighbours neither touch nor hide each other, their faces being level
//! with each other); each trial draws every plate's yaw over a quarter
//! turn and a tilt up to `max_tilt_deg` afresh, and the sensor noise of a
//! new frame number.

use super::frame::{MarkerSet, RenderSettings};
use super::gpu::{Gpu, RenderError};
use super::renderer::Renderer;
use super::truth::frame_truth;
use crate::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
use crate::physics::{BlockGeometry, Twin};
use crate::rng::{stream, uniform};
use crate::scene::Scene;
use crate::uncertainty::{DetectionField, FieldTrials, Grid};
use nalgebra::{UnitQuaternion, Vector3};

/// Largest distance of a detected corner from the truth's, px, for the
/// detection to count (a corner farther off is a misread, not a find).
pub const CORNER_TOLERANCE: f64 = 3.0;

/// What to measure.
#[derive(Clone, Debug)]
pub struct FieldConfig {
    /// The grid of relative positions (the noise model's training grid).
    pub grid: Grid,
    /// Trials a grid point.
    pub trials: u32,
    /// Largest tilt of a plate from level, degrees.
    pub max_tilt_deg: f64,
    pub seed: u64,
}

impl FieldConfig {
    /// The scene's noise model's grid, `trials` a point, plates tilted up
    /// to 3° (a plate seated on its block is level to about a degree; the
    /// vehicle under realistic control noise rolls and pitches about 2°).
    pub fn for_scene(scene: &Scene, trials: u32) -> FieldConfig {
        FieldConfig {
            grid: scene.noise.training,
            trials,
            max_tilt_deg: 3.0,
            seed: 1,
        }
    }

    /// Frames a measurement renders.
    pub fn frames(&self) -> u64 {
        self.grid.counts[2] as u64 * 4 * self.trials as u64
    }
}

/// Measures the scene's detection field; `progress` is told of every frame
/// (done, total).
pub fn measure_field(
    scene: &Scene,
    config: &FieldConfig,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<DetectionField, RenderError> {
    let grid = config.grid;
    let [nx, ny, nz] = grid.counts;
    let geometry = BlockGeometry::for_grid(&scene.grid);
    let face_top = geometry.plate_top(scene.plate_height);
    // The most plates one frame holds: every other point each way.
    let per_frame = nx.div_ceil(2) * ny.div_ceil(2);
    let ids = scene.family.id_count() as usize;
    let gpu = Gpu::new()?;
    let layers = gpu.limits.max_texture_array_layers as usize;
    if per_frame > ids.min(layers) {
        return Err(RenderError::Markers {
            count: per_frame,
            reason: format!(
                "a grid of {nx}×{ny} points puts a quarter of a layer in a frame, more than the family's {ids} ids or the device's {layers} texture layers"
            ),
        });
    }
    let mut twin = Twin::new(
        &scene.vehicle,
        &scene.water,
        scene.physics_rate,
        Vector3::new(0.0, 0.0, 2.0),
    );
    twin.add_seabed(0.0);
    let plates: Vec<_> = (0..per_frame)
        .map(|m| {
            twin.spawn_marker(
                &scene.grid,
                Vector3::new(0.0, 0.0, -100.0 - m as f64),
                scene.plate_height,
                m,
            )
        })
        .collect();
    let markers = MarkerSet {
        family: scene.family,
        ids: (0..per_frame as u32).collect(),
        side: scene.marker_size,
    };
    let mut settings = RenderSettings::for_scene(scene);
    settings.seed = config.seed;
    let mut renderer = Renderer::new(
        gpu,
        &scene.camera,
        settings,
        &twin,
        markers.clone(),
        per_frame,
    )?;
    let camera = renderer.camera().clone();
    let detector = Detector::new(Dictionary::of(scene.family), DetectorConfig::default());
    let mut found = vec![0u32; grid.len()];
    let mut misreads = 0u64;
    let total = config.frames();
    let mut frame = 0u64;
    let max_tilt = config.max_tilt_deg.to_radians();
    for k in 0..nz {
        let depth = grid.coord(2, k);
        // The camera `depth` above the faces, which stand on the floor.
        let (mount, _) = twin.camera_mount();
        let vehicle = Vector3::new(0.0, 0.0, face_top + depth - mount.z);
        twin.place_vehicle(&vehicle, &UnitQuaternion::identity());
        let (cam, world_from_camera) = twin.camera_pose();
        for parity in 0..4 {
            let points: Vec<(usize, usize)> = (0..ny)
                .flat_map(|j| (0..nx).map(move |i| (i, j)))
                .filter(|&(i, j)| i % 2 == parity % 2 && j % 2 == parity / 2)
                .collect();
            for _ in 0..config.trials {
                let mut rng = stream(config.seed, frame);
                for (m, plate) in plates.iter().enumerate() {
                    let Some(&(i, j)) = points.get(m) else {
                        // Unused this frame: far below the floor.
                        twin.set_body_pose(
                            *plate,
                            &Vector3::new(0.0, 0.0, -100.0 - m as f64),
                            &UnitQuaternion::identity(),
                        );
                        continue;
                    };
                    let r = Vector3::new(grid.coord(0, i), grid.coord(1, j), depth);
                    let face = cam + world_from_camera * r;
                    let yaw = std::f64::consts::FRAC_PI_2 * uniform(&mut rng);
                    // Uniform in angle up to the largest tilt, about a
                    // horizontal axis of any direction.
                    let tilt = max_tilt * uniform(&mut rng);
                    let axis = std::f64::consts::TAU * uniform(&mut rng);
                    let q = UnitQuaternion::from_axis_angle(
                        &nalgebra::Unit::new_normalize(Vector3::new(axis.cos(), axis.sin(), 0.0)),
                        tilt,
                    ) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
                    let base = face - q * Vector3::new(0.0, 0.0, face_top);
                    twin.set_body_pose(*plate, &base, &q);
                }
                let image = renderer.render(&twin, &cam, &world_from_camera, frame, 0.0)?;
                let truth = frame_truth(
                    &twin,
                    &markers,
                    &camera,
                    &cam,
                    &world_from_camera,
                    frame,
                    0.0,
                );
                let gray = Gray {
                    width: image.width,
                    height: image.height,
                    pixels: &image.pixels,
                };
                let mut counted = vec![false; points.len()];
                for d in detector.detect(&gray, Some(&camera)) {
                    let m = d.id as usize;
                    let right = points.get(m).and_then(|&(i, j)| {
                        let seen = truth.markers.iter().find(|tm| tm.id == d.id)?;
                        let close = (0..4).all(|c| {
                            let [x, y] = seen.corners_px[c];
                            (d.corners[c] - nalgebra::Vector2::new(x, y)).norm() <= CORNER_TOLERANCE
                        });
                        (close && d.pose(&camera, scene.marker_size).is_some()).then_some((i, j))
                    });
                    match right {
                        Some((i, j)) if !counted[m] => {
                            counted[m] = true;
                            found[(k * ny + j) * nx + i] += 1;
                        }
                        // A marker found twice in a frame counts once.
                        Some(_) => {}
                        None => misreads += 1,
                    }
                }
                frame += 1;
                progress(frame, total);
            }
        }
    }
    let trials = FieldTrials {
        per_point: config.trials,
        max_tilt_deg: config.max_tilt_deg,
        seed: config.seed,
        seabed: format!("{:?}", scene.seabed),
        altitude: scene.altitude,
        frames: frame,
        misreads,
    };
    Ok(DetectionField::new(
        scene.family,
        scene.marker_size,
        scene.camera.clone(),
        grid,
        trials,
        found,
    ))
}

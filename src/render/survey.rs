//! A scripted camera flight over a scene for `tidemark render`: the twin of
//! the scene at its start (foundation, marker plates, optionally the first
//! blocks of the structure seated), and the vehicle flown kinematically in a
//! slow circle above the markers at the scene's working altitude, turning as
//! it goes. Until the closed loop exists this is how frames are made of a
//! scene; the physics still steps between frames so bodies settle.

use super::frame::MarkerSet;
use crate::physics::Twin;
use crate::scene::Scene;
use nalgebra::{UnitQuaternion, Vector3};

pub struct Survey {
    pub twin: Twin,
    pub markers: MarkerSet,
    centre: Vector3<f64>,
    radius: f64,
    /// Height of the vehicle's centre above the world origin.
    height: f64,
    period: f64,
}

impl Survey {
    /// The scene's start, with the first `placed` slots of the structure
    /// (those not under a marker) seated as blocks.
    pub fn new(scene: &Scene, placed: usize) -> Survey {
        let start = scene.markers.first().map(|m| m.start).unwrap_or([0, 0, 0]);
        let mut twin = Twin::from_scene(scene, scene.marker_face(&start));
        let mut count = 0;
        for s in &scene.slots {
            if count >= placed {
                break;
            }
            let under_marker = scene
                .markers
                .iter()
                .any(|m| m.start[0] == s[0] && m.start[1] == s[1] && m.start[2] <= s[2]);
            if under_marker {
                continue;
            }
            let base = scene.slot_center(s) - Vector3::new(0.0, 0.0, 0.5 * scene.grid.layer);
            twin.spawn_block(&scene.grid, base);
            count += 1;
        }
        for (i, m) in scene.markers.iter().enumerate() {
            let base = scene.marker_face(&m.start) - Vector3::new(0.0, 0.0, scene.plate_height);
            twin.spawn_marker(&scene.grid, base, scene.plate_height, i);
        }
        let n = scene.markers.len().max(1) as f64;
        let centre = scene
            .markers
            .iter()
            .map(|m| scene.marker_face(&m.start))
            .sum::<Vector3<f64>>()
            / n;
        let top = scene
            .markers
            .iter()
            .map(|m| scene.marker_face(&m.start).z)
            .fold(0.0, f64::max);
        let hull = twin.hull_size();
        let markers = MarkerSet {
            family: scene.family,
            ids: scene.markers.iter().map(|m| m.id).collect(),
            side: scene.marker_size,
        };
        Survey {
            twin,
            markers,
            centre,
            radius: 0.5 * scene.grid.pitch,
            height: top + scene.altitude + 0.5 * hull[2],
            period: 30.0,
        }
    }

    /// The vehicle's pose at time `t`: on the circle, level, its heading
    /// turning at half the circle's rate.
    pub fn vehicle_at(&self, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let a = std::f64::consts::TAU * t / self.period;
        let p = self.centre + Vector3::new(self.radius * a.cos(), self.radius * a.sin(), 0.0);
        let p = Vector3::new(p.x, p.y, self.height);
        (
            p,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * a),
        )
    }

    /// Steps the physics to time `t` and puts the vehicle where the flight
    /// has it then, moving as it moves then; returns the camera's pose
    /// (`world_from_camera`).
    pub fn advance_to(&mut self, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let (p, q) = self.vehicle_at(t);
        self.twin.place_vehicle(&p, &q);
        while self.twin.time + 0.5 * self.twin.dt < t {
            self.twin.step();
            self.twin.place_vehicle(&p, &q);
        }
        // One step so the broad phase knows every body (line-of-sight
        // queries), then the vehicle put back exactly.
        if self.twin.time == 0.0 {
            self.twin.step();
        }
        self.twin.place_vehicle(&p, &q);
        // Moving as the flight moves it, for the exposure's blur.
        let (v, w) = self.vehicle_velocity_at(t);
        self.twin.set_vehicle_velocity(&v, &w);
        self.twin.camera_pose()
    }

    /// The flight's velocity at time `t`: linear in the world frame (m/s),
    /// angular in the vehicle's (rad/s; the heading's turn).
    pub fn vehicle_velocity_at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let rate = std::f64::consts::TAU / self.period;
        let a = rate * t;
        (
            Vector3::new(-a.sin(), a.cos(), 0.0) * (self.radius * rate),
            Vector3::new(0.0, 0.0, 0.5 * rate),
        )
    }
}

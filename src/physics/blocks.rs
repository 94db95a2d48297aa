//! Cement blocks and the error-correcting connectors (after Lensgraf et
//! al., ICRA 2023): a conical pin (a 16-sided frustum) stands at the centre
//! of every foundation slot and on top of every block; every block (and
//! marker plate) has the matching conical socket underneath, so the capture
//! is the same in every direction. A block lowered with its socket mouth
//! over the pin's tip slides down the chamfers into place by contact alone.
//! Geometry here is plain points (body frame: origin at the block's
//! underside centre, z up); the twin turns them into parry3d convex hulls.

use crate::scene::GridSpec;
use nalgebra::Vector3;

/// Half a block's side, in pitches: neighbours stand a tenth of the pitch
/// apart (20 mm at 0.205 m, about the design's α), so a block lowered off
/// its slot by as much as the cones correct meets its pin, not its
/// neighbour's side.
pub const BLOCK_HALF_SIDE: f64 = 0.45;

/// Dimensions of a block and its connectors, m.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockGeometry {
    /// Half the block's footprint side and its height (one layer).
    pub half_side: f64,
    pub height: f64,
    /// Pin: half-width at its base and at its tip, and its height.
    pub pin_base: f64,
    pub pin_tip: f64,
    pub pin_height: f64,
    /// Socket: half-width at its mouth and at its roof, and its depth.
    pub socket_mouth: f64,
    pub socket_roof: f64,
    pub socket_depth: f64,
    /// Concrete density, kg/m³.
    pub density: f64,
}

impl BlockGeometry {
    /// Connectors sized to the grid: the pin's base spans 0.44 of the
    /// pitch, its tip 0.12, so the socket mouth captures the tip within
    /// about 0.16 pitch (34 mm for 0.205 m blocks: more than the design's
    /// α = 20 mm, less than 2α). The socket is the pin's cone widened by a
    /// clearance of 0.003 pitch (0.6 mm) all round and a little deeper, so a
    /// seated block stands on its flat underside, within the clearance of
    /// centre, and does not rock on the cone.
    pub fn for_grid(grid: &GridSpec) -> Self {
        let p = grid.pitch;
        let pin_base = 0.22 * p;
        let pin_tip = 0.06 * p;
        let pin_height = 0.22 * p;
        let clearance = 0.003 * p;
        BlockGeometry {
            half_side: BLOCK_HALF_SIDE * p,
            height: grid.layer,
            pin_base,
            pin_tip,
            pin_height,
            socket_mouth: pin_base + clearance,
            socket_roof: pin_tip + clearance,
            socket_depth: pin_height + clearance,
            density: crate::scene::BLOCK_DENSITY,
        }
    }

    /// How far off its slot a block may be lowered and still be caught:
    /// the pin's tip must enter the socket's mouth.
    pub fn capture_radius(&self) -> f64 {
        self.socket_mouth - self.pin_tip
    }

    /// Where the handle (grasp point, `height + pin_height` over the
    /// underside centre) of a block pushed just beyond its pin's capture
    /// comes to rest: the socket's near rim on the pin's tip, the far edge
    /// down on the seat, so the block leans away by θ = atan(pin_height /
    /// (half_side + capture)) (0.34 rad at 0.205 m pitch, as the twin shows
    /// it). Returns the handle's distance sideways from the slot's centre
    /// and its height over a seated block's handle (m).
    pub fn knocked_handle(&self) -> (f64, f64) {
        let capture = self.capture_radius();
        let lean = (self.pin_height / (self.half_side + capture)).atan();
        let top = self.height + self.pin_height;
        let out = capture + top * lean.sin();
        let up = self.half_side * lean.sin() - top * (1.0 - lean.cos());
        (out, up)
    }

    /// Height of a seated block's underside above what it stands on: it
    /// stands on its flat underside.
    pub fn seated_gap(&self) -> f64 {
        0.0
    }

    /// How far off centre a seated block can sit: the clearance.
    pub fn play(&self) -> f64 {
        self.socket_mouth - self.pin_base
    }

    /// The pin, standing on z = `base`: a frustum of `SIDES` sides.
    pub fn pin(&self, base: f64) -> Vec<Vector3<f64>> {
        let mut pts = Vec::with_capacity(2 * SIDES);
        for k in 0..SIDES {
            let (sin, cos) = angle(k).sin_cos();
            pts.push(Vector3::new(self.pin_base * cos, self.pin_base * sin, base));
            pts.push(Vector3::new(
                self.pin_tip * cos,
                self.pin_tip * sin,
                base + self.pin_height,
            ));
        }
        pts
    }

    /// The convex pieces of a block: the solid above the socket, the ring of
    /// sectors around it (each sector's inner face a facet of the socket's
    /// cone; the square's corners fall on sector edges, so every sector is
    /// convex), and the pin on top.
    pub fn block_pieces(&self) -> Vec<Vec<Vector3<f64>>> {
        let mut pieces = self.socketed_body(self.height, self.half_side);
        pieces.push(self.pin(self.height));
        pieces
    }

    /// A marker plate: the same socket underneath and the marker face at
    /// `face_height` above what it stands on, `half_side` from its centre
    /// to its sides (`plate_half_side`). Nothing stands on the face: the
    /// gripper takes a plate by its rim.
    pub fn plate_pieces(&self, face_height: f64, half_side: f64) -> Vec<Vec<Vector3<f64>>> {
        self.socketed_body(self.plate_top(face_height), half_side)
    }

    /// Half the side of a plate carrying a printed square of side
    /// `printed` (m, the marker with its white quiet zone,
    /// `Family::printed_side`): the whole sheet and a rim of 3 mm beyond
    /// it, so that no part of the print overhangs the plate's body (an
    /// overhang would hide a lower marker from the camera with nothing in
    /// the planner's or the truth's shapes to say so), but never thinner
    /// round the socket than a tenth of the pitch allows and never wider
    /// than a block. Narrower than a block, so that a carried plate hides
    /// less of the camera's view.
    pub fn plate_half_side(&self, printed: f64) -> f64 {
        let pitch = self.half_side / BLOCK_HALF_SIDE;
        (0.5 * printed + 0.003)
            .max(self.socket_mouth + 0.05 * pitch)
            .min(self.half_side)
    }

    /// Height of a plate's face: as asked, but never through its socket.
    pub fn plate_top(&self, face_height: f64) -> f64 {
        face_height.max(self.socket_depth + 0.005)
    }

    /// A body of the given height and half side, with the socket
    /// underneath.
    fn socketed_body(&self, height: f64, half_side: f64) -> Vec<Vec<Vector3<f64>>> {
        let (s, h, d) = (half_side, height, self.socket_depth);
        let (m, r) = (self.socket_mouth, self.socket_roof);
        let mut pieces = Vec::new();
        let mut top = Vec::new();
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            top.push(Vector3::new(sx * s, sy * s, d));
            top.push(Vector3::new(sx * s, sy * s, h));
        }
        pieces.push(top);
        // Where a ray from the centre leaves the square of half-side s.
        let edge = |a: f64| {
            let (sin, cos) = a.sin_cos();
            let t = s / cos.abs().max(sin.abs());
            (t * cos, t * sin)
        };
        for k in 0..SIDES {
            let (a0, a1) = (angle(k), angle(k + 1));
            let mut piece = Vec::with_capacity(8);
            for a in [a0, a1] {
                let (sin, cos) = a.sin_cos();
                let (ex, ey) = edge(a);
                piece.push(Vector3::new(m * cos, m * sin, 0.0));
                piece.push(Vector3::new(r * cos, r * sin, d));
                piece.push(Vector3::new(ex, ey, 0.0));
                piece.push(Vector3::new(ex, ey, d));
            }
            pieces.push(piece);
        }
        pieces
    }
}

/// Sides of the polygonal cones: a multiple of 8, so that the square's
/// corners (at 45° + 90° k) fall on sector edges.
const SIDES: usize = 16;

fn angle(k: usize) -> f64 {
    std::f64::consts::TAU * k as f64 / SIDES as f64 + std::f64::consts::FRAC_PI_4
}

//! Triangle meshes of what the camera sees, built from the same geometry as
//! the physics: blocks and plates from their convex pieces (parry3d's hull
//! of each piece), the foundation slab with its pins, the floor, marker
//! faces as textured quads and the vehicle's lower frame.

use crate::physics::BlockGeometry;
use crate::scene::GridSpec;
use nalgebra::{Point3, Vector3};

/// A vertex: position, normal, texture coordinate (f32, 32 bytes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
}

pub const VERTEX_BYTES: u64 = 32;

/// An indexed triangle list.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

fn f32s(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl Mesh {
    /// One flat triangle, its normal pointing away from `inside`.
    fn triangle(&mut self, p: [Vector3<f64>; 3], inside: &Vector3<f64>) {
        let mut n = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let len = n.norm();
        if len < 1e-14 {
            return;
        }
        n /= len;
        let order = if n.dot(&(p[0] - inside)) < 0.0 {
            n = -n;
            [0, 2, 1]
        } else {
            [0, 1, 2]
        };
        let base = self.vertices.len() as u32;
        for i in order {
            self.vertices.push(Vertex {
                position: f32s(&p[i]),
                normal: f32s(&n),
                uv: [0.0, 0.0],
            });
        }
        self.indices.extend([base, base + 1, base + 2]);
    }

    /// The convex hull of `points` (offset by `offset`), flat shaded.
    pub fn add_hull(&mut self, points: &[Vector3<f64>], offset: &Vector3<f64>) {
        let pts: Vec<parry3d::math::Vector3> = points
            .iter()
            .map(|p| parry3d::math::Vector3::new(p.x as f32, p.y as f32, p.z as f32))
            .collect();
        let Ok((verts, tris)) = parry3d::transformation::try_convex_hull(&pts) else {
            return;
        };
        let v: Vec<Vector3<f64>> = verts
            .iter()
            .map(|p| Vector3::new(p.x as f64, p.y as f64, p.z as f64) + offset)
            .collect();
        let centre = v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64;
        for t in tris {
            self.triangle(
                [v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]],
                &centre,
            );
        }
    }

    /// An axis-aligned box.
    pub fn add_box(&mut self, min: &Vector3<f64>, max: &Vector3<f64>) {
        let mut pts = Vec::with_capacity(8);
        for i in 0..8 {
            pts.push(Vector3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            ));
        }
        self.add_hull(&pts, &Vector3::zeros());
    }

    /// A quad facing +z at height `z`, from (x0, y0) to (x1, y1), with
    /// texture coordinates u along +x and v along −y (so v = 0 is the top
    /// edge of a marker seen from above with +y up).
    pub fn add_quad_up(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, z: f64) {
        let base = self.vertices.len() as u32;
        for (x, y, u, v) in [
            (x0, y1, 0.0, 0.0),
            (x1, y1, 1.0, 0.0),
            (x1, y0, 1.0, 1.0),
            (x0, y0, 0.0, 1.0),
        ] {
            self.vertices.push(Vertex {
                position: [x as f32, y as f32, z as f32],
                normal: [0.0, 0.0, 1.0],
                uv: [u, v],
            });
        }
        self.indices
            .extend([base, base + 2, base + 1, base, base + 3, base + 2]);
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }
}

/// A block in its body frame (underside centre at the origin).
pub fn block(geometry: &BlockGeometry) -> Mesh {
    let mut m = Mesh::default();
    for piece in geometry.block_pieces() {
        m.add_hull(&piece, &Vector3::zeros());
    }
    m
}

/// A marker plate in its body frame.
pub fn plate(geometry: &BlockGeometry, face_height: f64, half_side: f64) -> Mesh {
    let mut m = Mesh::default();
    for piece in geometry.plate_pieces(face_height, half_side) {
        m.add_hull(&piece, &Vector3::zeros());
    }
    m
}

/// Lift of a marker's printed square above its plate's face: enough for a
/// 32-bit depth buffer at working range, far below a pixel.
pub const PRINT_LIFT: f64 = 2e-4;

/// The printed square of a marker (quiet zone included, `printed` m on a
/// side) on a plate's face, in the plate's body frame.
pub fn marker_face(printed: f64, face_height: f64) -> Mesh {
    let mut m = Mesh::default();
    let h = 0.5 * printed;
    m.add_quad_up(-h, -h, h, h, face_height + PRINT_LIFT);
    m
}

/// A foundation plate (top at z = 0, 0.1 m thick, spanning the columns)
/// with its pins, in world coordinates, as the twin builds it.
pub fn foundation(grid: &GridSpec, columns: &[[i32; 2]]) -> Mesh {
    let mut m = Mesh::default();
    if columns.is_empty() {
        return m;
    }
    let geometry = BlockGeometry::for_grid(grid);
    let p = grid.pitch;
    let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
    for c in columns {
        for a in 0..2 {
            lo[a] = lo[a].min(c[a]);
            hi[a] = hi[a].max(c[a]);
        }
    }
    m.add_box(
        &Vector3::new((lo[0] as f64 - 0.5) * p, (lo[1] as f64 - 0.5) * p, -0.1),
        &Vector3::new((hi[0] as f64 + 0.5) * p, (hi[1] as f64 + 0.5) * p, 0.0),
    );
    let pin = geometry.pin(0.0);
    for c in columns {
        m.add_hull(&pin, &Vector3::new(c[0] as f64 * p, c[1] as f64 * p, 0.0));
    }
    m
}

/// The floor: a square of side `side` around `centre` at height `z`.
pub fn floor(centre: &Point3<f64>, side: f64, z: f64) -> Mesh {
    let mut m = Mesh::default();
    let h = 0.5 * side;
    m.add_quad_up(centre.x - h, centre.y - h, centre.x + h, centre.y + h, z);
    m
}

/// The vehicle's lower frame in its body frame (hull of `size` = length,
/// width, height, centred): two skids along x at the sides, reaching a
/// little below the hull's underside, where the camera looks out between
/// them. The gripper is not drawn: the twin puts its jaws on the camera's
/// axis.
pub fn vehicle_frame(size: [f64; 3]) -> Mesh {
    let mut m = Mesh::default();
    for (lo, hi) in vehicle_skids(size) {
        m.add_box(&lo, &hi);
    }
    m
}

/// The skids of `vehicle_frame`, each a box (lowest and highest corner) in
/// the body frame.
pub fn vehicle_skids(size: [f64; 3]) -> [(Vector3<f64>, Vector3<f64>); 2] {
    let [l, w, h] = size;
    let (t, below) = (0.02, 0.015);
    [-1.0, 1.0].map(|side| {
        let y = side * (0.5 * w - 0.5 * t);
        (
            Vector3::new(-0.5 * l, y - 0.5 * t, -0.5 * h - below),
            Vector3::new(0.5 * l, y + 0.5 * t, -0.5 * h + 0.06),
        )
    })
}

//! The structure as it grows, and what the camera sees of the markers from a
//! vehicle pose: the markers in view (inside the lens's field, on the
//! sensor, inside the calibrated noise field, not occluded), each one's
//! predicted Σ (Algorithm 2), the fused Σ (Algorithm 1) and C* (Eq. 1).
//! Planner and checker both judge coverage through this one place.

use crate::physics::BlockGeometry;
use crate::physics::{Occluder, Occluders};
use crate::scene::{Cell, Scene};
use crate::uncertainty::{
    Reading, ScaledNoise, certainty_from_lambda, fuse_covariances, fuse_with_attitude,
    largest_eigenvalue,
};
use nalgebra::{Matrix3, Vector2, Vector3};
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// A small multiplicative hasher for grid cells (the standard SipHash is
/// built for untrusted keys; these are the planner's own coordinates).
#[derive(Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.write_u64(v as u32 as u64);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
    fn write_u64(&mut self, v: u64) {
        // Fibonacci hashing step (Knuth, TAOCP vol. 3 §6.4).
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// Hash sets and maps keyed by cells.
pub type CellSet = HashSet<Cell, BuildHasherDefault<CellHasher>>;
pub type CellMap<V> = HashMap<(i32, i32), V, BuildHasherDefault<CellHasher>>;

/// Why the camera cannot use a marker from a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unseen {
    /// It hangs from the jaws.
    Carried,
    /// Its position lies outside the field the noise model was calibrated
    /// over.
    OutsideNoiseField,
    /// Where the detector's measured recall (the scene's detection field)
    /// is below its threshold: the recall there.
    Undetected(f64),
    /// Farther than the scene's `markers.range` (the distance, m).
    BeyondRange(f64),
    /// A corner lies outside the lens's valid field.
    OutsideLens,
    /// A corner projects off the sensor.
    OffSensor,
    /// A corner is hidden by the block or plate in cell `at`.
    Hidden { at: Cell, what: Occluder },
    /// A corner is hidden by the load hanging from the jaws.
    BehindLoad,
}

impl std::fmt::Display for Unseen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unseen::Carried => write!(f, "carried"),
            Unseen::OutsideNoiseField => write!(f, "outside the noise model's field"),
            Unseen::Undetected(p) => write!(
                f,
                "where the detector finds a marker {:.0}% of the time",
                100.0 * p
            ),
            Unseen::BeyondRange(d) => write!(f, "{d:.2} m away, beyond markers.range"),
            Unseen::OutsideLens => write!(f, "outside the lens's field"),
            Unseen::OffSensor => write!(f, "off the sensor"),
            Unseen::Hidden { at, what } => write!(
                f,
                "occluded by the {} at ({}, {}, {})",
                match what {
                    Occluder::Plate => "marker plate",
                    _ => "block",
                },
                at[0],
                at[1],
                at[2]
            ),
            Unseen::BehindLoad => write!(f, "behind the load in the jaws"),
        }
    }
}

/// How a loaded transit crosses between two working poses (camera
/// positions): it climbs from where it starts to `shift` beside the start
/// at camera height `cruise`, crosses to `land` beside the goal and comes
/// down to the goal from there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    pub cruise: f64,
    pub shift: Vector2<f64>,
    pub land: Vector2<f64>,
}

/// Points every `step` m along the segment from `a` to `b`, both ends
/// included.
fn along(a: &Vector3<f64>, b: &Vector3<f64>, step: f64) -> Vec<Vector3<f64>> {
    let n = ((b - a).norm() / step).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| a + (b - a) * (k as f64 / n as f64))
        .collect()
}

/// The routes a loaded transit may take between two working poses (see
/// [`World::crossing`]), each tried on its own.
struct Transit<'w, 'a> {
    world: &'w World<'a>,
    from: Vector3<f64>,
    goal: Vector3<f64>,
    hang: f64,
    margin: f64,
    step: f64,
    need: usize,
    /// Heights above the higher end, in steps: 0 ..= `rises`.
    rises: usize,
    /// Side offsets, nearest first.
    offsets: Vec<Vector2<f64>>,
}

impl<'w, 'a> Transit<'w, 'a> {
    fn new(
        world: &'w World<'a>,
        from: &Vector3<f64>,
        goal: &Vector3<f64>,
        hang: f64,
        margin: f64,
    ) -> Self {
        let step = 0.25 * world.scene.grid.pitch;
        let reach = 6i32;
        let mut offsets: Vec<Vector2<f64>> = (-reach..=reach)
            .flat_map(|j| (-reach..=reach).map(move |i| Vector2::new(i as f64, j as f64) * step))
            .filter(|d| d.norm() <= reach as f64 * step + 1e-9)
            .collect();
        offsets.sort_by(|a, b| {
            a.norm()
                .total_cmp(&b.norm())
                .then(a.x.total_cmp(&b.x))
                .then(a.y.total_cmp(&b.y))
        });
        Transit {
            world,
            from: *from,
            goal: *goal,
            hang,
            margin,
            step,
            // Two of the markers resting (all but a carried one), or as
            // many as there are.
            need: 2.min(world.markers.iter().filter(|m| m.is_some()).count()),
            rises: (World::transit_rise(world.scene) / step).round() as usize,
            offsets,
        }
    }

    /// Whether the load at `camera` is clear and two markers are in view
    /// past it.
    fn fine(&self, camera: &Vector3<f64>) -> bool {
        let w = self.world;
        // A centimetre clear, and below the load three: a block swings in
        // the jaws as the vehicle carries it (10° measured, its corner
        // 2 cm lower) and snags on a pin it passes over.
        w.load_clear(camera, self.hang, &Vector3::new(0.01, 0.01, 0.03))
            && (0..w.markers.len())
                .filter(|&m| w.look_past(camera, m, Some(self.hang), self.margin).is_ok())
                .take(self.need)
                .count()
                >= self.need
    }

    fn all_fine(&self, points: &[Vector3<f64>]) -> bool {
        points.iter().all(|p| self.fine(p))
    }

    fn cruise(&self, rise: usize) -> f64 {
        self.from.z.max(self.goal.z) + rise as f64 * self.step
    }

    /// Straight up, across and down at height `rise`.
    fn straight(&self, rise: usize) -> Option<Crossing> {
        let cruise = self.cruise(rise);
        let start = Vector3::new(self.from.x, self.from.y, cruise);
        let top = Vector3::new(self.goal.x, self.goal.y, cruise);
        let down = along(&top, &self.goal, self.step);
        (self.all_fine(&down[..down.len() - 1])
            && self.all_fine(&along(&self.from, &start, self.step)[1..])
            && self.all_fine(&along(&start, &top, self.step)))
        .then_some(Crossing {
            cruise,
            shift: Vector2::zeros(),
            land: Vector2::zeros(),
        })
    }

    /// At height `rise`, shifted beside the start and landing beside the
    /// goal: the nearest eight landings and shifts that pass, and of their
    /// pairs the nearest whose cross passes.
    fn sidestep(&self, rise: usize) -> Option<Crossing> {
        let step = self.step;
        let cruise = self.cruise(rise);
        let start = Vector3::new(self.from.x, self.from.y, cruise);
        let top = Vector3::new(self.goal.x, self.goal.y, cruise);
        let at = |p: &Vector3<f64>, d: &Vector2<f64>| p + Vector3::new(d.x, d.y, 0.0);
        let lands: Vec<Vector2<f64>> = self
            .offsets
            .iter()
            .filter(|d| {
                let path = along(&at(&top, d), &self.goal, step);
                self.all_fine(&path[..path.len() - 1])
            })
            .take(8)
            .copied()
            .collect();
        if lands.is_empty() {
            return None;
        }
        let shifts: Vec<Vector2<f64>> = self
            .offsets
            .iter()
            .filter(|d| self.all_fine(&along(&self.from, &at(&start, d), step)[1..]))
            .take(8)
            .copied()
            .collect();
        let mut pairs: Vec<(Vector2<f64>, Vector2<f64>)> = shifts
            .iter()
            .flat_map(|s| lands.iter().map(move |l| (*s, *l)))
            .collect();
        pairs.sort_by(|a, b| (a.0.norm() + a.1.norm()).total_cmp(&(b.0.norm() + b.1.norm())));
        pairs
            .into_iter()
            .find(|(s, l)| self.all_fine(&along(&at(&start, s), &at(&top, l), step)))
            .map(|(shift, land)| Crossing {
                cruise,
                shift,
                land,
            })
    }
}

/// What the camera makes of the markers from one pose.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Indices of the markers in view.
    pub visible: Vec<usize>,
    /// C* of the fused covariance (0 with no marker in view).
    pub certainty: f64,
    /// The fused covariance in the camera frame, if any marker is in view.
    pub fused: Option<Matrix3<f64>>,
}

/// The build: which slots hold blocks, where each marker rests (`None` while
/// carried), and the occluding geometry.
#[derive(Clone, Debug)]
pub struct World<'a> {
    pub scene: &'a Scene,
    pub placed: CellSet,
    pub markers: Vec<Option<Cell>>,
    occluders: Occluders,
    heights: CellMap<i32>,
    slots: CellSet,
    /// The vehicle's heading while it looks (rad about world z from +x):
    /// 0, as the planner plans every step; the checker sets a move's own
    /// (`Action::headings`) for its ends.
    pub heading: f64,
}

/// `camera_from_world` rotation of the downward camera (yaw 0): camera x
/// along world x, camera y along world −y, camera z (the view) down.
fn camera_from_world(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, -v.z)
}

impl<'a> World<'a> {
    /// The empty foundation with the markers at their starts and the
    /// supply's blocks standing where they start.
    pub fn new(scene: &'a Scene) -> Self {
        // Room for what the structure and the supply stand in, and a layer
        // above for the plates on their tops.
        let supply_layers = scene
            .supply
            .iter()
            .map(|c| c[2] as usize + 1)
            .max()
            .unwrap_or(0);
        let layers = scene.layer_count().max(supply_layers) + 1;
        // The twin's own shapes: the plate as wide as its body and as tall
        // as its face, the pins on the blocks' tops.
        let g = BlockGeometry::for_grid(&scene.grid);
        let mut occluders = Occluders::new(
            scene.grid.pitch,
            scene.grid.layer,
            scene.foundation_min,
            scene.foundation_max,
            layers,
            2.0 * g.plate_half_side(scene.printed_side()),
            g.plate_top(scene.plate_height),
        )
        .with_pins(g.pin_base, g.pin_height);
        for m in &scene.markers {
            occluders.set(m.start, Occluder::Plate);
        }
        let mut world = World {
            scene,
            placed: CellSet::default(),
            markers: scene.markers.iter().map(|m| Some(m.start)).collect(),
            occluders,
            heights: Default::default(),
            slots: scene.slots.iter().copied().collect(),
            heading: 0.0,
        };
        for c in &scene.supply {
            world.place(*c);
        }
        world
    }

    /// Number of blocks in a column.
    pub fn height(&self, i: i32, j: i32) -> i32 {
        self.heights.get(&(i, j)).copied().unwrap_or(0)
    }

    pub fn place(&mut self, c: Cell) {
        self.placed.insert(c);
        self.occluders.set(c, Occluder::Block);
        let h = self.heights.entry((c[0], c[1])).or_insert(0);
        *h = (*h).max(c[2] + 1);
    }

    /// Takes the block out of `c` again, the top of its column (a search
    /// trying configurations undoes its placements with it).
    pub fn unplace(&mut self, c: Cell) {
        if self.placed.remove(&c) {
            self.occluders.set(c, Occluder::Empty);
            if c[2] > 0 {
                self.heights.insert((c[0], c[1]), c[2]);
            } else {
                self.heights.remove(&(c[0], c[1]));
            }
        }
    }

    /// Picks marker `m` up (it no longer occludes or localizes).
    pub fn lift(&mut self, m: usize) {
        if let Some(c) = self.markers[m].take() {
            self.occluders.set(c, Occluder::Empty);
        }
    }

    pub fn drop_marker(&mut self, m: usize, c: Cell) {
        self.markers[m] = Some(c);
        self.occluders.set(c, Occluder::Plate);
    }

    /// Whether a cell is one of the structure's slots.
    pub fn is_slot(&self, c: &Cell) -> bool {
        self.slots.contains(c)
    }

    pub fn marker_at(&self, c: &Cell) -> Option<usize> {
        self.markers.iter().position(|m| m.as_ref() == Some(c))
    }

    /// Whether a marker may rest in cell `c`: on the foundation, on the
    /// top of its column (the foundation or a placed block under it), and
    /// free of blocks and markers.
    pub fn can_rest(&self, c: &Cell) -> bool {
        self.scene.on_foundation(c[0], c[1])
            && self.height(c[0], c[1]) == c[2]
            && self.marker_at(c).is_none()
    }

    /// The camera's position when the vehicle works on a point: straight
    /// above it at the scene's working altitude.
    pub fn camera_above(&self, target: &Vector3<f64>) -> Vector3<f64> {
        target + Vector3::new(0.0, 0.0, self.scene.altitude)
    }

    /// The camera position for placing a block in a slot (above its top).
    pub fn camera_for_slot(&self, c: &Cell) -> Vector3<f64> {
        let top = self.scene.slot_center(c) + Vector3::new(0.0, 0.0, 0.5 * self.scene.grid.layer);
        self.camera_above(&top)
    }

    /// The camera position for handling a marker resting in cell `c`.
    pub fn camera_for_marker(&self, c: &Cell) -> Vector3<f64> {
        self.camera_above(&self.scene.marker_face(c))
    }

    /// The camera position while the jaws hold a marker plate resting in
    /// cell `c` by its top (its hang above what it rests on), as the
    /// executor takes and sets down a plate: `gripper_reach` below the
    /// camera, lower than the working altitude (where neighbouring blocks
    /// hide more of the field).
    pub fn camera_at_plate(&self, c: &Cell) -> Vector3<f64> {
        self.camera_at_jaws(c, self.plate_hang())
    }

    /// The camera position while the jaws hold a block standing in cell
    /// `c` by the pin on its top, as the executor takes a block and sets
    /// one down.
    pub fn camera_at_block(&self, c: &Cell) -> Vector3<f64> {
        self.camera_at_jaws(c, self.block_hang())
    }

    /// The camera over column `c` with the jaws `hang` m above the bottom
    /// of its layer.
    fn camera_at_jaws(&self, c: &Cell, hang: f64) -> Vector3<f64> {
        let s = self.scene;
        let centre = s.slot_center(c);
        let jaws = c[2] as f64 * s.grid.layer + hang;
        Vector3::new(centre.x, centre.y, jaws + s.vehicle.gripper_reach)
    }

    /// How far a held block hangs below the jaws: its body and the pin on
    /// top, where the gripper takes it (m).
    pub fn block_hang(&self) -> f64 {
        let g = BlockGeometry::for_grid(&self.scene.grid);
        g.height + g.pin_height
    }

    /// How far a held marker plate hangs below the jaws (m).
    pub fn plate_hang(&self) -> f64 {
        BlockGeometry::for_grid(&self.scene.grid).plate_top(self.scene.plate_height)
    }

    /// A world-frame offset in the camera's frame at the vehicle's
    /// `heading`.
    fn to_camera(&self, v: &Vector3<f64>) -> Vector3<f64> {
        if self.heading == 0.0 {
            return camera_from_world(v);
        }
        // The body turned by ψ: the offset turned by −ψ about z, then the
        // downward camera's flip.
        let (s, c) = self.heading.sin_cos();
        camera_from_world(&Vector3::new(c * v.x + s * v.y, c * v.y - s * v.x, v.z))
    }

    /// The box a body hanging `hang` m deep from the jaws fills, with the
    /// camera at `camera`: the block's footprint, or the narrower plate's
    /// for a plate's hang, turned with the vehicle's `heading` (the box
    /// about the turned square).
    pub fn load_box(&self, camera: &Vector3<f64>, hang: f64) -> (Vector3<f64>, Vector3<f64>) {
        let g = BlockGeometry::for_grid(&self.scene.grid);
        let mut half = if (hang - self.plate_hang()).abs() < 1e-12 {
            g.plate_half_side(self.scene.printed_side())
        } else {
            g.half_side
        };
        if self.heading != 0.0 {
            let (s, c) = self.heading.sin_cos();
            half *= c.abs() + s.abs();
        }
        let top = camera.z - self.scene.vehicle.gripper_reach;
        (
            Vector3::new(camera.x - half, camera.y - half, top - hang),
            Vector3::new(camera.x + half, camera.y + half, top),
        )
    }

    /// Whether a body hanging `hang` m deep from the jaws, with the camera
    /// at `camera`, stays `margin` m clear (per axis) of every block and
    /// plate, and of the pins on the blocks' tops and on the foundation's
    /// free columns (which stand a fifth of the pitch above the layer: a
    /// plate flown just over a layer snags on them).
    pub fn load_clear(&self, camera: &Vector3<f64>, hang: f64, margin: &Vector3<f64>) -> bool {
        let (lo, hi) = self.load_box(camera, hang);
        let m = *margin;
        let g = BlockGeometry::for_grid(&self.scene.grid);
        !self
            .occluders
            .overlaps_with_pins(&(lo - m), &(hi + m), g.pin_base, g.pin_height)
    }

    /// Whether the segment from the camera to `p` passes through a body
    /// hanging `hang` m deep from the jaws, which are the scene's gripper
    /// reach straight below the camera: a box of the block's footprint (or
    /// the narrower plate's, for a plate's hang).
    fn behind_load(&self, camera: &Vector3<f64>, p: &Vector3<f64>, hang: f64, margin: f64) -> bool {
        let (lo, hi) = self.load_box(camera, hang);
        let m = Vector3::new(margin, margin, 0.0);
        let (lo, hi) = (lo - m, hi + m);
        let d = p - camera;
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..3 {
            if d[k].abs() < 1e-12 {
                if camera[k] < lo[k] || camera[k] > hi[k] {
                    return false;
                }
                continue;
            }
            let (a, b) = ((lo[k] - camera[k]) / d[k], (hi[k] - camera[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return false;
            }
        }
        true
    }

    /// Whether the camera at `camera` sees marker `m` well enough to use it,
    /// and if so its relative position in the camera frame.
    pub fn sees(&self, camera: &Vector3<f64>, m: usize) -> Option<Vector3<f64>> {
        self.sees_holding(camera, m, None)
    }

    /// As `sees`, with a body hanging `hang` m deep from the jaws (a
    /// carried block or plate), which hides what lies behind it.
    pub fn sees_holding(
        &self,
        camera: &Vector3<f64>,
        m: usize,
        hang: Option<f64>,
    ) -> Option<Vector3<f64>> {
        self.look(camera, m, hang).ok()
    }

    /// Marker `m` from the camera at `camera`: its position in the camera
    /// frame, or why it cannot be used.
    pub fn look(
        &self,
        camera: &Vector3<f64>,
        m: usize,
        hang: Option<f64>,
    ) -> Result<Vector3<f64>, Unseen> {
        self.look_past(camera, m, hang, 0.0)
    }

    /// As `look`, with the hanging load taken `margin` m wider on each
    /// side, so that a camera a little off its path still sees past it.
    fn look_past(
        &self,
        camera: &Vector3<f64>,
        m: usize,
        hang: Option<f64>,
        margin: f64,
    ) -> Result<Vector3<f64>, Unseen> {
        let cell = self.markers[m].ok_or(Unseen::Carried)?;
        let scene = self.scene;
        let face = scene.marker_face(&cell);
        let noise = self.noise();
        let r = self.to_camera(&(face - camera));
        if !noise.in_field(&r) {
            return Err(Unseen::OutsideNoiseField);
        }
        if let Some(field) = &scene.detection
            && !field.in_view(&r, scene.marker_size)
        {
            return Err(Unseen::Undetected(field.recall_of(&r, scene.marker_size)));
        }
        if let Some(max) = scene.marker_range
            && r.norm() > max
        {
            return Err(Unseen::BeyondRange(r.norm()));
        }
        let h = 0.5 * scene.marker_size;
        for (dx, dy) in [(-h, h), (h, h), (h, -h), (-h, -h)] {
            let corner = face + Vector3::new(dx, dy, 0.0);
            let px = scene
                .camera
                .project(&self.to_camera(&(corner - camera)))
                .ok_or(Unseen::OutsideLens)?;
            if !scene.camera.contains(&px) {
                return Err(Unseen::OffSensor);
            }
            // The load first: a box test, where the occluders take a walk
            // through the grid.
            if let Some(h) = hang
                && self.behind_load(camera, &corner, h, margin)
            {
                return Err(Unseen::BehindLoad);
            }
            if let Some((at, what)) = self.occluders.first_hit(camera, &corner, Some(cell), 1e-4) {
                return Err(Unseen::Hidden { at, what });
            }
        }
        Ok(r)
    }

    /// How high a loaded transit may climb above the higher of its two
    /// ends to clear what stands between (m): 0.3 m at the hardware's
    /// 0.23 m layers, in proportion elsewhere.
    pub fn transit_rise(scene: &Scene) -> f64 {
        0.3 * scene.grid.layer / 0.230
    }

    /// How far the vehicle may stray from a crossing's line, m, as a
    /// crossing allows for it (see `crossing`).
    pub const STRAY: f64 = 0.05;

    /// A loaded transit from the camera at `from` to the camera at `goal`
    /// (both working poses) that keeps two markers in view past the load
    /// hanging `hang` m from the jaws, and the load 1 cm clear of every
    /// block and plate, all the way: the load hides a widening cone below
    /// the camera. Heights from the higher end up in quarter-pitch steps to
    /// `transit_rise` above it; at each, side offsets for the shift and the
    /// landing (a quarter-pitch grid out to 1.5 pitches, nearest first); the
    /// first whose climb, cross and descent pass, checked every quarter
    /// pitch with the load taken `World::STRAY` wider each side (the
    /// vehicle strays and tilts as it goes). The two ends are the plan's
    /// own views, not checked here. `None` when no such crossing exists.
    pub fn crossing(
        &self,
        from: &Vector3<f64>,
        goal: &Vector3<f64>,
        hang: f64,
    ) -> Option<Crossing> {
        self.margins()
            .find_map(|margin| self.crossing_with(from, goal, hang, margin, false))
    }

    /// How much wider than the load a crossing takes it, in the order
    /// tried: `World::STRAY` (at least an eighth of the pitch), then an
    /// eighth of the pitch where that is less.
    fn margins(&self) -> impl Iterator<Item = f64> {
        let least = 0.125 * self.scene.grid.pitch;
        let wide = Self::STRAY.max(least);
        std::iter::once(wide).chain((wide > least).then_some(least))
    }

    /// As `crossing`, straight up, across and down only (no side shifts),
    /// with the load `World::STRAY` wider: a cheap test (the planned walk's
    /// search makes it of every hop it weighs); where it finds a crossing,
    /// `crossing` finds one too.
    pub fn straight_crossing(
        &self,
        from: &Vector3<f64>,
        goal: &Vector3<f64>,
        hang: f64,
    ) -> Option<Crossing> {
        let wide = self.margins().next().expect("a margin");
        self.crossing_with(from, goal, hang, wide, true)
    }

    /// Whether a loaded transit from `from` to `goal` can be flown with
    /// two markers in view past the plate: the same answer as
    /// `crossing(..).is_some()`, found sooner where only the answer counts
    /// (the planner and the checker): every height's straight route is
    /// tried before any height's side-stepping ones, which cost far more.
    pub fn can_cross(&self, from: &Vector3<f64>, goal: &Vector3<f64>, hang: f64) -> bool {
        self.margins().any(|margin| {
            let t = Transit::new(self, from, goal, hang, margin);
            (0..=t.rises).any(|rise| t.straight(rise).is_some())
                || (0..=t.rises).any(|rise| t.sidestep(rise).is_some())
        })
    }

    /// The lowest straight crossing from the camera at `from` to the camera
    /// at `goal` whose load, hanging `hang` m from the jaws, stays clear of
    /// every block, plate and pin as `crossing` keeps it, markers in view
    /// or not: where `crossing` finds none, the vehicle flies blind, but
    /// not into what stands between. Heights from the higher end up in
    /// quarter-pitch steps to four times `transit_rise` above it; `None`
    /// where none clears.
    pub fn clear_crossing(
        &self,
        from: &Vector3<f64>,
        goal: &Vector3<f64>,
        hang: f64,
    ) -> Option<Crossing> {
        let wide = self.margins().next().expect("a margin");
        let mut t = Transit::new(self, from, goal, hang, wide);
        t.need = 0;
        t.rises *= 4;
        (0..=t.rises).find_map(|rise| t.straight(rise))
    }

    /// `crossing` with the load taken `margin` m wider each side.
    fn crossing_with(
        &self,
        from: &Vector3<f64>,
        goal: &Vector3<f64>,
        hang: f64,
        margin: f64,
        straight: bool,
    ) -> Option<Crossing> {
        let t = Transit::new(self, from, goal, hang, margin);
        (0..=t.rises).find_map(|rise| {
            t.straight(rise)
                .or_else(|| (!straight).then(|| t.sidestep(rise)).flatten())
        })
    }

    pub fn noise(&self) -> ScaledNoise<'_> {
        ScaledNoise {
            model: &self.scene.noise,
            scale: self.scene.marker_size / self.scene.noise.marker_size,
        }
    }

    /// The markers in view from `camera` (all but `exclude`), their fused
    /// covariance and its certainty.
    pub fn view(&self, camera: &Vector3<f64>, exclude: Option<usize>) -> View {
        self.view_holding(camera, exclude, None)
    }

    /// The view through a step worked from `cameras` (the working
    /// altitude, then the jaws' height at the load), a body hanging `hang`
    /// m deep from the jaws: where the scene counts markers `Throughout`,
    /// the worst of them (fewest markers in view, then least certain),
    /// since the vehicle localizes all the way down and up; else the
    /// first's. With the camera it was seen from.
    pub fn worst_view(
        &self,
        cameras: &[Vector3<f64>],
        exclude: Option<usize>,
        hang: Option<f64>,
    ) -> (View, Vector3<f64>) {
        let heights = self.scene.counted.heights().min(cameras.len());
        let mut worst: Option<(View, Vector3<f64>)> = None;
        for camera in &cameras[..heights] {
            let view = self.view_holding(camera, exclude, hang);
            let worse = worst.as_ref().is_none_or(|(w, _)| {
                (view.visible.len(), view.certainty) < (w.visible.len(), w.certainty)
            });
            if worse {
                worst = Some((view, *camera));
            }
        }
        worst.expect("a step is worked from at least one camera")
    }

    /// The cameras a marker's pickup from, or drop in, cell `c` is worked
    /// from: the working altitude and the jaws on the plate.
    pub fn marker_cameras(&self, c: &Cell) -> [Vector3<f64>; 2] {
        [self.camera_for_marker(c), self.camera_at_plate(c)]
    }

    /// The cameras a block's placement in, or taking from, slot `c` is
    /// worked from: the working altitude and the jaws on its pin.
    pub fn block_cameras(&self, c: &Cell) -> [Vector3<f64>; 2] {
        [self.camera_for_slot(c), self.camera_at_block(c)]
    }

    /// Marker `exclude`'s pickup from `c`: the others as seen at its worst
    /// height.
    pub fn pickup_view(&self, c: &Cell, exclude: usize) -> View {
        self.worst_view(&self.marker_cameras(c), Some(exclude), None)
            .0
    }

    /// Marker `exclude`'s drop in `c`, seen past the plate in the jaws.
    pub fn drop_view(&self, c: &Cell, exclude: usize) -> View {
        self.worst_view(
            &self.marker_cameras(c),
            Some(exclude),
            Some(self.plate_hang()),
        )
        .0
    }

    /// A block's placement in slot `c`, seen past the block in the jaws.
    pub fn place_view(&self, c: &Cell) -> View {
        self.worst_view(&self.block_cameras(c), None, Some(self.block_hang()))
            .0
    }

    /// As `view`, with a body hanging `hang` m deep from the jaws.
    pub fn view_holding(
        &self,
        camera: &Vector3<f64>,
        exclude: Option<usize>,
        hang: Option<f64>,
    ) -> View {
        let mut visible = Vec::new();
        let mut covs = Vec::new();
        let mut arms = Vec::new();
        for m in 0..self.markers.len() {
            if Some(m) == exclude {
                continue;
            }
            if let Some(r) = self.sees_holding(camera, m, hang) {
                visible.push(m);
                covs.push(self.reading_covariance(&r));
                arms.push(r);
            }
        }
        let (fused, certainty) = self.fused_certainty(&covs, &arms);
        View {
            visible,
            certainty,
            fused,
        }
    }

    /// Σ_r of one reading of a marker at `r` (camera frame), by
    /// Algorithm 2 on the scene's noise model.
    pub fn reading_covariance(&self, r: &Vector3<f64>) -> Matrix3<f64> {
        self.noise().covariance(r)
    }

    /// The readings `covs` (their markers at `arms`, camera frame) fused
    /// with the common attitude error added, and its C* (0 with none).
    pub fn fused_certainty(
        &self,
        covs: &[Matrix3<f64>],
        arms: &[Vector3<f64>],
    ) -> (Option<Matrix3<f64>>, f64) {
        // Σ_r and the lever arms both in the camera frame, level as the
        // planner flies it.
        let attitude = self.scene.vehicle.attitude_noise;
        let fused = if attitude > 0.0 {
            let readings: Vec<Reading> = covs
                .iter()
                .map(|&covariance| Reading {
                    position: Vector3::zeros(),
                    covariance,
                })
                .collect();
            fuse_with_attitude(&readings, arms, attitude)
                .ok()
                .map(|r| r.covariance)
        } else {
            fuse_covariances(covs).ok()
        };
        let certainty = fused
            .map(|s| certainty_from_lambda(largest_eigenvalue(&s), self.scene.acceptance))
            .unwrap_or(0.0);
        (fused, certainty)
    }
}

//! Scenes: one RON file describing the structure, the foundation, the
//! markers, the camera and noise model, the certainty the plan must keep,
//! the vehicle and the water. Every field but the structure has a default,
//! so a short scene stays short. Loading validates it and resolves it into
//! a [`Scene`].

mod checks;
mod faults;
mod params;
mod structure;

pub use faults::{FAULT_SYNTAX, Fault, FaultKind, SensorName, When};
pub use params::{
    BLOCK_DENSITY, Daylight, MarineSnow, Seabed, ThrusterSpec, VehicleParams, WaterParams,
    bluerov2_heavy_layout, reachable_inverse, thrust_matrix,
};
pub use structure::{Cell, Structure, StructureSpec, read_authors_json};

use crate::camera::{KannalaBrandt, default_camera, load_camera};
use crate::error::Error;
use crate::uncertainty::{DetectionField, NoiseModel};
use checks::{
    check_ballast, check_numbers, check_slots, check_supply, foundation_plates, marker_defs,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use crate::fiducial::Family;

/// The foundation grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridSpec {
    /// Slot pitch, m (0.205 for the authors' cement blocks).
    pub pitch: f64,
    /// Height of one block layer, m (0.230 for the authors' blocks).
    pub layer: f64,
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec {
            pitch: 0.205,
            layer: 0.230,
        }
    }
}

/// The foundation: the cells it covers, as a margin around the structure's
/// footprint, explicit inclusive corners, or several separate plates (the
/// seabed between them holds neither blocks nor markers).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoundationSpec {
    /// Cells of foundation around the structure's footprint.
    pub margin: u32,
    /// Explicit corners (i, j), inclusive; override `margin`.
    pub min: Option<(i32, i32)>,
    pub max: Option<(i32, i32)>,
    /// Separate plates, each by its inclusive corners ((i, j), (i, j));
    /// override all of the above.
    pub plates: Vec<((i32, i32), (i32, i32))>,
}

impl Default for FoundationSpec {
    fn default() -> Self {
        FoundationSpec {
            margin: 2,
            min: None,
            max: None,
            plates: Vec::new(),
        }
    }
}

/// The markers: where they start (cells on the foundation), their family,
/// ids and size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerSpec {
    /// Start cells (i, j, k); k = 0 is on the foundation. Empty: take them
    /// from the structure file (the authors' `localization` entries).
    pub start: Vec<(i32, i32, i32)>,
    pub family: Family,
    /// Ids, one per marker; default 0, 1, 2, …
    pub ids: Vec<u32>,
    /// Side of the marker, m, between the outer corners of its black border.
    pub size: f64,
    /// Height of the marker face above what the plate rests on, m.
    pub plate_height: f64,
    /// What counts as a marker in view (besides the lens, the sensor and
    /// occlusion): the noise model's calibrated field (the default), or
    /// where the detector finds it.
    pub view: MarkerView,
    /// The heights a step's markers are counted at (`Counted`).
    pub counted: Counted,
    /// A cap on top of the field: the farthest the camera uses a marker
    /// from (camera to face centre), m. `None`: no cap.
    pub range: Option<f64>,
    /// Markers the checker requires in view at each step (one carried
    /// aside): 2, the paper's rule (§VI.D: two in view at all times, so
    /// that a misread or a moved marker is outvoted), or 1, as the
    /// authors' two-marker plans run, each step then standing on one
    /// reading's C* (lower, which the plan's P(success) shows). The
    /// planner plans for two either way.
    pub in_view: usize,
}

/// The heights at which the planner and the checker count a step's
/// markers in view.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Counted {
    /// From the camera at the working altitude over the step's cell, the
    /// paper's rule (§V: coverage asked where the vehicle works from).
    #[default]
    Working,
    /// There and with the jaws at the load, as the vehicle takes or sets
    /// down a plate or a block (`gripper_reach` below the camera: lower
    /// than the working altitude, where the reach is the shorter): the vehicle
    /// localizes all the way down and up, and lower down the neighbouring
    /// blocks hide more and the detector reaches less far to the side.
    Throughout,
}

impl Counted {
    /// How many of a step's cameras count, the working altitude's first,
    /// then the jaws' at the load.
    pub fn heights(self) -> usize {
        match self {
            Counted::Working => 1,
            Counted::Throughout => 2,
        }
    }
}

/// How the planner walks the markers from one cluster to the next.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Walk {
    /// The paper's Algorithm 3 as written: each marker lifted onto the
    /// nearest block of the finished cluster, then the greedy hopping gait.
    /// The default: the fault tests and the rendered `two_hop` are written
    /// against its plans for `two_hop` and `wall`.
    #[default]
    Gait,
    /// A search over the markers' configurations for the fewest, surest
    /// hops, a marker leaving a finished cluster's slot hopping straight
    /// on (`planning::search`); the gait where the search finds no walk.
    /// `table1_200`, `pyramid_1800` and `dave_slab` are planned so.
    Planned,
}

/// Which slots of a cluster the planner brings the markers to (they stand
/// there while its other slots are filled, and leave from there).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Destinations {
    /// The paper's rule (§V.B): "the m farthest points from each other in
    /// the cluster". The default.
    #[default]
    Farthest,
    /// The farthest points, then improved one marker's slot at a time to
    /// the set whose placements are surest: the fewest of the cluster's
    /// other slots left without two markers in view at the scene's
    /// certainty, then the least total risk (−ln C*) of placing them
    /// (`planning::destinations`). `table1_200` and `dave_slab` are planned
    /// so (`pyramid_1800`'s clusters plan the same either way).
    Surest,
}

/// Where a marker counts as in view, for the planner, the checker and the
/// vehicle's executor (besides the lens, the sensor, occlusion and
/// `markers.range`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum MarkerView {
    /// Wherever the noise model's calibrated field reaches (the default,
    /// and the paper's simulations, §VI.A). The checker still reports how
    /// many steps the bundled detection field sees two markers at.
    #[default]
    NoiseModel,
    /// Where the bundled detection field of the family says the detector
    /// finds it (0.1143 m markers under the default camera, lamp and
    /// water, measured on rendered frames; other sizes scaled by
    /// similarity).
    Detected,
    /// Where the detection field in this file (`tidemark noise field`,
    /// relative to the scene) says so.
    Field(String),
}

impl Default for MarkerSpec {
    fn default() -> Self {
        MarkerSpec {
            start: Vec::new(),
            family: Family::ArucoOriginal,
            ids: Vec::new(),
            size: 0.1143,
            // The face stands 2 cm above the tops of the blocks of its own
            // layer (0.230 m), so its neighbours do not hide it.
            plate_height: 0.25,
            view: MarkerView::NoiseModel,
            counted: Counted::Working,
            range: None,
            in_view: 2,
        }
    }
}

fn default_seed() -> u64 {
    1
}
fn default_certainty() -> f64 {
    // The authors' runtime asked for C* ≥ 0.92 before acting.
    0.92
}
fn default_radius() -> f64 {
    1.0
}
fn default_altitude() -> f64 {
    1.0
}
fn default_rate() -> f64 {
    200.0
}

/// A scene file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default = "default_seed")]
    pub seed: u64,
    pub structure: StructureSpec,
    /// Blocks that stand in the world at the start (a pallet or a depot,
    /// or a structure to take apart), described as a structure is; the
    /// authors' structure JSON gives its `normal` blocks. Default: none,
    /// every block is handed over at its slot. The twin seats a supply's
    /// blocks where they start; the planner takes each placement's block
    /// from it (supply trips), and plan files may move its blocks.
    #[serde(default)]
    pub supply: Option<StructureSpec>,
    #[serde(default)]
    pub grid: GridSpec,
    #[serde(default)]
    pub foundation: FoundationSpec,
    #[serde(default)]
    pub markers: MarkerSpec,
    /// Calibration file, relative to the scene file; default: the bundled
    /// Blackfly S + Senko fisheye calibrated under water (the authors' tank
    /// calibration). The noise model (and a detection field) must be
    /// calibrated for it.
    #[serde(default)]
    pub camera: Option<String>,
    /// Noise model file, relative to the scene file; default: the bundled
    /// `assets/noise_model.json`.
    #[serde(default)]
    pub noise_model: Option<String>,
    /// C* every step must reach (default 0.92).
    #[serde(default = "default_certainty")]
    pub certainty: f64,
    /// The foundation's acceptance radius α, m; default: the noise model's.
    #[serde(default)]
    pub acceptance: Option<f64>,
    /// Cluster radius r of Algorithm 3, m (default 1.0).
    #[serde(default = "default_radius")]
    pub cluster_radius: f64,
    /// How the markers walk between clusters (default `Gait`).
    #[serde(default)]
    pub walk: Walk,
    /// Where in a cluster the markers stand (default `Farthest`).
    #[serde(default)]
    pub destinations: Destinations,
    /// Height of the camera above the top of what it works on, m.
    #[serde(default = "default_altitude")]
    pub altitude: f64,
    #[serde(default)]
    pub vehicle: VehicleParams,
    #[serde(default)]
    pub water: WaterParams,
    /// What the seabed looks like to the camera (default `Flat`).
    #[serde(default)]
    pub seabed: Seabed,
    /// Daylight from the surface (default `None`: the renderer's dim
    /// constant light from above).
    #[serde(default)]
    pub daylight: Option<Daylight>,
    /// Marine snow in the water (default `None`: clear water).
    #[serde(default)]
    pub snow: Option<MarineSnow>,
    /// The camera's exposure time, s: the vehicle's motion over it blurs
    /// the frame (default 0: an instant, no blur).
    #[serde(default)]
    pub exposure_time: f64,
    /// Physics step rate, Hz (default 200).
    #[serde(default = "default_rate")]
    pub physics_rate: f64,
    /// A station-keeping mission instead of building: `tidemark run` holds
    /// the vehicle still for this many seconds at the working altitude over
    /// the middle of the first two markers, and reports the spread of the
    /// position estimates from one marker against the fused two (the
    /// paper's hardware check, §VI.B).
    #[serde(default)]
    pub hover: Option<f64>,
    /// Where a hover holds: the point (i, j) of the grid, in cells and
    /// fractions of one, that the camera stays over (default: the middle of
    /// the first two markers).
    #[serde(default)]
    pub station: Option<(f64, f64)>,
    /// Faults the mission is put through (see `Fault`), e.g.
    /// `[(at: Time(120.0), kind: Blackout(duration: 10.0))]`.
    #[serde(default)]
    pub faults: Vec<Fault>,
}

/// A marker of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerDef {
    pub id: u32,
    pub start: Cell,
}

/// A validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub file: PathBuf,
    pub seed: u64,
    pub grid: GridSpec,
    /// The structure's slots, sorted by layer, then j, then i.
    pub slots: Vec<Cell>,
    /// Blocks standing in the world at the start (`SceneFile::supply`),
    /// sorted as the slots are.
    pub supply: Vec<Cell>,
    /// The foundation's plates, inclusive corners [i0, j0, i1, j1].
    pub foundation: Vec<[i32; 4]>,
    /// The bounding box of the plates, inclusive corners (i, j).
    pub foundation_min: [i32; 2],
    pub foundation_max: [i32; 2],
    pub markers: Vec<MarkerDef>,
    pub family: Family,
    pub marker_size: f64,
    pub plate_height: f64,
    /// See `MarkerSpec::range`.
    pub marker_range: Option<f64>,
    /// See `MarkerSpec::in_view`.
    pub markers_needed: usize,
    /// See `MarkerSpec::counted`.
    pub counted: Counted,
    /// Where the detector finds the markers (`MarkerSpec::view`); `None`:
    /// the noise model's field alone decides.
    pub detection: Option<DetectionField>,
    pub camera: KannalaBrandt,
    pub noise: NoiseModel,
    pub certainty: f64,
    pub acceptance: f64,
    pub cluster_radius: f64,
    pub walk: Walk,
    pub destinations: Destinations,
    pub altitude: f64,
    pub vehicle: VehicleParams,
    pub water: WaterParams,
    pub seabed: Seabed,
    pub daylight: Option<Daylight>,
    pub snow: Option<MarineSnow>,
    pub exposure_time: f64,
    pub physics_rate: f64,
    /// Seconds of station keeping, for a hover mission.
    pub hover: Option<f64>,
    /// The grid point (cells) a hover holds the camera over; `None`: the
    /// middle of the first two markers.
    pub station: Option<(f64, f64)>,
    /// Faults a mission of the scene is put through.
    pub faults: Vec<Fault>,
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, Error> {
        let text = crate::io::read_text(path)?;
        Scene::parse(&text, path)
    }

    /// Parses and validates scene text; `path` names it and anchors the
    /// relative paths inside it.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, Error> {
        let options = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
        let file: SceneFile = options.from_str(text).map_err(|e| Error::Syntax {
            file: path.to_path_buf(),
            line: e.span.start.line,
            reason: format!("column {}: {}", e.span.start.col, e.code),
        })?;
        Scene::from_file(file, path)
    }

    /// Resolves and validates a parsed scene file.
    pub fn from_file(file: SceneFile, path: &Path) -> Result<Scene, Error> {
        let err = |field: &str, reason: String| Error::field(path, field, reason);
        check_numbers(&file, path)?;
        file.vehicle.validate(path)?;
        file.water.validate(path)?;
        if let Some(d) = &file.daylight {
            d.validate(path)?;
        }
        if let Some(s) = &file.snow {
            s.validate(path)?;
        }
        // A machine-vision camera's exposure under a lamp is a few
        // milliseconds; a tenth of a second is a long exposure already.
        if !(file.exposure_time.is_finite() && (0.0..=0.1).contains(&file.exposure_time)) {
            return Err(err(
                "exposure_time",
                format!("{}: must be 0 to 0.1 s", file.exposure_time),
            ));
        }
        check_ballast(&file, path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let camera = match &file.camera {
            Some(rel) => load_camera(&dir.join(rel))?,
            None => default_camera(),
        };
        let noise = match &file.noise_model {
            Some(rel) => NoiseModel::load(&dir.join(rel))?,
            None => NoiseModel::default_model(),
        };
        // The noise model's covariances and a detection field's reach are
        // the camera's: one calibrated for another camera would plan with
        // another lens's certainty.
        let named = |field: &Option<String>, bundled: &str| match field {
            Some(rel) => rel.clone(),
            None => format!("{bundled} (bundled)"),
        };
        if noise.camera != camera {
            return Err(err(
                "noise_model",
                format!(
                    "{} was calibrated for another camera ({}) than the scene's ({}, {}); calibrate one for it (`tidemark noise calibrate --camera FILE --near 0.15 --out FILE`) and name it here",
                    named(&file.noise_model, "assets/noise_model.json"),
                    describe_camera(&noise.camera),
                    describe_camera(&camera),
                    named(
                        &file.camera,
                        "assets/cameras/blackfly_senko_tank_spinnaker.yaml"
                    ),
                ),
            ));
        }
        let detection = match &file.markers.view {
            MarkerView::Field(rel) => {
                let f = DetectionField::load(&dir.join(rel))?;
                if f.family != file.markers.family {
                    return Err(err(
                        "markers.view",
                        format!(
                            "{rel} was measured for {} markers, the scene's are {}",
                            f.family.name(),
                            file.markers.family.name()
                        ),
                    ));
                }
                Some(f)
            }
            MarkerView::Detected => Some(DetectionField::default_for(file.markers.family)),
            MarkerView::NoiseModel => None,
        };
        if let Some(f) = &detection
            && f.camera != camera
        {
            return Err(err(
                "markers.view",
                format!(
                    "{} was measured with another camera ({}) than the scene's ({}); measure one for it (`tidemark noise field`) and name it with Field(\"file.json\")",
                    match &file.markers.view {
                        MarkerView::Field(rel) => rel.clone(),
                        _ => format!(
                            "assets/detection_field_{}.json (bundled)",
                            file.markers.family.name().replace('-', "_")
                        ),
                    },
                    describe_camera(&f.camera),
                    describe_camera(&camera),
                ),
            ));
        }
        let acceptance = file.acceptance.unwrap_or(noise.alpha);
        if !(acceptance.is_finite() && acceptance > 0.0) {
            return Err(err(
                "acceptance",
                format!("{acceptance}: must be a positive number"),
            ));
        }
        let structure = file.structure.resolve(path, "structure")?;
        let supplied = match &file.supply {
            Some(spec) => Some(spec.resolve(path, "supply")?),
            None => None,
        };
        let mut grid = file.grid.clone();
        // The authors' files give their grid's pitch; the structure's and
        // the supply's must agree.
        let supply_pitch = supplied.as_ref().and_then(|s| s.pitch);
        if let (Some(a), Some(b)) = (structure.pitch, supply_pitch)
            && a != b
        {
            return Err(err(
                "supply",
                format!("its file's cell side, {b} m, is not the structure's {a} m"),
            ));
        }
        if let Some(p) = structure.pitch.or(supply_pitch) {
            grid.pitch = p;
        }
        let mut slots = structure.slots;
        check_slots(&slots, path)?;
        slots.sort_by_key(|s| (s[2], s[1], s[0]));
        let foundation = foundation_plates(&file.foundation, &slots);
        let on = |i: i32, j: i32| {
            foundation
                .iter()
                .any(|p| i >= p[0] && i <= p[2] && j >= p[1] && j <= p[3])
        };
        if let Some(s) = slots.iter().find(|s| !on(s[0], s[1])) {
            return Err(err(
                "foundation",
                format!("does not reach the slot ({}, {}, {})", s[0], s[1], s[2]),
            ));
        }
        let foundation_min = [
            foundation.iter().map(|p| p[0]).min().unwrap_or(0),
            foundation.iter().map(|p| p[1]).min().unwrap_or(0),
        ];
        let foundation_max = [
            foundation.iter().map(|p| p[2]).max().unwrap_or(0),
            foundation.iter().map(|p| p[3]).max().unwrap_or(0),
        ];
        // The markers' starts: the file's, else the structure file's, else
        // the supply file's.
        let starts = match &supplied {
            Some(s) if structure.marker_starts.is_empty() => &s.marker_starts,
            _ => &structure.marker_starts,
        };
        let markers = marker_defs(&file.markers, starts, &on, path)?;
        let mut supply = supplied.map(|s| s.slots).unwrap_or_default();
        check_supply(&supply, &markers, &on, path)?;
        supply.sort_by_key(|s| (s[2], s[1], s[0]));

        let thrusters = file.vehicle.thruster_layout().0.len();
        for (k, f) in file.faults.iter().enumerate() {
            f.check(markers.len(), thrusters)
                .map_err(|reason| err(&format!("faults[{k}]"), reason))?;
        }
        // Whether the markers cover each other where they start is the
        // planner's question (`planning::check_start`), asked by `plan`,
        // a mission and the command line.
        Ok(Scene {
            name: file.name.clone().unwrap_or_else(|| {
                path.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
            }),
            file: path.to_path_buf(),
            seed: file.seed,
            grid,
            slots,
            supply,
            foundation,
            foundation_min,
            foundation_max,
            markers,
            family: file.markers.family,
            marker_size: file.markers.size,
            marker_range: file.markers.range,
            markers_needed: file.markers.in_view,
            counted: file.markers.counted,
            detection,
            plate_height: file.markers.plate_height,
            camera,
            noise,
            certainty: file.certainty,
            acceptance,
            cluster_radius: file.cluster_radius,
            walk: file.walk,
            destinations: file.destinations,
            altitude: file.altitude,
            vehicle: file.vehicle,
            water: file.water,
            seabed: file.seabed,
            daylight: file.daylight.clone(),
            snow: file.snow.clone(),
            exposure_time: file.exposure_time,
            physics_rate: file.physics_rate,
            hover: file.hover,
            station: file.station,
            faults: file.faults.clone(),
        })
    }

    /// World position of a slot's centre (foundation top at z = 0).
    pub fn slot_center(&self, c: &Cell) -> Vector3<f64> {
        Vector3::new(
            c[0] as f64 * self.grid.pitch,
            c[1] as f64 * self.grid.pitch,
            (c[2] as f64 + 0.5) * self.grid.layer,
        )
    }

    /// Side of a marker's whole printed square, quiet zone included, m
    /// (`Family::printed_side`): what sizes the plates.
    pub fn printed_side(&self) -> f64 {
        self.family.printed_side(self.marker_size)
    }

    /// World position of the face centre of a marker resting in cell `c`
    /// (on the foundation for k = 0, else on top of the block below).
    pub fn marker_face(&self, c: &Cell) -> Vector3<f64> {
        Vector3::new(
            c[0] as f64 * self.grid.pitch,
            c[1] as f64 * self.grid.pitch,
            c[2] as f64 * self.grid.layer + self.plate_height,
        )
    }

    /// Whether a column lies on the foundation.
    pub fn on_foundation(&self, i: i32, j: i32) -> bool {
        self.foundation
            .iter()
            .any(|p| i >= p[0] && i <= p[2] && j >= p[1] && j <= p[3])
    }

    /// Number of layers.
    pub fn layer_count(&self) -> usize {
        self.slots.last().map(|s| s[2] as usize + 1).unwrap_or(0)
    }
}

/// A camera in a few words, for errors: its image and focal lengths.
fn describe_camera(c: &KannalaBrandt) -> String {
    format!(
        "{}×{}, fx {:.2}, fy {:.2}, k1 {:.6}",
        c.width, c.height, c.fx, c.fy, c.k[0]
    )
}

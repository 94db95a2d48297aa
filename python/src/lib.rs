//! `tidemark._tidemark`: the Python binding, a thin layer over the library
//! (`python/tidemark/` is the package around it). It converts and nothing
//! more: values to and from Python, the library's errors to exceptions
//! with the messages the command line prints, and the interpreter lock
//! released while the core runs, so that missions in two threads use two
//! cores. See ARCHITECTURE.md, "Python".

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyDict, PyList, PyString, PyTuple};
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use tidemark::camera::{KannalaBrandt, default_camera, load_camera};
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Family, Gray};
use tidemark::localization::{SourceKind, detect_markers};
use tidemark::mission::{Command, ControlNoise, Driver, MissionConfig, MissionError, Tick};
use tidemark::planning::Plan;
use tidemark::render::{Footage, FootageOptions, Frame, Gpu, RemapAt, RenderError};
use tidemark::scene::{Fault, Scene};
use tidemark::uncertainty::NoiseModel;

create_exception!(
    _tidemark,
    TidemarkError,
    PyValueError,
    "Bad input: a malformed or impossible file, a value out of range. The \
     message is the one the command line prints, naming the file and field."
);
create_exception!(
    _tidemark,
    DeviceError,
    PyRuntimeError,
    "The renderer's device is missing or failed (no Vulkan adapter, a lost \
     device, a failed readback)."
);

/// A library error as Python's exception: the command line's message, with
/// a parameter's name spelt as the keyword argument that gave it.
fn input(e: tidemark::Error) -> PyErr {
    let e = match e {
        tidemark::Error::Value {
            name,
            value,
            reason,
        } => tidemark::Error::Value {
            name: name.replace([' ', '-'], "_"),
            value,
            reason,
        },
        other => other,
    };
    TidemarkError::new_err(e.to_string())
}

fn render(e: RenderError) -> PyErr {
    match e {
        RenderError::Size { .. }
        | RenderError::FaceSize { .. }
        | RenderError::Capacity { .. }
        | RenderError::Markers { .. } => TidemarkError::new_err(e.to_string()),
        RenderError::NoAdapter(_) | RenderError::Device(_) | RenderError::Readback(_) => {
            DeviceError::new_err(e.to_string())
        }
    }
}

fn mission_error(e: MissionError) -> PyErr {
    match e {
        MissionError::Render(r) => render(r),
        MissionError::Input(i) => input(i),
    }
}

fn bad(name: &str, value: impl ToString, reason: &str) -> PyErr {
    input(tidemark::Error::value(name, value, reason))
}

fn locked<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| PyRuntimeError::new_err("an earlier call panicked inside tidemark"))
}

// ---------------------------------------------------------------------------
// Values to Python.

/// A serializable value as Python's own: dicts, lists, floats, ints, str.
fn to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

fn ser<'py, T: serde::Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    to_py(py, &v)
}

/// NumPy's functions, looked up once.
struct Numpy {
    array: Py<PyAny>,
    frombuffer: Py<PyAny>,
    ascontiguousarray: Py<PyAny>,
}

static NUMPY: PyOnceLock<Numpy> = PyOnceLock::new();

fn numpy(py: Python<'_>) -> PyResult<&Numpy> {
    NUMPY.get_or_try_init(py, || {
        let np = py.import("numpy")?;
        Ok(Numpy {
            array: np.getattr("array")?.unbind(),
            frombuffer: np.getattr("frombuffer")?.unbind(),
            ascontiguousarray: np.getattr("ascontiguousarray")?.unbind(),
        })
    })
}

/// A float64 array of `values` shaped `shape`.
fn array<'py>(py: Python<'py>, values: &[f64], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let list = PyList::new(py, values)?;
    let a = numpy(py)?.array.bind(py).call1((list, "float64"))?;
    if shape.len() == 1 {
        Ok(a)
    } else {
        a.call_method1("reshape", (PyTuple::new(py, shape)?,))
    }
}

fn vec3<'py>(py: Python<'py>, v: &Vector3<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, v.as_slice(), &[3])
}

fn mat3<'py>(py: Python<'py>, m: &Matrix3<f64>) -> PyResult<Bound<'py, PyAny>> {
    // nalgebra stores columns; NumPy reads rows.
    let t = m.transpose();
    array(py, t.as_slice(), &[3, 3])
}

/// (x, y, z, w), as the frames' sidecars, ROS and SciPy order them.
fn quat<'py>(py: Python<'py>, q: &UnitQuaternion<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, &[q.i, q.j, q.k, q.w], &[4])
}

/// A frame as a `uint8` array, H×W (mono) or H×W×3.
fn image<'py>(py: Python<'py>, frame: &Frame) -> PyResult<Bound<'py, PyAny>> {
    let bytes = PyBytes::new(py, &frame.pixels);
    let flat = numpy(py)?.frombuffer.bind(py).call1((bytes, "uint8"))?;
    let (h, w) = (frame.height as usize, frame.width as usize);
    let shaped = if frame.channels == 1 {
        flat.call_method1("reshape", ((h, w),))?
    } else {
        flat.call_method1("reshape", ((h, w, frame.channels as usize),))?
    };
    // A writable array of its own (frombuffer's is a read-only view).
    shaped.call_method0("copy")
}

fn vector<const N: usize>(name: &str, values: Vec<f64>) -> PyResult<[f64; N]> {
    let n = values.len();
    let v: [f64; N] = values
        .try_into()
        .map_err(|_| bad(name, format!("{n} values"), &format!("must have {N}")))?;
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad(name, format!("{v:?}"), "must be finite"));
    }
    Ok(v)
}

// ---------------------------------------------------------------------------
// Scenes and plans.

/// A validated scene (`Scene.load(path)`); its fields are read-only
/// attributes.
#[pyclass(name = "Scene", module = "tidemark._tidemark", frozen)]
#[derive(Clone)]
struct PyScene {
    scene: Scene,
}

/// A scene given as a `Scene` or a path to its file.
#[derive(FromPyObject)]
enum SceneArg<'py> {
    Scene(PyRef<'py, PyScene>),
    Path(PathBuf),
}

impl SceneArg<'_> {
    fn scene(&self) -> PyResult<Scene> {
        match self {
            SceneArg::Scene(s) => Ok(s.scene.clone()),
            SceneArg::Path(p) => Scene::load(p).map_err(input),
        }
    }
}

#[pymethods]
impl PyScene {
    /// Reads and validates a scene file (RON).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyScene> {
        Ok(PyScene {
            scene: Scene::load(&path).map_err(input)?,
        })
    }

    #[getter]
    fn name(&self) -> &str {
        &self.scene.name
    }

    #[getter]
    fn file(&self) -> PathBuf {
        self.scene.file.clone()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.scene.seed
    }

    /// The markers: `{"id": …, "start": (i, j, k)}`, indexed as plans name
    /// them.
    #[getter]
    fn markers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items = self
            .scene
            .markers
            .iter()
            .map(|m| {
                let d = PyDict::new(py);
                d.set_item("id", m.id)?;
                d.set_item("start", (m.start[0], m.start[1], m.start[2]))?;
                Ok(d)
            })
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    /// The structure's slots (i, j, k), by layer, then j, then i.
    #[getter]
    fn slots(&self) -> Vec<(i32, i32, i32)> {
        self.scene
            .slots
            .iter()
            .map(|s| (s[0], s[1], s[2]))
            .collect()
    }

    /// Blocks standing in the world at the start (the scene's `supply`),
    /// ordered as the slots are.
    #[getter]
    fn supply(&self) -> Vec<(i32, i32, i32)> {
        self.scene
            .supply
            .iter()
            .map(|s| (s[0], s[1], s[2]))
            .collect()
    }

    #[getter]
    fn family(&self) -> &'static str {
        self.scene.family.name()
    }

    /// Side of the markers between the outer corners of the border, m.
    #[getter]
    fn marker_size(&self) -> f64 {
        self.scene.marker_size
    }

    /// The certainty C* every step must keep, and its acceptance α (m).
    #[getter]
    fn certainty(&self) -> f64 {
        self.scene.certainty
    }

    #[getter]
    fn acceptance(&self) -> f64 {
        self.scene.acceptance
    }

    #[getter]
    fn cluster_radius(&self) -> f64 {
        self.scene.cluster_radius
    }

    /// The vehicle's working height over the markers, m.
    #[getter]
    fn altitude(&self) -> f64 {
        self.scene.altitude
    }

    /// Seconds of station keeping for a hover scene, else None.
    #[getter]
    fn hover(&self) -> Option<f64> {
        self.scene.hover
    }

    /// The grid: pitch (m between cells) and layer height (m).
    #[getter]
    fn grid(&self) -> (f64, f64) {
        (self.scene.grid.pitch, self.scene.grid.layer)
    }

    /// Physics steps a second.
    #[getter]
    fn physics_rate(&self) -> f64 {
        self.scene.physics_rate
    }

    /// The camera: Kannala–Brandt intrinsics (fx, fy, cx, cy, skew, k,
    /// width, height, max_theta).
    #[getter]
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        ser(py, &self.scene.camera)
    }

    /// The scene's noise model.
    #[getter]
    fn noise_model(&self) -> PyNoiseModel {
        PyNoiseModel {
            model: self.scene.noise.clone(),
        }
    }

    /// Faults a mission of the scene is put through, as the command line
    /// spells them.
    #[getter]
    fn faults(&self) -> Vec<String> {
        self.scene.faults.iter().map(|f| f.to_string()).collect()
    }

    /// Where marker `index`'s face (its centre) is at the start, world
    /// frame, m.
    fn marker_face<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyAny>> {
        let m = self.scene.markers.get(index).ok_or_else(|| {
            bad(
                "index",
                index,
                &format!("the scene has {} markers", self.scene.markers.len()),
            )
        })?;
        vec3(py, &self.scene.marker_face(&m.start))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene({:?}: {} slots, {} markers)",
            self.scene.name,
            self.scene.slots.len(),
            self.scene.markers.len()
        )
    }
}

/// A plan: MOVEMARKER and PLACEBLOCK actions with the planner's summary.
#[pyclass(name = "Plan", module = "tidemark._tidemark", frozen)]
#[derive(Clone)]
struct PyPlan {
    plan: Plan,
}

#[pymethods]
impl PyPlan {
    /// Reads a plan file (JSON), checked against `scene` for every marker
    /// and slot it names.
    #[staticmethod]
    fn load(path: PathBuf, scene: SceneArg<'_>) -> PyResult<PyPlan> {
        let scene = scene.scene()?;
        Ok(PyPlan {
            plan: Plan::load(&path, &scene).map_err(input)?,
        })
    }

    /// The actions, each a dict tagged by `kind` (`place_block`,
    /// `move_marker`).
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        ser(py, &self.plan.actions)
    }

    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        ser(py, &self.plan.summary)
    }

    /// The plan file's JSON, as `tidemark plan --out` writes it.
    fn to_json(&self) -> String {
        self.plan.to_json()
    }

    /// Writes the plan file (whole or not at all).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        tidemark::io::write_atomic(&path, self.plan.to_json().as_bytes()).map_err(input)
    }

    fn __len__(&self) -> usize {
        self.plan.actions.len()
    }

    fn __repr__(&self) -> String {
        format!("Plan({} actions)", self.plan.actions.len())
    }
}

/// A plan given as a `Plan` or a path to its file.
#[derive(FromPyObject)]
enum PlanArg<'py> {
    Plan(PyRef<'py, PyPlan>),
    Path(PathBuf),
}

impl PlanArg<'_> {
    fn plan(&self, scene: &Scene) -> PyResult<Plan> {
        match self {
            PlanArg::Plan(p) => Ok(p.plan.clone()),
            PlanArg::Path(path) => Plan::load(path, scene).map_err(input),
        }
    }
}

/// Plans the scene's structure (Algorithm 3) with clusters of `radius` m
/// (default the scene's).
#[pyfunction]
#[pyo3(signature = (scene, radius=None))]
fn plan(py: Python<'_>, scene: SceneArg<'_>, radius: Option<f64>) -> PyResult<PyPlan> {
    let scene = scene.scene()?;
    let radius = radius.unwrap_or(scene.cluster_radius);
    let plan = py
        .detach(|| {
            tidemark::planning::check_start(&scene)?;
            tidemark::planning::plan(&scene, radius)
        })
        .map_err(input)?;
    Ok(PyPlan { plan })
}

/// Replays a plan on the scene, as `tidemark check --json` prints it: the
/// certainty step by step (`step_checks`), the probability of success, the
/// worst step and the problems, and where the scene leaves the markers'
/// detection to the default, the detector's own field (`detector`); where
/// it counts them at the working altitude, the steps counted with the jaws
/// at the load too (`grasp`).
#[pyfunction]
fn check<'py>(
    py: Python<'py>,
    scene: SceneArg<'_>,
    plan: PlanArg<'_>,
) -> PyResult<Bound<'py, PyAny>> {
    let scene = scene.scene()?;
    let plan = plan.plan(&scene)?;
    let (check, recounts) = py.detach(|| tidemark::planning::check_with_detector(&scene, &plan));
    ser(py, &check.summary(&scene, None, true).with(recounts))
}

// ---------------------------------------------------------------------------
// Missions.

fn source_kind(text: &str) -> PyResult<SourceKind> {
    SourceKind::parse(text).ok_or_else(|| {
        bad(
            "localization",
            text,
            "must be rendered, projected or oracle",
        )
    })
}

fn remap_at(text: &str) -> PyResult<RemapAt> {
    match text {
        "auto" => Ok(RemapAt::Auto),
        "device" => Ok(RemapAt::Device),
        "host" => Ok(RemapAt::Host),
        _ => Err(bad("remap", text, "must be auto, device or host")),
    }
}

fn size_arg(size: Option<(u32, u32)>) -> PyResult<Option<(u32, u32)>> {
    match size {
        Some((w, h)) if w == 0 || h == 0 => Err(bad(
            "size",
            format!("{w}x{h}"),
            "a frame needs at least one pixel each way",
        )),
        s => Ok(s),
    }
}

/// A mission in the twin, stepped from Python.
#[pyclass(name = "Mission", module = "tidemark._tidemark", frozen)]
struct PyMission {
    mission: Mutex<tidemark::mission::Mission>,
}

/// What `step` brings back from the core.
struct Stepped {
    tick: Tick,
    events: Vec<tidemark::mission::Event>,
    image: Option<Frame>,
    finished: bool,
}

#[pymethods]
impl PyMission {
    #[new]
    #[pyo3(signature = (
        scene, plan=None, *, localization="rendered", control_noise="realistic", seed=None,
        manual=false, time_limit=None, camera_rate=None, camera_latency=None, size=None,
        face_size=None, remap="auto", faults=Vec::new(), gate=true,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scene: SceneArg<'_>,
        plan: Option<PlanArg<'_>>,
        localization: &str,
        control_noise: &str,
        seed: Option<u64>,
        manual: bool,
        time_limit: Option<f64>,
        camera_rate: Option<f64>,
        camera_latency: Option<f64>,
        size: Option<(u32, u32)>,
        face_size: Option<u32>,
        remap: &str,
        faults: Vec<String>,
        gate: bool,
    ) -> PyResult<PyMission> {
        let scene = scene.scene()?;
        let noise = ControlNoise::parse(control_noise).map_err(input)?;
        let mut config = MissionConfig::new(
            source_kind(localization)?,
            noise,
            seed.unwrap_or(scene.seed),
        );
        if manual {
            config.driver = Driver::Manual;
        }
        config.time_limit = time_limit;
        if let Some(r) = camera_rate {
            config.camera_rate = r;
        }
        config.camera_latency = camera_latency;
        config.frame_size = size_arg(size)?;
        config.face_size = face_size;
        config.remap = remap_at(remap)?;
        config.faults = faults
            .iter()
            .map(|f| Fault::parse(f))
            .collect::<Result<_, _>>()
            .map_err(input)?;
        config.responses.gate = gate;
        let plan = match (&plan, scene.hover) {
            (Some(p), None) => Some(p.plan(&scene)?),
            _ => None,
        };
        if plan.is_none() && scene.hover.is_none() && !manual {
            tidemark::planning::check_start(&scene).map_err(input)?;
        }
        let mission = py
            .detach(|| tidemark::mission::Mission::new(&scene, plan.as_ref(), &config))
            .map_err(mission_error)?;
        Ok(PyMission {
            mission: Mutex::new(mission),
        })
    }

    /// Advances `n` control ticks (fewer if the mission ends) and returns
    /// the last tick's sensors and state as a dict; `events` holds every
    /// event of the `n` ticks, `camera` the last frame whose fix arrived
    /// in them (a uint8 array H×W; None without one or without a rendered
    /// source).
    #[pyo3(signature = (n=1))]
    fn step<'py>(&self, py: Python<'py>, n: u64) -> PyResult<Bound<'py, PyDict>> {
        if n == 0 {
            return Err(bad("n", 0, "must be at least 1"));
        }
        let stepped = py
            .detach(|| -> Result<PyResult<Stepped>, MissionError> {
                let mut m = match locked(&self.mission) {
                    Ok(m) => m,
                    Err(e) => return Ok(Err(e)),
                };
                let mut events = Vec::new();
                let mut fixed = false;
                let mut tick = m.step()?;
                events.append(&mut tick.events);
                fixed |= tick.fixed.is_some();
                for _ in 1..n {
                    if m.finished() {
                        break;
                    }
                    tick = m.step()?;
                    events.append(&mut tick.events);
                    fixed |= tick.fixed.is_some();
                }
                let image = if fixed { m.frame().cloned() } else { None };
                Ok(Ok(Stepped {
                    tick,
                    events,
                    image,
                    finished: m.finished(),
                }))
            })
            .map_err(mission_error)??;
        tick_dict(py, &stepped)
    }

    /// Runs to the end and returns the report (as `tidemark run --report`
    /// writes it).
    fn run<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let report = py
            .detach(|| -> Result<PyResult<_>, MissionError> {
                let mut m = match locked(&self.mission) {
                    Ok(m) => m,
                    Err(e) => return Ok(Err(e)),
                };
                Ok(Ok(m.run()?))
            })
            .map_err(mission_error)??;
        ser(py, &report)
    }

    /// The report of what the mission did so far (all of it once finished).
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let report = py.detach(|| locked(&self.mission).map(|m| m.report()))?;
        ser(py, &report)
    }

    /// The report's JSON, byte for byte what `tidemark run --report` writes.
    fn report_json(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| locked(&self.mission).map(|m| m.report().to_json()))
    }

    /// Commands a manual mission (`manual=True`) from the next control tick
    /// on, until the next `act`: a body-frame `wrench` (force x, y, z in N,
    /// torque x, y, z in N·m), or a world-frame `setpoint` (the vehicle's
    /// centre, m) or `velocity` (m/s) for the built-in controller, with
    /// `yaw` (rad).
    #[pyo3(signature = (*, wrench=None, setpoint=None, velocity=None, yaw=0.0))]
    fn act(
        &self,
        wrench: Option<Vec<f64>>,
        setpoint: Option<Vec<f64>>,
        velocity: Option<Vec<f64>>,
        yaw: f64,
    ) -> PyResult<()> {
        let command = match (wrench, setpoint, velocity) {
            (Some(w), None, None) => {
                Command::Wrench(nalgebra::Vector6::from(vector::<6>("wrench", w)?))
            }
            (None, Some(p), None) => Command::Setpoint {
                position: vector::<3>("setpoint", p)?.into(),
                yaw,
            },
            (None, None, Some(v)) => Command::Velocity {
                velocity: vector::<3>("velocity", v)?.into(),
                yaw,
            },
            _ => {
                return Err(bad(
                    "act",
                    "",
                    "give exactly one of wrench, setpoint or velocity",
                ));
            }
        };
        locked(&self.mission)?.command(command).map_err(input)
    }

    /// Simulated seconds so far.
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(locked(&self.mission)?.time())
    }

    #[getter]
    fn finished(&self) -> PyResult<bool> {
        Ok(locked(&self.mission)?.finished())
    }

    /// The plan's actions being carried out, and how many are done.
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let actions = locked(&self.mission)?.actions().to_vec();
        ser(py, &actions)
    }

    #[getter]
    fn actions_finished(&self) -> PyResult<usize> {
        Ok(locked(&self.mission)?.actions_finished())
    }

    /// The camera the frames come from (scaled to the frame size).
    #[getter]
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let camera = locked(&self.mission)?.camera().clone();
        ser(py, &camera)
    }

    #[getter]
    fn scene(&self) -> PyResult<PyScene> {
        Ok(PyScene {
            scene: locked(&self.mission)?.scene().clone(),
        })
    }
}

fn pose_dict<'py>(py: Python<'py>, p: &tidemark::mission::Pose) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("position", vec3(py, &p.position)?)?;
    d.set_item("quaternion", quat(py, &p.attitude)?)?;
    d.set_item("velocity", vec3(py, &p.velocity)?)?;
    Ok(d)
}

fn tick_dict<'py>(py: Python<'py>, s: &Stepped) -> PyResult<Bound<'py, PyDict>> {
    let t = &s.tick;
    let d = PyDict::new(py);
    d.set_item("time", t.time)?;
    d.set_item("frame", t.exposed)?;
    d.set_item("fixed", t.fixed)?;
    match &s.image {
        Some(f) => d.set_item("camera", image(py, f)?)?,
        None => d.set_item("camera", py.None())?,
    }
    d.set_item("depth", t.depth)?;
    d.set_item("attitude", quat(py, &t.attitude)?)?;
    match &t.estimate {
        Some(e) => {
            let est = PyDict::new(py);
            est.set_item("time", e.time)?;
            est.set_item("position", vec3(py, &e.position)?)?;
            est.set_item("covariance", mat3(py, &e.covariance)?)?;
            est.set_item("certainty", e.certainty)?;
            est.set_item("markers", e.markers.clone())?;
            d.set_item("estimate", est)?;
        }
        None => d.set_item("estimate", py.None())?,
    }
    d.set_item("truth", pose_dict(py, &t.truth)?)?;
    d.set_item("belief", pose_dict(py, &t.belief)?)?;
    d.set_item("action", t.action)?;
    d.set_item("phase", ser(py, &t.phase)?)?;
    d.set_item("markers_in_view", t.markers_in_view)?;
    d.set_item("events", ser(py, &s.events)?)?;
    d.set_item("finished", s.finished)?;
    Ok(d)
}

// ---------------------------------------------------------------------------
// Frames and markers.

/// Footage of a scene's survey flight: an iterator of (image, sidecar).
#[pyclass(name = "Footage", module = "tidemark._tidemark", frozen)]
struct PyFootage {
    footage: Mutex<Footage>,
}

#[pymethods]
impl PyFootage {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<(Bound<'py, PyAny>, Bound<'py, PyAny>)>> {
        let shot = py.detach(|| locked(&self.footage).map(|mut f| f.next()))?;
        match shot {
            None => Ok(None),
            Some(Err(e)) => Err(render(e)),
            Some(Ok((frame, truth))) => Ok(Some((image(py, &frame)?, ser(py, &truth)?))),
        }
    }

    fn __len__(&self) -> PyResult<usize> {
        Ok(locked(&self.footage)?.len() as usize)
    }

    /// The device the frames are rendered on.
    #[getter]
    fn device(&self) -> PyResult<String> {
        Ok(locked(&self.footage)?.renderer().gpu().describe())
    }
}

/// Renders `frames` frames of the scene's survey flight, as `tidemark
/// render` does (the same options, the same pixels).
#[pyfunction(name = "render")]
#[pyo3(signature = (
    scene, frames=14, *, fps=14.0, size=None, seed=None, rgb=false, noise=true, caustics=None,
    samples=4, placed=0, remap="auto", face_size=None,
))]
#[allow(clippy::too_many_arguments)]
fn render_frames(
    py: Python<'_>,
    scene: SceneArg<'_>,
    frames: u64,
    fps: f64,
    size: Option<(u32, u32)>,
    seed: Option<u64>,
    rgb: bool,
    noise: bool,
    caustics: Option<f64>,
    samples: u32,
    placed: usize,
    remap: &str,
    face_size: Option<u32>,
) -> PyResult<PyFootage> {
    let scene = scene.scene()?;
    let options = FootageOptions {
        frames,
        fps,
        size,
        seed,
        rgb,
        noise,
        caustics,
        samples,
        placed,
        remap: remap_at(remap)?,
        face_size,
    };
    options.check().map_err(input)?;
    let footage = py
        .detach(|| Footage::new(&scene, &options, Gpu::new()?))
        .map_err(render)?;
    Ok(PyFootage {
        footage: Mutex::new(footage),
    })
}

/// A camera given as a `Scene` (its camera), a calibration file, or None
/// (the bundled Blackfly S with the Senko fisheye, calibrated under water).
#[derive(FromPyObject)]
enum CameraArg<'py> {
    Scene(PyRef<'py, PyScene>),
    Path(PathBuf),
}

fn family_arg(name: &str) -> PyResult<Family> {
    Family::ALL
        .into_iter()
        .find(|f| f.name() == name)
        .ok_or_else(|| {
            let names: Vec<_> = Family::ALL.iter().map(|f| f.name()).collect();
            bad("family", name, &format!("must be {}", names.join(" or ")))
        })
}

/// Finds markers in a mono (H×W) or colour (H×W×3) uint8 image: ids,
/// corners, camera-frame positions and predicted covariances, as `tidemark
/// detect --json` prints them.
#[pyfunction]
#[pyo3(signature = (image, camera=None, family="aruco-original", marker_size=0.1143))]
fn detect<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: Option<CameraArg<'_>>,
    family: &str,
    marker_size: f64,
) -> PyResult<Bound<'py, PyAny>> {
    if !(marker_size.is_finite() && marker_size > 0.0) {
        return Err(bad("marker_size", marker_size, "must be positive"));
    }
    let family = family_arg(family)?;
    let camera: KannalaBrandt = match &camera {
        None => default_camera(),
        Some(CameraArg::Scene(s)) => s.scene.camera.clone(),
        Some(CameraArg::Path(p)) => load_camera(p).map_err(input)?,
    };
    let np = numpy(py)?;
    let a = np.ascontiguousarray.bind(py).call1((image, "uint8"))?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    let (h, w, channels) = match shape[..] {
        [h, w] => (h, w, 1),
        [h, w, c @ (1 | 3)] => (h, w, c),
        _ => {
            return Err(bad(
                "image",
                format!("shape {shape:?}"),
                "must be H×W (mono) or H×W×3 (colour)",
            ));
        }
    };
    if (w as u32, h as u32) != (camera.width, camera.height) {
        return Err(bad(
            "image",
            format!("{w}x{h}"),
            &format!(
                "the camera is calibrated for {}x{}",
                camera.width, camera.height
            ),
        ));
    }
    let bytes: Vec<u8> = a.call_method0("tobytes")?.extract()?;
    let found = py.detach(|| {
        let mono = if channels == 3 {
            let rgb = image::RgbImage::from_raw(w as u32, h as u32, bytes)
                .expect("the buffer matches its shape");
            image::DynamicImage::ImageRgb8(rgb).to_luma8().into_raw()
        } else {
            bytes
        };
        let gray = Gray {
            width: w as u32,
            height: h as u32,
            pixels: &mono,
        };
        let detector = Detector::new(Dictionary::of(family), DetectorConfig::default());
        detect_markers(
            &detector,
            &gray,
            &camera,
            marker_size,
            &NoiseModel::default_model(),
        )
    });
    ser(py, &found)
}

// ---------------------------------------------------------------------------
// The noise model.

/// The paper's noise model: a marker reading's covariance at a position in
/// the camera frame.
#[pyclass(name = "NoiseModel", module = "tidemark._tidemark", frozen)]
#[derive(Clone)]
struct PyNoiseModel {
    model: NoiseModel,
}

#[pymethods]
impl PyNoiseModel {
    /// Reads a noise model file (JSON, as `tidemark noise calibrate` writes).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyNoiseModel> {
        Ok(PyNoiseModel {
            model: NoiseModel::load(&path).map_err(input)?,
        })
    }

    /// The bundled model, calibrated for the bundled camera.
    #[staticmethod]
    fn default() -> PyNoiseModel {
        PyNoiseModel {
            model: NoiseModel::default_model(),
        }
    }

    /// Σ (3×3, m²) of a reading of a marker at `position` (camera frame,
    /// m); None outside the calibrated field.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        position: Vec<f64>,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        let r: Vector3<f64> = vector::<3>("position", position)?.into();
        self.model.predict(&r).map(|s| mat3(py, &s)).transpose()
    }

    /// Whether `position` (camera frame, m) lies in the calibrated field.
    fn in_field(&self, position: Vec<f64>) -> PyResult<bool> {
        let r: Vector3<f64> = vector::<3>("position", position)?.into();
        Ok(self.model.in_field(&r))
    }

    /// The side of the markers it was calibrated for, m.
    #[getter]
    fn marker_size(&self) -> f64 {
        self.model.marker_size
    }

    fn to_json(&self) -> String {
        self.model.to_json()
    }
}

/// C* (Eq. 1) of covariance `sigma` (3×3, m²) at acceptance `alpha` (m):
/// erf(α / (√λ* √2))³, λ* its largest eigenvalue — the paper's bound on the
/// probability that the position lies within α of the estimate.
#[pyfunction]
fn certainty(sigma: Vec<Vec<f64>>, alpha: f64) -> PyResult<f64> {
    if sigma.len() != 3 || sigma.iter().any(|r| r.len() != 3) {
        return Err(bad("sigma", format!("{sigma:?}"), "must be 3×3"));
    }
    if sigma.iter().flatten().any(|v| !v.is_finite()) {
        return Err(bad("sigma", format!("{sigma:?}"), "must be finite"));
    }
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(bad("alpha", alpha, "must be positive"));
    }
    let m = Matrix3::from_fn(|i, j| sigma[i][j]);
    Ok(tidemark::uncertainty::certainty(&m, alpha))
}

#[pymodule]
fn _tidemark(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("TidemarkError", py.get_type::<TidemarkError>())?;
    m.add("DeviceError", py.get_type::<DeviceError>())?;
    m.add_class::<PyScene>()?;
    m.add_class::<PyPlan>()?;
    m.add_class::<PyMission>()?;
    m.add_class::<PyFootage>()?;
    m.add_class::<PyNoiseModel>()?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(render_frames, m)?)?;
    m.add_function(wrap_pyfunction!(detect, m)?)?;
    m.add_function(wrap_pyfunction!(certainty, m)?)?;
    Ok(())
}

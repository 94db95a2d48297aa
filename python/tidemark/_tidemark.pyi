"""Type stubs of the extension module `tidemark._tidemark` (python/src/lib.rs)."""

from os import PathLike
from pathlib import Path
from typing import Any, Iterator, Literal, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

StrPath = Union[str, PathLike[str]]
Vector = npt.NDArray[np.float64]
Image = npt.NDArray[np.uint8]

class TidemarkError(ValueError):
    """Bad input: a malformed or impossible file, a value out of range. The
    message is the one the command line prints, naming the file and field."""

class DeviceError(RuntimeError):
    """The renderer's device is missing or failed (no Vulkan adapter, a lost
    device, a failed readback)."""

class Scene:
    """A validated scene; its fields are read-only attributes."""

    @staticmethod
    def load(path: StrPath) -> "Scene":
        """Reads and validates a scene file (RON)."""
    @property
    def name(self) -> str: ...
    @property
    def file(self) -> Path: ...
    @property
    def seed(self) -> int: ...
    @property
    def markers(self) -> list[dict[str, Any]]:
        """`{"id": …, "start": (i, j, k)}`, indexed as plans name them."""
    @property
    def slots(self) -> list[Tuple[int, int, int]]:
        """The structure's slots, by layer, then j, then i."""
    @property
    def supply(self) -> list[Tuple[int, int, int]]:
        """Blocks standing in the world at the start, ordered as the slots."""
    @property
    def family(self) -> str: ...
    @property
    def marker_size(self) -> float: ...
    @property
    def certainty(self) -> float:
        """The C* every step must keep."""
    @property
    def acceptance(self) -> float:
        """The acceptance α of C*, m."""
    @property
    def cluster_radius(self) -> float: ...
    @property
    def altitude(self) -> float: ...
    @property
    def hover(self) -> Optional[float]: ...
    @property
    def grid(self) -> Tuple[float, float]:
        """(pitch, layer height), m."""
    @property
    def physics_rate(self) -> float: ...
    @property
    def camera(self) -> dict[str, Any]:
        """Kannala–Brandt intrinsics: fx, fy, cx, cy, skew, k, width, height,
        max_theta."""
    @property
    def noise_model(self) -> "NoiseModel": ...
    @property
    def faults(self) -> list[str]: ...
    def marker_face(self, index: int) -> Vector:
        """Where marker `index`'s face centre is at the start (world, m)."""

SceneLike = Union[Scene, StrPath]

class Plan:
    """MOVEMARKER, PLACEBLOCK and MOVEBLOCK actions with the planner's
    summary."""

    @staticmethod
    def load(path: StrPath, scene: SceneLike) -> "Plan": ...
    @property
    def actions(self) -> list[dict[str, Any]]:
        """Each tagged by `kind`: `place_block` (slot), `move_marker`
        (marker, from, to) or `move_block` (from, to)."""
    @property
    def summary(self) -> dict[str, Any]: ...
    def to_json(self) -> str:
        """The plan file, as `tidemark plan --out` writes it."""
    def save(self, path: StrPath) -> None: ...
    def __len__(self) -> int: ...

PlanLike = Union[Plan, StrPath]

def plan(scene: SceneLike, radius: Optional[float] = None) -> Plan:
    """Plans the structure (Algorithm 3), clusters of `radius` m (default
    the scene's)."""

def check(scene: SceneLike, plan: PlanLike) -> dict[str, Any]:
    """The plan replayed, as `tidemark check --json` prints it; every step
    under `step_checks`."""

class Pose(TypedDict):
    position: Vector
    quaternion: Vector
    velocity: Vector

class Estimate(TypedDict):
    time: float
    position: Vector
    covariance: Vector
    certainty: float
    markers: list[int]

class State(TypedDict):
    time: float
    frame: Optional[int]
    fixed: Optional[int]
    camera: Optional[Image]
    depth: float
    attitude: Vector
    estimate: Optional[Estimate]
    truth: Pose
    belief: Pose
    action: Optional[int]
    phase: str
    markers_in_view: int
    events: list[dict[str, Any]]
    finished: bool

class Mission:
    """A mission in the twin, stepped from Python."""

    def __init__(
        self,
        scene: SceneLike,
        plan: Optional[PlanLike] = None,
        *,
        localization: Literal["rendered", "projected", "oracle"] = "rendered",
        control_noise: str = "realistic",
        seed: Optional[int] = None,
        manual: bool = False,
        time_limit: Optional[float] = None,
        camera_rate: Optional[float] = None,
        camera_latency: Optional[float] = None,
        size: Optional[Tuple[int, int]] = None,
        face_size: Optional[int] = None,
        remap: Literal["auto", "device", "host"] = "auto",
        faults: Sequence[str] = (),
        gate: bool = True,
    ) -> None: ...
    def step(self, n: int = 1) -> State:
        """Advances `n` control ticks (0.03 s each); the last tick's state,
        every event of the `n`."""
    def run(self) -> dict[str, Any]:
        """Runs to the end; the report."""
    def report(self) -> dict[str, Any]: ...
    def report_json(self) -> str:
        """The report as `tidemark run --report` writes it."""
    def act(
        self,
        *,
        wrench: Optional[Sequence[float]] = None,
        setpoint: Optional[Sequence[float]] = None,
        velocity: Optional[Sequence[float]] = None,
        yaw: float = 0.0,
    ) -> None:
        """Commands a manual mission until the next `act`."""
    @property
    def time(self) -> float: ...
    @property
    def finished(self) -> bool: ...
    @property
    def actions(self) -> list[dict[str, Any]]: ...
    @property
    def actions_finished(self) -> int: ...
    @property
    def camera(self) -> dict[str, Any]: ...
    @property
    def scene(self) -> Scene: ...

class Footage(Iterator[Tuple[Image, dict[str, Any]]]):
    """A scene's survey flight, frame by frame: (image, sidecar)."""

    def __iter__(self) -> "Footage": ...
    def __next__(self) -> Tuple[Image, dict[str, Any]]: ...
    def __len__(self) -> int: ...
    @property
    def device(self) -> str: ...

def render(
    scene: SceneLike,
    frames: int = 14,
    *,
    fps: float = 14.0,
    size: Optional[Tuple[int, int]] = None,
    seed: Optional[int] = None,
    rgb: bool = False,
    noise: bool = True,
    caustics: Optional[float] = None,
    samples: int = 4,
    placed: int = 0,
    remap: Literal["auto", "device", "host"] = "auto",
    face_size: Optional[int] = None,
) -> Footage:
    """Frames of the survey flight, as `tidemark render` writes them."""

def detect(
    image: npt.ArrayLike,
    camera: Optional[Union[Scene, StrPath]] = None,
    family: Literal["aruco-original", "apriltag-36h11"] = "aruco-original",
    marker_size: float = 0.1143,
) -> list[dict[str, Any]]:
    """Markers in a mono or colour uint8 image, as `tidemark detect --json`
    prints them."""

class NoiseModel:
    """The paper's noise model."""

    @staticmethod
    def load(path: StrPath) -> "NoiseModel": ...
    @staticmethod
    def default() -> "NoiseModel": ...
    def predict(self, position: Sequence[float]) -> Optional[Vector]:
        """Σ (3×3, m²) at `position` (camera frame, m); None outside the
        calibrated field."""
    def in_field(self, position: Sequence[float]) -> bool: ...
    @property
    def marker_size(self) -> float: ...
    def to_json(self) -> str: ...

def certainty(sigma: Union[Sequence[Sequence[float]], npt.ArrayLike], alpha: float) -> float:
    """Eq. 1: C*(Σ) = erf(α / (√λ* √2))³."""

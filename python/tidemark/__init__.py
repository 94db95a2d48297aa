"""tidemark from Python: the digital twin of autonomous underwater assembly.

The same Rust core as the ``tidemark`` command line, driven from Python::

    import tidemark
    scene = tidemark.Scene.load("scenes/two_hop.ron")
    mission = tidemark.Mission(scene, localization="projected", seed=2)
    while not mission.finished:
        state = mission.step(14)          # 14 control ticks
    print(mission.report()["success"])

Frames are NumPy ``uint8`` arrays, vectors and covariances ``float64``
arrays; reports, plans and sidecars are plain dicts, as the command line's
JSON files. Bad input raises :class:`TidemarkError` (a ``ValueError``) with
the message the command line prints; the interpreter lock is released while
the core runs.
"""

import os as _os
import tempfile as _tempfile

# Mesa's Vulkan drivers probe Wayland when the renderer starts, and
# libwayland complains on stderr when XDG_RUNTIME_DIR is unset (a headless
# machine); pointed at the temporary folder, the probe quietly finds no
# display. The command line does the same.
_os.environ.setdefault("XDG_RUNTIME_DIR", _tempfile.gettempdir())

from ._tidemark import (  # noqa: E402
    DeviceError,
    Footage,
    Mission,
    NoiseModel,
    Plan,
    Scene,
    TidemarkError,
    __version__,
    certainty,
    check,
    detect,
    plan,
    render,
)

__all__ = [
    "DeviceError",
    "Footage",
    "Mission",
    "NoiseModel",
    "Plan",
    "Scene",
    "TidemarkError",
    "__version__",
    "certainty",
    "check",
    "detect",
    "plan",
    "render",
]

"""A Gymnasium-style environment over :class:`tidemark.Mission`: station
keeping over a marker with body-frame wrenches, the task a learned or
hand-written low-level controller of the vehicle is judged on.

It is thin on purpose: every tick is the twin's own (physics, control
noise, the camera's fixes), and the environment only chooses what the agent
sees and how it is scored. With ``gymnasium`` installed it is a
``gymnasium.Env`` with Box spaces; without, it has the same methods.

Observation (float64, 7): the belief's position error to the target (m,
world frame), its velocity (m/s, world frame) and its yaw (rad) — what the
vehicle knows, not the truth.

Action (float64, 6): the body-frame wrench, force x, y, z (N) and torque x,
y, z (N·m), clipped to ``max_force`` and ``max_torque``.

Reward: ``-‖truth − target‖`` in metres, each step: how far the vehicle
truly is from where it should hold (the simulator's privilege; the agent
only sees the belief).

An episode is ``duration`` simulated seconds (then ``truncated``); it ends
early (``terminated``) if the vehicle strays more than ``stray`` m from the
target.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import Mission, Scene

try:  # pragma: no cover - which branch depends on the machine
    import gymnasium as _gym
    from gymnasium import spaces as _spaces

    _Base: Any = _gym.Env
except ImportError:  # pragma: no cover
    _gym = None
    _spaces = None
    _Base = object


def _yaw(q: np.ndarray) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class HoldEnv(_Base):
    """Hold the vehicle over marker ``marker`` of ``scene``, at the height
    it starts at, with wrenches."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scene: Scene | str,
        marker: int = 0,
        *,
        localization: str = "projected",
        control_noise: str = "realistic",
        duration: float = 30.0,
        ticks_per_step: int = 1,
        max_force: float = 40.0,
        max_torque: float = 5.0,
        stray: float = 1.0,
    ) -> None:
        self.scene = scene if isinstance(scene, Scene) else Scene.load(scene)
        self.marker = marker
        self.localization = localization
        self.control_noise = control_noise
        self.duration = duration
        self.ticks_per_step = ticks_per_step
        self.limits = np.array([max_force] * 3 + [max_torque] * 3)
        self.stray = stray
        self.mission: Mission | None = None
        self.state: dict | None = None
        self.target = self.scene.marker_face(marker)
        if _spaces is not None:
            self.observation_space = _spaces.Box(-np.inf, np.inf, (7,), np.float64)
            self.action_space = _spaces.Box(-self.limits, self.limits, (6,), np.float64)

    def _observe(self) -> np.ndarray:
        belief = self.state["belief"]
        return np.concatenate(
            [belief["position"] - self.target, belief["velocity"], [_yaw(belief["quaternion"])]]
        )

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A new mission (the scene's seed unless ``seed``); returns
        ``(observation, info)``, info the mission's state dict."""
        self.mission = Mission(
            self.scene,
            localization=self.localization,
            control_noise=self.control_noise,
            seed=seed,
            manual=True,
            time_limit=self.duration,
        )
        self.state = self.mission.step()
        self.target = self.scene.marker_face(self.marker)
        self.target[2] = self.state["truth"]["position"][2]
        return self._observe(), self.state

    def step(self, action):
        """Commands the wrench for ``ticks_per_step`` control ticks; returns
        ``(observation, reward, terminated, truncated, info)``."""
        if self.mission is None:
            raise RuntimeError("call reset() before step()")
        wrench = np.clip(np.asarray(action, dtype=np.float64), -self.limits, self.limits)
        self.mission.act(wrench=wrench.tolist())
        self.state = self.mission.step(self.ticks_per_step)
        distance = float(np.linalg.norm(self.state["truth"]["position"] - self.target))
        terminated = distance > self.stray
        truncated = bool(self.state["finished"]) and not terminated
        return self._observe(), -distance, terminated, truncated, self.state

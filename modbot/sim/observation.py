"""The paper's observation function O(s): what a robot's own sensors give its policy, defined once.

It removes x, y, yaw and the linear velocity from the body state (odometry's job, not the policy's), keeps roll,
pitch and the IMU's angular velocity (``modbot.sim.layout.BODY_OBS``), keeps every joint reading, adds Gaussian
sensor noise and, with one step of latency, hands out the previous control step's reading, as on the hardware. The
21×21 heightmap is the body node's extra input.

This module holds what every observer shares: the noise layout (:func:`noise_std`) and the latency
(:class:`Delay`). The policy's batched, differentiable form is ``modbot.learn.policy.observe`` (used in imagined
rollouts and by ``modbot.learn.controller``); :class:`ObservationFunction` is the flat numpy vector of the
gymnasium environment.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, Protocol, TypeVar

import numpy as np

from modbot.design.design import Design
from modbot.sim.config import NoiseConfig
from modbot.sim.layout import BODY_OBS, BODY_OBS_INDEX, DesignLayout
from modbot.terrain import HEIGHTMAP_POINTS

ORIENTATION_FIELDS = ("roll", "pitch")
JOINT_ANGLES = {"leg": 3, "wheel": 1}
"""Leading joint-angle entries of each module type's reading (the rest are joint velocities)."""
MODULE_OBS_SIZES = {"leg": 6, "wheel": 3}


class NoiseLike(Protocol):
    """Per-field observation noise (:class:`modbot.sim.config.NoiseConfig` fits): standard deviations."""

    orientation: float  # rad
    angular_velocity: float  # rad/s
    joint_angle: float  # rad
    joint_velocity: float  # rad/s
    heightmap: float  # m


def noise_std(noise: float | NoiseLike) -> tuple[dict[str, list[float]], float]:
    """-> (std of each observed entry per node type: body (5), leg (6), wheel (3); the heightmap's std).

    ``noise``: one std for every entry, or a per-field object."""
    if isinstance(noise, (int, float)):
        n = float(noise)
        return {"body": [n] * len(BODY_OBS), **{t: [n] * k for t, k in MODULE_OBS_SIZES.items()}}, n
    body = [noise.orientation if f in ORIENTATION_FIELDS else noise.angular_velocity for f in BODY_OBS]
    modules = {t: [noise.joint_angle] * JOINT_ANGLES[t] + [noise.joint_velocity] * (k - JOINT_ANGLES[t])
               for t, k in MODULE_OBS_SIZES.items()}
    return {"body": body, **modules}, float(noise.heightmap)


Reading = TypeVar("Reading")


class Delay(Generic[Reading]):
    """Sensor latency: each call records the newest reading and returns the one ``steps`` control steps older;
    until that many exist, the oldest one stands in (the first step after a reset sees the current reading)."""

    def __init__(self, steps: int = 1):
        if steps < 0:
            raise ValueError(f"latency steps must be >= 0, got {steps}")
        self.steps = steps
        self._queue: deque[Reading] = deque()

    def reset(self) -> None:
        self._queue.clear()

    def __call__(self, reading: Reading) -> Reading:
        self._queue.append(reading)
        while len(self._queue) > self.steps + 1:
            self._queue.popleft()
        return self._queue[0]


def observation_size(design: Design) -> int:
    layout = DesignLayout.of(design)
    module_size = sum(s.stop - s.start for s in layout.state_slices[1:])
    return len(BODY_OBS_INDEX) + module_size + HEIGHTMAP_POINTS**2


class ObservationFunction:
    """One design's observation as a flat numpy vector: body (5), each module's reading in port order, then the
    21 × 21 heightmap; with sensor noise and ``latency_steps`` of latency."""

    def __init__(self, design: Design, noise: NoiseConfig | None = None, latency_steps: int = 1,
                 seed: int | None = None):
        self.layout = DesignLayout.of(design)
        self.noise = noise or NoiseConfig.off()
        self.delay: Delay[tuple[np.ndarray, np.ndarray]] = Delay(latency_steps)
        self.rng = np.random.default_rng(seed)
        per_type, self._heightmap_std = noise_std(self.noise)
        self._body_std = np.array(per_type["body"])
        self._module_std = [np.array(per_type[node.type]) for node in self.layout.design.modules]

    def reset(self, seed: int | None = None) -> None:
        self.delay.reset()
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def __call__(self, state: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
        """Record the newest reading and return the flat observation the policy sees now."""
        state, heightmap = self.delay((state, heightmap))
        rng = self.rng
        body = state[list(BODY_OBS_INDEX)] + rng.normal(0, 1, len(BODY_OBS_INDEX)) * self._body_std
        modules = [state[sl] + rng.normal(0, 1, sl.stop - sl.start) * std
                   for sl, std in zip(self.layout.state_slices[1:], self._module_std)]
        hm = heightmap + rng.normal(0, self._heightmap_std, heightmap.shape) if self._heightmap_std else heightmap
        return np.concatenate([body, *modules, hm.ravel()])

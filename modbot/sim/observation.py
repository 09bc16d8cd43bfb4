"""The paper's observation function O(s): what a robot's own sensors give its policy.

It removes x, y, yaw and the linear velocity from the body state (odometry's job, not the policy's), keeps
roll, pitch and the IMU's angular velocity, keeps every joint reading, adds Gaussian sensor noise and, with
``latency_steps=1``, hands out the previous control step's reading, as on the hardware. The 21×21 heightmap is the
body node's extra input.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from modbot.design.design import Design
from modbot.sim.config import NoiseConfig
from modbot.sim.layout import BODY_OBS_INDEX, BODY_STATE, DesignLayout
from modbot.terrain import HEIGHTMAP_POINTS

ORIENTATION = {BODY_STATE.index("roll"), BODY_STATE.index("pitch")}


@dataclass
class Observation:
    body: np.ndarray  # (5,) roll, pitch, wx, wy, wz
    modules: list[np.ndarray]  # per module in port order: its state (leg 6, wheel 3)
    heightmap: np.ndarray  # (21, 21), terrain height minus body z, m

    def flat(self) -> np.ndarray:
        return np.concatenate([self.body, *self.modules, self.heightmap.ravel()])


def observation_size(design: Design) -> int:
    layout = DesignLayout.of(design)
    module_size = sum(s.stop - s.start for s in layout.state_slices[1:])
    return len(BODY_OBS_INDEX) + module_size + HEIGHTMAP_POINTS**2


class ObservationFunction:
    def __init__(self, design: Design, noise: NoiseConfig | None = None, latency_steps: int = 1,
                 seed: int | None = None):
        self.layout = DesignLayout.of(design)
        self.noise = noise or NoiseConfig.off()
        self.latency_steps = latency_steps
        self.rng = np.random.default_rng(seed)
        self._queue: deque[tuple[np.ndarray, np.ndarray]] = deque()
        body_std = [self.noise.orientation if i in ORIENTATION else self.noise.angular_velocity
                    for i in BODY_OBS_INDEX]
        self._body_std = np.array(body_std)
        self._module_std = []
        for node, sl in zip(self.layout.design.modules, self.layout.state_slices[1:]):
            n = sl.stop - sl.start
            n_angles = 3 if node.type == "leg" else 1
            self._module_std.append(np.array([self.noise.joint_angle] * n_angles
                                             + [self.noise.joint_velocity] * (n - n_angles)))

    def reset(self, seed: int | None = None) -> None:
        self._queue.clear()
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def __call__(self, state: np.ndarray, heightmap: np.ndarray) -> Observation:
        """Record the newest reading and return the one the policy sees now (``latency_steps`` old)."""
        self._queue.append((state, heightmap))
        while len(self._queue) > self.latency_steps + 1:
            self._queue.popleft()
        state, heightmap = self._queue[0]  # before the queue fills, the oldest reading stands in
        rng = self.rng
        body = state[list(BODY_OBS_INDEX)] + rng.normal(0, 1, len(BODY_OBS_INDEX)) * self._body_std
        modules = [state[sl] + rng.normal(0, 1, sl.stop - sl.start) * std
                   for sl, std in zip(self.layout.state_slices[1:], self._module_std)]
        hm = heightmap + rng.normal(0, self.noise.heightmap, heightmap.shape) if self.noise.heightmap else heightmap
        return Observation(body=body, modules=modules, heightmap=hm)

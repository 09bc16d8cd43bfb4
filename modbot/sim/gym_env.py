"""A ``gymnasium.Env`` for one design on one terrain, so standard RL libraries can train on modbot robots.

Observation: the observation function's flat vector (body roll, pitch, angular velocity; every module's joint
readings; the 21×21 heightmap), with optional sensor noise and one-step latency. Action: joint-velocity targets as
fractions of each joint's max speed. Reward: forward (+x) progress of the body during the step, m. An episode
terminates when the robot flips and is truncated after ``max_steps``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from modbot.design.design import Design
from modbot.sim.config import NoiseConfig, SimConfig
from modbot.sim.observation import ObservationFunction, observation_size
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


class ModbotEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, design: Design | str = "llllll", terrain: str = "flat", height_cm: float = 0.0,
                 terrain_seed: int = 0, max_steps: int = 200, noise: NoiseConfig | None = None,
                 latency_steps: int = 1, sim: SimConfig | None = None):
        self.design = design if isinstance(design, Design) else Design.from_string(design)
        self.sim = Simulator(self.design, make_terrain(terrain, height_cm, terrain_seed), sim)
        self.observe = ObservationFunction(self.design, noise or NoiseConfig.off(), latency_steps)
        self.max_steps = max_steps
        n = self.design.num_joints
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (observation_size(self.design),),
                                                dtype=np.float32)
        self._state = np.zeros(0)
        self._t = 0

    def _obs(self) -> np.ndarray:
        return self.observe(self._state, self.sim.heightmap(self._state)).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**31))
        self._state = self.sim.reset(seed=episode_seed, perturb=(options or {}).get("perturb", True))
        self.observe.reset(seed=episode_seed)
        self._t = 0
        return self._obs(), {"x": float(self._state[0])}

    def step(self, action):
        x_before = self._state[0]
        self._state = self.sim.step(np.asarray(action, dtype=float))
        self._t += 1
        reward = float(self._state[0] - x_before)
        terminated = self.sim.flipped(self._state)
        truncated = self._t >= self.max_steps
        info = {"x": float(self._state[0]), "torques": self.sim.torques.copy()}
        return self._obs(), reward, terminated, truncated, info

    def close(self):
        self.sim.close()

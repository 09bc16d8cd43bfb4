"""On-policy data with time-correlated noise (Algorithm 1, on-policy acquisition, second kind).

From the simulator's start state, the policy is rolled through the learned model for the whole episode to get a
planned action sequence u_1:T; spline noise (the same kind as the initial random data) is added and the result is
played open-loop in simulation. This explores around what the policy intends, where the model must be accurate.
"""

from __future__ import annotations

import numpy as np
import torch

from modbot.control.spline import spline_noise
from modbot.design.design import Design
from modbot.learn.model.dynamics import ModularDynamics
from modbot.learn.graph import compile_batch
from modbot.learn.height_grid import TorchHeightGrid
from modbot.learn.model_env import rollout
from modbot.learn.policy import ModularPolicy
from modbot.learn.policy_file import check_design, load_policy_file
from modbot.terrain import Terrain


class PlannedNoiseController:
    name = "planned-noise"

    def __init__(self, policy: ModularPolicy, model: ModularDynamics, design: Design, terrain: Terrain,
                 steps: int, noise: float, knots: int = 10):
        self.policy, self.model, self.design = policy, model, design
        self.graph = compile_batch([design], 1)
        self.heightmap = TorchHeightGrid(terrain.grid)
        self.steps, self.noise, self.knots = steps, noise, knots
        self._rng = np.random.default_rng()
        self._plan: np.ndarray | None = None
        self._t = 0

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        torch.manual_seed(0 if seed is None else seed)
        self._plan = None
        self._t = 0

    @torch.no_grad()
    def _make_plan(self, state: np.ndarray) -> np.ndarray:
        s = self.graph.pack_state([torch.as_tensor(state, dtype=torch.float32)[None]])
        res = rollout(self.model, self.policy, self.graph, self.heightmap.sample, s, None, self.steps,
                      deterministic=True, keep_states=True)
        planned = np.stack([self.graph.unpack_action(a)[0][0].numpy() for a in res.actions])
        noise = spline_noise(self._rng, self.steps, planned.shape[1], self.knots, self.steps, self.noise)
        return np.clip(planned + noise, -1.0, 1.0)

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        if self._plan is None:
            self._plan = self._make_plan(state)
        action = self._plan[min(self._t, len(self._plan) - 1)]
        self._t += 1
        return action


def load_planned_noise_controller(path, design: Design, terrain: Terrain, steps: int,
                                  noise: float) -> PlannedNoiseController:
    data = load_policy_file(path)
    check_design(data, design, path)
    if data.get("model") is None:
        raise ValueError(f"checkpoint {path}: has no dynamics model, cannot plan actions")
    policy = ModularPolicy.from_checkpoint(data["policy"]).eval()
    model = ModularDynamics.from_checkpoint(data["model"]).eval()
    return PlannedNoiseController(policy, model, design, terrain, steps, noise)

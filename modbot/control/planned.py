"""On-policy data with time-correlated noise (Algorithm 1, on-policy acquisition, second kind).

From the simulator's start state, the policy is rolled through the learned model for the whole episode to get a
planned action sequence u_1:T; spline noise (the same kind as the initial random data) is added and the result is
played open-loop in simulation. This explores around what the policy intends, where the model must be accurate.

The plan is the deterministic rollout of ``modbot.learn.model_env.rollout`` (the policy sees the previous imagined
state, the model steps from the current one), written as a loop of the policy's compiled fast path
(:class:`~modbot.learn.controller.PolicyController`) and the model's prediction through its network's compiled
step (:meth:`~modbot.learn.networks.ModularGNN.compile_step`): it computes no rewards and no entropies, which nobody
reads here. The plan had been the most expensive part of a worker's episode; with ``batch`` episodes side by side
(``modbot.sim.rollout.run_episodes``) their plans are one batched rollout, each episode's noise still drawn from its
own seed.
"""

from __future__ import annotations

import numpy as np
import torch

from modbot.control.spline import spline_noise
from modbot.design.design import Design
from modbot.learn.model.dynamics import ModularDynamics, apply_delta, model_features
from modbot.learn.networks import ModularGNN
from modbot.learn.graph import compile_batch
from modbot.learn.controller import PolicyController
from modbot.learn.height_grid import TorchHeightGrid
from modbot.learn.model_env import sample_heightmap
from modbot.learn.policy import ModularPolicy
from modbot.learn.policy_file import build_model, build_policy, check_design, load_policy_file
from modbot.terrain import Terrain


class PlannedNoiseController:
    """A ``Controller`` (``batch=1``: ``reset(seed)``, ``act(state, heightmap)``), or with ``batch`` > 1 a
    ``BatchController`` (``reset(seeds)``, ``act(states, heightmaps)`` on ``(batch, ...)`` rows)."""

    name = "planned-noise"

    def __init__(self, policy: ModularPolicy, model: ModularDynamics, design: Design, terrain: Terrain,
                 steps: int, noise: float, knots: int = 10, batch: int | None = None):
        self.policy, self.model, self.design = policy, model, design
        self.batch = batch or 1
        self._single = batch is None
        self.graph = compile_batch([design], self.batch)
        self._policy_step = PolicyController(policy, design, batch=self.batch, deterministic=True, noise=0.0,
                                             latency=True)
        self._predict = self._model_step()
        self.heightmap = TorchHeightGrid(terrain.grid)
        self.steps, self.noise, self.knots = steps, noise, knots
        self._rngs = [np.random.default_rng() for _ in range(self.batch)]
        self._plan: np.ndarray | None = None
        self._t = 0

    def reset(self, seed: int | list[int] | None = None) -> None:
        seeds = [seed] if self._single else list(seed or [None] * self.batch)
        if len(seeds) != self.batch:
            raise ValueError(f"{self.name}: {len(seeds)} seeds for a batch of {self.batch}")
        self._rngs = [np.random.default_rng(s) for s in seeds]
        torch.manual_seed(0 if seeds[0] is None else seeds[0])
        self._plan = None
        self._t = 0

    def _model_step(self):
        """``(state, action, heightmap) -> next state``: ``model.predict`` on this design, through the network's
        compiled inference step when the model is the plain ``ModularDynamics`` (same figures to float rounding)."""
        m, graph = self.model, self.graph
        if type(m).predict is ModularDynamics.predict and type(m).forward is ModularDynamics.forward \
                and type(m.net).forward is ModularGNN.forward:
            step = m.net.compile_step(graph)

            def predict(state, action, heightmap):
                out, _ = step(m.input_norm.normalize(model_features(state, action)), heightmap, None)
                return apply_delta(state, m.output_norm.denormalize(out))
            return predict
        return lambda state, action, heightmap: m.predict(graph, state, action, heightmap)

    @torch.inference_mode()
    def _make_plan(self, states: np.ndarray) -> np.ndarray:
        """Start states ``(batch, S)`` -> the noisy plans ``(batch, steps, A)``."""
        act = self._policy_step
        act.reset()  # zero hidden vectors; its one-step latency: step t's action comes from imagined state t-1
        flat = torch.as_tensor(np.asarray(states), dtype=torch.float32).reshape(self.batch, -1)
        s = self.graph.pack_state([flat])
        hm = sample_heightmap(self.heightmap.sample, s["body"])
        planned = []
        for t in range(self.steps):
            a = act(flat, hm)
            planned.append(a.numpy())
            if t == self.steps - 1:
                break
            s = self._predict(s, self.graph.pack_action([a]), hm)
            flat = self.graph.unpack_state(s)[0]
            hm = sample_heightmap(self.heightmap.sample, s["body"])
        planned = np.stack(planned, axis=1).astype(float)
        noise = np.stack([spline_noise(rng, self.steps, planned.shape[2], self.knots, self.steps, self.noise)
                          for rng in self._rngs])
        return np.clip(planned + noise, -1.0, 1.0)

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        if self._plan is None:
            self._plan = self._make_plan(state)
        action = self._plan[:, min(self._t, self._plan.shape[1] - 1)]
        self._t += 1
        return action[0] if self._single else action


def load_planned_noise_controller(path, design: Design, terrain: Terrain, steps: int, noise: float,
                                  batch: int | None = None) -> PlannedNoiseController:
    data = load_policy_file(path)
    check_design(data, design, path)
    if data.get("model") is None:
        raise ValueError(f"checkpoint {path}: has no dynamics model, cannot plan actions")
    policy = build_policy(data["policy"], path).eval()
    model = build_model(data["model"], path).eval()
    return PlannedNoiseController(policy, model, design, terrain, steps, noise, batch=batch)

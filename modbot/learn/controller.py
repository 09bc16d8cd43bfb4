"""Closed-loop use of a trained policy on one design (simulation collection, evaluation, hardware).

``PolicyController`` keeps the policy's hidden vectors and applies the one-step latency the policy was trained
with: the action returned at step t is computed from the observation of step t-1 (at the first step after a
reset, from the current one). Inputs are one design's flat states (``modbot.sim.layout`` order) and heightmaps;
numpy arrays or tensors, with or without the batch dimension.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from modbot.design.design import Design
from modbot.learn.graph import compile_batch, compile_design
from modbot.learn.networks import HEIGHTMAP_POINTS
from modbot.learn.policy import ModularPolicy, NoiseLike, observe


class PolicyController:
    def __init__(self, policy: ModularPolicy, design: Design | str, batch: int = 1, deterministic: bool = True,
                 noise: float | NoiseLike | None = 0.0, latency: bool = True,
                 generator: torch.Generator | None = None):
        self.policy = policy
        self.design = compile_design(design).design
        self.graph = compile_batch([self.design], batch)
        self.batch = batch
        self.deterministic, self.noise, self.latency, self.generator = deterministic, noise, latency, generator
        self.reset()

    def reset(self) -> None:
        """Zero hidden vectors; forget the previous observation."""
        self.hidden = self.policy.initial_hidden(None, self.graph)
        self._previous: tuple[Tensor, Tensor] | None = None

    @torch.no_grad()
    def __call__(self, state, heightmap) -> Tensor:
        """state ``(B, S)`` or ``(S,)``, heightmap ``(B, 21, 21)`` or ``(21, 21)`` -> action ``(B, A)`` / ``(A,)``."""
        single = np.ndim(state) == 1
        s = torch.as_tensor(np.asarray(state) if not isinstance(state, Tensor) else state, dtype=torch.float32)
        h = torch.as_tensor(np.asarray(heightmap) if not isinstance(heightmap, Tensor) else heightmap,
                            dtype=torch.float32)
        s = s.reshape(self.batch, -1)
        h = h.reshape(self.batch, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
        seen_s, seen_h = (self._previous if (self.latency and self._previous is not None) else (s, h))
        self._previous = (s, h)
        was = self.policy.training
        self.policy.eval()
        try:
            obs = observe(self.graph, self.graph.pack_state([seen_s]), seen_h, self.noise, self.generator)
            action, self.hidden, _ = self.policy.act(obs, self.hidden, self.deterministic, self.generator)
        finally:
            self.policy.train(was)
        flat = self.graph.unpack_action(action)[0]
        return flat[0] if single else flat

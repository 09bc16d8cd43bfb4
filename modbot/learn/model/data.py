"""Trajectory datasets for model learning: one design, N trajectories of T steps each.

``states (N, T+1, S)`` in ``modbot.sim.layout`` order, ``actions (N, T, A)`` (fractions of max joint speed),
``heightmaps (N, T+1, 21, 21)`` (terrain height minus body z at each state's pose, m). Several chunks per design
(e.g. one per MBRL iteration, possibly with different T) are fine: give the trainer a list.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.learn.graph import compile_design
from modbot.learn.networks import HEIGHTMAP_POINTS


def _tensor(x) -> Tensor:
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    return torch.as_tensor(x, dtype=torch.float32)


@dataclass
class TrajectoryData:
    """Trajectories of one design (see the module docstring); arrays are converted to float32 tensors."""

    design: Design | str
    states: Tensor
    actions: Tensor
    heightmaps: Tensor

    def __post_init__(self) -> None:
        graph = compile_design(self.design)
        self.design = graph.design
        self.states, self.actions, self.heightmaps = (_tensor(self.states), _tensor(self.actions),
                                                      _tensor(self.heightmaps))
        name = self.design.to_string()
        if self.states.ndim != 3 or self.states.shape[-1] != graph.state_dim or self.states.shape[1] < 2:
            raise ValueError(f"trajectories of {name}: states must be (N, T+1 >= 2, {graph.state_dim}), "
                             f"got {tuple(self.states.shape)}")
        n, t1 = self.states.shape[:2]
        if tuple(self.actions.shape) != (n, t1 - 1, graph.action_dim):
            raise ValueError(f"trajectories of {name}: actions must be ({n}, {t1 - 1}, {graph.action_dim}), "
                             f"got {tuple(self.actions.shape)}")
        if tuple(self.heightmaps.shape) != (n, t1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS):
            raise ValueError(f"trajectories of {name}: heightmaps must be ({n}, {t1}, {HEIGHTMAP_POINTS}, "
                             f"{HEIGHTMAP_POINTS}), got {tuple(self.heightmaps.shape)}")

    @property
    def num_trajectories(self) -> int:
        return self.states.shape[0]

    @property
    def horizon(self) -> int:
        """T, the number of transitions per trajectory."""
        return self.states.shape[1] - 1

    def split_indices(self, val_fraction: float, generator: torch.Generator | None = None
                      ) -> tuple[Tensor, Tensor | None]:
        """Trajectory rows for training and for validation, split at random by whole trajectories; at least one
        stays for training. No validation rows when ``val_fraction`` is 0."""
        n = self.num_trajectories
        n_val = min(n - 1, int(round(val_fraction * n)))
        if val_fraction > 0 and n >= 2:
            n_val = max(1, n_val)
        if n_val <= 0:
            return torch.arange(n), None
        perm = torch.randperm(n, generator=generator)
        return perm[n_val:], perm[:n_val]

    @staticmethod
    def concat(parts: Sequence[TrajectoryData]) -> TrajectoryData:
        """Join chunks of one design with the same T."""
        first = parts[0]
        if any(p.design.to_string() != first.design.to_string() or p.horizon != first.horizon for p in parts):
            raise ValueError("concat: all parts need the same design and the same T")
        return TrajectoryData(first.design, torch.cat([p.states for p in parts]),
                              torch.cat([p.actions for p in parts]), torch.cat([p.heightmaps for p in parts]))


def standing_states(design: Design | str, n: int, seed: int = 0, noise: float = 0.01) -> Tensor:
    """``n`` flat states of a design standing still (legs at their nominal joints, wheels steered ahead), body
    0.2 m up, plus small Gaussian noise: synthetic start states for tests and benchmarks without the simulator."""
    graph = compile_design(design)
    s = torch.zeros(n, graph.state_dim)
    s[:, 2] = 0.2
    rows = {"leg": 0, "wheel": 0}  # rows of each module type's state index follow the design's module order
    for node in graph.design.modules:
        columns = graph.state_index[node.type][rows[node.type]]
        rows[node.type] += 1
        joints = CATALOG.module(node.type).joints
        angles = [a for a, j in zip(CATALOG.standing_angles(node.type, node.port), joints) if not j.continuous]
        s[:, columns[:len(angles)]] = torch.tensor(angles)
    return s + noise * torch.randn(s.shape, generator=torch.Generator().manual_seed(seed))

"""Several dynamics models behind one ``predict``: a policy optimised through them cannot exploit one model's errors.

Each ``predict`` call (one imagined step of a whole batch) is answered by one member drawn at random, so a T-step
rollout strings together steps of different members (as in ME-TRPO and MBPO). A gain that only one member
predicts then shows up in a fraction of the steps, while real effects, which all members learn from the data,
show up in every step. Members are trained separately (different initial weights, validation splits and
minibatches; see ``modbot.train.trainer``).

Comparisons need the same draws: inside ``fixed_draws()`` the member sequence restarts from a fixed seed, so two
validation rollouts of different policies see the same members at the same steps.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

import torch
from torch import Tensor, nn

from modbot.learn.dynamics import ModularDynamics
from modbot.learn.graph import GraphBatch, NodeTensors


class DynamicsEnsemble(nn.Module):
    """``predict`` of a member drawn per call; see the module docstring."""

    def __init__(self, members: Sequence[ModularDynamics], seed: int = 0):
        super().__init__()
        if not members:
            raise ValueError("DynamicsEnsemble needs at least one member")
        self.members = nn.ModuleList(members)
        self.seed = seed
        self.generator = torch.Generator().manual_seed(seed)

    def predict(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors,
                heightmap: Tensor | None) -> NodeTensors:
        k = int(torch.randint(len(self.members), (1,), generator=self.generator))
        return self.members[k].predict(graph, state, action, heightmap)

    @contextlib.contextmanager
    def fixed_draws(self) -> Iterator[None]:
        """Member draws restart from ``seed`` inside the block; the running sequence resumes afterwards."""
        running = self.generator.get_state()
        self.generator.manual_seed(self.seed + 1)
        try:
            yield
        finally:
            self.generator.set_state(running)

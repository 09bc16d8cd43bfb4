"""Several dynamics models behind one ``predict``: a policy optimised through them cannot exploit one model's errors.

Each ``predict`` call (one imagined step of a whole batch) is answered by one member drawn at random, so a T-step
rollout strings together steps of different members (as in ME-TRPO and MBPO). A gain that only one member
predicts then shows up in a fraction of the steps, while real effects, which all members learn from the data,
show up in every step. Members are trained separately (different initial weights, validation splits and
minibatches; see ``modbot.train.trainer``).

Comparisons need the same draws: inside ``fixed_draws()`` the member sequence restarts from a fixed seed, so two
validation rollouts of different policies see the same members at the same steps.

``draw="least_progress"`` is the pessimistic alternative: every member answers each step, and each sample takes the
answer of the member that moves its body least along +x (all of that member's node outputs, so the state stays one
member's prediction). Forward progress then pays only where every member predicts it, which is aimed at a model that
has the robot climbing a riser the simulator stops it at (Session 39 measured that on 10 cm stairs). It costs one
model evaluation per member per step, and needs no draws, so ``fixed_draws`` changes nothing for it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Literal, get_args

import torch
from torch import Tensor, nn

from modbot.learn.dynamics import ModularDynamics
from modbot.learn.frames import X
from modbot.learn.graph import GraphBatch, NodeTensors


EnsembleDraw = Literal["random", "least_progress"]


class DynamicsEnsemble(nn.Module):
    """``predict`` of a member drawn per call, or per sample the member with the least progress; see the module
    docstring."""

    def __init__(self, members: Sequence[ModularDynamics], seed: int = 0, draw: EnsembleDraw = "random"):
        super().__init__()
        if not members:
            raise ValueError("DynamicsEnsemble needs at least one member")
        if draw not in get_args(EnsembleDraw):
            raise ValueError(f"draw: {draw!r} is not one of {', '.join(map(repr, get_args(EnsembleDraw)))}")
        self.members = nn.ModuleList(members)
        self.seed = seed
        self.draw = draw
        self.generator = torch.Generator().manual_seed(seed)

    def predict(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors,
                heightmap: Tensor | None) -> NodeTensors:
        if self.draw == "least_progress":
            return self._least_progress(graph, state, action, heightmap)
        k = int(torch.randint(len(self.members), (1,), generator=self.generator))
        return self.members[k].predict(graph, state, action, heightmap)

    def _least_progress(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors,
                        heightmap: Tensor | None) -> NodeTensors:
        answers = [m.predict(graph, state, action, heightmap) for m in self.members]
        progress = torch.stack([a["body"][:, X] - state["body"][:, X] for a in answers])  # (members, N_body)
        pick = progress.argmin(dim=0)
        out = {}
        for node_type in answers[0]:
            stacked = torch.stack([a[node_type] for a in answers])  # (members, rows, features)
            rows = pick if node_type == "body" else pick[graph.limb_body[node_type]]
            index = rows.view(1, -1, 1).expand(1, *stacked.shape[1:])
            out[node_type] = stacked.gather(0, index)[0]
        return out

    @contextlib.contextmanager
    def fixed_draws(self) -> Iterator[None]:
        """Member draws restart from ``seed`` inside the block; the running sequence resumes afterwards."""
        running = self.generator.get_state()
        self.generator.manual_seed(self.seed + 1)
        try:
            yield
        finally:
            self.generator.set_state(running)

"""The torque-estimation network (the paper's "Robot demonstrations"): the feed-forward torque each actuator needs to
track its velocity target, as a modular recurrent GNN with the policy's structure.

Inputs per control step: what the policy sees (its observation, with the same one-step latency, and the body's
heightmap) plus each limb's velocity target (the action, a fraction of max speed); output per limb joint: the
torque the simulator's motor applied over that control period, as a fraction of the joint's peak torque (N·m
after :meth:`TorqueEstimator.newton_metres`). The network is a :class:`ModularGNN` with GRU node updates and the
policy's catalog-derived input scaling, so one estimator serves every design, as the policy does.
"""

from __future__ import annotations

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor, nn

from modbot.design.catalog import CATALOG
from modbot.learn.graph import LIMB_TYPES, GraphBatch, NodeTensors
from modbot.learn.networks import GNNConfig, ModularGNN
from modbot.learn.normalizer import TypeNormalizers
from modbot.learn.policy import POLICY_INPUT_SIZES, _catalog_input_stats
from modbot.sim.layout import action_size

KIND = "modbot.torque_estimator"


def peak_torques(node_type: str) -> list[float]:
    """Peak torque of each joint of a limb type, N·m (the estimator's output unit)."""
    return [float(j.actuator.peak_torque) for j in CATALOG.module(node_type).joints]


class TorqueConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    gnn: GNNConfig = Field(default_factory=lambda: GNNConfig(update="gru", hidden=32, message=32),
                           description="network architecture (the shipped policy's: GRU updates, 32 wide)")


class TorqueEstimator(nn.Module):
    def __init__(self, config: TorqueConfig | None = None):
        super().__init__()
        self.config = config or TorqueConfig()
        in_sizes = {t: n + action_size(t) for t, n in POLICY_INPUT_SIZES.items()}
        self.net = ModularGNN(in_sizes, {"body": 0, **{t: action_size(t) for t in LIMB_TYPES}}, self.config.gnn)
        self.input_norm = TypeNormalizers(POLICY_INPUT_SIZES, min_std=1e-3)
        for t, (mean, std) in _catalog_input_stats().items():
            self.input_norm[t].set(torch.tensor(mean), torch.tensor(std))
        for t in LIMB_TYPES:
            self.register_buffer(f"peak_{t}", torch.tensor(peak_torques(t)), persistent=False)

    def forward(self, graph: GraphBatch, nodes: NodeTensors, heightmap: Tensor, action: NodeTensors,
                hidden: NodeTensors | None) -> tuple[NodeTensors, NodeTensors]:
        """One control step -> (torque as a fraction of peak ``{limb type: (rows, A)}``, new hidden)."""
        x = self.input_norm.normalize(nodes)
        x = {t: torch.cat([v, action[t]], -1) if t in action else v for t, v in x.items()}
        out, h = self.net(graph, x, heightmap, hidden)
        return {t: out[t] for t in LIMB_TYPES}, h

    def newton_metres(self, fraction: NodeTensors) -> NodeTensors:
        return {t: fraction[t] * getattr(self, f"peak_{t}") for t in LIMB_TYPES}

    def to_checkpoint(self) -> dict:
        return {"kind": KIND, "config": self.config.model_dump(), "state_dict": self.state_dict()}

    @classmethod
    def from_checkpoint(cls, data: dict) -> TorqueEstimator:
        if data.get("kind") != KIND:
            raise ValueError(f"not a torque-estimator checkpoint (kind={data.get('kind')!r})")
        est = cls(TorqueConfig.model_validate(data["config"]))
        est.load_state_dict(data["state_dict"])
        return est

"""The modular dynamics model ``f(s, a, heightmap) -> s'`` (a :class:`ModularGNN` with MLP node updates).

Inputs per node (before normalisation):
- body (11): z, sin/cos roll, sin/cos pitch, linear velocity in the yaw (heading) frame, angular velocity (body
  frame), plus the heightmap through the network's CNN. x, y and yaw are not inputs: the dynamics are invariant
  to them (the terrain enters only through the heightmap).
- leg (9): 3 joint angles, 3 joint velocities, 3 actions.
- wheel (5): steer angle, steer velocity, drive velocity, 2 actions (no drive angle exists in the state).

Outputs per node: the change of that node's state. For the body, position and linear-velocity changes are
predicted in the yaw frame at time t and rotated back to the world; roll and yaw changes are wrapped targets and
the predicted roll/yaw are wrapped to (-pi, pi]. Inputs and outputs are normalised per node type with
statistics fitted from data (``fit_normalizers``) and stored as buffers in the ``state_dict``.

States and actions are packed :data:`~modbot.learn.graph.NodeTensors`; ``predict`` also accepts one design's
flat ``(B, S)`` state with ``(B, A)`` action and returns a flat next state.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from pydantic import ConfigDict, Field
from torch import Tensor, nn

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.learn.frames import PITCH, ROLL, VX, VZ, WX, WZ, X, YAW, Z, wrap_angle, world_to_yaw, yaw_to_world
from modbot.learn.graph import DesignGraph, GraphBatch, NodeTensors, as_batch
from modbot.learn.networks import GNNConfig, ModularGNN
from modbot.learn.normalizer import TypeNormalizers
from modbot.retired import RetiringModel

MODEL_INPUT_SIZES = {"body": 11, "leg": 9, "wheel": 5}
MODEL_OUTPUT_SIZES = {"body": 12, "leg": 6, "wheel": 3}


class DynamicsConfig(RetiringModel):
    """Dynamics model architecture and normalisation."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = {"body_field_weights": {}, "contact_probes": ()}
    SECTION = "dynamics."

    gnn: GNNConfig = Field(default_factory=lambda: GNNConfig(update="mlp"),
                           description="network architecture (update should be 'mlp')")
    input_min_std: float = Field(1e-2, gt=0, description="floor of input feature std (units of the feature): a feature "
                                                         "constant in the data, e.g. a joint at its stop, is not blown "
                                                         "up")
    output_min_std: float = Field(1e-5, gt=0, description="floor of predicted-change std (units of the state), for the "
                                                          "same reason")
    loss_weights: dict[str, float] = Field(default_factory=lambda: {"body": 1.0, "leg": 1.0, "wheel": 1.0},
                                           description="relative weight of each node type's mean squared error (1 "
                                                       "each: every module's state feeds the rollout)")


def model_features(state: NodeTensors, action: NodeTensors) -> NodeTensors:
    """Unnormalised network inputs per node type (see the module docstring)."""
    b = state["body"]
    yaw = b[:, YAW]
    body = torch.cat([b[:, Z:Z + 1], torch.sin(b[:, ROLL:ROLL + 1]), torch.cos(b[:, ROLL:ROLL + 1]),
                      torch.sin(b[:, PITCH:PITCH + 1]), torch.cos(b[:, PITCH:PITCH + 1]),
                      world_to_yaw(b[:, VX:VZ + 1], yaw), b[:, WX:WZ + 1]], -1)
    return {"body": body, "leg": torch.cat([state["leg"], action["leg"]], -1),
            "wheel": torch.cat([state["wheel"], action["wheel"]], -1)}


def state_delta(state: NodeTensors, next_state: NodeTensors) -> NodeTensors:
    """Unnormalised model targets: per-node state changes, body position/velocity in the yaw frame at t."""
    b, n = state["body"], next_state["body"]
    yaw = b[:, YAW]
    d = n - b
    body = torch.cat([world_to_yaw(d[:, X:Z + 1], yaw), wrap_angle(d[:, ROLL:ROLL + 1]), d[:, PITCH:PITCH + 1],
                      wrap_angle(d[:, YAW:YAW + 1]), world_to_yaw(d[:, VX:VZ + 1], yaw), d[:, WX:WZ + 1]], -1)
    return {"body": body, "leg": next_state["leg"] - state["leg"], "wheel": next_state["wheel"] - state["wheel"]}


def _angle_limits(node_type: str) -> tuple[Tensor, Tensor]:
    joints = [j for j in CATALOG.module(node_type).joints if not j.continuous]
    return torch.tensor([j.lower for j in joints]), torch.tensor([j.upper for j in joints])


ANGLE_LIMITS = {t: _angle_limits(t) for t in ("leg", "wheel")}


def clamp_joint_angles(node_type: str, module_state: Tensor) -> Tensor:
    """Joint angles held inside the catalog's limits, as the simulator holds them. Without this a rollout can
    drive a joint past its stop in imagination, a gain the real robot never sees (zero gradient beyond a stop)."""
    lower, upper = (t.to(module_state) for t in ANGLE_LIMITS[node_type])
    n = lower.shape[0]
    return torch.cat([torch.maximum(torch.minimum(module_state[:, :n], upper), lower), module_state[:, n:]], -1)


def apply_delta(state: NodeTensors, delta: NodeTensors) -> NodeTensors:
    """Inverse of :func:`state_delta`: the next state from a state and its (unnormalised) change, with joint
    angles clamped to their limits."""
    b, d = state["body"], delta["body"]
    yaw = b[:, YAW]
    pos = b[:, X:Z + 1] + yaw_to_world(d[:, X:Z + 1], yaw)
    roll = wrap_angle(b[:, ROLL:ROLL + 1] + d[:, ROLL:ROLL + 1])
    pitch = b[:, PITCH:PITCH + 1] + d[:, PITCH:PITCH + 1]
    new_yaw = wrap_angle(b[:, YAW:YAW + 1] + d[:, YAW:YAW + 1])
    vel = b[:, VX:VZ + 1] + yaw_to_world(d[:, VX:VZ + 1], yaw)
    ang = b[:, WX:WZ + 1] + d[:, WX:WZ + 1]
    return {"body": torch.cat([pos, roll, pitch, new_yaw, vel, ang], -1),
            "leg": clamp_joint_angles("leg", state["leg"] + delta["leg"]),
            "wheel": clamp_joint_angles("wheel", state["wheel"] + delta["wheel"])}


class ModularDynamics(nn.Module):
    """Learned modular dynamics; see the module docstring."""

    def __init__(self, config: DynamicsConfig | None = None):
        super().__init__()
        self.config = config or DynamicsConfig()
        self.net = ModularGNN(MODEL_INPUT_SIZES, MODEL_OUTPUT_SIZES, self.config.gnn)
        self.input_norm = TypeNormalizers(MODEL_INPUT_SIZES, self.config.input_min_std)
        self.output_norm = TypeNormalizers(MODEL_OUTPUT_SIZES, self.config.output_min_std)

    # --- normalisation ------------------------------------------------------------------------------------
    @torch.no_grad()
    def fit_normalizers(self, state: NodeTensors, action: NodeTensors, next_state: NodeTensors) -> None:
        """Fit input and output statistics from packed transitions (replaces the previous statistics)."""
        self.input_norm.fit(model_features(state, action))
        self.output_norm.fit(state_delta(state, next_state))

    # --- forward ------------------------------------------------------------------------------------------
    def forward(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors,
                heightmap: Tensor | None) -> NodeTensors:
        """Normalised predicted state changes ``{type: (rows, state size)}``."""
        out, _ = self.net(graph, self.input_norm.normalize(model_features(state, action)), heightmap)
        return out

    def predict(self, graph: GraphBatch | DesignGraph | Design | str, state: NodeTensors | Tensor,
                action: NodeTensors | Tensor, heightmap: Tensor | None) -> NodeTensors | Tensor:
        """The next state. Packed in -> packed out; one design's flat ``(B, S)``/``(B, A)`` in -> flat out."""
        if isinstance(state, Tensor):
            batch = as_batch(graph, state.shape[0])
            if batch.num_designs != 1:
                raise ValueError("flat states need a one-design graph; pack several designs with GraphBatch")
            packed = self.predict(batch, batch.pack_state([state]), batch.pack_action([action]), heightmap)
            return batch.unpack_state(packed)[0]
        delta = self.output_norm.denormalize(self.forward(graph, state, action, heightmap))
        return apply_delta(state, delta)

    def loss(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors, heightmap: Tensor | None,
             next_state: NodeTensors) -> Tensor:
        """Weighted mean squared error of the normalised state changes (one step)."""
        pred = self.forward(graph, state, action, heightmap)
        target = self.output_norm.normalize(state_delta(state, next_state))
        return self.weighted_error(graph, pred, target)

    def weighted_error(self, graph: GraphBatch, pred: Mapping[str, Tensor], target: Mapping[str, Tensor]) -> Tensor:
        total, weight = pred["body"].new_zeros(()), 0.0
        for t, w in self.config.loss_weights.items():
            if graph.rows.get(t, 0) > 0 and w > 0:
                total = total + w * (pred[t] - target[t]).pow(2).mean()
                weight += w
        return total / weight

    # --- checkpoints --------------------------------------------------------------------------------------
    def to_checkpoint(self) -> dict:
        return {"kind": "modbot.dynamics", "config": self.config.model_dump(), "state_dict": self.state_dict()}

    @classmethod
    def from_checkpoint(cls, data: dict) -> ModularDynamics:
        if data.get("kind") != "modbot.dynamics":
            raise ValueError(f"not a dynamics checkpoint (kind={data.get('kind')!r})")
        model = cls(DynamicsConfig.model_validate(data["config"]))
        model.load_state_dict(data["state_dict"])
        return model

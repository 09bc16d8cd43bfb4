"""The locomotion reward: named, differentiable per-step terms with weights in a typed config (legged_gym style).

Each term is ``term(graph, state, next_state, action, nominal) -> (N_body,)`` on packed
:data:`~modbot.learn.graph.NodeTensors`, unweighted, with the sign of a reward (penalties are <= 0). Per-joint
terms are means over the design's joints, so designs with 16 and 18 joints are on one scale.
``total_reward`` weights and sums them; over T steps the forward term sums to the distance travelled in +x.

To add a term: write its function here, add it to :data:`REWARD_TERMS` and give :class:`RewardConfig` a weight
field of the same name.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from pydantic import ConfigDict, Field
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.learn.frames import PITCH, ROLL, X, Y, YAW, wrap_angle
from modbot.learn.graph import GraphBatch, NodeTensors
from modbot.retired import RetiringModel

RewardTerm = Callable[[GraphBatch, NodeTensors, NodeTensors, NodeTensors, dict[str, Tensor]], Tensor]

RETIRED_TERMS = {"climb": 0.0, "yaw_rate": 0.0, "stance_band": 0.0, "joint_limits": 0.0, "stop_push": 0.0,
                 "speed_change": 0.0, "wheel_slip": 0.0}
"""Terms that measurement rejected (weight 0 in every preset and in the shipped checkpoint), removed."""


class RewardConfig(RetiringModel):
    """Weights of the reward terms (a weight of 0 drops the term). Rewards are per control step."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = RETIRED_TERMS
    SECTION = "reward."

    forward: float = Field(1.0, ge=0, description="per metre of +x progress of the body in one step: the "
                          "task (Table 1 measures distance along +x)")
    roll: float = Field(0.05, ge=0, description="penalty per rad² of roll after the step: "
                       "keeps the body level, where the heightmap is read")
    pitch: float = Field(0.05, ge=0, description="penalty per rad² of pitch after the step: "
                        "as roll")
    yaw: float = Field(0.05, ge=0, description="penalty per rad² of heading error (yaw vs +x) "
                      "after the step: the policy does not observe its heading, the reward keeps it on course")
    lateral: float = Field(0.01, ge=0, description="penalty per metre of |y| (deviation from the y = 0 "
                          "line): a straight course")
    effort: float = Field(0.001, ge=0, description="penalty per mean squared action (fraction of max "
                         "speed)²: no full-speed chatter the model cannot predict")
    stance: float = Field(0.005, ge=0, description="penalty per mean rad² of leg joint angle from nominal: without "
                          "it the policy folds its legs to their stops and stalls at 2 cm edges (paper preset 0.2)")


def nominal_joints(device: torch.device | str | None = None) -> dict[str, Tensor]:
    """Catalog nominal joint angles per limb type: leg (3,), wheel steer (1,)."""
    return {"leg": torch.tensor([j.nominal for j in CATALOG.leg.joints], device=device),
            "wheel": torch.tensor([CATALOG.wheel.joints[0].nominal], device=device)}


def forward_progress(graph, state, next_state, action, nominal) -> Tensor:
    """Metres moved along +x in this step."""
    return next_state["body"][:, X] - state["body"][:, X]


def roll_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, ROLL].pow(2)


def pitch_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, PITCH].pow(2)


def yaw_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -wrap_angle(next_state["body"][:, YAW]).pow(2)


def lateral_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, Y].abs()


def effort_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared action entry of each sample."""
    return -graph.mean_over_actions(lambda t: action[t].pow(2).sum(-1))


def stance_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared distance of the legs' joint angles from nominal (0 for designs without legs)."""
    legs = next_state["leg"]
    dev = (legs[:, :3] - nominal["leg"].to(legs)).abs().pow(2).sum(-1)
    count = graph.sum_to_body("leg", torch.ones_like(dev)) * 3
    return -graph.sum_to_body("leg", dev) / count.clamp_min(1.0)


REWARD_TERMS: dict[str, RewardTerm] = {
    "forward": forward_progress,
    "roll": roll_penalty,
    "pitch": pitch_penalty,
    "yaw": yaw_penalty,
    "lateral": lateral_penalty,
    "effort": effort_penalty,
    "stance": stance_penalty,
}
"""Term name (= the RewardConfig field holding its weight) -> function."""


def total_reward(graph: GraphBatch, state: NodeTensors, next_state: NodeTensors, action: NodeTensors,
                 config: RewardConfig | None = None, nominal: dict[str, Tensor] | None = None
                 ) -> tuple[Tensor, dict[str, Tensor]]:
    """-> (per-sample reward ``(N_body,)``, ``{term: detached mean of its weighted value}``)."""
    cfg = config or RewardConfig()
    nominal = nominal if nominal is not None else nominal_joints(state["body"].device)
    reward = state["body"].new_zeros(state["body"].shape[0])
    terms: dict[str, Tensor] = {}
    for name, fn in REWARD_TERMS.items():
        w = getattr(cfg, name)
        if w == 0:
            continue
        value = w * fn(graph, state, next_state, action, nominal)
        reward = reward + value
        terms[name] = value.detach().mean()
    return reward, terms

"""The locomotion reward: named, differentiable per-step terms with weights in a typed config (legged_gym style).

Each term is ``term(graph, state, next_state, action, nominal) -> (N_body,)`` on packed
:data:`~modbot.learn.graph.NodeTensors`, unweighted, with the sign of a reward (penalties are <= 0). Per-joint
terms are means over the design's joints, so designs with 16 and 18 joints are on one scale.
``total_reward`` weights and sums them; over T steps the forward term sums to the distance travelled in +x.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.learn.dynamics import ANGLE_LIMITS
from modbot.learn.foot_clearance import tyre_slip
from modbot.learn.frames import PITCH, ROLL, WZ, X, Y, YAW, wrap_angle
from modbot.learn.graph import GraphBatch, NodeTensors
from modbot.sim.layout import ACTION_FIELDS, STATE_FIELDS

SOFT_LIMIT = 0.9
"""Share of a joint's range (about its middle) that the joint-limit term leaves free."""

RewardTerm = Callable[[GraphBatch, NodeTensors, NodeTensors, NodeTensors, dict[str, Tensor]], Tensor]


class RewardConfig(BaseModel):
    """Weights of the reward terms (a weight of 0 drops the term). Rewards are per control step."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    forward: float = Field(1.0, ge=0, description="per metre of +x progress of the body in one step")
    climb: float = Field(0.0, ge=0, description="per metre the ground under the body's centre rises in one step "
                         "(negative where it falls): over a rollout it sums to the terrain height gained")
    roll: float = Field(0.05, ge=0, description="penalty per rad² of roll after the step")
    pitch: float = Field(0.05, ge=0, description="penalty per rad² of pitch after the step")
    yaw: float = Field(0.05, ge=0, description="penalty per rad² of heading error (yaw vs +x) after the step")
    yaw_rate: float = Field(0.0, ge=0, description="penalty per (rad/s)² of body yaw rate after the step")
    lateral: float = Field(0.01, ge=0, description="penalty per metre of |y| (deviation from the y = 0 line)")
    effort: float = Field(0.001, ge=0, description="penalty per mean squared action (fraction of max speed)²")
    stance: float = Field(0.005, ge=0, description="penalty per mean rad² of leg joint angle from nominal "
                          "(beyond stance_band)")
    stance_band: float = Field(0.0, ge=0, description="distance of each leg joint from nominal that the stance "
                               "term leaves free, rad; beyond it the excess is squared (0: the whole distance)")
    joint_limits: float = Field(0.0, ge=0, description="penalty per mean rad² of joint angle beyond the inner "
                                f"{SOFT_LIMIT:.0%} of each joint's range")
    stop_push: float = Field(0.0, ge=0, description="penalty per mean squared command (fraction of max speed)² "
                             "driving a joint further into the stop it is at (ramps in over the outer "
                             f"{1 - SOFT_LIMIT:.0%} of the range)")
    speed_change: float = Field(0.0, ge=0, description="penalty per mean squared gap (fraction of max speed)² "
                                "between each joint's command and the speed it has at the start of the step")
    wheel_slip: float = Field(0.0, ge=0, description="penalty per mean (m/s)² of the wheels' tyre slip after the "
                              "step (the speed of each tyre's contact point over the ground; 0 when it rolls)")


def nominal_joints(device: torch.device | str | None = None) -> dict[str, Tensor]:
    """Catalog nominal joint angles per limb type: leg (3,), wheel steer (1,)."""
    return {"leg": torch.tensor([j.nominal for j in CATALOG.leg.joints], device=device),
            "wheel": torch.tensor([CATALOG.wheel.joints[0].nominal], device=device)}


def forward_progress(graph, state, next_state, action, nominal) -> Tensor:
    """Metres moved along +x in this step."""
    return next_state["body"][:, X] - state["body"][:, X]


def climb_progress(graph, state, next_state, action, nominal, ground: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """Metres the terrain under the body's centre rose in this step; ``ground`` holds that height ``(N_body,)``
    before and after it. The terrain, not the body's own height: a body-height term paid the policy for standing
    up at every start state, and it gave up walking for it on flat ground (docs/results.md, Session 41)."""
    if ground is None:
        raise ValueError("reward.climb > 0 needs the terrain height under the body before and after the step: "
                         "pass ground=(before, after) to total_reward (model_rollout.rollout does)")
    before, after = ground
    return after - before


def roll_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, ROLL].pow(2)


def pitch_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, PITCH].pow(2)


def yaw_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -wrap_angle(next_state["body"][:, YAW]).pow(2)


def yaw_rate_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """A slow turn costs almost nothing in heading error over a T-step rollout from a start facing +x, yet over a
    200-step episode it turns the robot away; the turn rate is visible, and penalised, at every step."""
    return -next_state["body"][:, WZ].pow(2)


def lateral_penalty(graph, state, next_state, action, nominal) -> Tensor:
    return -next_state["body"][:, Y].abs()


def _offset_from_middle(t: str, module_state: Tensor) -> tuple[Tensor, Tensor]:
    """-> (joint angles of limb type ``t`` minus the middle of their range, half of each range)."""
    lower, upper = (x.to(module_state) for x in ANGLE_LIMITS[t])
    return module_state[:, :lower.shape[0]] - (upper + lower) / 2, (upper - lower) / 2


def effort_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared action entry of each sample."""
    return -graph.mean_over_actions(lambda t: action[t].pow(2).sum(-1))


def stance_penalty(graph, state, next_state, action, nominal, band: float = 0.0) -> Tensor:
    """Minus the mean squared distance of the legs' joint angles from nominal beyond ``band`` rad (0 for designs
    without legs). A band lets a leg swing high over a riser for free while a sledge's folded legs still pay."""
    legs = next_state["leg"]
    dev = ((legs[:, :3] - nominal["leg"].to(legs)).abs() - band).clamp_min(0.0).pow(2).sum(-1)
    count = graph.sum_to_body("leg", torch.ones_like(dev)) * 3
    return -graph.sum_to_body("leg", dev) / count.clamp_min(1.0)


def joint_limit_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared excursion of joint angles beyond the soft limits. A joint at its stop gives no
    gradient through the model (angles are clamped there): this term gives one, pointing back into the range."""
    def excess(t: str) -> Tensor:
        offset, half = _offset_from_middle(t, next_state[t])
        return torch.relu(offset.abs() - SOFT_LIMIT * half).pow(2).sum(-1)

    return -graph.mean_over_actions(excess)


def stop_push_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared command that drives a joint into the stop it is at. The model holds angles at their
    stops, so a policy that pins a joint there gets no gradient through the angle; this term acts on the command
    itself, so the gradient always says "stop pushing", and once the command eases the joint can move again."""
    def push(t: str) -> Tensor:
        offset, half = _offset_from_middle(t, state[t])
        near = ((offset.abs() - SOFT_LIMIT * half) / ((1 - SOFT_LIMIT) * half)).clamp(0.0, 1.0)
        outward = torch.relu(action[t][:, :offset.shape[1]] * torch.sign(offset))
        return (near * outward.pow(2)).sum(-1)

    return -graph.mean_over_actions(push)


def _joint_speeds(t: str) -> tuple[Tensor, Tensor]:
    """-> (state indices of a limb type's joint speeds, their max speeds in rad/s), both in action order."""
    index = [STATE_FIELDS[t].index(f"d_{name}") for name in ACTION_FIELDS[t]]
    return torch.tensor(index), torch.tensor([j.max_speed for j in CATALOG.module(t).joints])


JOINT_SPEEDS = {t: _joint_speeds(t) for t in ("leg", "wheel")}


def speed_change_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared gap between each command and the joint's current speed (both as fractions of max
    speed): a penalty on commanded accelerations. The model learned from smooth spline commands and errs most on
    full-speed reversals, which is where a policy optimised through it finds gains the simulator does not give."""
    def gap(t: str) -> Tensor:
        where, max_speed = JOINT_SPEEDS[t]
        speed = state[t][:, where] / max_speed.to(state[t])
        return (action[t] - speed).pow(2).sum(-1)

    return -graph.mean_over_actions(gap)


def wheel_slip_penalty(graph, state, next_state, action, nominal) -> Tensor:
    """Minus the mean squared tyre slip of the design's wheels (0 without wheels). On the left-right symmetric
    training designs, wheels skidding along at the pace of a fast leg gait drag both sides alike and cost nothing;
    on a design with its wheels placed unevenly the same skid turns the robot (docs/results.md, Session 26)."""
    slip = tyre_slip(graph, next_state).pow(2).sum(-1)
    count = graph.sum_to_body("wheel", torch.ones_like(slip))
    return -graph.sum_to_body("wheel", slip) / count.clamp_min(1.0)


REWARD_TERMS: dict[str, RewardTerm] = {
    "forward": forward_progress,
    "climb": climb_progress,
    "roll": roll_penalty,
    "pitch": pitch_penalty,
    "yaw": yaw_penalty,
    "yaw_rate": yaw_rate_penalty,
    "lateral": lateral_penalty,
    "effort": effort_penalty,
    "stance": stance_penalty,
    "joint_limits": joint_limit_penalty,
    "stop_push": stop_push_penalty,
    "speed_change": speed_change_penalty,
    "wheel_slip": wheel_slip_penalty,
}
"""Term name (= the RewardConfig field holding its weight) -> function."""


def _term_options(cfg: RewardConfig, ground: tuple[Tensor, Tensor] | None) -> dict[str, dict]:
    """Keyword arguments of the terms that need more than the states and the action."""
    return {"stance": {"band": cfg.stance_band}, "climb": {"ground": ground}}


def total_reward(graph: GraphBatch, state: NodeTensors, next_state: NodeTensors, action: NodeTensors,
                 config: RewardConfig | None = None, nominal: dict[str, Tensor] | None = None,
                 ground: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, dict[str, Tensor]]:
    """-> (per-sample reward ``(N_body,)``, ``{term: detached mean of its weighted value}``). ``ground``: the
    terrain height under each body ``(N_body,)`` before and after the step, needed only by the climb term."""
    cfg = config or RewardConfig()
    nominal = nominal if nominal is not None else nominal_joints(state["body"].device)
    reward = state["body"].new_zeros(state["body"].shape[0])
    terms: dict[str, Tensor] = {}
    options = _term_options(cfg, ground)
    for name, fn in REWARD_TERMS.items():
        w = getattr(cfg, name)
        if w == 0:
            continue
        value = w * fn(graph, state, next_state, action, nominal, **options.get(name, {}))
        reward = reward + value
        terms[name] = value.detach().mean()
    return reward, terms

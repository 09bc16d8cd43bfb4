"""The learned model as an environment: differentiable T-step rollouts of a policy through a dynamics model.

Step t (t = 0..T-1), with one-step latency:
    hm_t   = heightmap_fn(pose of s_t)                  sampled at the model-predicted pose
    o      = O(s_{t-1}, hm_{t-1})                       the policy sees the previous step's observation
    a_t, h = policy.act(o, h)
    s_{t+1} = model.predict(s_t, a_t, hm_t)
    r_t    = reward(s_t, s_{t+1}, a_t)
At t = 0 the "previous" state is ``prev_state`` (default: the initial state itself).

Everything stays in the autograd graph (unless called under ``torch.no_grad()``), so ``-rewards.sum()`` can be
back-propagated to the policy parameters through states, actions and heightmap lookups. The model should be in
``eval()`` mode (its batch norm then uses running statistics) and is not modified.

``heightmap_fn(x, y, yaw, z) -> (B, 21, 21)`` (terrain height minus body z at 21 × 21 yaw-aligned points), e.g.
``modbot.learn.height_grid.TorchHeightGrid(grid).sample``; ``route_heightmaps`` dispatches samples to several terrains.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from modbot.learn.frames import X, Y, YAW, Z
from modbot.learn.graph import GraphBatch, NodeTensors
from modbot.learn.networks import HEIGHTMAP_POINTS
from modbot.learn.policy import ModularPolicy, observe
from modbot.learn.reward import RewardConfig, nominal_joints, total_reward
from modbot.sim.observation import NoiseLike

HeightmapFn = Callable[[Tensor, Tensor, Tensor, Tensor], Tensor]
"""``(x, y, yaw, z)`` each ``(B,)`` -> ``(B, 21, 21)`` terrain height minus body z, m."""


class DynamicsLike(Protocol):
    """What a rollout needs from a model (``ModularDynamics`` or a hand-written stand-in)."""

    def predict(self, graph: GraphBatch, state: NodeTensors, action: NodeTensors,
                heightmap: Tensor) -> NodeTensors: ...


def sample_heightmap(heightmap_fn: HeightmapFn, body: Tensor, detach_pose: bool = False) -> Tensor:
    """Heightmap at each body pose (``body``: ``(B, 12)`` body states)."""
    pose = body.detach() if detach_pose else body
    hm = heightmap_fn(pose[:, X], pose[:, Y], pose[:, YAW], pose[:, Z])
    expected = (body.shape[0], HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
    if tuple(hm.shape) != expected:
        raise ValueError(f"heightmap_fn returned shape {tuple(hm.shape)}, expected {expected}")
    return hm


def route_heightmaps(fns: Sequence[HeightmapFn], env: Tensor) -> HeightmapFn:
    """One heightmap function over a batch whose sample i lies on terrain ``fns[env[i]]``."""
    if len(fns) == 1:
        return fns[0]
    env = env.long()
    groups = [(k, torch.nonzero(env == k).squeeze(1)) for k in range(len(fns))]
    groups = [(k, idx) for k, idx in groups if idx.numel()]
    if len(groups) == 1:
        return fns[groups[0][0]]

    def routed(x: Tensor, y: Tensor, yaw: Tensor, z: Tensor) -> Tensor:
        out = x.new_zeros((x.shape[0], HEIGHTMAP_POINTS, HEIGHTMAP_POINTS))
        for k, idx in groups:
            i = idx.to(x.device)
            out = out.index_copy(0, i, fns[k](x[i], y[i], yaw[i], z[i]))
        return out

    return routed


@dataclass
class RolloutResult:
    rewards: Tensor
    """(T, N_body) per-step rewards."""
    entropies: Tensor
    """(T, N_body) mean entropy per action entry of the policy's distribution at each step."""
    final_state: NodeTensors
    final_hidden: NodeTensors
    mid_state: NodeTensors | None
    """s at ``mid_step`` (the states to put back into the start buffer)."""
    mid_prev_state: NodeTensors | None
    """s one step before ``mid_step`` (what the latent policy observes at ``mid_step``)."""
    mid_hidden: NodeTensors | None
    """policy hidden vectors to use at ``mid_step``."""
    terms: dict[str, Tensor] = field(default_factory=dict)
    """mean weighted value of each reward term over steps and samples (detached)."""
    states: list[NodeTensors] | None = None
    """all T+1 states, when asked for (``keep_states``)."""
    actions: list[NodeTensors] | None = None

    def returns(self) -> Tensor:
        """(N_body,) summed reward of each sample."""
        return self.rewards.sum(0)


def rollout(model: DynamicsLike, policy: ModularPolicy, graph: GraphBatch, heightmap_fn: HeightmapFn,
            state: NodeTensors, hidden: NodeTensors | None, horizon: int, *,
            prev_state: NodeTensors | None = None, noise_std: float | NoiseLike | None = 0.0,
            deterministic: bool = False, generator: torch.Generator | None = None,
            reward_config: RewardConfig | None = None, mid_step: int | None = None,
            detach_heightmap_pose: bool = False, keep_states: bool = False) -> RolloutResult:
    """Roll ``horizon`` steps (see the module docstring). ``mid_step`` defaults to ``horizon // 2``."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    mid = horizon // 2 if mid_step is None else mid_step
    nominal = nominal_joints(state["body"].device)
    if hidden is None:
        hidden = policy.initial_hidden(None, graph)
    s, h = state, hidden
    hm = sample_heightmap(heightmap_fn, s["body"], detach_heightmap_pose)
    if prev_state is None:
        prev, hm_prev = s, hm
    else:
        prev = prev_state
        hm_prev = sample_heightmap(heightmap_fn, prev["body"], detach_heightmap_pose)
    rewards, entropies = [], []
    term_sums: dict[str, Tensor] = {}
    states = [s] if keep_states else None
    actions = [] if keep_states else None
    mid_state = mid_prev = mid_hidden = None
    for t in range(horizon):
        if t == mid:
            mid_state, mid_prev, mid_hidden = s, prev, h
        obs = observe(graph, prev, hm_prev, noise_std, generator)
        a, h, (_, std) = policy.act(obs, h, deterministic=deterministic, generator=generator)
        s_next = model.predict(graph, s, a, hm)
        # the last step's heightmap would only be observed at step T, which is not rolled
        hm_next = sample_heightmap(heightmap_fn, s_next["body"], detach_heightmap_pose) if t < horizon - 1 else None
        r, terms = total_reward(graph, s, s_next, a, reward_config, nominal)
        rewards.append(r)
        entropies.append(policy.entropy(graph, std))
        for k, v in terms.items():
            term_sums[k] = term_sums.get(k, 0.0) + v
        prev, hm_prev = s, hm
        s, hm = s_next, hm_next
        if keep_states:
            states.append(s)
            actions.append(a)
    if mid == horizon:
        mid_state, mid_prev, mid_hidden = s, prev, h
    return RolloutResult(rewards=torch.stack(rewards), entropies=torch.stack(entropies), final_state=s,
                         final_hidden=h, mid_state=mid_state, mid_prev_state=mid_prev, mid_hidden=mid_hidden,
                         terms={k: v / horizon for k, v in term_sums.items()}, states=states, actions=actions)


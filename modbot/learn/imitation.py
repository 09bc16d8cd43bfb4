"""Behaviour cloning of a demonstrator into the modular policy, by backpropagation through time.

``Demonstrations`` are simulated episodes of one design with the demonstrator's action at every state (its
*label*, which need not be the action that was executed: ``modbot.control.noisy``). ``clone`` fits the policy's
mean action to the labels over windows cut from those episodes:

1. draw ``batch`` windows of ``window`` steps (a quarter of them from the episode's start, where the policy's
   hidden vectors really are zero; the others anywhere);
2. run the policy over each window from zero hidden vectors, with the one-step latency it runs with in closed loop
   (step t sees the observation of step t-1, :class:`modbot.learn.controller.PolicyController`);
3. loss = mean squared error between mean action and label, the first ``burn_in`` steps of a window weighted
   ``burn_in_weight`` (the hidden vectors are still filling there), steps past an episode's end not at all;
4. Adam step with gradient-norm clipping.

Several designs share one policy: each step takes ``batch`` windows of every design and sums their losses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from pydantic import ConfigDict, Field
from torch import Tensor

from modbot.design.design import Design
from modbot.learn.graph import compile_batch, compile_design
from modbot.learn.policy import ModularPolicy, observe
from modbot.retired import RetiringModel


class CloneConfig(RetiringModel):
    """Settings of behaviour cloning (``clone``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    SECTION = "imitation.clone."

    steps: int = Field(150, ge=1, description="gradient steps per call: about 0.2 s each for one design on 2 cores")
    batch: int = Field(32, ge=1, description="windows per design per step")
    window: int = Field(48, ge=2, description="control steps per window (4 s: a few gait cycles, so the policy's "
                                              "memory learns the rhythm)")
    burn_in: int = Field(8, ge=0, description="first steps of a window weighted burn_in_weight: hidden vectors that "
                                              "start at zero mid-episode are not yet what they would be")
    burn_in_weight: float = Field(0.3, ge=0, le=1, description="weight of the burn-in steps' error")
    start_share: float = Field(0.25, ge=0, le=1, description="share of windows cut at an episode's first step, "
                                                             "where closed-loop use also starts from zero")
    lr: float = Field(1e-3, gt=0, description="Adam learning rate")
    grad_clip: float = Field(1.0, gt=0, description="max global gradient norm")

    @property
    def weights(self) -> Tensor:
        w = torch.ones(self.window)
        w[:min(self.burn_in, self.window)] = self.burn_in_weight
        return w


@dataclass
class Demonstrations:
    """Episodes of one design: ``states (N, T+1, S)`` (``modbot.sim.layout``), ``heightmaps (N, T+1, 21, 21)``,
    ``labels (N, T, A)`` in [-1, 1] and ``lengths (N,)``, each episode's own T (an episode that flipped ends early;
    rows past its end are padding and carry no loss)."""

    design: Design | str
    states: Tensor
    heightmaps: Tensor
    labels: Tensor
    lengths: Tensor

    def __post_init__(self) -> None:
        graph = compile_design(self.design)
        self.design = graph.design
        n, t1 = self.states.shape[:2]
        name = self.design.to_string()
        if self.states.shape[-1] != graph.state_dim or tuple(self.labels.shape) != (n, t1 - 1, graph.action_dim):
            raise ValueError(f"demonstrations of {name}: states (N, T+1, {graph.state_dim}) and labels "
                             f"(N, T, {graph.action_dim}) expected, got {tuple(self.states.shape)} and "
                             f"{tuple(self.labels.shape)}")

    @staticmethod
    def from_episodes(design: Design | str, episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                      steps: int) -> Demonstrations:
        """``episodes``: ``(states (T_k+1, S), heightmaps (T_k+1, 21, 21), labels (T_k, A))`` each, T_k <= ``steps``;
        shorter ones are padded with their last row."""
        def pad(x: np.ndarray, rows: int) -> np.ndarray:
            return np.concatenate([x, np.repeat(x[-1:], rows - len(x), axis=0)]) if len(x) < rows else x[:rows]

        states = np.stack([pad(s, steps + 1) for s, _, _ in episodes]).astype(np.float32)
        heightmaps = np.stack([pad(h, steps + 1) for _, h, _ in episodes]).astype(np.float32)
        labels = np.stack([pad(a, steps) for _, _, a in episodes]).astype(np.float32)
        lengths = np.array([min(len(a), steps) for _, _, a in episodes])
        return Demonstrations(design, torch.from_numpy(states), torch.from_numpy(heightmaps),
                              torch.from_numpy(labels), torch.from_numpy(lengths))

    @property
    def num_episodes(self) -> int:
        return self.states.shape[0]

    @property
    def horizon(self) -> int:
        return self.labels.shape[1]


def window_loss(policy: ModularPolicy, demos: Demonstrations, config: CloneConfig,
                generator: torch.Generator | None = None) -> Tensor:
    """The weighted mean squared error of the policy's mean action over ``config.batch`` windows of ``demos``."""
    b, w = config.batch, min(config.window, demos.horizon)
    rows = torch.randint(0, demos.num_episodes, (b,), generator=generator)
    starts = torch.randint(0, demos.horizon - w + 1, (b,), generator=generator)
    at_start = torch.rand(b, generator=generator) < config.start_share
    starts = torch.where(at_start, torch.zeros_like(starts), starts)
    graph = compile_batch([demos.design], b)
    hidden = policy.initial_hidden(None, graph)
    weights = config.weights[:w]
    total = weights.new_zeros(())
    norm = weights.new_zeros(())
    for k in range(w):
        t = starts + k
        seen = (t - 1).clamp(min=0)  # one-step latency; at an episode's first step the current observation
        obs = observe(graph, graph.pack_state([demos.states[rows, seen]]), demos.heightmaps[rows, seen])
        mean, _, hidden = policy.distribution(obs, hidden)
        predicted = graph.unpack_action(mean)[0]
        valid = (t < demos.lengths[rows]).float()
        error = ((predicted - demos.labels[rows, t]) ** 2).mean(-1)
        total = total + weights[k] * (valid * error).sum()
        norm = norm + weights[k] * valid.sum()
    return total / norm.clamp(min=1.0)


def clone(policy: ModularPolicy, demonstrations: list[Demonstrations], config: CloneConfig,
          generator: torch.Generator | None = None, on_step=None) -> dict:
    """``config.steps`` Adam steps of behaviour cloning on every design's demonstrations (see the module
    docstring); ``on_step(step, loss)`` after each. Returns the first and last losses."""
    if not demonstrations:
        raise ValueError("clone: no demonstrations")
    optimiser = torch.optim.Adam(policy.parameters(), lr=config.lr)
    was = policy.training
    policy.train()
    losses = []
    try:
        for step in range(config.steps):
            loss = sum(window_loss(policy, d, config, generator) for d in demonstrations)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"behaviour cloning: loss {loss.item()} at step {step}")
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), config.grad_clip)
            optimiser.step()
            losses.append(loss.item())
            if on_step is not None:
                on_step(step, losses[-1])
    finally:
        policy.train(was)
    return {"loss_first": losses[0], "loss_last": losses[-1], "loss_mean_last10": float(np.mean(losses[-10:]))}

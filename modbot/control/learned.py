"""A policy file as a simulator controller: numpy state in, joint-velocity fractions out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from modbot.design.design import Design
from modbot.learn.controller import PolicyController
from modbot.learn.policy import ModularPolicy
from modbot.learn.policy_file import CheckpointError, build_policy, check_design, load_policy_file
from modbot.sim.layout import CONTROL_DT


class LearnedController:
    """The policy as a ``modbot.sim.controller.Controller``: mean action, no training noise, one-step latency.
    With ``batch``, a ``BatchController`` of that many episodes, run through the policy in one call per step."""

    def __init__(self, policy: ModularPolicy, design: Design, name: str, batch: int | None = None):
        self.name = name
        self.batch = batch or 1
        self._inner = PolicyController(policy, design, batch=self.batch, deterministic=True, noise=0.0,
                                       latency=True)

    def reset(self, seed: int | list[int] | None = None) -> None:
        self._inner.reset()  # a deterministic policy: the seeds change nothing

    def act(self, state: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
        return self._inner(state, heightmap).numpy().astype(float)


def load_policy_controller(path: str | Path, design: Design, control_dt: float = CONTROL_DT,
                           batch: int | None = None) -> LearnedController:
    path = Path(path)
    data = load_policy_file(path)
    check_design(data, design, path)
    sim = data["config"].get("sim", {})
    trained_dt = sim.get("control_dt", control_dt) if isinstance(sim, dict) else control_dt
    if abs(trained_dt - control_dt) > 1e-9:
        raise CheckpointError(f"checkpoint {path}: trained at control_dt={trained_dt:g} s, asked for {control_dt:g} s")
    policy = build_policy(data["policy"], path)
    policy.eval()
    return LearnedController(policy, design, name=path.name, batch=batch)

"""A policy file as a simulator controller: numpy state in, joint-velocity fractions out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from modbot.design.design import Design
from modbot.learn.controller import PolicyController
from modbot.learn.policy import ModularPolicy
from modbot.learn.policy_file import CheckpointError, check_design, load_policy_file
from modbot.sim.layout import CONTROL_DT


class LearnedController:
    """The policy as a ``modbot.sim.controller.Controller``: mean action, no training noise, one-step latency."""

    def __init__(self, policy: ModularPolicy, design: Design, name: str):
        self.name = name
        self._inner = PolicyController(policy, design, deterministic=True, noise=0.0, latency=True)

    def reset(self, seed: int | None = None) -> None:
        self._inner.reset()

    def act(self, state: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
        return self._inner(state, heightmap).numpy().astype(float)


def load_policy_controller(path: str | Path, design: Design, control_dt: float = CONTROL_DT) -> LearnedController:
    path = Path(path)
    data = load_policy_file(path)
    check_design(data, design, path)
    trained_dt = data["config"].get("sim", {}).get("control_dt", control_dt)
    if abs(trained_dt - control_dt) > 1e-9:
        raise CheckpointError(f"checkpoint {path}: trained at control_dt={trained_dt:g} s, asked for {control_dt:g} s")
    policy = ModularPolicy.from_checkpoint(data["policy"])
    policy.eval()
    return LearnedController(policy, design, name=path.name)

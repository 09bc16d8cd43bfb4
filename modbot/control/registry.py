"""Turning a controller name or checkpoint path into a controller for a design."""

from __future__ import annotations

from pathlib import Path

from modbot.control.base import Controller
from modbot.control.spline import SplineController, ZeroController
from modbot.control.tripod import TripodController
from modbot.design.design import Design

BUILTIN = ("tripod", "zero", "spline")


def make_controller(spec: str, design: Design, control_dt: float = 1 / 12, terrain=None,
                    steps: int = 200) -> Controller:
    """``spec``: ``tripod`` (the hand-made baseline), ``zero``, ``spline`` (random smooth commands), the path of a
    policy checkpoint (``.pt``: mean action), or ``planned:NOISE:PATH`` (the checkpoint's policy planned through
    its model for ``steps`` steps on ``terrain``, plus correlated noise of std NOISE; used for training data)."""
    if spec == "tripod":
        return TripodController(design, control_dt)
    if spec == "zero":
        return ZeroController(design.num_joints)
    if spec == "spline":
        return SplineController(design.num_joints)
    if spec.startswith("planned:"):
        _, noise, checkpoint = spec.split(":", 2)
        if terrain is None:
            raise ValueError("controller planned:...: needs the terrain to plan on")
        from modbot.train.collect import load_planned_noise_controller

        return load_planned_noise_controller(Path(checkpoint), design, terrain, steps, float(noise))
    path = Path(spec)
    if path.suffix == ".pt":
        if not path.exists():
            raise FileNotFoundError(f"controller: checkpoint {spec} does not exist")
        from modbot.train.checkpoint import load_policy_controller  # torch is only needed for learned policies

        return load_policy_controller(path, design, control_dt)
    raise ValueError(f"controller {spec!r}: expected one of {', '.join(BUILTIN)} or a checkpoint path ending in .pt")

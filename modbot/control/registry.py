"""Turning a controller name or checkpoint path into a controller for a design."""

from __future__ import annotations

from pathlib import Path

from modbot.control.spline import SplineController, ZeroController
from modbot.control.tripod import TripodController
from modbot.design.design import Design
from modbot.sim.controller import Controller
from modbot.sim.layout import CONTROL_DT

BUILTIN = ("tripod", "zero", "spline")


def make_controller(spec: str, design: Design, control_dt: float = CONTROL_DT, terrain=None,
                    steps: int = 200) -> Controller:
    """``spec``: ``tripod`` (the hand-made baseline), ``zero``, ``spline`` or ``spline:SCALE`` (random smooth
    commands, knots of std SCALE × max speed; default 0.6), the path of a
    policy checkpoint (``.pt``: mean action), or ``planned:NOISE:PATH`` (the checkpoint's policy planned through
    its model for ``steps`` steps on ``terrain``, plus correlated noise of std NOISE; used for training data)."""
    if spec == "tripod":
        return TripodController(design, control_dt)
    if spec == "zero":
        return ZeroController(design.num_joints)
    if spec == "spline":
        return SplineController(design.num_joints)
    if spec.startswith("spline:"):
        return SplineController(design.num_joints, scale=_positive(spec, spec.split(":", 1)[1]))
    if spec.startswith("planned:"):
        _, noise, checkpoint = spec.split(":", 2)
        if terrain is None:
            raise ValueError("controller planned:...: needs the terrain to plan on")
        from modbot.control.planned import load_planned_noise_controller

        return load_planned_noise_controller(Path(checkpoint), design, terrain, steps, float(noise))
    path = Path(spec)
    if path.suffix == ".pt":
        if not path.exists():
            raise FileNotFoundError(f"controller: checkpoint {spec} does not exist")
        from modbot.control.learned import load_policy_controller  # torch is only needed for learned policies

        return load_policy_controller(path, design, control_dt)
    raise ValueError(f"controller {spec!r}: expected one of {', '.join(BUILTIN)} or a checkpoint path ending in .pt")


def _positive(spec: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ValueError(f"controller {spec!r}: the scale after ':' must be a positive number, got {text!r}")
    return value

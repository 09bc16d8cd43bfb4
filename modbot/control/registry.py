"""Turning a controller name or checkpoint path into a controller for a design."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from modbot.control.noisy import NoisyController
from modbot.control.spline import SplineController, ZeroController
from modbot.control.tripod import CannotWalkController, TripodConfig, TripodController
from modbot.design.design import Design
from modbot.design.gait_plan import plan_gait
from modbot.sim.controller import BatchController, Controller, OneAtATime
from modbot.sim.layout import CONTROL_DT

BUILTIN = ("tripod", "zero", "spline")


def make_controller(spec: str, design: Design, control_dt: float = CONTROL_DT, terrain=None,
                    steps: int = 200) -> Controller:
    """``spec``: ``tripod`` (the hand-made baseline: the gait family ``modbot.design.gait_plan`` picks for the
    design, a tripod, trot, pentapod gait, legs plus wheels or differential drive; on a design that cannot walk, a
    controller that stands still and says why in ``reason``; ``tripod:lift=0.22,period=1.2`` overrides fields of
    :class:`TripodConfig`, e.g. the paper's curb-trial baseline "with the step size high enough to step on to the
    curb"), ``zero``, ``spline`` or ``spline:SCALE`` (random smooth
    commands, knots of std SCALE × max speed; default 0.6), the path of a
    policy checkpoint (``.pt``: mean action), or ``planned:NOISE:PATH`` (the checkpoint's policy planned through
    its model for ``steps`` steps on ``terrain``, plus correlated noise of std NOISE; used for training data), or
    ``noisy:STD:SPEC`` (a controller without a network plus correlated noise of std STD, fraction of max speed:
    demonstrations, ``modbot.control.noisy``)."""
    if spec == "tripod":
        return _gait(design, control_dt, None)
    if spec.startswith("tripod:"):
        return _gait(design, control_dt, tripod_config(spec))
    if spec.startswith("noisy:"):
        return _noisy(spec, design, control_dt)
    if spec == "zero":
        return ZeroController(design.num_joints)
    if spec == "spline":
        return SplineController(design.num_joints)
    if spec.startswith("spline:"):
        return SplineController(design.num_joints, scale=_positive(spec, spec.split(":", 1)[1]))
    if is_learned(spec):
        return _learned(spec, design, control_dt, terrain, steps, None)
    raise ValueError(f"controller {spec!r}: expected one of {', '.join(BUILTIN)}, "
                     "tripod:FIELD=VALUE,..., noisy:STD:SPEC or a checkpoint path ending in .pt")


def make_batch_controller(spec: str, design: Design, batch: int, control_dt: float = CONTROL_DT, terrain=None,
                          steps: int = 200) -> BatchController:
    """``make_controller``'s controller for ``batch`` episodes side by side: a policy checkpoint (plain or
    ``planned:``) runs them through the network in one call per step; any other controller is one per episode."""
    if is_learned(spec):
        return _learned(spec, design, control_dt, terrain, steps, batch)
    return OneAtATime([make_controller(spec, design, control_dt, terrain, steps) for _ in range(batch)])


def is_learned(spec: str) -> bool:
    """Whether ``spec`` names a policy checkpoint (plain or ``planned:``): a controller with a network."""
    return plans_on_terrain(spec) or Path(spec).suffix == ".pt"


def plans_on_terrain(spec: str) -> bool:
    """Whether ``spec``'s controller imagines the terrain itself (``planned:``), so that every episode it drives at
    once must be on one terrain."""
    return spec.startswith("planned:")


def _learned(spec: str, design: Design, control_dt: float, terrain, steps: int, batch: int | None):
    """A checkpoint's controller (``batch``: ``None`` for one episode, else a ``BatchController`` of that many)."""
    if plans_on_terrain(spec):
        _, noise, checkpoint = spec.split(":", 2)
        if terrain is None:
            raise ValueError("controller planned:...: needs the terrain to plan on")
        from modbot.control.planned import load_planned_noise_controller

        return load_planned_noise_controller(Path(checkpoint), design, terrain, steps, float(noise), batch=batch)
    if not Path(spec).exists():
        raise FileNotFoundError(f"controller: checkpoint {spec} does not exist")
    from modbot.control.learned import load_policy_controller  # torch is only needed for learned policies

    return load_policy_controller(Path(spec), design, control_dt, batch=batch)


def _noisy(spec: str, design: Design, control_dt: float) -> Controller:
    parts = spec.split(":", 2)
    inner = parts[2] if len(parts) == 3 else ""
    try:
        std = float(parts[1])
    except ValueError:
        std = -1.0
    if not std >= 0 or not inner or inner.startswith("noisy:") or is_learned(inner):
        raise ValueError(f"controller {spec!r}: expected noisy:STD:SPEC with STD >= 0 and SPEC a controller "
                         "without a network (tripod, tripod:FIELD=VALUE,..., zero, spline)")
    return NoisyController(make_controller(inner, design, control_dt), std)


def _gait(design: Design, control_dt: float, config: TripodConfig | None) -> Controller:
    plan = plan_gait(design)
    if not plan.walks:
        return CannotWalkController(design, f"design {design.to_string()} cannot walk: {plan.reason}")
    return TripodController(design, control_dt, config, plan=plan)


def tripod_config(spec: str) -> TripodConfig:
    """``tripod:FIELD=VALUE,...`` -> the tripod's config with those fields changed."""
    fields = {}
    for item in spec.split(":", 1)[1].split(","):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in TripodConfig.model_fields:
            raise ValueError(f"controller {spec!r}: expected tripod:FIELD=VALUE,... with FIELD one of "
                             f"{', '.join(TripodConfig.model_fields)}; got {item!r}")
        fields[key.strip()] = value.strip()
    try:
        return TripodConfig.model_validate(fields)
    except ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors())
        raise ValueError(f"controller {spec!r}: {problems}") from None


def _positive(spec: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ValueError(f"controller {spec!r}: the scale after ':' must be a positive number, got {text!r}")
    return value

"""The policy-file format and checkpoint I/O: written atomically, read with ``torch.load(weights_only=True)``
(no pickled code).

Two kinds:
- the *policy file* (``modbot-policy/1``): everything needed to run the policy on a new design — module types with
  their state / observation / action layouts, the policy and model (architecture configs, weights,
  normalisation), the training config, designs and terrains. ``modbot eval --controller FILE.pt`` and the studio
  load these (through ``modbot.control.learned``).
- the *run state* (``run-state.pt`` in a run directory): policy file contents plus optimiser states, curriculum,
  RNG states and the list of data chunks, so ``--resume`` continues after a crash losing at most one iteration.
"""

from __future__ import annotations

from pathlib import Path

import torch

from modbot import __version__, files
from modbot.design.design import Design
from modbot.learn.model.dynamics import ModularDynamics
from modbot.learn.policy import ModularPolicy
from modbot.sim.layout import ACTION_FIELDS, BODY_OBS, STATE_FIELDS
from modbot.terrain import HEIGHTMAP_EXTENT, HEIGHTMAP_POINTS

POLICY_FORMAT = "modbot-policy/1"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used for what was asked; the message says why."""


def atomic_save(obj: object, path: Path) -> None:
    """Write to a temporary file, flush it to disk, then rename: a crash never leaves a half-written file."""
    files.torch_save(obj, path)


def safe_load(path: Path) -> dict:
    try:
        return torch.load(Path(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path}: file not found") from None
    except IsADirectoryError:
        raise CheckpointError(f"checkpoint {path}: is a directory, not a checkpoint file") from None
    except Exception as err:  # corrupted or torn files, or pickles with code, are refused here
        raise CheckpointError(f"checkpoint {path}: cannot be read safely ({type(err).__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else ''})") from None


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _require(data: object, keys: tuple[str, ...], what: str) -> dict:
    if not isinstance(data, dict):
        raise CheckpointError(f"{what}: expected a mapping, got {type(data).__name__}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise CheckpointError(f"{what}: missing {', '.join(missing)}")
    return data


def _check_finite(network: torch.nn.Module, what: str) -> None:
    bad = [name for name, t in network.state_dict().items()
           if torch.is_floating_point(t) and not torch.isfinite(t).all()]
    if bad:
        raise CheckpointError(f"{what}: non-finite (NaN/inf) weights in {bad[0]}"
                              + (f" and {len(bad) - 1} more" if len(bad) > 1 else ""))


def _build(cls, data: object, what: str):
    """``cls.from_checkpoint(data)``, with every way a bad checkpoint fails turned into a ``CheckpointError``: a
    missing key, a config the architecture refuses, weights that do not fit the config, NaN/inf weights."""
    _require(data, ("kind", "config", "state_dict"), what)
    try:
        network = cls.from_checkpoint(data)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:  # ValidationError is a ValueError
        raise CheckpointError(f"{what}: weights and config disagree or are incomplete ({_first_line(err)})") \
            from None
    _check_finite(network, what)
    return network


def build_policy(data: object, path: Path | str) -> ModularPolicy:
    return _build(ModularPolicy, data, f"checkpoint {path}: policy")


def build_model(data: object, path: Path | str) -> ModularDynamics:
    return _build(ModularDynamics, data, f"checkpoint {path}: model")


RUN_STATE_KEYS = ("iteration", "policy", "model", "policy_opt", "curriculum", "best", "chunks", "starts", "envs",
                  "rng", "log")


def check_run_state(state: object, path: Path) -> dict:
    """A ``run-state.pt``'s contents, checked: every key resume reads, finite weights that fit their configs."""
    state = _require(state, RUN_STATE_KEYS, f"run state {path}")
    if not isinstance(state["iteration"], int) or state["iteration"] < 0:
        raise CheckpointError(f"run state {path}: iteration {state['iteration']!r} is not a count")
    build_policy(state["policy"], path)
    build_model(state["model"], path)
    _require(state["log"], ("rows", "events"), f"run state {path}: log")
    _require(state["rng"], ("numpy", "torch"), f"run state {path}: rng")
    return state


def load_chunk(path: Path) -> dict:
    """One data chunk of a run, checked for the arrays a ``TrajectoryData`` is built from."""
    return _require(safe_load(path), ("design", "states", "actions", "heightmaps"), f"data chunk {path}")


def module_layouts(observe_heading: bool = False) -> dict:
    """Each module type's state, observation and action fields; a heading-observing policy's body also reads the
    sine and cosine of its yaw (``policy.observe_heading``)."""
    body_obs = list(BODY_OBS) + (["sin(yaw)", "cos(yaw)"] if observe_heading else [])
    return {
        "body": {"state": list(STATE_FIELDS["body"]), "observation": body_obs,
                 "heightmap": {"points": HEIGHTMAP_POINTS, "extent_m": HEIGHTMAP_EXTENT}},
        "leg": {"state": list(STATE_FIELDS["leg"]), "observation": list(STATE_FIELDS["leg"]),
                "action": list(ACTION_FIELDS["leg"])},
        "wheel": {"state": list(STATE_FIELDS["wheel"]), "observation": list(STATE_FIELDS["wheel"]),
                  "action": list(ACTION_FIELDS["wheel"])},
    }


def policy_file(policy: ModularPolicy, model: ModularDynamics | None, config: dict, designs: list[str],
                terrains: list[str], extra: dict | None = None) -> dict:
    trained_types = sorted({n.type for d in designs for n in Design.from_string(d).modules})
    return {
        "format": POLICY_FORMAT,
        "modbot_version": __version__,
        "module_types": module_layouts(policy.config.observe_heading),
        "trained_module_types": trained_types,
        "policy": policy.to_checkpoint(),
        "model": model.to_checkpoint() if model is not None else None,
        "config": config,
        "designs": list(designs),
        "terrains": list(terrains),
        **(extra or {}),
    }


POLICY_FILE_KEYS = ("format", "module_types", "trained_module_types", "policy", "model", "config", "designs",
                    "terrains")


def load_policy_file(path: Path) -> dict:
    """A policy file's contents, validated: the format, every key a reader uses, a policy (and model) whose weights
    fit their configs and are finite. A torn, foreign or damaged file raises ``CheckpointError``."""
    data = safe_load(path)
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"checkpoint {path}: not a modbot policy file (format {found!r}, "
                              f"expected {POLICY_FORMAT!r})")
    _require(data, POLICY_FILE_KEYS, f"checkpoint {path}")
    if not isinstance(data["config"], dict):
        raise CheckpointError(f"checkpoint {path}: config is {type(data['config']).__name__}, not a mapping")
    build_policy(data["policy"], path)
    if data["model"] is not None:
        build_model(data["model"], path)
    return data


def check_design(data: dict, design: Design, path: Path) -> None:
    known = set(data["trained_module_types"])
    missing = sorted({n.type for n in design.modules} - known)
    if missing:
        raise CheckpointError(
            f"checkpoint {path} cannot control design {design.to_string()}: it was trained on "
            f"{', '.join(sorted(known))} modules only and has never seen {', '.join(missing)} modules")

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

import os
from pathlib import Path

import torch

from modbot import __version__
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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def safe_load(path: Path) -> dict:
    try:
        return torch.load(Path(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path}: file not found") from None
    except Exception as err:  # corrupted files or pickles with code are refused here
        raise CheckpointError(f"checkpoint {path}: cannot be read safely ({type(err).__name__}: {err})") from None


def module_layouts() -> dict:
    return {
        "body": {"state": list(STATE_FIELDS["body"]), "observation": list(BODY_OBS),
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
        "module_types": module_layouts(),
        "trained_module_types": trained_types,
        "policy": policy.to_checkpoint(),
        "model": model.to_checkpoint() if model is not None else None,
        "config": config,
        "designs": list(designs),
        "terrains": list(terrains),
        **(extra or {}),
    }


def load_policy_file(path: Path) -> dict:
    data = safe_load(path)
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"checkpoint {path}: not a modbot policy file (format {found!r}, "
                              f"expected {POLICY_FORMAT!r})")
    return data


def check_design(data: dict, design: Design, path: Path) -> None:
    known = set(data["trained_module_types"])
    missing = sorted({n.type for n in design.modules} - known)
    if missing:
        raise CheckpointError(
            f"checkpoint {path} cannot control design {design.to_string()}: it was trained on "
            f"{', '.join(sorted(known))} modules only and has never seen {', '.join(missing)} modules")

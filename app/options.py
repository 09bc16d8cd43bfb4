"""1. What the user can pick: shipped designs, terrain specs, controllers, and the studio's start-up defaults.

Everything here is read from disk on each call, so a design saved, a terrain added or a checkpoint written
while the server runs shows up the next time a list is refreshed.

Controllers are offered by *label* (what a dropdown shows) and resolved to a *spec* (what
``modbot.control.registry.make_controller`` takes): ``tripod`` is the hand-made baseline, a checkpoint is shown
by its path relative to the modbot home (``checkpoints/NAME.pt``, ``runs/app/JOB/checkpoint-final.pt``).
"""

from __future__ import annotations

from pathlib import Path

from modbot import paths
from modbot.design.design import Design, DesignError
from modbot.design.library import available, groups, resolve

TRIPOD = "tripod"
DEFAULT_DESIGN = "llllll"  # the hexapod
DEFAULT_TERRAIN = "stairs"
DEFAULT_HEIGHT_CM = 10.0  # "moderate": half the slider's range, about half the body clearance
HEIGHT_RANGE_CM = (0.0, 20.0, 2.0)  # slider min, max, step


def design_names() -> list[str]:
    """Shipped (and saved) designs in ``designs/``, by name."""
    return list(available())


def design_group_names() -> dict[str, list[str]]:
    return groups()


def terrain_names() -> list[str]:
    from modbot.terrain import available_terrains

    return list(available_terrains())


def checkpoints(extra: list[Path] | tuple[Path, ...] = ()) -> list[Path]:
    """``checkpoints/*.pt`` newest first, then ``extra`` (finished training jobs), without repeats."""
    found = sorted(paths.checkpoints_dir().glob("*.pt"), key=lambda p: p.stat().st_mtime, reverse=True)
    out: list[Path] = []
    for p in [*found, *extra]:
        p = Path(p)
        if p.exists() and p.resolve() not in {q.resolve() for q in out}:
            out.append(p)
    return out


def checkpoint_label(path: Path) -> str:
    path = Path(path)
    try:
        return str(path.resolve().relative_to(paths.home().resolve()))
    except ValueError:
        return str(path)


def controller_options(extra: list[Path] | tuple[Path, ...] = ()) -> dict[str, str]:
    """Dropdown label → controller spec; the tripod baseline first, then checkpoints newest first."""
    out = {TRIPOD: TRIPOD}
    for p in checkpoints(extra):
        out[checkpoint_label(p)] = str(p)
    return out


def default_controller(extra: list[Path] | tuple[Path, ...] = ()) -> str:
    """The newest checkpoint in ``checkpoints/``, else the tripod baseline."""
    found = checkpoints(extra)
    return str(found[0]) if found else TRIPOD


def label_for_spec(spec: str, options: dict[str, str]) -> str:
    for label, s in options.items():
        if s == spec or Path(s).resolve() == Path(spec).resolve():
            return label
    return spec


NO_PRESET = "(trainer defaults)"


def train_presets() -> list[str]:
    """The trainer's presets (``modbot/train/presets/*.yaml``), or the trainer's defaults only."""
    d = _presets_dir()
    names = sorted(p.stem for p in d.glob("*.yaml")) if d is not None else []
    return names or [NO_PRESET]


def train_preset(name: str) -> dict:
    """A preset's fields (a partial ``TrainConfig``), ``{}`` for the defaults."""
    import yaml

    if name == NO_PRESET:
        return {}
    d = _presets_dir()
    path = d / f"{name}.yaml" if d is not None else None
    if path is None or not path.is_file() or "/" in name:
        raise ValueError(f"training preset {name!r}: not found; available: {', '.join(train_presets())}")
    return dict(yaml.safe_load(path.read_text()) or {})


def _presets_dir() -> Path | None:
    try:
        from modbot.train.config import PRESETS_DIR
    except Exception:  # the trainer is optional for the studio
        return None
    return Path(PRESETS_DIR)


def resolve_one_design(spec: str) -> Design:
    """A design argument (name, group, JSON path or port string) → one design; a group gives its first member."""
    designs = resolve(spec)
    if not designs:
        raise DesignError(f"design {spec!r}: names no design")
    return designs[0]

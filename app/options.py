"""1. What the user can pick: shipped designs, terrain specs, controllers, and the studio's start-up defaults.

Everything here is read from disk on each call, so a design saved, a terrain added or a checkpoint written
while the server runs shows up the next time a list is refreshed.

Controllers are offered by *label* (what a dropdown shows) and resolved to a *spec* (what
``modbot.control.registry.make_controller`` takes): ``tripod`` is the hand-made baseline, a checkpoint is shown
by its path relative to the modbot home (``checkpoints/NAME.pt``, ``runs/app/JOB/checkpoint-final.pt``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from modbot import paths
from modbot.design.design import Design, DesignError
from modbot.design.library import available, groups, resolve, shipped, user_designs

TRIPOD = "tripod"
DEFAULT_DESIGN = "llllll"  # the hexapod
DEFAULT_TERRAIN = "stairs"
DEFAULT_HEIGHT_CM = 10.0  # "moderate": half the slider's range, about half the body clearance
HEIGHT_RANGE_CM = (0.0, 20.0, 2.0)  # slider min, max, step


def check_height_cm(value) -> float:
    """A feature height the studio offers: on the slider's 2 cm grid within its range; ValueError otherwise."""
    lo, hi, step = HEIGHT_RANGE_CM
    try:
        height = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"feature height {value!r}: not a number; allowed {lo:g}..{hi:g} cm in {step:g} cm "
                         "steps") from None
    on_grid = abs(height / step - round(height / step)) < 1e-6
    if not (lo <= height <= hi and on_grid):
        raise ValueError(f"feature height {height:g} cm: allowed {lo:g}..{hi:g} cm in {step:g} cm steps "
                         f"({', '.join(f'{h:g}' for h in _height_grid())})")
    return float(round(height / step) * step)


def _height_grid() -> list[float]:
    lo, hi, step = HEIGHT_RANGE_CM
    return [lo + k * step for k in range(int(round((hi - lo) / step)) + 1)]


def design_names() -> list[str]:
    """Shipped (and saved) designs in ``designs/``, by name."""
    return list(available())


@dataclass(frozen=True)
class DesignEntry:
    """One design of the load lists: its name, port string, description, groups and where it comes from."""

    name: str
    ports: str
    description: str
    groups: tuple[str, ...]
    shipped: bool

    @property
    def label(self) -> str:
        """What a dropdown shows: the name, then the port string and groups where they add something."""
        extra = [self.ports] if self.ports != self.name else []
        extra += list(self.groups)
        return f"{self.name} ({', '.join(extra)})" if extra else self.name

    def describe(self) -> str:
        group = f" · group {', '.join(self.groups)}" if self.groups else ""
        origin = "shipped" if self.shipped else "your design"
        return f"`{self.ports}` · {origin}{group}" + (f" — {self.description}" if self.description else "")


def design_entries() -> list[DesignEntry]:
    """Every design the user can load: the shipped ones in ``designs/`` first (train, test, val group order, then
    the rest by name), then the user's own (``modbot.design.library.user_designs``) by name."""
    group_map = groups()
    order: dict[str, int] = {}
    for n in (n for names in group_map.values() for n in names):
        order.setdefault(n, len(order))  # a design's first group decides its place (train before wide)
    out = []
    for is_shipped, named in ((True, shipped()), (False, user_designs())):
        for name, path in named.items():
            try:
                design = Design.load(path)
            except (DesignError, OSError, ValueError):
                continue  # a broken file is reported when someone loads it by name, not in the list
            member = tuple(g for g, names in group_map.items() if name in names) if is_shipped else ()
            out.append(DesignEntry(name, design.to_string(), design.description, member, is_shipped))
    return sorted(out, key=lambda e: (not e.shipped, order.get(e.name, len(order)), e.name))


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


def controller_label(spec: str) -> str:
    """A controller as people read it: ``tripod``, or a checkpoint by its path under the modbot home
    (``checkpoints/modbot-wide.pt``), else by its folder and file name (never a long absolute path)."""
    if not str(spec).endswith(".pt"):
        return str(spec)
    label = checkpoint_label(Path(spec))
    return label if not Path(label).is_absolute() else "/".join(Path(spec).parts[-2:])


def controller_options(extra: list[Path] | tuple[Path, ...] = ()) -> dict[str, str]:
    """Dropdown label → controller spec; the tripod baseline first, then checkpoints newest first."""
    out = {TRIPOD: TRIPOD}
    for p in checkpoints(extra):
        out[checkpoint_label(p)] = str(p)
    return out


def default_controller(extra: list[Path] | tuple[Path, ...] = ()) -> str:
    """The shipped policy (``checkpoints/modbot-wide.pt``), else the newest checkpoint there, else the tripod
    baseline. Named rather than newest: a fresh clone gives every file about the same modification time."""
    shipped = paths.shipped_policy()
    if shipped.is_file():
        return str(shipped)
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


FINETUNE_PRESET = "finetune"


def finetune_preset() -> dict:
    """The ``finetune`` preset with its ``init_checkpoint`` as an absolute path (under the modbot home); {} if
    the trainer is not installed."""
    try:
        preset = train_preset(FINETUNE_PRESET)
    except ValueError:
        return {}
    init = preset.get("init_checkpoint")
    if init and not Path(init).is_absolute():
        preset["init_checkpoint"] = str(paths.home() / init)
    return preset


def _presets_dir() -> Path | None:
    # Found through the package's location, not by importing modbot.train.config: that import pulls in torch
    # and the learning code (seconds on a busy laptop) before the first robot is on screen.
    import importlib.util

    try:
        spec = importlib.util.find_spec("modbot.train")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None  # the trainer is optional for the studio
    return Path(list(spec.submodule_search_locations)[0]) / "presets"


def resolve_one_design(spec: str) -> Design:
    """A design argument (name, group, JSON path or port string) → one design; a group gives its first member."""
    designs = resolve(spec)
    if not designs:
        raise DesignError(f"design {spec!r}: names no design")
    return designs[0]

"""The design library: the shipped designs in ``designs/`` with their groups ("train", "test"), and the user's
own designs (``paths.user_designs_dir()``), kept apart so that a saved design can neither replace nor shadow a
shipped one.

A user design's name may not be a port string (``wnwwnw`` must always mean that design), a group name, a shipped
design's name or ``groups``; ``check_user_name`` says which, and lookups skip a user file that breaks the rule
(e.g. one copied there by hand).
"""

from __future__ import annotations

import json
from pathlib import Path

from modbot import paths
from modbot.design.design import LETTER_TO_TYPE, NUM_PORTS, Design, DesignError, check_name

GROUPS_FILE = "groups.json"
RESERVED_NAMES = (GROUPS_FILE.removesuffix(".json"),)


def _designs_in(directory: Path) -> dict[str, Path]:
    if not directory.is_dir():
        return {}
    return {p.stem: p for p in sorted(directory.glob("*.json")) if p.name != GROUPS_FILE}


def shipped(directory: Path | None = None) -> dict[str, Path]:
    return _designs_in(directory or paths.designs_dir())


def user_designs(directory: Path | None = None) -> dict[str, Path]:
    """The user's designs whose names obey ``check_user_name`` (others are ignored, not looked up)."""
    taken = set(shipped()) | set(groups())
    return {name: path for name, path in _designs_in(directory or paths.user_designs_dir()).items()
            if name not in taken and not is_port_string(name) and name.lower() not in RESERVED_NAMES}


def available(directory: Path | None = None) -> dict[str, Path]:
    """Names to files: the shipped designs, then the user's (only ``directory``'s designs when it is given)."""
    if directory is not None:
        return _designs_in(directory)
    return {**shipped(), **user_designs()}


def groups(directory: Path | None = None) -> dict[str, list[str]]:
    directory = directory or paths.designs_dir()
    path = directory / GROUPS_FILE
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    return {str(k): [str(v) for v in vals] for k, vals in data.items()}


def is_port_string(text: str) -> bool:
    letters = text.strip().lower()
    return len(letters) == NUM_PORTS and all(c in LETTER_TO_TYPE for c in letters)


def check_user_name(name: str) -> str:
    """``name`` as a user design's name, or a ``DesignError`` saying why it cannot be one."""
    check_name(name)
    if is_port_string(name):
        raise DesignError(f"name {name!r} is a port string (it always means the design {name.lower()}); "
                          "pick a name that is not six letters of l, w and n")
    if name.lower() in RESERVED_NAMES:
        raise DesignError(f"name {name!r} is reserved (designs/{GROUPS_FILE} lists the design groups)")
    if name in groups():
        raise DesignError(f"name {name!r} is a design group ({' '.join(groups()[name])}); pick another name")
    if name in shipped():
        raise DesignError(f"name {name!r} is a shipped design; shipped designs cannot be replaced, pick another "
                          "name")
    return name


def resolve(spec: str, directory: Path | None = None) -> list[Design]:
    """Turn a user's design argument into designs.

    Accepts, in this order: a group name (``train``, ``test``, ...), a six-letter port string, a shipped design's
    name, a user design's name, or a path to a JSON file. Port strings come before names so that no saved file
    can make ``wnwwnw`` mean another design.
    """
    group_map = groups(directory)
    if spec in group_map:
        return [d for name in group_map[spec] for d in resolve(name, directory)]
    if is_port_string(spec):
        design = Design.from_string(spec)
        known = shipped(directory).get(design.to_string())
        if known is not None:  # the shipped file of that name adds its description, if it holds that design
            loaded = Design.load(known)
            if loaded.to_string() == design.to_string():
                return [loaded]
        return [design]
    named = available(directory)
    if spec in named:
        return [Design.load(named[spec])]
    if spec.endswith(".json") or "/" in spec:
        return [Design.load(spec)]
    try:
        return [Design.from_string(spec)]
    except DesignError as err:
        where = directory or f"{paths.designs_dir()} or {paths.user_designs_dir()}"
        raise DesignError(
            f"design {spec!r}: not a group ({', '.join(group_map) or 'none'}), not a design in {where} "
            f"({', '.join(named) or 'none'}), not a JSON path, and not a port string: {err}") from None


def resolve_all(specs: list[str], directory: Path | None = None) -> list[Design]:
    """Resolve several arguments, dropping repeats while keeping order."""
    out: dict[str, Design] = {}
    for spec in specs:
        for design in resolve(spec, directory):
            out.setdefault(design.to_string(), design)
    return list(out.values())

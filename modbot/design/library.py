"""The shipped design library in ``designs/``: named designs and the groups ("train", "test") tools ask for."""

from __future__ import annotations

import json
from pathlib import Path

from modbot import paths
from modbot.design.design import Design, DesignError

GROUPS_FILE = "groups.json"


def available(directory: Path | None = None) -> dict[str, Path]:
    directory = directory or paths.designs_dir()
    return {p.stem: p for p in sorted(directory.glob("*.json")) if p.name != GROUPS_FILE}


def groups(directory: Path | None = None) -> dict[str, list[str]]:
    directory = directory or paths.designs_dir()
    path = directory / GROUPS_FILE
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    return {str(k): [str(v) for v in vals] for k, vals in data.items()}


def resolve(spec: str, directory: Path | None = None) -> list[Design]:
    """Turn a user's design argument into designs.

    Accepts, in this order: a group name (``train``, ``test``, ...), a design name from ``designs/``, a path to a
    JSON file, or a six-letter port string.
    """
    directory = directory or paths.designs_dir()
    group_map = groups(directory)
    if spec in group_map:
        return [d for name in group_map[spec] for d in resolve(name, directory)]
    named = available(directory)
    if spec in named:
        return [Design.load(named[spec])]
    if spec.endswith(".json") or "/" in spec:
        return [Design.load(spec)]
    try:
        return [Design.from_string(spec)]
    except DesignError as err:
        raise DesignError(
            f"design {spec!r}: not a group ({', '.join(group_map) or 'none'}), not a design in {directory} "
            f"({', '.join(named) or 'none'}), not a JSON path, and not a port string: {err}") from None


def resolve_all(specs: list[str], directory: Path | None = None) -> list[Design]:
    """Resolve several arguments, dropping repeats while keeping order."""
    out: dict[str, Design] = {}
    for spec in specs:
        for design in resolve(spec, directory):
            out.setdefault(design.to_string(), design)
    return list(out.values())

"""The names of a sweep's figures, as its report, its decision rule and the results scripts spell them.

Per trial: the Table 1 mean; every Table 1 row (``unseen designs, seen terrains, 10 cm``) and every extra design
group's rows (``fourleg-unseen designs, seen terrains, 10 cm``); the breadth per group, terrain and height
(``breadth fourleg-unseen, stairs, 10 cm``); and the features passed per episode at the climbing height
(``passed seen, stairs, 10 cm``).
"""

from __future__ import annotations

from pathlib import Path

MEAN = "Table 1 mean"
CLIMB_HEIGHT_CM = 10.0  # the climbing targets are at Table 1's top height
TABLE1_GROUPS = ("seen", "unseen")  # Table 1's design groups and terrain groups, in its order


def row_key(row: dict) -> str:
    """A Table 1 row's name in reports: e.g. ``unseen designs, seen terrains, 10 cm``."""
    return f"{row['designs']} designs, {row['terrains']} terrains, {row['height_cm']:g} cm"


def breadth_key(figure: dict) -> str:
    """A breadth figure's name in reports: e.g. ``breadth fourleg-unseen, stairs, 10 cm``."""
    return f"breadth {figure['group']}, {Path(figure['terrain']).stem}, {figure['height_cm']:g} cm"


def climb_key(group: str, terrain: str) -> str:
    """A climb figure's name in reports: e.g. ``passed seen, stairs, 10 cm``."""
    return f"passed {group}, {Path(terrain).stem}, {CLIMB_HEIGHT_CM:g} cm"


def protocol_figures(protocol) -> list[str]:
    """Every figure a trial evaluated with ``protocol`` (a sweep's ``EvalProtocol``) reports, by name."""
    groups = [*TABLE1_GROUPS, *protocol.extra_designs]
    terrains = protocol.seen_terrains + protocol.unseen_terrains
    names = [MEAN]
    names += [row_key({"designs": d, "terrains": t, "height_cm": h})
              for d in groups for h in protocol.heights_cm for t in TABLE1_GROUPS]
    names += [breadth_key({"group": g, "terrain": t, "height_cm": h})
              for g in groups for t in terrains for h in protocol.heights_cm]
    if CLIMB_HEIGHT_CM in protocol.heights_cm:
        names += [climb_key(g, t) for g in groups for t in terrains]
    return names

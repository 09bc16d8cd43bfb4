"""The blindfold ablation: a spoofed heightmap "consistent with walking on flat ground" (the paper's test of
whether the policy uses what it sees).

Every cell holds the terrain height directly under the body centre minus body z: to the policy the ground is level
wherever it stands, at the height it stands on, so its proprioception and its heightmap agree on flat ground
and only the terrain ahead is hidden. The studio's *Blindfold* checkbox and ``modbot eval --blind`` both use it.
"""

from __future__ import annotations

import numpy as np

from modbot.sim.layout import BODY_STATE
from modbot.terrain import HEIGHTMAP_POINTS
from modbot.terrain.geometry import Terrain

_X, _Y, _Z = (BODY_STATE.index(f) for f in ("x", "y", "z"))


def flat_heightmap(terrain: Terrain, state: np.ndarray) -> np.ndarray:
    """``(21, 21)`` heightmap of level ground at the terrain height under the body of ``state``."""
    ground = float(terrain.height_at(state[_X], state[_Y]))
    return np.full((HEIGHTMAP_POINTS, HEIGHTMAP_POINTS), ground - float(state[_Z]))

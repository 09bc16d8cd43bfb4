"""What every controller offers: reset at episode start, then one action per control step."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    """Maps the simulator's state (``modbot.sim.layout``) and heightmap to joint-velocity fractions in [-1, 1].

    Controllers that model real sensors apply the observation function (noise, latency) themselves.
    """

    name: str

    def reset(self, seed: int | None = None) -> None:
        ...

    def act(self, state: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
        ...

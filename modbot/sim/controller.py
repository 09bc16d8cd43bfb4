"""What every controller offers: reset at episode start, then one action per control step; and the same for
several episodes run side by side (``BatchController``), which lets a learned controller compute them in one call."""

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


class BatchController(Protocol):
    """``Controller`` for ``batch`` episodes of one design at once: row k of the states ``(batch, S)`` and
    heightmaps ``(batch, 21, 21)`` is episode k, reset with ``seeds[k]``; returns actions ``(batch, A)``."""

    batch: int

    def reset(self, seeds: list[int]) -> None:
        ...

    def act(self, states: np.ndarray, heightmaps: np.ndarray) -> np.ndarray:
        ...


class OneAtATime:
    """Single-episode controllers as a ``BatchController``: controller k drives episode k."""

    def __init__(self, controllers: list[Controller]):
        self.controllers = list(controllers)
        self.batch = len(self.controllers)
        self.name = getattr(self.controllers[0], "name", type(self.controllers[0]).__name__) if controllers else "none"

    def reset(self, seeds: list[int]) -> None:
        if len(seeds) != self.batch:
            raise ValueError(f"{self.name}: {len(seeds)} seeds for a batch of {self.batch}")
        for c, s in zip(self.controllers, seeds):
            c.reset(s)

    def act(self, states: np.ndarray, heightmaps: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(c.act(s, h), dtype=float)
                         for c, s, h in zip(self.controllers, states, heightmaps)])

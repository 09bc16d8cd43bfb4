"""A controller's actions plus time-correlated Gaussian noise: demonstrations that leave the demonstrator's path.

A policy that imitates a gait from the gait's own episodes only has never seen a state the gait does not visit,
so its first small error takes it where it has no answer. Running the gait with noise on what it commands (and
recording what it would have commanded, ``modbot.train.imitation.gait_labels``) shows the imitator how the gait recovers
(noise injection in the style of DART, Laskey et al. 2017). The noise is AR(1) over control steps, so that it
moves a foot rather than shaking it.
"""

from __future__ import annotations

import math

import numpy as np

from modbot.sim.controller import Controller


class NoisyController:
    """``inner``'s action + noise of std ``std`` (fraction of max joint speed) with step-to-step correlation
    ``correlation``, clipped to [-1, 1]; the noise is drawn from the episode's seed (``reset``)."""

    def __init__(self, inner: Controller, std: float, correlation: float = 0.7):
        if not std >= 0:
            raise ValueError(f"noise std {std!r}: must be a number >= 0")
        if not 0 <= correlation < 1:
            raise ValueError(f"noise correlation {correlation!r}: must be in [0, 1)")
        self.inner, self.std, self.correlation = inner, float(std), float(correlation)
        self.name = f"noisy:{self.std:g}:{getattr(inner, 'name', type(inner).__name__)}"
        self._rng = np.random.default_rng()
        self._noise: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)
        self._rng = np.random.default_rng([0 if seed is None else int(seed), 5])
        self._noise = None

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        action = np.asarray(self.inner.act(state, heightmap), dtype=float)
        fresh = self._rng.standard_normal(action.shape)
        a = self.correlation
        self._noise = fresh if self._noise is None else a * self._noise + math.sqrt(1 - a * a) * fresh
        return np.clip(action + self.std * self._noise, -1.0, 1.0)

"""Random smooth commands for initial model data (Algorithm 1, line 1).

Per joint, ``knots`` normally distributed commands spread over ``horizon`` control steps are joined by a cubic
spline, giving smooth, time-correlated exploration that sweeps the joints' ranges.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def spline_noise(rng: np.random.Generator, steps: int, dims: int, knots: int = 10, horizon: int = 100,
                 scale: float = 1.0) -> np.ndarray:
    """(steps, dims) smooth noise; each block of ``horizon`` steps has its own ``knots`` random knots."""
    out = []
    for _ in range(-(-steps // horizon)):
        t = np.linspace(0, horizon, knots)
        values = rng.normal(0.0, scale, (knots, dims))
        out.append(CubicSpline(t, values, axis=0)(np.arange(horizon)))
    return np.concatenate(out)[:steps]


class SplineController:
    """Random spline joint-velocity commands, clipped to [-1, 1]."""

    name = "spline"

    def __init__(self, num_joints: int, steps: int = 100, knots: int = 10, scale: float = 0.6):
        self.num_joints, self.steps, self.knots, self.scale = num_joints, steps, knots, scale
        self._plan = np.zeros((0, num_joints))
        self._t = 0

    def reset(self, seed: int | None = None) -> None:
        rng = np.random.default_rng(seed)
        self._plan = np.clip(spline_noise(rng, self.steps, self.num_joints, self.knots, self.steps, self.scale), -1, 1)
        self._t = 0

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        action = self._plan[min(self._t, len(self._plan) - 1)]
        self._t += 1
        return action


class ZeroController:
    """Holds every joint still: the "do nothing" reference for learning tests."""

    name = "zero"

    def __init__(self, num_joints: int):
        self.num_joints = num_joints

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        return np.zeros(self.num_joints)

"""A terrain instance: a spec laid out at one feature height and seed, as axis-aligned static boxes.

The boxes are the single source of truth: the physics (``pybullet_terrain``), the exact height lookup
(``Terrain.height_at``), the raster the heightmap samples (``Terrain.grid``) and the mesh (``mesh``) are all
derived from them, so what the robot feels, sees and what the viewer draws cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from modbot.terrain.draws import is_draw
from modbot.terrain.spec import TerrainError, TerrainSpec, load_terrain_spec

MAX_HEIGHT_CM = 30.0
GRID_RESOLUTION = 0.02  # m; the 2 cm curriculum step and the 20 mm foot radius both span a cell or more
_EDGE_TOL = 1e-9  # a box edge on a cell centre counts as covering it


@dataclass(frozen=True)
class HeightGrid:
    """Terrain heights sampled at cell centres: cell (i, j) is at (x0 + i*resolution, y0 + j*resolution).

    It carries a one-cell ring of ground (height 0) around the terrain, so lookups clamped to the grid
    return ground beyond it, as the infinite physics plane does.
    """

    heights: np.ndarray  # float32 (nx, ny), m
    x0: float
    y0: float
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape


class Terrain:
    """Boxes ``[xmin, xmax, ymin, ymax, zmin, zmax]`` (m, standing on z=0) for one spec, height and seed."""

    def __init__(self, spec: TerrainSpec, height_cm: float, seed: int, boxes: np.ndarray):
        self.spec = spec
        self.height_cm = float(height_cm)
        self.seed = int(seed)
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 6)
        boxes.setflags(write=False)
        self.boxes = boxes

    @property
    def key(self) -> str:
        return f"{self.spec.name}-{self.height_cm:g}cm-s{self.seed}"

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the terrain, m."""
        half = self.spec.width / 2
        return self.spec.x_min, self.spec.x_max, -half, half

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Exact ground height at world (x, y): the highest box top over the point, 0 elsewhere."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        if len(self.boxes) == 0:
            return np.zeros(x.shape)
        px, py = x[..., None], y[..., None]
        b = self.boxes
        inside = (px >= b[:, 0]) & (px <= b[:, 1]) & (py >= b[:, 2]) & (py <= b[:, 3])
        return np.where(inside, b[:, 5], 0.0).max(axis=-1, initial=0.0)

    @cached_property
    def grid(self) -> HeightGrid:
        """The boxes rasterised at ``GRID_RESOLUTION``; each box paints its index range at once."""
        res = GRID_RESOLUTION
        x_min, x_max, y_min, y_max = self.extent
        x0, y0 = x_min - res, y_min - res
        nx = int(round((x_max - x_min) / res)) + 3
        ny = int(round((y_max - y_min) / res)) + 3
        heights = np.zeros((nx, ny), dtype=np.float32)
        for xmin, xmax, ymin, ymax, _, zmax in self.boxes:
            i0, i1 = _cell_range(xmin, xmax, x0, res, nx)
            j0, j1 = _cell_range(ymin, ymax, y0, res, ny)
            block = heights[i0:i1, j0:j1]
            np.maximum(block, np.float32(zmax), out=block)
        heights.setflags(write=False)
        return HeightGrid(heights=heights, x0=x0, y0=y0, resolution=res)

    @cached_property
    def feature_edges(self) -> np.ndarray:
        """World x a body must pass to have got past each feature, in order: each riser's front (stairs, curb),
        each block's back edge (curbs: up and down again), each step of both halves (staggered: the later, right
        half's riser)."""
        b = self.boxes
        if len(b) == 0:
            return np.zeros(0)
        if self.spec.type == "curbs":
            edges = b[:, 1]
        elif self.spec.type == "staggered":
            edges = b[b[:, 3] <= 0.0, 0]
        else:
            edges = b[:, 0]
        return np.sort(edges)

    def features_passed(self, x_start: float, x_end: float) -> int:
        """How many features (``feature_edges``) lie between a body's start and end x: the risers or blocks an
        episode got past."""
        edges = self.feature_edges
        return int(np.count_nonzero((edges > x_start) & (edges <= x_end)))

    def __repr__(self) -> str:
        return f"Terrain({self.key}, {len(self.boxes)} boxes)"


def _cell_range(lo: float, hi: float, origin: float, res: float, n: int) -> tuple[int, int]:
    """Half-open index range of the cells whose centres lie in [lo, hi]."""
    start = int(np.ceil((lo - origin) / res - _EDGE_TOL))
    stop = int(np.floor((hi - origin) / res + _EDGE_TOL)) + 1
    return max(start, 0), min(stop, n)


def make_terrain(spec_or_name: TerrainSpec | str | Path, height_cm: float, seed: int = 0) -> Terrain:
    """Lay out a terrain with features up to ``height_cm`` (the curriculum level), jittered by ``seed``.

    A drawn instance's seed (``modbot.terrain.draws``) also moves the features ``spec.start_jitter`` or less
    further ahead, drawn from a stream of its own, so that the riser heights of a seed do not depend on it."""
    spec = spec_or_name if isinstance(spec_or_name, TerrainSpec) else load_terrain_spec(spec_or_name)
    if not 0.0 <= height_cm <= MAX_HEIGHT_CM:
        raise TerrainError(f"height_cm = {height_cm}: must be in [0, {MAX_HEIGHT_CM:g}] cm")
    if spec.type == "flat" or height_cm == 0:
        return Terrain(spec, height_cm, seed, np.zeros((0, 6)))
    rng = np.random.default_rng(seed)
    height = height_cm / 100.0
    layout = {"stairs": _stairs, "curbs": _curbs, "staggered": _staggered, "curb": _curb}[spec.type]
    placed = spec
    if spec.start_jitter > 0 and is_draw(seed):
        offset = float(np.random.default_rng([int(seed), 1]).uniform(0.0, spec.start_jitter))
        placed = spec.model_copy(update={"start_x": spec.start_x + offset})
    return Terrain(spec, height_cm, seed, layout(placed, height, rng))


def _feature_heights(spec: TerrainSpec, height: float, count: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform((1.0 - spec.height_jitter) * height, height, size=count)


def _flight(spec: TerrainSpec, height: float, rng: np.random.Generator, start: float,
            ymin: float, ymax: float) -> np.ndarray:
    """A flight of ``spec.steps`` ascending steps from ``start``; the last tread runs to the terrain's end."""
    fronts = start + spec.tread * np.arange(spec.steps)
    fronts = fronts[fronts < spec.x_max]
    backs = np.append(fronts[1:], spec.x_max)
    tops = np.cumsum(_feature_heights(spec, height, len(fronts), rng))
    n = len(fronts)
    return np.column_stack([fronts, backs, np.full(n, ymin), np.full(n, ymax), np.zeros(n), tops])


def _stairs(spec: TerrainSpec, height: float, rng: np.random.Generator) -> np.ndarray:
    half = spec.width / 2
    return _flight(spec, height, rng, spec.start_x, -half, half)


def _curbs(spec: TerrainSpec, height: float, rng: np.random.Generator) -> np.ndarray:
    fronts = np.arange(spec.start_x, spec.x_max - spec.length + _EDGE_TOL, spec.period)
    n, half = len(fronts), spec.width / 2
    tops = _feature_heights(spec, height, n, rng)
    return np.column_stack([fronts, fronts + spec.length, np.full(n, -half), np.full(n, half), np.zeros(n), tops])


def _curb(spec: TerrainSpec, height: float, rng: np.random.Generator) -> np.ndarray:
    """One riser at start_x; its top (a pavement) runs to the terrain's end."""
    half = spec.width / 2
    top = _feature_heights(spec, height, 1, rng)[0]
    return np.array([[spec.start_x, spec.x_max, -half, half, 0.0, top]])


def _staggered(spec: TerrainSpec, height: float, rng: np.random.Generator) -> np.ndarray:
    """Left half (y > 0) steps at start_x + k*tread, right half ``stagger`` later, with shared riser heights."""
    half = spec.width / 2
    state = rng.bit_generator.state
    left = _flight(spec, height, rng, spec.start_x, 0.0, half)
    rng.bit_generator.state = state  # replay the same riser heights on the right half
    right = _flight(spec, height, rng, spec.start_x + spec.stagger, -half, 0.0)
    return np.concatenate([left, right])

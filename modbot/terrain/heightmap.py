"""The policy's local terrain observation: a 21 x 21 grid over 1.5 m x 1.5 m around the body.

As in the paper, the grid is aligned with the body's heading (yaw only, so it stays level when the body rolls
or pitches) and holds terrain height minus body z. Two samplers share this definition: ``sample_heightmap``
(numpy, for simulation rollouts, here) and ``modbot.learn.height_grid.TorchHeightGrid.sample`` (batched and
differentiable in the pose, for planning through a learned model whose predicted body pose moves the map).
Both interpolate the rasterised ``HeightGrid`` bilinearly and read ground (0) beyond it.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from modbot.terrain.geometry import HeightGrid

HEIGHTMAP_POINTS = 21
HEIGHTMAP_EXTENT = 1.5  # m, side of the square
HEIGHTMAP_SPACING = HEIGHTMAP_EXTENT / (HEIGHTMAP_POINTS - 1)  # 0.075 m


def heightmap_offsets() -> np.ndarray:
    """Body-frame (x forward, y left) offsets of the points, (21, 21, 2); [i, j] grows in x with i, in y with j."""
    axis = np.linspace(-HEIGHTMAP_EXTENT / 2, HEIGHTMAP_EXTENT / 2, HEIGHTMAP_POINTS)
    return np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1)


_OFFSETS = heightmap_offsets().reshape(-1, 2)
_SCALARS = (float, int, np.floating, np.integer)


@lru_cache(maxsize=8)
def _scaled_offsets(resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The point offsets in grid cells, contiguous per axis."""
    return _OFFSETS[:, 0] / resolution, _OFFSETS[:, 1] / resolution


def sample_heightmap(grid: HeightGrid, x, y, yaw, z) -> np.ndarray:
    """Heightmap(s) at body pose(s): scalars give (21, 21); arrays of a common shape S give S + (21, 21).

    Rollouts call it every control step, so it is written for speed: tens of microseconds per pose.
    """
    if all(isinstance(v, _SCALARS) for v in (x, y, yaw, z)):  # one pose: plain floats keep the overhead low
        shape = ()
        c, s = math.cos(yaw), math.sin(yaw)
    else:
        x, y, yaw, z = (np.asarray(v, dtype=np.float64) for v in (x, y, yaw, z))
        shape = np.broadcast_shapes(x.shape, y.shape, yaw.shape, z.shape)
        x, y, yaw, z = (np.broadcast_to(v, shape).reshape(-1, 1) for v in (x, y, yaw, z))
        c, s = np.cos(yaw), np.sin(yaw)
    nx, ny = grid.heights.shape
    ox, oy = _scaled_offsets(grid.resolution)
    gx = (x - grid.x0) / grid.resolution + c * ox - s * oy
    gy = (y - grid.y0) / grid.resolution + s * ox + c * oy
    # Clamping the continuous index first keeps the weights in [0, 1]: beyond the grid the edge (ground) is read.
    np.minimum(np.maximum(gx, 0, out=gx), nx - 1, out=gx)  # np.clip is slower
    np.minimum(np.maximum(gy, 0, out=gy), ny - 1, out=gy)
    i = np.minimum(np.floor(gx), nx - 2)
    j = np.minimum(np.floor(gy), ny - 2)
    fx, fy = gx - i, gy - j
    k = (i * ny + j).astype(np.intp)
    flat = grid.heights.ravel()
    h00, h01 = flat[k], flat[k + 1]
    h10, h11 = flat[k + ny], flat[k + ny + 1]
    low = h00 + fy * (h01 - h00)
    high = h10 + fy * (h11 - h10)
    h = low + fx * (high - low) - z
    return h.reshape(shape + (HEIGHTMAP_POINTS, HEIGHTMAP_POINTS))

"""The policy's local terrain observation: a 21 x 21 grid over 1.5 m x 1.5 m around the body.

As in the paper, the grid is aligned with the body's heading (yaw only, so it stays level when the body rolls
or pitches) and holds terrain height minus body z. Two samplers share one definition:
``sample_heightmap`` (numpy, for simulation rollouts) and ``TorchHeightGrid.sample`` (batched and
differentiable in the pose, for planning through a learned model whose predicted body pose moves the map).
Both interpolate the rasterised ``HeightGrid`` bilinearly and read ground (0) beyond it.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch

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


class TorchHeightGrid:
    """A ``HeightGrid`` as a torch tensor, sampled in batches with gradients through the bilinear weights."""

    def __init__(self, grid: HeightGrid, device: torch.device | str | None = None,
                 dtype: torch.dtype = torch.float32):
        self.x0, self.y0, self.resolution = grid.x0, grid.y0, grid.resolution
        self.nx, self.ny = grid.heights.shape
        self.heights = torch.tensor(grid.heights, dtype=dtype, device=device).reshape(-1)
        self.offsets = torch.as_tensor(_OFFSETS / grid.resolution, dtype=dtype, device=device)

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> TorchHeightGrid:
        """Move in place (like a module) and return self."""
        self.heights = self.heights.to(device=device, dtype=dtype)
        self.offsets = self.offsets.to(device=device, dtype=dtype)
        return self

    def sample(self, x, y, yaw, z, detach_pose: bool = False) -> torch.Tensor:
        """Heightmaps at poses of shape S (tensors or numbers), shape S + (21, 21).

        The result is differentiable in x, y and yaw through the bilinear weights (zero where a point lies
        beyond the grid) and in z. ``detach_pose`` looks the terrain up without a graph (about 30 % cheaper
        in training); the gradient of the ``- z`` term is kept. float32 poses round positions to ~1e-6 m,
        which moves heights by < 1e-5 m on steps of 10 cm; pass float64 poses where that matters.
        """
        device = self.heights.device
        x, y, yaw, z = torch.broadcast_tensors(*(torch.as_tensor(v, device=device) for v in (x, y, yaw, z)))
        if detach_pose:
            with torch.no_grad():
                terrain = self._lookup(x, y, yaw)
        else:
            terrain = self._lookup(x, y, yaw)
        return terrain - z[..., None, None]

    def _lookup(self, x: torch.Tensor, y: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x, y, yaw = (v.reshape(-1, 1) for v in (x, y, yaw))
        ox, oy = self.offsets[:, 0], self.offsets[:, 1]  # in cells
        c, s = torch.cos(yaw), torch.sin(yaw)
        gx = (x - self.x0) / self.resolution + (c * ox - s * oy)  # few roundings at large magnitude, for fp32
        gy = (y - self.y0) / self.resolution + (s * ox + c * oy)
        gx = gx.clamp(0, self.nx - 1)  # as in sample_heightmap; no gradient beyond the grid
        gy = gy.clamp(0, self.ny - 1)
        i = gx.detach().floor().clamp(max=self.nx - 2)
        j = gy.detach().floor().clamp(max=self.ny - 2)
        fx, fy = gx - i, gy - j
        k = i.long() * self.ny + j.long()
        h = self.heights
        h00, h01 = h[k], h[k + 1]
        h10, h11 = h[k + self.ny], h[k + self.ny + 1]
        low = h00 + fy * (h01 - h00)
        high = h10 + fy * (h11 - h10)
        out = low + fx * (high - low)
        return out.reshape(shape + (HEIGHTMAP_POINTS, HEIGHTMAP_POINTS))

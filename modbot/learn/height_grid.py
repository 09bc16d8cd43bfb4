"""The terrain grid as a torch tensor, for heightmaps along imagined rollouts.

The same 21 × 21 yaw-aligned grid as :func:`modbot.terrain.heightmap.sample_heightmap` (which the simulator uses),
batched and differentiable in the body pose: a learned model's predicted pose moves the map the policy sees.
"""

from __future__ import annotations

import torch

from modbot.terrain.geometry import HeightGrid
from modbot.terrain.heightmap import HEIGHTMAP_POINTS, heightmap_offsets


class TorchHeightGrid:
    """A ``HeightGrid`` as a torch tensor, sampled in batches with gradients through the bilinear weights."""

    def __init__(self, grid: HeightGrid, device: torch.device | str | None = None,
                 dtype: torch.dtype = torch.float32):
        self.x0, self.y0, self.resolution = grid.x0, grid.y0, grid.resolution
        self.nx, self.ny = grid.heights.shape
        self.heights = torch.tensor(grid.heights, dtype=dtype, device=device).reshape(-1)
        self.offsets = torch.as_tensor(heightmap_offsets().reshape(-1, 2) / grid.resolution, dtype=dtype,
                                       device=device)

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

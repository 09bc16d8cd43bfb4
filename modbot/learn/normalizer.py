"""Mean/std normalisers stored as buffers, so they travel with the owning module's ``state_dict``.

``Normalizer`` handles one feature vector; ``TypeNormalizers`` holds one per node type (body, leg, wheel), which
is what the modular networks use because every module of a type shares its network and hence its statistics.
Statistics can be fitted in one go (``fit``) or accumulated over chunks (``update``, Chan et al.'s parallel
mean/variance update), and are floored at ``min_std`` so constant features do not explode.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn


class Normalizer(nn.Module):
    """``normalize(x) = (x - mean) / max(std, min_std)`` over the last dimension."""

    def __init__(self, size: int, min_std: float = 1e-4):
        super().__init__()
        self.size = size
        self.min_std = float(min_std)
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("std", torch.ones(size))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("_m2", torch.zeros(size, dtype=torch.float64))

    def set(self, mean: Tensor, std: Tensor) -> Normalizer:
        """Fixed statistics (e.g. from the catalog), not learned from data."""
        self.mean.copy_(torch.as_tensor(mean, dtype=self.mean.dtype))
        self.std.copy_(torch.as_tensor(std, dtype=self.std.dtype).clamp_min(self.min_std))
        self.count.fill_(0)
        self._m2.zero_()
        return self

    @torch.no_grad()
    def fit(self, x: Tensor) -> Normalizer:
        """Replace the statistics with those of ``x`` (``(..., size)``)."""
        self.count.fill_(0)
        self._m2.zero_()
        return self.update(x)

    @torch.no_grad()
    def update(self, x: Tensor) -> Normalizer:
        """Merge the statistics of a new chunk ``x`` (``(..., size)``) into the running ones."""
        x = x.reshape(-1, self.size).to(torch.float64)
        x = x[torch.isfinite(x).all(dim=1)]
        n = x.shape[0]
        if n == 0:
            return self
        batch_mean = x.mean(0)
        batch_m2 = ((x - batch_mean) ** 2).sum(0)
        total = self.count + n
        old_mean = self.mean.to(torch.float64) if self.count > 0 else torch.zeros_like(batch_mean)
        delta = batch_mean - old_mean
        new_mean = old_mean + delta * (n / total)
        self._m2.copy_(self._m2 + batch_m2 + delta ** 2 * (self.count * n / total))
        self.count.copy_(total)
        self.mean.copy_(new_mean.to(self.mean.dtype))
        var = self._m2 / total
        self.std.copy_(var.sqrt().clamp_min(self.min_std).to(self.std.dtype))
        return self

    def normalize(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, z: Tensor) -> Tensor:
        return z * self.std + self.mean

    def forward(self, x: Tensor) -> Tensor:
        return self.normalize(x)

    def extra_repr(self) -> str:
        return f"size={self.size}, min_std={self.min_std}, count={int(self.count)}"


class TypeNormalizers(nn.Module):
    """One :class:`Normalizer` per node type; types with size 0 are skipped."""

    def __init__(self, sizes: Mapping[str, int], min_std: float = 1e-4):
        super().__init__()
        self.items = nn.ModuleDict({t: Normalizer(n, min_std) for t, n in sizes.items() if n > 0})

    def __getitem__(self, node_type: str) -> Normalizer:
        return self.items[node_type]

    def __contains__(self, node_type: str) -> bool:
        return node_type in self.items

    def normalize(self, x: Mapping[str, Tensor]) -> dict[str, Tensor]:
        return {t: (self.items[t].normalize(v) if t in self.items else v) for t, v in x.items()}

    def denormalize(self, z: Mapping[str, Tensor]) -> dict[str, Tensor]:
        return {t: (self.items[t].denormalize(v) if t in self.items else v) for t, v in z.items()}

    @torch.no_grad()
    def fit(self, x: Mapping[str, Tensor]) -> TypeNormalizers:
        """Fit the types present in ``x`` that have at least one row; others keep their statistics."""
        for t, v in x.items():
            if t in self.items and v.numel():
                self.items[t].fit(v)
        return self

    @torch.no_grad()
    def update(self, x: Mapping[str, Tensor]) -> TypeNormalizers:
        for t, v in x.items():
            if t in self.items and v.numel():
                self.items[t].update(v)
        return self

"""Terrain draws: which seed lays out which terrain instance, kept apart by what the instance is for.

A terrain instance is ``make_terrain(spec, height, seed)``: the seed draws its riser heights and, for a drawn
instance, where its features start. Seeds fall into disjoint ranges:

- below ``DRAW_BASE``: a *fixed* instance a user or a protocol names (the paper's protocol lays every episode of
  a row on the instance of its ``--seed``; the ``paper`` preset trains on the instance of its run seed);
- ``train``, ``select`` and ``eval`` blocks above it: the fresh instances a training run draws for its data and
  curriculum checks, those its final selection re-runs candidates on, and those an evaluation gives its episodes.

A draw's seed is ``block(purpose) + stream * STREAM_SIZE + index`` with ``0 <= index < STREAM_SIZE``; the blocks
never overlap, so no evaluation draw can be an instance any training, validation or selection used, whatever the
seeds (``purpose_of`` tells which block a seed lies in; ``tests/test_terrain_draws.py`` checks both sides).
"""

from __future__ import annotations

from typing import Literal

Purpose = Literal["train", "select", "eval"]
PURPOSES: tuple[Purpose, ...] = ("train", "select", "eval")
STREAM_SIZE = 1 << 24  # draws per stream (a run seed, an evaluation seed)
STREAMS = 1 << 24  # streams per purpose; a stream number is taken modulo this
BLOCK_SIZE = STREAM_SIZE * STREAMS
DRAW_BASE = BLOCK_SIZE  # seeds below are fixed instances


def draw_seed(purpose: Purpose, stream: int, index: int) -> int:
    """The seed of draw ``index`` of ``stream`` (a run's or an evaluation's seed) for ``purpose``."""
    if purpose not in PURPOSES:
        raise ValueError(f"terrain draw purpose {purpose!r}: allowed: {', '.join(PURPOSES)}")
    if not 0 <= int(index) < STREAM_SIZE:
        raise ValueError(f"terrain draw index {index}: must be in [0, {STREAM_SIZE})")
    return DRAW_BASE + PURPOSES.index(purpose) * BLOCK_SIZE + (int(stream) % STREAMS) * STREAM_SIZE + int(index)


def purpose_of(seed: int) -> Purpose | None:
    """The purpose whose block holds ``seed``; None for a fixed instance's seed (below ``DRAW_BASE``)."""
    seed = int(seed)
    if seed < DRAW_BASE:
        return None
    block = (seed - DRAW_BASE) // BLOCK_SIZE
    if block >= len(PURPOSES):
        raise ValueError(f"terrain seed {seed}: above every draw block")
    return PURPOSES[block]


def is_draw(seed: int) -> bool:
    """A drawn instance (its features also start at a drawn offset, ``TerrainSpec.start_jitter``)."""
    return purpose_of(seed) is not None

"""Each limb's own view of the terrain: a small square of heightmap cells around where it meets the ground.

The body's CNN sees the whole 21 × 21 map, but a limb only learns of the riser in front of its foot through one
32-wide body message per control step. ``GNNConfig.limb_patch = k`` hands every limb the ``k × k`` cells of the
same body-aligned heightmap nearest its nominal ground contact instead, appended to its input: the foot at the
joints' nominal angles for a leg (port radius + upper link, 0.45 m from the body centre), the axle at steer 0 for a
wheel. The cells are fixed per (limb type, port), so the lookup is one gather and stays differentiable in the
heightmap (hence in the model-predicted pose). The patch keeps the map's axes (x forward, y left) on every port,
so a leg on any port sees "higher ahead" the same way; mirrored ports see mirrored cells, which keeps a mirror
policy's two halves consistent (``mirror_heightmap`` flips the columns and ``TWIN_PORT`` swaps the ports).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.design.design import NUM_PORTS
from modbot.learn.graph import LIMB_TYPES

HEIGHTMAP_POINTS = 21
HEIGHTMAP_EXTENT = 1.5
"""Grid side in points and in m, as ``modbot.terrain.heightmap`` samples it: the learning core's one copy
(``networks`` uses it too), restated so that the core does not import the PyBullet side of ``modbot.terrain``; a
test holds them equal."""
HEIGHTMAP_SPACING = HEIGHTMAP_EXTENT / (HEIGHTMAP_POINTS - 1)

PATCH_SCALE = 0.1
"""m per unit of patch input: heights relative to the body (about −0.2 m under a standing foot) enter in
decimetres, of order one like the normalised state inputs."""


def contact_radius(limb_type: str) -> float:
    """Distance from the body centre to the limb's nominal ground contact, m."""
    body = CATALOG.body
    if limb_type == "leg":  # shoulder at 0 keeps the upper link radial; the knee at π/2 drops the lower one
        return body.port_radius + CATALOG.leg.upper_length
    if limb_type == "wheel":
        return body.port_radius + CATALOG.wheel.axle_offset
    raise KeyError(f"unknown limb type {limb_type!r}; known: {', '.join(LIMB_TYPES)}")


def patch_cells(limb_type: str, side: int) -> Tensor:
    """``(NUM_PORTS, side²)`` flat indices into one 21 × 21 heightmap: the ``side × side`` cells centred on the
    cell nearest the limb's nominal contact on each (0-based) port, moved inwards where they would leave the map."""
    if side < 1 or side % 2 == 0 or side > HEIGHTMAP_POINTS:
        raise ValueError(f"limb_patch: expected an odd side between 1 and {HEIGHTMAP_POINTS}, got {side}")
    r, half = contact_radius(limb_type), side // 2
    offsets = torch.arange(side) - half
    rows = []
    for port in CATALOG.body.ports[:NUM_PORTS]:
        centre = []
        for coord in (r * math.cos(port.angle), r * math.sin(port.angle)):
            cell = round((coord + HEIGHTMAP_EXTENT / 2) / HEIGHTMAP_SPACING)
            centre.append(min(max(cell, half), HEIGHTMAP_POINTS - 1 - half))
        i = centre[0] + offsets
        j = centre[1] + offsets
        rows.append((i[:, None] * HEIGHTMAP_POINTS + j[None, :]).reshape(-1))
    return torch.stack(rows)


def flat_patch_index(limb_body: Tensor, limb_port: Tensor, cells: Tensor) -> Tensor:
    """``(limbs, side²)`` indices into the flattened batch of heightmaps: the cells of the limbs whose body rows
    are ``limb_body`` and ports ``limb_port`` (``cells`` from :func:`patch_cells`). Fixed for a graph, so the
    inference path builds it once."""
    return limb_body.unsqueeze(1) * HEIGHTMAP_POINTS ** 2 + cells[limb_port]


def limb_patches(heightmap: Tensor, index: Tensor, clip: float) -> Tensor:
    """``(B, 21, 21)`` or ``(B, 441)`` heightmaps -> ``(limbs, side²)`` patch inputs at ``index`` (from
    :func:`flat_patch_index`), clipped to ±``clip`` m and scaled by :data:`PATCH_SCALE`."""
    values = heightmap.reshape(-1).index_select(0, index.reshape(-1)).view(index.shape)
    return values.clamp(-clip, clip) / PATCH_SCALE

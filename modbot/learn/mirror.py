"""Left-right mirror images (the reflection y -> -y of world and body) of states, observations, actions and
heightmaps, per node and for whole designs.

Why: the three training designs are left-right symmetric and so are the terrains' features across the course, yet
a policy that cannot see its yaw loses most of its distance by turning (measured before the mirror existed). A network
made to commute with this reflection (``PolicyConfig.mirror``) cannot prefer one side, and mirrored copies of the
data (``ModelTrainConfig.mirror_data``) show the model both.

Per node, in raw units (``modbot.sim.layout`` order), ``mirrored = offset + sign * value``:

- body: y, roll, yaw, vy, wx and wz change sign (positions and linear velocities are vectors, the roll and yaw
  angles and the angular velocity pseudo-vectors under a reflection);
- a leg moves to its port's twin (``Port.mirror``); its hip angle h becomes π − h (twin hip frames are mirror
  images turned by π about z, see ``modbot.design.urdf``) and its hip velocity changes sign; shoulder and knee,
  which turn about axes lying in the mirror plane's image, keep theirs;
- a wheel moves to its twin port; its steer angle, steer velocity and drive velocity change sign.

Actions are joint-velocity targets and follow their joints' velocities. The heightmap grid is symmetric in y
(``modbot.terrain.heightmap_offsets``), so its mirror image is the grid flipped along its second index.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache, lru_cache

import torch
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.design.design import NUM_PORTS, Design
from modbot.learn.graph import LIMB_TYPES, GraphBatch, compile_batch, compile_design
from modbot.sim.layout import ACTION_FIELDS, BODY_OBS, STATE_FIELDS

_FLIPPED = {"y", "roll", "yaw", "vy", "wx", "wz", "hip", "d_hip", "steer", "d_steer", "d_drive", "drive"}
_OFFSET = {("leg", "hip"): math.pi}  # the hip's mirror image is pi - h


def _affine(node_type: str, fields: tuple[str, ...], offsets: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
    signs = tuple(-1.0 if f in _FLIPPED else 1.0 for f in fields)
    shift = tuple(_OFFSET.get((node_type, f), 0.0) if offsets else 0.0 for f in fields)
    return signs, shift


# (sign, offset) per node type of each vector kind; actions are velocities, so they get no offset.
STATE_MAP = {t: _affine(t, f, True) for t, f in STATE_FIELDS.items()}
OBSERVATION_MAP = {"body": _affine("body", BODY_OBS, True), "leg": STATE_MAP["leg"], "wheel": STATE_MAP["wheel"]}
ACTION_MAP = {t: _affine(t, f, False) for t, f in ACTION_FIELDS.items()}
TWIN_PORT = tuple(CATALOG.body.ports[i].mirror - 1 for i in range(NUM_PORTS))
"""0-based port index -> its twin's."""


def mirror_values(values: Tensor, node_type: str, kind: str = "state") -> Tensor:
    """``(..., size)`` values of one node type -> their mirror image; ``kind``: state, observation or action."""
    table = {"state": STATE_MAP, "observation": OBSERVATION_MAP, "action": ACTION_MAP}[kind]
    signs, shift = table[node_type]
    if values.shape[-1] != len(signs):
        raise ValueError(f"mirror of {node_type} {kind}: expected last dimension {len(signs)}, "
                         f"got shape {tuple(values.shape)}")
    return values.new_tensor(shift) + values.new_tensor(signs) * values


def mirror_heightmap(heightmap: Tensor) -> Tensor:
    """``(..., 21, 21)`` body-frame heightmaps ([i, j]: x with i, y with j) -> mirror images."""
    return heightmap.flip(-1)


@cache
def _flat_map(ports: str, kind: str) -> tuple[Tensor, Tensor, Tensor]:
    """For the flat vectors of design ``ports``: (gather index, sign, offset) giving the mirrored design's vector."""
    graph = compile_design(ports)
    twin_graph = compile_design(graph.design.mirrored())
    layout, twin_layout = graph.layout, twin_graph.layout
    slices = layout.state_slices if kind == "state" else layout.action_slices
    twin_slices = twin_layout.state_slices if kind == "state" else twin_layout.action_slices
    size = slices[-1].stop
    index, sign, offset = torch.zeros(size, dtype=torch.long), torch.ones(size), torch.zeros(size)
    table = STATE_MAP if kind == "state" else ACTION_MAP
    node_at_port = {n.port: n.index for n in twin_graph.design.nodes}
    for node in graph.design.nodes:
        if node.type == "body":
            target = 0
        else:
            target = node_at_port[TWIN_PORT[node.port - 1] + 1]
        src, dst = slices[node.index], twin_slices[target]
        if src.stop == src.start:
            continue
        index[dst] = torch.arange(src.start, src.stop)
        s, o = table[node.type]
        sign[dst], offset[dst] = torch.tensor(s), torch.tensor(o)
    return index, sign, offset


def mirror_design(design: Design | str) -> Design:
    """The design with every module on its twin port."""
    return compile_design(design).design.mirrored()


def mirror_flat(design: Design | str, flat: Tensor, kind: str = "state") -> Tensor:
    """``(..., S)`` states (or ``kind="action"``: ``(..., A)`` actions) of ``design`` -> the mirror images, in the
    layout of :func:`mirror_design` (``design`` itself when it is left-right symmetric)."""
    if kind not in ("state", "action"):
        raise ValueError(f"mirror_flat: kind must be 'state' or 'action', got {kind!r}")
    index, sign, offset = _flat_map(compile_design(design).design.to_string(), kind)
    if flat.shape[-1] != index.numel():
        raise ValueError(f"mirror_flat of {compile_design(design).design.to_string()}: expected last dimension "
                         f"{index.numel()} ({kind}), got shape {tuple(flat.shape)}")
    return offset.to(flat) + sign.to(flat) * flat[..., index.to(flat.device)]


@lru_cache(maxsize=256)
def mirror_doubled(graph: GraphBatch) -> GraphBatch:
    """``graph`` followed by its mirror image, for a network that runs a batch and its mirror in one call.

    Every type has twice the rows: the first half is ``graph``'s, the second holds the same modules in the same
    row order, each on its twin port. Only the network's view (rows, edges, ports, limb counts) is meaningful;
    ``graphs``/``sizes`` list ``graph``'s twice, so pack and unpack the halves with ``graph`` itself. Cached per
    batch object (``compile_batch`` returns one object per designs and sizes).
    """
    doubled = compile_batch(list(graph.graphs) * 2, list(graph.sizes) * 2, device=graph.device)
    twin = torch.tensor(TWIN_PORT, dtype=torch.long, device=graph.device)
    ports = {t: torch.cat([graph.limb_port[t], twin[graph.limb_port[t]]]) for t in LIMB_TYPES}
    return dataclasses.replace(doubled, limb_port=ports)

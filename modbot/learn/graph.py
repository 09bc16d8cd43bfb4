"""Design graphs compiled for the networks: per-type index tensors, edges, and flat <-> per-node conversions.

Two levels:

- :class:`DesignGraph` (``compile_design``): one design, no batch. For each node type it holds the node indices of
  that type, their ports, and where their state/action entries live in the design's flat vectors
  (``modbot.sim.layout`` order: body first, then filled ports 1..6). ``split_state``/``join_state`` (and the action
  twins) turn a flat ``(B, S)`` tensor into ``{type: (B, n_type, size)}`` and back.

- :class:`GraphBatch` (``compile_batch``): several designs, each with its own sub-batch size, *packed* so that the
  networks run every node of one type, across all designs and samples, as ONE batched matmul.

Packed layout ("NodeTensors"): a dict ``{node type: Tensor (rows of that type, features)}``. Rows are ordered
design-major, then sample, then node in port order: for design ``d`` with sub-batch ``B_d`` and ``n`` legs, its leg
rows are ``leg_offset[d] : leg_offset[d] + B_d * n`` and reshape to ``(B_d, n, features)``. There is exactly one
body row per sample, so "per-sample" quantities are ``(N_body,)`` tensors indexed like the body rows.
``limb_body[type]`` maps each limb row to its body row (the graph edges in packed form) and ``limb_port[type]``
to its port (0..5).

Why packing rather than a Python list of per-design sub-batches through the networks: one matmul per type per
layer whatever the number of designs (mixing designs costs only the pack/unpack gathers), and all reward and
rollout code sees a single batch. Data at rest (datasets, buffers) stays per design as flat tensors; pack at the
boundary with ``GraphBatch.pack_state`` / ``pack_action`` / ``pack_nodes`` and unpack with the ``unpack_*`` twins.

Any catalog design works, including ones never trained on; types absent from a batch get zero-row tensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache, cache
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from modbot.design.design import NODE_TYPES, NUM_PORTS, Design
from modbot.sim.layout import DesignLayout, action_size, state_size

LIMB_TYPES: tuple[str, ...] = ("leg", "wheel")
NodeTensors = dict[str, Tensor]
"""Packed per-type node data: ``{node type: (rows of that type in the batch, features)}``."""


def _as_design(design: Design | str) -> Design:
    return Design.from_string(design) if isinstance(design, str) else design


@dataclass(frozen=True, eq=False)
class DesignGraph:
    """One design compiled to index tensors (CPU, long)."""

    design: Design
    layout: DesignLayout
    node_types: tuple[str, ...]
    type_nodes: dict[str, Tensor]
    """node indices (into ``design.nodes``) of each type, in port order; every type in NODE_TYPES is a key."""
    type_ports: dict[str, Tensor]
    """port index 0..5 of each node of a type (the body gets -1)."""
    state_index: dict[str, Tensor]
    """``(n_type, state_size(type))`` positions in the flat state vector."""
    action_index: dict[str, Tensor]
    """``(n_limb_type, action_size(type))`` positions in the flat action vector (limb types only)."""
    edges: Tensor
    """``(2, E)`` (body node, limb node) pairs, as ``design.edges``."""
    _state_inverse: Tensor = field(repr=False)
    _action_inverse: Tensor = field(repr=False)

    @property
    def num_nodes(self) -> int:
        return len(self.node_types)

    @property
    def state_dim(self) -> int:
        return self.layout.state_dim

    @property
    def action_dim(self) -> int:
        return self.layout.action_dim

    def count(self, node_type: str) -> int:
        return int(self.type_nodes[node_type].numel())

    # --- flat <-> per node (one design, batch dims in front) ---------------------------------------------------
    def split_state(self, flat: Tensor) -> dict[str, Tensor]:
        """``(..., S)`` -> ``{type: (..., n_type, state_size)}``."""
        _check_last(flat, self.state_dim, "state", self.design)
        return {t: flat[..., idx.to(flat.device)] for t, idx in self.state_index.items()}

    def join_state(self, parts: dict[str, Tensor]) -> Tensor:
        """Inverse of :meth:`split_state`."""
        return _join(parts, self.state_index, self._state_inverse)

    def split_action(self, flat: Tensor) -> dict[str, Tensor]:
        """``(..., A)`` -> ``{limb type: (..., n_type, action_size)}``."""
        _check_last(flat, self.action_dim, "action", self.design)
        return {t: flat[..., idx.to(flat.device)] for t, idx in self.action_index.items()}

    def join_action(self, parts: dict[str, Tensor]) -> Tensor:
        return _join(parts, self.action_index, self._action_inverse)

    def batch(self, size: int, device: torch.device | str | None = None) -> GraphBatch:
        """This design alone with ``size`` samples."""
        return compile_batch([self.design], [size], device=device)


def _check_last(x: Tensor, size: int, what: str, design: Design) -> None:
    if x.shape[-1] != size:
        raise ValueError(f"{what} of design {design.to_string()}: expected last dimension {size}, "
                         f"got shape {tuple(x.shape)}")


def _join(parts: dict[str, Tensor], index: dict[str, Tensor], inverse: Tensor) -> Tensor:
    pieces = []
    for t, idx in index.items():
        if idx.numel():
            p = parts[t]
            pieces.append(p.reshape(*p.shape[:-2], -1))
    cat = torch.cat(pieces, dim=-1)
    return cat[..., inverse.to(cat.device)]


@cache
def _compile(ports_string: str) -> DesignGraph:
    design = Design.from_string(ports_string)
    layout = DesignLayout.of(design)
    nodes = design.nodes
    type_nodes, type_ports, s_index, a_index = {}, {}, {}, {}
    for t in NODE_TYPES:
        members = [n for n in nodes if n.type == t]
        type_nodes[t] = torch.tensor([n.index for n in members], dtype=torch.long)
        type_ports[t] = torch.tensor([n.port - 1 for n in members], dtype=torch.long)
        s_index[t] = torch.tensor([list(range(layout.state_slices[n.index].start,
                                               layout.state_slices[n.index].stop)) for n in members],
                                  dtype=torch.long).reshape(len(members), state_size(t))
        if t in LIMB_TYPES:
            a_index[t] = torch.tensor([list(range(layout.action_slices[n.index].start,
                                                   layout.action_slices[n.index].stop)) for n in members],
                                      dtype=torch.long).reshape(len(members), action_size(t))
    # The concatenation order used by _join (types in NODE_TYPES order, nodes in port order) -> flat order.
    s_order = torch.cat([s_index[t].reshape(-1) for t in NODE_TYPES])
    a_order = torch.cat([a_index[t].reshape(-1) for t in LIMB_TYPES])
    edges = torch.tensor(design.edges, dtype=torch.long).reshape(-1, 2).T.contiguous()
    return DesignGraph(design=design, layout=layout, node_types=tuple(n.type for n in nodes),
                       type_nodes=type_nodes, type_ports=type_ports, state_index=s_index, action_index=a_index,
                       edges=edges, _state_inverse=torch.argsort(s_order), _action_inverse=torch.argsort(a_order))


def compile_design(design: Design | str) -> DesignGraph:
    """Compile (cached per port string) one design: a :class:`Design` or a port string like ``"lwllwl"``."""
    return _compile(_as_design(design).to_string())


@dataclass(frozen=True, eq=False)
class GraphBatch:
    """Several designs with their sub-batch sizes, packed (see the module docstring)."""

    graphs: tuple[DesignGraph, ...]
    sizes: tuple[int, ...]
    rows: dict[str, int]
    """total packed rows per node type."""
    offsets: dict[str, tuple[int, ...]]
    """first packed row of each design, per type (``len(designs) + 1`` entries, last = total)."""
    limb_body: dict[str, Tensor]
    """body row of every limb row, per limb type."""
    limb_port: dict[str, Tensor]
    """port 0..5 of every limb row, per limb type."""
    body_design: Tensor
    """design index of every body row (= sample)."""
    limbs_per_sample: Tensor
    """``(N_body,)`` number of limbs of each sample's design (float)."""
    actions_per_sample: Tensor
    """``(N_body,)`` action entries of each sample's design (float)."""
    device: torch.device

    @property
    def designs(self) -> tuple[Design, ...]:
        return tuple(g.design for g in self.graphs)

    @property
    def num_designs(self) -> int:
        return len(self.graphs)

    @property
    def batch_size(self) -> int:
        """Samples in the batch (= body rows)."""
        return self.rows["body"]

    def present(self, node_type: str) -> bool:
        return self.rows[node_type] > 0

    def body_rows(self, d: int) -> slice:
        """Body rows (= samples) of design ``d``."""
        o = self.offsets["body"]
        return slice(o[d], o[d + 1])

    # --- per-sample reductions -----------------------------------------------------------------------------
    def sum_to_body(self, node_type: str, values: Tensor) -> Tensor:
        """Sum per-row ``values`` (rows of ``node_type``, ...) into their sample: ``(N_body, ...)``."""
        if node_type == "body":
            return values
        out = values.new_zeros((self.rows["body"],) + tuple(values.shape[1:]))
        if values.shape[0] == 0:
            return out
        return out.index_add(0, self.limb_body[node_type], values)

    def mean_over_actions(self, per_row: Callable[[str], Tensor]) -> Tensor:
        """``(N_body,)``: ``per_row(t)`` (one value per row of limb type ``t``, summed over that limb's action
        entries) summed over each sample's limbs and divided by its number of action entries, so designs with
        16 and 18 joints are on one scale."""
        return sum(self.sum_to_body(t, per_row(t)) for t in LIMB_TYPES) / self.actions_per_sample

    def design_mean(self, per_sample: Tensor) -> Tensor:
        """``(N_body, ...)`` -> ``(num_designs, ...)`` mean over each design's samples."""
        o = self.offsets["body"]
        return torch.stack([per_sample[o[d]:o[d + 1]].mean(0) for d in range(self.num_designs)])

    # --- packing ------------------------------------------------------------------------------------------
    def _pack(self, flats: Sequence[Tensor], kind: str) -> NodeTensors:
        if len(flats) != self.num_designs:
            raise ValueError(f"expected {self.num_designs} per-design tensors, got {len(flats)}")
        types = NODE_TYPES if kind == "state" else LIMB_TYPES
        out: NodeTensors = {}
        parts = []
        for g, b, flat in zip(self.graphs, self.sizes, flats):
            if flat.shape[0] != b:
                raise ValueError(f"design {g.design.to_string()}: expected {b} samples, got {flat.shape[0]}")
            parts.append(g.split_state(flat) if kind == "state" else g.split_action(flat))
        for t in types:
            width = state_size(t) if kind == "state" else action_size(t)
            pieces = [p[t].reshape(-1, width) for p in parts if p[t].shape[-2] > 0]
            out[t] = torch.cat(pieces) if pieces else flats[0].new_zeros((0, width))
        return out

    def _unpack(self, packed: NodeTensors, kind: str) -> list[Tensor]:
        types = NODE_TYPES if kind == "state" else LIMB_TYPES
        result = []
        for d, (g, b) in enumerate(zip(self.graphs, self.sizes)):
            parts = {}
            for t in types:
                n = g.count(t)
                o = self.offsets[t]
                parts[t] = packed[t][o[d]:o[d + 1]].reshape(b, n, packed[t].shape[-1])
            result.append(g.join_state(parts) if kind == "state" else g.join_action(parts))
        return result

    def pack_state(self, flats: Sequence[Tensor]) -> NodeTensors:
        """Per-design flat states ``[(B_d, S_d)]`` -> packed ``{type: (rows, state_size)}``."""
        return self._pack(flats, "state")

    def unpack_state(self, packed: NodeTensors) -> list[Tensor]:
        return self._unpack(packed, "state")

    def pack_action(self, flats: Sequence[Tensor]) -> NodeTensors:
        """Per-design flat actions ``[(B_d, A_d)]`` -> packed ``{limb type: (rows, action_size)}``."""
        return self._pack(flats, "action")

    def unpack_action(self, packed: NodeTensors) -> list[Tensor]:
        return self._unpack(packed, "action")

    def pack_nodes(self, per_design: Sequence[Tensor]) -> NodeTensors:
        """Per-design node tensors ``[(B_d, num_nodes_d, F)]`` (nodes in ``design.nodes`` order) -> packed."""
        out: NodeTensors = {}
        for t in NODE_TYPES:
            pieces = []
            for g, x in zip(self.graphs, per_design):
                idx = g.type_nodes[t]
                if idx.numel():
                    pieces.append(x[:, idx.to(x.device)].reshape(-1, x.shape[-1]))
            out[t] = torch.cat(pieces) if pieces else per_design[0].new_zeros((0, per_design[0].shape[-1]))
        return out

    def unpack_nodes(self, packed: NodeTensors) -> list[Tensor]:
        """Inverse of :meth:`pack_nodes`."""
        result = []
        for d, (g, b) in enumerate(zip(self.graphs, self.sizes)):
            width = packed["body"].shape[-1]
            x = packed["body"].new_zeros((b, g.num_nodes, width))
            for t in NODE_TYPES:
                idx = g.type_nodes[t]
                if idx.numel():
                    o = self.offsets[t]
                    x[:, idx.to(x.device)] = packed[t][o[d]:o[d + 1]].reshape(b, idx.numel(), width)
            result.append(x)
        return result

    def to(self, device: torch.device | str) -> GraphBatch:
        return compile_batch(self.designs, self.sizes, device=device)


def compile_batch(designs: Sequence[Design | str | DesignGraph], sizes: Sequence[int] | int,
                  device: torch.device | str | None = None) -> GraphBatch:
    """Pack designs with their sub-batch sizes (an int gives every design the same size). Cached."""
    graphs = tuple(d if isinstance(d, DesignGraph) else compile_design(d) for d in designs)
    if not graphs:
        raise ValueError("compile_batch: need at least one design")
    if isinstance(sizes, int):
        sizes = [sizes] * len(graphs)
    sizes = tuple(int(s) for s in sizes)
    if len(sizes) != len(graphs) or any(s < 0 for s in sizes):
        raise ValueError(f"compile_batch: need one non-negative size per design, got {sizes} for {len(graphs)}")
    dev = torch.device(device) if device is not None else torch.device("cpu")
    return _compile_batch(tuple(g.design.to_string() for g in graphs), sizes, str(dev))


@lru_cache(maxsize=256)
def _compile_batch(strings: tuple[str, ...], sizes: tuple[int, ...], device: str) -> GraphBatch:
    graphs = tuple(compile_design(s) for s in strings)
    dev = torch.device(device)
    rows, offsets = {}, {}
    for t in NODE_TYPES:
        o = [0]
        for g, b in zip(graphs, sizes):
            o.append(o[-1] + b * g.count(t))
        offsets[t] = tuple(o)
        rows[t] = o[-1]
    body_off = offsets["body"]
    limb_body, limb_port = {}, {}
    for t in LIMB_TYPES:
        bodies, ports = [], []
        for d, (g, b) in enumerate(zip(graphs, sizes)):
            n = g.count(t)
            bodies.append((body_off[d] + torch.arange(b)).repeat_interleave(n))
            ports.append(g.type_ports[t].repeat(b))
        limb_body[t] = torch.cat(bodies).to(dev)
        limb_port[t] = torch.cat(ports).to(dev)
    body_design = torch.cat([torch.full((b,), d, dtype=torch.long) for d, b in enumerate(sizes)]).to(dev)
    limbs = torch.tensor([float(g.num_nodes - 1) for g in graphs], device=dev)[body_design]
    acts = torch.tensor([float(g.action_dim) for g in graphs], device=dev)[body_design]
    return GraphBatch(graphs=graphs, sizes=sizes, rows=rows, offsets=offsets, limb_body=limb_body,
                      limb_port=limb_port, body_design=body_design, limbs_per_sample=limbs,
                      actions_per_sample=acts, device=dev)


def as_batch(graph: GraphBatch | DesignGraph | Design | str, batch: int | None = None) -> GraphBatch:
    """Accept a GraphBatch as is, or make a one-design batch of ``batch`` samples."""
    if isinstance(graph, GraphBatch):
        if batch is not None and batch != graph.batch_size:
            raise ValueError(f"batch {batch} does not match the graph batch's {graph.batch_size} samples")
        return graph
    if batch is None:
        raise ValueError("a single design needs a batch size")
    return compile_batch([graph], [batch])


__all__ = ["LIMB_TYPES", "NUM_PORTS", "NodeTensors", "DesignGraph", "GraphBatch", "compile_design",
           "compile_batch", "as_batch"]

"""The modular graph neural network shared by the dynamics model and the policy.

One set of MLPs per node type (body, leg, wheel), shared by every module of that type on every design. One call
is ONE internal propagation step over the design graph (a star: body <-> limbs):

1. encode: ``e_v = Enc_type(v)(x_v)``; the body input is first extended with the heightmap features
   (21 × 21 grid -> conv layers -> flatten -> BatchNorm1d, appended to the body input vector);
2. up: each limb sends a message ``Up_type(e_limb)`` (``message`` wide); the body sums (or averages) them per
   port slot and reads the slots through one linear layer;
3. body update: ``h'_body = Update_body(e_body + agg, h_body)`` (``combine="concat"``: ``[e_body, agg]``);
4. down: the updated body sends a message to each limb, ``Down(h'_body)``, read by ``Receive_type``;
5. limb update: ``h'_limb = Update_type(e_limb + msg, h_limb)``;
6. decode: ``y_v = Dec_type(h'_v)`` to each node's output size.

Doing the up pass before the down pass lets every limb's output depend on every node's input within one call.

Update = ``GRUCell`` (recurrent policy: ``h`` is carried across calls) or an MLP (model: no carried state).

Port awareness (``port_aware=True``, the default): the body emits one message per port (``Down`` outputs 6
messages; each limb takes its port's), and the body reads a 6-slot vector of limb messages (zeros at empty
ports), i.e. a per-port linear map before the sum. This is what lets the same leg network
behave differently at the front and the rear. With ``port_aware=False`` the network is permutation-equivariant
over same-type modules (plain sum/mean aggregation, one broadcast body message).

All rows of one type, across designs and samples, run as one matmul (see ``modbot.learn.graph``).
"""

from __future__ import annotations

from typing import Literal
from collections.abc import Callable, Mapping

import torch

from pydantic import ConfigDict, Field
from torch import Tensor, nn
from torch.nn import functional as F

from modbot.design.design import NODE_TYPES, NUM_PORTS
from modbot.learn.graph import LIMB_TYPES, GraphBatch, NodeTensors
from modbot.retired import RetiringModel
from modbot.terrain.heightmap import HEIGHTMAP_POINTS

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}


class GNNConfig(RetiringModel):
    """Architecture of a :class:`ModularGNN`."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = {"limb_patch": 0, "port_position": False}
    SECTION = "gnn."

    hidden: int = Field(128, ge=1, description="width of node encodings and hidden states (paper preset: policy 32, "
                                               "model 64; small networks keep BPTT steps cheap)")
    encoder_layers: int = Field(1, ge=1, description="linear layers of each node-input encoder")
    update_layers: int = Field(2, ge=1, description="linear layers of the MLP update (update='mlp')")
    decoder_layers: int = Field(2, ge=1, description="linear layers of each node-output decoder")
    combine: Literal["sum", "concat"] = Field("sum", description="update input: encoding + message, or both stacked "
                                                                 "(sum: one width for every layer)")
    message: int = Field(32, ge=1, description="width of each body<->limb message (one per port when port_aware)")
    update: Literal["gru", "mlp"] = Field("mlp", description="node update: GRU cell (the recurrent policy: its memory "
                                                             "stands in for unobserved velocity and heading) or MLP "
                                                             "(the model: its input is the whole state)")
    aggregation: Literal["sum", "mean"] = Field("sum", description="how the body combines its limbs' messages")
    port_aware: bool = Field(True, description="per-port body messages and per-port maps of limb messages: the same "
                                               "leg network acts differently at the front and the rear")
    activation: Literal["elu", "relu", "tanh", "silu"] = Field("silu", description="hidden-layer nonlinearity")
    heightmap: bool = Field(True, description="append CNN features of the 21×21 heightmap to the body input: the "
                                              "terrain ahead (the paper's visual input)")
    cnn_channels: tuple[int, ...] = Field((8, 16), description="output channels of each conv (see HeightmapEncoder)")
    heightmap_clip: float = Field(1.0, gt=0, description="heightmap values are clipped to ± this, m: a fall or a pit "
                                                         "cannot saturate the CNN")
    out_init_scale: float = Field(0.1, gt=0, description="scale of the decoders' last-layer initial weights: a fresh "
                                                         "network starts near zero output")


def mlp(inp: int, hidden: int, out: int, layers: int, activation: str) -> nn.Sequential:
    """``layers`` linear layers with the activation between them (none after the last)."""
    act = _ACTIVATIONS[activation]
    mods: list[nn.Module] = []
    width = inp
    for _ in range(layers - 1):
        mods += [nn.Linear(width, hidden), act()]
        width = hidden
    mods.append(nn.Linear(width, out))
    return nn.Sequential(*mods)


class HeightmapEncoder(nn.Module):
    """``(B, 21, 21)`` heights (terrain minus body z, m) -> ``(B, out_features)`` batch-normalised features.

    Conv layers: the first has kernel = stride = 3 (non-overlapping 3 × 3 patches, 22.5 cm, giving 7 × 7); the
    others kernel 3, stride 2. The first is computed as a reshape + matmul with the ``Conv2d``'s own weights:
    the same function, but its backward pass is ~2× cheaper on CPU than the convolution kernel's.
    Then flatten and BatchNorm1d. Batch norm uses batch statistics in training mode except for a batch of one,
    where it falls back on the running statistics (so a single robot can be run without switching to ``eval()``).
    """

    PATCH = 3

    def __init__(self, channels: tuple[int, ...] = (8, 16), clip: float = 1.0, activation: str = "silu"):
        super().__init__()
        if not channels:
            raise ValueError("HeightmapEncoder needs at least one conv layer")
        act = _ACTIVATIONS[activation]
        self.first = nn.Conv2d(1, channels[0], kernel_size=self.PATCH, stride=self.PATCH)
        self.act = act()
        mods: list[nn.Module] = []
        for c_in, c in zip(channels[:-1], channels[1:]):
            mods += [nn.Conv2d(c_in, c, kernel_size=3, stride=2), act()]
        self.rest = nn.Sequential(*mods)
        self.clip = clip
        self.side = HEIGHTMAP_POINTS // self.PATCH
        with torch.no_grad():
            n = self.rest(torch.zeros(1, channels[0], self.side, self.side)).numel()
        self.out_features = n
        self.norm = nn.BatchNorm1d(n)

    def forward(self, heightmap: Tensor) -> Tensor:
        b, k, m = heightmap.shape[0], self.PATCH, self.side
        x = heightmap.clamp(-self.clip, self.clip)
        patches = x.reshape(b, m, k, m, k).transpose(2, 3).reshape(b, m * m, k * k)
        w = self.first.weight.reshape(self.first.out_channels, k * k)
        y = self.act(torch.addmm(self.first.bias, patches.reshape(b * m * m, k * k), w.T))
        y = y.reshape(b, m, m, -1).permute(0, 3, 1, 2)
        y = self.rest(y).flatten(1)
        if self.training and y.shape[0] == 1:
            n = self.norm
            return F.batch_norm(y, n.running_mean, n.running_var, n.weight, n.bias, False, 0.0, n.eps)
        return self.norm(y)


class ModularGNN(nn.Module):
    """One propagation step of the modular network (see the module docstring).

    ``in_sizes`` / ``out_sizes``: per node type input / output feature sizes (without the heightmap features).
    """

    def __init__(self, in_sizes: Mapping[str, int], out_sizes: Mapping[str, int], config: GNNConfig | None = None):
        super().__init__()
        cfg = config or GNNConfig()
        self.config = cfg
        self.in_sizes = dict(in_sizes)
        self.out_sizes = dict(out_sizes)
        H, act = cfg.hidden, cfg.activation
        width = 2 * H if cfg.combine == "concat" else H
        self.heightmap_encoder = (HeightmapEncoder(cfg.cnn_channels, cfg.heightmap_clip, act)
                                  if cfg.heightmap else None)
        extra = self.heightmap_encoder.out_features if self.heightmap_encoder is not None else 0
        self.encoders = nn.ModuleDict()
        for t in NODE_TYPES:
            self.encoders[t] = nn.Sequential(mlp(in_sizes[t] + (extra if t == "body" else 0), H, H,
                                                 cfg.encoder_layers, act),
                                             _ACTIVATIONS[act]())
        M, slots = cfg.message, (NUM_PORTS if cfg.port_aware else 1)
        self.up = nn.ModuleDict({t: nn.Linear(H, M) for t in LIMB_TYPES})  # limb -> body message
        self.gather = nn.Linear(slots * M, H)  # body reads its (per-port) aggregated messages
        self.down = nn.Linear(H, slots * M)  # body -> limb message(s)
        self.receive = nn.ModuleDict({t: nn.Linear(M, H) for t in LIMB_TYPES})  # limb reads its message
        self.updates = nn.ModuleDict()
        for t in NODE_TYPES:
            if cfg.update == "gru":
                self.updates[t] = nn.GRUCell(width, H)
            else:
                self.updates[t] = nn.Sequential(mlp(width, H, H, cfg.update_layers, act), _ACTIVATIONS[act]())
        self.decoders = nn.ModuleDict({t: mlp(H, H, out_sizes[t], cfg.decoder_layers, act) for t in NODE_TYPES
                                       if out_sizes.get(t, 0) > 0})
        with torch.no_grad():
            for dec in self.decoders.values():
                dec[-1].weight.mul_(cfg.out_init_scale)
                dec[-1].bias.zero_()

    @property
    def hidden_size(self) -> int:
        return self.config.hidden

    def compile_step(self, graph: GraphBatch) -> GNNStep:
        """Inference-only, eval-mode :meth:`forward` specialised to ``graph`` (see :class:`GNNStep`)."""
        return GNNStep(self, graph)

    def _update(self, t: str, e: Tensor, m: Tensor, h: Tensor | None) -> Tensor:
        x = torch.cat([e, m], -1) if self.config.combine == "concat" else e + m
        if self.config.update == "gru":
            if h is None:
                h = x.new_zeros((x.shape[0], self.config.hidden))
            return self.updates[t](x, h)
        return self.updates[t](x)

    def forward(self, graph: GraphBatch, inputs: NodeTensors, heightmap: Tensor | None = None,
                hidden: NodeTensors | None = None) -> tuple[NodeTensors, NodeTensors]:
        """-> (outputs ``{type: (rows, out_size)}``, new node states ``{type: (rows, hidden)}``).

        ``hidden`` is the carried GRU state (None = zeros); with the MLP update it is ignored.
        """
        cfg, H = self.config, self.config.hidden
        nb = graph.rows["body"]
        limbs = [t for t in LIMB_TYPES if graph.rows[t] > 0]
        body_in = inputs["body"]
        if self.heightmap_encoder is not None:
            if heightmap is None:
                raise ValueError("this network takes a heightmap (config.heightmap=True) but none was given")
            body_in = torch.cat([body_in, self.heightmap_encoder(heightmap.reshape(nb, HEIGHTMAP_POINTS,
                                                                                   HEIGHTMAP_POINTS))], dim=-1)
        enc = {"body": self.encoders["body"](body_in)}
        for t in limbs:
            enc[t] = self.encoders[t](inputs[t])
        h_in = hidden or {}

        # up: limbs -> body
        M = cfg.message
        if cfg.port_aware:
            slots = enc["body"].new_zeros((nb, NUM_PORTS, M))
            for t in limbs:
                slots = slots.index_put((graph.limb_body[t], graph.limb_port[t]), self.up[t](enc[t]),
                                        accumulate=True)
        else:
            slots = enc["body"].new_zeros((nb, M))
            for t in limbs:
                slots = slots.index_add(0, graph.limb_body[t], self.up[t](enc[t]))
        if cfg.aggregation == "mean":
            slots = slots / graph.limbs_per_sample.clamp_min(1.0).reshape((nb,) + (1,) * (slots.ndim - 1))
        agg = self.gather(slots.reshape(nb, -1))
        h_new = {"body": self._update("body", enc["body"], agg, h_in.get("body"))}

        # down: body -> limbs
        down = self.down(h_new["body"])
        if cfg.port_aware:
            down = down.reshape(nb, NUM_PORTS, M)
        for t in limbs:
            if cfg.port_aware:
                msg = down[graph.limb_body[t], graph.limb_port[t]]
            else:
                msg = down[graph.limb_body[t]]
            msg = self.receive[t](msg)
            h_new[t] = self._update(t, enc[t], msg, h_in.get(t))

        for t in LIMB_TYPES:
            if t not in h_new:  # absent type: zero-row tensors keep the dicts complete
                h_new[t] = body_in.new_zeros((0, H))
        out: NodeTensors = {}
        for t in NODE_TYPES:
            if t in self.decoders and h_new[t].shape[0] > 0:
                out[t] = self.decoders[t](h_new[t])
            else:
                out[t] = body_in.new_zeros((h_new[t].shape[0], self.out_sizes.get(t, 0)))
        return out, h_new


# --- inference fast path -------------------------------------------------------------------------------------
# At batch 1 every torch call costs a few microseconds of dispatch whatever its size, so these classes work out
# once what depends only on the graph and run each layer as one plain call on the module's own parameters: no
# nn.Module.__call__, no per-call index or shape work. They hold references to the parameter objects (which
# follow in-place updates and load_state_dict), not copies; rebuild them after replacing modules or moving the
# network to another device (their index tensors live on the device they were built for).


def _functional(module: nn.Module) -> Callable[[Tensor], Tensor]:
    """A ``Sequential`` of Linear / activation layers (nested allowed) as one plain function, same kernels.

    Raises ``NotImplementedError`` for any other layer (callers then keep the regular path).
    """
    steps: list[Callable[[Tensor], Tensor]] = []

    def add(m: nn.Module) -> None:
        if isinstance(m, nn.Sequential):
            for child in m:
                add(child)
        elif type(m) is nn.Linear:
            w, b = m.weight, m.bias
            steps.append(lambda x, w=w, b=b: F.linear(x, w, b))
        elif type(m) is nn.SiLU:
            steps.append(torch._C._nn.silu)
        elif type(m) is nn.ReLU:
            steps.append(torch.relu)
        elif type(m) is nn.Tanh:
            steps.append(torch.tanh)
        elif type(m) is nn.ELU:
            steps.append(lambda x, a=m.alpha: F.elu(x, a))
        else:  # e.g. dropout or a norm layer, whose train/eval behaviour this path does not reproduce
            raise NotImplementedError(f"inference fast path: no functional form for {type(m).__name__}")

    add(module)
    if len(steps) == 1:
        return steps[0]
    if len(steps) == 2:
        f, g = steps
        return lambda x: g(f(x))
    if len(steps) == 3:
        f, g, h = steps
        return lambda x: h(g(f(x)))

    def run(x: Tensor) -> Tensor:
        for f in steps:
            x = f(x)
        return x

    return run


class _HeightmapStep:
    """:class:`HeightmapEncoder` in eval mode for a fixed batch of ``nb`` heightmaps.

    The patch extraction is one precomputed gather; each later convolution is a gather of its input patches
    (im2col with a precomputed index) and one ``linear`` with the ``Conv2d``'s own weights, several times
    cheaper than the convolution kernel on these tiny inputs (the same sums, in another order: equal to ~1e-7).
    Activations stay position-major, ``(nb * positions, channels)``, until the final flatten to the
    ``(C, H, W)`` order. Batch norm is ATen's eval-mode kernel on the running statistics, as in
    ``HeightmapEncoder.forward``. An unusual convolution (groups, padding, dilation) sends the rest of the
    encoder through its modules.
    """

    def __init__(self, enc: HeightmapEncoder, nb: int):
        self.enc, self.nb = enc, nb
        dev = enc.first.weight.device
        k, m, n = enc.PATCH, enc.side, HEIGHTMAP_POINTS
        # patch (b, i, j) x offset (di, dj) -> flat heightmap index, as reshape(b, m, k, m, k).transpose(2, 3)
        b, i, di, j, dj = torch.meshgrid(*(torch.arange(v) for v in (nb, m, k, m, k)), indexing="ij")
        flat = b * n * n + (i * k + di) * n + (j * k + dj)
        self.patch_index = flat.permute(0, 1, 3, 2, 4).reshape(-1).to(dev)
        self.k2, self.c1, self.clip = k * k, enc.first.out_channels, enc.clip
        self.first_w, self.first_b = enc.first.weight, enc.first.bias
        self.act = _functional(enc.act)
        self.layers: list[tuple] = []  # ("conv", weight, bias, index, (out channels, patch size)) / ("fn", f)
        side, channels, exact = m, self.c1, True
        for mod in enc.rest:
            if (type(mod) is nn.Conv2d and mod.groups == 1 and mod.padding == (0, 0) and mod.dilation == (1, 1)
                    and mod.bias is not None):
                (kh, kw), (sh, sw) = mod.kernel_size, mod.stride
                oh, ow = (side - kh) // sh + 1, (side - kw) // sw + 1
                # rows (b, oi, oj), columns (c, a, e) as the conv weight's (C_in, kh, kw)
                bb, oi, oj, c, a, e = torch.meshgrid(*(torch.arange(v) for v in (nb, oh, ow, channels, kh, kw)),
                                                     indexing="ij")
                pos = (oi * sh + a) * side + (oj * sw + e)
                idx = (bb * side * side + pos) * channels + c
                self.layers.append(("conv", mod.weight, mod.bias, idx.reshape(-1).to(dev),
                                    (mod.out_channels, channels * kh * kw)))
                side, channels = oh, mod.out_channels
            elif isinstance(mod, nn.Conv2d):
                exact = False
                break
            else:
                self.layers.append(("fn", _functional(mod)))
        self.exact, self.channels_out = exact, channels
        norm = enc.norm
        self.bn = (norm.weight, norm.bias, norm.running_mean, norm.running_var, False, 0.0, norm.eps, False)

    def __call__(self, heightmap: Tensor) -> Tensor:
        nb, k2 = self.nb, self.k2
        patches = heightmap.reshape(-1).index_select(0, self.patch_index).clamp_(-self.clip, self.clip)
        y = self.act(F.linear(patches.view(-1, k2), self.first_w.view(self.c1, k2), self.first_b))
        if not self.exact:
            return self._rest_as_modules(y)
        for layer in self.layers:
            if layer[0] == "conv":
                _, w, b, idx, (out_ch, size) = layer
                y = F.linear(y.reshape(-1).index_select(0, idx).view(-1, size), w.view(out_ch, size), b)
            else:
                y = layer[1](y)
        c = self.channels_out
        y = (y.t() if nb == 1 else y.view(nb, -1, c).transpose(1, 2)).reshape(nb, -1)
        return torch.batch_norm(y, *self.bn)

    def _rest_as_modules(self, y: Tensor) -> Tensor:
        enc, nb, m = self.enc, self.nb, self.enc.side
        y = y.reshape(nb, m, m, -1).permute(0, 3, 1, 2)
        y = enc.rest(y).flatten(1)
        return torch.batch_norm(y, *self.bn)


def _update_fn(module: nn.Module) -> Callable[[Tensor, Tensor], Tensor]:
    if type(module) is nn.GRUCell:
        wi, wh, bi, bh = module.weight_ih, module.weight_hh, module.bias_ih, module.bias_hh
        return lambda x, h: torch.gru_cell(x, h, wi, wh, bi, bh)
    f = _functional(module)
    return lambda x, h: f(x)


class GNNStep:
    """:meth:`ModularGNN.forward` in evaluation mode, specialised to one :class:`GraphBatch` for inference.

    Worked out once: which limb types are present, and the gathers that place limb messages in their port slots
    and hand each limb its port's body message (a precomputed index, or nothing at all when the rows are already
    in slot order, as for the hexapod); the heightmap encoder as :class:`_HeightmapStep`. The scatter-add into
    port slots became a gather (each port holds at most one limb, so its sum had a single term). Results equal
    ``net.eval()(graph, ...)`` to float rounding (~1e-7). Built by :meth:`ModularGNN.compile_step`; call it under
    ``inference_mode`` or ``no_grad``.
    """

    def __init__(self, net: ModularGNN, graph: GraphBatch):
        cfg = net.config
        self.net, self.graph, self.config = net, graph, cfg
        dev = next(net.parameters()).device
        self.nb = nb = graph.rows["body"]
        H, M = cfg.hidden, cfg.message
        self.H, self.M = H, M
        self.limbs = limbs = [t for t in LIMB_TYPES if graph.rows[t] > 0]
        self.concat = cfg.combine == "concat"
        self.port_aware = cfg.port_aware
        self.body_encoder = _functional(net.encoders["body"])
        self.body_update = _update_fn(net.updates["body"])
        self.gather = _functional(net.gather)
        self.down = _functional(net.down)
        self.hm = _HeightmapStep(net.heightmap_encoder, nb) if net.heightmap_encoder is not None else None
        self.mean_scale = None
        if cfg.aggregation == "mean":
            shape = (nb, NUM_PORTS, M) if cfg.port_aware else (nb, M)
            count = graph.limbs_per_sample.clamp_min(1.0).to(dev)
            self.mean_scale = count.reshape((nb,) + (1,) * (len(shape) - 1))
        self.slot_index: Tensor | None = None  # rows of cat([zero row, up messages...]) per (body, port) slot
        self.slot_identity = False
        down_index: dict[str, Tensor | None] = {}
        if cfg.port_aware:
            flat = {t: (graph.limb_body[t] * NUM_PORTS + graph.limb_port[t]).cpu() for t in limbs}
            every = torch.cat([flat[t] for t in limbs]) if limbs else torch.zeros(0, dtype=torch.long)
            if every.numel() != every.unique().numel():
                raise ValueError("GNNStep: a port holds more than one limb")
            idx = torch.zeros(nb * NUM_PORTS, dtype=torch.long)
            idx[every] = torch.arange(1, every.numel() + 1)
            ident = torch.arange(nb * NUM_PORTS)
            self.slot_identity = len(limbs) == 1 and torch.equal(every, ident)
            self.slot_index = idx.to(dev)
            for t in limbs:
                whole = flat[t].numel() == nb * NUM_PORTS and torch.equal(flat[t], ident)
                down_index[t] = None if whole else flat[t].to(dev)
        else:
            for t in limbs:
                down_index[t] = graph.limb_body[t].to(dev)
        # per present limb type: (type, encoder, up, receive, update, decoder or None, down gather index)
        self.limb_steps = [(t, _functional(net.encoders[t]), _functional(net.up[t]), _functional(net.receive[t]),
                            _update_fn(net.updates[t]),
                            _functional(net.decoders[t]) if t in net.decoders else None, down_index[t])
                           for t in limbs]
        self.body_decoder = _functional(net.decoders["body"]) if "body" in net.decoders else None
        # constant zero-row / zero-width outputs for absent types (nothing can be written into them)
        p = next(net.parameters())
        self.empty_hidden = {t: p.new_zeros((0, H)) for t in LIMB_TYPES if t not in limbs}
        self.empty_out = {t: p.new_zeros((graph.rows[t], net.out_sizes.get(t, 0))) for t in NODE_TYPES
                          if t not in net.decoders or (t != "body" and t not in limbs)}
        self.zero_row = p.new_zeros((1, M))

    def __call__(self, inputs: NodeTensors, heightmap: Tensor | None,
                 hidden: NodeTensors | None) -> tuple[NodeTensors, NodeTensors]:
        """-> (outputs, new node states), as :meth:`ModularGNN.forward` in eval mode."""
        nb, M = self.nb, self.M
        body_in = inputs["body"]
        if self.hm is not None:
            if heightmap is None:
                raise ValueError("this network takes a heightmap (config.heightmap=True) but none was given")
            body_in = torch.cat([body_in, self.hm(heightmap)], dim=-1)
        e_body = self.body_encoder(body_in)
        hidden = hidden or {}
        concat = self.concat
        encs, ups = [], []
        for step in self.limb_steps:
            e = step[1](inputs[step[0]])
            encs.append(e)
            ups.append(step[2](e))
        if self.port_aware:
            if self.slot_identity:
                slots = ups[0]
            else:
                slots = torch.cat([self.zero_row] + ups).index_select(0, self.slot_index)
            if self.mean_scale is not None:
                slots = slots.view(nb, NUM_PORTS, M) / self.mean_scale
        else:
            slots = e_body.new_zeros((nb, M))
            for step, u in zip(self.limb_steps, ups):
                slots = slots.index_add(0, step[6], u)
            if self.mean_scale is not None:
                slots = slots / self.mean_scale
        agg = self.gather(slots.reshape(nb, -1))
        x = torch.cat([e_body, agg], -1) if concat else e_body + agg
        h = hidden.get("body")
        h_body = self.body_update(x, h if h is not None else x.new_zeros((nb, self.H)))
        h_new = {"body": h_body}
        out = {"body": self.body_decoder(h_body)} if self.body_decoder is not None else {}
        down = self.down(h_body)
        if self.port_aware:
            down = down.view(nb * NUM_PORTS, M)
        for step, e in zip(self.limb_steps, encs):
            t, _, _, receive, update, decoder, idx = step
            msg = receive(down if idx is None else down.index_select(0, idx))
            x = torch.cat([e, msg], -1) if concat else e + msg
            h = hidden.get(t)
            h_t = update(x, h if h is not None else x.new_zeros((x.shape[0], self.H)))
            h_new[t] = h_t
            if decoder is not None:
                out[t] = decoder(h_t)
        h_new.update(self.empty_hidden)
        out.update(self.empty_out)
        return out, h_new

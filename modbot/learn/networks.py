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

from typing import Literal, Mapping

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor, nn
from torch.nn import functional as F

from modbot.design.design import NODE_TYPES, NUM_PORTS
from modbot.learn.graph import LIMB_TYPES, GraphBatch, NodeTensors

HEIGHTMAP_POINTS = 21
"""Heightmap grid side (the sampler's ``modbot.terrain.HEIGHTMAP_POINTS``); 21 × 21 points over 1.5 m × 1.5 m."""

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}


class GNNConfig(BaseModel):
    """Architecture of a :class:`ModularGNN`."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    hidden: int = Field(128, ge=1, description="width of node encodings and hidden states")
    encoder_layers: int = Field(1, ge=1, description="linear layers of each node-input encoder")
    update_layers: int = Field(2, ge=1, description="linear layers of the MLP update (update='mlp')")
    decoder_layers: int = Field(2, ge=1, description="linear layers of each node-output decoder")
    combine: Literal["sum", "concat"] = Field("sum", description="update input: encoding + message, or both stacked")
    message: int = Field(32, ge=1, description="width of each body<->limb message (one per port when port_aware)")
    update: Literal["gru", "mlp"] = Field("mlp", description="node update: GRU cell (recurrent) or MLP")
    aggregation: Literal["sum", "mean"] = Field("sum", description="how the body combines its limbs' messages")
    port_aware: bool = Field(True, description="per-port body messages and per-port maps of limb messages")
    activation: Literal["elu", "relu", "tanh", "silu"] = Field("silu", description="hidden-layer nonlinearity")
    heightmap: bool = Field(True, description="append CNN features of the 21×21 heightmap to the body input")
    cnn_channels: tuple[int, ...] = Field((8, 16), description="output channels of each conv (see HeightmapEncoder)")
    heightmap_clip: float = Field(1.0, gt=0, description="heightmap values are clipped to ± this, m")
    out_init_scale: float = Field(0.1, gt=0, description="scale of the decoders' last-layer initial weights")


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

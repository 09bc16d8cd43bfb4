"""A policy (or torque estimator) rewritten for an exported graph: the same function in fewer operators.

An exported step runs at batch 1, where onnxruntime spends about as long dispatching an operator as computing it,
so the cost of a step is mostly its operator count. :func:`export_form` returns a float64 copy of a model with

- the input normalisers folded into the first layer of each type's encoder (``(x - mean) / std`` then a linear
  layer is one linear layer),
- the heightmap encoder as gathers and matrix products on a (position, channel) layout
  (:class:`GatherHeightmapEncoder`), its batch norm and its final (channel, position) flattening folded into the
  body encoder's first layer,
- each GRU cell as one matrix product over ``[x, h]`` (:class:`FusedGRUCell`).

Each step is exact algebra; only float64 rounding changes (~1e-15 relative). Why float64 at all: the shipped
policy's heightmap features pass a batch norm whose running variances are ~1e-7, so float32 rounding inside the
convolutions (~1e-7) comes out of it ~300 times larger, and two float32 implementations of the same policy
(modbot's own fast and plain paths included) disagree by up to ~2e-4 in the action; in float64 the exported graph
is the policy's function to ~1e-7 and better.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import torch
from torch import Tensor, nn

from modbot.learn.networks import HeightmapEncoder, ModularGNN
from modbot.terrain import HEIGHTMAP_POINTS


class IdentityNormalizers(nn.Module):
    """Stands in for ``TypeNormalizers`` once its statistics are folded into the encoders."""

    def normalize(self, x: Mapping[str, Tensor]) -> dict[str, Tensor]:
        return dict(x)


class FusedGRUCell(nn.Module):
    """``nn.GRUCell``'s function with one matrix product over ``[x, h]``.

    The product's columns are ``[r, z]`` (input and hidden terms summed by the product itself), then the candidate's
    input and hidden terms apart, since the reset gate multiplies only the hidden one."""

    def __init__(self, cell: nn.GRUCell):
        super().__init__()
        H, n_in = cell.hidden_size, cell.input_size
        wi, wh = cell.weight_ih.detach(), cell.weight_hh.detach()  # (3H, in), (3H, H); rows r, z, n
        bi = cell.bias_ih.detach() if cell.bias_ih is not None else wi.new_zeros(3 * H)
        bh = cell.bias_hh.detach() if cell.bias_hh is not None else wh.new_zeros(3 * H)
        w = wi.new_zeros(n_in + H, 4 * H)
        w[:n_in, :2 * H] = wi[:2 * H].t()
        w[n_in:, :2 * H] = wh[:2 * H].t()
        w[:n_in, 2 * H:3 * H] = wi[2 * H:].t()
        w[n_in:, 3 * H:] = wh[2 * H:].t()
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(torch.cat([bi[:2 * H] + bh[:2 * H], bi[2 * H:], bh[2 * H:]]))
        self.hidden_size = H

    def forward(self, x: Tensor, h: Tensor) -> Tensor:
        H = self.hidden_size
        rz, nx, nh = torch.addmm(self.bias, torch.cat([x, h], 1), self.weight).split([2 * H, H, H], 1)
        r, z = torch.sigmoid(rz).chunk(2, 1)
        n = torch.tanh(nx + r * nh)
        return n + z * (h - n)


class GatherHeightmapEncoder(nn.Module):
    """``HeightmapEncoder`` without its batch norm, each convolution as one gather and one matrix product.

    The activations stay in (position, channel) order from layer to layer, so no transpose runs between them;
    the output is ``(B, positions × channels)`` in that order. ``permutation[j]`` is the index in the original
    encoder's (channel, position) flattening of output ``j``."""

    def __init__(self, enc: HeightmapEncoder):
        super().__init__()
        k, m, side = enc.PATCH, enc.side, HEIGHTMAP_POINTS
        self.clip = enc.clip
        oi, oj, a, e = torch.meshgrid(*(torch.arange(v) for v in (m, m, k, k)), indexing="ij")
        index = ((oi * k + a) * side + (oj * k + e)).reshape(-1)  # patch entries in the weight's (kh, kw) order
        weight = enc.first.weight.detach().reshape(enc.first.out_channels, k * k)
        layers = [(index, weight, enc.first.bias.detach(), enc.act)]
        convs = list(enc.rest)
        width, channels = m, enc.first.out_channels
        for conv, act in zip(convs[0::2], convs[1::2]):
            if (not isinstance(conv, nn.Conv2d) or conv.groups != 1 or conv.padding != (0, 0)
                    or conv.dilation != (1, 1) or isinstance(act, nn.Conv2d)):
                raise NotImplementedError(f"export: no gather form for the heightmap encoder layer {conv}")
            (kh, kw), (sh, sw) = conv.kernel_size, conv.stride
            oh, ow = (width - kh) // sh + 1, (width - kw) // sw + 1
            oi, oj, c, a, e = torch.meshgrid(*(torch.arange(v) for v in (oh, ow, channels, kh, kw)), indexing="ij")
            # the input is (position, channel): entry (row, col, c) sits at (row * width + col) * channels + c
            index = (((oi * sh + a) * width + (oj * sw + e)) * channels + c).reshape(-1)
            bias = conv.bias.detach() if conv.bias is not None else weight.new_zeros(conv.out_channels)
            layers.append((index, conv.weight.detach().reshape(conv.out_channels, -1), bias, act))
            width, channels = oh, conv.out_channels
        if len(convs) % 2:
            raise NotImplementedError("export: the heightmap encoder's layers are not convolution + activation pairs")
        self.acts = nn.ModuleList(act for *_, act in layers)
        for i, (index, weight, bias, _) in enumerate(layers):
            self.register_buffer(f"index_{i}", index)
            self.register_parameter(f"weight_{i}", nn.Parameter(weight.t().contiguous()))
            self.register_parameter(f"bias_{i}", nn.Parameter(bias.clone()))
        positions = width * width
        p, c = torch.meshgrid(torch.arange(positions), torch.arange(channels), indexing="ij")
        self.register_buffer("permutation", (c * positions + p).reshape(-1))
        self.out_features = positions * channels

    def forward(self, heightmap: Tensor) -> Tensor:
        b = heightmap.shape[0]
        x = heightmap.reshape(b, -1).clamp(-self.clip, self.clip)
        for i, act in enumerate(self.acts):
            weight = getattr(self, f"weight_{i}")
            patches = x.index_select(1, getattr(self, f"index_{i}")).reshape(-1, weight.shape[0])
            x = act(torch.addmm(getattr(self, f"bias_{i}"), patches, weight)).reshape(b, -1)
        return x


def _first_linear(net: ModularGNN, node_type: str) -> nn.Linear:
    layer = net.encoders[node_type][0][0]
    if not isinstance(layer, nn.Linear):
        raise NotImplementedError(f"export: the {node_type} encoder does not start with a linear layer")
    return layer


@torch.no_grad()
def _fold_normalizers(model: nn.Module) -> None:
    """``(x - mean) / std`` on the first ``size`` inputs of each type, into that type's first linear layer."""
    for t, norm in model.input_norm.items.items():
        layer = _first_linear(model.net, t)
        n = norm.size
        w = layer.weight[:, :n] / norm.std
        layer.bias -= w @ norm.mean
        layer.weight[:, :n] = w
    model.input_norm = IdentityNormalizers()


@torch.no_grad()
def _fold_heightmap_encoder(net: ModularGNN, body_inputs: int) -> None:
    """The gather form of the encoder, its eval-mode batch norm and output order folded into the body's first layer
    (whose inputs are the ``body_inputs`` body values, then the encoder's features)."""
    enc = net.heightmap_encoder
    bn = enc.norm
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    shift = bn.bias - bn.running_mean * scale
    layer = _first_linear(net, "body")
    w = layer.weight[:, body_inputs:]
    layer.bias += w @ shift
    gathered = GatherHeightmapEncoder(enc)
    layer.weight[:, body_inputs:] = (w * scale)[:, gathered.permutation]
    net.heightmap_encoder = gathered


def export_form(model: nn.Module) -> nn.Module:
    """A float64, evaluation-mode copy of a ``ModularPolicy`` or ``TorqueEstimator`` in the form above."""
    model = copy.deepcopy(model).eval().double()
    net: ModularGNN = model.net
    _fold_normalizers(model)
    if net.heightmap_encoder is not None:
        _fold_heightmap_encoder(net, net.in_sizes["body"])
    for t, update in list(net.updates.items()):
        if isinstance(update, nn.GRUCell):
            net.updates[t] = FusedGRUCell(update)
    return model.requires_grad_(False)

"""Each limb's heightmap patch: the right cells, mirror-consistent, and actually read by the networks."""

from __future__ import annotations

import math

import pytest
import torch
from pydantic import ValidationError

from modbot.design.catalog import CATALOG
from modbot.learn import GNNConfig, ModularGNN, compile_batch
from modbot.learn.limb_patch import (
    HEIGHTMAP_EXTENT,
    HEIGHTMAP_POINTS,
    PATCH_SCALE,
    contact_radius,
    flat_patch_index,
    limb_patches,
    patch_cells,
)
from modbot.learn.mirror import TWIN_PORT
from modbot.learn.policy import POLICY_INPUT_SIZES
from modbot.terrain import heightmap as terrain_heightmap

torch.set_num_threads(1)


def test_grid_constants_match_the_terrain_sampler():
    assert HEIGHTMAP_POINTS == terrain_heightmap.HEIGHTMAP_POINTS
    assert HEIGHTMAP_EXTENT == terrain_heightmap.HEIGHTMAP_EXTENT


@pytest.mark.parametrize("limb_type", ["leg", "wheel"])
def test_each_ports_patch_is_centred_on_the_cell_nearest_the_limbs_contact(limb_type):
    offsets = torch.as_tensor(terrain_heightmap.heightmap_offsets()).reshape(-1, 2)
    cells = patch_cells(limb_type, 5)
    r = contact_radius(limb_type)
    for port, row in zip(CATALOG.body.ports, cells):
        contact = torch.tensor([r * math.cos(port.angle), r * math.sin(port.angle)], dtype=offsets.dtype)
        nearest = int((offsets - contact).norm(dim=1).argmin())
        assert int(row[12]) == nearest  # the middle of 25
        spread = offsets[row] - offsets[nearest]
        assert spread.abs().max() == pytest.approx(2 * terrain_heightmap.HEIGHTMAP_SPACING)


def test_the_leg_contact_is_the_standing_foot_and_twin_ports_see_mirrored_cells():
    assert contact_radius("leg") == pytest.approx(0.451)  # the catalog's "foot 0.45 m from the body centre"
    n = HEIGHTMAP_POINTS
    for t in ("leg", "wheel"):
        cells = patch_cells(t, 3)
        rows, cols = cells // n, cells % n
        for port, twin in enumerate(TWIN_PORT):
            # mirroring flips the map's columns (y -> -y); the patch of the twin port must be that image
            mirrored = (rows[port] * n + (n - 1 - cols[port])).reshape(3, 3).flip(1).reshape(-1)
            assert torch.equal(mirrored, cells[twin])


def test_bad_patch_sizes_are_refused_with_the_field_named():
    for side in (2, 23):
        with pytest.raises(ValidationError, match="limb_patch"):
            GNNConfig(limb_patch=side)
    with pytest.raises(ValidationError, match="limb_patch.*heightmap"):
        GNNConfig(limb_patch=3, heightmap=False)


def test_each_limb_reads_the_cells_under_its_own_foot():
    graph = compile_batch(["llllll", "lwllwl"], [1, 2])
    hm = torch.full((3, HEIGHTMAP_POINTS * HEIGHTMAP_POINTS), -0.2)
    hm[1, patch_cells("leg", 3)[0]] = -0.05  # a 15 cm block under the front-left foot of lwllwl's first sample
    index = flat_patch_index(graph.limb_body["leg"], graph.limb_port["leg"], patch_cells("leg", 3))
    patches = limb_patches(hm, index, clip=1.0)
    assert patches.shape == (graph.rows["leg"], 9)
    raised = (patches > -1.0).all(dim=1)
    assert raised.nonzero().flatten().tolist() == [6]  # llllll's six legs, then lwllwl's first (port 1)
    torch.testing.assert_close(patches[6], torch.full((9,), -0.05 / PATCH_SCALE))
    torch.testing.assert_close(patches[~raised], torch.full(((~raised).sum(), 9), -0.2 / PATCH_SCALE))


def test_the_patch_enters_the_limb_encoders_and_carries_gradient_back_to_the_map():
    torch.manual_seed(0)
    graph = compile_batch(["lwllwl"], 2)
    cfg = GNNConfig(hidden=16, message=8, cnn_channels=(2,), limb_patch=5)
    net = ModularGNN(POLICY_INPUT_SIZES, {"body": 0, "leg": 6, "wheel": 4}, cfg)
    for t in ("leg", "wheel"):
        assert net.encoders[t][0][0].in_features == POLICY_INPUT_SIZES[t] + 25
    inputs = {t: torch.randn(graph.rows[t], POLICY_INPUT_SIZES[t]) for t in graph.rows}
    hm = (-0.2 + 0.05 * torch.randn(2, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)).requires_grad_()
    out, _ = net(graph, inputs, hm)
    out["wheel"].sum().backward()
    cells = patch_cells("wheel", 5)[graph.limb_port["wheel"]]
    assert net.encoders["wheel"][0][0].weight.grad[:, -25:].abs().sum() > 0
    assert hm.grad.reshape(2, -1)[0, cells[0]].abs().sum() > 0
    assert "patch_cells_leg" not in net.state_dict()  # geometry, not state: checkpoints without patches still load

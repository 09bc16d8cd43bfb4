"""Terrain specs, box geometry, heightmaps (numpy and torch), PyBullet worlds and meshes."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pybullet as p
import pytest
import torch

from modbot.learn.height_grid import TorchHeightGrid
from modbot.sim.pybullet_terrain import build_terrain
from modbot.terrain import (
    GRID_RESOLUTION,
    HEIGHTMAP_POINTS,
    TerrainError,
    available_terrains,
    heightmap_offsets,
    load_terrain_spec,
    make_terrain,
    sample_heightmap,
    terrain_mesh,
)

torch.set_num_threads(1)
CENTRE = HEIGHTMAP_POINTS // 2  # the heightmap point at the body's own (x, y)
FEATURED = ["stairs", "curbs", "staggered"]


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def grid_at(grid, x, y):
    """Bilinear grid height at world points, via the heightmap's centre point."""
    return sample_heightmap(grid, x, y, np.zeros_like(x), np.zeros_like(x))[..., CENTRE, CENTRE]


def near_edges(terrain, x, y, margin):
    """Points within ``margin`` of any box side."""
    b = terrain.boxes
    dx = np.abs(x[:, None] - np.concatenate([b[:, 0], b[:, 1]])[None]).min(axis=1)
    dy = np.abs(y[:, None] - np.concatenate([b[:, 2], b[:, 3]])[None]).min(axis=1)
    return (dx < margin) | (dy < margin)


def write_spec(tmp_path, text, name="mine"):
    path = tmp_path / f"{name}.json"
    path.write_text(text)
    return path


# --- specs -------------------------------------------------------------------------------------------------


def test_every_shipped_spec_loads_and_builds():
    names = available_terrains()
    assert {"flat", "stairs", "curbs", "staggered"} <= set(names)
    for name in names:
        spec = load_terrain_spec(name)
        assert spec.name == name and len(spec.description) > 50
        terrain = make_terrain(spec, 10.0)
        assert (len(terrain.boxes) > 0) == (spec.type != "flat")
    assert load_terrain_spec(names["stairs"]).tread == pytest.approx(0.35)


def test_unknown_name_lists_available_ones():
    with pytest.raises(TerrainError, match="unknown terrain 'stairz'") as err:
        load_terrain_spec("stairz")
    assert all(name in str(err.value) for name in ("stairs", "curbs", "staggered", "flat"))


@pytest.mark.parametrize("change, expected", [
    ({"tread": -0.1}, ["'tread'", "greater than 0", "-0.1"]),
    ({"treads": 0.3}, ["unknown field 'treads'", "allowed fields", "tread"]),
    ({"type": "ramp"}, ["'type'", "'stairs'", "'curbs'", "ramp"]),
    ({"length": 0.3}, ["'length'", "not used by type 'stairs'", "tread, steps"]),
    ({"start_x": 20.0}, ["'start_x'", "[-2.0, 14.0)"]),
])
def test_bad_field_names_field_problem_and_allowed(tmp_path, change, expected):
    data = json.loads(available_terrains()["stairs"].read_text()) | change
    with pytest.raises(TerrainError) as err:
        load_terrain_spec(write_spec(tmp_path, json.dumps(data)))
    for text in expected:
        assert text in str(err.value)


def test_unreadable_spec_paths_and_bytes_give_one_clean_error(tmp_path):
    with pytest.raises(TerrainError, match=r"cannot read terrain file \(not a usable file path: it holds a NUL"):
        load_terrain_spec("/\x00.json")
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00{")
    with pytest.raises(TerrainError, match="not a UTF-8 text file"):
        load_terrain_spec(binary)


def test_missing_type_specific_field(tmp_path):
    with pytest.raises(TerrainError, match="'period' is required for type 'curbs'"):
        load_terrain_spec(write_spec(tmp_path, '{"type": "curbs", "length": 0.3}'))


def test_malformed_json_gives_line_and_column(tmp_path):
    path = write_spec(tmp_path, '{\n  "type": "stairs",\n  "tread": 0.35,,\n}')
    with pytest.raises(TerrainError, match=r"malformed JSON at line 3, column 17"):
        load_terrain_spec(path)


def test_name_defaults_to_file_stem(tmp_path):
    spec = load_terrain_spec(write_spec(tmp_path, '{"type": "flat"}', name="meadow"))
    assert spec.name == "meadow" and make_terrain(spec, 4).key == "meadow-4cm-s0"


# --- geometry ----------------------------------------------------------------------------------------------


def test_height_out_of_range_is_rejected():
    for bad in (-1.0, 31.0):
        with pytest.raises(TerrainError, match=r"height_cm = .*\[0, 30\]"):
            make_terrain("stairs", bad)


def test_seed_determinism_and_variation():
    a, b = make_terrain("stairs", 10, seed=3), make_terrain("stairs", 10, seed=3)
    np.testing.assert_array_equal(a.boxes, b.boxes)
    assert not np.array_equal(a.boxes, make_terrain("stairs", 10, seed=4).boxes)
    assert a.key == "stairs-10cm-s3"
    assert len(make_terrain("stairs", 0).boxes) == 0 and len(make_terrain("flat", 20).boxes) == 0


def test_stairs_layout():
    t = make_terrain("stairs", 10, seed=1)
    b = t.boxes
    assert b[0, 0] == pytest.approx(1.0) and b[-1, 1] == pytest.approx(14.0)
    np.testing.assert_allclose(np.diff(b[:, 0]), 0.35)
    np.testing.assert_allclose(b[:-1, 1], b[1:, 0])
    risers = np.diff(np.concatenate([[0.0], b[:, 5]]))
    assert risers.min() >= 0.05 and risers.max() <= 0.10 and risers.std() > 0.005
    assert np.all(b[:, 4] == 0) and np.all(b[:, 2] == -3) and np.all(b[:, 3] == 3)


def test_curbs_layout():
    b = make_terrain("curbs", 10).boxes
    np.testing.assert_allclose(b[:, 1] - b[:, 0], 0.3)
    np.testing.assert_allclose(np.diff(b[:, 0]), 1.2)
    assert b[0, 0] == pytest.approx(1.0) and b[-1, 1] <= 14.0
    assert np.all((b[:, 5] >= 0.05) & (b[:, 5] <= 0.10))


def test_staggered_layout():
    t = make_terrain("staggered", 10)
    left, right = t.boxes[t.boxes[:, 2] >= 0], t.boxes[t.boxes[:, 3] <= 0]
    assert len(left) == len(right) == 10
    np.testing.assert_allclose(right[:, 0] - left[:, 0], 0.35)
    np.testing.assert_allclose(left[:, 5], right[:, 5])  # shared riser heights
    # Just past a left riser the left half is a step up; past the right one both halves are level again.
    x0 = left[3, 0]
    assert t.height_at(x0 + 0.1, 1.0) > t.height_at(x0 + 0.1, -1.0) + 0.04
    assert t.height_at(x0 + 0.5, 1.0) == t.height_at(x0 + 0.5, -1.0)


def test_height_at_and_grid_agree_with_boxes():
    t = make_terrain("staggered", 10, seed=2)
    g = t.grid
    assert g.heights.dtype == np.float32 and g.resolution == GRID_RESOLUTION
    ii, jj = np.meshgrid(np.arange(g.shape[0]), np.arange(g.shape[1]), indexing="ij")
    x, y = (g.x0 + ii * g.resolution).ravel(), (g.y0 + jj * g.resolution).ravel()
    keep = ~near_edges(t, x, y, 1e-6)
    np.testing.assert_allclose(g.heights.ravel()[keep], t.height_at(x[keep], y[keep]), atol=1e-6)
    assert t.height_at(-5.0, 0.0) == 0 and t.height_at(5.0, 10.0) == 0 and t.height_at(20.0, 0.0) == 0
    assert g.heights.max() == pytest.approx(t.boxes[:, 5].max())


# --- PyBullet ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FEATURED)
def test_heights_match_pybullet_ray_casts(client, name):
    t = make_terrain(name, 10, seed=5)
    build_terrain(client, t)
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, t.boxes[:, 0].max() + 1.0, 200)
    y = rng.uniform(-2.9, 2.9, 200)
    hits = p.rayTestBatch(np.column_stack([x, y, np.full(200, 5.0)]).tolist(),
                          np.column_stack([x, y, np.full(200, -1.0)]).tolist(), physicsClientId=client)
    assert all(h[0] >= 0 for h in hits)
    hit_z = np.array([h[3][2] for h in hits])
    exact = ~near_edges(t, x, y, 1e-6)
    np.testing.assert_allclose(hit_z[exact], t.height_at(x, y)[exact], atol=1e-6)
    clear = ~near_edges(t, x, y, GRID_RESOLUTION * 1.01)
    assert clear.sum() > 100
    np.testing.assert_allclose(hit_z[clear], grid_at(t.grid, x[clear], y[clear]), atol=1e-6)
    assert len(np.unique(hit_z.round(4))) >= 8  # the samples really cover many features


def test_every_box_is_in_pybullet(client):
    """PyBullet keeps only 16 shapes per compound: every one of the 20 boxes must still be hit."""
    t = make_terrain("staggered", 10)
    build_terrain(client, t)
    cx, cy = t.boxes[:, :2].mean(axis=1), t.boxes[:, 2:4].mean(axis=1)
    hits = p.rayTestBatch(np.column_stack([cx, cy, np.full(len(cx), 5.0)]).tolist(),
                          np.column_stack([cx, cy, np.full(len(cx), -1.0)]).tolist(), physicsClientId=client)
    np.testing.assert_allclose([h[3][2] for h in hits], t.boxes[:, 5], atol=1e-6)


def test_build_is_fast_and_sets_friction(client):
    t = make_terrain("stairs", 10)
    times = []
    for _ in range(3):
        p.resetSimulation(physicsClientId=client)
        start = time.perf_counter()
        bodies = build_terrain(client, t, friction=0.65)
        times.append(time.perf_counter() - start)
    assert min(times) < 0.010
    assert len(bodies) == 3  # plane + 20 boxes in bodies of at most 16
    for body in bodies:
        assert p.getDynamicsInfo(body, -1, physicsClientId=client)[1] == pytest.approx(0.65)


# --- heightmap ---------------------------------------------------------------------------------------------


def test_heightmap_offsets_layout():
    off = heightmap_offsets()
    assert off.shape == (21, 21, 2)
    np.testing.assert_allclose(off[0, 0], [-0.75, -0.75])
    np.testing.assert_allclose(off[20, 0], [0.75, -0.75])  # i grows with body x
    np.testing.assert_allclose(off[0, 20], [-0.75, 0.75])  # j grows with body y
    np.testing.assert_allclose(np.diff(off[:, 0, 0]), 0.075)


def test_heightmap_is_terrain_minus_body_z_and_faces_the_stairs():
    g = make_terrain("stairs", 10).grid
    np.testing.assert_allclose(sample_heightmap(g, -1.0, 0.0, 0.0, 0.19), -0.19)
    ahead = sample_heightmap(g, 2.0, 0.0, 0.0, 0.3)
    assert ahead[-1].mean() > ahead[0].mean() + 0.1  # front rows (i high) climb
    behind = sample_heightmap(g, 2.0, 0.0, math.pi, 0.3)
    assert behind[-1].mean() < behind[0].mean() - 0.1
    np.testing.assert_allclose(sample_heightmap(g, 100.0, 0.0, 0.3, 0.2), -0.2)  # ground beyond the grid


def test_heightmap_yaw_rotation():
    t = make_terrain("staggered", 10)
    g = t.grid
    x, y, z = 1.2, 0.1, 0.2
    # Just past the first left riser: the left half (body +y, j high) is higher when facing +x.
    facing = sample_heightmap(g, x, y, 0.0, z)
    assert facing[:, -1].mean() > facing[:, 0].mean() + 0.02
    turned = sample_heightmap(g, x, y, math.pi / 2, z)
    off = heightmap_offsets()
    px, py = x - off[..., 1], y + off[..., 0]  # yaw +90 deg: body x is world +y, body y is world -x
    np.testing.assert_allclose(turned, grid_at(g, px, py) - z, atol=1e-6)
    i, j = np.meshgrid(np.arange(21), np.arange(21), indexing="ij")
    np.testing.assert_allclose(turned, facing[20 - j, i], atol=1e-6)  # the same square, turned
    assert turned.std() > 0.01


def test_batch_shapes():
    g = make_terrain("curbs", 10).grid
    x = np.linspace(0, 5, 7)
    assert sample_heightmap(g, 1.0, 0.0, 0.0, 0.2).shape == (21, 21)
    batch = sample_heightmap(g, x, 0.0, x * 0.1, 0.2)
    assert batch.shape == (7, 21, 21)
    np.testing.assert_allclose(batch[3], sample_heightmap(g, x[3], 0.0, x[3] * 0.1, 0.2))
    assert sample_heightmap(g, x.reshape(7, 1), 0.0, np.zeros((1, 3)), 0.2).shape == (7, 3, 21, 21)
    tg = TorchHeightGrid(g)
    assert tg.sample(torch.tensor(x), 0.0, 0.0, torch.zeros(7)).shape == (7, 21, 21)


def test_numpy_and_torch_samplers_agree():
    g = make_terrain("staggered", 10, seed=1).grid
    tg = TorchHeightGrid(g)
    rng = np.random.default_rng(1)
    n = 128
    # Anywhere, including beyond the terrain's edge, with float64 poses.
    x, y = rng.uniform(-2.5, 14.5, n), rng.uniform(-3.5, 3.5, n)
    yaw, z = rng.uniform(-math.pi, math.pi, n), rng.uniform(0.1, 1.0, n)
    expected = sample_heightmap(g, x, y, yaw, z)
    got = tg.sample(*(torch.tensor(v) for v in (x, y, yaw, z)))
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-5)
    assert np.ptp(expected) > 0.3
    # float32 poses round positions to ~1e-6 m; on the walkable part that still moves heights by < 1e-5.
    x, y = rng.uniform(-1.0, 9.0, n), rng.uniform(-1.5, 1.5, n)
    expected = sample_heightmap(g, x, y, yaw, z)
    got = tg.sample(*(torch.tensor(v, dtype=torch.float32) for v in (x, y, yaw, z)))
    assert got.dtype == torch.float32
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-5)


def test_torch_gradients_near_a_riser():
    g = make_terrain("stairs", 10).grid
    tg = TorchHeightGrid(g, dtype=torch.float64)
    pose = [torch.tensor([v], dtype=torch.float64, requires_grad=True) for v in (1.31, 0.05, 0.2, 0.3)]
    out = tg.sample(*pose)
    out.sum().backward()
    dx = pose[0].grad.item()
    assert math.isfinite(dx) and dx > 1.0  # ascending stairs: moving forward raises the map
    eps = 1e-6
    num = (sample_heightmap(g, 1.31 + eps, 0.05, 0.2, 0.3) - sample_heightmap(g, 1.31 - eps, 0.05, 0.2, 0.3))
    assert dx == pytest.approx(num.sum() / (2 * eps), rel=1e-4)
    assert pose[1].grad.item() == 0  # stairs do not change along world y
    assert abs(pose[2].grad.item()) > 0.1  # turning swings the rotated points across risers
    assert pose[3].grad.item() == pytest.approx(-HEIGHTMAP_POINTS**2)


def test_torch_detach_pose_keeps_values_and_z_gradient():
    g = make_terrain("stairs", 10).grid
    tg = TorchHeightGrid(g)
    x = torch.tensor([1.3, 2.0], requires_grad=True)
    z = torch.tensor([0.3, 0.4], requires_grad=True)
    detached = tg.sample(x, 0.0, 0.1, z, detach_pose=True)
    torch.testing.assert_close(detached, tg.sample(x, 0.0, 0.1, z))
    detached.sum().backward()
    assert x.grad is None and torch.all(z.grad == -HEIGHTMAP_POINTS**2)


# --- mesh --------------------------------------------------------------------------------------------------


def test_mesh_covers_terrain_with_outward_boxes():
    t = make_terrain("curbs", 10)
    v, f = terrain_mesh(t)
    n = len(t.boxes)
    assert v.dtype == np.float32 and f.dtype == np.int32
    assert f.shape == (2 + 12 * n, 3) and f.min() == 0 and f.max() == len(v) - 1
    x_min, x_max, y_min, y_max = t.extent
    np.testing.assert_allclose(v.min(axis=0), [x_min, y_min, 0.0])
    np.testing.assert_allclose(v.max(axis=0), [x_max, y_max, t.boxes[:, 5].max()], rtol=1e-6)
    tri = v[f].astype(np.float64)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(normals[:2, 2] > 0)  # ground faces up
    box_centres = np.repeat((t.boxes[:, 0::2] + t.boxes[:, 1::2]) / 2, 12, axis=0)
    outward = np.einsum("ij,ij->i", normals[2:], tri[2:].mean(axis=1) - box_centres)
    assert np.all(outward > 0)

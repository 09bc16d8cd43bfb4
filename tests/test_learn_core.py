"""Core learning pieces: design graphs, the modular GNN, normalisers, the dynamics model and its training."""

from __future__ import annotations

import math

import pytest
import torch

from modbot.design.design import Design
from modbot.learn import (
    DynamicsConfig,
    GNNConfig,
    ModelTrainConfig,
    ModelTrainer,
    ModularDynamics,
    ModularGNN,
    NonFiniteLossError,
    Normalizer,
    RewardConfig,
    TrajectoryData,
    TypeNormalizers,
    compile_batch,
    compile_design,
    total_reward,
)
from modbot.design.catalog import CATALOG
from modbot.learn.data import standing_states
from modbot.learn.dynamics import apply_delta, clamp_joint_angles, state_delta
from modbot.learn.frames import face_forward, turn_to_heading
from modbot.learn.reward import REWARD_TERMS, SOFT_LIMIT, nominal_joints
from modbot.sim.layout import DesignLayout

torch.set_num_threads(1)

SHIPPED = ["wllllw", "lwllwl", "llwwll", "wlllwl", "lwlwll", "llwllw", "llllll"]
UNSEEN = "lnlnwn"
TINY = GNNConfig(hidden=16, cnn_channels=(2, 4))


def flat_heightmap(batch: int, z: float = 0.2) -> torch.Tensor:
    return torch.full((batch, 21, 21), -z)


def random_state(design: str, batch: int, gen: torch.Generator) -> torch.Tensor:
    g = compile_design(design)
    s = 0.3 * torch.randn(batch, g.state_dim, generator=gen)
    s[:, 2] += 0.2
    return s


# --- graph -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ports", SHIPPED + [UNSEEN])
def test_compile_every_design(ports):
    design = Design.from_string(ports)
    g = compile_design(design)
    layout = DesignLayout.of(design)
    assert g.node_types == tuple(n.type for n in design.nodes)
    assert g.state_dim == layout.state_dim and g.action_dim == layout.action_dim
    assert g.edges.shape == (2, len(design.modules))
    assert g.edges[0].eq(0).all() and g.edges[1].tolist() == [n.index for n in design.modules]
    # every flat position is owned by exactly one node entry, in layout order
    assert torch.cat([g.state_index[t].reshape(-1) for t in g.state_index]).sort().values.tolist() == \
        list(range(g.state_dim))
    for node in design.nodes:
        t = node.type
        k = g.type_nodes[t].tolist().index(node.index)
        sl = layout.state_slices[node.index]
        assert g.state_index[t][k].tolist() == list(range(sl.start, sl.stop))
        if t != "body":
            assert int(g.type_ports[t][k]) == node.port - 1
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(3, g.state_dim, generator=gen)
    assert torch.equal(g.join_state(g.split_state(x)), x)
    a = torch.randn(3, g.action_dim, generator=gen)
    assert torch.equal(g.join_action(g.split_action(a)), a)
    with pytest.raises(ValueError, match="expected last dimension"):
        g.split_state(torch.zeros(3, g.state_dim + 1))


def test_split_state_puts_node_values_in_place():
    g = compile_design("lwnnnl")
    x = torch.arange(g.state_dim, dtype=torch.float32).unsqueeze(0)
    parts = g.split_state(x)
    assert parts["body"][0, 0].tolist() == list(range(12))
    assert parts["leg"][0, 0].tolist() == list(range(12, 18))
    assert parts["wheel"][0, 0].tolist() == list(range(18, 21))
    assert parts["leg"][0, 1].tolist() == list(range(21, 27))


def test_mixed_batch_pack_round_trip():
    designs, sizes = ["lwllwl", "llllll", UNSEEN, "wnnnnw"], [3, 2, 4, 1]
    gb = compile_batch(designs, sizes)
    gen = torch.Generator().manual_seed(1)
    states = [torch.randn(b, compile_design(d).state_dim, generator=gen) for d, b in zip(designs, sizes)]
    actions = [torch.randn(b, compile_design(d).action_dim, generator=gen) for d, b in zip(designs, sizes)]
    nodes = [torch.randn(b, compile_design(d).num_nodes, 5, generator=gen) for d, b in zip(designs, sizes)]
    packed = gb.pack_state(states)
    assert packed["body"].shape == (10, 12)
    assert packed["leg"].shape == (3 * 4 + 2 * 6 + 4 * 2 + 0, 6)
    assert packed["wheel"].shape == (3 * 2 + 4 * 1 + 2, 3)
    for a, b in zip(gb.unpack_state(packed), states):
        assert torch.equal(a, b)
    for a, b in zip(gb.unpack_action(gb.pack_action(actions)), actions):
        assert torch.equal(a, b)
    for a, b in zip(gb.unpack_nodes(gb.pack_nodes(nodes)), nodes):
        assert torch.equal(a, b)
    # limb rows point at their own sample's body row
    body_of_first_unseen_leg = gb.limb_body["leg"][3 * 4 + 2 * 6]
    assert int(body_of_first_unseen_leg) == 5
    assert torch.equal(packed["leg"][3 * 4 + 2 * 6], states[2][0, 12:18])
    assert gb.design_mean(torch.arange(10.0)).tolist() == [1.0, 3.5, 6.5, 9.0]
    assert gb.limbs_per_sample.tolist() == [6] * 3 + [6] * 2 + [3] * 4 + [2]


# --- network -----------------------------------------------------------------------------------------------
def _net(port_aware: bool = True, update: str = "mlp", heightmap: bool = True,
         port_position: bool = False) -> ModularGNN:
    cfg = TINY.model_copy(update={"port_aware": port_aware, "update": update, "heightmap": heightmap,
                                  "port_position": port_position})
    torch.manual_seed(0)
    return ModularGNN({"body": 4, "leg": 5, "wheel": 3}, {"body": 2, "leg": 3, "wheel": 1}, cfg).eval()


def _inputs(gb, gen):
    return {"body": torch.randn(gb.rows["body"], 4, generator=gen),
            "leg": torch.randn(gb.rows["leg"], 5, generator=gen),
            "wheel": torch.randn(gb.rows["wheel"], 3, generator=gen)}


def test_same_weights_run_every_design_and_mixed_batches_match():
    net = _net()
    gen = torch.Generator().manual_seed(2)
    designs = SHIPPED + [UNSEEN]
    gb = compile_batch(designs, 2)
    x = _inputs(gb, gen)
    hm = torch.randn(gb.batch_size, 21, 21, generator=gen)
    out, h = net(gb, x, hm)
    assert out["body"].shape == (gb.batch_size, 2) and out["leg"].shape == (gb.rows["leg"], 3)
    assert out["wheel"].shape == (gb.rows["wheel"], 1) and h["leg"].shape == (gb.rows["leg"], 16)
    # the packed mixed batch gives exactly what each design gives alone
    for d, design in enumerate(designs):
        single = compile_batch([design], 2)
        xs = {t: x[t][gb.offsets[t][d]:gb.offsets[t][d + 1]] for t in x}
        o, _ = net(single, xs, hm[gb.body_rows(d)])
        for t in o:
            torch.testing.assert_close(o[t], out[t][gb.offsets[t][d]:gb.offsets[t][d + 1]])


def test_design_without_wheels_and_batch_of_one():
    net = _net(update="gru")
    net.train()  # batch norm must cope with one robot in training mode
    gb = compile_batch(["llllll"], 1)
    gen = torch.Generator().manual_seed(3)
    out, h = net(gb, _inputs(gb, gen), torch.zeros(1, 21, 21))
    assert out["wheel"].shape == (0, 1) and h["wheel"].shape == (0, 16)
    assert torch.isfinite(out["leg"]).all()


def test_permutation_equivariance_without_ports():
    net = _net(port_aware=False)
    gb = compile_batch(["llllll"], 1)
    gen = torch.Generator().manual_seed(4)
    x = _inputs(gb, gen)
    hm = torch.randn(1, 21, 21, generator=gen)
    out, _ = net(gb, x, hm)
    perm = torch.tensor([3, 0, 5, 1, 2, 4])
    out_p, _ = net(gb, {**x, "leg": x["leg"][perm]}, hm)
    torch.testing.assert_close(out_p["leg"], out["leg"][perm])  # each module's output follows its own input
    torch.testing.assert_close(out_p["body"], out["body"])
    assert not torch.allclose(out["leg"][0], out["leg"][1])


def test_outputs_depend_on_own_input_and_port():
    net = _net(port_aware=True)
    gb = compile_batch(["llllll"], 1)
    gen = torch.Generator().manual_seed(5)
    x = _inputs(gb, gen)
    hm = torch.randn(1, 21, 21, generator=gen)
    legs = x["leg"].clone().requires_grad_(True)
    out, _ = net(gb, {**x, "leg": legs}, hm)
    for k in range(6):
        (g,) = torch.autograd.grad(out["leg"][k].sum(), legs, retain_graph=True)
        own = g[k].abs().sum()
        assert own > 0
        # in one propagation step other modules reach module k only through the body
        assert own > g[[j for j in range(6) if j != k]].abs().sum(1).max()
    # identical modules on different ports behave differently (location awareness)
    same = {**x, "leg": x["leg"][:1].expand(6, -1).contiguous()}
    o, _ = net(gb, same, hm)
    assert (o["leg"] - o["leg"][:1]).abs().max() > 1e-4


def test_port_position_tells_limbs_apart_as_geometry_without_port_slots():
    net = _net(port_aware=False, port_position=True)
    gen = torch.Generator().manual_seed(7)
    gb = compile_batch(["llllll"], 1)
    x = _inputs(gb, gen)
    hm = torch.randn(1, 21, 21, generator=gen)
    same = {**x, "leg": x["leg"][:1].expand(6, -1).contiguous()}
    o, _ = net(gb, same, hm)
    assert (o["leg"] - o["leg"][:1]).abs().max() > 1e-4  # identical legs, told apart by where they sit
    # a lone wheel on port 1 and on port 6, same inputs: with one broadcast body message and no per-port maps,
    # only the port's position can tell the two apart
    plain = _net(port_aware=False)
    for n, expect_equal in ((plain, True), (net, False)):
        outs = []
        for design in ("wnnnnn", "nnnnnw"):
            g1 = compile_batch([design], 1)
            xs = {"body": x["body"], "leg": x["leg"][:0], "wheel": torch.ones(1, 3)}
            outs.append(n(g1, xs, hm)[0]["wheel"])
        assert torch.allclose(outs[0], outs[1]) == expect_equal


def test_heightmap_changes_outputs_and_is_optional():
    net = _net()
    gb = compile_batch(["lwllwl"], 4)
    gen = torch.Generator().manual_seed(6)
    x = _inputs(gb, gen)
    a, _ = net(gb, x, torch.zeros(4, 21, 21))
    b, _ = net(gb, x, torch.full((4, 21, 21), -0.3) + torch.linspace(0, 0.2, 21))
    assert (a["body"] - b["body"]).abs().max() > 1e-7  # exactly 0 if the heightmap were ignored
    with pytest.raises(ValueError, match="heightmap"):
        net(gb, x, None)
    blind = _net(heightmap=False)
    assert blind(gb, x, None)[0]["leg"].shape == (gb.rows["leg"], 3)


def test_heightmap_encoder_first_layer_is_its_conv():
    from modbot.learn.networks import HeightmapEncoder

    torch.manual_seed(0)
    enc = HeightmapEncoder((3, 5)).eval()
    hm = (0.3 * torch.randn(4, 21, 21)).clamp(-0.9, 0.9)  # inside the ±1 m clip
    ref = enc.norm(enc.rest(enc.act(enc.first(hm.unsqueeze(1)))).flatten(1))  # the plain convolution
    torch.testing.assert_close(enc(hm), ref, atol=1e-5, rtol=1e-5)
    assert enc.out_features == 5 * 3 * 3


# --- normaliser --------------------------------------------------------------------------------------------
def test_normalizer_round_trip_and_state_dict():
    gen = torch.Generator().manual_seed(7)
    x = 3.0 + 2.0 * torch.randn(5000, 4, generator=gen)
    x[:, 3] = 1.5  # a constant feature is floored, not divided by zero
    n = Normalizer(4, min_std=1e-3).fit(x)
    z = n.normalize(x)
    torch.testing.assert_close(z[:, :3].mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(z[:, :3].std(0), torch.ones(3), atol=1e-3, rtol=0)
    assert torch.isfinite(z).all() and float(n.std[3]) == pytest.approx(1e-3)
    torch.testing.assert_close(n.denormalize(z), x)
    chunked = Normalizer(4, min_std=1e-3)
    for part in x.split(777):
        chunked.update(part)
    torch.testing.assert_close(chunked.mean, n.mean)
    torch.testing.assert_close(chunked.std, n.std, rtol=1e-4, atol=1e-6)
    fresh = Normalizer(4)
    fresh.load_state_dict(n.state_dict())
    torch.testing.assert_close(fresh.normalize(x), z)
    types = TypeNormalizers({"body": 2, "leg": 3})
    assert {"items.body.mean", "items.leg.std"} <= set(types.state_dict())


# --- dynamics model ----------------------------------------------------------------------------------------
def test_delta_round_trip_with_yaw_and_wrapping():
    gen = torch.Generator().manual_seed(8)
    gb = compile_batch(["lwllwl", UNSEEN], [5, 3])
    s = gb.pack_state([random_state("lwllwl", 5, gen), random_state(UNSEEN, 3, gen)])
    s2 = {t: v + 0.5 * torch.randn(v.shape, generator=gen) for t, v in s.items()}
    for t in ("leg", "wheel"):  # next states the simulator can reach: joint angles within their limits
        s2[t] = clamp_joint_angles(t, s2[t])
    s["body"][:, 5] = torch.tensor([3.1, -3.1, 0.5, 2.0, -1.0, 0.0, 3.0, -2.9])  # yaw near ±pi
    s2["body"][:, 5] = torch.tensor([-3.1, 3.1, 0.7, 2.2, -1.1, 0.1, -3.0, 2.9])
    d = state_delta(s, s2)
    assert d["body"][:, 5].abs().max() < 0.5  # wrapped yaw change
    back = apply_delta(s, d)
    for t in s:
        torch.testing.assert_close(back[t], s2[t], atol=1e-5, rtol=0)
    # a world +x displacement of a robot facing +y is a -y displacement in its yaw frame
    s["body"][0, 5] = math.pi / 2
    s2["body"][0, :3] = s["body"][0, :3] + torch.tensor([1.0, 0.0, 0.0])
    torch.testing.assert_close(state_delta(s, s2)["body"][0, :3], torch.tensor([0.0, -1.0, 0.0]), atol=1e-6,
                               rtol=0)


def test_predicted_joint_angles_stay_within_their_limits():
    gb = compile_batch(["lwllwl"], 2)
    s = gb.pack_state([random_state("lwllwl", 2, torch.Generator().manual_seed(3))])
    s["leg"][:, :3] = torch.tensor([j.nominal for j in CATALOG.leg.joints])
    s["wheel"][:, 0] = 0.0
    push = {t: torch.zeros_like(v) for t, v in s.items()}
    push["leg"][0::2, :3] = 5.0
    push["leg"][1::2, :3] = -5.0
    push["wheel"][:, 0] = 5.0
    push["wheel"][:, 2] = 50.0  # drive velocity has no limit here
    out = apply_delta(s, push)
    legs = CATALOG.leg.joints
    assert torch.all(out["leg"][:, :3] <= torch.tensor([j.upper for j in legs]) + 1e-6)
    assert torch.all(out["leg"][:, :3] >= torch.tensor([j.lower for j in legs]) - 1e-6)
    assert torch.allclose(out["wheel"][:, 0], torch.full_like(out["wheel"][:, 0], CATALOG.wheel.joints[0].upper))
    assert torch.allclose(out["wheel"][:, 2], s["wheel"][:, 2] + 50.0)


def test_model_shapes_flat_and_packed():
    model = ModularDynamics(DynamicsConfig(gnn=TINY)).eval()
    gen = torch.Generator().manual_seed(9)
    for ports in SHIPPED + [UNSEEN]:
        g = compile_design(ports)
        s = random_state(ports, 3, gen)
        a = torch.rand(3, g.action_dim, generator=gen) * 2 - 1
        nxt = model.predict(ports, s, a, flat_heightmap(3))
        assert nxt.shape == (3, g.state_dim) and torch.isfinite(nxt).all()
    gb = compile_batch(["llllll", "wllllw"], [2, 3])
    s = gb.pack_state([random_state("llllll", 2, gen), random_state("wllllw", 3, gen)])
    a = gb.pack_action([torch.zeros(2, 18), torch.zeros(3, 16)])
    out = model.predict(gb, s, a, flat_heightmap(5))
    assert {t: tuple(v.shape) for t, v in out.items()} == {"body": (5, 12), "leg": (24, 6), "wheel": (6, 3)}
    again = ModularDynamics.from_checkpoint(model.to_checkpoint()).eval()
    torch.testing.assert_close(again.predict(gb, s, a, flat_heightmap(5))["body"], out["body"])


def test_body_field_weights_weigh_up_one_body_error_only():
    graph = compile_batch(["lwllwl"], 4)
    target = {"body": torch.zeros(4, 12), "leg": torch.zeros(16, 6), "wheel": torch.zeros(8, 3)}
    yaw_off = {**target, "body": target["body"].clone()}
    yaw_off["body"][:, 5] = 1.0  # only the yaw change is wrong
    plain = ModularDynamics(DynamicsConfig(gnn=TINY)).weighted_error(graph, yaw_off, target)
    weighted = ModularDynamics(DynamicsConfig(gnn=TINY, body_field_weights={"yaw": 5.0}))
    ratio = weighted.weighted_error(graph, yaw_off, target) / plain
    assert float(ratio) == pytest.approx(5.0 / (16 / 12))  # weights are scaled to mean 1 over the 12 fields
    assert float(weighted.weighted_error(graph, target, target)) == 0.0
    again = ModularDynamics.from_checkpoint(weighted.to_checkpoint())
    assert float(again.weighted_error(graph, yaw_off, target)) == pytest.approx(float(ratio * plain))
    with pytest.raises(ValueError, match="unknown body field 'heading'"):
        DynamicsConfig(body_field_weights={"heading": 2.0})


# --- model training ----------------------------------------------------------------------------------------
DT = 1 / 12


def synthetic_trajectories(ports: str, n: int, steps: int, seed: int) -> TrajectoryData:
    """A linear toy world: joints track their velocity commands; the body moves with the legs' hip speed."""
    g = compile_design(ports)
    gen = torch.Generator().manual_seed(seed)
    actions = torch.rand(n, steps, g.action_dim, generator=gen) * 2 - 1
    s = torch.zeros(n, g.state_dim)
    s[:, 2] = 0.2
    legs = g.state_index["leg"]
    s[:, legs[:, 0]] = 1.57 + 0.2 * torch.randn(n, legs.shape[0], generator=gen)
    states = [s]
    for t in range(steps):
        s = s.clone()
        a = g.split_action(actions[:, t])
        vel = 1.5 * a["leg"]
        s[:, legs[:, :3]] = s[:, legs[:, :3]] + DT * vel
        s[:, legs[:, 3:]] = vel
        vx = 0.3 * vel[..., 0].mean(-1)
        s[:, 6] = vx
        s[:, 0] = s[:, 0] + DT * vx
        states.append(s)
    states = torch.stack(states, 1)
    return TrajectoryData(ports, states, actions, torch.full((n, steps + 1, 21, 21), -0.2))


def test_model_learns_synthetic_linear_dynamics():
    torch.manual_seed(0)
    data = synthetic_trajectories("llnlln", 24, 16, seed=1)
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=32, cnn_channels=(2, 4))))
    trainer = ModelTrainer(model, ModelTrainConfig(steps=250, batch_size=64, lr=3e-3, eval_every=50,
                                                   val_fraction=0.2))
    hist = trainer.fit([data])
    first_val, last_val = hist["val_loss"][0][1], hist["best_val"]
    assert hist["val_loss"][0][0] == 0  # the untrained model, before the first step
    assert dict(hist["val_loss"])[hist["best_step"]] == last_val == min(v for _, v in hist["val_loss"])
    assert len(hist["train_loss"]) == 250
    assert last_val < 0.05 and last_val < 0.1 * first_val, hist["val_loss"]
    # the trained model predicts the held-out kind of motion: one step of full-speed hips moves the body forward
    g = compile_design("llnlln")
    s = data.states[:4, 3]
    a = torch.zeros(4, g.action_dim)
    a[:, g.action_index["leg"][:, 0]] = 1.0
    nxt = model.predict("llnlln", s, a, flat_heightmap(4))
    torch.testing.assert_close(nxt[:, 6], torch.full((4,), 0.45), atol=0.08, rtol=0)


def _held_out(trainer: ModelTrainer, chunks: list) -> list[list[int]]:
    _, val = trainer.split({"llnlln": chunks})
    return [sorted(part.index.tolist()) for part in val["llnlln"]]


def test_stable_split_holds_out_the_same_trajectories_in_every_fit():
    first, second = (synthetic_trajectories("llnlln", 20, 4, seed=s) for s in (1, 2))
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=8, cnn_channels=(2, 2))))
    stable = ModelTrainer(model, ModelTrainConfig(val_fraction=0.2, stable_split=True))
    held = _held_out(stable, [first])
    assert len(held[0]) == 4
    again = _held_out(stable, [first, second])  # a later fit of a run: a dataset more, after the first
    assert again[0] == held[0] and len(again[1]) == 4
    train, _ = stable.split({"llnlln": [first]})
    assert not set(train["llnlln"][0].index.tolist()) & set(held[0])
    # the running generator draws a new split each fit: most held-out trajectories were trained on before
    fresh = ModelTrainer(model, ModelTrainConfig(val_fraction=0.2))
    assert _held_out(fresh, [first]) != _held_out(fresh, [first])


def test_multistep_loss_trains_and_mixed_designs():
    torch.manual_seed(0)
    data = [synthetic_trajectories("llnlln", 6, 8, seed=2), synthetic_trajectories("lwllwl", 6, 8, seed=3)]
    model = ModularDynamics(DynamicsConfig(gnn=TINY))
    trainer = ModelTrainer(model, ModelTrainConfig(steps=30, batch_size=16, multistep_horizon=4, lr=3e-3,
                                                   eval_every=10, val_fraction=0.2))
    hist = trainer.fit(data)
    losses = hist["train_loss"]
    assert all(math.isfinite(v) for v in losses)
    assert sum(losses[-5:]) < sum(losses[:5])


def test_recent_share_trains_on_the_newest_data():
    """Old data: hips drive the body forward; newest: the same commands drive it back. All of each batch from the
    newest data learns the new motion; uniform sampling over twice as much old data does not."""
    old = synthetic_trajectories("llnlln", 24, 16, seed=1)
    new = synthetic_trajectories("llnlln", 12, 16, seed=5)
    for i in (0, 6):  # body x and forward speed
        new.states[..., i] = -new.states[..., i]
    g = compile_design("llnlln")
    a = torch.zeros(4, g.action_dim)
    a[:, g.action_index["leg"][:, 0]] = 1.0
    speed = {}
    for share in (0.0, 1.0):
        torch.manual_seed(0)
        model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=32, cnn_channels=(2, 4))))
        ModelTrainer(model, ModelTrainConfig(steps=250, batch_size=64, lr=3e-3, val_fraction=0.0, recent_share=share,
                                             recent_transitions=new.num_trajectories * new.horizon)).fit([old, new])
        with torch.no_grad():
            speed[share] = model.predict("llnlln", new.states[:4, 3], a, flat_heightmap(4))[:, 6].mean().item()
    assert speed[1.0] < -0.3, speed  # the newest data's -0.45 m/s
    assert speed[0.0] > 0.0, speed  # two parts old data to one part new


def test_nonfinite_loss_raises_clear_error():
    data = synthetic_trajectories("llnlln", 4, 6, seed=4)
    data.states[:, 3, 0] = float("nan")
    trainer = ModelTrainer(ModularDynamics(DynamicsConfig(gnn=TINY)),
                           ModelTrainConfig(steps=20, batch_size=8, val_fraction=0.0))
    with pytest.raises(NonFiniteLossError, match="non-finite loss"):
        trainer.fit([data])


def test_dataset_shape_errors_are_clear():
    with pytest.raises(ValueError, match="actions must be"):
        TrajectoryData("llnlln", torch.zeros(2, 5, 36), torch.zeros(2, 5, 12), torch.zeros(2, 5, 21, 21))


# --- reward ------------------------------------------------------------------------------------------------
def test_reward_terms():
    gb = compile_batch(["llllll", "wnnnnw"], [2, 1])
    nominal = nominal_joints()
    s = gb.pack_state([torch.zeros(2, 48), torch.zeros(1, 18)])
    s["leg"][:, :3] = nominal["leg"]
    s2 = {t: v.clone() for t, v in s.items()}
    s2["body"][:, 0] = torch.tensor([0.1, -0.05, 0.2])  # x progress
    s2["body"][1, 3] = 0.2  # roll of sample 1
    s2["leg"][6:12, 0] += 0.3  # sample 1's hips off nominal
    a = gb.pack_action([torch.zeros(2, 18), torch.ones(1, 4)])
    a["leg"][6:12] = 0.5
    s2["body"][2, 11] = 0.5  # yaw rate of sample 2
    ground = (torch.zeros(3), torch.tensor([0.07, 0.0, -0.02]))  # sample 0 steps up 7 cm, sample 2 down 2 cm
    cfg = RewardConfig(climb=1.0, joint_limits=1.0, stop_push=1.0, yaw_rate=1.0, speed_change=1.0,
                       wheel_slip=1.0)  # all on
    r, terms = total_reward(gb, s, s2, a, cfg, ground=ground)
    assert set(terms) == set(REWARD_TERMS)
    f = REWARD_TERMS["forward"](gb, s, s2, a, nominal)
    torch.testing.assert_close(f, torch.tensor([0.1, -0.05, 0.2]))
    torch.testing.assert_close(REWARD_TERMS["climb"](gb, s, s2, a, nominal, ground=ground),
                               torch.tensor([0.07, 0.0, -0.02]))
    torch.testing.assert_close(REWARD_TERMS["stance"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.03, 0.0]))
    torch.testing.assert_close(REWARD_TERMS["effort"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.25, -1.0]))
    torch.testing.assert_close(REWARD_TERMS["roll"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.04, 0.0]))
    torch.testing.assert_close(REWARD_TERMS["joint_limits"](gb, s, s2, a, nominal), torch.zeros(3))
    torch.testing.assert_close(REWARD_TERMS["stop_push"](gb, s, s2, a, nominal), torch.zeros(3))
    torch.testing.assert_close(REWARD_TERMS["yaw_rate"](gb, s, s2, a, nominal), torch.tensor([0.0, 0.0, -0.25]))
    # joints at rest: the command is the whole speed change, so the term equals the effort term here
    torch.testing.assert_close(REWARD_TERMS["speed_change"](gb, s, s2, a, nominal),
                               REWARD_TERMS["effort"](gb, s, s2, a, nominal))
    # sample 2 turns at 0.5 rad/s with its wheels at rest: each tyre's contact skids at 0.5 rad/s × its arm
    arm = math.hypot(CATALOG.body.ports[0].x - CATALOG.body.com_x + CATALOG.wheel.axle_offset * math.cos(math.pi / 6),
                     CATALOG.body.ports[0].y + CATALOG.wheel.axle_offset * math.sin(math.pi / 6))
    slip = REWARD_TERMS["wheel_slip"](gb, s, s2, a, nominal)
    torch.testing.assert_close(slip, torch.tensor([0.0, 0.0, -(0.5 * arm) ** 2]))
    expected = 0.1 + cfg.climb * 0.07
    assert float(r[2]) == pytest.approx(0.2 - 0.02 - 0.25 - (cfg.effort + cfg.speed_change) * 1.0 + float(slip[2]))
    assert float(r[0]) == pytest.approx(expected)
    assert float(r[1]) == pytest.approx(-0.05 - cfg.roll * 0.04 - cfg.stance * 0.03
                                        - (cfg.effort + cfg.speed_change) * 0.25)
    only_forward = RewardConfig(roll=0, pitch=0, yaw=0, lateral=0, effort=0, stance=0, joint_limits=0,
                                stop_push=0, yaw_rate=0, speed_change=0, wheel_slip=0)
    r2, terms2 = total_reward(gb, s, s2, a, only_forward)
    assert set(terms2) == {"forward"} and torch.allclose(r2, f)


def test_wheel_slip_term_is_zero_for_a_rolling_wheel_and_the_squared_skid_otherwise():
    """A middle-right wheel at steer 0 rolls along the body's x axis: spun to match the body's speed it costs
    nothing, at rest it costs the speed squared, sideways motion costs its square; in any heading alike."""
    gb = compile_batch(["nnnnwn"], [4])
    s = gb.pack_state([torch.zeros(4, 15)])
    yaw = torch.tensor([0.0, 0.0, 1.2, 0.0])
    s["body"][:, 5] = yaw
    along = torch.tensor([0.3, 0.3, 0.3, 0.0])
    side = torch.tensor([0.0, 0.0, 0.0, 0.2])
    s["body"][:, 6] = along * torch.cos(yaw) - side * torch.sin(yaw)
    s["body"][:, 7] = along * torch.sin(yaw) + side * torch.cos(yaw)
    s["wheel"][:, 2] = torch.tensor([-0.3, 0.0, -0.3, 0.0]) / CATALOG.wheel.radius  # drive speed, rad/s
    a = gb.pack_action([torch.zeros(4, 2)])
    torch.testing.assert_close(REWARD_TERMS["wheel_slip"](gb, s, s, a, None),
                               torch.tensor([0.0, -0.09, 0.0, -0.04]))
    legs = compile_batch(["lnnnnl"], [1])
    legged = legs.pack_state([torch.full((1, 24), 0.3)])
    assert float(REWARD_TERMS["wheel_slip"](legs, legged, legged, legs.pack_action([torch.zeros(1, 6)]), None)) == 0


def test_stance_band_leaves_small_leg_excursions_free():
    """Inside the band a leg joint costs nothing; beyond it only the excess is squared; band 0 is the plain term."""
    gb = compile_batch(["lnnnnn"], [3])
    nominal = nominal_joints()
    s = gb.pack_state([torch.zeros(3, 18)])
    s["leg"][:, :3] = nominal["leg"]
    s2 = {t: v.clone() for t, v in s.items()}
    s2["leg"][:, 1] += torch.tensor([0.2, -0.5, 0.8])  # shoulder lifted / lowered by that much
    a = gb.pack_action([torch.zeros(3, 3)])
    plain = REWARD_TERMS["stance"](gb, s, s2, a, nominal)
    torch.testing.assert_close(plain, -torch.tensor([0.04, 0.25, 0.64]) / 3)
    banded = REWARD_TERMS["stance"](gb, s, s2, a, nominal, band=0.3)
    torch.testing.assert_close(banded, -torch.tensor([0.0, 0.04, 0.25]) / 3)
    cfg = RewardConfig(forward=0, roll=0, pitch=0, yaw=0, lateral=0, effort=0, stance=1.0, stance_band=0.3)
    r, _ = total_reward(gb, s, s2, a, cfg)
    torch.testing.assert_close(r, banded)
    torch.testing.assert_close(total_reward(gb, s, s2, a, cfg.model_copy(update={"stance_band": 0.0}))[0], plain)


def test_joint_limit_term_pushes_back_into_the_range():
    """Zero inside the soft limits; beyond them a squared excursion whose gradient points back into the range."""
    gb = compile_batch(["lnnnnn"], [1])
    lower, upper = CATALOG.leg.joints[2].lower, CATALOG.leg.joints[2].upper
    middle, half = (lower + upper) / 2, (upper - lower) / 2
    s = gb.pack_state([torch.zeros(1, 18)])
    s["leg"][0, :3] = torch.tensor([(j.lower + j.upper) / 2 for j in CATALOG.leg.joints])
    a = gb.pack_action([torch.zeros(1, 3)])
    assert float(REWARD_TERMS["joint_limits"](gb, s, s, a, None)) == 0.0
    inside = {t: v.clone() for t, v in s.items()}
    inside["leg"][0, 2] = middle + 0.95 * SOFT_LIMIT * half
    assert float(REWARD_TERMS["joint_limits"](gb, s, inside, a, None)) == 0.0
    beyond = {t: v.clone() for t, v in s.items()}
    knee = torch.tensor(upper, requires_grad=True)
    beyond["leg"] = torch.cat([beyond["leg"][:, :2], knee.reshape(1, 1), beyond["leg"][:, 3:]], 1)
    excess = (1 - SOFT_LIMIT) * half
    penalty = REWARD_TERMS["joint_limits"](gb, s, beyond, a, None)
    assert float(penalty.detach()) == pytest.approx(-excess**2 / 3)
    penalty.sum().backward()
    assert float(knee.grad) < 0  # raising the reward means moving the knee back down


def test_stop_push_term_penalises_commands_into_the_stop_only():
    """A joint at its upper stop: a command driving it further up costs its square, one easing it off costs
    nothing, and the same command away from the stop costs nothing."""
    gb = compile_batch(["lnnnnn"], [1])
    s = gb.pack_state([torch.zeros(1, 18)])
    s["leg"][0, :3] = torch.tensor([(j.lower + j.upper) / 2 for j in CATALOG.leg.joints])
    at_stop = {t: v.clone() for t, v in s.items()}
    at_stop["leg"][0, 2] = CATALOG.leg.joints[2].upper
    knee = torch.tensor(0.5, requires_grad=True)
    a = {"leg": torch.cat([torch.zeros(1, 2), knee.reshape(1, 1)], 1), "wheel": torch.zeros(0, 2)}
    penalty = REWARD_TERMS["stop_push"](gb, at_stop, at_stop, a, None)
    assert float(penalty.detach()) == pytest.approx(-0.25 / 3)
    penalty.sum().backward()
    assert float(knee.grad) < 0  # raising the reward means easing the command
    easing = {"leg": torch.tensor([[0.0, 0.0, -0.5]]), "wheel": torch.zeros(0, 2)}
    assert float(REWARD_TERMS["stop_push"](gb, at_stop, at_stop, easing, None)) == 0.0
    assert float(REWARD_TERMS["stop_push"](gb, s, s, {"leg": a["leg"].detach(), "wheel": a["wheel"]}, None)) == 0.0


def test_speed_change_term_is_zero_when_commands_hold_the_current_speeds():
    """A leg and a wheel running at known speeds: commands equal to those speeds (as fractions of max speed) cost
    nothing; a full reversal of the leg's knee costs (2)² over the design's five action entries."""
    gb = compile_batch(["lwnnnn"], [1])
    s = gb.pack_state([torch.zeros(1, 12 + 6 + 3)])
    leg_max = [j.max_speed for j in CATALOG.leg.joints]
    wheel_max = [j.max_speed for j in CATALOG.wheel.joints]
    s["leg"][0, 3:6] = torch.tensor([0.5 * leg_max[0], -0.2 * leg_max[1], leg_max[2]])
    s["wheel"][0, 1:3] = torch.tensor([0.0, 0.8 * wheel_max[1]])
    holding = {"leg": torch.tensor([[0.5, -0.2, 1.0]]), "wheel": torch.tensor([[0.0, 0.8]])}
    torch.testing.assert_close(REWARD_TERMS["speed_change"](gb, s, s, holding, None), torch.zeros(1))
    reversing = {"leg": torch.tensor([[0.5, -0.2, -1.0]]), "wheel": holding["wheel"]}
    torch.testing.assert_close(REWARD_TERMS["speed_change"](gb, s, s, reversing, None), torch.tensor([-4.0 / 5]))


# --- model ensemble ----------------------------------------------------------------------------------------
def test_ensemble_draws_a_member_per_step_and_repeats_its_draws_inside_fixed_draws():
    """Two members that move the body by different amounts: a long rollout uses both; ``fixed_draws`` gives the
    same sequence every time and leaves the running sequence where it was."""
    from modbot.learn import DynamicsEnsemble

    class Shift(ModularDynamics):
        def __init__(self, dx):
            super().__init__(DynamicsConfig(gnn=GNNConfig(hidden=8, cnn_channels=(2,))))
            self.dx = dx

        def predict(self, graph, state, action, heightmap):
            out = {t: v.clone() for t, v in state.items()}
            out["body"][:, 0] += self.dx
            return out

    ens = DynamicsEnsemble([Shift(1.0), Shift(10.0)], seed=3)
    gb = compile_batch(["lwllwl"], [1])
    s = gb.pack_state([torch.zeros(1, 42)])

    def steps(n):
        state, moves = s, []
        for _ in range(n):
            nxt = ens.predict(gb, state, None, None)
            moves.append(float(nxt["body"][0, 0] - state["body"][0, 0]))
            state = nxt
        return moves

    running = steps(40)
    assert set(running) == {1.0, 10.0}
    with ens.fixed_draws():
        first = steps(20)
    after = ens.generator.get_state()
    with ens.fixed_draws():
        second = steps(20)
    assert first == second and set(first) == {1.0, 10.0}
    assert torch.equal(ens.generator.get_state(), after)
    assert len(list(ens.parameters())) == 2 * len(list(Shift(1.0).parameters()))  # frozen() reaches every member


def test_least_progress_draw_takes_per_sample_the_member_that_moves_the_body_least():
    """Two members that each favour one of two samples: every sample gets the slower member's whole answer (body
    and limbs alike), so the batch moves 1 m per step, and the answer stays differentiable in the state."""
    from modbot.learn import DynamicsEnsemble

    class Favour(ModularDynamics):
        def __init__(self, moves, tag):
            super().__init__(DynamicsConfig(gnn=GNNConfig(hidden=8, cnn_channels=(2,))))
            self.moves, self.tag = torch.tensor(moves), tag

        def predict(self, graph, state, action, heightmap):
            out = {t: v + self.tag for t, v in state.items() if t != "body"}
            out["body"] = state["body"].clone()
            out["body"][:, 0] = out["body"][:, 0] + self.moves
            return out

    ens = DynamicsEnsemble([Favour([1.0, 10.0], tag=100.0), Favour([10.0, 1.0], tag=200.0)], draw="least_progress")
    gb = compile_batch(["lwllwl"], [2])
    s = gb.pack_state([torch.zeros(2, 42)])
    s["body"].requires_grad_(True)
    nxt = ens.predict(gb, s, None, None)
    torch.testing.assert_close(nxt["body"][:, 0], torch.tensor([1.0, 1.0]))
    for node_type in ("leg", "wheel"):
        sample = gb.limb_body[node_type]
        torch.testing.assert_close(nxt[node_type][:, 0], torch.where(sample == 0, 100.0, 200.0))
    nxt["body"][:, 0].sum().backward()
    torch.testing.assert_close(s["body"].grad[:, 0], torch.ones(2))
    with pytest.raises(ValueError, match="draw: 'pessimistic' is not one of"):
        DynamicsEnsemble([Favour([1.0, 1.0], 0.0)], draw="pessimistic")


# --- the two phases together -------------------------------------------------------------------------------
def test_policy_learns_to_walk_through_a_learned_model():
    """Model learning then policy optimisation (Algorithm 1 without the simulator): the policy finds, through the
    learned model alone, that driving the hips forward moves the body forward."""
    from modbot.learn import ModularPolicy, PolicyConfig, PolicyOptConfig, PolicyOptimizer, StartStates

    torch.manual_seed(0)
    data = synthetic_trajectories("llnlln", 24, 16, seed=1)
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=32, cnn_channels=(2, 4))))
    ModelTrainer(model, ModelTrainConfig(steps=250, batch_size=64, lr=3e-3, eval_every=50, val_fraction=0.2)).fit(
        [data])
    policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(hidden=16, cnn_channels=(2, 4), update="gru")))
    starts = [StartStates("llnlln", data.states[:, 0])]
    cfg = PolicyOptConfig(batch_size=32, horizon=8, lr=1e-2, validate_every=10, validation_multiplier=2)
    opt = PolicyOptimizer(policy, model, starts, lambda x, y, yaw, z: (-z)[:, None, None].expand(-1, 21, 21), cfg,
                          RewardConfig(stance=0.0))
    before = opt.validate()
    opt.run(25)
    best = 8 * DT * 0.3 * 1.5  # T steps with every hip at full speed in the synthetic world
    assert before < 0.2 * best and opt.validate() > 0.6 * best


def test_face_forward_turns_heading_and_velocity_only():
    s = standing_states("lwllwl", 3, seed=2)
    s[:, 5] = torch.tensor([1.0, -2.5, 0.0])
    speed = torch.tensor([0.3, 0.1, 0.0])
    s[:, 6], s[:, 7], s[:, 8] = speed * torch.cos(s[:, 5]), speed * torch.sin(s[:, 5]), 0.05
    turned = face_forward(s)
    assert torch.all(turned[:, 5] == 0)
    torch.testing.assert_close(turned[:, 6:9], torch.stack([speed, torch.zeros(3), torch.full((3,), 0.05)], 1))
    keep = [i for i in range(s.shape[1]) if i not in (5, 6, 7)]
    assert torch.equal(turned[:, keep], s[:, keep])


def test_turn_to_heading_keeps_speed_and_undoes_with_face_forward():
    s = standing_states("lwllwl", 3, seed=2)
    s[:, 5] = torch.tensor([0.4, -1.0, 3.0])
    s[:, 6], s[:, 7], s[:, 8] = torch.tensor([0.3, -0.2, 0.0]), torch.tensor([0.1, 0.4, -0.3]), 0.05
    heading = torch.tensor([-0.3, 0.2, 1.4])
    turned = turn_to_heading(s, heading)
    assert torch.equal(turned[:, 5], heading)
    torch.testing.assert_close(turned[:, 6:9].norm(dim=1), s[:, 6:9].norm(dim=1))
    torch.testing.assert_close(face_forward(turned), face_forward(s))
    keep = [i for i in range(s.shape[1]) if i not in (5, 6, 7)]
    assert torch.equal(turned[:, keep], s[:, keep])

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
from modbot.learn.model.data import standing_states
from modbot.learn.model.dynamics import apply_delta, clamp_joint_angles, state_delta
from modbot.learn.frames import face_forward, turn_to_heading
from modbot.learn.reward import REWARD_TERMS, nominal_joints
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
def _net(port_aware: bool = True, update: str = "mlp", heightmap: bool = True) -> ModularGNN:
    cfg = TINY.model_copy(update={"port_aware": port_aware, "update": update, "heightmap": heightmap})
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


def test_model_fit_trains_on_mixed_designs():
    torch.manual_seed(0)
    data = [synthetic_trajectories("llnlln", 6, 8, seed=2), synthetic_trajectories("lwllwl", 6, 8, seed=3)]
    model = ModularDynamics(DynamicsConfig(gnn=TINY))
    trainer = ModelTrainer(model, ModelTrainConfig(steps=30, batch_size=16, lr=3e-3,
                                                   eval_every=10, val_fraction=0.2))
    hist = trainer.fit(data)
    losses = hist["train_loss"]
    assert all(math.isfinite(v) for v in losses)
    assert sum(losses[-5:]) < sum(losses[:5])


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
    cfg = RewardConfig()
    r, terms = total_reward(gb, s, s2, a, cfg)
    assert set(terms) == set(REWARD_TERMS)
    f = REWARD_TERMS["forward"](gb, s, s2, a, nominal)
    torch.testing.assert_close(f, torch.tensor([0.1, -0.05, 0.2]))
    torch.testing.assert_close(REWARD_TERMS["stance"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.03, 0.0]))
    torch.testing.assert_close(REWARD_TERMS["effort"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.25, -1.0]))
    torch.testing.assert_close(REWARD_TERMS["roll"](gb, s, s2, a, nominal), torch.tensor([0.0, -0.04, 0.0]))
    assert float(r[2]) == pytest.approx(0.2 - cfg.effort * 1.0)
    assert float(r[0]) == pytest.approx(0.1)
    assert float(r[1]) == pytest.approx(-0.05 - cfg.roll * 0.04 - cfg.stance * 0.03 - cfg.effort * 0.25)
    only_forward = RewardConfig(roll=0, pitch=0, yaw=0, lateral=0, effort=0, stance=0)
    r2, terms2 = total_reward(gb, s, s2, a, only_forward)
    assert set(terms2) == {"forward"} and torch.allclose(r2, f)


def test_removed_reward_terms_load_when_off_and_are_refused_when_on():
    """Configs written before a rejected term was removed carry its weight: 0 loads, anything else is refused."""
    assert RewardConfig.model_validate({"stance": 0.2, "wheel_slip": 0.0, "climb": 0}) == RewardConfig(stance=0.2)
    with pytest.raises(ValueError, match=r"reward.climb = 1.0: this option was removed"):
        RewardConfig.model_validate({"climb": 1.0})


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

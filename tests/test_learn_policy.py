"""The recurrent modular policy, model rollouts (BPTT, latency) and the policy-optimisation phase."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch

from modbot.learn import (
    DynamicsConfig,
    GNNConfig,
    ModularDynamics,
    ModularPolicy,
    NonFiniteLossError,
    PolicyConfig,
    PolicyController,
    PolicyOptConfig,
    PolicyOptimizer,
    RewardConfig,
    StartStates,
    compile_batch,
    compile_design,
    observe,
    rollout,
    route_heightmaps,
)
from modbot.learn.model.data import standing_states
from modbot.learn.policy import gaussian_entropy, geometric_mean_std

torch.set_num_threads(1)

SHIPPED = ["wllllw", "lwllwl", "llwwll", "wlllwl", "lwlwll", "llwllw", "llllll"]
TINY = GNNConfig(hidden=16, cnn_channels=(2, 4), update="gru")
GRID = torch.linspace(-0.75, 0.75, 21)


def sloped_heightmap(slope: torch.Tensor | float):
    """Stand-in for the terrain sampler: a plane rising along +x, sampled on a yaw-aligned 21 × 21 grid."""

    def fn(x, y, yaw, z):
        gx, gy = torch.meshgrid(GRID, GRID, indexing="ij")
        c, s = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
        wx = x[:, None, None] + c * gx - s * gy
        return slope * wx - z[:, None, None]

    return fn


def flat(x, y, yaw, z):
    return (-z)[:, None, None].expand(-1, 21, 21)


def tiny_policy(seed: int = 0) -> ModularPolicy:
    torch.manual_seed(seed)
    return ModularPolicy(PolicyConfig(gnn=TINY))


class ToyDynamics:
    """A hand-written differentiable world: the body moves forward by ``step`` × the mean hip action of its legs;
    joints follow their velocity commands; nothing else changes. ``poison`` makes it return NaN."""

    def __init__(self, step: float = 0.05):
        self.step = step
        self.poison = False
        self.calls = 0

    def predict(self, graph, state, action, heightmap):
        self.calls += 1
        legs = graph.sum_to_body("leg", torch.ones(graph.rows["leg"])).clamp_min(1.0)
        v = graph.sum_to_body("leg", action["leg"][:, 0]) / legs
        dx = self.step * v
        if self.poison:
            dx = dx * float("nan")
        b = state["body"]
        body = torch.cat([b[:, :1] + dx.unsqueeze(1), b[:, 1:6], (12 * dx).unsqueeze(1), b[:, 7:]], 1)
        vel = 3.14 * action["leg"]
        leg = torch.cat([state["leg"][:, :3] + vel / 12, vel], 1)
        return {"body": body, "leg": leg, "wheel": state["wheel"]}


FORWARD_ONLY = RewardConfig(stance=0.0)


def make_optimizer(seed: int = 0, **overrides) -> tuple[PolicyOptimizer, ToyDynamics]:
    model = ToyDynamics()
    cfg = PolicyOptConfig(**{"batch_size": 32, "horizon": 8, "lr": 1e-2, "validate_every": 10,
                             "validation_multiplier": 2, "seed": seed, **overrides})
    starts = [StartStates("llnlln", standing_states("llnlln", 16, 1)),
              StartStates("lwllwl", standing_states("lwllwl", 16, 2))]
    return PolicyOptimizer(tiny_policy(seed), model, starts, flat, cfg, FORWARD_ONLY), model


# --- observation and policy --------------------------------------------------------------------------------
def test_observe_drops_unobservable_fields_and_adds_noise():
    gb = compile_batch(["lwllwl"], 4)
    s = gb.pack_state([torch.arange(4 * 42, dtype=torch.float32).reshape(4, 42)])
    hm = torch.zeros(4, 21, 21)
    obs = observe(gb, s, hm)
    assert obs.nodes["body"].shape == (4, 5)
    torch.testing.assert_close(obs.nodes["body"][0], torch.tensor([3.0, 4.0, 9.0, 10.0, 11.0]))  # roll pitch w
    assert obs.nodes["leg"] is s["leg"] and obs.heightmap is hm
    a = observe(gb, s, hm, 0.1, torch.Generator().manual_seed(0))
    b = observe(gb, s, hm, 0.1, torch.Generator().manual_seed(0))
    torch.testing.assert_close(a.nodes["leg"], b.nodes["leg"])
    noise = (a.nodes["leg"] - s["leg"]).std()
    assert 0.05 < float(noise) < 0.2 and (a.heightmap != 0).any()
    per_field = SimpleNamespace(orientation=0.0, angular_velocity=1.0, joint_angle=0.0, joint_velocity=0.0,
                                heightmap=0.0)
    c = observe(gb, s, hm, per_field, torch.Generator().manual_seed(0))
    assert torch.equal(c.nodes["body"][:, :2], obs.nodes["body"][:, :2])
    assert not torch.equal(c.nodes["body"][:, 2:], obs.nodes["body"][:, 2:])
    assert torch.equal(c.nodes["leg"], s["leg"]) and torch.equal(c.heightmap, hm)


def test_policy_act_on_every_design():
    policy = tiny_policy()
    gb = compile_batch(SHIPPED + ["lnlnwn"], 3)
    s = gb.pack_state([standing_states(d, 3) for d in SHIPPED + ["lnlnwn"]])
    obs = observe(gb, s, flat(s["body"][:, 0], None, None, s["body"][:, 2]))
    h0 = policy.initial_hidden(None, gb)
    assert all(float(v.abs().sum()) == 0 for v in h0.values()) and h0["leg"].shape == (gb.rows["leg"], 16)
    gen = torch.Generator().manual_seed(0)
    a, h, (mean, std) = policy.act(obs, h0, generator=gen)
    assert a["leg"].shape == (gb.rows["leg"], 3) and a["wheel"].shape == (gb.rows["wheel"], 2)
    for t in a:
        assert a[t].abs().max() <= 1.0 and mean[t].abs().max() < 1.0
        assert (std[t] >= 0.02 - 1e-6).all() and (std[t] <= 1.0 + 1e-6).all()
        torch.testing.assert_close(std[t], torch.full_like(std[t], 0.3), atol=0.05, rtol=0)  # init_std
    assert (h["leg"] != 0).any()
    det, _, (m2, _) = policy.act(obs, h0, deterministic=True)
    torch.testing.assert_close(det["leg"], m2["leg"])
    assert not torch.allclose(det["leg"], a["leg"])
    # the hidden vector carries information across steps
    a2, _, (mean2, _) = policy.act(obs, h, deterministic=True)
    assert not torch.allclose(mean2["leg"], m2["leg"])
    flat_actions = gb.unpack_action(det)
    assert [x.shape[1] for x in flat_actions] == [compile_design(d).action_dim for d in SHIPPED + ["lnlnwn"]]
    again = ModularPolicy.from_checkpoint(policy.to_checkpoint())
    torch.testing.assert_close(again.act(obs, h0, deterministic=True)[0]["leg"], det["leg"])


def test_geometric_mean_std_undoes_the_mean_entropy():
    std = torch.tensor([0.02, 0.1, 0.5, 1.0])
    mean_entropy = float(gaussian_entropy(std).mean())
    assert geometric_mean_std(mean_entropy) == pytest.approx((0.02 * 0.1 * 0.5 * 1.0) ** 0.25)


def test_controller_latency_and_flat_io():
    policy = tiny_policy().eval()
    ctrl = PolicyController(policy, "llllll")
    s0, s1 = standing_states("llllll", 1, 0)[0], standing_states("llllll", 1, 1)[0]
    s1[3] = 0.4  # a roll the policy can notice
    hm = torch.full((21, 21), -0.2)
    a0 = ctrl(s0, hm)
    a1 = ctrl(s1, hm)  # computed from s0 (one-step latency)
    assert a0.shape == (18,) and a0.abs().max() <= 1
    ref = PolicyController(policy, "llllll", latency=False)
    r0 = ref(s0, hm)
    r1 = ref(s0, hm)
    torch.testing.assert_close(a0, r0)
    torch.testing.assert_close(a1, r1)
    ref.reset()
    torch.testing.assert_close(ref(s0.numpy(), hm.numpy()), a0)


# --- rollouts ----------------------------------------------------------------------------------------------
class RecordingPolicy(ModularPolicy):
    def act(self, obs, hidden, deterministic=False, generator=None):
        self.seen.append(obs.nodes["body"].detach().clone())
        return super().act(obs, hidden, deterministic, generator)


def test_rollout_latency_and_mid_states():
    torch.manual_seed(0)
    policy = RecordingPolicy(PolicyConfig(gnn=TINY))
    policy.seen = []
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=16, cnn_channels=(2, 4)))).eval()
    gb = compile_batch(["lwllwl", "llllll"], 2)
    s0 = gb.pack_state([standing_states("lwllwl", 2), standing_states("llllll", 2)])
    res = rollout(model, policy, gb, sloped_heightmap(0.1), s0, None, 6, keep_states=True)
    assert res.rewards.shape == (6, 4) and res.entropies.shape == (6, 4) and len(res.states) == 7
    torch.testing.assert_close(policy.seen[0], res.states[0]["body"][:, [3, 4, 9, 10, 11]])
    for t in range(1, 6):  # at step t the policy saw the state of step t-1
        torch.testing.assert_close(policy.seen[t], res.states[t - 1]["body"][:, [3, 4, 9, 10, 11]])
        assert not torch.allclose(policy.seen[t], res.states[t]["body"][:, [3, 4, 9, 10, 11]])
    assert res.mid_state is res.states[3] and res.mid_prev_state is res.states[2]
    assert res.mid_hidden["leg"].shape == (gb.rows["leg"], 16)
    assert set(res.terms) >= {"forward", "roll", "effort"}


def test_bptt_gradient_reaches_policy_through_model_and_heightmap():
    torch.manual_seed(0)
    policy = tiny_policy()
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=16, cnn_channels=(2, 4)))).eval()
    model.requires_grad_(False)
    gb = compile_batch(["lwllwl", "wllllw"], [3, 2])
    s0 = gb.pack_state([standing_states("lwllwl", 3), standing_states("wllllw", 2)])
    slope = torch.tensor(0.2, requires_grad=True)
    res = rollout(model, policy, gb, sloped_heightmap(slope), s0, None, 5,
                  generator=torch.Generator().manual_seed(0))
    loss = -gb.design_mean(res.returns()).mean() - 0.01 * res.entropies.mean()
    loss.backward()
    grads = {n: p.grad for n, p in policy.named_parameters()}
    assert all(g is not None for g in grads.values()), [n for n, g in grads.items() if g is None]
    for part in ("net.heightmap_encoder", "net.encoders.leg", "net.encoders.wheel", "net.updates.body",
                 "net.decoders.leg"):
        assert any(g.abs().sum() > 0 for n, g in grads.items() if n.startswith(part)), part
    assert slope.grad is not None and slope.grad.abs() > 0  # the heightmap lookup is in the graph
    # x enters the model only through the heightmap lookup (the forward reward telescopes), so the gradient of
    # the return w.r.t. the initial x is the gradient through the lookup's pose; detaching the pose removes it
    for detach in (False, True):
        policy.zero_grad()
        slope.grad = None
        x0 = s0["body"][:, :1].clone().requires_grad_(True)
        start = {**s0, "body": torch.cat([x0, s0["body"][:, 1:]], 1)}
        res2 = rollout(model, policy, gb, sloped_heightmap(slope), start, None, 5, detach_heightmap_pose=detach,
                       generator=torch.Generator().manual_seed(0))
        (-res2.returns().sum()).backward()
        assert slope.grad.abs() > 0  # the heightmap values stay in the graph either way
        through_pose = x0.grad.abs().max()
        assert (through_pose == 0) if detach else (through_pose > 1e-8), (detach, through_pose)


def test_route_heightmaps_dispatches_per_sample():
    fns = [sloped_heightmap(0.0), sloped_heightmap(1.0)]
    env = torch.tensor([1, 0, 1])
    x = torch.tensor([1.0, 1.0, 2.0])
    hm = route_heightmaps(fns, env)(x, torch.zeros(3), torch.zeros(3), torch.zeros(3))
    assert float(hm[0, 10, 10]) == pytest.approx(1.0) and float(hm[1, 10, 10]) == 0.0
    assert float(hm[2, 10, 10]) == pytest.approx(2.0)


# --- policy optimisation ----------------------------------------------------------------------------------
def test_policy_optimizer_learns_toy_dynamics():
    opt, _ = make_optimizer()
    start = opt.validate()
    best_possible = opt.config.horizon * 0.05  # every hip at full speed, every step
    assert abs(start) < 0.1 * best_possible
    history = opt.run(25)
    final = opt.validate()
    assert final > 0.75 * best_possible, [round(h["reward"], 3) for h in history]
    assert opt.summary()["steps"] == 25 and opt.nonfinite == 0
    assert history[-1]["reward"] > history[0]["reward"]
    assert len(history[0]["design_rewards"]) == 2 and "forward" in history[0]["terms"]


class RecordingDynamics(ToyDynamics):
    def predict(self, graph, state, action, heightmap):
        self.received.append({k: v.detach().clone() for k, v in action.items()})
        return super().predict(graph, state, action, heightmap)


def test_buffer_mixes_fresh_and_imagined_states():
    opt, _ = make_optimizer()
    opt.step()
    for buf in opt.buffers:
        zero = buf.hidden.flatten(1).abs().sum(1) == 0
        assert int(zero.sum()) == 8 and int((~zero).sum()) == 8  # half fresh (h = 0), half imagined
        imagined = ~zero
        assert not torch.equal(buf.states[imagined], buf.prev[imagined])  # latency state travels along


def test_adaptive_lr_reverts_a_bad_update():
    opt, _ = make_optimizer()
    opt.run(10)
    assert opt.reverts == 0
    good = {k: v.clone() for k, v in opt.policy.state_dict().items()}
    lr = opt.lr
    with torch.no_grad():  # a bad update: every hip now runs backwards
        opt.policy.net.decoders["leg"][-1].bias[0] -= 5.0
    assert opt.validate() < opt.checkpoint_reward
    assert opt.validate_and_adapt() is True
    assert opt.reverts == 1 and opt.lr == pytest.approx(lr * 0.5)
    assert all(pg["lr"] == pytest.approx(lr * 0.5) for pg in opt.optimizer.param_groups)
    for k, v in opt.policy.state_dict().items():
        torch.testing.assert_close(v, good[k])
    stats = opt.step()  # and optimisation continues
    assert math.isfinite(stats["loss"])


def test_nonfinite_loss_is_never_stepped_on():
    opt, model = make_optimizer(max_nonfinite=3)
    opt.run(4)  # ends with a validation check, which sets the checkpoint
    checkpoint = {k: v.clone() for k, v in opt._checkpoint[0].items()}
    model.poison = True
    stats = opt.step()
    assert stats["skipped"] and opt.nonfinite == 1 and math.isnan(stats["loss"])
    for k, v in opt.policy.state_dict().items():
        assert torch.isfinite(v).all()
        torch.testing.assert_close(v, checkpoint[k])  # reverted to the last checkpoint, not stepped
    assert any(e["event"] == "revert" and "non-finite" in e["reason"] for e in opt.events)
    opt.step()
    with pytest.raises(NonFiniteLossError, match="consecutive"):
        opt.step()
    model.poison = False
    assert math.isfinite(opt.step()["loss"])

"""The controller's inference fast path gives the actions of the regular ``observe`` + ``policy.act`` path."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from modbot.learn import GNNConfig, ModularPolicy, PolicyConfig, PolicyController, compile_batch, compile_design
from modbot.learn.networks import HeightmapEncoder
from modbot.learn.policy import observe

torch.set_num_threads(1)
ATOL = 1e-5
TINY = dict(hidden=16, message=8, cnn_channels=(2, 4), update="gru")


def make_policy(seed: int = 0, mirror: bool = False, **gnn) -> ModularPolicy:
    """A fresh policy with non-trivial batch-norm statistics and decoder weights (so every path matters)."""
    torch.manual_seed(seed)
    policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(**{**TINY, **gnn}), mirror=mirror))
    with torch.no_grad():
        for m in policy.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.normal_(0.0, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.normal_(1.0, 0.2)
                m.bias.normal_(0.0, 0.2)
        for dec in policy.net.decoders.values():
            dec[-1].weight.mul_(10.0)
    return policy


def states(design: str, steps: int, batch: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A wandering sequence of plausible states ``(steps, batch, S)`` and heightmaps ``(steps, batch, 21, 21)``."""
    g = compile_design(design)
    gen = torch.Generator().manual_seed(seed)
    s = 0.3 * torch.randn((steps, batch, g.state_dim), generator=gen)
    s[..., 2] += 0.2
    legs = g.state_index["leg"]
    s[..., legs[:, 0]] += math.pi / 2
    s[..., legs[:, 2]] += math.pi / 2
    hm = -0.2 + 0.3 * torch.randn((steps, batch, 21, 21), generator=gen)
    return s, hm


def reference_actions(policy: ModularPolicy, design: str, s: torch.Tensor, hm: torch.Tensor, deterministic=True,
                      noise=0.0, seed: int | None = None) -> list[torch.Tensor]:
    """The regular path, spelled out: one-step latency, observe, eval-mode ``policy.act``, unpack."""
    batch = s.shape[1]
    graph = compile_batch([design], batch)
    gen = torch.Generator().manual_seed(seed) if seed is not None else None
    was = policy.training
    policy.eval()
    hidden, out = policy.initial_hidden(None, graph), []
    with torch.no_grad():
        for t in range(s.shape[0]):
            k = max(t - 1, 0)
            obs = observe(graph, graph.pack_state([s[k]]), hm[k], noise, gen)
            action, hidden, _ = policy.act(obs, hidden, deterministic, gen)
            out.append(graph.unpack_action(action)[0])
    policy.train(was)
    return out


def run(ctrl: PolicyController, s: torch.Tensor, hm: torch.Tensor) -> list[torch.Tensor]:
    return [ctrl(s[t], hm[t]).clone() for t in range(s.shape[0])]


@pytest.mark.parametrize("design", ["llllll", "lwllwl", "lnlnwn", "wllllw", "wwwwww", "lnnnnn"])
@pytest.mark.parametrize("batch", [1, 3])
def test_fast_path_matches_act(design, batch):
    policy = make_policy()
    ctrl = PolicyController(policy, design, batch=batch)
    assert ctrl._step is not None  # the fast path is in use
    s, hm = states(design, 8, batch)
    fast = run(ctrl, s, hm)
    ref = reference_actions(policy, design, s, hm)
    plain = run(PolicyController(policy, design, batch=batch, fast=False), s, hm)
    for a, r, p in zip(fast, ref, plain):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
        torch.testing.assert_close(p, r, atol=ATOL, rtol=0)
    assert fast[-1].abs().max() > 1e-3  # not a trivially zero policy


@pytest.mark.parametrize("design", ["lwllwl", "wlllwl", "lnlnwn", "lnnnnn"])
@pytest.mark.parametrize("batch", [1, 3])
@pytest.mark.parametrize("port_aware", [True, False])
def test_fast_path_matches_act_for_mirror_policies(design, batch, port_aware):
    policy = make_policy(4, mirror=True, port_aware=port_aware)
    s, hm = states(design, 6, batch, seed=2)
    ctrl = PolicyController(policy, design, batch=batch)
    assert ctrl._step is not None
    for a, r in zip(run(ctrl, s, hm), reference_actions(policy, design, s, hm)):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
    noisy = PolicyController(policy, design, batch=batch, deterministic=False, noise=0.05,
                             generator=torch.Generator().manual_seed(3))
    ref = reference_actions(policy, design, s, hm, deterministic=False, noise=0.05, seed=3)
    for a, r in zip(run(noisy, s, hm), ref):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)


def test_mirror_step_carries_the_policys_hidden_vectors_stacked():
    policy = make_policy(4, mirror=True)
    design = "lwllwl"
    s, hm = states(design, 3, 2, seed=5)
    ctrl = PolicyController(policy, design, batch=2)
    run(ctrl, s, hm)
    step = ctrl._step
    carried = ctrl.hidden
    assert all(carried[t].shape[0] == 2 * ctrl.graph.rows[t] for t in carried)  # both halves, one row each
    as_policy = step.policy_hidden(carried)
    assert all(as_policy[t].shape == (ctrl.graph.rows[t], policy.hidden_size) for t in as_policy)
    for t, h in step.step_hidden(as_policy).items():
        torch.testing.assert_close(h, carried[t], atol=0, rtol=0)
    # the policy's own act, fed the converted vectors, takes the next step exactly as the controller does
    graph = ctrl.graph
    policy.eval()
    obs = observe(graph, graph.pack_state([s[2]]), hm[2])
    expected, _, _ = policy.act(obs, as_policy, True, None)
    torch.testing.assert_close(ctrl(s[2], hm[2]), graph.unpack_action(expected)[0], atol=ATOL, rtol=0)


@pytest.mark.parametrize("gnn", [
    dict(port_aware=False),
    dict(port_aware=False, aggregation="mean"),
    dict(aggregation="mean"),
    dict(combine="concat"),
    dict(activation="elu"),
    dict(activation="tanh", encoder_layers=2, decoder_layers=3),
    dict(activation="relu"),
    dict(heightmap=False),
    dict(cnn_channels=(3,)),
    dict(cnn_channels=(2, 3, 4)),
    dict(update="mlp"),
])
@pytest.mark.parametrize("design", ["llllll", "lwllwl"])
def test_fast_path_matches_act_across_architectures(gnn, design):
    policy = make_policy(1, **gnn)
    s, hm = states(design, 5, 2, seed=3)
    ctrl = PolicyController(policy, design, batch=2)
    assert ctrl._step is not None
    fast = run(ctrl, s, hm)
    for a, r in zip(fast, reference_actions(policy, design, s, hm)):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)


def test_heightmap_encoder_fast_path_matches_module():
    from modbot.learn.networks import _HeightmapStep

    torch.manual_seed(0)
    for channels in [(8, 16), (4,), (3, 5, 7)]:
        enc = HeightmapEncoder(channels)
        with torch.no_grad():
            enc.norm.running_mean.normal_()
            enc.norm.running_var.uniform_(0.5, 2.0)
        enc.eval()
        for nb in (1, 4):
            x = torch.randn(nb, 21, 21)
            with torch.inference_mode():
                torch.testing.assert_close(_HeightmapStep(enc, nb)(x), enc(x), atol=1e-6, rtol=1e-5)


def test_stochastic_and_noisy_fast_path_draws_like_act():
    policy = make_policy(2)
    design = "lwllwl"
    s, hm = states(design, 6, 2, seed=1)
    ctrl = PolicyController(policy, design, batch=2, deterministic=False, noise=0.05,
                            generator=torch.Generator().manual_seed(7))
    fast = run(ctrl, s, hm)
    ref = reference_actions(policy, design, s, hm, deterministic=False, noise=0.05, seed=7)
    for a, r in zip(fast, ref):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
    det = reference_actions(policy, design, s, hm)
    assert not torch.allclose(fast[-1], det[-1])  # the noise did something


def test_fast_path_leaves_train_flag_and_follows_parameter_updates():
    policy = make_policy(3).train()
    design = "llllll"
    s, hm = states(design, 4, 1, seed=2)
    ctrl = PolicyController(policy, design)
    before = run(ctrl, s, hm)
    assert policy.training  # untouched: no eval()/train() toggling
    for a, r in zip(before, reference_actions(policy, design, s, hm)):  # eval-mode semantics all the same
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
    # in-place updates (as an optimiser or load_state_dict makes) are seen without a rebuild
    opt = torch.optim.Adam(policy.parameters(), lr=0.05)
    loss = sum(p.square().sum() for p in policy.parameters())
    loss.backward()
    opt.step()
    other = make_policy(9)
    policy.input_norm.load_state_dict(other.input_norm.state_dict())
    policy.net.heightmap_encoder.norm.load_state_dict(other.net.heightmap_encoder.norm.state_dict())
    step = ctrl._step
    ctrl.hidden = policy.initial_hidden(None, ctrl.graph)  # a reset without the rebuild
    ctrl.delay.reset()
    after = run(ctrl, s, hm)
    ref = reference_actions(policy, design, s, hm)
    for a, r in zip(after, ref):
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
    assert ctrl._step is step
    assert not torch.allclose(after[-1], before[-1])


def test_flat_io_forms_and_errors():
    policy = make_policy(4)
    design = "llllll"
    s, hm = states(design, 3, 1)
    a = PolicyController(policy, design)
    b = PolicyController(policy, design)
    for t in range(3):
        x = a(s[t, 0].double().numpy(), hm[t, 0].double().numpy())  # unbatched float64 numpy
        y = b(s[t], hm[t])  # batched float32 tensors
        assert x.shape == (18,) and y.shape == (1, 18)
        torch.testing.assert_close(x, y[0])
    x += 1.0  # an ordinary tensor, not an inference-mode one
    with pytest.raises(ValueError, match="state"):
        a(np.zeros(5), hm[0, 0].numpy())
    # the latency buffer holds a copy: changing the caller's array afterwards changes nothing
    c, d = PolicyController(policy, design), PolicyController(policy, design)
    s0 = s[0, 0].clone()
    c(s0, hm[0, 0])
    d(s[0, 0], hm[0, 0])
    s0 += 1.0
    torch.testing.assert_close(c(s[1, 0], hm[1, 0]), d(s[1, 0], hm[1, 0]))


def test_policies_that_override_act_take_the_plain_path():
    class Recording(ModularPolicy):
        def act(self, obs, hidden, deterministic=False, generator=None):
            self.calls = getattr(self, "calls", 0) + 1
            return super().act(obs, hidden, deterministic, generator)

    torch.manual_seed(0)
    policy = Recording(PolicyConfig(gnn=GNNConfig(**TINY)))
    ctrl = PolicyController(policy, "llllll")
    assert ctrl._step is None
    s, hm = states("llllll", 2, 1)
    run(ctrl, s, hm)
    assert policy.calls == 2


def test_layers_without_a_functional_form_take_the_plain_path():
    policy = make_policy(5)
    policy.net.decoders["leg"] = torch.nn.Sequential(torch.nn.Dropout(0.5), *policy.net.decoders["leg"])
    policy.train()
    ctrl = PolicyController(policy, "llllll")
    assert ctrl._step is None
    s, hm = states("llllll", 3, 1)
    for a, r in zip(run(ctrl, s, hm), reference_actions(policy, "llllll", s, hm)):  # eval mode: no dropout
        torch.testing.assert_close(a, r, atol=ATOL, rtol=0)
    assert policy.training

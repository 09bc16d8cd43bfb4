"""A policy that observes its heading error (``policy.observe_heading``): widening a policy trained without one
keeps its function, every path that runs the policy hands it the heading, and behaviour cloning learns to use it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from modbot.design.design import Design
from modbot.learn import GNNConfig, ModularPolicy, PolicyConfig, compile_batch, compile_design
from modbot.learn.controller import PolicyController
from modbot.learn.imitation import CloneConfig, Demonstrations, clone
from modbot.learn.policy import YAW, heading_error, observe

torch.set_num_threads(1)
DESIGN = "llllnl"
SMALL = GNNConfig(hidden=16, message=8, cnn_channels=(2, 4), update="gru", out_init_scale=3.0)


def history(design: str, steps: int = 12, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """``(steps, S)`` random states with yaws across ±π, and ``(steps, 21, 21)`` heightmaps."""
    g = compile_design(design)
    gen = torch.Generator().manual_seed(seed)
    s = 0.3 * torch.randn((steps, g.state_dim), generator=gen)
    s[:, YAW] = torch.linspace(-3.0, 3.0, steps)
    return s, -0.2 + 0.1 * torch.randn((steps, 21, 21), generator=gen)


def actions(policy: ModularPolicy, design: str, states: torch.Tensor, heightmaps: torch.Tensor,
            fast: bool = True) -> torch.Tensor:
    controller = PolicyController(policy, design, fast=fast)
    return torch.stack([controller(s, h) for s, h in zip(states, heightmaps)])


@pytest.mark.parametrize("mirror", [False, True])
def test_widening_keeps_the_function_until_training_gives_the_heading_weight(mirror):
    torch.manual_seed(0)
    policy = ModularPolicy(PolicyConfig(gnn=SMALL, mirror=mirror)).eval()
    wide = policy.observing_heading().eval()
    assert wide.config.observe_heading and not policy.config.observe_heading
    assert wide.observing_heading() is wide
    s, hm = history(DESIGN)
    before = actions(policy, DESIGN, s, hm)
    assert before.abs().max() > 0.05
    torch.testing.assert_close(actions(wide, DESIGN, s, hm), before, atol=1e-6, rtol=0)
    # the policy trained without a compass ignores the yaw; the widened one, once its new weights are not zero,
    # does not: so the equality above is a real check
    turned = s.clone()
    turned[:, YAW] = -turned[:, YAW]
    torch.testing.assert_close(actions(policy, DESIGN, turned, hm), before, atol=1e-6, rtol=0)
    with torch.no_grad():
        wide.net.encoders.body[0][0].weight[:, 5:7].normal_()
    assert (actions(wide, DESIGN, turned, hm) - actions(wide, DESIGN, s, hm)).abs().max() > 1e-2


def test_the_fast_and_plain_controllers_hand_the_policy_the_same_heading():
    torch.manual_seed(1)
    policy = ModularPolicy(PolicyConfig(gnn=SMALL, mirror=True, observe_heading=True))
    s, hm = history("lwlnlw")
    torch.testing.assert_close(actions(policy, "lwlnlw", s, hm, fast=True),
                               actions(policy, "lwlnlw", s, hm, fast=False), atol=1e-5, rtol=0)


def test_heading_error_wraps_and_a_heading_policy_refuses_an_observation_without_one():
    body = torch.zeros(4, 12)
    body[:, YAW] = torch.tensor([0.5, 2 * np.pi + 0.5, -2 * np.pi - 3.0, 4.0])
    torch.testing.assert_close(heading_error(body), torch.tensor([0.5, 0.5, -3.0, 4.0 - 2 * np.pi]))
    policy = ModularPolicy(PolicyConfig(gnn=SMALL, observe_heading=True))
    g = compile_batch([DESIGN], 1)
    s, hm = history(DESIGN, steps=1)
    obs = observe(g, g.pack_state([s]), hm)
    obs.heading = None
    with pytest.raises(ValueError, match="observe_heading"):
        policy.distribution(obs, None)


def test_cloning_a_gait_that_steers_by_the_heading_learns_to_use_it():
    """Labels that depend on the yaw alone: a policy that cannot see it is stuck at their variance, a widened one
    fits them."""
    g = compile_design(DESIGN)
    gen = torch.Generator().manual_seed(2)
    n, steps = 16, 30
    states = 0.05 * torch.randn((n, steps + 1, g.state_dim), generator=gen)
    states[:, :, YAW] = (torch.rand((n, 1), generator=gen) - 0.5) * 1.6  # each episode holds one heading error
    labels = (-0.8 * torch.sin(states[:, :-1, YAW:YAW + 1])).expand(n, steps, g.action_dim).contiguous()
    demos = Demonstrations(Design.from_string(DESIGN), states, torch.zeros((n, steps + 1, 21, 21)), labels,
                           torch.full((n,), steps))
    config = CloneConfig(steps=120, batch=16, window=8, burn_in=2, lr=3e-3)
    losses = {}
    for observe_heading in (False, True):
        torch.manual_seed(3)
        policy = ModularPolicy(PolicyConfig(gnn=SMALL, mirror=True))
        if observe_heading:
            policy = policy.observing_heading()
        fit = clone(policy, [demos], config, torch.Generator().manual_seed(4))
        losses[observe_heading] = fit["loss_mean_last10"]
    variance = labels.var().item()
    assert losses[False] > 0.5 * variance
    assert losses[True] < 0.2 * variance


def test_an_exported_heading_policy_reads_the_yaw_and_matches_the_torch_policy(tmp_path):
    import json

    import onnx

    from modbot import paths
    from modbot.export import export_policy
    from modbot.learn.policy_file import atomic_save, load_policy_file
    from modbot.runtime import OnnxPolicy

    data = load_policy_file(paths.checkpoints_dir() / "modbot-wide.pt")
    torch.manual_seed(5)
    policy = ModularPolicy.from_checkpoint(data["policy"]).observing_heading()
    with torch.no_grad():
        policy.net.encoders.body[0][0].weight[:, 5:7].normal_()
    atomic_save({**data, "policy": policy.to_checkpoint()}, tmp_path / "heading.pt")
    out = export_policy(tmp_path / "heading.pt", Design.from_string(DESIGN), tmp_path / "heading.onnx")["output"]
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    layout = json.loads(meta["modbot.observation_layout"])
    assert layout["fields"][5] == "body.yaw" and layout["from_state"][:6] == [3, 4, 9, 10, 11, YAW]
    s, hm = history(DESIGN, steps=10, seed=6)
    s[:, YAW] += 2 * np.pi  # a yaw not wrapped: the graph's sine and cosine do not care
    runtime = OnnxPolicy(out)
    exported = np.array([runtime.step(x.numpy().astype(float), h.numpy()) for x, h in zip(s, hm)]) / runtime.scale
    reference = actions(policy.eval(), DESIGN, s, hm).numpy()
    assert np.abs(exported - reference).max() < 1e-4
    assert np.abs(np.diff(reference, axis=0)).max() > 1e-2  # the actions move with the yaw and the rest

"""Relabelled design graphs (``modbot.learn.port_swap``) and their use in policy optimisation."""

from __future__ import annotations

import math

import pytest
import torch

from modbot.learn import compile_batch, rollout
from modbot.learn.data import standing_states
from modbot.learn.port_swap import swap_leg_and_wheel_ports
from test_learn_policy import ToyDynamics, flat, make_optimizer, tiny_policy

torch.set_num_threads(1)

DESIGNS = ["llwwll", "wllllw", "llllll"]


def per_sample_ports(graph, t: str, d: int) -> torch.Tensor:
    """(B_d, n_t) ports of design d's limbs of type t, in row order."""
    o = graph.offsets[t]
    return graph.limb_port[t][o[d]:o[d + 1]].reshape(graph.sizes[d], -1)


def test_a_chosen_sample_trades_the_ports_of_one_leg_and_one_wheel_and_nothing_else_changes():
    graph = compile_batch(DESIGNS, 200)
    swapped = swap_leg_and_wheel_ports(graph, 0.5, torch.Generator().manual_seed(0))
    assert swapped is not graph and swapped.limb_body is graph.limb_body and swapped.rows == graph.rows
    for d in range(2):
        legs0, legs1 = per_sample_ports(graph, "leg", d), per_sample_ports(swapped, "leg", d)
        wheels0, wheels1 = per_sample_ports(graph, "wheel", d), per_sample_ports(swapped, "wheel", d)
        moved_leg, moved_wheel = legs0 != legs1, wheels0 != wheels1
        assert (moved_leg.sum(1) <= 1).all() and torch.equal(moved_leg.any(1), moved_wheel.any(1))
        assert (moved_wheel.sum(1) <= 1).all()
        chosen = moved_leg.any(1)
        assert 0.4 < float(chosen.float().mean()) < 0.6
        # the leg took the wheel's port and the wheel the leg's: each sample's ports stay a permutation
        assert torch.equal(legs1[moved_leg], wheels0[moved_wheel]) and torch.equal(wheels1[moved_wheel],
                                                                                   legs0[moved_leg])
        before = torch.cat([legs0, wheels0], 1).sort(1).values
        assert torch.equal(torch.cat([legs1, wheels1], 1).sort(1).values, before)
        # every leg and every wheel gets picked sometimes, so all single-swap compositions are met
        assert moved_leg.any(0).all() and moved_wheel.any(0).all()
    assert torch.equal(per_sample_ports(swapped, "leg", 2), per_sample_ports(graph, "leg", 2))  # no wheel to trade


def test_fraction_zero_or_nothing_to_trade_returns_the_graph_and_one_relabels_every_mixed_sample():
    graph = compile_batch(DESIGNS, 8)
    assert swap_leg_and_wheel_ports(graph, 0.0) is graph
    legs_only = compile_batch(["llllll", "llnlln"], 8)
    assert swap_leg_and_wheel_ports(legs_only, 1.0) is legs_only
    every = swap_leg_and_wheel_ports(graph, 1.0, torch.Generator().manual_seed(1))
    for d in range(2):
        assert (per_sample_ports(every, "wheel", d) != per_sample_ports(graph, "wheel", d)).any(1).all()
    with pytest.raises(ValueError, match=r"port swap fraction must be in \[0, 1\], got 1.5"):
        swap_leg_and_wheel_ports(graph, 1.5)


def test_the_policy_sees_the_relabelled_graph_and_the_model_the_true_one():
    policy, model = tiny_policy(), ToyDynamics()
    gb = compile_batch(["lwllwl"], 4)
    view = swap_leg_and_wheel_ports(gb, 1.0, torch.Generator().manual_seed(0))
    s0 = gb.pack_state([standing_states("lwllwl", 4)])
    seen_by_policy, seen_by_model = [], []
    act, predict = policy.act, model.predict
    policy.act = lambda obs, h, **k: seen_by_policy.append(obs.graph) or act(obs, h, **k)
    model.predict = lambda graph, *a: seen_by_model.append(graph) or predict(graph, *a)
    common = dict(keep_states=True, deterministic=True)
    relabelled = rollout(model, policy, gb, flat, s0, None, 3, policy_graph=view, **common)
    assert all(g is view for g in seen_by_policy) and all(g is gb for g in seen_by_model)
    true = rollout(model, policy, gb, flat, s0, None, 3, **common)
    assert not torch.allclose(relabelled.actions[0]["leg"], true.actions[0]["leg"])  # the view changes the gait


def test_training_rollouts_relabel_afresh_each_step_and_validation_never():
    opt, _ = make_optimizer(port_swap_fraction=0.5)
    plain = make_optimizer()[0]
    assert plain._policy_view(plain.graph) is None
    assert opt.validate() == plain.validate()
    passed = []
    inner = opt._rollout
    opt._rollout = lambda *a, **k: passed.append(k.get("policy_graph")) or inner(*a, **k)
    opt.step()  # the first step validates (true graph), then rolls out for its gradient (relabelled)
    opt.step()
    assert len(passed) == 3 and passed[0] is None
    views = passed[1:]
    o = opt.graph.offsets["wheel"]
    for view in views:  # lwllwl's samples (design 1) are relabelled, llnlln's (no wheel) never
        moved = view.limb_port["wheel"][o[1]:o[2]] != opt.graph.limb_port["wheel"][o[1]:o[2]]
        assert moved.any() and not moved.all()
        torch.testing.assert_close(view.limb_port["leg"][:opt.graph.offsets["leg"][1]],
                                   opt.graph.limb_port["leg"][:opt.graph.offsets["leg"][1]])
    assert not torch.equal(views[0].limb_port["wheel"], views[1].limb_port["wheel"])
    assert math.isfinite(opt.history[-1]["reward"])

"""Left-right mirror images: the maps are involutions, agree with the simulator, and make the policy equivariant."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from modbot.learn import GNNConfig, ModularPolicy, PolicyConfig, compile_batch, compile_design
from modbot.learn.mirror import mirror_design, mirror_flat, mirror_heightmap
from modbot.learn.policy import observe

torch.set_num_threads(1)
DESIGNS = ["lwllwl", "wllllw", "llwwll", "wlllwl", "lwlwll", "llwllw", "lnlnwn", "wnnnnn"]


@pytest.mark.parametrize("design", DESIGNS)
def test_mirror_is_an_involution_onto_the_twin_design(design):
    twin = mirror_design(design)
    assert mirror_design(twin).to_string() == design
    g, tg = compile_design(design), compile_design(twin)
    s = torch.randn(4, g.state_dim)
    a = torch.randn(4, g.action_dim)
    assert mirror_flat(design, s).shape == (4, tg.state_dim)
    torch.testing.assert_close(mirror_flat(twin, mirror_flat(design, s)), s)
    torch.testing.assert_close(mirror_flat(twin, mirror_flat(design, a, "action"), "action"), a)
    assert not torch.allclose(mirror_flat(design, s), s)


def test_symmetric_design_standing_still_is_its_own_mirror_image():
    from modbot.learn.model.data import standing_states

    s = standing_states("wllllw", 1, noise=0.0)
    torch.testing.assert_close(mirror_flat("wllllw", s), s)


def test_mirror_flat_names_the_expected_size():
    with pytest.raises(ValueError, match="expected last dimension"):
        mirror_flat("lwllwl", torch.zeros(3))
    with pytest.raises(ValueError, match="kind must be"):
        mirror_flat("lwllwl", torch.zeros(3), "observation")


def test_mirror_maps_agree_with_the_simulator():
    """An asymmetric design and its twin, mirrored actions: the states stay mirror images of each other."""
    from modbot.design.design import Design
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    design = "wlllwl"
    terrain = make_terrain("flat", 0)
    g = compile_design(design)
    # positions and angles: velocities jitter too much with contacts for a tight bound
    angles = [0, 1, 2, 3, 4, 5] + [row[i] for row in g.state_index["leg"].tolist() for i in range(3)] + [
        row[0] for row in g.state_index["wheel"].tolist()]

    def mirror(x, kind="state"):
        return mirror_flat(design, torch.tensor(x, dtype=torch.float32), kind).numpy()

    with Simulator(Design.from_string(design), terrain) as a, Simulator(mirror_design(design), terrain) as b:
        sa, sb = a.reset(perturb=False), b.reset(perturb=False)
        rng = np.random.default_rng(0)
        body, joints = [np.abs(mirror(sa) - sb)[:6].max()], [np.abs(mirror(sa) - sb)[angles[6:]].max()]
        for _ in range(15):
            u = np.clip(rng.normal(0.0, 0.6, len(a.joints)), -1, 1)
            sa, sb = a.step(u), b.step(mirror(u, "action"))
            body.append(np.abs(mirror(sa) - sb)[:6].max())
            joints.append(np.abs(mirror(sa) - sb)[angles[6:]].max())
    assert abs(sa[5]) > 0.2  # it turned, so the yaw's sign was tested
    assert max(body) < 0.05  # body pose (m, rad); a wrong action map is off by 0.5 within 15 steps
    # A wrong index or sign in the map is off by a joint's whole range at every step. A joint swinging near its
    # no-load speed has little torque left and the two contact solvers part now and then (up to 0.3 rad for a
    # step on the torque-speed actuators): the median over the steps is what tests the map.
    assert np.median(joints) < 0.05
    assert abs(sa[5] + sb[5]) < 0.05 and abs(sa[1] + sb[1]) < 0.02


def _actions(policy, design, s, hm):
    graph = compile_batch([design], s.shape[1])
    hidden, out = policy.initial_hidden(None, graph), []
    with torch.no_grad():
        for t in range(s.shape[0]):
            action, hidden, _ = policy.act(observe(graph, graph.pack_state([s[t]]), hm[t]), hidden, True)
            out.append(graph.unpack_action(action)[0])
    return torch.stack(out)


@pytest.mark.parametrize("design", ["lwllwl", "wlllwl"])
@pytest.mark.parametrize("train_mode", [False, True])
@pytest.mark.parametrize("port_aware", [True, False])
@pytest.mark.parametrize("observe_heading", [False, True])  # the mirror image's heading error has the other sign
def test_mirror_policy_answers_a_mirrored_history_with_mirrored_actions(design, train_mode, port_aware,
                                                                         observe_heading):
    g = compile_design(design)
    gen = torch.Generator().manual_seed(0)
    s = 0.3 * torch.randn((5, 3, g.state_dim), generator=gen)
    s[..., g.state_index["leg"][:, 0]] += torch.pi / 2
    s[..., g.state_index["leg"][:, 2]] += torch.pi / 2
    hm = -0.2 + 0.3 * torch.randn((5, 3, 21, 21), generator=gen)
    twin = mirror_design(design)
    errors = {}
    for mirror in (True, False):
        torch.manual_seed(1)
        policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(hidden=16, message=8, cnn_channels=(2, 4), update="gru",
                                                          out_init_scale=3.0, port_aware=port_aware),
                                            mirror=mirror, observe_heading=observe_heading))
        policy.train(train_mode)
        a = _actions(policy, design, s, hm)
        a_twin = _actions(policy, twin, mirror_flat(design, s), mirror_heightmap(hm))
        assert a.abs().max() > 0.05
        errors[mirror] = (a_twin - mirror_flat(design, a, "action")).abs().max().item()
    assert errors[True] < 1e-5
    assert errors[False] > 1e-2  # a plain policy is not equivariant, so the check above can fail


def test_model_trained_with_mirror_data_predicts_the_twin_design():
    """Data of one asymmetric design only; with ``mirror_data`` the model learns its twin's (mirrored) motion."""
    from modbot.learn import DynamicsConfig, ModelTrainConfig, ModelTrainer, ModularDynamics
    from test_learn_core import flat_heightmap, synthetic_trajectories

    data = synthetic_trajectories("llnlln", 24, 16, seed=1)
    twin = mirror_design("llnlln").to_string()
    g = compile_design("llnlln")
    s = data.states[:4, 3]
    a = torch.zeros(4, g.action_dim)
    a[:, g.action_index["leg"][:, 0]] = 1.0  # full-speed hips: the body moves forward at 0.45 m/s
    speeds = {}
    for mirror in (False, True):
        torch.manual_seed(0)
        model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=32, cnn_channels=(2, 4))))
        ModelTrainer(model, ModelTrainConfig(steps=500, batch_size=128, lr=3e-3, eval_every=100, val_fraction=0.2,
                                             mirror_data=mirror)).fit([data])
        with torch.no_grad():
            nxt = model.predict(twin, mirror_flat("llnlln", s), mirror_flat("llnlln", a, "action"),
                                flat_heightmap(4))
        speeds[mirror] = nxt[:, 6]
    torch.testing.assert_close(speeds[True], torch.full((4,), 0.45), atol=0.08, rtol=0)
    assert (speeds[False] - 0.45).abs().mean() > 0.1  # without the mirror images the twin is unknown


def test_model_fit_mirrors_each_dataset_once_and_copies_none(monkeypatch):
    """The split, the newest share and the mirror images index the given data instead of copying it (a 50-iteration
    paper run, 3 GB of data, was killed for memory at 21 GB during a model fit)."""
    import modbot.learn.model.training as model_training
    from modbot.learn import DynamicsConfig, ModelTrainConfig, ModelTrainer, ModularDynamics
    from test_learn_core import synthetic_trajectories

    data = [synthetic_trajectories("llnlln", 10, 8, seed=1), synthetic_trajectories("llnlln", 10, 8, seed=2)]
    mirrored, twins, parts = [], [], []
    real_mirror, real_windows = model_training.mirror_trajectories, model_training._Windows.__init__

    def mirror(d):
        mirrored.append(d)
        twins.append(real_mirror(d))
        return twins[-1]

    monkeypatch.setattr(model_training, "mirror_trajectories", mirror)
    monkeypatch.setattr(model_training._Windows, "__init__",
                        lambda self, p, h: parts.extend(p) or real_windows(self, p, h))
    ModelTrainer(ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=8, cnn_channels=(2, 2)))),
                 ModelTrainConfig(steps=2, batch_size=8, val_fraction=0.2, mirror_data=True)).fit(data)
    assert sorted(map(id, mirrored)) == sorted(map(id, data))  # train and validation share one twin each
    storage = {d.heightmaps.data_ptr() for d in data} | {t.heightmaps.data_ptr() for t in twins}
    assert {p.data.heightmaps.data_ptr() for p in parts} <= storage
    assert len({p.data.heightmaps.data_ptr() for p in parts}) == 4  # two datasets and their two twins

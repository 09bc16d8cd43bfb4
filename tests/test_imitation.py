"""Fine-tuning by imitation: noisy demonstrations, their labels, behaviour cloning, and the trainer's imitation
iterations (a tiny run resumed exactly, and a tiny learning check that cloning fits a gait)."""

import csv
import shutil

import numpy as np
import pytest
import torch
from training_runs import run_keeping_snapshot

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.learn.graph import compile_design
from modbot.learn.imitation import CloneConfig, Demonstrations, clone, window_loss
from modbot.learn.networks import GNNConfig
from modbot.learn.policy import ModularPolicy, PolicyConfig
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.train.config import load_config, resume_config
from modbot.train.imitation import gait_labels
from modbot.train.trainer import Trainer

DESIGN = Design.from_string("wlllwl")
DESIGN_STATE = compile_design(DESIGN).state_dim
GAIT = "tripod:lift=0.1"
TINY = {"designs": ["wlllwl"], "terrains": ["stairs"], "iterations": 2, "workers": 1, "eval_episodes": 1,
        "eval_steps": 16, "select_top": 2, "select_episodes": 1, "select_height_cm": [2.0],
        "imitation": {"gaits": ["tripod", GAIT], "search_episodes": 1, "heights_cm": [2.0], "episodes": 2,
                      "steps": 16, "clone": {"steps": 3, "batch": 2, "window": 8}}}


def _episode(controller: str, steps: int, seed: int = 3):
    with Simulator(DESIGN, make_terrain("stairs", 2.0, 0)) as sim:
        return run_episode(sim, make_controller(controller, DESIGN), steps, seed)


@pytest.mark.parametrize("spec", ["noisy:x:tripod", "noisy:-0.1:tripod", "noisy:0.1:", "noisy:0.1:noisy:0.1:tripod",
                                  "noisy:0.1:policy.pt", "noisy:0.1"])
def test_a_bad_noisy_spec_is_refused_naming_it(spec):
    with pytest.raises(ValueError, match="noisy:STD:SPEC"):
        make_controller(spec, DESIGN)


def test_noise_leaves_the_gaits_path_within_the_command_range_and_repeats_with_its_seed():
    clean = make_controller(GAIT, DESIGN)
    quiet = make_controller(f"noisy:0:{GAIT}", DESIGN)
    state = np.zeros(DESIGN_STATE)
    for c in (clean, quiet):
        c.reset(7)
    assert np.allclose([quiet.act(state) for _ in range(5)], [clean.act(state) for _ in range(5)])
    runs = []
    for _ in range(2):
        noisy = make_controller(f"noisy:0.3:{GAIT}", DESIGN)
        noisy.reset(7)
        runs.append(np.array([noisy.act(state) for _ in range(20)]))
    clean.reset(7)
    reference = np.array([clean.act(state) for _ in range(20)])
    assert np.array_equal(runs[0], runs[1])  # the episode's seed draws the noise
    assert np.abs(runs[0]).max() <= 1.0
    assert np.abs(runs[0] - reference).mean() > 0.05  # it moves off the gait's commands



def test_labels_are_what_the_gait_commanded_when_it_drove():
    trajectory = _episode(GAIT, 30)
    labels = gait_labels(GAIT, DESIGN, trajectory.states)
    assert labels.shape == trajectory.actions.shape
    assert np.allclose(labels, trajectory.actions, atol=1e-5)
    noisy = _episode(f"noisy:0.3:{GAIT}", 30)
    relabelled = gait_labels(GAIT, DESIGN, noisy.states)
    assert not np.allclose(relabelled, noisy.actions, atol=1e-2)  # labels are the gait's, not what was executed


def test_a_sighted_gaits_labels_read_the_episodes_heightmaps():
    sighted = "tripod:sighted=true,lift=0.06"
    with Simulator(DESIGN, make_terrain("stairs", 10.0, 0)) as sim:
        trajectory = run_episode(sim, make_controller(sighted, DESIGN), 40, 3)
    labels = gait_labels(sighted, DESIGN, trajectory.states, trajectory.heightmaps)
    assert np.allclose(labels, trajectory.actions, atol=1e-5)
    flat = gait_labels(sighted, DESIGN, trajectory.states, np.zeros_like(trajectory.heightmaps) - 0.2)
    assert not np.allclose(flat, trajectory.actions, atol=1e-2)  # the heightmap changes what it commands
    with pytest.raises(ValueError, match="needs the heightmap"):
        gait_labels(sighted, DESIGN, trajectory.states)


def _demos(lengths: list[int], steps: int, pad_label: float = 0.0) -> Demonstrations:
    rng = np.random.default_rng(0)
    s, a = DESIGN_STATE, DESIGN.num_joints
    n = len(lengths)
    states = torch.from_numpy(rng.normal(0, 0.1, (n, steps + 1, s)).astype(np.float32))
    labels = torch.from_numpy(rng.uniform(-0.5, 0.5, (n, steps, a)).astype(np.float32))
    demos = Demonstrations(DESIGN, states, torch.zeros(n, steps + 1, 21, 21), labels, torch.tensor(lengths))
    for k, n in enumerate(lengths):
        demos.labels[k, n:] = pad_label
    return demos


def test_steps_past_an_episodes_end_carry_no_loss():
    policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(update="gru", hidden=8, message=8)))
    config = CloneConfig(batch=4, window=6, start_share=0.0)
    losses = [window_loss(policy, _demos([10, 4], 10, pad), config, torch.Generator().manual_seed(1)).item()
              for pad in (0.0, 50.0)]
    assert losses[0] == pytest.approx(losses[1])
    with pytest.raises(ValueError, match="demonstrations of wlllwl"):
        Demonstrations(DESIGN, torch.zeros(1, 5, DESIGN_STATE), torch.zeros(1, 5, 21, 21), torch.zeros(1, 5, 3),
                       torch.tensor([4]))


def test_cloning_fits_a_gait_in_seconds():
    """Brax-style learning check: a fresh small policy imitates the gait on four demonstrations; the error of its
    mean action falls below a fifth of where it started."""
    episodes = []
    for seed in range(4):
        t = _episode(f"noisy:0.1:{GAIT}", 40, seed)
        episodes.append((t.states, t.heightmaps, gait_labels(GAIT, DESIGN, t.states)))
    demos = Demonstrations.from_episodes(DESIGN, episodes, 40)
    torch.manual_seed(0)
    policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(update="gru", hidden=16, message=16)))
    config = CloneConfig(steps=120, batch=8, window=12, burn_in=2, lr=3e-3)
    fit = clone(policy, [demos], config, torch.Generator().manual_seed(0))
    assert fit["loss_mean_last10"] < 0.2 * fit["loss_first"], fit


def _rows(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in csv.DictReader(f)]


@pytest.mark.slow
# the second: a compass on the policy, and gaits that read the heightmap (their labels need the episode's)
@pytest.mark.parametrize("extra", [{}, {"gaits": ["tripod:sighted=true", "tripod:sighted=true,lift=0.04"]}])
def test_an_imitation_run_searches_its_gait_clones_it_and_resumes_exactly(tmp_path, extra):
    overrides = {**TINY, "imitation": {**TINY["imitation"], **extra}}
    if extra:
        overrides["policy"] = {"observe_heading": True}
    config = load_config("finetune", overrides)
    reference, snapshot = tmp_path / "reference", tmp_path / "after-iteration-1"
    trainer = run_keeping_snapshot(config, reference, snapshot)
    assert trainer.demonstrator in overrides["imitation"]["gaits"]
    events = (reference / "events.csv").read_text()
    assert "demonstrator" in events and "select_best" in events
    rows = _rows(reference)
    assert [r["iteration"] for r in rows] == ["1", "2"] and all(float(r["imitation_loss"]) > 0 for r in rows)
    start = load_config("finetune").init_checkpoint
    before = torch.load(start, weights_only=True)["policy"]["state_dict"]
    after = torch.load(reference / "policy.pt", weights_only=True)["policy"]["state_dict"]
    assert any(not torch.equal(before[k], after[k]) for k in before)  # the policy was trained
    if extra:  # the saved config describes the widened policy, whose heading weights training moved off zero
        assert load_config(reference / "config.yaml").policy.observe_heading
        assert after["net.encoders.body.0.0.weight"][:, 5:7].abs().max() > 0
    resumed = tmp_path / "resumed"
    shutil.copytree(snapshot, resumed)
    Trainer(resume_config(resumed), resumed, resume=True, progress=False).run()
    assert _rows(resumed) == rows
    again = torch.load(resumed / "policy.pt", weights_only=True)["policy"]["state_dict"]
    assert all(torch.equal(after[k], again[k]) for k in after)

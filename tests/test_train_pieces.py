"""Training pieces without a full run: configs, the curriculum, checkpoint safety and self-description."""

import math
import pickle

import pytest
import torch

from modbot.design.design import Design
from modbot.learn import ModularDynamics, ModularPolicy
from modbot.train.checkpoint import (
    CheckpointError,
    atomic_save,
    load_policy_controller,
    load_policy_file,
    policy_file,
)
from modbot.paths import checkpoints_dir
from modbot.train.config import ConfigError, CurriculumConfig, TrainConfig, load_config
from modbot.train.curriculum import Curriculum


@pytest.mark.parametrize("preset", ["smoke", "paper", "finetune"])
def test_presets_load(preset):
    config = load_config(preset)
    assert isinstance(config, TrainConfig) and config.iterations >= 1


def test_the_paper_preset_is_the_config_the_shipped_checkpoint_was_trained_with():
    shipped = load_policy_file(checkpoints_dir() / "modbot-paper.pt")["config"]
    assert TrainConfig.model_validate(shipped) == load_config("paper")


def test_config_errors_name_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("policy_opt:\n  batch_size: -3\n")
    with pytest.raises(ConfigError, match=r"field policy_opt.batch_size: .*greater than or equal to 1"):
        load_config(bad)
    bad.write_text("iterations: [1\n")
    with pytest.raises(ConfigError, match=r"malformed YAML at line"):
        load_config(bad)
    bad.write_text("colour: red\n")
    with pytest.raises(ConfigError, match=r"field colour: Extra inputs are not permitted"):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"no such preset .*smoke"):
        load_config("nonexistent")
    bad.write_text("ensemble_draw: least_progress\n")
    with pytest.raises(ConfigError, match=r"least_progress compares the members' answers, so it needs ensemble_size "
                                          r">= 2 \(got 1\)"):
        load_config(bad)
    bad.write_text("ensemble_draw: best\n")
    with pytest.raises(ConfigError, match=r"field ensemble_draw: .*'random' or 'least_progress'"):
        load_config(bad)


def test_config_round_trips_through_its_dump(tmp_path):
    config = load_config("smoke", {"seed": 7, "policy_opt": {"horizon": 5}})
    config.dump(tmp_path / "config.yaml")
    again = load_config(tmp_path / "config.yaml")
    assert again == config and again.seed == 7 and again.policy_opt.horizon == 5


def test_curriculum_rises_only_when_all_designs_pass_and_stays_bounded():
    c = Curriculum(CurriculumConfig(step_cm=2, max_cm=6, threshold_m=1.0), ["a", "b"])
    assert c.heights("a") == [0.0]
    assert c.update({"a": 2.0, "b": 0.5}) == []
    assert c.level == 0 and c.levels == {"a": 0, "b": 0}
    assert c.update({"a": 2.0, "b": 1.5}) == ["a", "b"]
    assert c.heights("b") == [0.0, 2.0]  # every level reached stays in the mix
    for _ in range(10):
        c.update({"a": 5.0, "b": 5.0})
    assert c.level == 3 and c.top_height("a") == 6.0  # bounded by max_cm
    assert c.heights("a") == [0.0, 2.0, 4.0, 6.0] and c.progress == 6
    restored = Curriculum(c.config, ["a", "b"])
    restored.load_state_dict(c.state_dict())
    assert restored.levels == c.levels and restored.history == c.history
    with pytest.raises(ValueError, match="no eval distance for design b"):
        c.update({"a": 5.0})


def test_per_design_curriculum_lets_each_design_rise_on_its_own():
    c = Curriculum(CurriculumConfig(step_cm=2, max_cm=4, threshold_m=1.0, per_design=True), ["a", "b"])
    assert c.update({"a": 2.0, "b": 0.5}) == ["a"]
    assert c.levels == {"a": 1, "b": 0} and c.level == 0 and c.progress == 1
    assert c.heights("a") == [0.0, 2.0] and c.heights("b") == [0.0]
    for _ in range(5):
        c.update({"a": 2.0, "b": 0.5})
    assert c.levels == {"a": 2, "b": 0}  # a is bounded by max_cm, b still waits for its pass
    assert c.update({"a": 0.0, "b": 1.0}) == ["b"]
    late = Curriculum(CurriculumConfig(step_cm=2, max_cm=6, start_cm=4), ["a"])
    assert late.heights("a") == [0.0, 2.0, 4.0]  # starts higher, with every lower level in the mix
    with pytest.raises(ValueError, match="start_cm"):
        CurriculumConfig(step_cm=2, max_cm=6, start_cm=8)
    old_format = Curriculum(c.config, ["a", "b"])  # run states saved before levels were per design
    old_format.load_state_dict({"level": 2, "history": []})
    assert old_format.levels == {"a": 2, "b": 2}


def test_curriculum_with_allowed_lagging_rises_once_all_but_that_many_pass():
    c = Curriculum(CurriculumConfig(step_cm=2, max_cm=4, threshold_m=1.0, allowed_lagging=1), ["a", "b", "c"])
    assert c.update({"a": 2.0, "b": 0.5, "c": 0.2}) == []  # two of three lag: held
    assert c.update({"a": 2.0, "b": 1.5, "c": 0.2}) == ["a", "b", "c"]  # c lags alone: all go up, c too
    assert c.levels == {"a": 1, "b": 1, "c": 1} and c.heights("c") == [0.0, 2.0]
    with pytest.raises(ValueError, match="allowed_lagging \\(3\\) must be below the number of designs \\(3\\)"):
        Curriculum(CurriculumConfig(allowed_lagging=3), ["a", "b", "c"])
    with pytest.raises(ValueError, match="with per_design each design goes up on its own pass"):
        CurriculumConfig(per_design=True, allowed_lagging=1)


def _tiny_policy_file(tmp_path, designs):
    from modbot.learn import DynamicsConfig, GNNConfig, PolicyConfig

    policy = ModularPolicy(PolicyConfig(gnn=GNNConfig(hidden=16, update="gru")))
    model = ModularDynamics(DynamicsConfig(gnn=GNNConfig(hidden=16, update="mlp")))
    path = tmp_path / "tiny.pt"
    atomic_save(policy_file(policy, model, TrainConfig().model_dump(mode="json"), designs, ["flat"]), path)
    return path


def test_policy_file_is_self_describing_and_loads_safely(tmp_path):
    path = _tiny_policy_file(tmp_path, ["llllll"])
    data = torch.load(path, weights_only=True)
    assert data["format"] == "modbot-policy/1"
    assert data["module_types"]["leg"]["action"] == ["hip", "shoulder", "knee"]
    assert data["module_types"]["body"]["heightmap"]["points"] == 21
    assert data["trained_module_types"] == ["leg"]
    assert data["designs"] == ["llllll"] and data["terrains"] == ["flat"]
    controller = load_policy_controller(path, Design.from_string("lnllnl"))
    action = controller.act(torch.zeros(12 + 4 * 6).numpy(), torch.zeros(21, 21).numpy())
    assert action.shape == (12,) and abs(action).max() <= 1


def test_policy_for_unknown_module_type_is_refused(tmp_path):
    path = _tiny_policy_file(tmp_path, ["llllll"])
    with pytest.raises(CheckpointError, match=r"trained on leg modules only .* never seen wheel"):
        load_policy_controller(path, Design.from_string("lwllwl"))


class _Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_pickles_with_code_are_refused(tmp_path):
    path = tmp_path / "evil.pt"
    with open(path, "wb") as f:
        pickle.dump({"format": "modbot-policy/1", "payload": _Evil()}, f)
    with pytest.raises(CheckpointError, match="cannot be read safely"):
        load_policy_file(path)
    other = tmp_path / "other.pt"
    atomic_save({"format": "something-else"}, other)
    with pytest.raises(CheckpointError, match="not a modbot policy file"):
        load_policy_file(other)


def test_restart_from_best_only_after_a_clear_loss_on_the_same_level(tmp_path):
    from modbot.train.trainer import BEST_POLICY, Trainer

    trainer = Trainer(load_config("smoke", {"restart_margin_m": 0.3}), tmp_path / "run", progress=False)
    trainer.export_policy(trainer.run_dir / BEST_POLICY)
    best_params = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    trainer.best = (1, 2.0)
    with torch.no_grad():
        for p in trainer.policy.parameters():
            p.add_(0.5)
    trainer.policy_opt_state = {"state": {}, "param_groups": []}

    assert not trainer._maybe_restart_from_best(1, 1.8)  # within the margin
    assert not trainer._maybe_restart_from_best(0, 0.1)  # another curriculum level: not comparable
    assert trainer.policy_opt_state is not None
    assert trainer._maybe_restart_from_best(1, 1.6)
    for k, v in trainer.policy.state_dict().items():
        torch.testing.assert_close(v, best_params[k])
    assert trainer.policy_opt_state is None
    assert [e["kind"] for e in trainer.log.events] == ["restart_from_best"]

    off = Trainer(load_config("smoke"), tmp_path / "off", progress=False)
    off.best = (0, 2.0)
    assert not off._maybe_restart_from_best(0, 0.0)


def test_design_balance_weighs_the_designs_behind_more(tmp_path):
    from modbot.train.trainer import Trainer

    designs = ["wllllw", "lwllwl"]
    last_eval = {"eval_distance_wllllw": 3.0, "eval_distance_lwllwl": 0.5}
    trainer = Trainer(load_config("smoke", {"designs": designs, "design_balance_m": 1.0}), tmp_path / "on",
                      progress=False)
    assert trainer.design_weights() == [1.0, 1.0]  # nothing evaluated yet
    trainer.log.rows.append(last_eval)
    ahead, behind = trainer.design_weights()
    assert behind / ahead == pytest.approx(math.exp(2.5))

    off = Trainer(load_config("smoke", {"designs": designs}), tmp_path / "off", progress=False)
    off.log.rows.append(last_eval)
    assert off.design_weights() == [1.0, 1.0]


def test_start_states_turn_by_at_most_the_yaw_spread(tmp_path):
    from modbot.learn.frames import YAW
    from modbot.learn.data import standing_states
    from modbot.train.trainer import Trainer

    def trainer(name, **data):
        t = Trainer(load_config("smoke", {"designs": ["lwllwl"], "data": data}), tmp_path / name, progress=False)
        states = standing_states("lwllwl", 64, seed=0)
        states[:, YAW] = 0.8
        t.starts["lwllwl"] = [(s.numpy(), 0) for s in states]
        return t

    plain = trainer("plain").policy_start_states()[0].states
    assert torch.all(plain[:, YAW] == 0)
    turned = trainer("turned", start_yaw_spread=0.3).policy_start_states()[0].states
    assert turned[:, YAW].abs().max() <= 0.3 and turned[:, YAW].std() > 0.1
    kept = trainer("kept", face_forward=False, start_yaw_spread=0.3).policy_start_states()[0].states
    assert torch.all((kept[:, YAW] - 0.8).abs() <= 0.3)


def test_top_level_share_redraws_start_states_towards_the_newest_level(tmp_path):
    from modbot.learn.data import standing_states
    from modbot.train.trainer import Trainer

    def trainer(name, share):
        config = load_config("smoke", {"designs": ["wllllw"], "terrains": ["stairs"],
                                       "curriculum": {"threshold_m": 1.0}, "data": {"top_level_share": share}})
        t = Trainer(config, tmp_path / name, progress=False)
        flat, top = t.env("flat", 0.0).index, t.env("stairs", 2.0).index
        states = standing_states("wllllw", 100, seed=0).numpy()
        t.starts["wllllw"] = [(s, top if k < 5 else flat) for k, s in enumerate(states)]
        return t, top

    t, top = trainer("on", 0.5)
    t.curriculum.update({"wllllw": 3.0})
    on_top = t.policy_start_states()[0].env.eq(top).float().mean()
    assert 0.35 < on_top < 0.65  # half of 100 draws, against 5 % as collected
    t, top = trainer("off", 0.0)
    t.curriculum.update({"wllllw": 3.0})
    assert t.policy_start_states()[0].env.eq(top).sum() == 5


def test_seed_option_reseeds_every_part_of_a_preset_and_refuses_a_conflicting_set():
    from modbot.train.cli import parse_overrides, with_seed

    paper = load_config("paper")
    assert (paper.seed, paper.model.seed, paper.policy_opt.seed) == (2, 2, 2)
    config = load_config("paper", parse_overrides(with_seed(["iterations=3"], 5)))
    assert (config.seed, config.model.seed, config.policy_opt.seed, config.iterations) == (5, 5, 5, 3)
    assert load_config("paper", parse_overrides(with_seed([], None))) == paper
    with pytest.raises(ValueError, match=r"--seed 5 and --set model.seed=1: --seed sets seed, model.seed, "
                                         r"policy_opt.seed"):
        with_seed(["model.seed=1"], 5)


def test_the_trainer_reports_bad_input_in_one_line(tmp_path, capsys):
    from modbot.train.cli import main

    assert main(["--config", "nonexistent", "--quiet"]) == 2
    assert capsys.readouterr().err.strip().startswith("modbot train: error: config 'nonexistent': no such preset")
    load_config("smoke").dump(tmp_path / "config.yaml")
    assert main(["--resume", str(tmp_path), "--seed", "4", "--quiet"]) == 2
    assert "--seed 4 with --resume: a resumed run keeps the seeds it started with" in capsys.readouterr().err


def test_a_resumed_run_may_change_only_its_length_and_selection(tmp_path):
    from modbot.train.config import resume_config

    load_config("smoke").dump(tmp_path / "config.yaml")
    assert resume_config(tmp_path, {"iterations": 9, "select_height_cm": 2.0}).iterations == 9
    with pytest.raises(ConfigError, match="field seed cannot change in a resumed run"):
        resume_config(tmp_path, {"seed": 3})
    with pytest.raises(ConfigError, match="field select_height_cm"):
        resume_config(tmp_path, {"select_height_cm": -1})
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        resume_config(tmp_path / "nothing")


@pytest.mark.parametrize("design, why", [("wllllw", "a training design"), ("lwlwll", "a test design"),
                                         ("lwlllw", "the mirror image of test design wlllwl"),
                                         ("lllllw", "the mirror image of training design wlllll")])
def test_validation_designs_keep_out_of_training_and_test_designs(tmp_path, design, why):
    from modbot.train.trainer import Trainer

    config = load_config("smoke", {"designs": ["wllllw", "wlllll"], "select_designs": ["val", design],
                                   "select_height_cm": 2.0})
    with pytest.raises(ConfigError, match=f"field select_designs: {design} is {why}; allowed"):
        Trainer(config, tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match="field select_designs: needs select_height_cm"):
        Trainer(load_config("smoke", {"select_designs": ["val"]}), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_each_design_trains_and_is_evaluated_on_its_own_levels(tmp_path):
    from modbot.train.trainer import Trainer

    config = load_config("smoke", {"designs": ["wllllw", "lwllwl"], "terrains": ["stairs"],
                                   "curriculum": {"step_cm": 2.0, "threshold_m": 1.0, "per_design": True}})
    trainer = Trainer(config, tmp_path / "run", progress=False)
    trainer.curriculum.update({"wllllw": 3.0, "lwllwl": 0.2})
    data = {(j.design, j.height_cm) for j in trainer._jobs("policy.pt", trainer.current_envs, 1, 10)}
    assert data == {("wllllw", 0.0), ("wllllw", 2.0), ("lwllwl", 0.0)}
    evals = {(j.design, j.height_cm) for j in trainer._jobs("policy.pt", trainer._top_envs, 1, 10)}
    assert evals == {("wllllw", 2.0), ("lwllwl", 0.0)}


def test_tripod_episodes_are_model_data_on_every_level_and_start_states_only_when_asked(tmp_path):
    import numpy as np

    from modbot.learn.data import standing_states
    from modbot.sim.rollout import Trajectory
    from modbot.train.trainer import Trainer

    config = load_config("smoke", {"designs": ["wllllw"], "terrains": ["stairs"], "curriculum": {"threshold_m": 1.0},
                                   "data": {"tripod_episodes": 2, "policy_episodes": 1, "noisy_episodes": 0}})
    trainer = Trainer(config, tmp_path / "run", progress=False)
    trainer.curriculum.update({"wllllw": 3.0})
    trainer._simulate = lambda jobs, desc: [(j, None) for j in jobs]
    jobs = [j for j, _ in trainer.collect_on_policy(tmp_path / "policy.pt")]
    tripod = sorted(j.height_cm for j in jobs if j.controller == "tripod")
    assert tripod == [0.0, 0.0, 2.0, 2.0]  # flat ground and the new level, two episodes each
    assert len(jobs) == 6

    states = standing_states("wllllw", 11, seed=0).numpy()
    joints = Design.from_string("wllllw").num_joints

    def run(job):
        return job, Trajectory("wllllw", "stairs", job.height_cm, 0, states, np.zeros((10, joints)),
                               np.zeros((10, joints)), np.zeros((11, 21, 21), dtype=np.float32), False)

    before = len(trainer.starts["wllllw"])
    trainer._add_starts([run(j) for j in jobs if j.controller == "tripod"])
    assert len(trainer.starts["wllllw"]) == before
    trainer._add_starts([run(j) for j in jobs if j.controller != "tripod"])
    assert len(trainer.starts["wllllw"]) > before

    trainer.config.data.tripod_start_states = True
    before = len(trainer.starts["wllllw"])
    trainer._add_starts([run(j) for j in jobs if j.controller == "tripod"])
    assert len(trainer.starts["wllllw"]) == before + 4 * 8  # four tripod episodes, eight states picked from each


@pytest.mark.parametrize("per_iteration", [False, True])
def test_policy_noise_per_iteration_gives_each_iteration_draws_of_its_own(tmp_path, per_iteration):
    from modbot.learn.data import standing_states
    from modbot.train.trainer import Trainer

    config = load_config("smoke", {"designs": ["lwllwl"], "policy_noise_per_iteration": per_iteration})
    t = Trainer(config, tmp_path, progress=False)
    flat = t.env("flat", 0.0).index
    t.starts["lwllwl"] = [(s.numpy(), flat) for s in standing_states("lwllwl", 64, seed=0)]

    def first_draws(iteration):
        t.iteration = iteration
        return torch.randn(8, generator=t.policy_optimizer().generator)

    assert torch.equal(first_draws(1), first_draws(1))  # a resumed iteration repeats itself
    assert torch.equal(first_draws(1), first_draws(2)) != per_iteration

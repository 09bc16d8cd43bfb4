"""Training pieces without a full run: configs, the curriculum, checkpoint safety and self-description."""

import pickle

import pytest
import torch

from modbot.design.design import Design
from modbot.control.learned import load_policy_controller
from modbot.learn import ModularDynamics, ModularPolicy
from modbot.learn.policy_file import CheckpointError, atomic_save, load_policy_file, policy_file
from modbot.paths import PACKAGE_ROOT, checkpoints_dir
from modbot.train.config import ConfigError, CurriculumConfig, TrainConfig, load_config
from modbot.train.curriculum import Curriculum


@pytest.mark.parametrize("preset", ["smoke", "paper", "finetune", "wide"])
def test_presets_load(preset):
    config = load_config(preset)
    assert isinstance(config, TrainConfig) and config.iterations >= 1


def test_the_paper_preset_is_the_config_the_shipped_checkpoint_was_trained_with():
    """The shipped file is the sweep's seed-2 trial of the paper arm: the preset field for field, but for the run's
    name and the sweep's worker count (neither changes what is computed)."""
    shipped = TrainConfig.model_validate(load_policy_file(checkpoints_dir() / "modbot-paper.pt")["config"])
    preset = load_config("paper")
    assert (shipped.name, shipped.workers, shipped.seed) == ("paper-s2", 2, preset.seed)
    assert shipped.model_copy(update={"name": preset.name, "workers": preset.workers}) == preset


def test_a_policy_file_with_a_removed_option_on_is_refused_in_one_line():
    """The shipped file carries the removed options at their off values and loads; one trained with a removed option
    switched on cannot be reproduced by this code and is refused, naming the option."""
    data = load_policy_file(PACKAGE_ROOT / "results" / "old-simulator" / "modbot-paper.pt")  # an older file
    assert data["policy"]["config"]["gnn"]["limb_patch"] == 0  # still in the file, dropped on load
    ModularPolicy.from_checkpoint(data["policy"])
    on = {**data["policy"], "config": {**data["policy"]["config"], "contact_probes": [0.1]}}
    with pytest.raises(ValueError, match=r"policy.contact_probes = \[0.1\]: this option was removed"):
        ModularPolicy.from_checkpoint(on)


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
    with pytest.raises(ConfigError, match=r"cannot read \(not a usable file path: it holds a NUL character\)"):
        load_config("/\x00.yaml")
    bad.write_text("ensemble_size: 2\n")  # a removed option: its off value loads, any other is refused
    with pytest.raises(ConfigError, match=r"ensemble_size = 2: this option was removed .* only its off value 1"):
        load_config(bad)
    bad.write_text("ensemble_size: 1\ndata: {tripod_start_states: false}\n")
    assert load_config(bad) == TrainConfig()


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


def test_curriculum_loads_run_states_saved_with_one_level_for_all():
    c = Curriculum(CurriculumConfig(step_cm=2, max_cm=4, threshold_m=1.0), ["a", "b"])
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


def test_start_states_turn_by_at_most_the_yaw_spread(tmp_path):
    from modbot.learn.frames import YAW
    from modbot.learn.model.data import standing_states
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
    from modbot.cli import main

    assert main(["train", "--config", "nonexistent", "--quiet"]) == 2
    assert capsys.readouterr().err.strip().startswith("modbot train: error: config 'nonexistent': no such preset")
    load_config("smoke").dump(tmp_path / "config.yaml")
    assert main(["train", "--resume", str(tmp_path), "--seed", "4", "--quiet"]) == 2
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


def test_tripod_episodes_are_model_data_on_every_level_and_never_policy_start_states(tmp_path):
    """``data.tripod_episodes`` adds the baseline's episodes to each iteration's data, per design × level, as long as
    the on-policy ones; they are kept as model data, not as starts for policy optimisation. Off (0) by default."""
    import numpy as np
    from types import SimpleNamespace

    from modbot.train.trainer import Trainer

    assert load_config("paper").data.tripod_episodes == 0
    trainer = Trainer(load_config("smoke", {"data": {"tripod_episodes": 2}}), tmp_path / "run", progress=False)
    trainer.curriculum.levels = {d: 1 for d in trainer.curriculum.levels}  # flat ground and the first level
    jobs = []

    def simulate(batch, desc):
        jobs.extend(batch)
        return [(j, SimpleNamespace(design=j.design, states=np.zeros((4, 3)))) for j in batch]
    trainer._simulate = simulate
    runs = trainer.collect_on_policy(tmp_path / "policy.pt")
    tripod = [j for j in jobs if j.controller == "tripod"]
    cells = [(d.to_string(), e.terrain, e.height_cm)
             for d in trainer.active for e in trainer.current_envs(d.to_string())]
    assert len({h for _, _, h in cells}) == 2  # episodes on both levels
    assert sorted((j.design, j.terrain, j.height_cm) for j in tripod) == sorted(cells * 2)
    assert {j.steps for j in tripod} == {trainer.config.data.policy_steps}
    trainer._add_starts([(j, t) for j, t in runs if j.controller == "tripod"])
    assert all(not s for s in trainer.starts.values())
    trainer._add_starts([(j, t) for j, t in runs if not j.controller.startswith(("tripod", "planned:"))])
    assert all(s for s in trainer.starts.values())  # the policy's own runs do give starts

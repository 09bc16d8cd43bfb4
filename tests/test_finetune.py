"""Fine-tuning from a checkpoint: the preset's checkpoint found from any directory, a missing one refused before
anything is written, the saved config describing the networks trained, and a tiny run end to end."""

import subprocess
import sys

import pytest
import yaml

from modbot import paths
from modbot.learn import DynamicsConfig, PolicyConfig
from modbot.control.learned import load_policy_controller
from modbot.learn.policy_file import load_policy_file
from modbot.train.config import ConfigError, load_config

SHIPPED = paths.PACKAGE_ROOT / "checkpoints" / paths.SHIPPED_POLICY  # what the finetune preset starts from
TINY = ["iterations=1", "eval_episodes=1", "eval_steps=12", "workers=1", "select_episodes=1",
        "imitation.gaits=[tripod, 'tripod:lift=0.1']", "imitation.search_episodes=1", "imitation.heights_cm=[2.0]",
        "imitation.episodes=1", "imitation.steps=12", "imitation.clone.steps=2", "imitation.clone.batch=2",
        "imitation.clone.window=6"]


def test_the_finetune_preset_finds_its_checkpoint_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the repository: the preset's relative path must not depend on it
    config = load_config("finetune")
    assert config.init_checkpoint == str(SHIPPED.resolve())


def test_a_missing_init_checkpoint_is_refused_before_anything_is_written(tmp_path, monkeypatch, capsys):
    from modbot.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_text("designs: [lwllwl]\ninit_checkpoint: nowhere/policy.pt\n")
    with pytest.raises(ConfigError, match="init_checkpoint: nowhere/policy.pt: no such file"):
        load_config(tmp_path / "mine.yaml")
    run_dir = tmp_path / "run"
    assert main(["train", "--config", "mine.yaml", "--run-dir", str(run_dir)]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["train", "--config", "smoke", "--set", "init_checkpoint=missing.pt", "--run-dir",
                 str(run_dir)]) == 2
    assert main(["train", "--config", "finetune", "--design", "lxllwl", "--run-dir", str(run_dir)]) == 2
    assert not run_dir.exists()


@pytest.mark.slow
def test_finetune_a_design_from_the_shipped_checkpoint_end_to_end(tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "modbot.cli", "train", "--config", "finetune", "--design", "wlwlll",
           "--terrain", "curbs", "--run-dir", str(run_dir), "--quiet"]
    for item in TINY:
        cmd += ["--set", item]
    result = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    shipped = load_policy_file(SHIPPED)
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["init_checkpoint"] == str(SHIPPED.resolve()) and saved["designs"] == ["wlwlll"]
    assert saved["terrains"] == ["curbs"]
    # config.yaml describes the networks trained: the checkpoint's, not the trainer's defaults, widened to observe
    # the heading as the preset asks.
    trained = PolicyConfig.model_validate(shipped["policy"]["config"]).model_copy(update={"observe_heading": True})
    assert not PolicyConfig.model_validate(shipped["policy"]["config"]).observe_heading
    assert saved["policy"] == trained.model_dump(mode="json")
    assert saved["dynamics"] == DynamicsConfig.model_validate(shipped["model"]["config"]).model_dump(mode="json")
    assert saved["policy"] != PolicyConfig().model_dump(mode="json")  # the shipped networks are not the defaults
    final = load_policy_file(run_dir / "policy.pt")
    same = PolicyConfig.model_validate(final["policy"]["config"]) == trained
    assert same, "the fine-tuned policy has other networks than the checkpoint it started from"
    changed = [k for k, v in final["policy"]["state_dict"].items()
               if v.shape != shipped["policy"]["state_dict"][k].shape
               or not (v == shipped["policy"]["state_dict"][k]).all()]
    assert changed, "the policy was not trained at all"
    from modbot.design.design import Design

    controller = load_policy_controller(run_dir / "policy.pt", Design.from_string("wlwlll"))
    assert controller is not None


def test_init_curriculum_starts_at_the_checkpoints_level_capped_at_the_runs_top(tmp_path):
    import torch

    from modbot.train.trainer import Trainer

    shipped_levels = load_policy_file(SHIPPED)["curriculum"]["levels"]
    config = load_config("finetune", overrides={"designs": ["wlllwl"], "init_curriculum": True})
    assert Trainer(config, tmp_path / "shipped", progress=False).curriculum.levels == \
        {"wlllwl": min(shipped_levels.values())}  # the checkpoint's lowest level, for a design it never saw
    data = torch.load(SHIPPED, weights_only=True, map_location="cpu")
    data["curriculum"] = {**data["curriculum"], "levels": {d: 7 for d in shipped_levels}}  # a run that ended at 14 cm
    top = tmp_path / "at-14-cm.pt"
    torch.save(data, top)
    config = load_config("finetune", overrides={"designs": ["wlllwl"], "init_curriculum": True,
                                                "init_checkpoint": str(top)})
    trainer = Trainer(config, tmp_path / "capped", progress=False)
    assert trainer.curriculum.levels == {"wlllwl": 6}  # the preset's curriculum tops out at 12 cm
    assert trainer.curriculum.heights("wlllwl") == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
    config = load_config("finetune", overrides={"designs": ["wlllwl"], "init_curriculum": True,
                                                "init_checkpoint": str(top), "curriculum": {"max_cm": 20.0}})
    assert Trainer(config, tmp_path / "uncapped", progress=False).curriculum.levels == {"wlllwl": 7}
    assert not load_config("finetune").init_curriculum  # the preset imitates a gait: no curriculum to start on
    plain = Trainer(load_config("finetune", overrides={"designs": ["wlllwl"]}),
                    tmp_path / "plain", progress=False)
    assert plain.curriculum.levels == {"wlllwl": 0}  # without it: flat ground first, as from scratch


def test_init_curriculum_from_a_checkpoint_without_levels_is_refused_before_anything_is_written(tmp_path):
    import torch

    from modbot.train.trainer import Trainer

    data = torch.load(SHIPPED, weights_only=True, map_location="cpu")
    del data["curriculum"]
    bare = tmp_path / "no-curriculum.pt"
    torch.save(data, bare)
    config = load_config("finetune", overrides={"designs": ["wlllwl"], "init_checkpoint": str(bare),
                                                "init_curriculum": True})
    with pytest.raises(ValueError, match="records no curriculum levels"):
        Trainer(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()

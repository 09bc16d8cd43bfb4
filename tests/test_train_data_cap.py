"""``data.max_transitions`` bounds what a run keeps: the oldest chunks leave memory, and their files leave data/
once the run state no longer lists them."""

import torch

from modbot.train.config import load_config, resume_config
from modbot.train.trainer import RUN_STATE, Trainer


def test_the_oldest_chunks_are_dropped_past_the_cap(tmp_path):
    config = load_config("smoke", {"workers": 1, "torch_threads": 1,
                                   "data": {"initial_episodes": 6, "initial_steps": 30, "max_transitions": 70}})
    trainer = Trainer(config, tmp_path, progress=False)
    trainer.collect_initial()
    kept = list(trainer.chunks)
    pruned = list(trainer._unlisted)
    assert pruned, "six 30-step episodes exceed 70 transitions: something must go"
    assert trainer.data_transitions <= 70 or len(kept) == 1
    assert all((tmp_path / name).exists() for name in pruned)  # until the run state stops listing them
    trainer.save_state()
    assert not any((tmp_path / name).exists() for name in pruned)
    state = torch.load(tmp_path / RUN_STATE, weights_only=True)
    assert state["chunks"] == kept and all((tmp_path / name).exists() for name in kept)
    assert any(e["kind"] == "data_pruned" for e in trainer.log.events)
    resumed = Trainer(resume_config(tmp_path), tmp_path, resume=True, progress=False)
    assert resumed.data_transitions == trainer.data_transitions


def test_no_cap_keeps_everything(tmp_path):
    config = load_config("smoke", {"workers": 1, "torch_threads": 1,
                                   "data": {"initial_episodes": 6, "initial_steps": 30, "max_transitions": None}})
    trainer = Trainer(config, tmp_path, progress=False)
    trainer.collect_initial()
    assert trainer._unlisted == [] and trainer.data_transitions > 70

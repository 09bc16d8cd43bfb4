"""Brax-style learning check: the whole MBRL loop at tiny size must learn to move forward in simulation."""

import numpy as np
import pytest
import torch

from modbot.learn import ModularPolicy
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.learn.policy_file import atomic_save, policy_file
from modbot.train.config import load_config
from modbot.train.trainer import BEST_POLICY, Trainer


def _distances(controller: str, design: str, seeds) -> np.ndarray:
    jobs = [EpisodeJob(design=design, terrain="flat", height_cm=0, controller=controller, seed=s, steps=100)
            for s in seeds]
    return np.array([t.distance for t in run_jobs(jobs, progress=False)])


@pytest.mark.slow
def test_trained_policy_beats_zero_and_untrained_policies(tmp_path):
    config = load_config("learn-check")
    Trainer(config, tmp_path / "run", progress=False).run()
    design = config.designs[0]

    torch.manual_seed(123)
    untrained = tmp_path / "untrained.pt"
    atomic_save(policy_file(ModularPolicy(config.policy), None, config.model_dump(mode="json"), [design], ["flat"]),
                untrained)
    fresh_seeds = range(500, 504)  # never used in training or checkpoint selection
    trained = _distances(str(tmp_path / "run" / BEST_POLICY), design, fresh_seeds)
    zero = _distances("zero", design, fresh_seeds)
    random_init = _distances(str(untrained), design, fresh_seeds)
    print(f"trained {trained.round(2)}, zero {zero.round(2)}, untrained {random_init.round(2)}")
    assert trained.mean() >= 0.4, trained
    assert trained.mean() >= zero.mean() + 0.3
    assert trained.mean() >= random_init.mean() + 0.3

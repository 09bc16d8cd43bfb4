"""Brax-style learning check: the whole MBRL loop at tiny size must learn to move forward in simulation, judged
over several training seeds (their median), so that neither a lucky seed passes a broken learner nor an unlucky
one fails a working one."""

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
import torch

from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.cores import usable_cores
from modbot.learn import ModularPolicy
from modbot.learn.policy_file import atomic_save, policy_file
from modbot.train.cli import parse_overrides, with_seed
from modbot.train.config import load_config
from modbot.train.trainer import BEST_POLICY, Trainer

TRAINING_SEEDS = (0, 1, 2)
FRESH_SEEDS = range(500, 504)  # episode starts never used in training or checkpoint selection


def _config(seed: int):
    # one simulation process per training: the trainings themselves run side by side
    return load_config("learn-check", parse_overrides(with_seed(["workers=1", "torch_threads=1"], seed)))


def _train(seed: int, run_dir: str) -> str:
    Trainer(_config(seed), run_dir, progress=False).run()
    return f"{run_dir}/{BEST_POLICY}"


def _distances(controller: str, design: str) -> np.ndarray:
    jobs = [EpisodeJob(design=design, terrain="flat", height_cm=0, controller=controller, seed=s, steps=100)
            for s in FRESH_SEEDS]
    return np.array([t.distance for t in run_jobs(jobs, workers=1, progress=False)])


@pytest.mark.slow
def test_trained_policies_beat_zero_and_untrained_policies_over_seeds(tmp_path):
    config = _config(TRAINING_SEEDS[0])
    design = config.designs[0]
    with ProcessPoolExecutor(min(len(TRAINING_SEEDS), usable_cores()), mp_context=mp.get_context("spawn")) as pool:
        policies = list(pool.map(_train, TRAINING_SEEDS, [str(tmp_path / f"s{s}") for s in TRAINING_SEEDS]))
    trained = np.array([_distances(p, design).mean() for p in policies])
    zero = _distances("zero", design).mean()
    untrained = []
    for seed in TRAINING_SEEDS:
        torch.manual_seed(123 + seed)  # an untrained policy of the same networks
        path = tmp_path / f"untrained-s{seed}.pt"
        atomic_save(policy_file(ModularPolicy(config.policy), None, config.model_dump(mode="json"), [design],
                                ["flat"]), path)
        untrained.append(_distances(str(path), design).mean())
    untrained = np.array(untrained)
    print(f"trained per seed {trained.round(2)}, zero {zero:.2f}, untrained per seed {untrained.round(2)}")
    # Bars against the references measured here, not an absolute distance: the torque-speed actuators cut what a
    # gait can reach (the hexapod's fastest flat-ground speed fell from 0.76 to 0.31 m/s, docs/simulation.md).
    assert np.median(trained) >= zero + 0.3, (trained, zero)
    assert np.median(trained - untrained) >= 0.3, (trained, untrained)

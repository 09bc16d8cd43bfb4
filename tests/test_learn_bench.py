"""``modbot bench learn``: its pieces at toy sizes (the real run takes about a minute and a half)."""

from __future__ import annotations

import csv

import pytest
import torch

from modbot.bench.learn import (
    PHASES,
    bench_inference,
    bench_model,
    bench_policy_opt,
    read_phases,
)
from modbot.train.config import load_config

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def smoke():
    return load_config("smoke")


@pytest.mark.parametrize("mirror", [False, True])
def test_inference_figures(smoke, mirror):
    r = bench_inference(smoke.policy.model_copy(update={"mirror": mirror}), calls=5, repeats=2)
    assert r["design"] == "llllll" and r["batch"] == 1 and r["threads"] == 1
    assert r["fast_ms_per_step"] > 0 and r["plain_ms_per_step"] > 0 and len(r["fast_ms_rounds"]) == 2
    assert r["speedup_fast_vs_plain"] == pytest.approx(r["plain_ms_per_step"] / r["fast_ms_per_step"], rel=1e-2)
    assert r["max_action_difference"] < 1e-5
    assert "mirror_ratio_to_fast" not in r


def test_inference_ratio_of_the_mirror_policy_from_the_same_rounds(smoke):
    r = bench_inference(smoke.policy, calls=5, repeats=2, with_mirror=True)
    assert len(r["mirror_ms_rounds"]) == len(r["fast_ms_rounds"]) == 2
    assert r["mirror_ratio_to_fast"] == pytest.approx(r["mirror_fast_ms_per_step"] / r["fast_ms_per_step"], rel=1e-2)


def test_model_and_policy_opt_figures(smoke):
    rows = bench_model(smoke.dynamics, batches=(8, 1), seconds=0.005, repeats=1)
    expected = [("llllll", 8), ("llllll", 1), ("lwllwl", 8), ("lwllwl", 1)]
    assert [(r["design"], r["batch"]) for r in rows] == expected
    assert all(r["imagined_steps_per_s"] > 0 for r in rows) and "throughput_ratio_vs_batch_1" in rows[0]
    opt = bench_policy_opt(smoke, batches=(8, 4), horizon=3, steps={8: 1, 4: 1})
    assert [r["batch"] for r in opt] == [8, 4] and all(r["seconds_per_step"] > 0 for r in opt)
    assert opt[1]["per_sample_cost_vs_batch_4"] == 1.0


def test_read_phases(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_phases(tmp_path)
    with open(tmp_path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["iteration", "eval_distance", *PHASES])
        w.writeheader()
        w.writerow({"iteration": 1, "eval_distance": 0.1, "seconds_model": 1, "seconds_policy": 6,
                    "seconds_eval": 1, "seconds_data": 2, "seconds_total": 10})
        w.writerow({"iteration": 2, "eval_distance": 0.2, "seconds_model": 3, "seconds_policy": 6,
                    "seconds_eval": 1, "seconds_data": 0, "seconds_total": 10})
    out = read_phases(tmp_path)
    assert [it["iteration"] for it in out["iterations"]] == [1, 2]
    assert out["mean_seconds"] == {"seconds_model": 2.0, "seconds_policy": 6.0, "seconds_eval": 1.0,
                                   "seconds_data": 1.0, "seconds_total": 10.0}
    assert out["share_of_total"] == {"model": 0.2, "policy": 0.6, "eval": 0.1, "data": 0.1}

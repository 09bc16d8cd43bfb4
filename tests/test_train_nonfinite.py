"""A NaN/inf in the model fit or in policy optimisation: the run puts back the last good weights, logs an event and
finishes with finite weights."""

import csv
import dataclasses

import pytest
import torch

from modbot.cli import main
from modbot.learn import PolicyOptimizer
from modbot.learn.policy_file import load_policy_file

TINY = ["iterations=1", "workers=1", "torch_threads=1", "model_steps_first=40", "policy_steps=12",
        "eval_steps=20", "data.policy_steps=20", "policy_opt.validate_every=4"]


def _train(run_dir, *extra: str) -> int:
    sets = [x for s in (*TINY, *extra) for x in ("--set", s)]
    return main(["train", "--config", "smoke", "--quiet", "--run-dir", str(run_dir), *sets])


def _events(run_dir) -> dict[str, str]:
    with open(run_dir / "events.csv", newline="") as f:
        return {row[2]: row[3] for row in csv.reader(f)}


def _all_finite(run_dir) -> bool:
    """Every weight of the final policy file and of the run state, finite (load_policy_file also checks)."""
    data = load_policy_file(run_dir / "policy.pt")
    state = torch.load(run_dir / "run-state.pt", weights_only=True)
    tensors = [*data["policy"]["state_dict"].values(), *data["model"]["state_dict"].values(),
               *state["policy"]["state_dict"].values(), *state["model"]["state_dict"].values()]
    return all(torch.isfinite(t).all() for t in tensors if t.is_floating_point())


@pytest.mark.slow
def test_a_diverging_model_fit_is_undone_and_the_run_finishes(tmp_path):
    # the case: Adam at lr 1e30 makes the second step's loss NaN
    assert _train(tmp_path, "model.lr=1e30") == 0
    events = _events(tmp_path)
    assert "model_nonfinite" in events and "the model is back at" in events["model_nonfinite"]
    assert _all_finite(tmp_path)


@pytest.mark.slow
def test_nan_in_policy_optimisation_is_undone_and_the_run_finishes(tmp_path, monkeypatch):
    rollout = PolicyOptimizer._rollout

    def nan_rewards(self, graph, buffers, deterministic, noise, **kwargs):
        result = rollout(self, graph, buffers, deterministic, noise, **kwargs)
        if deterministic or self.steps < 3:  # validation stays finite; training goes NaN from step 3 on
            return result
        return dataclasses.replace(result, rewards=result.rewards * float("nan"))

    monkeypatch.setattr(PolicyOptimizer, "_rollout", nan_rewards)
    assert _train(tmp_path) == 0
    events = _events(tmp_path)
    assert "policy_nonfinite" in events and "the policy is back at" in events["policy_nonfinite"]
    assert "nonfinite" in events  # each skipped step is logged too
    assert _all_finite(tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert int(rows[0]["nonfinite_steps"]) >= 5

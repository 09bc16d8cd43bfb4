"""A run stopped at any point of an iteration and resumed logs the same figures as a run never stopped."""

import csv
import json
import shutil

import pytest
import torch
from training_runs import run_keeping_snapshot

from modbot.train.config import load_config, resume_config
from modbot.train.run_log import RunLog
from modbot.train.trainer import Trainer

TINY = {"iterations": 2, "workers": 1, "torch_threads": 1, "model_steps_first": 60, "policy_steps": 12,
        "model": {"steps": 30, "eval_every": 20}, "policy_opt": {"validate_every": 5}}


class Interrupted(Exception):
    """Stands for a crash, a Ctrl-C or a kill at one point of iteration 2."""


def _figures(run_dir) -> tuple[list[dict], list[dict]]:
    """metrics.csv and policy_steps.csv without their timings."""
    def table(name):
        with open(run_dir / name, newline="") as f:
            return [{k: v for k, v in row.items() if not k.startswith("seconds")} for row in csv.DictReader(f)]
    return table("metrics.csv"), table("policy_steps.csv")


def _interrupt(monkeypatch, phase: str) -> None:
    """Make iteration 2 stop at ``phase``: before its model fit, half-way through the policy steps (rows logged,
    not yet written), before its eval, before its data collection, or after its logs were written but before the
    run state was saved."""
    def raise_in_iteration_2(cls, name, when=lambda self, *a, **k: self.iteration == 2):
        original = getattr(cls, name)

        def wrapped(self, *args, **kwargs):
            if when(self, *args, **kwargs):
                raise Interrupted(phase)
            return original(self, *args, **kwargs)
        monkeypatch.setattr(cls, name, wrapped)

    if phase == "model":
        raise_in_iteration_2(Trainer, "fit_model")
    elif phase == "policy":
        raise_in_iteration_2(RunLog, "policy_step", when=lambda self, it, stats: it == 2 and stats["step"] == 6)
    elif phase == "eval":
        raise_in_iteration_2(Trainer, "evaluate")
    elif phase == "data":
        raise_in_iteration_2(Trainer, "collect_on_policy")
    elif phase == "saving":
        raise_in_iteration_2(Trainer, "save_state")


@pytest.mark.slow
def test_a_run_stopped_anywhere_and_resumed_logs_what_an_unstopped_run_logs(tmp_path, monkeypatch):
    config = load_config("smoke", TINY)
    reference, snapshot = tmp_path / "reference", tmp_path / "after-iteration-1"
    run_keeping_snapshot(config, reference, snapshot)
    expected = _figures(reference)
    assert [r["iteration"] for r in expected[0]] == ["1", "2"]
    expected_weights = torch.load(reference / "policy.pt", weights_only=True)["policy"]["state_dict"]

    for phase in ("model", "policy", "eval", "data", "saving"):
        run_dir = tmp_path / phase
        shutil.copytree(snapshot, run_dir)
        with monkeypatch.context() as patch:
            _interrupt(patch, phase)
            with pytest.raises(Interrupted):
                Trainer(resume_config(run_dir), run_dir, resume=True, progress=False).run()
        assert torch.load(run_dir / "run-state.pt", weights_only=True)["iteration"] == 1
        Trainer(resume_config(run_dir), run_dir, resume=True, progress=False).run()
        metrics, steps = _figures(run_dir)
        assert metrics == expected[0], phase  # every figure, as text: to the last digit
        assert steps == expected[1], phase  # the stopped iteration's policy steps once, not twice
        weights = torch.load(run_dir / "policy.pt", weights_only=True)["policy"]["state_dict"]
        assert all(torch.equal(weights[k], expected_weights[k]) for k in expected_weights), phase


def test_a_resumed_runs_elapsed_time_counts_the_work_kept_from_before(tmp_path):
    first = RunLog(tmp_path, 10, progress=False)
    first.started -= 600.0  # ten minutes of work reached the saved state
    saved = first.state_dict()
    assert saved["elapsed_s"] == pytest.approx(600.0, abs=5.0)
    resumed = RunLog(tmp_path, 10, progress=False)
    resumed.load_state_dict(saved, 3)
    resumed.phase(4, "model")
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert 600.0 <= progress["elapsed_s"] < 605.0
    older = RunLog(tmp_path, 10, progress=False)  # a run state from before elapsed time was kept
    older.load_state_dict({"rows": [], "events": []}, 0)
    assert older.elapsed() < 5.0 and not older.elapsed_kept and resumed.elapsed_kept

"""Whole training runs at smoke size: the loop, its artefacts, and resuming after ``kill -9``."""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
import yaml

from modbot.learn.policy_file import load_policy_file


def _checkpointed_iteration(run_dir) -> int:
    path = run_dir / "run-state.pt"
    return int(torch.load(path, weights_only=True)["iteration"]) if path.exists() else -1


def _train_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "modbot.cli", "train", "--quiet", *args]


@pytest.mark.slow
def test_kill_9_then_resume_loses_at_most_the_iteration_in_progress(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen(_train_cmd("--config", "smoke", "--set", "iterations=3", "--run-dir", str(run_dir)),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            if _checkpointed_iteration(run_dir) >= 1:
                break
            if proc.poll() is not None:
                pytest.fail(f"training ended early: {proc.stdout.read()}")
            time.sleep(0.5)
        else:
            pytest.fail("iteration 1 never finished")
    finally:
        import os

        os.killpg(proc.pid, signal.SIGKILL)  # the trainer and its simulation workers, without warning
        proc.wait()
    done_before = torch.load(run_dir / "run-state.pt", weights_only=True)["log"]["rows"]
    assert 1 <= len(done_before) < 3
    recorded = json.loads((run_dir / "environment.json").read_text())
    assert recorded["seed"] == 0 and recorded["torch"] == torch.__version__
    (run_dir / "environment.json").write_text(json.dumps({**recorded, "numpy": "1.0.0"}))  # as if on another machine

    result = subprocess.run(_train_cmd("--resume", str(run_dir)), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert float(rows[0]["eval_distance"]) == pytest.approx(done_before[0]["eval_distance"])
    model_steps = yaml.safe_load((run_dir / "config.yaml").read_text())["model"]["steps"]
    for row in rows[1:]:  # later fits start from the last iteration's model and keep their best validation
        assert float(row["model_val_loss"]) <= float(row["model_val_loss_before"])
        assert 0 <= float(row["model_best_step"]) <= model_steps
    steps = list(csv.DictReader(open(run_dir / "policy_steps.csv")))
    assert float(steps[0]["reward_lwllwl"]) == pytest.approx(float(steps[0]["reward"]))  # the only design
    last_steps = [s for s in steps if s["iteration"] == "1"][-20:]
    entropy = np.mean([float(s["entropy"]) for s in last_steps])
    assert float(rows[0]["action_std"]) == pytest.approx(math.exp(entropy - 0.5 * math.log(2 * math.pi * math.e)))
    assert 0.02 <= float(rows[0]["action_std"]) <= 1.0  # within policy.min_std and max_std
    events = (run_dir / "events.csv").read_text()
    assert "resumed" in events
    assert f"environment_changed,numpy: '1.0.0' -> '{np.__version__}'" in events
    progress = json.loads((run_dir / "progress.json").read_text())
    assert progress["status"] == "done" and progress["iteration"] == 3

    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["iterations"] == 3 and saved["name"] == "smoke"
    assert (run_dir / "curves.png").stat().st_size > 1000
    policy = load_policy_file(run_dir / "policy.pt")
    assert policy["designs"] == ["lwllwl"] and policy["iteration"] == 3
    assert policy["curriculum"]["levels"]["lwllwl"] >= 0
    state = torch.load(run_dir / "run-state.pt", weights_only=True)
    assert state["iteration"] == 3 and state["policy_opt"] is not None and state["chunks"]


@pytest.mark.slow
def test_two_runs_of_one_config_log_the_same_figures(tmp_path):
    """A seed is a run: same config, same machine, same metrics to the last digit, whichever of the two worker
    processes ran which episode (timings aside)."""
    tables = []
    for name in ("first", "second"):
        command = _train_cmd("--config", "smoke", "--set", "workers=2", "--run-dir", str(tmp_path / name))
        result = subprocess.run(command, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stdout + result.stderr
        rows = list(csv.DictReader(open(tmp_path / name / "metrics.csv")))
        tables.append([{k: v for k, v in row.items() if not k.startswith("seconds_")} for row in rows])
    assert len(tables[0]) == 2 and tables[0][-1]["eval_distance"] not in ("", "nan")
    assert tables[0] == tables[1]


def test_a_second_fresh_run_into_the_same_directory_is_refused(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "run-state.pt").write_bytes(b"")
    result = subprocess.run(_train_cmd("--config", "smoke", "--run-dir", str(run_dir)), capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 2
    assert "already holds a run; use --resume" in result.stderr


@pytest.mark.slow
def test_final_selection_reevaluates_the_front_runners_and_keeps_the_winner(tmp_path):
    from modbot.train.config import load_config
    from modbot.train.trainer import BEST_POLICY, Trainer

    run_dir = tmp_path / "run"
    config = load_config("smoke", {"select_top": 2, "select_episodes": 2})
    Trainer(config, run_dir, progress=False).run()
    selection = json.loads((run_dir / "selection.json").read_text())
    assert [c["iteration"] for c in selection["candidates"]] and len(selection["candidates"]) == 2
    winner = max(selection["candidates"], key=lambda c: c["distance"])
    assert selection["winner"] == winner["iteration"]
    kept = run_dir / "policies" / f"iter{winner['iteration']:03d}.pt"
    assert (run_dir / BEST_POLICY).read_bytes() == kept.read_bytes()
    events = list(csv.reader(open(run_dir / "events.csv")))
    assert any(row[2] == "select_best" for row in events)

    # A finished run goes on for one more iteration and picks its policy anew, on flat ground and 2 cm features.
    result = subprocess.run(_train_cmd("--resume", str(run_dir), "--set", f"iterations={config.iterations + 1}",
                                       "--set", "select_height_cm=[0, 2]"),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert len(list(csv.DictReader(open(run_dir / "metrics.csv")))) == config.iterations + 1
    reselection = json.loads((run_dir / "selection.json").read_text())
    assert all(h == [0.0, 2.0] for h in reselection["height_cm"].values()) and len(reselection["candidates"]) == 2
    for candidate in reselection["candidates"]:  # the score weighs the heights alike (flat: 1 terrain, 2 cm: 2)
        assert set(candidate["per_height"]) == {"0.0", "2.0"}
        assert set(candidate["per_design"]) == set(config.designs)
        assert candidate["distance"] == pytest.approx(np.mean(list(candidate["per_height"].values())))
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["iterations"] == config.iterations + 1 and saved["select_height_cm"] == [0.0, 2.0]
    assert "config_changed" in (run_dir / "events.csv").read_text()

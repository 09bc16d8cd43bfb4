"""A sweep copies the finished trials another sweep ran with the same recipe, seed and protocol, and no others."""

import json

import pytest

from modbot.sweep.reuse import REUSED, reuse_trials
from modbot.sweep.spec import SweepError, build_spec, parse_arm, save_spec, trial_dir


def _sweep(folder, config, arms, seeds=(0, 1), **eval_):
    spec = build_spec({"config": config, "arms": [parse_arm(a) for a in arms], "seeds": list(seeds),
                       "eval": eval_})
    save_spec(spec, folder)
    return spec


def _finish(folder, arm, seed, mean):
    run = trial_dir(folder, arm, seed)
    run.mkdir(parents=True)
    (run / "table1.json").write_text(json.dumps({"mean": mean}))
    (run / "metrics.csv").write_text("iteration\n1\n")
    (run / "run-state.pt").write_bytes(b"resume state: not a finished trial's file")


def test_the_same_recipe_under_another_arm_name_and_base_is_copied_and_other_recipes_are_not(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    # "fast" there and "fast-again" here are one recipe under two names
    _sweep(old, "learn-check", ["fast:policy_opt.lr=1e-3", "plain"], seeds=(0,))
    _finish(old, "fast", 0, 1.5)
    _finish(old, "plain", 0, 2.5)
    spec = _sweep(new, "learn-check", ["plain", "fast-again:policy_opt.lr=1e-3", "slow:policy_opt.lr=1e-4"],
                  seeds=(0, 1))
    messages = []
    copied = reuse_trials(spec, new, [old], say=messages.append)
    assert sorted(copied) == [("fast-again", 0), ("plain", 0)]  # seed 1 and the new recipe were never run there
    run = trial_dir(new, "fast-again", 0)
    assert json.loads((run / "table1.json").read_text()) == {"mean": 1.5}
    assert json.loads((run / REUSED).read_text())["from"] == str(trial_dir(old, "fast", 0))
    assert not (run / "run-state.pt").exists()  # only what a finished trial keeps
    assert not trial_dir(new, "slow", 0).exists() and len(messages) == 2
    assert reuse_trials(spec, new, [old]) == []  # already there: nothing copied twice


def test_another_protocol_is_another_experiment(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    _sweep(old, "learn-check", ["plain"], seeds=(0,), episodes=5)
    _finish(old, "plain", 0, 2.5)
    spec = _sweep(new, "learn-check", ["plain"], seeds=(0,))
    assert reuse_trials(spec, new, [old]) == []
    with pytest.raises(SweepError, match="this sweep's own folder"):
        reuse_trials(spec, new, [new])


def test_the_climb_arms_sweep_reuses_the_paper_trials_of_the_first_comparison():
    from modbot.paths import PACKAGE_ROOT
    from modbot.sweep.reuse import find_reusable
    from modbot.sweep.spec import read_sweep_file

    broad = PACKAGE_ROOT / "results" / "broad"
    fields = read_sweep_file(broad / "climb-arms.yaml")
    spec = build_spec(fields)
    first = PACKAGE_ROOT / fields["reuse"][0]
    assert first == broad / "sweeps" / "wide-vs-paper"
    found = find_reusable(spec, "paper", 0, [first])
    assert found == trial_dir(first, "paper", 0)  # the preset and the first sweep's overrides are one recipe
    assert find_reusable(spec, spec.arms[1].name, 0, [first]) is None  # a further arm is new

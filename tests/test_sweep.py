"""``modbot sweep``: its input, its report on known figures, and a whole sweep on a local Ray cluster that survives
the death of one trial."""

import json
import os
import signal
import threading
import time

import pytest
import yaml

from modbot.cli import main
from modbot.sweep.report import MEAN, build_report
from modbot.sweep.spec import (
    Arm,
    EvalProtocol,
    SweepError,
    SweepSpec,
    build_spec,
    parse_arm,
    parse_seeds,
    reconcile,
    save_spec,
    trial_dir,
)
from modbot.sweep.stats import paired, summarise
from modbot.sweep.trial import TABLE, TRIAL_STATE

# learn-check cut to seconds: one iteration of a few steps; what is tested is the sweep, not the learning
TINY = ["iterations=1", "model_steps_first=20", "model.steps=20", "model.eval_every=10", "policy_steps=3",
        "data.initial_episodes=4", "data.initial_steps=20", "data.policy_episodes=1", "data.noisy_episodes=1",
        "eval_episodes=1", "eval_steps=10"]
TINY_EVAL = {"episodes": 1, "steps": 8, "seen_designs": ["lwllwl"], "unseen_designs": ["wlllwl"],
             "seen_terrains": ["flat"], "unseen_terrains": ["curbs"]}


def test_seeds_and_arms_parse_and_bad_ones_are_named():
    assert parse_seeds("0-5") == [0, 1, 2, 3, 4, 5]
    assert parse_seeds("0-2,7, 4") == [0, 1, 2, 4, 7] and parse_seeds([3, 1]) == [1, 3] and parse_seeds(2) == [2]
    for bad in ("5-2", "a", "", "-1"):
        with pytest.raises(SweepError, match="--seeds"):
            parse_seeds(bad)
    assert parse_arm("base") == Arm(name="base", set=[])
    assert parse_arm("wide:designs=wide") == Arm(name="wide", set=["designs=wide"])
    assert parse_arm("sel:select_height_cm=[2,10],policy_opt.lr=1e-3").set == ["select_height_cm=[2,10]",
                                                                                 "policy_opt.lr=1e-3"]


def test_a_sweep_is_checked_in_full_before_it_runs():
    ok = {"config": "learn-check", "set": TINY, "seeds": [0, 1], "eval": TINY_EVAL}
    spec = build_spec({**ok, "arms": [parse_arm("base"), parse_arm("lr:policy_opt.lr=1e-3")]})
    config = spec.trial_config("lr", 1)
    assert (config.seed, config.model.seed, config.policy_opt.seed) == (1, 1, 1)
    assert config.policy_opt.lr == 1e-3 and config.iterations == 1 and config.name == "lr-s1"
    assert spec.trials() == [("base", 0), ("lr", 0), ("base", 1), ("lr", 1)]
    cases = [([parse_arm("x:policy_opt.lrr=1")], "--arm x: .*policy_opt.lrr"),
             ([parse_arm("x:seed=3")], "come from --seeds"),
             ([parse_arm("a"), parse_arm("a")], "must differ"),
             ([parse_arm("a/b")], "arm name"), ([], "no arms")]
    for arms, message in cases:
        with pytest.raises(SweepError, match=message):
            build_spec({**ok, "arms": arms})
    with pytest.raises(ValueError, match="lava"):
        build_spec({**ok, "arms": [parse_arm("a")], "eval": {**TINY_EVAL, "unseen_terrains": ["lava"]}})


def test_the_same_sweep_resumes_more_seeds_extend_it_and_a_changed_arm_is_refused(tmp_path):
    fields = {"config": "learn-check", "set": TINY, "seeds": [0, 1], "eval": TINY_EVAL}
    stored = build_spec({**fields, "arms": [parse_arm("base"), parse_arm("lr:policy_opt.lr=1e-3")]})
    more = build_spec({**fields, "seeds": [2], "arms": [parse_arm("base"), parse_arm("big:policy.gnn.hidden=48")]})
    merged = reconcile(stored, more, tmp_path)
    assert merged.seeds == [0, 1, 2] and [a.name for a in merged.arms] == ["base", "lr", "big"]
    with pytest.raises(SweepError, match="arm 'lr' is lr:policy_opt.lr=1e-3"):
        reconcile(stored, build_spec({**fields, "arms": [parse_arm("lr:policy_opt.lr=2e-3")]}), tmp_path)
    with pytest.raises(SweepError, match="another base config .*iterations"):
        reconcile(stored, build_spec({**fields, "set": TINY + ["iterations=2"], "arms": [parse_arm("base")]}),
                  tmp_path)
    with pytest.raises(SweepError, match="another protocol"):
        reconcile(stored, build_spec({**fields, "eval": {**TINY_EVAL, "steps": 9}, "arms": [parse_arm("base")]}),
                  tmp_path)
    # a sweep stored before a config field existed resumes: the field at its default is the same base
    older = stored.model_copy(update={"base": {**stored.base, "data": {k: v for k, v in stored.base["data"].items()
                                                                      if k != "tripod_episodes"}}})
    assert reconcile(older, stored, tmp_path).seeds == [0, 1]
    on = stored.model_copy(update={"base": {**stored.base, "data": {**stored.base["data"], "tripod_episodes": 2}}})
    with pytest.raises(SweepError, match="another base config .*data"):
        reconcile(on, stored, tmp_path)


def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--config", "learn-check", "--arm", "a:policy_opt.nope=1", "--out", str(out)]) == 2
    assert main(["sweep", "--config", "learn-check", "--arm", "a", "--seeds", "3-1", "--out", str(out)]) == 2
    assert main(["sweep", "--arm", "a"]) == 2
    assert main(["sweep", "--report-only", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "policy_opt.nope" in err and "--seeds '3-1'" in err and "--out DIR" in err and "sweep.json" in err
    assert not out.exists()


def _fake_table(t1: float, held_out: float) -> dict:
    rows = []
    for designs in ("seen", "unseen"):
        for terrains in ("seen", "unseen"):
            for h in (2.0, 10.0):
                value = held_out if (designs, h) == ("unseen", 10.0) else t1
                rows.append({"designs": designs, "terrains": terrains, "height_cm": h, "controller": value,
                             "baseline": 1.0})
    return {"table": rows, "cells": [], "extra": [{"designs": "val", "terrains": "seen", "height_cm": 2.0,
                                                   "controller": t1 / 2}]}


def test_report_gives_per_arm_intervals_paired_differences_and_verdicts(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="base"), Arm(name="new", set=["policy_opt.lr=1e-3"])],
                     seeds=[0, 1, 2], eval=EvalProtocol())
    save_spec(spec, tmp_path)
    base = {0: (2.0, 1.0), 1: (3.0, 1.5), 2: (4.0, 1.2)}
    new = {0: (2.5, 0.9), 1: (3.4, 1.6)}  # seed 2 of this arm has not finished
    for arm, figures in (("base", base), ("new", new)):
        for seed, (t1, held) in figures.items():
            path = trial_dir(tmp_path, arm, seed) / TABLE
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_fake_table(t1, held)))
    report = build_report(tmp_path)
    # Table 1 mean of a trial: six rows at t1, two held-out 10 cm rows at held
    base_means = [(6 * t1 + 2 * h) / 8 for t1, h in base.values()]
    assert report["per_arm"]["base"]["figures"][MEAN] == {**summarise(base_means), "values": {
        str(s): pytest.approx(v) for s, v in zip(base, base_means)}}
    new_means = {s: (6 * t1 + 2 * h) / 8 for s, (t1, h) in new.items()}
    expected = paired(new_means, dict(zip(base, base_means)))
    got = report["against_reference"]["new"][MEAN]
    assert got["seeds"] == [0, 1] and got["mean"] == pytest.approx(expected["mean"])
    assert got["ci"] == pytest.approx(expected["ci"]) and got["verdict"] == expected["verdict"]
    held_key = "unseen designs, unseen terrains, 10 cm"
    assert held_key in report["held_out_10cm"] and "val designs, seen terrains, 2 cm" in report["rows"]
    assert report["per_arm"]["new"]["figures"][held_key]["mean"] == pytest.approx(1.25)
    assert report["missing_trials"] == ["new-s2"]
    text = (tmp_path / "report.md").read_text()
    assert f"**new** − base, {MEAN}" in text and expected["verdict"] in text and "new-s2" in text
    assert (tmp_path / "report.png").stat().st_size > 5000


def test_report_gives_each_arms_training_time_from_finished_runs_only(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="base"), Arm(name="new", set=["policy_opt.lr=1e-3"])],
                     seeds=[0, 1, 2], eval=EvalProtocol())
    save_spec(spec, tmp_path)
    runs = {("base", 0): ("done", 1500.0), ("base", 1): ("done", 1800.0), ("base", 2): ("done", 2400.0),
            ("new", 0): ("done", 3000.0), ("new", 1): ("running", 600.0)}  # new-s1 is still training
    for (arm, seed), (status, elapsed) in runs.items():
        folder = trial_dir(tmp_path, arm, seed)
        folder.mkdir(parents=True)
        (folder / TABLE).write_text(json.dumps(_fake_table(2.0, 1.0)))
        (folder / "progress.json").write_text(json.dumps({"status": status, "elapsed_s": elapsed}))
    # base-s2 was resumed: by this version (the event says how much work was kept), so its time counts; new-s2 by
    # an older one that counted only the time after the resume, so its time is left out
    events = "1.0,7,resumed,\"from iteration 7, 900 s of work kept\"\r\n"
    (trial_dir(tmp_path, "base", 2) / "events.csv").write_text(events)
    folder = trial_dir(tmp_path, "new", 2)
    folder.mkdir(parents=True)
    (folder / TABLE).write_text(json.dumps(_fake_table(2.0, 1.0)))
    (folder / "progress.json").write_text(json.dumps({"status": "done", "elapsed_s": 700.0}))
    (folder / "events.csv").write_text("1.0,16,resumed,from iteration 16\r\n")
    report = build_report(tmp_path)
    base, new = report["training_minutes"]["base"], report["training_minutes"]["new"]
    assert base["values"] == {"0": 25.0, "1": 30.0, "2": 40.0} and base["median"] == 30.0
    assert (base["min"], base["max"]) == (25.0, 40.0)
    assert new["values"] == {"0": 50.0} and new["median"] == 50.0
    text = (tmp_path / "report.md").read_text()
    assert "base median 30.0 (25.0–40.0, n=3); new median 50.0 (50.0–50.0, n=1)" in text


def _wait_for(predicate, timeout: float, what: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    pytest.fail(f"timed out waiting for {what}")


@pytest.mark.slow
def test_a_two_by_two_sweep_on_ray_survives_a_killed_trial_and_reports(ray_cluster, tmp_path, capsys):
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(yaml.safe_dump({"config": "learn-check", "set": TINY, "eval": TINY_EVAL,
                                          "arms": {"base": None, "lr": {"policy_opt": {"lr": 1e-3}}}}))
    out = tmp_path / "sweeps" / "lr-vs-base"
    command = ["sweep", "--file", str(sweep_file), "--seeds", "0-1", "--out", str(out), "--address", ray_cluster,
               "--eval-design", "wwllll"]
    codes = []
    first = threading.Thread(target=lambda: codes.append(main(command)))
    first.start()
    victim = trial_dir(out, "lr", 1)  # the last trial to start: the others are not slowed by its restart

    def victim_checkpointed():
        state = victim / TRIAL_STATE
        if (victim / "run-state.pt").exists() and state.exists():
            return json.loads(state.read_text())["pid"]
        return None

    pid = _wait_for(victim_checkpointed, 300, "the trial's first checkpoint")
    os.kill(pid, signal.SIGKILL)  # the trial's Ray worker dies without warning, mid-training
    first.join(300)
    assert codes == [1]  # a failed trial: the sweep says so
    printed = capsys.readouterr().out
    assert "trial lr-s1 failed" in printed and "run the same command again" in printed
    assert "done" in printed and "left" in printed and "ETA" in printed
    assert not (victim / TABLE).exists()
    finished = {k: (trial_dir(out, *k) / TABLE).stat().st_mtime for k in [("base", 0), ("lr", 0), ("base", 1)]}

    assert main(command) == 0
    printed = capsys.readouterr().out
    assert "3 of 4 trials already finished, skipped" in printed
    assert {k: (trial_dir(out, *k) / TABLE).stat().st_mtime for k in finished} == finished
    assert "resumed" in (victim / "events.csv").read_text()  # from its run state, not from scratch
    for arm, seed in [("base", 0), ("lr", 0), ("base", 1), ("lr", 1)]:
        run_dir = trial_dir(out, arm, seed)
        assert {"config.yaml", "metrics.csv", "policy-best.pt", "policy.pt"} <= {p.name for p in run_dir.iterdir()}
        assert yaml.safe_load((run_dir / "config.yaml").read_text())["seed"] == seed

    report = json.loads((out / "report.json").read_text())
    assert report["missing_trials"] == [] and report["arms"] == ["base", "lr"]
    table = json.loads((trial_dir(out, "lr", 1) / TABLE).read_text())
    assert len(table["table"]) == 8 and [r["designs"] for r in table["extra"]] == ["wwllll"] * 4
    lr = report["against_reference"]["lr"][MEAN]
    assert lr["seeds"] == [0, 1] and lr["verdict"] in ("better", "worse", "can't tell at 95 %")
    assert report["per_arm"]["base"]["figures"][MEAN]["n"] == 2
    assert f"lr vs base: {lr['mean']:+.2f} m" in printed
    for name in ("report.json", "report.md", "report.png"):
        (out / name).unlink()
    assert main(["sweep", "--report-only", str(out)]) == 0
    assert json.loads((out / "report.json").read_text())["against_reference"] == report["against_reference"]
    assert (out / "report.png").exists() and "Seed-paired differences" in (out / "report.md").read_text()

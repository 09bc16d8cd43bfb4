"""modbot table2: the paper's four conditions as sweep arms, the cells each policy is scored on, and the table and
joint learning delta built from evaluated trials (synthetic cells here; the trainings are the sweep's, tested there)."""

import json

import pytest

from modbot.cli import main
from modbot.sweep.spec import save_spec, trial_dir
from modbot.table2 import (
    BASELINE,
    CELLS,
    ROW_KINDS,
    build_table,
    build_table2_spec,
    condition_arms,
    format_table,
    trial_cells,
)

DESIGNS = ["wllllw", "lwllwl", "llwwll"]


def test_the_four_conditions_train_the_papers_policies():
    arms = condition_arms(DESIGNS, ["stairs", "curbs"])
    per = {}
    for cond, arm, ds, ts in arms:
        per.setdefault(cond, []).append((tuple(ds), tuple(ts)))
        assert f"designs={json.dumps(ds)}" in arm.set and f"terrains={json.dumps(ts)}" in arm.set
    assert {c: len(v) for c, v in per.items()} == {"dI-eI": 6, "dJ-eI": 2, "dI-eJ": 3, "dJ-eJ": 1}
    assert set(per["dI-eI"]) == {((d,), (t,)) for d in DESIGNS for t in ("stairs", "curbs")}
    assert per["dJ-eJ"] == [(tuple(DESIGNS), ("stairs", "curbs"))]
    assert len({arm.name for _, arm, _, _ in arms}) == 12


def test_joint_training_is_also_scored_on_the_held_out_side():
    spec = build_table2_spec("smoke", [], [0], 1, 10, [2.0])
    single = trial_cells(["lwllwl"], ["stairs"], spec)
    assert single == {ROW_KINDS[0]: [("lwllwl", "stairs")]}
    joint = trial_cells(DESIGNS, ["curbs"], spec)
    assert set(joint) == {ROW_KINDS[0], ROW_KINDS[1]}
    assert {d for d, _ in joint[ROW_KINDS[1]]} == set(spec.eval.unseen_designs)
    both = trial_cells(["wllllw"], ["stairs", "curbs"], spec)
    assert both[ROW_KINDS[2]] == [("wllllw", "staggered")]


def _fake_sweep(tmp_path, value):
    """Every trial's cells at 2 cm: distance value(condition, seed, design, terrain)."""
    spec = build_table2_spec("smoke", [], [0, 1, 2], 1, 10, [2.0])
    save_spec(spec, tmp_path)
    p = spec.eval
    arms = {arm.name: (cond, ds, ts) for cond, arm, ds, ts in condition_arms(p.seen_designs, p.seen_terrains)}
    for name, seed in spec.trials():
        cond, ds, ts = arms[name]
        kinds = trial_cells(ds, ts, spec)
        pairs = {c for v in kinds.values() for c in v}
        rows = [{"design": d, "terrain": t, "height_cm": 2.0, "mean": value(cond, seed, d, t)} for d, t in pairs]
        folder = trial_dir(tmp_path, name, seed)
        folder.mkdir(parents=True)
        (folder / CELLS).write_text(json.dumps({"protocol": p.model_dump(mode="json"), "arm": name, "seed": seed,
                                                "kinds": {k: [list(c) for c in v] for k, v in kinds.items()},
                                                "cells": rows}))
    tripod = [{"design": d, "terrain": t, "height_cm": 2.0, "mean": 5.0}
              for d in p.seen_designs + p.unseen_designs for t in p.seen_terrains + p.unseen_terrains]
    (tmp_path / BASELINE).write_text(json.dumps({"protocol": p.model_dump(mode="json"), "cells": tripod}))
    return spec


def test_table_averages_cells_per_seed_and_pairs_the_joint_learning_delta(tmp_path):
    offsets = {"dI-eI": 3.0, "dJ-eI": 2.0, "dI-eJ": 2.5, "dJ-eJ": 1.0}

    def value(cond, seed, design, terrain):
        held_out = design not in DESIGNS or terrain == "staggered"
        return offsets[cond] + seed * 0.5 + (0.25 if terrain == "curbs" else 0.0) - (1.0 if held_out else 0.0)

    _fake_sweep(tmp_path, value)
    report = build_table(tmp_path)
    assert report["missing"] == []
    rows = {r["row"]: r for r in report["rows"]}
    train = rows[ROW_KINDS[0]]
    # per seed: the offset + seed/2 + the mean curb bonus (0.125); over seeds 0, 1, 2 the seed part is 0.5
    for cond, off in offsets.items():
        stat = train["conditions"][cond]
        assert stat["n"] == 3 and stat["mean"] == pytest.approx(off + 0.5 + 0.125)
        assert stat["sd"] == pytest.approx(0.5)
    delta = train["joint_learning_delta"]
    assert delta["differences"] == pytest.approx([-2.0, -2.0, -2.0])
    # the same difference on every seed: three seeds one way are p = 0.25 by the sign test, which cannot decide
    assert delta["p"] == pytest.approx(0.25) and delta["verdict"] == "can't tell at 95 %"
    assert rows[ROW_KINDS[1]]["conditions"]["dI-eI"] is None  # individual designs are not tested on held-out ones
    assert rows[ROW_KINDS[1]]["conditions"]["dJ-eJ"]["mean"] == pytest.approx(1.0 + 0.5 + 0.125 - 1.0)
    assert rows[ROW_KINDS[2]]["conditions"]["dJ-eI"] is None
    assert rows[ROW_KINDS[2]]["conditions"]["dI-eJ"]["mean"] == pytest.approx(2.5 + 0.5 - 1.0)
    assert train["tripod"] == pytest.approx(5.0) and train["paper"]["dJ-eJ"] == 7.0
    text = format_table(report)
    assert "-2.00" in text and "| – |" in text
    assert (tmp_path / "table2.md").read_text().strip() == text


def test_a_missing_trial_is_named(tmp_path):
    spec = _fake_sweep(tmp_path, lambda *a: 1.0)
    name, seed = spec.trials()[0]
    (trial_dir(tmp_path, name, seed) / CELLS).unlink()
    assert build_table(tmp_path)["missing"] == [f"{name}-s{seed}"]


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["table2", "--seeds", "2-1", "--out", str(tmp_path / "t")]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["table2", "--config", "no-such-preset", "--out", str(tmp_path / "t")]) == 2

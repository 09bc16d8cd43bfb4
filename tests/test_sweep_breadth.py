"""The sweep's breadth figures: a trial's share of designs per group where the policy goes at least as far as the
baseline, in its table and summarised over seeds in the report."""

import json
from pathlib import Path

import pytest

from modbot.sweep.report import build_report
from modbot.sweep.spec import Arm, EvalProtocol, SweepSpec, save_spec, trial_dir
from modbot.sweep.stats import summarise
from modbot.sweep.trial import TABLE, evaluate_baseline, evaluate_trial

TINY_EVAL = {"episodes": 1, "steps": 8, "seen_designs": ["lwllwl"], "unseen_designs": ["wlllwl"],
             "seen_terrains": ["flat"], "unseen_terrains": ["curbs"], "heights_cm": [2.0]}


def test_a_trial_table_holds_the_breadth_of_every_group_against_the_baseline_cells(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="base")], seeds=[0],
                     eval=EvalProtocol(**TINY_EVAL, extra_designs=["val"], terrain_draw="episode"))
    baseline = evaluate_baseline(spec.model_dump(mode="json"), str(tmp_path / "baseline.json"), workers=1)
    cells = json.loads(Path(baseline).read_text())["cells"]
    assert {c["design"] for c in cells} == {"lwllwl", "wlllwl", "wwllll", "wlwlll", "lwwlll"}
    assert {c["terrain_draw"] for c in cells} == {"episode"}
    table = evaluate_trial(spec, Path("zero"), 1, baseline)  # the zero controller stands in for a policy
    groups = {(b["group"], b["terrain"]) for b in table["breadth"]}
    assert groups == {(g, t) for g in ("seen", "unseen", "val") for t in ("flat", "curbs")}
    val = [b for b in table["breadth"] if b["group"] == "val"]
    assert all(b["designs"] == 3 and b["share"] == 0.0 for b in val)  # standing still is behind the tripod
    assert all("controller_passed" in r for r in table["extra"])


def _table(t1: float, share: float) -> dict:
    rows = [{"designs": d, "terrains": t, "height_cm": h, "controller": t1, "baseline": 1.0}
            for d in ("seen", "unseen") for t in ("seen", "unseen") for h in (2.0, 10.0)]
    breadth = [{"group": "fourleg-unseen", "terrain": "stairs", "height_cm": 10.0, "share": share,
                "designs": 12, "ahead": round(12 * share)}]
    return {"table": rows, "cells": [], "extra": [], "breadth": breadth}


def test_the_report_summarises_and_pairs_the_breadth_over_seeds(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="paper"), Arm(name="wide", set=["designs=wide"])],
                     seeds=[0, 1, 2], eval=EvalProtocol(extra_designs=["fourleg-unseen"], terrain_draw="episode"))
    save_spec(spec, tmp_path)
    shares = {"paper": [0.25, 0.5, 0.25], "wide": [0.75, 0.75, 1.0]}
    for arm, values in shares.items():
        for seed, share in enumerate(values):
            path = trial_dir(tmp_path, arm, seed) / TABLE
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_table(2.0, share)))
    report = build_report(tmp_path)
    name = "breadth fourleg-unseen, stairs, 10 cm"
    assert report["breadth"] == [name] and name in report["rows"]
    figure = report["per_arm"]["wide"]["figures"][name]
    assert figure["mean"] == pytest.approx(summarise(shares["wide"])["mean"])
    assert report["against_reference"]["wide"][name]["mean"] == pytest.approx(0.5)
    text = (tmp_path / "report.md").read_text()
    assert f"**wide** − paper, {name}: 0.50, 95 % interval" in text
    assert "each episode its own evaluation draw" in text


def test_the_report_counts_climbs_per_group_beside_the_baselines_on_the_same_draws(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="paper"), Arm(name="wide", set=["designs=wide"])],
                     seeds=[0, 1], eval=EvalProtocol(extra_designs=["fourleg-unseen"], terrain_draw="episode"))
    save_spec(spec, tmp_path)

    def cell(controller, design, terrain, height, passed):
        return {"controller": controller, "design": design, "terrain": terrain, "height_cm": height,
                "passed": passed}

    tripod = [cell("tripod", "lwllwl", "stairs", 10.0, [2, 2]), cell("tripod", "wwllll", "stairs", 10.0, [1, 0])]
    (tmp_path / "baseline.json").write_text(json.dumps({"cells": tripod}))
    risers = {("paper", 0): 1, ("paper", 1): 2, ("wide", 0): 3, ("wide", 1): 5}
    for (arm, seed), n in risers.items():
        table = _table(2.0, 0.5)
        table["controller"] = "policy-best.pt"
        table["table"][0]["design_names"] = ["lwllwl"]  # the seen designs' row
        table["extra"] = [{"designs": "fourleg-unseen", "design_names": ["wwllll"], "terrains": "seen",
                           "height_cm": 10.0, "controller": 1.0}]
        table["cells"] = [cell("policy-best.pt", "lwllwl", "stairs", 10.0, [n, n + 1]),
                          cell("policy-best.pt", "lwllwl", "stairs", 2.0, [9, 9]),  # not at 10 cm: not counted
                          cell("tripod", "lwllwl", "stairs", 10.0, [7, 7]),  # the baseline's: not the policy's
                          cell("policy-best.pt", "wwllll", "curbs", 10.0, [n])]
        path = trial_dir(tmp_path, arm, seed) / TABLE
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(table))
    report = build_report(tmp_path)
    seen = "passed seen, stairs, 10 cm"
    assert report["climbs"] == [seen, "passed fourleg-unseen, curbs, 10 cm"]
    assert report["per_arm"]["wide"]["figures"][seen]["values"] == {"0": 3.5, "1": 5.5}
    assert report["against_reference"]["wide"][seen]["mean"] == pytest.approx(2.5)
    assert report["baseline_climbs"] == {seen: 2.0, "passed fourleg-unseen, stairs, 10 cm": 0.5}
    text = (tmp_path / "report.md").read_text()
    assert f"**wide** − paper, {seen}: 2.50 risers" in text and "seen, stairs, 10 cm 2.00" in text

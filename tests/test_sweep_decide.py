"""A sweep's decision rule: written in the sweep file, checked against the figures the protocol gives, fixed once
stored, and applied by the report (adopt, keep the reference, or pending until every seed is in)."""

import json

import pytest
import yaml

from modbot.sweep.decide import ADOPT, KEEP, PENDING, DecisionRule, decide, explain
from modbot.sweep.figures import protocol_figures
from modbot.sweep.report import build_report
from modbot.sweep.spec import Arm, EvalProtocol, SweepError, SweepSpec, build_spec, parse_arm, read_sweep_file
from modbot.sweep.spec import reconcile, save_spec, trial_dir
from modbot.sweep.trial import TABLE

GAIN = ["unseen designs, seen terrains, 10 cm", "unseen designs, unseen terrains, 10 cm"]
GUARD = ["seen designs, seen terrains, 2 cm"]
RULE = DecisionRule(gain=GAIN, guard=GUARD, guard_floor=-0.2)
SEEDS = [0, 1, 2, 3, 4]


def _figures(gain: list[float], guard: list[float]) -> dict[int, dict[str, float]]:
    return {s: {GAIN[0]: g + 0.1, GAIN[1]: g - 0.1, GUARD[0]: d} for s, g, d in zip(SEEDS, gain, guard)}


REFERENCE = _figures([1.0, 1.5, 0.8, 1.2, 1.1], [4.0, 5.0, 4.5, 3.8, 4.2])


def test_an_arm_that_gains_on_every_seed_and_loses_nothing_is_adopted():
    arm = _figures([1.4, 1.8, 1.3, 1.5, 1.6], [4.1, 4.9, 4.4, 3.9, 4.2])
    result = decide(RULE, arm, REFERENCE, SEEDS)
    assert result["decision"] == ADOPT and result["failed_guards"] == []
    # the gain is the paired difference in the mean of the gain figures: +0.4, +0.3, +0.5, +0.3, +0.5
    assert result["gain"]["mean"] == pytest.approx(0.4) and result["gain"]["ci"][0] > 0


def test_a_gain_bought_with_a_clear_loss_on_a_guard_figure_keeps_the_reference():
    arm = _figures([1.4, 1.8, 1.3, 1.5, 1.6], [3.0, 4.1, 3.4, 2.9, 3.3])  # about 1 m worse at 2 cm on every seed
    result = decide(RULE, arm, REFERENCE, SEEDS)
    assert result["gain"]["verdict"] == "better"
    assert result["failed_guards"] == GUARD and result["decision"] == KEEP


def test_a_noisy_guard_figure_whose_interval_reaches_above_the_floor_holds():
    arm = _figures([1.4, 1.8, 1.3, 1.5, 1.6], [3.0, 5.5, 4.0, 4.8, 3.9])  # -1.0 .. +0.6: not clearly worse
    result = decide(RULE, arm, REFERENCE, SEEDS)
    assert result["guards"][GUARD[0]]["ci"][0] < -0.2 < result["guards"][GUARD[0]]["ci"][1]
    assert result["decision"] == ADOPT


def test_a_gain_that_cannot_be_told_from_zero_keeps_the_reference():
    arm = _figures([1.4, 1.2, 0.9, 1.6, 0.7], [4.0, 5.0, 4.5, 3.8, 4.2])
    result = decide(RULE, arm, REFERENCE, SEEDS)
    assert result["gain"]["verdict"].startswith("can't tell") and result["decision"] == KEEP


def test_the_decision_waits_for_every_planned_seed():
    arm = _figures([1.4, 1.8, 1.3, 1.5, 1.6], [4.1, 4.9, 4.4, 3.9, 4.2])
    del arm[4]
    result = decide(RULE, arm, REFERENCE, SEEDS)
    assert result["decision"] == PENDING and result["seeds"] == [0, 1, 2, 3]
    one = decide(RULE, {0: arm[0]}, REFERENCE, SEEDS)
    assert explain("b", "a", one, RULE).startswith("b: pending (1 of 5 seeds finished)")
    assert "guards: no interval yet" in explain("b", "a", one, RULE)  # not "failed": nothing is known yet


def test_a_rule_names_only_figures_the_protocol_gives_and_is_fixed_once_stored(tmp_path):
    fields = {"config": "learn-check", "seeds": [0, 1], "arms": [parse_arm("base"), parse_arm("b:policy_opt.lr=1e-3")],
              "eval": {"extra_designs": ["val"]}}
    with pytest.raises(SweepError, match="decide: no figure 'unseen designs, seen terrain, 10 cm'"):
        build_spec({**fields, "decide": {"gain": ["unseen designs, seen terrain, 10 cm"]}})
    with pytest.raises(SweepError, match="gain"):
        build_spec({**fields, "decide": {"gain": []}})
    known = protocol_figures(EvalProtocol(extra_designs=["val"]))
    assert {"Table 1 mean", "val designs, unseen terrains, 10 cm", "breadth val, staggered, 2 cm",
            "passed unseen, curbs, 10 cm", *GAIN, *GUARD} <= set(known)
    without = build_spec(fields)
    ruled = build_spec({**fields, "decide": RULE.model_dump()})
    assert reconcile(without, ruled, tmp_path).decide == RULE  # a rule given to a sweep that had none is kept
    assert reconcile(ruled, without, tmp_path).decide == RULE  # resuming without the file keeps it
    other = build_spec({**fields, "decide": {**RULE.model_dump(), "guard_floor": -0.5}})
    with pytest.raises(SweepError, match="decision rule .* not changed after"):
        reconcile(ruled, other, tmp_path)


def test_a_sweep_file_carries_the_rule(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({"config": "learn-check", "arms": {"base": None}, "seeds": "0-1",
                                    "decide": {"gain": GAIN, "guard": GUARD}}))
    assert DecisionRule(**read_sweep_file(path)["decide"]) == DecisionRule(gain=GAIN, guard=GUARD)


def _table(held_out: float, two_cm: float) -> dict:
    rows = [{"designs": d, "terrains": t, "height_cm": h, "baseline": 1.0,
             "controller": held_out if (d, h) == ("unseen", 10.0) else two_cm if h == 2.0 else 1.0}
            for d in ("seen", "unseen") for t in ("seen", "unseen") for h in (2.0, 10.0)]
    return {"table": rows, "cells": [], "extra": []}


def test_the_report_applies_the_rule_and_says_so(tmp_path):
    spec = SweepSpec(config="learn-check", arms=[Arm(name="base"), Arm(name="new", set=["policy_opt.lr=1e-3"])],
                     seeds=[0, 1, 2], eval=EvalProtocol(), decide=RULE)
    save_spec(spec, tmp_path)
    trials = {"base": {0: (1.0, 4.0), 1: (1.4, 4.5), 2: (1.1, 4.2)}, "new": {0: (1.5, 4.1), 1: (1.8, 4.4)}}
    for arm, seeds in trials.items():
        for seed, (held_out, two_cm) in seeds.items():
            path = trial_dir(tmp_path, arm, seed) / TABLE
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_table(held_out, two_cm)))
    assert build_report(tmp_path)["decisions"]["new"]["decision"] == PENDING
    assert "new: pending (2 of 3 seeds finished)" in (tmp_path / "report.md").read_text()
    path = trial_dir(tmp_path, "new", 2) / TABLE
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(_table(1.6, 4.3)))
    report = build_report(tmp_path)
    assert report["rule"] == RULE.model_dump() and report["decisions"]["new"]["decision"] == ADOPT
    assert report["decisions"]["new"]["gain"]["mean"] == pytest.approx((0.5 + 0.4 + 0.5) / 3)
    text = (tmp_path / "report.md").read_text()
    assert "## The decision rule" in text and "- new: adopt; gain in the mean of 2 figure(s), new − base: +0.47" in text


@pytest.mark.parametrize("content, message", [
    (b"config: [paper\n", "malformed YAML at line 2"),
    (b"\xff\xfe", "cannot read"),
    (b"- paper\n", "expected a mapping of fields, got list"),
    (b"config: paper\nrule: x\n", "unknown keys \\['rule'\\]"),
])
def test_an_unusable_sweep_file_is_one_clean_error(tmp_path, content, message):
    path = tmp_path / "sweep.yaml"
    path.write_bytes(content)
    with pytest.raises(SweepError, match=f"sweep file {path}: {message}"):
        read_sweep_file(path)

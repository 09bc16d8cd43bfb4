"""The paper's Table 2: the policy trained with one or several designs and one or several environments at a time.

Four conditions on the paper's training designs (group ``train``) and terrains (stairs, curbs):

- ``dI-eI`` designs individual + environments individual: one policy per design × terrain (6 per seed),
- ``dJ-eI`` designs joint + environments individual: one policy per terrain, on all three designs (2),
- ``dI-eJ`` designs individual + environments joint: one policy per design, on both terrains (3),
- ``dJ-eJ`` designs joint + environments joint: one policy for everything (1, the shipped recipe's layout).

Every policy of a seed is one trial of a ``modbot sweep`` (the same base config, only ``designs`` and ``terrains``
differ; the sweep's runner trains them on Ray and resumes an interrupted run). Each trained policy is then evaluated
on the cells it was trained on (its designs × its terrains, at each height) and, where its training was joint, on the
held-out side: a design-joint policy on the held-out designs (group ``test``) on its terrains, an environment-joint
policy on the held-out terrain (staggered) with its designs. As in the paper, a condition's row is the mean over the
design × terrain cells of all its policies (each cell the mean of its episodes), per seed; the table gives the mean
and sd over seeds, and the joint learning delta is ``dJ-eJ`` minus ``dI-eI`` on the training cells, paired by seed
(t interval, :func:`modbot.sweep.stats.paired`). The tripod baseline runs on every cell once.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modbot import files
from modbot.sweep.spec import Arm, SweepError, build_spec, load_spec, reconcile, save_spec, trial_dir
from modbot.sweep.stats import paired, summarise
from modbot.sweep.trial import read_json, write_json_atomic

CONDITIONS = ("dI-eI", "dJ-eI", "dI-eJ", "dJ-eJ")
CONDITION_LABELS = {"dI-eI": "designs ind. + envs. ind.", "dJ-eI": "designs joint + envs. ind.",
                    "dI-eJ": "designs ind. + envs. joint", "dJ-eJ": "designs joint + envs. joint"}
ROW_KINDS = ("train designs + train envs", "test designs + train envs", "train designs + test env")
CELLS = "table2-cells.json"
BASELINE = "table2-tripod.json"
REPORT_JSON = "table2.json"
REPORT_MD = "table2.md"
# The paper's Table 2 (m in 200 steps): rows (kind, height) -> tripod and the four conditions (None: "--").
PAPER = {
    ("train designs + train envs", 2.0): (6.3, 7.2, 7.0, 7.6, 7.0),
    ("test designs + train envs", 2.0): (5.9, None, 7.0, None, 7.0),
    ("train designs + test env", 2.0): (6.6, None, None, 7.1, 7.1),
    ("train designs + train envs", 10.0): (2.3, 6.4, 5.1, 6.2, 4.9),
    ("test designs + train envs", 10.0): (3.5, None, 4.6, None, 4.2),
    ("train designs + test env", 10.0): (2.5, None, None, 4.2, 4.2),
}


def _names(group: list[str]) -> list[str]:
    from modbot.design.library import resolve_all

    return [d.to_string() for d in resolve_all(group)]


def condition_arms(designs: list[str], terrains: list[str]) -> list[tuple[str, Arm, list[str], list[str]]]:
    """(condition, arm, its designs, its terrains) of every policy one seed trains."""
    out = []

    def add(condition: str, name: str, ds: list[str], ts: list[str]) -> None:
        arm = Arm(name=name, set=[f"designs={json.dumps(ds)}", f"terrains={json.dumps(ts)}"])
        out.append((condition, arm, ds, ts))

    # the largest trainings first, so that two trials at a time end together
    add("dJ-eJ", "dJ-eJ", list(designs), list(terrains))
    for t in terrains:
        add("dJ-eI", f"dJ-eI-{t}", list(designs), [t])
    for d in designs:
        add("dI-eJ", f"dI-eJ-{d}", [d], list(terrains))
    for d in designs:
        for t in terrains:
            add("dI-eI", f"dI-eI-{d}-{t}", [d], [t])
    return out


def build_table2_spec(config: str, overrides: list[str], seeds: list[int], episodes: int, steps: int,
                      heights_cm: list[float], eval_seed: int = 0):
    """The sweep behind the table: one arm per policy of a seed; the eval fields record Table 2's protocol."""
    designs, unseen = _names(["train"]), _names(["test"])
    terrains, unseen_terrains = ["stairs", "curbs"], ["staggered"]
    arms = [arm for _, arm, _, _ in condition_arms(designs, terrains)]
    return build_spec({"config": config, "set": list(overrides), "arms": arms, "seeds": list(seeds),
                       "eval": {"episodes": episodes, "steps": steps, "seed": eval_seed,
                                "heights_cm": list(heights_cm), "seen_designs": designs, "unseen_designs": unseen,
                                "seen_terrains": terrains, "unseen_terrains": unseen_terrains}})


def trial_cells(arm_designs: list[str], arm_terrains: list[str], spec) -> dict[str, list[tuple[str, str]]]:
    """Row kind -> the (design, terrain) cells a policy trained on ``arm_designs`` × ``arm_terrains`` is scored on."""
    p = spec.eval
    out = {ROW_KINDS[0]: [(d, t) for d in arm_designs for t in arm_terrains]}
    if len(arm_designs) > 1:
        out[ROW_KINDS[1]] = [(d, t) for d in p.unseen_designs for t in arm_terrains]
    if len(arm_terrains) > 1:
        out[ROW_KINDS[2]] = [(d, t) for d in arm_designs for t in p.unseen_terrains]
    return out


def _evaluate_cells(controller: str, pairs: list[tuple[str, str]], spec, pool) -> list[dict]:
    """``evaluate`` rows of ``controller`` on each (design, terrain) of ``pairs`` at every height."""
    from modbot.design.design import Design
    from modbot.evaluate import evaluate

    p = spec.eval
    rows = []
    for terrain in dict.fromkeys(t for _, t in pairs):
        designs = [Design.from_string(d) for d, t in pairs if t == terrain]
        rows += evaluate(controller, designs, [terrain], p.heights_cm, episodes=p.episodes, steps=p.steps,
                         seed=p.seed, pool=pool, progress=False)
    return rows


def evaluate_trials(spec, out: Path, workers: int | None, say=print) -> None:
    """Each trained policy on its cells (``table2-cells.json`` in its trial folder; skipped where present), and the
    tripod on every cell once (``table2-tripod.json``)."""
    from modbot.control.parallel import WorkerPool

    with WorkerPool(workers) as pool:  # one pool for every evaluation: its processes start once
        _evaluate_all(spec, out, pool, say)


def _evaluate_all(spec, out: Path, pool, say) -> None:
    from modbot.train.trainer import BEST_POLICY

    p = spec.eval
    if (read_json(out / BASELINE) or {}).get("protocol") != p.model_dump(mode="json"):
        everything = [(d, t) for d in p.seen_designs + p.unseen_designs
                      for t in p.seen_terrains + p.unseen_terrains]
        say(f"table2: tripod on {len(everything)} design × terrain cells")
        write_json_atomic(out / BASELINE, {"protocol": p.model_dump(mode="json"),
                                           "cells": _evaluate_cells("tripod", everything, spec, pool)})
    arms = {arm.name: (ds, ts) for _, arm, ds, ts in condition_arms(p.seen_designs, p.seen_terrains)}
    for name, seed in spec.trials():
        folder = trial_dir(out, name, seed)
        if (read_json(folder / CELLS) or {}).get("protocol") == p.model_dump(mode="json"):
            continue
        policy = folder / BEST_POLICY
        if not policy.exists():
            say(f"table2: {name}-s{seed} has no {BEST_POLICY}, not evaluated")
            continue
        kinds = trial_cells(*arms[name], spec)
        pairs = list(dict.fromkeys(c for cells in kinds.values() for c in cells))
        rows = _evaluate_cells(str(policy), pairs, spec, pool)
        write_json_atomic(folder / CELLS, {"protocol": p.model_dump(mode="json"), "arm": name, "seed": seed,
                                           "kinds": {k: [list(c) for c in v] for k, v in kinds.items()},
                                           "cells": rows})
        say(f"table2: {name}-s{seed} evaluated on {len(pairs)} cells")


def _row_mean(rows: list[dict], pairs, height: float) -> float | None:
    wanted = {tuple(c) for c in pairs}
    means = [r["mean"] for r in rows if (r["design"], r["terrain"]) in wanted and r["height_cm"] == height]
    return float(np.mean(means)) if means else None


def build_table(out: Path) -> dict:
    """The table from the evaluated trials: per condition, row and seed the mean over its policies' cells; mean and
    sd over seeds; the tripod; the paper's figures; the joint learning delta (paired by seed)."""
    out = Path(out)
    spec = load_spec(out)
    p = spec.eval
    arms = {arm.name: cond for cond, arm, _, _ in condition_arms(p.seen_designs, p.seen_terrains)}
    per_seed: dict[tuple[str, str, float], dict[int, float]] = {}
    seconds: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    missing = []
    for name, seed in spec.trials():
        data = read_json(trial_dir(out, name, seed) / CELLS)
        if data is None:
            missing.append(f"{name}-s{seed}")
            continue
        state = read_json(trial_dir(out, name, seed) / "trial.json") or {}
        if state.get("seconds") is not None:
            seconds[arms[name]].append(float(state["seconds"]))
        for kind, pairs in data["kinds"].items():
            for h in p.heights_cm:
                value = _row_mean(data["cells"], pairs, h)
                if value is not None:
                    per_seed.setdefault((arms[name], kind, h), {}).setdefault(seed, []).append((len(pairs), value))
    # a condition's row for a seed: the mean over all cells of its policies (each policy's mean weighted by cells)
    figures = {key: {s: sum(n * v for n, v in parts) / sum(n for n, _ in parts) for s, parts in seeds.items()}
               for key, seeds in per_seed.items()}
    tripod = read_json(out / BASELINE) or {"cells": []}
    rows = []
    for h in p.heights_cm:
        for kind in ROW_KINDS:
            if kind == ROW_KINDS[0]:
                pairs = [(d, t) for d in p.seen_designs for t in p.seen_terrains]
            elif kind == ROW_KINDS[1]:
                pairs = [(d, t) for d in p.unseen_designs for t in p.seen_terrains]
            else:
                pairs = [(d, t) for d in p.seen_designs for t in p.unseen_terrains]
            row = {"row": kind, "height_cm": h, "tripod": _row_mean(tripod["cells"], pairs, h), "conditions": {}}
            for cond in CONDITIONS:
                vals = figures.get((cond, kind, h))
                row["conditions"][cond] = None if vals is None else {"per_seed": {str(s): v for s, v in
                                                                                 sorted(vals.items())},
                                                                     **summarise(list(vals.values()))}
            paper = PAPER.get((kind, h))
            row["paper"] = None if paper is None else dict(zip(("tripod",) + CONDITIONS, paper))
            if kind == ROW_KINDS[0] and ("dJ-eJ", kind, h) in figures and ("dI-eI", kind, h) in figures:
                row["joint_learning_delta"] = paired(figures[("dJ-eJ", kind, h)], figures[("dI-eI", kind, h)])
            rows.append(row)
    report = {"protocol": p.model_dump(mode="json"), "base_config": spec.config, "overrides": spec.set,
              "seeds": spec.seeds, "trials": len(spec.trials()), "missing": missing, "rows": rows,
              "train_seconds_mean": {c: (float(np.mean(v)) if v else None) for c, v in seconds.items()}}
    write_json_atomic(out / REPORT_JSON, report)
    files.write_text(out / REPORT_MD, format_table(report) + "\n")
    return report


def _fmt(stat: dict | None) -> str:
    if stat is None:
        return "–"
    return f"{stat['mean']:.2f}" + ("" if stat["sd"] is None else f" ± {stat['sd']:.2f}")


def format_table(report: dict) -> str:
    """Markdown: one line per row of the paper's table, ours then the paper's, and the joint learning delta."""
    head = ("| row | height | tripod | " + " | ".join(CONDITION_LABELS[c] for c in CONDITIONS)
            + " | joint learning delta (dJ-eJ − dI-eI) | paper: tripod / " + " / ".join(CONDITIONS) + " |")
    lines = [head, "|" + "---|" * (len(CONDITIONS) + 5)]
    for row in report["rows"]:
        delta = row.get("joint_learning_delta")
        d = "–" if delta is None or delta["mean"] is None else (
            f"{delta['mean']:+.2f}" + ("" if delta["ci"] is None else
                                       f" [{delta['ci'][0]:+.2f}, {delta['ci'][1]:+.2f}]"))
        paper = row["paper"]
        ptext = "–" if paper is None else " / ".join("--" if v is None else f"{v:g}" for v in paper.values())
        tripod = "–" if row["tripod"] is None else f"{row['tripod']:.2f}"
        lines.append(f"| {row['row']} | {row['height_cm']:g} cm | {tripod} | "
                     + " | ".join(_fmt(row["conditions"][c]) for c in CONDITIONS) + f" | {d} | {ptext} |")
    return "\n".join(lines)


def run_table2(config: str, overrides: list[str], seeds: list[int], out: Path, episodes: int, steps: int,
               heights_cm: list[float], workers_per_trial: int = 1, eval_workers: int | None = None,
               address: str | None = None, say=print) -> dict:
    """Train every condition's policies on every seed (a sweep, resumable), evaluate them, write the table."""
    from modbot.sweep.runner import run_sweep

    out = Path(out)
    spec = build_table2_spec(config, overrides, seeds, episodes, steps, heights_cm)
    if (out / "sweep.json").exists():
        spec = reconcile(load_spec(out), spec, out)
    save_spec(spec, out)
    result = run_sweep(spec, out, address=address, workers_per_trial=workers_per_trial, evaluate=False, say=say)
    if result["failed"]:
        raise SweepError(f"table2: {len(result['failed'])} training(s) failed ({', '.join(result['failed'])}); "
                         "run the same command again to resume them")
    evaluate_trials(spec, out, eval_workers, say)
    return build_table(out)

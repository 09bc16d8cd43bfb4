"""One trial of a sweep, as a Ray task runs it: train (fresh, or resumed from its run state), then evaluate the
trial's best policy with the sweep's protocol. The trial folder is an ordinary run directory (``modbot train``'s
files) plus ``table1.json`` (the ``modbot compare`` result, the ``--eval-design`` rows, and the breadth figures
of every design group: per terrain and height, the share of its designs where the policy goes at least as far as
the baseline) and ``trial.json`` (what the trial is doing, where, since when; read by the sweep's progress line).
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import numpy as np

from modbot import files
from modbot.sweep.spec import SweepSpec

TRIAL_STATE = "trial.json"
TABLE = "table1.json"
BASELINE = "baseline.json"  # the tripod's cells, evaluated once per sweep: the same for every trial
BASELINE_CONTROLLER = "tripod"


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(path, json.dumps(data, indent=1) + "\n")


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def training_done(run_dir: Path) -> bool:
    from modbot.train.trainer import FINAL_POLICY

    progress = read_json(run_dir / "progress.json") or {}
    return progress.get("status") == "done" and (run_dir / FINAL_POLICY).exists()


def trial_done(run_dir: Path) -> bool:
    return (run_dir / TABLE).exists()


def table1_mean(table: dict) -> float:
    """The mean of the controller's distance over Table 1's rows (8 in the paper's protocol)."""
    return float(np.mean([r["controller"] for r in table["table"]]))


def _mark(run_dir: Path, status: str, **extra) -> None:
    state = read_json(run_dir / TRIAL_STATE) or {}
    state.update(status=status, pid=os.getpid(), host=socket.gethostname(), updated=time.time(), **extra)
    write_json_atomic(run_dir / TRIAL_STATE, state)


def evaluate_baseline(spec_data: dict, path: str, workers: int) -> str:
    """The baseline's cells under the sweep's protocol, as a ``compare --out`` file that ``baseline_from`` takes."""
    from modbot.design.library import resolve_all
    from modbot.evaluate import evaluate

    spec = SweepSpec(**spec_data)
    p = spec.eval
    # Table 1's designs and every --eval-design group's: the extra groups' breadth compares with these cells
    designs = list({d.to_string(): d for d in resolve_all(p.seen_designs + p.unseen_designs + p.extra_designs)
                    }.values())
    terrains = p.seen_terrains + [t for t in p.unseen_terrains if t not in p.seen_terrains]
    cells = evaluate(BASELINE_CONTROLLER, designs, terrains, p.heights_cm, episodes=p.episodes, steps=p.steps,
                     seed=p.seed, workers=workers, progress=False, terrain_draw=p.terrain_draw)
    write_json_atomic(Path(path), {"baseline": BASELINE_CONTROLLER, "episodes": p.episodes, "steps": p.steps,
                                   "seed": p.seed, "terrain_draw": p.terrain_draw,
                                   "protocol": p.model_dump(mode="json"), "cells": cells})
    return path


def run_trial(spec_data: dict, arm: str, seed: int, run_dir: str, workers: int, baseline: list | None) -> dict:
    """Train (or resume, or skip a finished training) and evaluate one trial; -> its summary. ``baseline`` is
    ``[ObjectRef]`` of :func:`evaluate_baseline`'s task, waited for only once training is over (a list, so that
    Ray does not hold the trial back until the baseline is done), or None to train only."""
    from modbot.train.config import resume_config
    from modbot.train.trainer import BEST_POLICY, RUN_STATE, Trainer

    spec = SweepSpec(**spec_data)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    started = time.time()
    _mark(run_dir, "training", started=started)
    if not training_done(run_dir):
        if (run_dir / RUN_STATE).exists():
            config = resume_config(run_dir, {"workers": workers})
            Trainer(config, run_dir, resume=True, progress=False).run()
        else:
            config = spec.trial_config(arm, seed).model_copy(update={"workers": workers})
            Trainer(config, run_dir, progress=False).run()
    trained = time.time()
    result = {"arm": arm, "seed": seed, "dir": str(run_dir), "seconds_train": trained - started}
    if baseline is None:
        _mark(run_dir, "trained", seconds=trained - started)
        return result
    import ray

    baseline_path = ray.get(baseline[0])
    _mark(run_dir, "evaluating")
    table = evaluate_trial(spec, run_dir / BEST_POLICY, workers, baseline_path)
    write_json_atomic(run_dir / TABLE, table)
    done = time.time()
    _mark(run_dir, "done", seconds=done - started)
    return {**result, "seconds_eval": done - trained, "table1_mean": table1_mean(table)}


def evaluate_trial(spec: SweepSpec, policy: Path, workers: int, baseline_path: str | None) -> dict:
    """Table 1 (``modbot compare``) of ``policy`` against the tripod, each ``--eval-design`` group's rows (the
    group on the seen and on the unseen terrains at every height), and the breadth of Table 1's design groups and
    of each ``--eval-design`` group against the baseline's cells (``baseline_path``, or run here)."""
    from modbot.compare import compare, group_breadth
    from modbot.design.library import resolve_all
    from modbot.evaluate import evaluate

    p = spec.eval
    table = compare(str(policy), BASELINE_CONTROLLER, resolve_all(p.seen_designs), resolve_all(p.unseen_designs),
                    p.seen_terrains, p.unseen_terrains, p.heights_cm, episodes=p.episodes, steps=p.steps,
                    seed=p.seed, workers=workers, progress=False, baseline_from=baseline_path,
                    terrain_draw=p.terrain_draw)
    baseline_cells = (read_json(Path(baseline_path)) or {}).get("cells", []) if baseline_path else []
    extra = []
    for group in p.extra_designs:
        designs = resolve_all([group])
        cells = evaluate(str(policy), designs, p.seen_terrains + p.unseen_terrains, p.heights_cm,
                         episodes=p.episodes, steps=p.steps, seed=p.seed, workers=workers, progress=False,
                         terrain_draw=p.terrain_draw)
        names = {d.to_string() for d in designs}
        have = {(c["design"], c["terrain"], float(c["height_cm"])) for c in baseline_cells}
        if not all((c["design"], c["terrain"], float(c["height_cm"])) in have for c in cells):
            # a baseline file from before the extra groups were in it: the tripod runs on the group here
            baseline_cells += evaluate(BASELINE_CONTROLLER, designs, p.seen_terrains + p.unseen_terrains,
                                       p.heights_cm, episodes=p.episodes, steps=p.steps, seed=p.seed,
                                       workers=workers, progress=False, terrain_draw=p.terrain_draw)
        ours = [c for c in baseline_cells if c["design"] in names and c["controller"] == BASELINE_CONTROLLER]
        table["breadth"] += group_breadth(cells + ours, str(policy), BASELINE_CONTROLLER, {group: designs})
        for kind, terrains in (("seen", p.seen_terrains), ("unseen", p.unseen_terrains)):
            for h in p.heights_cm:
                picked = [c for c in cells if c["terrain"] in terrains and c["height_cm"] == h]
                distances = [x for c in picked for x in c["distances"]]
                passed = [x for c in picked for x in c["passed"]]
                extra.append({"designs": group, "terrains": kind, "height_cm": h,
                              "design_names": [d.to_string() for d in designs], "terrain_names": list(terrains),
                              "controller": float(np.mean(distances)), "controller_std": float(np.std(distances)),
                              "controller_passed": float(np.mean(passed))})
        table["cells"] += cells
    table["extra"] = extra
    return table

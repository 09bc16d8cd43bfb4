"""A sweep's cost on Ray against the same trainings run by hand, and which trial layout a small machine runs fastest.

Three ways to train the same four trials (one arm × four seeds of a small recipe), back to back, each a fresh
process as a user would start it:

- ``serial``: four ``modbot train`` runs in a row, each with ``workers`` simulation processes (all the cores);
- ``sweep_1x{W}``: ``modbot sweep`` of the four trials, one at a time with ``W`` workers each: the same work as
  ``serial`` plus everything Ray adds (starting the cluster, a worker per trial, scheduling), so
  ``(sweep_1xW - serial) / sweep_1xW`` is Ray's overhead as a share of the sweep;
- ``sweep_{W}x1``: the sweep with ``W`` trials at once and one worker each: the layout ``modbot sweep`` uses by
  default when it is the faster (a trial's policy optimisation runs on one core whatever its simulation does).

The sweeps train only (no Table 1 evaluation), so that they do what the ``modbot train`` runs do.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from modbot.cores import usable_cores
from modbot.train.environment import bench_machine

CONFIG = "learn-check"
# learn-check at about a quarter of its work: short enough to run under load, long enough that a trial is mostly
# training rather than process start-up
SETTINGS = ["iterations=2", "model_steps_first=150", "model.steps=80", "policy_steps=20",
            "data.initial_episodes=12", "data.initial_steps=60"]
SEEDS = [0, 1, 2, 3]


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _time(command: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {result.stdout[-2000:]}{result.stderr[-2000:]}")
    return seconds, result.stdout


def _serial(root: Path, workers: int) -> dict:
    runs = []
    for seed in SEEDS:
        command = [sys.executable, "-m", "modbot.cli", "train", "--quiet", "--config", CONFIG, "--seed", str(seed),
                   "--run-dir", str(root / f"train-s{seed}"), "--set", f"workers={workers}"]
        for item in SETTINGS:
            command += ["--set", item]
        runs.append(_time(command)[0])
    return {"seconds": sum(runs), "runs_s": runs}


def _sweep(root: Path, workers_per_trial: int) -> dict:
    """One ``python -m modbot.bench.sweep`` child: it starts a local Ray, runs the sweep (training only), prints
    its Ray start-up time."""
    seconds, out = _time([sys.executable, "-m", "modbot.bench.sweep", str(root), str(workers_per_trial)])
    inner = json.loads(out.strip().splitlines()[-1])
    return {"seconds": seconds, **inner}


def benchmark_sweep() -> dict:
    cores = usable_cores()
    figures: dict = {"machine": bench_machine(), "config": CONFIG, "set": SETTINGS, "trials": len(SEEDS),
                     "load_avg_start": _load()}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        figures["serial"] = _serial(root / "serial", cores)
        figures[f"sweep_1x{cores}"] = _sweep(root / "one-at-a-time", cores)
        figures[f"sweep_{cores}x1"] = _sweep(root / "side-by-side", 1)
    figures["load_avg_end"] = _load()
    serial, one, many = figures["serial"]["seconds"], figures[f"sweep_1x{cores}"], figures[f"sweep_{cores}x1"]
    figures["ray_overhead_share"] = (one["seconds"] - serial) / one["seconds"]
    figures["ray_start_share"] = one["ray_start_s"] / one["seconds"]
    figures["overhead_goal"] = 0.05
    figures[f"speedup_{cores}x1_over_1x{cores}"] = one["seconds"] / many["seconds"]
    figures["faster_layout"] = (f"{cores} trials x 1 worker" if many["seconds"] < one["seconds"]
                                else f"1 trial x {cores} workers")
    return figures


def _run_child(root: str, workers_per_trial: int) -> None:
    from modbot.control.ray_cluster import connect
    from modbot.sweep.runner import run_sweep
    from modbot.sweep.spec import build_spec, parse_arm

    spec = build_spec({"config": CONFIG, "set": SETTINGS, "arms": [parse_arm("base")], "seeds": SEEDS})
    t0 = time.perf_counter()
    ray = connect(None)
    started = time.perf_counter() - t0
    result = run_sweep(spec, Path(root), workers_per_trial=workers_per_trial, evaluate=False, say=lambda _: None)
    ray.shutdown()
    if result["failed"]:
        raise SystemExit(f"sweep trials failed: {result['failed']}")
    print(json.dumps({"ray_start_s": started, "sweep_s": time.perf_counter() - t0}))


if __name__ == "__main__":
    _run_child(sys.argv[1], int(sys.argv[2]))

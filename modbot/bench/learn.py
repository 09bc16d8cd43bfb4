"""Learning costs on this machine: policy inference per control step, imagined model steps per second, seconds
per policy-optimisation step, and wall time per MBRL iteration by phase.

Everything runs on one torch thread (what the trainer and the robot use). Figures are medians of several
repeats; where there is a natural baseline it is measured in the same run, interleaved round by round so that
load from other processes hits both alike:

- inference: ``PolicyController.__call__`` (observation function included, numpy float64 in, as from the
  simulator) for the hexapod at batch 1, its fast path against the plain path (``fast=False``: ``observe`` +
  ``policy.eval()`` + ``policy.act``), with their ratio and the largest action difference between them; wall
  time and this thread's CPU time (the difference is time lost to other processes); the same for a
  ``policy.mirror`` policy, and its fast path timed again inside the plain policy's rounds, interleaved, for
  their ratio (``inference.mirror_ratio_to_fast``); ``inference_paper_preset`` names
  the one of the two the ``paper`` preset trains;
- imagined steps: ``ModularDynamics.predict`` on packed tensors under ``inference_mode`` at batch 256 and 1,
  hexapod and lwllwl; the batch-256 throughput is also given as a ratio to batch 1;
- policy optimisation: ``PolicyOptimizer.step`` (T-step rollout through model + policy, backward, Adam) at batch
  256 and 64, T = 20, the ``paper`` preset's networks, hexapod on a stairs height grid; per-sample cost relative
  to batch 64;
- MBRL iteration: the ``seconds_*`` columns of a run's ``metrics.csv`` (``--run-dir``), or of a tiny one-iteration
  run of the ``smoke`` preset made here (tiny networks: it shows the phase split, not the paper-scale cost).

``modbot bench learn`` or ``python -m modbot.bench.learn [--run-dir RUN] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import tempfile
import time
from pathlib import Path
from collections.abc import Callable

import torch

from modbot.learn.model.data import standing_states
from modbot.train.environment import bench_machine

INFERENCE_CALLS = 2000
INFERENCE_REPEATS = 5
PHASES = ("seconds_model", "seconds_policy", "seconds_eval", "seconds_data", "seconds_total")


def _stairs():
    from modbot.learn.height_grid import TorchHeightGrid
    from modbot.terrain import make_terrain

    return TorchHeightGrid(make_terrain("stairs", 10.0).grid)


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def timed_rounds(fns: dict[str, Callable[[], None]], calls: int, repeats: int) -> dict[str, dict]:
    """Time each ``fn`` ``calls`` times per round, rounds interleaved; -> per-call wall/CPU medians (ms)."""
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for fn in fns.values():  # warm-up
        for _ in range(max(calls // 10, 1)):
            fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            for _ in range(calls):
                fn()
            wall[name].append((time.perf_counter() - t0) / calls * 1e3)
            cpu[name].append((time.thread_time() - c0) / calls * 1e3)
    return {k: {"wall_ms": _median(wall[k]), "cpu_ms": _median(cpu[k]), "wall_ms_rounds": [round(x, 4) for x in
                                                                                           wall[k]]} for k in fns}


def inference_inputs(design: str, count: int = 64) -> tuple:
    """``count`` standing states of ``design`` and heightmaps over 10 cm stairs, as float64 numpy arrays (as the
    simulator hands them over): the inputs every inference timing here steps through."""
    states = standing_states(design, count, seed=1).double().numpy()
    z = torch.full((count,), 0.2)
    x = torch.linspace(-1.0, 1.0, count)
    heightmaps = _stairs().sample(x, torch.zeros(count), torch.zeros(count), z).double().numpy()
    return states, heightmaps


def controller_step(ctrl, states, heightmaps) -> Callable[[], None]:
    """One call of ``ctrl`` per call of the result, cycling through the given inputs."""
    i = 0

    def fn() -> None:
        nonlocal i
        i = (i + 1) % len(states)
        ctrl(states[i], heightmaps[i])
    return fn


def bench_inference(policy_config, design: str = "llllll", calls: int = INFERENCE_CALLS,
                    repeats: int = INFERENCE_REPEATS, with_mirror: bool = False) -> dict:
    """Fast against plain path of one policy; ``with_mirror`` times the fast path of the same networks with
    ``policy.mirror`` in the same rounds, interleaved, for a ratio that load on the machine hits alike."""
    from modbot.learn import ModularPolicy, PolicyController

    torch.manual_seed(0)
    policy = ModularPolicy(policy_config).eval()
    states, heightmaps = inference_inputs(design)
    fast = PolicyController(policy, design)
    plain = PolicyController(policy, design, fast=False)
    assert fast._step is not None and plain._step is None
    # the same action sequence both ways (checked here on the benchmark's own inputs)
    diff = 0.0
    for i in range(len(states)):
        diff = max(diff, float((fast(states[i], heightmaps[i]) - plain(states[i], heightmaps[i])).abs().max()))

    timed = {name: controller_step(ctrl, states, heightmaps) for name, ctrl in (("plain", plain), ("fast", fast))}
    if with_mirror:
        torch.manual_seed(0)
        mirrored = ModularPolicy(policy_config.model_copy(update={"mirror": True})).eval()
        timed["mirror"] = controller_step(PolicyController(mirrored, design), states, heightmaps)
    t = timed_rounds(timed, calls, repeats)
    f, p = t["fast"], t["plain"]
    extra = {}
    if with_mirror:
        m = t["mirror"]
        extra = {"mirror_fast_ms_per_step": round(m["wall_ms"], 4), "mirror_ms_rounds": m["wall_ms_rounds"],
                 "mirror_ratio_to_fast": round(m["wall_ms"] / f["wall_ms"], 3)}
    return {**extra, "design": design, "batch": 1, "threads": torch.get_num_threads(), "hidden": policy.hidden_size,
            "calls_per_repeat": calls, "repeats": repeats,
            "fast_ms_per_step": round(f["wall_ms"], 4), "fast_cpu_ms_per_step": round(f["cpu_ms"], 4),
            "plain_ms_per_step": round(p["wall_ms"], 4), "plain_cpu_ms_per_step": round(p["cpu_ms"], 4),
            "speedup_fast_vs_plain": round(p["wall_ms"] / f["wall_ms"], 3),
            "speedup_fast_vs_plain_cpu": round(p["cpu_ms"] / f["cpu_ms"], 3),
            "max_action_difference": diff,
            "fast_ms_rounds": f["wall_ms_rounds"], "plain_ms_rounds": p["wall_ms_rounds"]}


def bench_model(dynamics_config, designs=("llllll", "lwllwl"), batches=(256, 1), seconds: float = 0.4,
                repeats: int = 5) -> list[dict]:
    from modbot.learn import ModularDynamics, compile_batch, compile_design

    torch.manual_seed(0)
    model = ModularDynamics(dynamics_config).eval()
    grid = _stairs()
    rows = []
    for design in designs:
        per_batch = {}
        for b in batches:
            graph = compile_batch([design], b)
            s = graph.pack_state([standing_states(design, b)])
            a = graph.pack_action([torch.rand(b, compile_design(design).action_dim) * 2 - 1])
            hm = grid.sample(torch.linspace(-1, 1, b), torch.zeros(b), torch.zeros(b), torch.full((b,), 0.2))

            def predict() -> None:
                model.predict(graph, s, a, hm)

            with torch.inference_mode():
                predict()
                t0 = time.perf_counter()
                predict()
                calls = max(int(seconds / max(time.perf_counter() - t0, 1e-6)), 3)
                t = timed_rounds({"predict": predict}, calls, repeats)["predict"]
            per_batch[b] = t["wall_ms"]
            rows.append({"design": design, "batch": b, "ms_per_predict": round(t["wall_ms"], 4),
                         "imagined_steps_per_s": round(b / t["wall_ms"] * 1e3, 1),
                         "cpu_imagined_steps_per_s": round(b / t["cpu_ms"] * 1e3, 1)})
        if len(batches) > 1:
            big, small = max(batches), min(batches)
            ratio = (big / per_batch[big]) / (small / per_batch[small])
            for r in rows[-len(batches):]:
                if r["batch"] == big:
                    r[f"throughput_ratio_vs_batch_{small}"] = round(ratio, 2)
    return rows


def _policy_optimizer(train_config, model, design: str, batch: int, horizon: int, grid):
    """A ``PolicyOptimizer`` for a fresh preset policy through ``model``, standing starts of ``design``, no
    validation."""
    from modbot.learn import ModularPolicy, PolicyOptimizer, StartStates

    policy = ModularPolicy(train_config.policy)
    cfg = train_config.policy_opt.model_copy(update={"batch_size": batch, "horizon": horizon,
                                                     "validate_every": 10 ** 9})
    starts = [StartStates(design, standing_states(design, max(batch, 64), seed=2))]
    return PolicyOptimizer(policy, model, starts, grid.sample, cfg, train_config.reward)


def bench_policy_opt(train_config, design: str = "llllll", batches=(256, 64), horizon: int = 20,
                     steps: dict[int, int] | None = None) -> list[dict]:
    from modbot.learn import ModularDynamics

    steps = steps or {256: 3, 64: 5}
    rows, per_sample = [], {}
    grid = _stairs()
    for b in batches:
        torch.manual_seed(0)
        opt = _policy_optimizer(train_config, ModularDynamics(train_config.dynamics), design, b, horizon, grid)
        opt.step()  # warm-up (and the first validation)
        times, cpu = [], []
        for _ in range(steps.get(b, 3)):
            t0, c0 = time.perf_counter(), time.thread_time()
            opt.step()
            times.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
        s = _median(times)
        per_sample[b] = s / b
        rows.append({"design": design, "batch": b, "horizon": horizon, "hidden": opt.policy.hidden_size,
                     "seconds_per_step": round(s, 4), "cpu_seconds_per_step": round(_median(cpu), 4),
                     "seconds_rounds": [round(x, 4) for x in times],
                     "imagined_steps_per_s": round(b * horizon / s, 1)})
    small = min(batches)
    for r in rows:
        r[f"per_sample_cost_vs_batch_{small}"] = round(per_sample[r["batch"]] / per_sample[small], 3)
    return rows


def read_phases(run_dir: Path) -> dict:
    """Per-iteration ``seconds_*`` of a run's ``metrics.csv``, their means and each phase's share of the total."""
    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no metrics.csv (not a training run directory?)")
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f)]
    if not rows:
        raise ValueError(f"{path}: no iterations logged yet")
    missing = [c for c in PHASES if c not in rows[0]]
    if missing:
        raise ValueError(f"{path}: missing columns {', '.join(missing)}")
    iterations = [{"iteration": int(r["iteration"]), **{c: round(float(r[c]), 3) for c in PHASES}} for r in rows]
    mean = {c: round(sum(it[c] for it in iterations) / len(iterations), 3) for c in PHASES}
    total = mean["seconds_total"]
    share = {c.removeprefix("seconds_"): round(mean[c] / total, 3) if total > 0 else None for c in PHASES[:-1]}
    return {"run_dir": str(run_dir), "iterations": iterations, "mean_seconds": mean, "share_of_total": share}


def tiny_training_phases() -> dict:
    from modbot.train.config import load_config
    from modbot.train.trainer import Trainer

    threads = torch.get_num_threads()
    with tempfile.TemporaryDirectory(prefix="modbot-bench-") as tmp:
        t0 = time.perf_counter()
        Trainer(load_config("smoke", {"iterations": 1}), Path(tmp) / "run", progress=False).run()
        wall = time.perf_counter() - t0
        out = read_phases(Path(tmp) / "run")
    torch.set_num_threads(threads)
    out["run_dir"] = None
    out["source"] = "tiny 1-iteration run of the 'smoke' preset (tiny networks: the phase split, not paper cost)"
    out["wall_seconds_with_initial_data"] = round(wall, 2)
    return out


def benchmark_learn(run_dir: str | Path | None = None, inference_calls: int = INFERENCE_CALLS,
                    inference_repeats: int = INFERENCE_REPEATS) -> dict:
    from modbot.train.config import load_config

    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    load_start = os.getloadavg()[0]
    t_start = time.perf_counter()
    paper = load_config("paper")
    try:
        inf = bench_inference(paper.policy.model_copy(update={"mirror": False}), calls=inference_calls,
                              repeats=inference_repeats, with_mirror=True)
        print(f"inference llllll, batch 1, 1 thread: fast {inf['fast_ms_per_step']:.3f} ms "
              f"(CPU {inf['fast_cpu_ms_per_step']:.3f}), plain {inf['plain_ms_per_step']:.3f} ms "
              f"(CPU {inf['plain_cpu_ms_per_step']:.3f}), x{inf['speedup_fast_vs_plain']:.2f}, "
              f"max |action diff| {inf['max_action_difference']:.1e}")
        mirror = bench_inference(paper.policy.model_copy(update={"mirror": True}), calls=inference_calls,
                                 repeats=inference_repeats)
        print(f"inference with policy.mirror (both halves in one batch): fast {mirror['fast_ms_per_step']:.3f} ms; "
              f"in the rounds of the plain policy {inf['mirror_fast_ms_per_step']:.3f} ms, "
              f"{inf['mirror_ratio_to_fast']:.2f}x its fast path")
        preset_key = "inference_mirror" if paper.policy.mirror else "inference"
        print(f"the paper preset's policy: {preset_key}")
        model = bench_model(paper.dynamics)
        for r in model:
            print(f"model.predict {r['design']} batch {r['batch']:>3}: {r['ms_per_predict']:.3f} ms, "
                  f"{r['imagined_steps_per_s']:.0f} imagined steps/s")
        opt = bench_policy_opt(paper)
        for r in opt:
            print(f"policy-optimisation step batch {r['batch']}, T {r['horizon']}: {r['seconds_per_step']:.3f} s "
                  f"({r['imagined_steps_per_s']:.0f} imagined steps/s)")
        phases = read_phases(Path(run_dir)) if run_dir is not None else tiny_training_phases()
        m = phases["mean_seconds"]
        print("MBRL iteration (mean): " + ", ".join(f"{c.removeprefix('seconds_')} {m[c]:.2f} s" for c in PHASES))
    finally:
        torch.set_num_threads(threads_before)
    return {
        "benchmark": "learn",
        "machine": {**bench_machine(), "torch_threads": 1,
                    "load_average_start": round(load_start, 2), "load_average_end": round(os.getloadavg()[0], 2)},
        "inference": inf,
        "inference_mirror": mirror,
        "inference_paper_preset": preset_key,
        "model_predict": model,
        "policy_optimisation": opt,
        "mbrl_iteration": phases,
        "seconds_benchmark": round(time.perf_counter() - t_start, 1),
        "goal": {"inference_ms_per_step_below": 1.0, "robot_control_budget_ms": 1000 / 12},
        "reference": {"policy_optimisation_step_batch_256_T20_H128_2_threads_s": [0.46, 0.55],
                      "one_thread_slower_than_two": [1.35, 1.6],
                      "earlier_implementation_inference_ms": 3.9},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", default=None, help="training run whose metrics.csv gives the phase times")
    p.add_argument("--out", default=None, help="JSON output (default: bench/results/learn.json)")
    args = p.parse_args(argv)
    from modbot.bench import run_benchmark

    return run_benchmark("learn", args.out, run_dir=args.run_dir)


if __name__ == "__main__":
    raise SystemExit(main())

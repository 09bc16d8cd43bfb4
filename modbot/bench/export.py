"""The exported policy's cost per control step on one thread, against the torch controller in the same run.

For the shipped checkpoint, on the hexapod and on lwllwl: ``modbot export`` to ONNX, then per control step
(standing states and 10 cm stairs heightmaps, float64 numpy in, as from the simulator or a robot's sensors):

- ``runtime``: ``modbot.runtime.OnnxPolicy.step`` (observation gather, latency, the graph, the hidden state
  carried, actions scaled to velocity targets) with onnxruntime on one thread;
- ``graph``: the graph alone, as the runtime runs it (``run_with_iobinding`` on arrays bound once), so what the
  runtime's own Python adds is the difference;
- ``torch``: the same policy through modbot's ``PolicyController`` fast path (float32, one torch thread), the
  baseline timed in the same rounds, interleaved, so load from other processes hits every path alike.

Wall time and this thread's CPU time (their difference is time lost to other processes), medians of rounds.
``modbot bench export`` or ``python -m modbot.bench.export [--out FILE]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch

from modbot import paths
from modbot.bench.learn import controller_step, inference_inputs, timed_rounds
from modbot.train.environment import bench_machine

CALLS = 2000
REPEATS = 5
DESIGNS = ("llllll", "lwllwl")
GOAL_MS = 0.2  # hexapod, one thread


def bench_design(checkpoint: Path, design: str, folder: Path, calls: int, repeats: int) -> dict:
    import onnxruntime

    from modbot.design.design import Design
    from modbot.export import export_policy
    from modbot.learn import ModularPolicy, PolicyController
    from modbot.runtime import OnnxPolicy
    from modbot.learn.policy_file import load_policy_file

    onnx_path = Path(export_policy(checkpoint, Design.from_string(design), folder / f"{design}.onnx")["output"])
    runtime = OnnxPolicy(str(onnx_path), threads=1)
    policy = ModularPolicy.from_checkpoint(load_policy_file(checkpoint)["policy"]).eval()
    torch_ctrl = PolicyController(policy, design)
    states, heightmaps = inference_inputs(design)
    session = runtime.session
    runtime.step(states[0], heightmaps[0])  # the bound arrays now hold a real reading
    binding = runtime._bindings[0]
    t = timed_rounds({"runtime": controller_step(runtime.step, states, heightmaps),
                      "graph": lambda: session.run_with_iobinding(binding),
                      "torch": controller_step(torch_ctrl, states, heightmaps)}, calls, repeats)
    r, g, b = t["runtime"], t["graph"], t["torch"]
    return {"design": design, "onnx_bytes": onnx_path.stat().st_size, "onnxruntime": onnxruntime.__version__,
            "dtype": runtime.metadata["modbot.observation_layout"]["dtype"],
            "runtime_ms_per_step": round(r["wall_ms"], 4), "runtime_cpu_ms_per_step": round(r["cpu_ms"], 4),
            "graph_ms_per_step": round(g["wall_ms"], 4), "graph_cpu_ms_per_step": round(g["cpu_ms"], 4),
            "torch_fast_ms_per_step": round(b["wall_ms"], 4), "torch_fast_cpu_ms_per_step": round(b["cpu_ms"], 4),
            "runtime_to_torch_fast": round(r["wall_ms"] / b["wall_ms"], 3),
            "runtime_to_torch_fast_cpu": round(r["cpu_ms"] / b["cpu_ms"], 3),
            "runtime_ms_rounds": r["wall_ms_rounds"], "torch_fast_ms_rounds": b["wall_ms_rounds"]}


def benchmark_export(checkpoint: str | Path | None = None, calls: int = CALLS, repeats: int = REPEATS) -> dict:
    checkpoint = Path(checkpoint) if checkpoint else paths.shipped_policy()
    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    load_start, t_start = os.getloadavg()[0], time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            rows = [bench_design(checkpoint, d, Path(tmp), calls, repeats) for d in DESIGNS]
    finally:
        torch.set_num_threads(threads_before)
    for r in rows:
        print(f"{r['design']}: runtime {r['runtime_ms_per_step']:.3f} ms/step (CPU {r['runtime_cpu_ms_per_step']:.3f}),"
              f" graph alone {r['graph_ms_per_step']:.3f} ms, torch fast path {r['torch_fast_ms_per_step']:.3f} ms "
              f"(runtime/torch {r['runtime_to_torch_fast']:.2f}x)")
    hexapod = rows[0]
    return {
        "benchmark": "export",
        "machine": {**bench_machine(), "threads": 1, "load_average_start": round(load_start, 2),
                    "load_average_end": round(os.getloadavg()[0], 2)},
        "checkpoint": checkpoint.name,
        "calls_per_repeat": calls, "repeats": repeats,
        "designs": rows,
        "goal": {"hexapod_runtime_ms_per_step_below": GOAL_MS,
                 "met_wall": hexapod["runtime_ms_per_step"] <= GOAL_MS,
                 "met_cpu": hexapod["runtime_cpu_ms_per_step"] <= GOAL_MS},
        "seconds_benchmark": round(time.perf_counter() - t_start, 1),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None, help="JSON output (default: bench/results/export.json)")
    args = p.parse_args(argv)
    from modbot.bench import run_benchmark

    return run_benchmark("export", args.out)


if __name__ == "__main__":
    raise SystemExit(main())

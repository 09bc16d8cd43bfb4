"""Benchmarks: each prints its figures and saves them as JSON, as ratios against a baseline run beside it."""

from __future__ import annotations

import json
from pathlib import Path

from modbot import files, paths


def run_benchmark(what: str, out: str | None = None, **options) -> int:
    """``options`` go to the benchmark (``learn``: ``run_dir``; ``gaits``: ``episodes``, ``steps``, ``sample``;
    ``collect``: ``quick``)."""
    if what == "collect":
        from modbot.bench.collect import benchmark_collect as bench
    elif what == "sim":
        from modbot.bench.sim import benchmark_sim as bench
    elif what == "learn":
        from modbot.bench.learn import benchmark_learn as bench
    elif what == "gaits":
        from modbot.bench.gaits import benchmark_gaits as bench
    elif what == "sweep":
        from modbot.bench.sweep import benchmark_sweep as bench
    elif what == "export":
        from modbot.bench.export import benchmark_export as bench
    else:
        raise ValueError(f"benchmark {what!r}: unknown; available: sim, learn, gaits, collect, sweep, export")
    figures = bench(**options)
    path = Path(out) if out else paths.home() / "bench" / "results" / f"{what}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(path, json.dumps(figures, indent=2) + "\n")
    # Per-design rows go to the file only: hundreds of them would bury the summary.
    print(json.dumps({k: v for k, v in figures.items() if k != "per_design"}, indent=2))
    print(f"wrote {path}")
    return 0

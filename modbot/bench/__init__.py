"""Benchmarks: each prints its figures and saves them as JSON, as ratios against a baseline run beside it."""

from __future__ import annotations

import json
from pathlib import Path

from modbot import paths


def run_benchmark(what: str, out: str | None = None, **options) -> int:
    """``options`` go to the benchmark (``learn``: ``run_dir``)."""
    if what == "sim":
        from modbot.bench.sim import benchmark_sim as bench
    elif what == "learn":
        from modbot.bench.learn import benchmark_learn as bench
    elif what == "export":
        from modbot.bench.export import benchmark_export as bench
    else:
        raise ValueError(f"benchmark {what!r}: unknown; available: sim, learn, export")
    figures = bench(**options)
    path = Path(out) if out else paths.home() / "bench" / "results" / f"{what}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    print(f"wrote {path}")
    return 0

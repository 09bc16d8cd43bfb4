"""Where each trial's curriculum stopped rising, from a sweep's per-iteration figures.

    python results/broad/curriculum_stalls.py results/broad/sweeps/wide-vs-paper

Reads every finished trial's ``metrics.csv`` (trials in the sweep's order: seed by seed, arm by arm) and prints, per
trial: the highest curriculum level the run reached, the iteration it first got there, how many iterations it spent
there to the end of the run, and the iteration check's distance at that level (median and best over those
iterations; the check runs the policy on the designs of the iteration at the current level). A trial still running
(no ``table1.json``) is left out.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from modbot.sweep.spec import trial_dir
from modbot.sweep.trial import TABLE


def stall(metrics: Path) -> dict:
    """The highest level of one run and what the run did there."""
    rows = list(csv.DictReader(metrics.open()))
    if not rows:
        raise ValueError(f"{metrics}: no iterations")
    heights = [float(r["curriculum_height_cm"]) for r in rows]
    top = max(heights)
    at_top = [r for r, h in zip(rows, heights) if h == top]
    distances = [float(r["eval_distance"]) for r in at_top]
    return {"highest_cm": top, "first_iteration": int(at_top[0]["iteration"]), "iterations": len(at_top),
            "median_m": float(np.median(distances)), "best_m": max(distances)}


def trials(sweep: Path) -> list[Path]:
    """The sweep's finished trial folders, in the order it runs them."""
    spec = json.loads((sweep / "sweep.json").read_text())
    folders = [trial_dir(sweep, arm["name"], seed) for seed in spec["seeds"] for arm in spec["arms"]]
    return [folder for folder in folders if (folder / TABLE).is_file()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a sweep's output folder (holding sweep.json and trials/)")
    args = parser.parse_args(argv)
    if not (args.sweep / "sweep.json").is_file():
        print(f"curriculum_stalls: {args.sweep} is not a sweep folder (no sweep.json)", file=sys.stderr)
        return 2
    print("| trial | highest level (cm) | first reached at iteration | iterations spent there "
          "| check distance there: median / best (m) |")
    print("|---|---|---|---|---|")
    for folder in trials(args.sweep):
        s = stall(folder / "metrics.csv")
        print(f"| {folder.name} | {s['highest_cm']:g} | {s['first_iteration']} | {s['iterations']} "
              f"| {s['median_m']:.2f} / {s['best_m']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

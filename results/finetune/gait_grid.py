"""How far the baseline gait's family goes on one design: a grid of its settings on stairs at 10 and 2 cm.

    python results/finetune/gait_grid.py lnllnl --out results/finetune/gait-grid-lnllnl.json
    python results/finetune/gait_grid.py --from results/finetune/gait-grid-lnllnl.json

Every setting of foot lift × duty × stance depth × speed (the grid below, 54 gaits) and the baseline run the same
episodes: 4 perturbed starts × 200 steps per height, each on its own training draw of the terrain (none an
evaluation draws). A demonstrator the fine-tune could pick is one of these gaits, so the best 10 cm distance here
is about what imitation can reach on the design. ``--from`` prints the table of a kept file: the baseline and the
five settings that go furthest at 10 cm, with their ratio to the baseline.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

GRID = {"lift": (0.08, 0.12, 0.16), "duty": (0.5, 0.65, 0.8), "stance_depth": (0.0, 0.02, 0.04), "speed": (0.2, 0.3)}
HEIGHTS = (10.0, 2.0)
EPISODES = 4


def gaits() -> list[str]:
    keys = list(GRID)
    return ["tripod"] + ["tripod:" + ",".join(f"{k}={v}" for k, v in zip(keys, values))
                         for values in itertools.product(*GRID.values())]


def measure(design: str, workers: int) -> dict:
    from modbot.control.parallel import EpisodeJob, run_jobs
    from modbot.terrain.draws import draw_seed

    specs = gaits()
    jobs = [EpisodeJob(design=design, terrain="stairs", height_cm=h, controller=spec, seed=k,
                       terrain_seed=draw_seed("train", 99, k)) for spec in specs for h in HEIGHTS
            for k in range(EPISODES)]
    runs = run_jobs(jobs, workers=workers, progress=True, desc=f"gait grid {design}")
    rows = []
    for spec in specs:
        row = {"gait": spec}
        for h in HEIGHTS:
            row[f"mean_{h:g}cm"] = float(np.mean([t.distance for j, t in zip(jobs, runs)
                                                  if j.controller == spec and j.height_cm == h]))
        rows.append(row)
    return {"design": design, "terrain": "stairs", "episodes": EPISODES, "grid": {k: list(v) for k, v in GRID.items()},
            "rows": rows}


def table(data: dict) -> str:
    rows = data["rows"]
    base = next(r for r in rows if r["gait"] == "tripod")
    best = sorted((r for r in rows if r["gait"] != "tripod"), key=lambda r: -r["mean_10cm"])[:5]
    lines = [f"| {data['design']}: gait | 10 cm (m) | 10 cm ÷ baseline | 2 cm (m) |", "|---|---|---|---|"]
    for r in [base, *best]:
        lines.append(f"| `{r['gait']}` | {r['mean_10cm']:.2f} | {r['mean_10cm'] / base['mean_10cm']:.2f}× | "
                     f"{r['mean_2cm']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("design", nargs="?")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--from", dest="kept", type=Path, help="print the table of a kept file")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    try:
        if args.kept:
            data = json.loads(args.kept.read_text())
        elif args.design:
            data = measure(args.design, args.workers)
            if args.out:
                args.out.write_text(json.dumps(data, indent=1))
        else:
            parser.error("give a design or --from FILE")
        print(table(data))
    except (OSError, ValueError, KeyError, StopIteration) as err:
        print(f"gait_grid: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

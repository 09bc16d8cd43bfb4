"""Table 1 of each recipe over its seeds, with the shipped seed and the tripod, from a sweep's files.

    python results/table1_recipes.py results/broad/sweeps/wide-vs-paper [--shipped-seed 2]

Reads every finished trial's ``table1.json`` and the sweep's ``baseline.json`` (the tripod on the same starts and
terrain draws) and prints, per row of Table 1 and of each extra design group (``fourleg-unseen``): each arm's mean
± sd over its seeds (n), the shipped seed's figure, the tripod's and the ratio of each arm's mean to it, then
the rows' mean. The shipped files are the ``--shipped-seed`` trial of each arm (docs/broad-training.md says why).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from modbot.sweep.figures import row_key
from modbot.sweep.spec import trial_dir
from modbot.sweep.trial import TABLE

PAPER_RATIO = {  # the paper's Table 1: policy ÷ tripod per row (its means over three trained policies)
    "seen designs, seen terrains, 2 cm": 1.11, "seen designs, seen terrains, 10 cm": 2.13,
    "unseen designs, seen terrains, 2 cm": 1.19, "unseen designs, seen terrains, 10 cm": 1.20,
    "seen designs, unseen terrains, 2 cm": 1.08, "seen designs, unseen terrains, 10 cm": 1.68,
    "unseen designs, unseen terrains, 2 cm": 1.18, "unseen designs, unseen terrains, 10 cm": 1.17,
}
MEAN_ROW = "Table 1 mean (its eight rows)"
PAPER_MEAN_RATIO = 5.74 / 4.61  # the paper's eight rows: policy 5.74 m, tripod 4.61 m


def baseline_rows(sweep: Path, rows: dict[str, dict]) -> dict[str, float]:
    """The tripod's mean distance per row: the mean over the row's design × terrain cells of their episodes."""
    cells = json.loads((sweep / "baseline.json").read_text())["cells"]
    by_cell = {(c["design"], c["terrain"], c["height_cm"]): float(np.mean(c["distances"])) for c in cells}
    return {name: float(np.mean([by_cell[(d, t, r["height_cm"])] for d in r["design_names"]
                                 for t in r["terrain_names"]])) for name, r in rows.items()}


def collect(sweep: Path) -> tuple[dict[str, dict[int, dict[str, float]]], dict[str, dict]]:
    """({arm: {seed: {row: distance}}}, {row: one trial's row record (designs and terrains)})."""
    trials = json.loads((sweep / "sweep.json").read_text())
    figures: dict[str, dict[int, dict[str, float]]] = defaultdict(dict)
    rows: dict[str, dict] = {}
    for arm in trials["arms"]:
        for seed in trials["seeds"]:
            path = trial_dir(sweep, arm["name"], seed) / TABLE
            if not path.exists():
                continue
            table = json.loads(path.read_text())
            got = {}
            for r in [*table["table"], *table.get("extra", [])]:
                name = row_key(r)
                rows.setdefault(name, r)
                got[name] = float(r["controller"])
            figures[arm["name"]][seed] = got
    return dict(figures), rows


def markdown(sweep: Path, shipped_seed: int) -> str:
    figures, rows = collect(sweep)
    tripod = baseline_rows(sweep, rows)
    arms = list(figures)
    table1 = [name for name in rows if name in PAPER_RATIO]
    head = ["row"]
    for arm in arms:
        head += [f"`{arm}` mean ± sd (n={len(figures[arm])})", f"`{arm}-s{shipped_seed}`"]
    head += ["tripod", *[f"`{arm}` ÷ tripod" for arm in arms], "paper: policy ÷ tripod"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def line(name: str, values: dict[str, list[float]], shipped: dict[str, float | None], base: float) -> str:
        cells = [name]
        for arm in arms:
            v = values[arm]
            sd = f" ± {np.std(v, ddof=1):.2f}" if len(v) > 1 else ""
            cells += [f"{np.mean(v):.2f}{sd}", "–" if shipped[arm] is None else f"{shipped[arm]:.2f}"]
        cells += [f"{base:.2f}", *[f"{np.mean(values[arm]) / base:.2f}×" for arm in arms],
                  f"{PAPER_RATIO[name]:.2f}×" if name in PAPER_RATIO else
                  f"{PAPER_MEAN_RATIO:.2f}×" if name == MEAN_ROW else "–"]
        return "| " + " | ".join(cells) + " |"

    for name in rows:
        values = {arm: [f[name] for f in figures[arm].values()] for arm in arms}
        shipped = {arm: figures[arm].get(shipped_seed, {}).get(name) for arm in arms}
        lines.append(line(name, values, shipped, tripod[name]))
    means = {arm: [float(np.mean([f[n] for n in table1])) for f in figures[arm].values()] for arm in arms}
    shipped = {arm: (float(np.mean([figures[arm][shipped_seed][n] for n in table1]))
                     if shipped_seed in figures[arm] else None) for arm in arms}
    base = float(np.mean([tripod[n] for n in table1]))
    lines.append(line(MEAN_ROW, means, shipped, base))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--shipped-seed", type=int, default=2)
    args = parser.parse_args()
    print(markdown(args.sweep, args.shipped_seed))


if __name__ == "__main__":
    main()

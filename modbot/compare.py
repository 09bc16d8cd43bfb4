"""The paper's Table 1: a controller against the hand-made baseline on seen and unseen designs and terrains.

Both controllers run the evaluation protocol (``modbot.evaluate``: perturbed starts, N control steps, distance
forward) on every design of both groups × every terrain × every height; the cells are then averaged per group:
seen designs on seen terrains, unseen designs on seen terrains, seen designs on unseen terrains, unseen on unseen.
The baseline's cells may instead come from an earlier comparison's JSON run under the same protocol
(``baseline_from``): the hand-made baseline is deterministic given the seed, and it is half the work.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from modbot.design.design import Design
from modbot.control.ray_pool import RayPool
from modbot.evaluate import breadth, evaluate, format_breadth, refuse_designs_that_cannot_walk


def compare(controller: str, baseline: str, seen_designs: Sequence[Design], unseen_designs: Sequence[Design],
            seen_terrains: Sequence[str], unseen_terrains: Sequence[str], heights_cm: Sequence[float],
            episodes: int = 10, steps: int = 200, seed: int = 0, workers: int | None = None,
            progress: bool = True, baseline_from: str | Path | None = None, ray: str | None = None, pool=None,
            terrain_draw: str = "fixed") -> dict:
    """-> ``{"cells": [evaluate rows of both controllers], "table": [one row per group × height], "breadth":
    [per design group × terrain × height, the share of designs where the controller goes at least as far as the
    baseline]}``. With ``ray`` (a cluster address, or ``"local"``) the episodes run in Ray actors, kept for both
    controllers; ``pool`` is a ``WorkerPool`` / ``RayPool`` of the caller's to run them in instead.
    ``terrain_draw``: ``fixed`` (the paper's protocol, Table 1 as shipped) or ``episode`` (each episode its own
    evaluation draw, see ``modbot.evaluate``)."""
    seen_names = {d.to_string() for d in seen_designs}
    designs = list(seen_designs) + [d for d in unseen_designs if d.to_string() not in seen_names]
    terrains = list(seen_terrains) + [t for t in unseen_terrains if t not in seen_terrains]
    if "tripod" in (controller, baseline) and baseline_from is None:
        refuse_designs_that_cannot_walk(designs)  # before either controller's episodes are spent
    # an unusable baseline file fails before the controller's episodes are spent
    earlier = (None if baseline_from is None else
               earlier_baseline_cells(baseline_from, baseline, designs, terrains, heights_cm, episodes, steps, seed,
                                     terrain_draw))
    own_pool = RayPool(ray, workers) if pool is None and ray is not None else None
    pool = pool or own_pool
    try:
        def run(name: str) -> list[dict]:
            return evaluate(name, designs, terrains, list(heights_cm), episodes=episodes, steps=steps, seed=seed,
                            workers=workers, progress=progress, pool=pool, terrain_draw=terrain_draw)

        cells = run(controller) + (earlier if earlier is not None else run(baseline))
    finally:
        if own_pool is not None:
            own_pool.close()
    return {"controller": controller, "baseline": baseline, "episodes": episodes, "steps": steps, "seed": seed,
            "terrain_draw": terrain_draw,
            "cells": cells, "table": table_rows(cells, controller, baseline, seen_designs, unseen_designs,
                                                seen_terrains, unseen_terrains, heights_cm),
            "breadth": group_breadth(cells, controller, baseline, {"seen": seen_designs, "unseen": unseen_designs})}


def group_breadth(cells: list[dict], controller: str, baseline: str, groups: dict[str, Sequence[Design]]) -> list[dict]:
    """``evaluate.breadth`` over each named design group's cells, each figure labelled with its group."""
    out = []
    for name, group in groups.items():
        names = {d.to_string() for d in group}
        picked = [c for c in cells if c["design"] in names]
        out += [{"group": name, **b} for b in breadth(picked, controller, baseline)]
    return out


def table_rows(cells: list[dict], controller: str, baseline: str, seen_designs: Sequence[Design],
               unseen_designs: Sequence[Design], seen_terrains: Sequence[str], unseen_terrains: Sequence[str],
               heights_cm: Sequence[float]) -> list[dict]:
    """The cells averaged per design group × terrain group × height (Table 1's rows)."""
    groups = [("seen", seen_designs, "seen", seen_terrains), ("unseen", unseen_designs, "seen", seen_terrains),
              ("seen", seen_designs, "unseen", unseen_terrains),
              ("unseen", unseen_designs, "unseen", unseen_terrains)]
    table = []
    for design_kind, group_designs, terrain_kind, group_terrains in groups:
        names = {d.to_string() for d in group_designs}
        if not names or not group_terrains:
            continue
        for h in heights_cm:
            row = {"designs": design_kind, "terrains": terrain_kind,
                   "design_names": sorted(names), "terrain_names": list(group_terrains), "height_cm": h}
            for key, name in (("controller", controller), ("baseline", baseline)):
                picked = [c for c in cells if c["controller"] == name and c["design"] in names
                          and c["terrain"] in group_terrains and c["height_cm"] == h]
                distances = [x for c in picked for x in c["distances"]]
                row[key] = float(np.mean(distances))
                row[f"{key}_std"] = float(np.std(distances))
                row[f"{key}_flipped"] = int(sum(c["flipped"] for c in picked))
                passed = [x for c in picked for x in c.get("passed", [])]  # absent from files before it was counted
                row[f"{key}_passed"] = float(np.mean(passed)) if len(passed) == len(distances) else None
                yaws = [c.get("end_abs_yaw") for c in picked]  # absent from files written before it was measured
                row[f"{key}_end_abs_yaw"] = None if None in yaws else float(np.mean(yaws))
            row["ratio"] = row["controller"] / row["baseline"] if row["baseline"] > 0 else float("nan")
            table.append(row)
    return table


def earlier_baseline_cells(path: str | Path, baseline: str, designs: Sequence[Design], terrains: Sequence[str],
                           heights_cm: Sequence[float], episodes: int, steps: int, seed: int,
                           terrain_draw: str = "fixed") -> list[dict]:
    """The baseline's cells from an earlier :func:`compare` JSON; a clear error when its protocol differs or a
    design × terrain × height this comparison needs is missing."""
    earlier = json.loads(Path(path).read_text())
    earlier.setdefault("terrain_draw", "fixed")  # files written before draws existed ran the fixed protocol
    for key, wanted in (("baseline", baseline), ("episodes", episodes), ("steps", steps), ("seed", seed),
                        ("terrain_draw", terrain_draw)):
        if earlier.get(key) != wanted:
            raise ValueError(f"--baseline-from {path}: its {key} is {earlier.get(key)!r}, this comparison's is "
                             f"{wanted!r}; rerun without --baseline-from or match the protocol")
    by_cell = {(c["design"], c["terrain"], float(c["height_cm"])): c for c in earlier["cells"]
               if c["controller"] == baseline}
    picked = []
    for d in designs:
        for t in terrains:
            for h in heights_cm:
                cell = by_cell.get((d.to_string(), t, float(h)))
                if cell is None:
                    raise ValueError(f"--baseline-from {path}: no {baseline} cell for design {d.to_string()}, "
                                     f"terrain {t}, {h:g} cm; it has {len(by_cell)} cells")
                picked.append(cell)
    return picked


def format_markdown(result: dict) -> str:
    """The table as Markdown: one line per group × height, distances in metres (mean ± std over episodes) and
    the mean heading error at the end of the episodes."""
    ctl, base = Path(result["controller"]).name, Path(result["baseline"]).name
    lines = [f"| designs | terrains | height | {ctl} (m) | {base} (m) | ratio | features passed {ctl} / {base} | "
             f"end \\|yaw\\| {ctl} / {base} (rad) |",
             "|---|---|---|---|---|---|---|---|"]

    def yaw(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    for r in result["table"]:
        lines.append(f"| {r['designs']} ({', '.join(r['design_names'])}) | {r['terrains']} "
                     f"({', '.join(Path(t).stem for t in r['terrain_names'])}) | {r['height_cm']:g} cm | "
                     f"{r['controller']:.2f} ± {r['controller_std']:.2f} | {r['baseline']:.2f} ± "
                     f"{r['baseline_std']:.2f} | {r['ratio']:.2f}× | {yaw(r.get('controller_passed'))} / "
                     f"{yaw(r.get('baseline_passed'))} | {yaw(r.get('controller_end_abs_yaw'))} / "
                     f"{yaw(r.get('baseline_end_abs_yaw'))} |")
    return "\n".join(lines)


def format_notes(result: dict) -> str:
    """What goes under the table: which terrain instances the episodes ran on, and the breadth figures."""
    fixed = result.get("terrain_draw", "fixed") == "fixed"
    lines = [f"Terrain: one instance per row (seed {result.get('seed')}, the paper's protocol)." if fixed
             else "Terrain: each episode its own evaluation draw (terrain_draw episode)."]
    if result.get("breadth"):
        lines.append(format_breadth([{**b, "terrain": f"{b['group']} designs, {Path(b['terrain']).stem}"}
                                     for b in result["breadth"]]))
    return "\n".join(lines)

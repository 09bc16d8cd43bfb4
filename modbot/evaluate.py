"""The paper's evaluation protocol: perturbed starts, a fixed number of control steps, distance travelled forward,
and how many features (risers, blocks) each episode got past.

Terrain draws (``terrain_draw``): ``fixed``, the paper's protocol and Table 1's, lays every episode of a row on
the one instance of ``seed`` (``make_terrain(terrain, height, seed)``), reproducible as shipped; ``episode`` gives
episode k its own instance, ``draw_seed("eval", seed, k)`` from the evaluation block of ``modbot.terrain.draws``,
which no training, validation or selection ever draws from. Episode k's instance is the same for every design and
controller, so a policy and its baseline are paired on the same terrain.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modbot import files
from modbot.design.design import Design
from modbot.design.gait_plan import plan_gait
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.control.ray_pool import RayPool
from modbot.terrain import make_terrain
from modbot.terrain.draws import draw_seed

TERRAIN_DRAWS = ("fixed", "episode")


def evaluate(controller: str, designs: list[Design], terrains: list[str], heights_cm: list[float],
             episodes: int = 10, steps: int = 200, seed: int = 0, workers: int | None = None,
             progress: bool = True, ray: str | None = None, pool=None, blind: bool = False,
             terrain_draw: str = "fixed") -> list[dict]:
    """One row per design × terrain × height: the distance of each episode, their mean and std (m), the features
    each episode got past (``Terrain.features_passed``: risers of stairs, blocks of curbs, steps of staggered) and
    their mean, the terrain seed of each episode, and the mean heading error at the end (rad; how far the robot
    has turned away from +x, where a policy loses distance).

    The episodes run in a process pool of ``workers``, or with ``ray`` (a cluster address, or ``"local"``) in Ray
    actors, or in ``pool`` (a ``WorkerPool`` / ``RayPool`` the caller keeps for several evaluations): the same
    rows either way. ``blind``: the controller sees level ground instead of the terrain (``modbot.sim.blindfold``)."""
    if terrain_draw not in TERRAIN_DRAWS:
        raise ValueError(f"terrain draw {terrain_draw!r}: allowed: {', '.join(TERRAIN_DRAWS)}")
    if controller == "tripod" or controller.startswith("tripod:"):
        refuse_designs_that_cannot_walk(designs)
    cells = [(d, t, h) for h in heights_cm for t in terrains for d in designs]
    terrain_seeds = episode_terrain_seeds(seed, episodes, terrain_draw)
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=h, controller=controller,
                       seed=seed * 1000 + k, steps=steps, terrain_seed=terrain_seeds[k], blind=blind)
            for d, t, h in cells for k in range(episodes)]
    desc = f"eval {Path(controller).name}" + (" blind" if blind else "")
    if pool is not None:
        trajectories = pool.run(jobs, progress, desc)
    elif ray is not None:
        with RayPool(ray, workers) as ray_pool:
            trajectories = ray_pool.run(jobs, progress, desc)
    else:
        trajectories = run_jobs(jobs, workers=workers, progress=progress, desc=desc)
    instances = {}
    rows = []
    for i, (d, t, h) in enumerate(cells):
        runs = trajectories[i * episodes:(i + 1) * episodes]
        distances = [round(r.distance, 4) for r in runs]
        passed = []
        for k, r in enumerate(runs):
            key = (t, h, terrain_seeds[k])
            if key not in instances:
                instances[key] = make_terrain(t, h, terrain_seeds[k])
            passed.append(instances[key].features_passed(float(r.states[0, 0]), float(r.states[-1, 0])))
        rows.append({"design": d.to_string(), "terrain": t, "height_cm": h, "controller": controller,
                     "blind": blind, "episodes": episodes, "steps": steps, "seed": seed,
                     "terrain_draw": terrain_draw, "terrain_seeds": list(terrain_seeds), "distances": distances,
                     "mean": float(np.mean(distances)), "std": float(np.std(distances)),
                     "passed": passed, "passed_mean": float(np.mean(passed)),
                     "flipped": int(sum(r.flipped for r in runs)),
                     "end_abs_yaw": round(float(np.mean([r.heading_error for r in runs])), 4)})
    return rows


def episode_terrain_seeds(seed: int, episodes: int, terrain_draw: str = "fixed") -> list[int]:
    """The terrain seed of each episode: ``seed`` for all (``fixed``) or each its own evaluation draw."""
    if terrain_draw == "fixed":
        return [seed] * episodes
    return [draw_seed("eval", seed, k) for k in range(episodes)]


def breadth(rows: list[dict], controller: str, baseline: str) -> list[dict]:
    """Zero-shot breadth: per terrain × height, the share of the designs (those both controllers ran) on which
    ``controller``'s mean distance is at least ``baseline``'s, with the designs ahead and behind."""
    by = {(r["controller"], r["design"], r["terrain"], float(r["height_cm"])): r for r in rows}
    out = []
    for terrain, height in dict.fromkeys((r["terrain"], float(r["height_cm"])) for r in rows):
        designs = [r["design"] for r in rows if r["controller"] == controller and r["terrain"] == terrain
                   and float(r["height_cm"]) == height and (baseline, r["design"], terrain, height) in by]
        if not designs:
            continue
        ahead = [d for d in designs if by[(controller, d, terrain, height)]["mean"]
                 >= by[(baseline, d, terrain, height)]["mean"]]
        out.append({"terrain": terrain, "height_cm": height, "controller": controller, "baseline": baseline,
                    "designs": len(designs), "ahead": len(ahead), "share": len(ahead) / len(designs),
                    "designs_ahead": ahead, "designs_behind": [d for d in designs if d not in ahead]})
    return out


def format_breadth(figures: list[dict]) -> str:
    """The breadth figures as lines: ``stairs 10 cm: policy ahead of tripod on 9 of 12 designs (75 %)``."""
    lines = []
    for b in figures:
        lines.append(f"breadth {Path(b['terrain']).stem} {b['height_cm']:g} cm: {Path(b['controller']).name} at "
                     f"least as far as {Path(b['baseline']).name} on {b['ahead']} of {b['designs']} designs "
                     f"({b['share']:.0%})" + (f"; behind on {' '.join(b['designs_behind'])}"
                                              if b["designs_behind"] else ""))
    return "\n".join(lines)


def refuse_designs_that_cannot_walk(designs: list[Design]) -> None:
    """The baseline would only stand still on them: say so before any episode runs."""
    for design in designs:
        plan = plan_gait(design)
        if not plan.walks:
            raise ValueError(f"design {design.to_string()}: the tripod baseline cannot walk it: {plan.reason} "
                             f"(see `modbot designs --check {design.to_string()}`)")


def format_table(rows: list[dict]) -> str:
    header = (f"{'design':<10} {'terrain':<12} {'height':>7} {'controller':<22} {'distance (m)':>16} "
              f"{'passed':>7} {'flipped':>8} {'|yaw| end':>10}")
    lines = [header, "-" * len(header)]
    for r in rows:
        name = Path(r["controller"]).name
        name += " (blind)" if r.get("blind") else ""
        lines.append(f"{r['design']:<10} {Path(r['terrain']).stem:<12} {r['height_cm']:>5g}cm {name:<22} "
                     f"{r['mean']:>8.2f} ± {r['std']:<5.2f} {r.get('passed_mean', float('nan')):>7.1f} "
                     f"{r['flipped']:>8d} {r['end_abs_yaw']:>10.2f}")
    return "\n".join(lines)


def write_json(data: list | dict, path: str | Path) -> None:
    """Evaluation rows, reports and tables as indented JSON (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(path, json.dumps(data, indent=2) + "\n")

"""The paper's evaluation protocol: perturbed starts, a fixed number of control steps, distance travelled forward."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modbot import files
from modbot.design.design import Design
from modbot.design.gait_plan import plan_gait
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.control.ray_pool import RayPool


def evaluate(controller: str, designs: list[Design], terrains: list[str], heights_cm: list[float],
             episodes: int = 10, steps: int = 200, seed: int = 0, workers: int | None = None,
             progress: bool = True, ray: str | None = None, pool=None, blind: bool = False) -> list[dict]:
    """One row per design × terrain × height: the distance of each episode, their mean and std (m), and the mean
    heading error at the end (rad; how far the robot has turned away from +x, where a policy loses distance).

    The episodes run in a process pool of ``workers``, or with ``ray`` (a cluster address, or ``"local"``) in Ray
    actors, or in ``pool`` (a ``WorkerPool`` / ``RayPool`` the caller keeps for several evaluations): the same
    rows either way. ``blind``: the controller sees level ground instead of the terrain (``modbot.sim.blindfold``)."""
    if controller == "tripod" or controller.startswith("tripod:"):
        refuse_designs_that_cannot_walk(designs)
    cells = [(d, t, h) for h in heights_cm for t in terrains for d in designs]
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=h, controller=controller,
                       seed=seed * 1000 + k, steps=steps, terrain_seed=seed, blind=blind)
            for d, t, h in cells for k in range(episodes)]
    desc = f"eval {Path(controller).name}" + (" blind" if blind else "")
    if pool is not None:
        trajectories = pool.run(jobs, progress, desc)
    elif ray is not None:
        with RayPool(ray, workers) as ray_pool:
            trajectories = ray_pool.run(jobs, progress, desc)
    else:
        trajectories = run_jobs(jobs, workers=workers, progress=progress, desc=desc)
    rows = []
    for i, (d, t, h) in enumerate(cells):
        runs = trajectories[i * episodes:(i + 1) * episodes]
        distances = [round(r.distance, 4) for r in runs]
        rows.append({"design": d.to_string(), "terrain": t, "height_cm": h, "controller": controller,
                     "blind": blind, "episodes": episodes, "steps": steps, "distances": distances,
                     "mean": float(np.mean(distances)), "std": float(np.std(distances)),
                     "flipped": int(sum(r.flipped for r in runs)),
                     "end_abs_yaw": round(float(np.mean([r.heading_error for r in runs])), 4)})
    return rows


def refuse_designs_that_cannot_walk(designs: list[Design]) -> None:
    """The baseline would only stand still on them: say so before any episode runs."""
    for design in designs:
        plan = plan_gait(design)
        if not plan.walks:
            raise ValueError(f"design {design.to_string()}: the tripod baseline cannot walk it: {plan.reason} "
                             f"(see `modbot designs --check {design.to_string()}`)")


def format_table(rows: list[dict]) -> str:
    header = (f"{'design':<10} {'terrain':<12} {'height':>7} {'controller':<22} {'distance (m)':>16} {'flipped':>8} "
              f"{'|yaw| end':>10}")
    lines = [header, "-" * len(header)]
    for r in rows:
        name = Path(r["controller"]).name
        name += " (blind)" if r.get("blind") else ""
        lines.append(f"{r['design']:<10} {Path(r['terrain']).stem:<12} {r['height_cm']:>5g}cm {name:<22} "
                     f"{r['mean']:>8.2f} ± {r['std']:<5.2f} {r['flipped']:>8d} {r['end_abs_yaw']:>10.2f}")
    return "\n".join(lines)


def write_json(data: list | dict, path: str | Path) -> None:
    """Evaluation rows, reports and tables as indented JSON (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(path, json.dumps(data, indent=2) + "\n")

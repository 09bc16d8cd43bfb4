"""The paper's evaluation protocol: perturbed starts, a fixed number of control steps, distance travelled forward."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modbot.design.design import Design
from modbot.control.parallel import EpisodeJob, run_jobs


def evaluate(controller: str, designs: list[Design], terrains: list[str], heights_cm: list[float],
             episodes: int = 10, steps: int = 200, seed: int = 0, workers: int | None = None,
             progress: bool = True) -> list[dict]:
    """One row per design × terrain × height: the distance of each episode, their mean and std (m), and the mean
    heading error at the end (rad; how far the robot has turned away from +x, where a policy loses distance)."""
    cells = [(d, t, h) for h in heights_cm for t in terrains for d in designs]
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=h, controller=controller,
                       seed=seed * 1000 + k, steps=steps, terrain_seed=seed)
            for d, t, h in cells for k in range(episodes)]
    trajectories = run_jobs(jobs, workers=workers, progress=progress, desc=f"eval {Path(controller).name}")
    rows = []
    for i, (d, t, h) in enumerate(cells):
        runs = trajectories[i * episodes:(i + 1) * episodes]
        distances = [round(r.distance, 4) for r in runs]
        rows.append({"design": d.to_string(), "terrain": t, "height_cm": h, "controller": controller,
                     "episodes": episodes, "steps": steps, "distances": distances,
                     "mean": float(np.mean(distances)), "std": float(np.std(distances)),
                     "flipped": int(sum(r.flipped for r in runs)),
                     "end_abs_yaw": round(float(np.mean([r.heading_error for r in runs])), 4)})
    return rows


def format_table(rows: list[dict]) -> str:
    header = (f"{'design':<10} {'terrain':<12} {'height':>7} {'controller':<22} {'distance (m)':>16} {'flipped':>8} "
              f"{'|yaw| end':>10}")
    lines = [header, "-" * len(header)]
    for r in rows:
        name = Path(r["controller"]).name
        lines.append(f"{r['design']:<10} {Path(r['terrain']).stem:<12} {r['height_cm']:>5g}cm {name:<22} "
                     f"{r['mean']:>8.2f} ± {r['std']:<5.2f} {r['flipped']:>8d} {r['end_abs_yaw']:>10.2f}")
    return "\n".join(lines)


def write_json(data: list | dict, path: str | Path) -> None:
    """Evaluation rows, reports and tables as indented JSON (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")

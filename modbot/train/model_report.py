"""How well a learned dynamics model predicts the simulator, per design, against the zero-change baseline.

Held-out trajectories are simulated fresh (never in the training data): the checkpoint's own policy and random
spline commands, on the given terrains. For each design it reports the mean absolute error of the model's
one-step prediction and of an open-loop H-step prediction (the model fed its own outputs, heightmaps sampled at
its predicted poses, as in policy optimisation), next to the error of predicting "no change" — a model worth
having beats that baseline by a wide margin.

It also reports the forward (+x) progress over each open-loop window, model against simulator, overall and over the
windows in which the simulated robot stalls (moves less than ``STALL_M``): a model that predicts progress where the
robot is stuck, e.g. at a riser taller than any in its data, hands the policy optimiser a gradient toward pushing on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from modbot.design.design import Design
from modbot.learn import ModularDynamics
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.learn.height_grid import TorchHeightGrid
from modbot.terrain import make_terrain
from modbot.learn.policy_file import load_policy_file

STALL_M = 0.02
"""A window of ``horizon`` steps in which the simulated body gains less than this in x (m) counts as stalled."""

GROUPS = {"body position": slice(0, 3), "body orientation": slice(3, 6), "body velocity": slice(6, 12)}


def _progress(pred: np.ndarray, truth: np.ndarray, start: np.ndarray) -> dict:
    """Mean forward progress (m) over the windows, model vs simulator, overall and where the simulator stalls."""
    model, simulator = pred[:, 0] - start[:, 0], truth[:, 0] - start[:, 0]
    stalled = simulator < STALL_M
    return {"model": float(model.mean()), "simulator": float(simulator.mean()),
            "stalled_windows": int(stalled.sum()), "windows": int(stalled.size),
            "model_when_stalled": float(model[stalled].mean()) if stalled.any() else None,
            "simulator_when_stalled": float(simulator[stalled].mean()) if stalled.any() else None}


def _errors(pred: np.ndarray, truth: np.ndarray, start: np.ndarray) -> dict:
    out = {}
    for name, sl in GROUPS.items():
        out[name] = (float(np.abs(pred[:, sl] - truth[:, sl]).mean()),
                     float(np.abs(start[:, sl] - truth[:, sl]).mean()))
    out["joints"] = (float(np.abs(pred[:, 12:] - truth[:, 12:]).mean()),
                     float(np.abs(start[:, 12:] - truth[:, 12:]).mean()))
    return out


@torch.no_grad()
def model_report(checkpoint: str | Path, designs: list[Design], terrains: list[str], height_cm: float,
                 episodes: int = 4, steps: int = 60, horizon: int = 10, seed: int = 0,
                 workers: int | None = None, model: ModularDynamics | None = None) -> list[dict]:
    """Report rows per design (see the module docstring). ``model`` tests another model on the same held-out
    episodes (default: the checkpoint's own), so two models can be compared on identical data."""
    data = load_policy_file(Path(checkpoint))
    model = (ModularDynamics.from_checkpoint(data["model"]) if model is None else model).eval()
    trained = set(data["designs"])
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=height_cm, controller=c, seed=seed * 1000 + k,
                       steps=steps, terrain_seed=seed)
            for d in designs for t in terrains for c in (str(checkpoint), "spline") for k in range(episodes)]
    runs = list(zip(jobs, run_jobs(jobs, workers=workers, desc="held-out data")))
    grids = {t: TorchHeightGrid(make_terrain(t, height_cm, seed).grid) for t in terrains}
    rows = []
    for design in designs:
        name = design.to_string()
        one_pred, one_true, one_start, h_pred, h_true, h_start = [], [], [], [], [], []
        for job, traj in runs:
            if job.design != name or traj.steps <= horizon:
                continue
            s = torch.as_tensor(traj.states, dtype=torch.float32)
            a = torch.as_tensor(traj.actions, dtype=torch.float32)
            hm = torch.as_tensor(traj.heightmaps)
            one_pred.append(model.predict(name, s[:-1], a, hm[:-1]).numpy())
            one_true.append(traj.states[1:])
            one_start.append(traj.states[:-1])
            starts = torch.arange(0, traj.steps - horizon, horizon)
            state = s[starts]
            for k in range(horizon):
                b = state
                heights = grids[job.terrain].sample(b[:, 0], b[:, 1], b[:, 5], b[:, 2])
                state = model.predict(name, state, a[starts + k], heights)
            h_pred.append(state.numpy())
            h_true.append(traj.states[(starts + horizon).numpy()])
            h_start.append(traj.states[starts.numpy()])
        one = _errors(np.concatenate(one_pred), np.concatenate(one_true), np.concatenate(one_start))
        h_pred, h_true, h_start = np.concatenate(h_pred), np.concatenate(h_true), np.concatenate(h_start)
        multi = _errors(h_pred, h_true, h_start)
        rows.append({"design": name, "seen_in_training": name in trained, "terrains": terrains,
                     "height_cm": height_cm, "horizon": horizon,
                     "one_step": {k: {"model": m, "zero_change": z} for k, (m, z) in one.items()},
                     f"{horizon}_step": {k: {"model": m, "zero_change": z} for k, (m, z) in multi.items()},
                     f"{horizon}_step_progress": _progress(h_pred, h_true, h_start)})
    return rows


def format_report(rows: list[dict]) -> str:
    lines = []
    for r in rows:
        seen = "seen" if r["seen_in_training"] else "unseen"
        lines.append(f"{r['design']} ({seen}), {'/'.join(r['terrains'])} at {r['height_cm']:g} cm — mean abs error, "
                     "model vs zero-change:")
        for key in ("one_step", f"{r['horizon']}_step"):
            parts = [f"{name} {v['model']:.4f} vs {v['zero_change']:.4f}" for name, v in r[key].items()]
            lines.append(f"  {key:>8}: " + "; ".join(parts))
        p = r[f"{r['horizon']}_step_progress"]
        line = f"  {r['horizon']}-step forward progress, model vs simulator: {p['model']:.3f} vs {p['simulator']:.3f} m"
        if p["stalled_windows"]:
            line += (f"; in the {p['stalled_windows']} of {p['windows']} windows where the robot stalls: "
                     f"{p['model_when_stalled']:.3f} vs {p['simulator_when_stalled']:.3f} m")
        lines.append(line)
    return "\n".join(lines)

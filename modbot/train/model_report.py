"""How well a learned dynamics model predicts the simulator, per design, against the zero-change baseline.

Held-out trajectories are simulated fresh (never in the training data): the checkpoint's own policy and random
spline commands, on the given terrains. For each design it reports the mean absolute error of the model's
one-step prediction and of an open-loop H-step prediction (the model fed its own outputs, heightmaps sampled at
its predicted poses, as in policy optimisation), next to the error of predicting "no change" — a model worth
having beats that baseline by a wide margin.

It also reports the forward (+x) progress over each open-loop window, model against simulator, overall and over the
windows in which the simulated robot stalls (moves less than ``STALL_M``): a model that predicts progress where the
robot is stuck, e.g. at a riser taller than any in its data, hands the policy optimiser a gradient toward pushing on.
Two more splits say whether the model knows a climb: the windows that start with a riser just ahead of the body
(the ground within ``AHEAD_M`` ahead rises by ``RISE_M`` or more), and the windows in which the simulated body
climbs (its height gains ``CLIMB_M`` or more), with the model's and the simulator's forward progress and height gain
in each. A model that has the tripod's climbs at the body's height gain can pay a policy for climbing; one that has
them flat cannot. The episodes are the checkpoint's policy and random spline commands unless ``controllers`` names
others (any ``modbot eval`` controller, e.g. ``tripod``); each controller's windows are also reported on their own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from modbot.design.design import Design
from modbot.learn import ModularDynamics
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.learn.height_grid import TorchHeightGrid
from modbot.terrain import Terrain, make_terrain
from modbot.learn.policy_file import load_policy_file

STALL_M = 0.02
"""A window of ``horizon`` steps in which the simulated body gains less than this in x (m) counts as stalled."""
AHEAD_M = 0.5
"""How far ahead of the body centre (m, along +x) a riser counts as in front of the robot: about a body length."""
RISE_M = 0.05
"""A window starts at a riser if the ground within ``AHEAD_M`` ahead stands this much (m) above the ground below
the body: half of Table 1's 10 cm risers."""
CLIMB_M = 0.05
"""A window in which the simulated body's height gains this much (m) or more is a climb."""

GROUPS = {"body position": slice(0, 3), "body orientation": slice(3, 6), "body velocity": slice(6, 12)}


def _mean(values: np.ndarray, where: np.ndarray) -> float | None:
    return float(values[where].mean()) if where.any() else None


def _progress(pred: np.ndarray, truth: np.ndarray, start: np.ndarray, at_riser: np.ndarray | None = None) -> dict:
    """Mean forward progress (m) over the windows, model vs simulator, overall and where the simulator stalls; the
    same and the body's height gain (m) in the windows that start at a riser (``at_riser``, one flag per window)
    and in those where the simulated body climbs."""
    model, simulator = pred[:, 0] - start[:, 0], truth[:, 0] - start[:, 0]
    model_up, simulator_up = pred[:, 2] - start[:, 2], truth[:, 2] - start[:, 2]
    stalled = simulator < STALL_M
    at_riser = np.zeros(len(start), bool) if at_riser is None else np.asarray(at_riser, bool)
    climbing = simulator_up >= CLIMB_M
    return {"model": float(model.mean()), "simulator": float(simulator.mean()),
            "stalled_windows": int(stalled.sum()), "windows": int(stalled.size),
            "model_when_stalled": _mean(model, stalled), "simulator_when_stalled": _mean(simulator, stalled),
            "riser_windows": int(at_riser.sum()),
            "model_at_riser": _mean(model, at_riser), "simulator_at_riser": _mean(simulator, at_riser),
            "model_rise_at_riser": _mean(model_up, at_riser), "simulator_rise_at_riser": _mean(simulator_up, at_riser),
            "climbing_windows": int(climbing.sum()),
            "model_when_climbing": _mean(model, climbing), "simulator_when_climbing": _mean(simulator, climbing),
            "model_rise_when_climbing": _mean(model_up, climbing),
            "simulator_rise_when_climbing": _mean(simulator_up, climbing)}


def riser_ahead(terrain: Terrain, start: np.ndarray) -> np.ndarray:
    """For each start state (rows of body x, y, ...): does the ground within ``AHEAD_M`` ahead stand ``RISE_M`` or
    more above the ground under the body centre?"""
    x, y = start[:, :1], start[:, 1:2]
    ahead = terrain.height_at(x + np.linspace(0.0, AHEAD_M, 11), np.broadcast_to(y, (len(start), 11)))
    return ahead.max(axis=1) - terrain.height_at(start[:, 0], start[:, 1]) >= RISE_M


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
                 workers: int | None = None, model: ModularDynamics | None = None,
                 controllers: list[str] | None = None) -> list[dict]:
    """Report rows per design (see the module docstring). ``model`` tests another model on the same held-out
    episodes (default: the checkpoint's own), so two models can be compared on identical data; ``controllers``
    (``modbot eval`` specs) drive the held-out episodes (default: the checkpoint's policy and spline commands)."""
    data = load_policy_file(Path(checkpoint))
    model = (ModularDynamics.from_checkpoint(data["model"]) if model is None else model).eval()
    trained = set(data["designs"])
    controllers = list(controllers or (str(checkpoint), "spline"))
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=height_cm, controller=c, seed=seed * 1000 + k,
                       steps=steps, terrain_seed=seed)
            for d in designs for t in terrains for c in controllers for k in range(episodes)]
    runs = list(zip(jobs, run_jobs(jobs, workers=workers, desc="held-out data")))
    worlds = {t: make_terrain(t, height_cm, seed) for t in terrains}
    grids = {t: TorchHeightGrid(w.grid) for t, w in worlds.items()}
    rows = []
    for design in designs:
        name = design.to_string()
        one_pred, one_true, one_start = [], [], []
        windows = {c: ([], [], [], []) for c in controllers}  # per controller: predicted, true, start, riser flags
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
            h_pred, h_true, h_start, h_riser = windows[job.controller]
            h_pred.append(state.numpy())
            h_true.append(traj.states[(starts + horizon).numpy()])
            h_start.append(traj.states[starts.numpy()])
            h_riser.append(riser_ahead(worlds[job.terrain], h_start[-1]))
        one = _errors(np.concatenate(one_pred), np.concatenate(one_true), np.concatenate(one_start))
        pooled = [np.concatenate([x for w in windows.values() for x in w[i]]) for i in range(4)]
        multi = _errors(*pooled[:3])
        rows.append({"design": name, "seen_in_training": name in trained, "terrains": terrains,
                     "height_cm": height_cm, "horizon": horizon, "controllers": controllers,
                     "one_step": {k: {"model": m, "zero_change": z} for k, (m, z) in one.items()},
                     f"{horizon}_step": {k: {"model": m, "zero_change": z} for k, (m, z) in multi.items()},
                     f"{horizon}_step_progress": _progress(*pooled),
                     f"{horizon}_step_progress_by_controller": {
                         _label(c, checkpoint): _progress(*[np.concatenate(x) for x in w])
                         for c, w in windows.items() if w[0]}})
    return rows


def _label(spec: str, checkpoint: str | Path) -> str:
    """A controller's name in the report: ``policy`` for the checkpoint's own."""
    return "policy" if spec == str(checkpoint) else spec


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
        for label, q in r.get(f"{r['horizon']}_step_progress_by_controller", {}).items():
            lines.append("    " + _splits(label, q))
    return "\n".join(lines)


def _splits(label: str, p: dict) -> str:
    """One controller's windows: forward progress (and height gain), model vs simulator: all, at a riser, climbing."""
    line = f"{label}: {p['model']:.3f} vs {p['simulator']:.3f} m over {p['windows']} windows"
    if p["riser_windows"]:
        line += (f"; at a riser ({p['riser_windows']}): {p['model_at_riser']:.3f} vs {p['simulator_at_riser']:.3f} m,"
                 f" up {p['model_rise_at_riser']:.3f} vs {p['simulator_rise_at_riser']:.3f} m")
    if p["climbing_windows"]:
        line += (f"; climbing ({p['climbing_windows']}): up {p['model_rise_when_climbing']:.3f} vs "
                 f"{p['simulator_rise_when_climbing']:.3f} m")
    return line
